"""The one registry of fracture metrics: {name: Metric(function, unit, meaning)}.

Every page that states a fracture number (the run summary, the run report, the sweep's findings
page, the reproduction and resolution studies, the sensitivity study) reads it from here, so one
claim ("fracture runs from the edges inwards") has one number and one verdict.  Each function takes
a loaded simulation result (postprocess.schema.read_result) and returns a float, or None when the
run has too few failures for it.

**Edges first** (``EDGES_FIRST`` = ``corr_time_centre``): Spearman's rank correlation between a failed bond's
failure time and its midpoint's *edge closeness* d = max(|x - x_c| / h_x, |y - y_c| / h_y), the
max-norm distance from the specimen centre scaled by the half-widths of the grain centres'
bounding box (0 at the centre, 1 on every outer grain).  On a rectangular specimen d's level sets
are rectangles parallel to its faces and free edges, so d measures "how close to an edge";
the Euclidean distance the kit used before ranks the corners above the middle of the faces.
Negative: the outer bonds break first and fracture runs inwards.  (The sweep page's former
``failure_edge_time_corr`` was this same quantity computed in a second place; it is gone.)
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Dict, Mapping, Optional

import numpy as np


@dataclass(frozen=True)
class Metric:
    function: Callable[[Mapping], Optional[float]]
    unit: str
    meaning: str


def _failures(result: Mapping):
    t = np.asarray(result.get("failures/time", np.zeros(0)), float)
    if not len(t) or "geometry/grain_initial_position" not in result:
        return t, None, None
    pos = np.asarray(result["geometry/grain_initial_position"], float)
    g1 = np.asarray(result["failures/grain1"], int)
    g2 = np.asarray(result["failures/grain2"], int)
    return t, 0.5 * (pos[g1] + pos[g2]), pos


def edge_closeness(points: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """d = max over x, y of |p - centre| / half-width of the grain centres' box (0 centre, 1 edge)."""
    pts = np.asarray(points, float)
    pos = np.asarray(pos, float)
    c = 0.5 * (pos.min(0) + pos.max(0))
    half = 0.5 * (pos.max(0) - pos.min(0))
    half = np.where(half == 0, 1.0, half)
    return np.max(np.abs(pts - c) / half, axis=1)


def _spearman(a, b) -> Optional[float]:
    from .stats import spearman
    return spearman(np.asarray(a, float).tolist(), np.asarray(b, float).tolist())


def edges_first(result: Mapping) -> Optional[float]:
    """Spearman(failure time, edge closeness of the failed bond); negative = edges first (None for < 3 failures)."""
    t, mid, pos = _failures(result)
    return None if mid is None else _spearman(t, edge_closeness(mid, pos))


def sweep_along_x(result: Mapping) -> Optional[float]:
    """Spearman(failure time, x of the failed bond); near +1: one front from the incident face."""
    t, mid, _ = _failures(result)
    return None if mid is None else _spearman(t, mid[:, 0])


def broken_fraction(result: Mapping) -> Optional[float]:
    """failed bonds / bonds of the specimen."""
    nb = len(result.get("geometry/bond_pairs", ()))
    return len(np.asarray(result.get("failures/time", np.zeros(0)))) / nb if nb else None


def failure_spread(result: Mapping) -> Optional[float]:
    """time from the first failure until 90 % of the failures [s]."""
    t = np.asarray(result.get("failures/time", np.zeros(0)), float)
    return float(np.percentile(t, 90) - t.min()) if len(t) else None


def edge_closeness_quarters(result: Mapping):
    """(mean edge closeness of the first quarter of the failures, of the last quarter) or (None, None)."""
    t, mid, pos = _failures(result)
    if mid is None:
        return None, None
    d = edge_closeness(mid, pos)
    o = np.argsort(t, kind="mergesort")
    q = max(1, len(t) // 4)
    return float(d[o[:q]].mean()), float(d[o[-q:]].mean())


EDGES_FIRST = "corr_time_centre"
METRICS: Dict[str, Metric] = {
    "broken_fraction": Metric(broken_fraction, "1", "failed bonds / bonds of the specimen at the end of the run"),
    EDGES_FIRST: Metric(edges_first, "1",
                        "edges first: Spearman correlation of failure time with the failed bond's edge closeness "
                        "(max-norm distance from the centre over the half-widths: 0 centre, 1 edge); negative: "
                        "edges first, fracture runs inwards"),
    "corr_time_x": Metric(sweep_along_x, "1", "Spearman correlation of failure time with the failed bond's x "
                                             "(near +1: one front sweeps from the incident to the transmitter face)"),
    "failure_spread": Metric(failure_spread, "s", "time from the first failure until 90 % of the failures have "
                                                   "happened"),
}
# the crushing rule every verdict uses: a run or an ensemble mean with at least this broken fraction crushes
CRUSH_BELOW = 0.02


def compute(result: Mapping) -> Dict[str, Optional[float]]:
    """Every registered metric of one run."""
    return {k: m.function(result) for k, m in METRICS.items()}


def units() -> Dict[str, str]:
    return {k: m.unit for k, m in METRICS.items()}


def meanings() -> Dict[str, str]:
    return {k: m.meaning for k, m in METRICS.items()}
