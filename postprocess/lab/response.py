"""What ``./shpb summary`` adds for a lab record: the stresses of each face, their peaks (raw and,
when asked for, smoothed), the noise of each channel and the strain rate over a stated span.

:func:`postprocess.summary.summarize` calls :func:`lab_summary` for lab records; every number
comes from the one analysis (:func:`postprocess.analysis.analyze`) and carries its unit.  Names
say the face, not "1/2/3-wave" alone (tools disagree on those names; docs/lab-format.md §8):

* ``sigma_back_face`` = P2/A_SA (the transmitted wave alone, "1-wave" in HopPyBar),
* ``sigma_front_face`` = P1/A_SA (incident + reflected, HopPyBar's "2-wave"),
* ``sigma_mean_faces`` = (P1 + P2)/(2 A_SA) (all three waves, "3-wave"; the summary's sigma_max).

The strain rate averaged over a span, as labs quote it: the true strain rate of the reflected
wave alone (eps_dot = 2 c0 eps_r / l_SA, engineering, turned true: eps_dot / (1 - eps)) and of
all three waves, averaged over the samples from where the matching true strain first reaches the
span's start to where it first reaches its end (``rate_span_strain_*``, default 1 % to 3 %), or
over a time span at the specimen faces (``rate_span_time_*``).
"""
from __future__ import annotations

import json
import math
from typing import Dict, List, Mapping, Optional, Tuple

import numpy as np

from .. import specimen as S

UNITS = {
    "sigma_back_face_max": "Pa", "sigma_front_face_max": "Pa", "sigma_mean_faces_max": "Pa",
    "t_sigma_back_face_max": "s", "t_sigma_front_face_max": "s", "t_sigma_mean_faces_max": "s",
    "sigma_back_face_max_smoothed": "Pa", "sigma_front_face_max_smoothed": "Pa",
    "sigma_mean_faces_max_smoothed": "Pa", "peak_smoothing": "s",
    "noise_rms_incident_gauge": "1", "noise_rms_transmitted_gauge": "1",
    "noise_sigma_back_face": "Pa", "noise_sigma_front_face": "Pa",
    "strain_rate_true_reflected_mean": "1/s", "strain_rate_true_3wave_mean": "1/s",
    "strain_rate_true_reflected_max": "1/s", "rate_span": "see rate_span_units", "rate_span_units": "",
    "rate_span_kind": "", "window_limit": "", "incident_gauge_to_face_source": "",
    "transmitted_gauge_to_face_source": "", "reflected_window_start": "s", "transmitted_window_start": "s",
}

FACES = {"back_face": S.STRESS_BACK, "front_face": S.STRESS_FRONT, "mean_faces": S.STRESS_MEAN}


def moving_average(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average over n samples (n odd >= 1); the ends average what is there."""
    x = np.asarray(x, dtype=float)
    if n <= 1 or x.size == 0:
        return x.copy()
    k = n // 2
    c = np.concatenate([[0.0], np.cumsum(x)])
    i = np.arange(x.size)
    lo = np.maximum(i - k, 0)
    hi = np.minimum(i + k + 1, x.size)
    return (c[hi] - c[lo]) / (hi - lo)


def _peak(x: np.ndarray, t: np.ndarray, mask: np.ndarray) -> Tuple[Optional[float], Optional[float]]:
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return None, None
    k = int(idx[np.argmax(x[idx])])
    return float(x[k]), float(t[k])


def span_mean(rate: np.ndarray, strain: np.ndarray, t: np.ndarray, mask: np.ndarray, kind: str,
              span: Tuple[float, float]) -> Optional[float]:
    """Mean of ``rate`` over the span: samples from the first reaching of span[0] by ``strain`` to
    the first reaching of span[1] (kind "strain"), or with t in [span[0], span[1]) (kind "time");
    only samples of the analysis interval ``mask``.  None when the span is not reached."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return None
    if kind == "time":
        sel = idx[(t[idx] >= span[0]) & (t[idx] < span[1])]
        return float(np.mean(rate[sel])) if sel.size else None
    s = strain[idx]
    a = np.flatnonzero(s >= span[0])
    b = np.flatnonzero(s >= span[1])
    if a.size == 0 or b.size == 0 or b[0] <= a[0]:
        return None
    return float(np.mean(rate[idx[a[0]:b[0]]]))


DEFAULT_SPAN_FRACTIONS = (0.25, 0.75)   # default span: this share of the true strain at the three-wave peak


def _span(geom: Mapping, strain_at_peak: Optional[float]) -> Tuple[str, Tuple[float, float], str]:
    """(kind "strain" or "time", span, description).  Without a span in the file (import-lab
    --rate-span/--rate-span-time) or on the command line (summary --rate-span ...): true strain
    from 25 % to 75 % of the true strain at the three-wave stress peak, a span every specimen
    that reaches a peak passes through (a brittle one never reaches 1-3 %)."""
    if "rate_span_time_start" in geom:
        return "time", (float(geom["rate_span_time_start"]), float(geom["rate_span_time_end"])), \
            "time at the specimen faces"
    if "rate_span_strain_start" in geom:
        return "strain", (float(geom["rate_span_strain_start"]), float(geom["rate_span_strain_end"])), "true strain"
    e = -math.log1p(-strain_at_peak) if strain_at_peak is not None and 0 < strain_at_peak < 1 else None
    if e is None:
        return "strain", (math.nan, math.nan), "true strain (no span: the strain at the peak is not positive)"
    a, b = DEFAULT_SPAN_FRACTIONS
    return "strain", (a * e, b * e), (f"true strain, {a * 100:g}-{b * 100:g} % of the true strain at the three-wave "
                                      "peak stress (the default)")


def lab_summary(result: Mapping, a: Mapping, units: Optional[Dict[str, str]] = None) -> Dict[str, object]:
    """The lab keys of the summary (module docstring); ``units`` (the summary's unit table) gets
    the units of the new keys."""
    if units is not None:
        for k, v in UNITS.items():
            units.setdefault(k, v)
    geom = result["geometry"]
    t, dt = a["t"], float(a["dt"])
    resp = a["response"]
    mask = resp["mask"]
    meta = a["meta"]
    out: Dict[str, object] = {}
    notes: List[str] = []
    smooth = geom.get("peak_smoothing")
    n_s = max(1, int(round(float(smooth) / dt)) | 1) if smooth else 1
    for name, formula in FACES.items():
        x = resp["stresses"][formula]
        out[f"sigma_{name}_max"], out[f"t_sigma_{name}_max"] = _peak(x, t, mask)
        out[f"sigma_{name}_max_smoothed"] = _peak(moving_average(x, n_s), t, mask)[0] if smooth else None
    out["peak_smoothing"] = float(smooth) if smooth else None
    if smooth:
        notes.append(f"*_max_smoothed: peaks of the stresses after a centred moving average over {n_s} samples "
                     f"({n_s * dt * 1e6:.3g} us, --peak-smoothing); *_max are the raw peaks")
    # noise: RMS about the mean of each bar's (averaged) gauge signal over the baseline window
    try:
        prov = json.loads(result["attrs"].get("lab") or "{}")
    except (TypeError, ValueError):
        prov = {}
    w = (prov.get("baseline") or {}).get("window")
    g = a["gauge"]
    if w:
        base = (t >= w[0]) & (t <= w[1])
    else:
        base = np.zeros(t.shape, bool)
        base[:max(16, t.size // 20)] = True
    for bar in ("incident", "transmitted"):
        x = g[bar][base]
        out[f"noise_rms_{bar}_gauge"] = float(np.sqrt(np.mean((x - x.mean()) ** 2))) if x.size else None
    k = meta["EF"] / meta["A_SA"]
    ni, nt = out["noise_rms_incident_gauge"], out["noise_rms_transmitted_gauge"]
    out["noise_sigma_back_face"] = k * nt if nt is not None else None
    out["noise_sigma_front_face"] = k * ni * math.sqrt(2.0) if ni is not None else None   # incident + reflected
    # strain rates over the stated span
    kind, span, described = _span(geom, resp.get("strain_at_sigma_max"))
    rates, strains = resp["rates"], resp["strains"]
    e_r = strains[S.RATE_R]
    e_3 = resp["eps"]
    with np.errstate(divide="ignore", invalid="ignore"):
        true_r = np.where(e_r < 1, -np.log1p(-np.minimum(e_r, 1 - 1e-12)), np.nan)
        true_3 = np.where(e_3 < 1, -np.log1p(-np.minimum(e_3, 1 - 1e-12)), np.nan)
        rate_r = rates[S.RATE_R] / (1.0 - e_r)
        rate_3 = rates[S.RATE_3] / (1.0 - e_3)
    out["strain_rate_true_reflected_mean"] = span_mean(rate_r, true_r, t, mask, kind, span)
    out["strain_rate_true_3wave_mean"] = span_mean(rate_3, true_3, t, mask, kind, span)
    idx = np.flatnonzero(mask)
    out["strain_rate_true_reflected_max"] = float(np.max(rate_r[idx])) if idx.size else None
    out["rate_span"] = list(span)
    out["rate_span_kind"] = described
    out["rate_span_units"] = "1" if kind == "strain" else "s"
    if out["strain_rate_true_reflected_mean"] is None:
        notes.append(f"strain_rate_true_reflected_mean: the span {span[0]:g} .. {span[1]:g} "
                     f"({out['rate_span_kind']}) is not reached in the analysis interval")
    notes.append("strain rates: strain_rate_true_reflected_mean and strain_rate_true_3wave_mean are the means over "
                 f"rate_span ({span[0]:.4g} .. {span[1]:.4g}, {described}), the rates labs quote; strain_rate_mean "
                 "is the strain at the peak over the time from the window's opening to the peak, an average from "
                 "before loading (lower)")
    win = a["windows"]
    out["reflected_window_start"] = float(win.reflected[0])
    out["transmitted_window_start"] = float(win.transmitted[0])
    out["window_limit"] = next((n for n in win.notes if n.startswith("window length")), "")
    # what the import found that a reader of the numbers must know: distances from the timing,
    # flipped signs, WARNINGs (the import printed them; the file keeps them in its provenance)
    for k in ("incident_gauge_to_face_source", "transmitted_gauge_to_face_source"):
        out[k] = geom.get(k, "given")
    keep = [n for n in (prov.get("notes") or []) if n.startswith("WARNING") or "from the pulse timing" in n
            or "multiplied by -1" in n]
    out["lab_notes"] = [f"import: {n}" for n in keep] + notes
    if units is not None:
        units.setdefault("lab_notes", "")
    return out
