"""The fracture pattern of one run, measured (docs/model.md, "Fracture pattern").

The paper says of its Fig. 5c: fracture runs "from the edges of the specimen towards its centre,
localised on lines of velocity discontinuity".  :func:`pattern` turns that sentence into numbers
computed from a result file's failure records and snapshots:

* ``corr_time_centre`` - the "edges first" metric of postprocess.metrics (the one registry): Spearman
  rank correlation between a failed bond's failure time and its midpoint's edge closeness (max-norm
  distance from the centre over the half-widths, 0 centre, 1 edge).  Negative: the outer bonds break
  first and fracture runs inwards (the paper's "from the edges towards the centre").
* ``corr_time_x`` - the same against the midpoint's x (distance from the incident face).  Near +1:
  one front sweeps from the incident face to the transmitter face.
* ``velocity_jump`` - per failure, the magnitude of the relative velocity of the bond's two grains
  at the first snapshot at or after the failure [m/s]; ``jump_ratio`` - the median over failures of
  that jump divided by the median jump over all bonds of the specimen at the same snapshot.  Above 1:
  bonds break where the velocity field jumps (the "lines of velocity discontinuity").
* ``failure_spread`` - the time from the first failure until 90 % of the failures have happened [s].
* ``regime`` - :func:`classify`: 'intact'; 'front' (the specimen breaks in one sweep as the loading
  wave passes: at least half of its bonds break, 90 % of the failures within half an incident-pulse
  duration 2 l0/c0 of the first, the later ones further along x); 'faces' (progressive over the loading, from the faces and edges).

Pure functions of the loaded result dict (postprocess.schema.read_result); numpy only.
"""
from __future__ import annotations

from typing import Dict, Optional

import numpy as np

from . import metrics as _M

UNITS = {"broken_total": "1", "broken_fraction": "1", "t_first_failure": "s", "t_last_failure": "s",
         "failure_spread": "s", "corr_time_centre": "1", "corr_time_x": "1", "jump_ratio": "1", "regime": ""}
DOC = {
    "broken_fraction": "failed bonds / bonds of the specimen at the end of the run",
    "corr_time_centre": _M.METRICS[_M.EDGES_FIRST].meaning,
    "corr_time_x": _M.METRICS["corr_time_x"].meaning,
    "jump_ratio": "median over failures of |v2 - v1| across the failing bond, at its failure, divided by the "
                  "median over all bonds at that moment (above 1: failures sit on velocity discontinuities)",
    "failure_spread": "time from the first failure until 90 % of the failures have happened",
    "regime": "intact (broken_fraction < INTACT_BELOW); front (broken_fraction >= FRONT_BROKEN, failure_spread <= "
              "FRONT_SPREAD x the incident pulse duration 2 l0/c0 and corr_time_x > 0: one sweep as the wave "
              "passes); else faces (progressive)",
}
INTACT_BELOW = _M.CRUSH_BELOW   # a run with fewer than 2 % of its bonds broken counts as intact
# One sweep: 90 % of the failures within half a pulse duration of the first.  Measured on the regime map
# (docs/reproduction.md): 25-40 us at sigma_r/v0 <= 0.1 MPa per m/s, 80-190 us from 0.2 up (pulse: 82 us).
FRONT_SPREAD = 0.5
FRONT_BROKEN = 0.5    # a sweep breaks the specimen through: at least half of its bonds


def spearman(x, y) -> Optional[float]:
    """Spearman's rank correlation (postprocess.findings.spearman: tie-averaged ranks); None for fewer
    than 3 points, a constant series or a non-finite value."""
    from .stats import spearman as _sp
    x, y = np.asarray(x, float).tolist(), np.asarray(y, float).tolist()
    return _sp(x, y) if len(x) == len(y) else None


def classify(broken_fraction: float, corr_time_x: Optional[float], spread: Optional[float],
             pulse: Optional[float]) -> str:
    """'intact', 'front' or 'faces' (see the module docstring and the thresholds above); ``spread``
    the failure spread and ``pulse`` the incident pulse duration [s]."""
    if broken_fraction < INTACT_BELOW:
        return "intact"
    if broken_fraction >= FRONT_BROKEN and spread is not None and pulse and spread <= FRONT_SPREAD * pulse \
            and (corr_time_x or 0.0) > 0:
        return "front"
    return "faces"


def velocity_jumps(result: Dict, k: int) -> np.ndarray:
    """|v2 - v1| across every bond of the specimen at snapshot ``k`` [m/s]."""
    pairs = np.asarray(result["geometry/bond_pairs"], int)
    v = np.asarray(result["snapshots/grain_velocity"][k], float)
    return np.hypot(*(v[pairs[:, 1]] - v[pairs[:, 0]]).T)


def pattern(result: Dict) -> Optional[Dict]:
    """The fracture-pattern numbers of one simulation (None for a record without bonds)."""
    if "geometry/bond_pairs" not in result or not len(result["geometry/bond_pairs"]):
        return None
    nb = len(result["geometry/bond_pairs"])
    t = np.asarray(result.get("failures/time", np.zeros(0)), float)
    out: Dict = {"broken_total": int(len(t)), "broken_fraction": len(t) / nb, "t_first_failure": None,
                 "t_last_failure": None, "failure_spread": None, "corr_time_centre": None, "corr_time_x": None,
                 "jump_ratio": None, "velocity_jump": np.zeros(0)}
    if len(t):
        out.update(t_first_failure=float(t.min()), t_last_failure=float(t.max()),
                   failure_spread=_M.failure_spread(result),
                   corr_time_centre=_M.METRICS[_M.EDGES_FIRST].function(result),
                   corr_time_x=_M.METRICS["corr_time_x"].function(result))
        if "snapshots/grain_velocity" in result and "snapshots/time" in result:
            ts = np.asarray(result["snapshots/time"], float)
            ks = np.clip(np.searchsorted(ts, t - 1e-12 * max(1.0, abs(ts[-1]))), 0, len(ts) - 1)
            bond = np.asarray(result["failures/bond"], int)
            jump = np.zeros(len(t))
            ratio = np.zeros(len(t))
            for k in np.unique(ks):
                sel = ks == k
                all_j = velocity_jumps(result, int(k))
                jump[sel] = all_j[bond[sel]]
                ref = float(np.median(all_j))
                if ref > 0:
                    ratio[sel] = jump[sel] / ref
                else:  # the median bond does not move: a jumping failure is infinitely above it, a still one level
                    ratio[sel] = np.where(jump[sel] > 0, np.inf, 1.0)
            out["velocity_jump"] = jump
            out["jump_ratio"] = float(np.median(ratio))
    g = result.get("geometry") or {}
    pulse = 2 * g["striker_length"] / g["c0"] if g.get("striker_length") and g.get("c0") else None
    out["regime"] = classify(out["broken_fraction"], out["corr_time_x"], out["failure_spread"], pulse)
    return out


def scalars(p: Optional[Dict]) -> Dict:
    """The JSON-ready numbers of :func:`pattern` (arrays dropped)."""
    if p is None:
        return {k: None for k in UNITS}
    return {k: p[k] for k in UNITS}


def plot_pattern(result: Dict, p: Dict, ax, k: Optional[int] = None):
    """Fracture pattern on ``ax``: every bond drawn at its initial place and coloured by the velocity
    jump across it at snapshot ``k`` (default: when half of the final failures have happened), failed
    bonds marked by their failure time.  Returns the two mappables (jump, time) for colour bars."""
    from matplotlib.collections import LineCollection

    pos = np.asarray(result["geometry/grain_initial_position"], float) * 1e3
    pairs = np.asarray(result["geometry/bond_pairs"], int)
    ts = np.asarray(result["snapshots/time"], float)
    t = np.asarray(result.get("failures/time", np.zeros(0)), float)
    if k is None:
        k = int(np.clip(np.searchsorted(ts, np.median(t)), 0, len(ts) - 1)) if len(t) else len(ts) - 1
    jumps = velocity_jumps(result, k)
    lc = LineCollection(pos[pairs], array=jumps, cmap="viridis", linewidths=2.0)
    ax.add_collection(lc)
    sc = None
    if len(t):
        mid = pos[pairs[np.asarray(result["failures/bond"], int)]].mean(axis=1)
        sc = ax.scatter(mid[:, 0], mid[:, 1], c=t * 1e6, cmap="autumn", s=16, edgecolors="k", linewidths=0.3,
                        zorder=3)
    ax.set_xlim(pos[:, 0].min() - 1.5, pos[:, 0].max() + 1.5)
    ax.set_ylim(pos[:, 1].min() - 1.5, pos[:, 1].max() + 1.5)
    ax.set(aspect="equal", xlabel="x [mm]", ylabel="y [mm]")
    ax.set_title(f"velocity jump across bonds at t = {ts[k] * 1e6:.0f} µs; failures by time "
                 f"(regime: {p['regime']})", fontsize=8)
    return lc, sc
