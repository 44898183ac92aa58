"""Model parameters: immutable, validated, SI.

Every key here is a key of ``./shpb run --set KEY=VALUE``, of a ``yade-batch`` table column and of
the ``params`` JSON stored in every result file.  Defaults give the paper's base case
(Supel & Zawada, Table I: v0 = 5 m/s, sigma_r = 10 MPa, mu = 0.3, n = 8, lam = 0.1).
Readings where the paper is silent are marked [reading] and described in docs/model.md.
"""
from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, fields
from typing import Any, Dict, Iterable, Mapping

from .errors import ParameterError
from .validation import check, coerce as _coerce, spec

SPECIMENS = ("lattice", "none", "packing")
RESOLUTION_MAX = 141   # N_side <= 141: up to 141^2 + 140^2 = 39481 grains (docs/model.md, "Resolution and packings")

# Keys added after result files and sweep keys were first written: Params.to_dict leaves them out while
# they hold their default, so that the files and run keys of every earlier case stay bitwise the same
# (a missing key means the default).
LATER_KEYS = ("specimen_resolution", "packing_seed")

# Readings of the paper where its text leaves a choice open (docs/model.md, "Readings").  A reading is
# a named bundle: how the contacts' tensile limit S_t follows from sigma_r, and the ks/kn it goes with
# (ks_kn follows the reading unless it is set explicitly).
READINGS = {
    "paper": {"strength_rule": "section",
              "ks_kn": 1.0,
              "doc": "S_t from the paper's own section argument: sigma_r*F_SA = sum over the bonds of an interior "
                     "vertical section of their x-limit (a-b: S_t cos45, b-d: bd_strength*S_t); ks/kn = 1"},
    "kit": {"strength_rule": "tension_test",
            "ks_kn": 0.5,
            "doc": "S_t such that a simulated quasi-static tension test of the lattice fails at sigma_r*F_SA "
                   "(calibration.json); ks/kn = 0.5 (lattice Poisson's ratio 0.28)"},
}
DEFAULT_READING = "paper"


_spec = spec


@dataclass(frozen=True)
class Params:
    # --- Table I parameters -------------------------------------------------------------------
    v0: float = _spec(5.0, "m/s", "striker initial velocity", 0.0, 100.0, lo_open=True)
    sigma_r: float = _spec(10e6, "Pa", "macroscopic tensile strength of the specimen", 0.0, 1e9, lo_open=True)
    mu: float = _spec(0.3, "-", "specimen-bar (face) friction coefficient", 0.0, 10.0)
    n: float = _spec(8.0, "-", "brittleness S_c/S_t of the parabolic criterion", 3.0, 1e6)
    lam: float = _spec(0.1, "-", "relative specimen stiffness E_SA*F_SA/(E*F)", 0.0, 10.0, lo_open=True)
    # --- set-up ---------------------------------------------------------------------------------
    striker_length: float = _spec(0.2, "m", "striker length l0 [reading: 0.2 m]; a multiple of the "
                                  "element length, below 0.5 m", 0.0, 0.5, lo_open=True, hi_open=True)
    specimen: str = _spec("lattice", "-", "'lattice' (85 grains at specimen_resolution 7), 'packing' (a seeded "
                          "polydisperse disk packing made by YADE, docs/model.md) or 'none' (bars in direct contact)",
                          kind=str, choices=SPECIMENS)
    specimen_resolution: int = _spec(7, "-", "N_side: corner grains per side of the lattice (odd, 3..141; 7 = the "
                                     "paper's 85 grains, N_side^2 + (N_side-1)^2 grains); a packing has as many "
                                     "grains", 3, RESOLUTION_MAX, kind=int)
    packing_seed: int = _spec(1, "-", "seed of the random packing's geometry (specimen 'packing'; the bond "
                              "strengths keep their own seed)", 0, 2 ** 31 - 1, kind=int)
    # --- specimen micro-parameters --------------------------------------------------------------
    mu_grain: float = _spec(0.5, "-", "inter-grain friction coefficient tan(phi_mu) [reading]", 0.0, 10.0)
    ks_kn: float = _spec(None, "-", "shear to normal contact stiffness ratio ks/kn [reading; default: the "
                         "reading's, 1 for 'paper', 0.5 for 'kit']", 0.0, 2.0)
    kbd_kab: float = _spec(1.0, "-", "normal stiffness of b-d bonds relative to a-b contacts [reading]",
                           0.0, 10.0, lo_open=True)
    bd_strength: float = _spec(0.828, "-", "tensile limit of b-d bonds relative to S_t (paper: 0.828)",
                               0.0, 10.0, lo_open=True)
    reading: str = _spec(DEFAULT_READING, "-", "how S_t follows from sigma_r (and the ks/kn that goes with it): "
                         "'paper' (the paper's section argument) or 'kit' (simulated tension test); docs/model.md",
                         kind=str, choices=tuple(READINGS))
    strength_scatter: float = _spec(0.05, "-", "relative scatter of the bond tensile limits: S_t,k = S_t*(1 + "
                                    "strength_scatter*z_k), z_k standard normal truncated at +-3 (docs/model.md)",
                                    0.0, 0.3)
    seed: int = _spec(1, "-", "seed of the bond-strength scatter (numpy PCG64); same seed, same bonds", 0,
                      2 ** 31 - 1, kind=int)
    # --- damping (paper eqs 26-37), off by default for wave problems [reading] -------------------
    alpha: float = _spec(0.0, "1/s", "global viscous damping C = alpha*m, C* = alpha*I", 0.0, 1e9)
    beta: float = _spec(0.0, "s", "contact viscous damping cn = beta*kn, cs = beta*ks", 0.0, 1.0)
    # --- bar and specimen data (paper section 3.1) ----------------------------------------------
    bar_mass: float = _spec(2.465, "kg", "mass m of each bar", 1e-6, 1e6)
    bar_length: float = _spec(1.0, "m", "length l of each bar", 0.0, 1e3, lo_open=True)
    bar_EF: float = _spec(58.47e6, "N", "bar section stiffness E*F", 0.0, 1e15, lo_open=True)
    bar_diameter: float = _spec(19.01e-3, "m", "bar diameter d (for reporting; the model is 1D)", 0.0, 10.0,
                                lo_open=True)
    bar_elements: int = _spec(100, "-", "elements per bar (gauge between elements N/2 and N/2+1)", 4, 100000,
                              kind=int)
    specimen_mass: float = _spec(0.031, "kg", "specimen mass m_SA (85 equal grains)", 1e-9, 1e3)
    specimen_length: float = _spec(22.7e-3, "m", "specimen length l_SA = 6 s + D", 0.0, 10.0, lo_open=True)
    specimen_area_factor: float = _spec(1.817, "-", "F_SA/F (paper eq 49: lam = 1.817 E_SA/E)", 0.0, 1e3,
                                        lo_open=True)
    # --- numerics -------------------------------------------------------------------------------
    duration: float = _spec(550e-6, "s", "simulated time", 0.0, 1.0, lo_open=True)
    dt_safety: float = _spec(0.25, "-", "time step = dt_safety * critical step (eigenvalue estimate; 0.25: fracture "
                             "ensembles converged, docs/model.md)",
                             0.0, 1.0, lo_open=True)
    dt: float = _spec(0.0, "s", "fixed time step; 0 = dt_safety * critical step. Must not exceed the "
                      "critical step", 0.0, 1e-3)
    output_interval: float = _spec(2e-6, "s", "interval of the grain/bond/energy snapshots (bar gauges "
                                   "and interface forces are recorded every step)", 0.0, 1.0, lo_open=True)

    def __post_init__(self):
        if self.ks_kn is None:  # the reading's ks/kn (frozen: set once, here)
            if self.reading not in READINGS:
                raise ParameterError("reading", self.reading, "one of " + ", ".join(repr(r) for r in READINGS))
            object.__setattr__(self, "ks_kn", READINGS[self.reading]["ks_kn"])
        for f in fields(self):
            _check(f, getattr(self, f.name))
        a = self.bar_length / self.bar_elements
        ne = self.striker_length / a
        if abs(ne - round(ne)) > 1e-6 or round(ne) < 1:
            raise ParameterError("striker_length", self.striker_length,
                                 f"a positive multiple of the element length l/N = {a:g} m")
        if self.bar_elements % 2:
            raise ParameterError("bar_elements", self.bar_elements, "an even number (gauge at N/2)")
        if self.specimen_resolution % 2 == 0:
            raise ParameterError("specimen_resolution", self.specimen_resolution,
                                 f"an odd integer from 3 to {RESOLUTION_MAX} (a middle column of corner grains)")

    # ---------------------------------------------------------------------------------------------
    def replace(self, **kw) -> "Params":
        return parse_params(kw, base=self)

    def to_dict(self) -> Dict[str, Any]:
        """Every parameter, except the LATER_KEYS that hold their default (see LATER_KEYS); the dict
        still answers d[key] for those with the default."""
        return _ParamDict((f.name, getattr(self, f.name)) for f in fields(self)
                          if not (f.name in LATER_KEYS and getattr(self, f.name) == f.default))

    def to_full_dict(self) -> Dict[str, Any]:
        """Every parameter, LATER_KEYS included (e.g. the columns a yade-batch table may set)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> "Params":
        return parse_params(json.loads(text), unknown_ok=True)


class _ParamDict(dict):
    """Params.to_dict's dict: a LATER_KEYS key that is left out reads as its default."""

    def __missing__(self, key):
        if key in LATER_KEYS:
            return FIELDS[key].default
        raise KeyError(key)


def _check(f, value):
    check(f.name, f.metadata, value, ParameterError)


FIELDS = {f.name: f for f in fields(Params)}
DEFAULTS = Params()


def describe() -> str:
    """One line per parameter: key, default, unit, meaning."""
    out = []
    for f in fields(Params):
        default = "(reading)" if f.default is None else str(f.default)
        out.append(f"  {f.name:<21} {default:<10} [{f.metadata['unit']}]  {f.metadata['doc']}")
    return "\n".join(out)


def coerce(key: str, value: Any):
    """Convert a value (possibly a string from the command line or a table) to the field's type."""
    if key not in FIELDS:
        raise ParameterError(key, value, "a parameter key: " + ", ".join(FIELDS))
    return _coerce(key, FIELDS[key].metadata, value, ParameterError)


def parse_params(values: Mapping[str, Any], base: Params | None = None, unknown_ok: bool = False) -> Params:
    """Build Params from a mapping of key -> value (strings allowed); validate everything."""
    kw = {}
    for k, v in values.items():
        if k not in FIELDS:
            if unknown_ok:
                continue
            raise ParameterError(k, v, "a parameter key: " + ", ".join(FIELDS))
        kw[k] = coerce(k, v)
    base = base or DEFAULTS
    if "reading" in kw and "ks_kn" not in kw and kw["reading"] in READINGS \
            and base.ks_kn == READINGS[base.reading]["ks_kn"]:
        kw["ks_kn"] = None  # ks/kn follows the new reading (it was the old reading's, not set by hand)
    return dataclasses.replace(base, **kw)


def parse_assignments(items: Iterable[str], base: Params | None = None) -> Params:
    """Parse ``KEY=VALUE`` strings (``--set`` arguments)."""
    values = {}
    for it in items:
        if "=" not in it:
            raise ParameterError("--set", it, "KEY=VALUE")
        k, v = it.split("=", 1)
        k = k.strip()
        if k in values:
            raise ParameterError("--set " + k, v, f"one value per key (it was already set to {values[k]!r})")
        values[k] = v
    return parse_params(values, base=base)


def refuse_seed_with_seeds(sets, seeds) -> None:
    """``--seeds N`` runs seeds 1..N: a ``--set seed=S`` beside it would be silently ignored, so the
    two together are refused (ParameterError naming both)."""
    if seeds is None:
        return
    for it in sets or ():
        if isinstance(it, str) and it.split("=", 1)[0].strip() == "seed":
            raise ParameterError(f"--set {it.strip()}", f"with --seeds {seeds}",
                                 "one of them: --seeds N runs seeds 1..N (drop --set seed), or one seed with "
                                 "--set seed=S (drop --seeds)")
