"""Rank statistics the findings and the fracture metrics share (a module of its own, so that
neither imports the other)."""
from __future__ import annotations

import math
from typing import List, Optional, Sequence


def ranks(a: Sequence[float]) -> List[float]:
    """0-based ranks of ``a``, ties get the mean of their ranks."""
    order = sorted(range(len(a)), key=lambda i: a[i])
    r = [0.0] * len(a)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and a[order[j + 1]] == a[order[i]]:
            j += 1
        for k in range(i, j + 1):
            r[order[k]] = (i + j) / 2.0
        i = j + 1
    return r


def spearman(x: Sequence[float], y: Sequence[float]) -> Optional[float]:
    """Spearman's rank correlation of two equally long sequences (ties averaged); None for fewer
    than 3 pairs, a constant sequence, or a non-finite value."""
    if len(x) != len(y):
        raise ValueError(f"spearman: x has {len(x)} values, y has {len(y)}")
    if len(x) < 3 or not all(math.isfinite(v) for v in list(x) + list(y)):
        return None
    rx, ry = ranks(list(x)), ranks(list(y))
    mx, my = sum(rx) / len(rx), sum(ry) / len(ry)
    sxy = sum((a - mx) * (b - my) for a, b in zip(rx, ry))
    sxx = sum((a - mx) ** 2 for a in rx)
    syy = sum((b - my) ** 2 for b in ry)
    if sxx == 0 or syy == 0:
        return None
    return sxy / math.sqrt(sxx * syy)
