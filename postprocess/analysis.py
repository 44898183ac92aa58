"""One analysis of one result file: the waves, the faces, the specimen and the energies.

:func:`analyze` is the single place where the pieces of :mod:`postprocess.waves` and
:mod:`postprocess.specimen` are put together; the summary, the figures, the report and the
exports all read its output (a plain dict of numbers and numpy arrays), so every number the kit
prints is computed once, one way.
"""
from __future__ import annotations

import math
from typing import Dict, Optional

import numpy as np

from . import specimen as S
from . import waves as W
from .schema import MODE_NAMES
from .waves import AnalysisError


def analyze(result: Dict, dispersion: str = "auto", start: Optional[float] = None,
            length: Optional[float] = None, fraction: float = W.DEFAULT_FRACTION) -> Dict:
    """Analyse a loaded result (:func:`postprocess.schema.read_result`).

    ``dispersion``: "auto" (chain for simulations, Pochhammer-Chree for lab records when
    available, else the plain shift), "shift", "chain" or "pochhammer".  ``start`` [s] overrides
    the detected start of the incident window at its gauge (default: detected, or the manual
    ``incident_start`` a lab record was imported with), ``length`` [s] the window length,
    ``fraction`` is the pulse-detection threshold (share of the peak magnitude).

    Keys of the returned dict (SI units): meta, t, dt, gauge (incident/transmitted raw),
    windows, pulses (incident/reflected/transmitted at the gauges), energies, plateau,
    dispersion (method, note), faces (per method: the pulses at the faces and P1, P2), response
    (main method: v1, v2, u1, u2, eps, rates, strains, stresses, ratio, interval), direct
    (simulation only: P1, P2, eps from the face positions), comparison (wave vs direct P1, P2 per
    method), internal (the run's own energy accounting), failures, bond_utilisation (largest
    utilisation of the failure criterion at the snapshots, :func:`postprocess.specimen.bond_utilisation`)."""
    geom = result["geometry"]
    c0 = float(geom["c0"])
    EF = float(geom["bar_EF"])
    L_i = float(geom["incident_gauge_to_face"])
    L_t = float(geom["transmitted_gauge_to_face"])
    l_SA = float(geom["specimen_length"])
    A_SA = float(geom["specimen_area"])
    for name in ("time", "bars/incident_gauge_strain", "bars/transmitted_gauge_strain", "interface/P1",
                 "interface/P2", "bars/incident_face_x", "bars/transmitted_face_x"):
        if name in result:
            _finite(result, name)
    # the gauge links' velocities (simulations that record them): the exact energy flux of the chain
    vel = [k for k in (W.GAUGE_VELOCITY["incident"], W.GAUGE_VELOCITY["transmitted"]) if k in result]
    use_flux = len(vel) == 2 and result["attrs"].get("source") != "lab"
    extra = [result[k] for k in vel] if use_flux else []
    for k in vel if use_flux else []:
        _finite(result, k)
    t, dt, sigs = W.uniform_time(result["time"], result["bars/incident_gauge_strain"],
                                 result["bars/transmitted_gauge_strain"], *extra)
    g_i, g_t = sigs[0], sigs[1]
    v_i, v_t = (sigs[2], sigs[3]) if use_flux else (None, None)
    span = float(t[-1] - t[0])
    if length is not None and not (math.isfinite(length) and 4 * dt <= length <= span):
        raise AnalysisError(f"--window {length!r} is not allowed: expected a window length from 4 samples "
                            f"({4 * dt:.4g} s) to the record's length ({span:.4g} s)")
    if start is not None and not (math.isfinite(start) and float(t[0]) <= start < float(t[-1])):
        raise AnalysisError(f"--pulse-start {start!r} is not allowed: expected a time within the record "
                            f"({float(t[0]):.4g} s to {float(t[-1]):.4g} s)")
    if start is None and geom.get("incident_start_source") == "manual" and "incident_start" in geom:
        start = float(geom["incident_start"])   # a manual start given when the lab record was imported
    if result["attrs"].get("source") == "lab":   # manual starts, bar lengths: postprocess/lab/windows.py
        from .lab.windows import lab_separate, lab_windows
        win = lab_windows(t, g_i, g_t, geom, start=start, length=length, fraction=fraction)
        inc, ref, tr = lab_separate(t, g_i, g_t, win, geom)
    else:
        win = W.find_windows(t, g_i, g_t, c0, L_i, L_t, start=start, length=length, fraction=fraction)
        inc, ref, tr = W.separate(t, g_i, g_t, win)

    eps2 = dict(zip(("E_i", "E_r", "E_t"), (W.pulse_energy(x, dt, EF, c0) for x in (inc, ref, tr))))
    eps2["E_kr"] = eps2["E_i"] - (eps2["E_r"] + eps2["E_t"])
    if use_flux:   # exact for the discrete chain: the power -EF eps v through each gauge link, same windows
        flux = W.flux_energies(g_i, g_t, v_i, v_t, win, dt, EF)
        E_i, E_r, E_t, E_kr = (flux[k] for k in ("E_i", "E_r", "E_t", "E_kr"))
        estimator = "flux"
    else:
        flux = None
        E_i, E_r, E_t, E_kr = (eps2[k] for k in ("E_i", "E_r", "E_t", "E_kr"))
        estimator = "eps2"
    eps_i, t_i, (ta, tb) = W.plateau(t, inc)

    params = result.get("params", {})
    expected = _expected(params, geom, c0, EF)

    if dispersion == "auto":
        method, note = W.default_method(geom)
    else:
        method, note = dispersion, {"shift": "non-dispersive shift (as requested)",
                                    "chain": "exact discrete-chain dispersion (as requested)",
                                    "pochhammer": "Pochhammer-Chree dispersion correction (as requested)"
                                    }.get(dispersion, "")
    # the interval during which the faces see counted waves only
    tf0 = win.incident[0] + L_i / c0
    tf1 = min(tf0 + win.length, win.reflected[1] - L_i / c0, win.transmitted[1] - L_t / c0)
    interval = (t >= tf0) & (t < tf1)
    # Causality: nothing reaches a face before the incident front (tf0).  With dispersion, the
    # only content carried there is the incident's slow tail that lies in the reflected window
    # (one gauge cannot tell it from the reflected wave) carried the wrong way; it is set to 0.
    causal = t >= tf0

    faces = {}
    for m in dict.fromkeys(["shift", method]):
        prop = W.make_propagator(m, geom)
        fi, fr, ft = (np.where(causal, x, 0.0) for x in W.to_faces(inc, ref, tr, dt, L_i, L_t, prop))
        P1, P2 = S.face_forces(fi, fr, ft, EF)
        faces[m] = {"incident": fi, "reflected": fr, "transmitted": ft, "P1": P1, "P2": P2}
    main = faces[method]

    v1, v2, u1, u2 = S.face_motion(main["incident"], main["reflected"], main["transmitted"], dt, c0)
    rates = S.strain_rates(main["incident"], main["reflected"], main["transmitted"], c0, l_SA)
    strains = S.strains(rates, dt)
    stresses = S.stresses(main["P1"], main["P2"], A_SA)
    eps = (u1 - u2) / l_SA
    response = {"v1": v1, "v2": v2, "u1": u1, "u2": u2, "eps": eps, "deformation": u1 - u2,
                "rates": rates, "strains": strains, "stresses": stresses,
                "ratio": S.equilibrium_ratio(main["P1"], main["P2"]), "interval": (tf0, tf1),
                "mask": interval}
    f_floor = 1e-6 * EF * eps_i      # forces below this are numerical zeros
    sig = stresses[S.STRESS_MEAN]
    i_in = np.flatnonzero(interval)
    k = int(i_in[np.argmax(sig[i_in])]) if i_in.size else int(np.argmax(sig))
    t_smax = float(t[k])
    response.update(sigma_max=float(sig[k]), t_sigma_max=t_smax, strain_at_sigma_max=float(eps[k]),
                    strain_rate_mean=(float(eps[k]) / (t_smax - tf0) if t_smax > tf0 else None),
                    equilibrium_error=S.equilibrium_error(main["P1"][interval], main["P2"][interval], floor=f_floor))

    direct = None
    comparison = {}
    if "interface/P1" in result and "interface/P2" in result:
        _, _, (d1, d2) = W.uniform_time(result["time"], result["interface/P1"], result["interface/P2"])
        direct = {"P1": d1, "P2": d2}
        if "bars/incident_face_x" in result and "bars/transmitted_face_x" in result:
            _, _, (xi, xt) = W.uniform_time(result["time"], result["bars/incident_face_x"],
                                            result["bars/transmitted_face_x"])
            direct["eps"] = S.direct_strain(xi, xt, l_SA)
            direct["x1"], direct["x2"] = xi, xt
        direct["stress_mean"] = (d1 + d2) / (2.0 * A_SA)
        direct["equilibrium_error"] = S.equilibrium_error(d1[interval], d2[interval], floor=f_floor)
        ref_scale = max(float(np.max(np.abs(d1[interval]))) if i_in.size else 0.0, 1e-300)
        for m, f in faces.items():
            comparison[m] = {
                "P1_rms_error": _rms(f["P1"][interval] - d1[interval]) / ref_scale,
                "P2_rms_error": _rms(f["P2"][interval] - d2[interval]) / ref_scale,
                "P1_max_error": float(np.max(np.abs(f["P1"][interval] - d1[interval]))) / ref_scale,
                "P2_max_error": float(np.max(np.abs(f["P2"][interval] - d2[interval]))) / ref_scale,
            }

    energy = {k: result[k] for k in result if isinstance(k, str) and k.startswith("energy/")}
    internal = S.internal_energy(energy, tf1) if energy else None
    # simulations: the faces' work on the specimen (recorded face forces and positions) is the
    # crushing energy itself; the waves' E_i - E_r - E_t also count the bars' ripple left between
    # gauge and face when the windows close (docs/model.md, "The crushing energy's estimators")
    if direct is not None and "x1" in direct and result["attrs"].get("source") != "lab":
        interface = S.interface_work(direct["P1"], direct["P2"], direct["x1"], direct["x2"], dt, tf1, t0=float(t[0]))
        waves_E_kr = E_kr
        E_kr, estimator = interface, "interface"
    else:
        interface, waves_E_kr = None, E_kr

    failures = _failures(result)
    bonds = S.bond_utilisation(result)

    return {
        "meta": {"path": result.get("path"), "source": result["attrs"].get("source"),
                 "engine": result["attrs"].get("engine"), "engine_version": result["attrs"].get("engine_version"),
                 "kit_version": result["attrs"].get("kit_version"), "params": params, "geometry": geom,
                 "run": result.get("run", {}), "c0": c0, "EF": EF, "L_i": L_i, "L_t": L_t,
                 "l_SA": l_SA, "A_SA": A_SA},
        "t": t, "dt": dt, "gauge": {"incident": g_i, "transmitted": g_t},
        "windows": win,
        "pulses": {"incident": inc, "reflected": ref, "transmitted": tr},
        "energies": {"E_i": E_i, "E_r": E_r, "E_t": E_t, "E_kr": E_kr, "eta": E_kr / E_i if E_i > 0 else None,
                     "estimator": estimator, "eps2": eps2, "flux": flux, "interface": interface,
                     "waves_E_kr": waves_E_kr},
        "plateau": {"eps_i": eps_i, "t_i": t_i, "t_half": (ta, tb)},
        "expected": expected,
        "dispersion": {"method": method, "note": note},
        "faces": faces, "response": response, "direct": direct, "comparison": comparison,
        "internal": internal, "failures": failures, "bond_utilisation": bonds,
    }


def _finite(result, name: str) -> None:
    """AnalysisError naming the dataset if it holds NaN or inf (a signal cannot be analysed then)."""
    x = np.asarray(result[name], dtype=float)
    bad = ~np.isfinite(x)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        kinds = " and ".join(k for k, m in (("NaN", np.isnan(x)), ("inf", np.isinf(x))) if m.any())
        raise W.AnalysisError(f"/{name} holds {kinds} at {int(bad.sum())} of {x.size} samples (first at sample "
                              f"{i}): not a signal the analysis can use")


def _rms(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(math.sqrt(np.mean(x * x))) if x.size else float("nan")


def _expected(params: Dict, geom: Dict, c0: float, EF: float) -> Dict:
    """The control quantities of the paper's eqs 38-40 (docs/model.md) when the file gives what they need."""
    out = {}

    def num(v):
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None
    v0 = num(params.get("v0"))
    a = num(geom.get("element_length"))
    ns = num(geom.get("striker_elements"))
    if a is not None and ns is not None:
        out["t_i"] = 2.0 * float(ns) * float(a) / c0
    elif num(params.get("striker_length")) is not None:
        out["t_i"] = 2.0 * num(params["striker_length"]) / c0
    if v0 is not None:
        out["eps_i"] = float(v0) / (2.0 * c0)
        ms = num(geom.get("striker_mass"))
        if ms is not None:
            out["E_striker"] = 0.5 * float(ms) * float(v0) ** 2
    return out


def _failures(result: Dict) -> Optional[Dict]:
    """Counts of bonds and failures by mode (None for lab records)."""
    if "geometry/bond_pairs" not in result and "failures/mode" not in result:
        return None
    out = {"bonds": int(len(result["geometry/bond_pairs"])) if "geometry/bond_pairs" in result else None}
    mode = np.asarray(result.get("failures/mode", np.zeros(0, int)))
    for i, name in enumerate(MODE_NAMES):
        out["broken_" + name] = int(np.sum(mode == i))
    return out
