"""The analysis windows of a lab record: manual pulse starts, the window length from the bars.

:func:`postprocess.analysis.analyze` calls :func:`lab_windows` and :func:`lab_separate` for lab
records (``source = "lab"``) instead of :func:`postprocess.waves.find_windows` and
:func:`postprocess.waves.separate`; they return the same :class:`postprocess.waves.Windows`.
What changes (docs/lab-format.md §4):

* The incident window starts where :func:`postprocess.waves.pulse_start` puts it (the same
  threshold, ``--threshold``, as everywhere in the kit), or at a manual ``incident_start``.
* A manual ``reflected_start`` / ``transmitted_start`` (``/geometry`` attribute with source
  "manual") takes effect: that pulse's window starts there at its gauge, and the pulse is moved
  so that this start lands where the geometry puts it (incident start + 2 L_i/c0, incident start
  + (L_i + L_t)/c0): the alignment labs do by hand.  Without one, the windows are dead-reckoned
  from the geometry exactly as for simulations.
* The window length is the smallest of the limits the bars set, each named in a note:
  2 L_i/c0 (the reflected wave reaches the incident gauge); 2 (L_bar,i - L_i)/c0 when the
  incident bar's length is known (the reflected wave comes back from the impact end);
  2 (L_bar,t - L_t)/c0 when the transmitted bar's length is known (the far-end reflection comes
  back to the transmitted gauge), else 2 L_t/c0 (a gauge at mid-bar, the cautious guess).
"""
from __future__ import annotations

from typing import Dict, List, Mapping, Optional, Tuple

import numpy as np

from .. import waves as W

STARTS = ("incident", "reflected", "transmitted")


def window_limits(geom: Mapping) -> List[Tuple[float, str]]:
    """[(length [s], what sets it)] of every limit the bars set on the window length."""
    c0 = float(geom["c0"])
    L_i = float(geom["incident_gauge_to_face"])
    L_t = float(geom["transmitted_gauge_to_face"])
    out = [(2.0 * L_i / c0, "2 L_i/c0: the reflected wave reaches the incident gauge")]
    Lb_i = geom.get("incident_bar_length")
    if Lb_i is not None:
        out.append((2.0 * (float(Lb_i) - L_i) / c0,
                    "2 (L_bar,i - L_i)/c0: the reflected wave comes back from the incident bar's impact end"))
    Lb_t = geom.get("transmitted_bar_length")
    if Lb_t is not None:
        out.append((2.0 * (float(Lb_t) - L_t) / c0,
                    "2 (L_bar,t - L_t)/c0: the far-end reflection comes back to the transmitted gauge"))
    else:
        out.append((2.0 * L_t / c0, "2 L_t/c0: transmitted bar length unknown, taken as twice the gauge "
                                    "distance (give --transmitted-bar-length)"))
    return out


def window_length(geom: Mapping) -> Tuple[float, str]:
    """(the window length [s], a note saying which limit set it and what the others are)."""
    lim = window_limits(geom)
    T, why = min(lim)
    others = "; ".join(f"{x * 1e6:.2f} us ({w.split(':')[0]})" for x, w in lim if w != why)
    return T, f"window length {T * 1e6:.2f} us set by {why}" + (f" (other limits: {others})" if others else "")


def manual_starts(geom: Mapping) -> Dict[str, float]:
    return {k: float(geom[f"{k}_start"]) for k in STARTS
            if geom.get(f"{k}_start_source") == "manual" and f"{k}_start" in geom}


TENSILE_LEVEL = 0.15      # a transmitted-gauge reading above this share of its compressive peak: a second arrival
COMPRESSIVE_LEVEL = 0.2   # ... and the last reading below minus this share: where the pulse was still there


def second_arrival(t: np.ndarray, g_t: np.ndarray, sl: Tuple[int, int],
                   pulse_duration: Optional[float] = None) -> Optional[Tuple[float, float, float, str]]:
    """The transmitted bar's far-end reflection inside the transmitted window ``sl`` (samples):
    (bound, tensile time, last compressive time [s], how the bound was set) or None.

    A specimen between the bars only pushes, so the transmitted pulse is compressive; a
    tensile reading above TENSILE_LEVEL of its compressive peak (and 8 times the baseline noise)
    that lasts half the transmitted front's rise time is the free far end's reflection, inverted.  When the transmitted pulse lasted (between its
    half-peak crossings) as long as the incident pulse (``pulse_duration``, less one rise time),
    it had ended before the reflection came: the window closes at the reflection's foot (the
    last reading below 3 % of the peak before the tension).  Otherwise (a shorter compression,
    or no incident duration known) the reflection may have come while the pulse lasted, its
    front cancelling the compression before it turns the gauge tensile: the window closes one
    rise time (the transmitted front's, foot to 90 % of its peak) before the last reading still
    below -COMPRESSIVE_LEVEL of the peak (conservative: a brittle specimen's unloading tail is
    cut)."""
    a, b = sl
    x = np.asarray(g_t[a:b], dtype=float)
    if x.size < 4:
        return None
    peak = float(-x.min())
    n0 = max(16, g_t.size // 20)
    noise = 1.4826 * float(np.median(np.abs(g_t[:n0] - np.median(g_t[:n0]))))
    if not peak > 8.0 * noise or peak <= 0:
        return None
    k_peak = int(np.argmin(x))
    # the transmitted front's rise: foot (3 % of the peak) to the first reading of 90 % of it
    i90 = int(np.flatnonzero(x <= -0.9 * peak)[0])
    below = np.flatnonzero(-x[:i90] < 0.03 * peak)
    foot = int(below[-1]) + 1 if below.size else 0
    rise = i90 - foot
    # tension that lasts half a rise time (a reflected front does; a pulse's dispersive ringing
    # swings back sooner)
    over = x[k_peak:] > max(TENSILE_LEVEL * peak, 8.0 * noise)
    need = max(2, rise // 2)
    if over.sum() < need:
        return None
    run = np.convolve(over.astype(np.int32), np.ones(need, np.int32), mode="valid")
    ok = np.flatnonzero(run == need)
    if not ok.size:
        return None
    p = k_peak + int(ok[0])
    comp = np.flatnonzero(x[:p] < -COMPRESSIVE_LEVEL * peak)
    if not comp.size:
        return None
    last = int(comp[-1])
    dt = float(t[1] - t[0])
    half = np.flatnonzero(x[:p] <= -0.5 * peak)
    width = (int(half[-1]) - int(half[0])) * dt if half.size else 0.0
    if pulse_duration is not None and width >= float(pulse_duration) - rise * dt:
        quiet = np.flatnonzero(x[:p] < 0.03 * peak)
        bound = a + int(quiet[-1]) + 1 if quiet.size else a + p
        how = "the reflection's foot (the transmitted pulse had ended: it lasted as long as the incident one)"
    else:
        bound = a + max(last - rise, i90 + 1)
        how = ("one rise time before the last compression (the reflection may have come while the pulse lasted: it "
               "was shorter than the incident one)")
    return float(t[0] + bound * dt), float(t[a + p]), float(t[a + last]), how


def lab_windows(t: np.ndarray, g_i: np.ndarray, g_t: np.ndarray, geom: Mapping, start: Optional[float] = None,
                length: Optional[float] = None, fraction: float = W.DEFAULT_FRACTION,
                _bounded: Optional[str] = None) -> W.Windows:
    """The windows of a lab record (module docstring); ``t`` uniform.  ``start``/``length``
    [s] override the incident start and the window length (the summary's --pulse-start,
    --window).  A second arrival on the transmitted gauge inside the window (the far-end
    reflection, :func:`second_arrival`) closes the window before it, said in the notes; with
    --window given it is only warned about."""
    given_length = length is not None and _bounded is None
    c0 = float(geom["c0"])
    L_i = float(geom["incident_gauge_to_face"])
    L_t = float(geom["transmitted_gauge_to_face"])
    manual = manual_starts(geom)
    if fraction == W.DEFAULT_FRACTION and "pulse_threshold" in geom:
        fraction = float(geom["pulse_threshold"])     # the import's --threshold, unless the summary overrides it
    if start is None and "incident" in manual:
        start = manual["incident"]
    notes: List[str] = []
    if length is None:
        length, note = window_length(geom)
        notes.append(note)
    elif _bounded is not None:
        notes.append(_bounded)
    else:
        notes.append(f"window length {float(length) * 1e6:.2f} us as given (--window)")
    w = W.find_windows(t, g_i, g_t, c0, L_i, L_t, start=start, length=length, fraction=fraction)
    n = t.size
    dt = float(t[1] - t[0])
    nT = int(round(w.length / dt))
    sl = dict(w.slices)
    for k in ("reflected", "transmitted"):
        if k not in manual:
            continue
        a = int(round((manual[k] - t[0]) / dt))
        if not 0 <= a < n:
            raise W.AnalysisError(f"the manual {k}_start {manual[k]!r} s is outside the record "
                                  f"({t[0]!r} .. {t[-1]!r} s)")
        b = a + nT
        if b > n:
            notes.append(f"{k} window clipped by the end of the record ({(b - n) * dt * 1e6:.1f} us short)")
            b = n
        geo = sl[k][0]
        notes.append(f"{k} window from the manual {k}_start {manual[k] * 1e6:.3f} us, moved by "
                     f"{(geo - a) * dt * 1e6:+.3f} us onto its geometric place")
        sl[k] = (a, b)
    if _bounded is None:
        hit = second_arrival(t, g_t, sl["transmitted"], geom.get("incident_duration"))
        if hit is not None:
            bound, t_pos, t_last, how = hit
            new = (int(round((bound - t[0]) / dt)) - sl["transmitted"][0]) * dt - (w.transit if "transmitted" not in
                                                                                 manual else 0.0)
            what = (f"a second arrival at the transmitted gauge (the transmitted bar's far-end reflection: tension "
                    f"at {t_pos * 1e6:.2f} us, which a specimen cannot give; compression last at {t_last * 1e6:.2f} us)")
            if given_length:
                notes.append(f"WARNING: the window (--window) holds {what}; a window ending before "
                             f"{bound * 1e6:.2f} us at the transmitted gauge ({new * 1e6:.2f} us long) would not")
            elif new < w.length:
                if new <= 0:
                    raise W.AnalysisError(f"the transmitted window holds {what}, before the pulse could be "
                                          "analysed; give --window or --transmitted-bar-length")
                lim = window_length(geom)
                note = (f"window length {new * 1e6:.2f} us set by {what}: the window closes at {how}, at "
                        f"{bound * 1e6:.2f} us at the transmitted gauge; the bars' limit "
                        f"was {lim[0] * 1e6:.2f} us ({lim[1].split(' set by ')[-1].split(':')[0]}); give "
                        "--transmitted-bar-length or --window to set it")
                return lab_windows(t, g_i, g_t, geom, start=start, length=new, fraction=fraction, _bounded=note)
    tw = {k: (float(t[0] + a * dt), float(t[0] + b * dt)) for k, (a, b) in sl.items()}
    transit = w.transit if "transmitted" not in manual else 0.0
    return W.Windows(tw["incident"], tw["reflected"], tw["transmitted"], sl, w.length, w.shift_reflected,
                     w.shift_transmitted, transit, w.start_source, tuple(notes) + tuple(w.notes))


def geometric_starts(t: np.ndarray, win: W.Windows) -> Dict[str, int]:
    """Sample index where each pulse sits once aligned: the incident's own start, the
    reflected's at incident + 2 L_i/c0, the transmitted's at incident + (L_i + L_t)/c0."""
    dt = float(t[1] - t[0])
    i0 = win.slices["incident"][0]
    return {"incident": i0, "reflected": i0 + int(round(win.shift_reflected / dt)),
            "transmitted": i0 + int(round(win.shift_transmitted / dt))}


def lab_separate(t: np.ndarray, g_i: np.ndarray, g_t: np.ndarray, win: W.Windows,
                 geom: Mapping) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(incident, reflected, transmitted) at their gauges, zero outside their windows; a pulse
    with a manual start is moved from its window onto its geometric place (module docstring)."""
    inc, ref, tr = W.separate(t, g_i, g_t, win)
    manual = manual_starts(geom)
    geo = geometric_starts(t, win)
    out = {"reflected": ref, "transmitted": tr}
    for k, sig in (("reflected", g_i), ("transmitted", g_t)):
        if k not in manual:
            continue
        a, b = win.slices[k]
        g0 = geo[k]
        x = np.zeros_like(sig)
        lo, hi = max(g0, 0), min(g0 + (b - a), sig.size)
        if hi > lo:
            x[lo:hi] = sig[a + (lo - g0):a + (hi - g0)]
        out[k] = x
    return inc, out["reflected"], out["transmitted"]
