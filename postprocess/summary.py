"""``summarize(result) -> dict``: the run's key numbers, SI units, JSON-ready.

Every number comes from :func:`postprocess.analysis.analyze`.  Keys that need simulation data
(direct contact forces, bonds, failures, the run's own energy accounting) are ``None`` for lab
records.  ``units`` names each key's unit ("1" = dimensionless).
"""
from __future__ import annotations

import math
from typing import Dict, Optional

import numpy as np

from .analysis import analyze

from .fracture import DOC as _FDOC, UNITS as _FUNITS, pattern, scalars  # noqa: E402  (the fracture-pattern keys)

UNITS = {
    "engine": "", "engine_version": "", "source": "", "kit_version": "", "file": "",
    "c0": "m/s", "EF": "N", "eps_i": "1", "t_i": "s", "eps_i_expected": "1", "t_i_expected": "s",
    "E_striker": "J", "E_i": "J", "E_r": "J", "E_t": "J", "E_kr": "J", "eta": "1",
    "P1_max": "N", "P2_max": "N", "P1_max_waves": "N", "P2_max_waves": "N",
    "bonds": "1", "broken_tensile": "1", "broken_shear": "1", "bond_utilisation_max": "1",
    "t_bond_utilisation_max": "s",
    "sigma_max": "Pa", "strain_at_sigma_max": "1", "t_sigma_max": "s", "strain_rate_mean": "1/s",
    "sigma_max_direct": "Pa",
    "equilibrium_error": "1", "equilibrium_error_direct": "1",
    "E_kr_internal": "J", "E_kr_difference": "J", "E_dissipated": "J", "t_energy_eval": "s",
    "energy_drift": "1",
    "energy_estimator": "", "E_i_eps2": "J", "E_r_eps2": "J", "E_t_eps2": "J", "E_kr_eps2": "J",
    "E_kr_flux": "J", "E_kr_estimator_difference": "J", "E_kr_eps2_difference": "J",
    "E_kr_interface": "J", "E_kr_waves": "J",
    "E_kr_bond_failure": "J", "E_kr_friction": "J", "E_kr_kinetic": "J", "E_kr_elastic": "J",
    "E_kr_damping": "J", "E_kr_contacts": "J",
    "dispersion": "", "P1_error_shift": "1", "P1_error_corrected": "1",
    "window_start": "s", "window_length": "s", "transit": "s",
    "params": "SI (see ./shpb params)", "notes": "",
}

DOC = {
    "eps_i": "incident plateau strain magnitude at the gauge (mean over the central half of the pulse)",
    "t_i": "incident pulse duration: half-height width at the gauge",
    "E_i": "incident pulse energy EF c0 int eps^2 dt over its window (same for E_r, E_t)",
    "E_kr": "crushing energy: for a simulation the bar faces' work on the specimen (E_kr_interface), for a lab "
            "record E_i - (E_r + E_t) from the waves (E_kr_waves); energy_estimator says which",
    "eta": "crushing efficiency E_kr / E_i",
    "P1_max": "peak incident-face force: the recorded contact force (simulation) or from the waves (lab)",
    "P1_max_waves": "peak of P1 = -EF (eps_i + eps_r) at the face, dispersion-corrected",
    "sigma_max": "peak of sigma = (P1 + P2) / (2 A_SA) from the waves, during the analysis interval",
    "strain_at_sigma_max": "eps_SA = (u1 - u2) / l_SA at the time of sigma_max",
    "bond_utilisation_max": "largest utilisation of the failure criterion over the bonds at the snapshots before "
                            "the first failure (1 = failure; a lower bound: peaks between snapshots are missed)",
    "strain_rate_mean": "strain_at_sigma_max / (t_sigma_max - window_start - L_i/c0): from the incident window's "
                        "opening at the face (one rise time before the pulse's foot) to sigma_max; lab records also "
                        "give strain_rate_true_*_mean over a stated span (docs/lab-format.md)",
    "equilibrium_error": "mean |P1 - P2| / mean (P1 + P2)/2 where (P1 + P2)/2 > 20 % of its peak (0 = equilibrium)",
    "E_kr_internal": "specimen energy from the run's accounting (kinetic + elastic + dissipated in the "
                     "specimen + face contacts) when the wave windows close at the faces",
    "E_kr_difference": "E_kr - E_kr_internal",
    "energy_estimator": "how E_kr (and eta = E_kr/E_i) was computed: 'interface' (simulations: the work of the "
                        "bar faces on the specimen, int (P1 v1 - P2 v2) dt to t_energy_eval, from the recorded face "
                        "forces and positions), else from the waves, E_i - E_r - E_t with E_i, E_r, E_t from "
                        "'flux' (the chain's exact energy flux through the gauge links) or 'eps2' (EF c0 int "
                        "eps^2 dt: lab records and older files)",
    "E_kr_eps2": "E_kr from EF c0 int eps^2 dt (the continuous-bar formula), always computed",
    "E_kr_flux": "E_kr from the exact energy flux through the gauge links (None without gauge velocities)",
    "E_kr_interface": "the bar faces' work on the specimen, int (P1 v1 - P2 v2) dt up to t_energy_eval (simulations; "
                      "None for lab records): the crushing energy without the waves' ripple error",
    "E_kr_waves": "E_i - E_r - E_t from the gauge waves (flux, else eps2): the paper's estimator; its difference from "
                  "E_kr_interface is the bars' ripple left between gauge and face when the windows close",
    "E_kr_estimator_difference": "E_kr_flux - E_kr_eps2 (the continuous-bar formula's error on the chain)",
    "E_kr_eps2_difference": "E_kr_eps2 - E_kr_internal",
    "E_kr_bond_failure": "make-up of E_kr_internal: energy lost in bond failures (at t_energy_eval)",
    "E_kr_friction": "make-up of E_kr_internal: Coulomb friction work, grain-grain and grain-face together (the "
                     "run records one total)",
    "E_kr_kinetic": "make-up of E_kr_internal: the specimen's kinetic energy (its rigid translation included)",
    "E_kr_elastic": "make-up of E_kr_internal: elastic energy held in the specimen's contacts",
    "E_kr_damping": "make-up of E_kr_internal: viscous damping work",
    "E_kr_contacts": "make-up of E_kr_internal: elastic energy of the bar-face and striker contacts",
    "P1_error_shift": "rms (P1 waves - P1 recorded) / max P1 recorded, non-dispersive shift",
    "P1_error_corrected": "same with the dispersion correction named in 'dispersion'",
}


UNITS.update(_FUNITS)
DOC.update(_FDOC)


def summarize(result: Dict, analysis: Optional[Dict] = None) -> Dict:
    """The summary dict of a loaded result file (pass ``analysis`` to reuse one)."""
    a = analysis if analysis is not None else analyze(result)
    meta, en, pl, resp, ex = a["meta"], a["energies"], a["plateau"], a["response"], a["expected"]
    main = a["faces"][a["dispersion"]["method"]]
    mask = resp["mask"]
    d = a["direct"]
    fail = a["failures"] or {}
    inner = a["internal"]
    P1w = _max(main["P1"][mask])
    P2w = _max(main["P2"][mask])
    out = {
        "engine": meta["engine"], "engine_version": meta["engine_version"], "source": meta["source"],
        "kit_version": meta["kit_version"], "file": meta["path"],
        "c0": meta["c0"], "EF": meta["EF"],
        "eps_i": pl["eps_i"], "t_i": pl["t_i"],
        "eps_i_expected": ex.get("eps_i"), "t_i_expected": ex.get("t_i"), "E_striker": ex.get("E_striker"),
        "E_i": en["E_i"], "E_r": en["E_r"], "E_t": en["E_t"], "E_kr": en["E_kr"], "eta": en["eta"],
        "P1_max": _max(d["P1"]) if d else P1w, "P2_max": _max(d["P2"]) if d else P2w,
        "P1_max_waves": P1w, "P2_max_waves": P2w,
        "bonds": fail.get("bonds"), "broken_tensile": fail.get("broken_tensile"),
        "broken_shear": fail.get("broken_shear"),
        "bond_utilisation_max": a["bond_utilisation"]["max"] if a.get("bond_utilisation") else None,
        "t_bond_utilisation_max": a["bond_utilisation"]["time"] if a.get("bond_utilisation") else None,
        "sigma_max": resp["sigma_max"], "strain_at_sigma_max": resp["strain_at_sigma_max"],
        "t_sigma_max": resp["t_sigma_max"], "strain_rate_mean": resp["strain_rate_mean"],
        "sigma_max_direct": _max(d["stress_mean"][mask]) if d else None,
        "equilibrium_error": resp["equilibrium_error"],
        "equilibrium_error_direct": d["equilibrium_error"] if d else None,
        "E_kr_internal": inner["E_kr_internal"] if inner else None,
        "E_kr_difference": en["E_kr"] - inner["E_kr_internal"] if inner else None,
        "E_dissipated": inner["E_dissipated"] if inner else None,
        "t_energy_eval": inner["t_eval"] if inner else None,
        "energy_drift": inner.get("total_drift") if inner else None,
        "energy_estimator": en.get("estimator", "eps2"),
        "E_i_eps2": (en.get("eps2") or en)["E_i"], "E_r_eps2": (en.get("eps2") or en)["E_r"],
        "E_t_eps2": (en.get("eps2") or en)["E_t"], "E_kr_eps2": (en.get("eps2") or en)["E_kr"],
        "E_kr_flux": en["flux"]["E_kr"] if en.get("flux") else None,
        "E_kr_interface": en.get("interface"),
        "E_kr_waves": en.get("waves_E_kr", en["E_kr"]),
        "E_kr_estimator_difference": (en["flux"]["E_kr"] - en["eps2"]["E_kr"]) if en.get("flux") else None,
        "E_kr_eps2_difference": ((en.get("eps2") or en)["E_kr"] - inner["E_kr_internal"]) if inner else None,
        **make_up(inner),
        "dispersion": a["dispersion"]["method"],
        "P1_error_shift": a["comparison"].get("shift", {}).get("P1_rms_error"),
        "P1_error_corrected": a["comparison"].get(a["dispersion"]["method"], {}).get("P1_rms_error"),
        "window_start": a["windows"].incident[0], "window_length": a["windows"].length,
        "transit": a["windows"].transit,
        "params": meta["params"],
        "notes": [a["dispersion"]["note"]] + list(a["windows"].notes)
                 + ([f"energy terms missing from the file (counted 0): {', '.join(inner['missing'])}"]
                    if inner and inner["missing"] else []),
    }
    drift = inner.get("total_drift_J") if inner else None
    if drift is not None and abs(drift) > 0.1 * abs(en["E_kr"]):
        out["notes"].append(f"the run's total energy drifts by {drift:.3g} J over the run, not small against "
                            f"E_kr = {en['E_kr']:.3g} J: read E_kr - E_kr_internal with that in mind")
    if meta["source"] == "lab":   # faces, peaks, noise, rate over a span: postprocess/lab/response.py
        from .lab.response import lab_summary
        out.update(lab_summary(result, a, UNITS))
    if meta["source"] != "lab":   # the fracture pattern (postprocess/fracture.py)
        out.update(scalars(pattern(result)))
    out = {k: _clean(v) for k, v in out.items()}
    out["units"] = {k: UNITS[k] for k in out}
    return out


MAKE_UP = {"E_kr_bond_failure": "bond_failure_loss", "E_kr_friction": "friction_work",
           "E_kr_kinetic": "kinetic_specimen", "E_kr_elastic": "elastic_specimen", "E_kr_damping": "damping_work",
           "E_kr_contacts": "elastic_contacts"}


def make_up(inner: Optional[Dict]) -> Dict:
    """The parts of E_kr_internal [J] (postprocess.specimen.internal_energy) under the summary's names;
    None for lab records or a term the file lacks.  Friction is one total: the run does not record
    grain-grain and grain-face friction apart."""
    parts = (inner or {}).get("parts") or {}
    return {k: parts.get(v) for k, v in MAKE_UP.items()}


def make_up_text(s: Dict) -> str:
    """'bond failure 25 %, friction 56 %, ...' of a summary (or an ensemble's K_mean), or ''."""
    def g(k):
        return s.get(k) if s.get(k) is not None else s.get(k + "_mean")
    tot = g("E_kr_internal")
    if not tot:
        return ""
    names = {"E_kr_bond_failure": "bond failure", "E_kr_friction": "friction (grain-grain + grain-face)",
             "E_kr_kinetic": "kinetic", "E_kr_elastic": "elastic", "E_kr_damping": "damping",
             "E_kr_contacts": "face contacts"}
    return ", ".join(f"{n} {g(k) * 1e3:.3g} mJ ({100 * g(k) / tot:.0f} %)" for k, n in names.items()
                     if g(k) is not None and (abs(g(k)) > 1e-4 * abs(tot)))


def _max(x) -> Optional[float]:
    x = np.asarray(x, dtype=float)
    return float(np.max(x)) if x.size else None


def _clean(v):
    """JSON-safe: numpy scalars to Python, NaN/inf to None."""
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v
