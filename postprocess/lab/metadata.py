"""The metadata file (--meta): keys, units, merging with the command line."""
from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from typing import Dict, List, Mapping, Optional, Tuple

from .common import BARS, LabRecordError
from .tables import _is_number, read_text


# ================================================================================================
# the metadata file (--meta)
# ================================================================================================
# unit -> (dimension, factor to SI)
UNITS = {
    "": ("-", 1.0), "-": ("-", 1.0),
    "m": ("length", 1.0), "cm": ("length", 1e-2), "mm": ("length", 1e-3), "um": ("length", 1e-6),
    "µm": ("length", 1e-6), "in": ("length", 0.0254),
    "pa": ("pressure", 1.0), "kpa": ("pressure", 1e3), "mpa": ("pressure", 1e6), "gpa": ("pressure", 1e9),
    "psi": ("pressure", 6894.757293168), "ksi": ("pressure", 6894757.293168),
    "kg/m^3": ("density", 1.0), "kg/m3": ("density", 1.0), "g/cm^3": ("density", 1e3), "g/cm3": ("density", 1e3),
    "g/cc": ("density", 1e3),
    "m/s": ("speed", 1.0), "km/s": ("speed", 1e3), "mm/us": ("speed", 1e3), "mm/µs": ("speed", 1e3),
    "v": ("voltage", 1.0), "mv": ("voltage", 1e-3),
    "m^2": ("area", 1.0), "mm^2": ("area", 1e-6), "mm2": ("area", 1e-6), "cm^2": ("area", 1e-4),
}
# field -> (dimension, meaning); per-bar calibration fields are stored as "incident:gauge_factor" ...
FIELDS = {
    "bar_E": ("pressure", "Young's modulus of the bars"),
    "bar_density": ("density", "density of the bars"),
    "c0": ("speed", "bar (rod) wave speed sqrt(E/rho)"),
    "bar_diameter": ("length", "bar diameter (equivalent diameter sqrt(4 A/pi) for other sections)"),
    "bar_area": ("area", "bar cross-section area (default pi d^2/4)"),
    "bar_poisson": ("-", "Poisson's ratio of the bars (for the Pochhammer-Chree correction)"),
    "incident_gauge_to_face": ("length", "distance from the incident gauge to the bar's specimen face"),
    "transmitted_gauge_to_face": ("length", "distance from the transmitted gauge to the bar's specimen face"),
    "specimen_length": ("length", "specimen length"),
    "specimen_diameter": ("length", "specimen diameter (equivalent diameter for other sections)"),
    "specimen_area": ("area", "specimen cross-section area (default pi d^2/4)"),
    "incident_bar_length": ("length", "length of the incident bar (sets the reflected window's limit)"),
    "transmitted_bar_length": ("length", "length of the transmitted bar (sets the transmitted window's limit)"),
}
CAL_FIELDS = {
    "gauge_factor": ("-", "gauge factor GF"),
    "gain": ("-", "amplifier gain"),
    "excitation": ("voltage", "bridge excitation voltage"),
    "bridge": ("text", "bridge type: quarter, half or full"),
    "active_arms": ("-", "number of active arms (default: 1, 2, 4 for quarter, half, full)"),
    "signal_units": ("text", "units of the signal: strain, microstrain, V or mV"),
    "strain_per_volt": ("-", "calibration factor: strain per volt at the recorder (replaces the bridge equation)"),
}
# read from HopPyBar files, not a calibration field of their own: the gain the bar was calibrated
# with; the test's gain ("Incident/Reflected Bar Gain") converts the record (record.py)
EXTRA_FIELDS = {"calibrated_gain": ("-", "amplifier gain of the bar's calibration")}
_BAR = r"(?P<bar>incident|transmitted)(?:/reflected)?(?: bar)?"
META_PATTERNS = [   # (regex on the normalised key, field); bar fields of either bar
    (r"(?:initial )?(?:sample|specimen) diameter", "specimen_diameter"),
    (r"(?:initial )?(?:sample|specimen) length", "specimen_length"),
    (r"(?:initial )?(?:sample|specimen) area", "specimen_area"),
    (_BAR + r" (?:calibrated )?gage factor", "gauge_factor"),
    (_BAR + r" calibrated gain", "calibrated_gain"),   # the calibration's gain: used only without the test's
    (_BAR + r" gain", "gain"),
    (_BAR + r" excitation(?: voltage)?", "excitation"),
    (_BAR + r" bridge(?: type)?", "bridge"),
    (_BAR + r" active arms", "active_arms"),
    (_BAR + r" (?:young ?s|elastic) modulus", "bar_E"),
    (_BAR + r" poisson ?s? ratio", "bar_poisson"),
    (_BAR + r" (?:rod|bar) (?:sound|wave) speed", "c0"),
    (_BAR + r" density", "bar_density"),
    (_BAR + r" diameter", "bar_diameter"),
    (_BAR + r" area", "bar_area"),
    (_BAR + r" (?:strain )?gage (?:location|distance)", "gauge_to_face"),
    (_BAR + r" length", "bar_length"),
    (_BAR + r" strain per volt", "strain_per_volt"),
]
# keys read but never used: speeds that are not the bar wave speed (see docs/lab-format.md)
META_IGNORED = (r".* reflected time sound speed", r".* longitudinal sound speed", r".* shear sound speed",
                r".* calibrated reflected time")


@dataclass
class Meta:
    """Values read from a metadata file: field -> [(value in SI, key, line)], and the raw entries."""
    path: str
    values: Dict[str, List[Tuple[object, str, int]]]
    raw: Dict[str, str]


def _norm_key(key: str) -> Tuple[str, Optional[str]]:
    """(normalised key, unit in parentheses or None)."""
    m = re.search(r"\(([^)]*)\)\s*$", key)
    unit = m.group(1).strip() if m else None
    k = key[:m.start()] if m else key
    k = k.lower().replace("'", " ").replace("gauge", "gage")
    k = re.sub(r"[\s_]+", " ", k).strip()
    return k, unit


def _to_si(value: str, unit: Optional[str], dim: str, where: str) -> object:
    if dim == "text":
        return value.strip().strip('"')
    try:
        x = float(value)
    except ValueError:
        raise LabRecordError(f"{where}: value {value!r} is not a number") from None
    u = (unit or "").strip().lower().replace("μ", "µ")
    if u not in UNITS:
        raise LabRecordError(f"{where}: unknown unit {unit!r}; known units: "
                             f"{', '.join(k for k, (d, _) in UNITS.items() if d == dim) or '(none)'}")
    d, factor = UNITS[u]
    if dim == "-" and d != "-" or dim != "-" and d not in (dim, "-"):
        allowed = ", ".join(k for k, (dd, _) in UNITS.items() if dd == dim) or "none"
        raise LabRecordError(f"{where}: unit {unit!r} is not a unit of {dim}; expected {allowed}")
    return x * factor


def read_meta(path: str) -> Meta:
    """Read a metadata file of ``key <TAB> value [<TAB> unit [<TAB> note]]`` lines (also ``,``, ``;``
    or ``=`` separated).  Keys are recognised by the patterns of ``META_PATTERNS`` (the HopPyBar
    input-file names) or are the kit's own names (``bar_E``, ``c0``, ``incident_gauge_factor``, ...,
    SI unless a unit is given); the unit comes from the unit column or from '(unit)' at the end of
    the key; anything else is kept as provenance only."""
    text = read_text(path)
    values: Dict[str, List[Tuple[object, str, int]]] = {}
    raw: Dict[str, str] = {}
    own = {k.lower(): k for k in FIELDS}                      # the kit's own names
    own.update({f"{b}_{c}": f"{b}:{c}" for b in BARS for c in CAL_FIELDS})
    for ln, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        sep = "\t" if "\t" in line else next((s for s in ("=", ";", ",") if s in line), None)
        if sep is None:
            continue
        cells = [c.strip() for c in next(csv.reader([line], delimiter=sep))] if sep != "=" else \
            [c.strip() for c in line.split("=", 1)]
        key = cells[0]
        if not key:
            continue
        value = cells[1] if len(cells) > 1 else ""
        if len(cells) > 2 and all(_is_number(c) or not c for c in cells[2:]) and any(cells[2:]):
            cells = cells[:2]     # numbers beyond the value are samples (HopPyBar .raw: waveforms in columns 3-4)
        unit_col = cells[2] if len(cells) > 2 and cells[2] else None
        raw[key] = " ".join(c for c in cells[1:3] if c)
        if not value:
            continue
        nk, unit_key = _norm_key(key)
        unit = unit_col if unit_col is not None else unit_key
        where = f"{path} line {ln} ({key!r})"
        fieldname = own.get(re.sub(r"\s*\([^)]*\)\s*$", "", key).strip().lower())
        if fieldname is None:
            if any(re.fullmatch(p, nk) for p in META_IGNORED):
                continue
            for pat, f in META_PATTERNS:
                m = re.fullmatch(pat, nk)
                if m:
                    bar = m.groupdict().get("bar")
                    if f in CAL_FIELDS or f in EXTRA_FIELDS:
                        fieldname = f"{bar}:{f}"
                    elif f == "gauge_to_face":
                        fieldname = f"{bar}_gauge_to_face"
                    elif f == "bar_length":
                        fieldname = f"{bar}_bar_length"
                    else:
                        fieldname = f"{bar}:{f}" if bar else f
                    break
        if fieldname is None:
            continue
        base = fieldname.split(":")[-1]
        dim = (FIELDS.get(base) or CAL_FIELDS.get(base) or EXTRA_FIELDS[base])[0]
        values.setdefault(fieldname, []).append((_to_si(value, unit, dim, where), key, ln))
    return Meta(path=path, values=values, raw=raw)


def _merge(meta: Optional[Meta], cli: Mapping[str, object]) -> Tuple[Dict[str, object], Dict[str, str]]:
    """One value per field: the command line wins; a metadata field given twice with different
    values is an error unless the command line settles it; bar properties given for both bars
    must agree (the schema has one bar material).  Returns (values, source of each)."""
    out: Dict[str, object] = {}
    src: Dict[str, str] = {}

    def settled(f):   # "incident:bar_E" is settled by the command line's bar_E
        return cli.get(f) is not None or (f.split(":")[-1] in FIELDS and cli.get(f.split(":")[-1]) is not None)
    if meta:
        for f, vals in meta.values.items():
            if settled(f):
                continue
            first = vals[0]
            for v in vals[1:]:
                if not _same(v[0], first[0]):
                    raise LabRecordError(f"{meta.path}: {f.replace(':', ' ')} is given twice with different values: "
                                         f"{first[1]!r} = {first[0]!r} (line {first[2]}) and {v[1]!r} = {v[0]!r} "
                                         f"(line {v[2]}); settle it on the command line")
            out[f], src[f] = first[0], f"meta: {first[1]}"
        # bar properties read per bar -> one value
        for f in FIELDS:
            per = {b: out.pop(f"{b}:{f}") for b in BARS if f"{b}:{f}" in out}
            srcs = {b: src.pop(f"{b}:{f}") for b in per}
            if not per or settled(f):
                continue
            vals = list(per.values())
            if not all(_same(v, vals[0]) for v in vals):
                raise LabRecordError(f"{meta.path}: the incident and transmitted bars differ in {f} "
                                     f"({per['incident']!r} vs {per['transmitted']!r}); the kit's schema holds "
                                     f"one bar material: give --{f.replace('_', '-')}")
            out[f], src[f] = vals[0], srcs[next(iter(srcs))]
    for f, v in cli.items():
        if v is not None:
            out[f], src[f] = v, "command line"
    return out, src


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return abs(a - b) <= 1e-9 * max(abs(a), abs(b))
    return a == b
