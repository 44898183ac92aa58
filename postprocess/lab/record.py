"""The whole import: read, check, convert; nothing is written until it all checks out."""
from __future__ import annotations

import datetime
import json
import math
import os
from dataclasses import dataclass
from typing import Dict, List, Mapping, Optional, Tuple

import numpy as np

from ..schema import SCHEMA_VERSION, write_result
from .common import (BARS, DEFAULT_THRESHOLD, DETECT_FRACTION, IMPORTER_VERSION, MAX_BAR_STRAIN, NOISE_FACTOR,
                     LabRecordError)
from .metadata import CAL_FIELDS, Meta, _merge
from .pulses import _first_rise, _pulse_end, baseline_window, find_pulses, pulse_timing
from .scaling import BarData, Calibration
from .signals import Source, load_signals
from .windows import lab_windows
from ..waves import AnalysisError

MIN_SPECIMEN_SPEED = 300.0         # [m/s] a transmitted pulse later than l_s / this: a gauge distance is off


# ================================================================================================
# the whole import
# ================================================================================================
@dataclass(frozen=True)
class ImportOptions:
    """Processing options: baseline window [s] (None: the pre-trigger part), no baseline
    removal, sign inversion (for records where compression is positive), pulse threshold (the
    meaning of postprocess.waves.pulse_start), manual pulse starts [s], the smoothing of the
    peaks the summary reports (centred moving average over ``peak_smoothing`` seconds) and the
    span the strain rate is averaged over: ``rate_span`` (true strain, default 1-3 %) or
    ``rate_span_time`` [s, at the specimen faces]."""
    baseline_window: Optional[Tuple[float, float]] = None
    no_baseline: bool = False
    invert: bool = False
    threshold: float = DEFAULT_THRESHOLD
    incident_start: Optional[float] = None
    reflected_start: Optional[float] = None
    transmitted_start: Optional[float] = None
    peak_smoothing: Optional[float] = None
    rate_span: Optional[Tuple[float, float]] = None
    rate_span_time: Optional[Tuple[float, float]] = None


@dataclass
class LabRecord:
    """An imported record, ready for :func:`postprocess.schema.write_result`."""
    datasets: Dict[str, np.ndarray]
    attrs: Dict[str, object]
    geometry: Dict[str, object]
    notes: List[str]

    def write(self, path: str) -> str:
        path = os.path.abspath(path)
        if os.path.isdir(path):
            raise LabRecordError(f"--out {path!r} is a folder; give a file name such as {path}/record.h5")
        return write_result(path, self.datasets, self.attrs, {"geometry": self.geometry})


def calibrations(values: Mapping[str, object]) -> Dict[str, Calibration]:
    """A :class:`Calibration` per bar from merged values ("incident:gain", ...).  Signal units
    default to V when a gauge factor is known for the bar, else strain."""
    out = {}
    for b in BARS:
        kw = {c: values[f"{b}:{c}"] for c in CAL_FIELDS if values.get(f"{b}:{c}") is not None}
        if "signal_units" not in kw:
            kw["signal_units"] = "V" if ("gauge_factor" in kw or "strain_per_volt" in kw) else "strain"
        for num in ("gauge_factor", "gain", "excitation", "active_arms", "strain_per_volt"):
            if num in kw and not isinstance(kw[num], (int, float)):
                raise LabRecordError(f"{b} bar: {num.replace('_', ' ')} = {kw[num]!r} is not a number")
        if "bridge" in kw:
            kw["bridge"] = str(kw["bridge"]).strip().lower()
        out[b] = Calibration(bar=b, **kw)
    return out


def import_record(src: Source, values: Mapping[str, object], options: ImportOptions = ImportOptions(),
                  meta: Optional[Meta] = None, command: Optional[str] = None) -> LabRecord:
    """Read, check and convert a lab record (nothing is written).

    ``values``: bar/specimen fields of ``FIELDS`` (SI) and per-bar calibration fields
    ("incident:gauge_factor", ...) from the command line; ``meta`` supplies what they lack."""
    if not (isinstance(options.threshold, (int, float)) and 0 < options.threshold < 0.5):
        raise LabRecordError(f"--threshold {options.threshold!r} is not allowed: expected a fraction in (0, 0.5)")
    if options.peak_smoothing is not None and not (isinstance(options.peak_smoothing, (int, float))
                                                   and options.peak_smoothing > 0):
        raise LabRecordError(f"--peak-smoothing {options.peak_smoothing!r} is not allowed: expected a positive "
                             "time in seconds (e.g. 2e-7)")
    span_kind, span = _rate_span(options)
    merged, sources = _merge(meta, values)
    gain_notes = []
    for b in BARS:     # HopPyBar files: the test's gain converts the record, the calibration's only without it
        cg = merged.pop(f"{b}:calibrated_gain", None)
        src_cg = sources.pop(f"{b}:calibrated_gain", None)
        if cg is None:
            continue
        if merged.get(f"{b}:gain") is None:
            merged[f"{b}:gain"], sources[f"{b}:gain"] = cg, src_cg
        elif abs(float(merged[f"{b}:gain"]) - float(cg)) > 1e-9 * abs(float(cg)):
            gain_notes.append(f"NOTE: {b} bar: gain {merged[f'{b}:gain']:g} ({sources.get(f'{b}:gain')}) converts the "
                              f"record; the calibration's gain {cg:g} ({src_cg}) differs and is not used (give --gain "
                              "to choose)")
    gauge_keys = ("incident_gauge_to_face", "transmitted_gauge_to_face")
    bars = BarData.from_values(merged, unknown_ok=gauge_keys)
    unknown = [k for k in gauge_keys if math.isnan(getattr(bars, k))]
    cal = calibrations(merged)
    sig = load_signals(src)
    t = sig.time
    raw = {b: sig.bars[b] for b in BARS}
    notes: List[str] = list(sig.notes) + gain_notes
    if options.no_baseline:
        window, base = None, {b: 0.0 for b in BARS}
        corrected = raw
    else:
        if options.baseline_window is not None:
            window = tuple(float(v) for v in options.baseline_window)
            if not window[0] < window[1]:
                raise LabRecordError(f"--baseline-window {window[0]!r} {window[1]!r}: the start must be before the end")
        else:
            window = baseline_window(t, raw["incident"])
        m = (t >= window[0]) & (t <= window[1])
        if m.sum() < 16:
            raise LabRecordError(f"baseline window {window[0]:.6g} .. {window[1]:.6g} s holds {int(m.sum())} samples; "
                                 "at least 16 are needed")
        base = {b: float(np.mean(raw[b][m])) for b in BARS}
        corrected = {b: raw[b] - base[b] for b in BARS}
    eps = {b: (-1.0 if options.invert else 1.0) * cal[b].strain_per_unit * corrected[b] for b in BARS}
    for b in BARS:   # volts read as strain, or a wrong factor: an elastic bar stays far below 1e-2
        peak = float(np.max(np.abs(eps[b]))) if eps[b].size else 0.0
        if not peak <= MAX_BAR_STRAIN:
            c = cal[b]
            raise LabRecordError(
                f"{b} bar: peak |strain| {peak:.3g} is above {MAX_BAR_STRAIN:g}, far beyond an elastic bar (signal "
                f"units {c.signal_units!r}, {c.strain_per_unit:.4g} strain per unit): if the signal is a voltage give "
                "--signal-units V (or mV) with --strain-per-volt K or the bridge data, else check the columns")
    if window is not None:
        sigma = {b: float(np.std(eps[b][(t >= window[0]) & (t <= window[1])])) for b in BARS}
    else:
        n0 = max(16, t.size // 20)
        sigma = {b: 1.4826 * float(np.median(np.abs(eps[b][:n0] - np.median(eps[b][:n0])))) for b in BARS}
    # the sign: a compression test's incident and transmitted pulses are compressive (negative
    # in the kit's tension-positive convention); a bar whose pulse comes out tensile is flipped, and
    # said so (docs/lab-format.md §2)
    signs = bar_signs(t, eps["incident"], eps["transmitted"], sigma["incident"], sigma["transmitted"])
    if options.invert and signs["incident"] < 0:
        raise LabRecordError("--invert is given but the inverted incident pulse is tensile (positive): a "
                             "compression test's incident pulse is compressive; drop --invert (the importer "
                             "finds the sign from the incident pulse)")
    for b in BARS:
        if signs[b] < 0:
            eps[b] = -eps[b]
            notes.append(f"NOTE: the {b} pulse is positive in the record (compression positive): "
                         f"the {b} bar's signal is multiplied by -1 (the kit's bar strains are tension positive; "
                         "a compression test's incident and transmitted pulses are compressive)")
    # the gauge distances: from the pulse timing when unknown, checked against it when given
    try:
        timing = pulse_timing(t, eps["incident"], eps["transmitted"], sigma["incident"], sigma["transmitted"],
                              options.threshold)
    except LabRecordError as e:
        if unknown:
            raise
        timing = None
        notes.append(f"NOTE: the gauge distances could not be checked against the pulse timing ({e})")
    gauge_source = {k: "given" for k in gauge_keys}
    if timing is not None:
        bars, more = _gauges_from_timing(bars, timing, unknown, merged)
        notes += more
        for k in unknown:
            gauge_source[k] = "pulse timing"
            sources[k] = "pulse timing (docs/lab-format.md §3)"
    manual = {"incident": options.incident_start, "reflected": options.reflected_start,
              "transmitted": options.transmitted_start}
    pulses = find_pulses(t, eps["incident"], eps["transmitted"], bars, sigma["incident"], sigma["transmitted"],
                         DETECT_FRACTION, manual)
    k = int(np.searchsorted(t, pulses.incident_start))
    geometry = dict(bars.geometry_attrs())
    for kname in gauge_keys:
        geometry[f"{kname}_source"] = gauge_source[kname]
    geometry["sign_incident"], geometry["sign_transmitted"] = float(signs["incident"]), float(signs["transmitted"])
    present = {"incident": True, "reflected": pulses.reflected_start is not None,
               "transmitted": pulses.transmitted_start is not None}
    for name in ("reflected", "transmitted"):
        if not present[name]:
            notes.append(f"NOTE: no {name} pulse found above {NOISE_FACTOR:g} times the noise; no {name}_start stored")
    # the starts stored and printed are the analysis's own window starts (postprocess/lab/windows.py)
    for kname, v in manual.items():
        if v is not None:
            geometry[f"{kname}_start"], geometry[f"{kname}_start_source"] = float(v), "manual"
    if pulses.incident_duration is not None:      # (the windows read it: a far-end reflection's bound)
        geometry["incident_duration"] = float(pulses.incident_duration)
    try:
        win = lab_windows(t, eps["incident"], eps["transmitted"], geometry, fraction=options.threshold)
    except AnalysisError as e:      # a record too short for the windows: imported, the analysis will say why
        win = None
        notes.append(f"NOTE: the analysis windows cannot be placed on this record: {e}")
    starts = {"incident": win.incident[0], "reflected": win.reflected[0], "transmitted": win.transmitted[0]} \
        if win is not None else {"incident": pulses.incident_start, "reflected": None, "transmitted": None}
    for kname in starts:
        v = manual[kname] if manual[kname] is not None else starts[kname]
        if v is not None and (present[kname] or manual[kname] is not None):
            geometry[f"{kname}_start"] = float(v)
            geometry[f"{kname}_start_source"] = "manual" if manual[kname] is not None else "detected"
    geometry["pulse_threshold"] = float(options.threshold)
    if pulses.incident_duration is not None:
        geometry["incident_duration"] = float(pulses.incident_duration)
    if win is not None:
        geometry["window_length"] = float(win.length)
        notes += [f"NOTE: {n}" for n in win.notes if n.startswith("window length")]
    if options.peak_smoothing is not None:
        geometry["peak_smoothing"] = float(options.peak_smoothing)
    if span_kind == "strain":
        geometry["rate_span_strain_start"], geometry["rate_span_strain_end"] = span
    elif span_kind == "time":
        geometry["rate_span_time_start"], geometry["rate_span_time_end"] = span
    params = {**bars.geometry_attrs(), "invert": bool(options.invert), "samples": int(t.size),
              **{f"{kname}_source": gauge_source[kname] for kname in gauge_keys},
              "incident_sign_flipped": bool(signs["incident"] * (-1 if options.invert else 1) < 0),
              "transmitted_sign_flipped": bool(signs["transmitted"] * (-1 if options.invert else 1) < 0),
              "sample_interval": float(t[1] - t[0]), "resampled": bool(sig.time_base.get("resampled")),
              "meta_file": meta.path if meta else None, "table": src.table}
    for b in BARS:
        params[f"{b}_gauges"] = int(sig.gauges[b])
        params[f"{b}_signal_units"] = cal[b].signal_units
        params[f"{b}_strain_per_unit"] = float(cal[b].strain_per_unit)
        params[f"{b}_baseline_removed"] = float(base[b])
        params[f"{b}_noise_strain"] = float(sigma[b])
    provenance = {
        "calibration": {b: cal[b].as_dict() for b in BARS},
        "record": {"table": src.table, "incident_files": list(src.incident_files),
                   "transmitted_files": list(src.transmitted_files), "time_units": src.time_units,
                   "sample_interval_given": src.sample_interval, "sheet": src.sheet,
                   "gauges": sig.gauges, "samples": int(t.size), "channels": sig.channels,
                   "time_base": sig.time_base},
        "baseline": {"window": list(window) if window else None, "removed": base, "noise_strain": sigma},
        "invert": options.invert,
        "sign": {b: ("flipped: compression positive in the record" if signs[b] < 0 else
                     "flipped by --invert" if options.invert else "as recorded") for b in BARS},
        "timing": timing.as_dict(bars.c0) if timing is not None else None,
        "pulses": {kname: geometry.get(f"{kname}_start") for kname in starts},
        "detected_fronts": {"incident": pulses.incident_start, "reflected": pulses.reflected_start,
                            "transmitted": pulses.transmitted_start, "fraction": DETECT_FRACTION},
        "given": {kname: v for kname, v in values.items() if v is not None},
        "sources": sources,
        "meta_file": meta.path if meta else None,
        "meta": meta.raw if meta else {},
        "notes": notes,
    }
    attrs = {"schema_version": SCHEMA_VERSION, "source": "lab", "engine": "lab",
             "engine_version": f"postprocess.lab {IMPORTER_VERSION}", "kit_version": kit_version(),
             "params": json.dumps(_jsonable(params), sort_keys=True),
             "lab": json.dumps(_jsonable(provenance), sort_keys=True),
             "created": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
             "command": command or "postprocess.lab.import_record"}
    datasets = {"time": t, "bars/incident_gauge_strain": eps["incident"],
                "bars/transmitted_gauge_strain": eps["transmitted"]}
    return LabRecord(datasets=datasets, attrs=attrs, geometry=geometry, notes=notes)


def bar_signs(t: np.ndarray, eps_i: np.ndarray, eps_t: np.ndarray, sigma_i: float,
              sigma_t: float) -> Dict[str, float]:
    """+1 (as recorded) or -1 (to be flipped) per bar: the incident bar's sign from its first
    clear pulse (the incident pulse, compressive in a compression test: negative), the
    transmitted bar's from its first clear pulse after the incident one (compressive too: a
    specimen between the bars only pushes); a bar without a clear pulse follows the other."""
    i0 = _first_rise(t, eps_i)
    if i0 is None:
        raise LabRecordError("no incident pulse found: the incident signal is flat; check the columns")
    xi = np.abs(eps_i)
    j = i0 + int(np.flatnonzero(xi[i0:] >= max(NOISE_FACTOR * sigma_i, 0.2 * float(xi[i0:].max())))[0])
    e = _pulse_end(xi, j, 0.0)
    k = j + int(np.argmax(xi[j:e])) if e > j else j
    out = {"incident": -1.0 if eps_i[k] > 0 else 1.0, "transmitted": None}
    xt = np.abs(eps_t[i0:])
    if xt.size and float(xt.max()) > NOISE_FACTOR * sigma_t:
        q = int(np.flatnonzero(xt >= max(NOISE_FACTOR * sigma_t, 0.2 * float(xt.max())))[0])
        e = _pulse_end(xt, q, 0.0)
        kk = i0 + q + int(np.argmax(xt[q:e])) if e > q else i0 + q
        out["transmitted"] = -1.0 if eps_t[kk] > 0 else 1.0
    if out["transmitted"] is None:
        out["transmitted"] = out["incident"]
    return out


def _gauges_from_timing(bars: BarData, timing, unknown, merged):
    """(bars with the unknown gauge distances from the timing, notes): given distances that
    disagree with the timing beyond its resolution get a WARNING."""
    c0 = bars.c0
    notes: List[str] = []
    res = timing.resolution(c0)
    L_i, L_t = timing.L_i(c0), timing.L_t(c0)
    rep = {}
    if "incident_gauge_to_face" in unknown:
        rep["incident_gauge_to_face"] = L_i
        notes.append(f"NOTE: incident_gauge_to_face = {L_i:.5g} m from the pulse timing (not given): 2 L_i/c0 = "
                     f"{(timing.reflected_half - timing.incident_half) * 1e6:.3f} us, the reflected pulse's "
                     f"half-peak crossing after the incident's, c0 = {c0:.6g} m/s; resolution +-{res * 1e3:.2g} mm")
    elif abs(bars.incident_gauge_to_face - L_i) > res:
        notes.append(f"WARNING: incident_gauge_to_face = {bars.incident_gauge_to_face:.4g} m given, but the pulse "
                     f"timing says {L_i:.4g} m (2 L_i/c0 = {(timing.reflected_half - timing.incident_half) * 1e6:.3f} "
                     f"us at c0 = {c0:.6g} m/s; resolution +-{res * 1e3:.2g} mm): check the distance and c0")
    Li_used = rep.get("incident_gauge_to_face", bars.incident_gauge_to_face)
    if "transmitted_gauge_to_face" in unknown:
        if L_t is None:
            raise LabRecordError("transmitted_gauge_to_face is not given and no transmitted pulse was found to "
                                 "time it: give --transmitted-gauge-to-face")
        L_t = c0 * (timing.transmitted - timing.incident) - Li_used
        if not L_t > 0:
            raise LabRecordError(f"transmitted_gauge_to_face from the pulse timing is {L_t:.4g} m (the transmitted "
                                 "pulse arrives too early): give --transmitted-gauge-to-face")
        rep["transmitted_gauge_to_face"] = L_t
        notes.append(f"NOTE: transmitted_gauge_to_face = {L_t:.5g} m from the pulse timing (not given): "
                     f"(L_i + L_t)/c0 = {(timing.transmitted - timing.incident) * 1e6:.3f} us, the transmitted "
                     "pulse's foot after the incident's; it includes the specimen transit (the transmitted front "
                     "is aligned with the incident front at the specimen: the three-wave strain takes the transit "
                     "as zero, the reflected wave's does not depend on L_t)")
    elif timing.transmitted is not None:
        transit = (timing.transmitted - timing.incident) - (Li_used + bars.transmitted_gauge_to_face) / c0
        tol = 2.0 * res / c0
        speed = bars.specimen_length / transit if transit > 0 else math.inf
        if transit < -tol:
            notes.append(f"WARNING: transmitted_gauge_to_face = {bars.transmitted_gauge_to_face:.4g} m given, but the "
                         f"transmitted pulse arrives {-transit * 1e6:.3g} us before the geometry allows ((L_i + L_t)/c0 "
                         f"with c0 = {c0:.6g} m/s); the timing says at most {c0 * (timing.transmitted - timing.incident) - Li_used:.4g} m: "
                         "check the distance")
        elif speed < MIN_SPECIMEN_SPEED:
            notes.append(f"WARNING: transmitted_gauge_to_face = {bars.transmitted_gauge_to_face:.4g} m given, but the "
                         f"transmitted pulse arrives {transit * 1e6:.3g} us after the geometry says, a specimen wave "
                         f"speed of {speed:.3g} m/s (below {MIN_SPECIMEN_SPEED:g} m/s); the timing says "
                         f"{c0 * (timing.transmitted - timing.incident) - Li_used:.4g} m with the specimen transit "
                         "included: check the distance")
    if rep:
        import dataclasses
        bars = dataclasses.replace(bars, **rep)
        for bar in ("incident", "transmitted"):
            Lb = getattr(bars, f"{bar}_bar_length")
            if Lb is not None and Lb <= getattr(bars, f"{bar}_gauge_to_face"):
                raise LabRecordError(f"{bar}_bar_length = {Lb!r} m is not allowed: expected more than the gauge's "
                                     f"distance to the specimen face ({getattr(bars, f'{bar}_gauge_to_face'):.4g} m, "
                                     "from the pulse timing)")
    return bars, notes


def analysis_overrides(geometry: Mapping, rate_span=None, rate_span_time=None, peak_smoothing=None) -> Dict:
    """The /geometry of a lab record with the summary's/report's --rate-span, --rate-span-time,
    --peak-smoothing in place of what the import stored (checked as import-lab checks them)."""
    g = dict(geometry)
    opts = ImportOptions(rate_span=rate_span, rate_span_time=rate_span_time, peak_smoothing=peak_smoothing)
    if peak_smoothing is not None:
        if not (isinstance(peak_smoothing, (int, float)) and peak_smoothing > 0):
            raise LabRecordError(f"--peak-smoothing {peak_smoothing!r} is not allowed: expected a positive time in "
                                 "seconds (e.g. 2e-7)")
        g["peak_smoothing"] = float(peak_smoothing)
    if rate_span is not None or rate_span_time is not None:
        kind, span = _rate_span(opts)
        for k in ("rate_span_strain_start", "rate_span_strain_end", "rate_span_time_start", "rate_span_time_end"):
            g.pop(k, None)
        g[f"rate_span_{kind}_start"], g[f"rate_span_{kind}_end"] = span
    return g


def _rate_span(options: "ImportOptions"):
    """("strain", (lo, hi)), ("time", (t0, t1)) or ("default", None): the span the strain rate
    is averaged over."""
    if options.rate_span_time is not None:
        if options.rate_span is not None:
            raise LabRecordError("give --rate-span (true strain) or --rate-span-time (seconds), not both")
        t0, t1 = (float(x) for x in options.rate_span_time)
        if not t0 < t1:
            raise LabRecordError(f"--rate-span-time {t0!r} {t1!r} is not allowed: the start must be before the end")
        return "time", (t0, t1)
    if options.rate_span is None:
        return "default", None         # 25-75 % of the strain at the peak (postprocess/lab/response.py)
    lo, hi = (float(x) for x in options.rate_span)
    if not (0 <= lo < hi < 1):
        raise LabRecordError(f"--rate-span {lo!r} {hi!r} is not allowed: expected two true strains 0 <= lo < hi < 1 "
                             "(e.g. 0.01 0.03)")
    return "strain", (lo, hi)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    return x


from ..provenance import kit_version  # noqa: E402,F401  (one implementation for runs and lab records)
