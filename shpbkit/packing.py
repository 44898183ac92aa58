"""Random disk packings for specimen = 'packing' (docs/model.md, "Resolution and packings").

The packing itself is made by YADE (yade_scripts/pack.py: ``SpherePack.makeCloud`` in 2D, then a
compaction by growing the disks between four walls), run as a subprocess, never imported here.  Its
output is stored as data, keyed by every input that shapes it:

    shpbkit/packings/packing-n{N_side}-seed{packing_seed}-{key}.json     (shipped with the kit)
    ~/.cache/shpb-kit/packings/...  (made on first use)  or $SHPB_PACKINGS/...

and made automatically on first use (or ahead of time with ``./shpb pack``).  This module then, with
numpy and scipy only:

* snaps the disks that lie within BOND_GAP of the left or right outline onto it (they touch the bar
  faces at the start, as the lattice's end columns do);
* bonds every pair of disks whose gap is at most BOND_GAP times the smaller radius (touching or near
  neighbours; the bonds start stress-free, as the lattice's do);
* lists the face contacts (disks touching x = 0 and x = l_SA).

Outline: l_SA along x (specimen_length) times the lattice's height (N_side - 1) s + D = l_SA along
y, centred on the axis; as many disks as the lattice of the same specimen_resolution, radii uniform
in r_m (1 +- REL_FUZZ).
"""
from __future__ import annotations

import hashlib
import json
import os
from typing import Dict

import numpy as np

from .kinds import grain_count

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SCRIPT = os.path.join(ROOT, "yade_scripts", "pack.py")
FOLDER = os.path.join(HERE, "packings")
REL_FUZZ = 0.25      # radii uniform in r_m (1 +- 0.25)
PHI0 = 0.45          # solid fraction of the loose cloud that makeCloud places
BOND_GAP = 0.10      # bond tolerance: gap <= 0.10 x the smaller radius (overlaps are always bonded)
OVERLAP_TOL = 0.02   # no two disks overlap by more than 2 % of the smaller radius, nor a disk the outline by
                     # more than 2 % of its radius (checked when a packing is read)
VERSION = 1          # of pack.py's procedure (part of the key)


def spec(p) -> Dict:
    """The inputs of the packing of parameters ``p`` (what pack.py gets)."""
    L = float(p.specimen_length)
    return {"num": grain_count(p.specimen_resolution), "width": L, "height": L, "rel_fuzz": REL_FUZZ,
            "phi0": PHI0, "seed": int(p.packing_seed), "version": VERSION}


def key(sp: Dict) -> str:
    return hashlib.sha256(json.dumps(sp, sort_keys=True).encode()).hexdigest()[:12]


def path(p) -> str:
    """The packing's file: $SHPB_PACKINGS/NAME if that is set; else the repository's shpbkit/packings/NAME
    if it is there (the packings the kit ships and calibrates); else the user's cache
    (~/.cache/shpb-kit/packings/NAME), so that making a new packing never changes the repository."""
    name = f"packing-n{p.specimen_resolution}-seed{p.packing_seed}-{key(spec(p))}.json"
    if os.environ.get("SHPB_PACKINGS"):
        return os.path.join(os.environ["SHPB_PACKINGS"], name)
    shipped = os.path.join(FOLDER, name)
    if os.path.exists(shipped):
        return shipped
    return os.path.join(os.path.expanduser("~"), ".cache", "shpb-kit", "packings", name)


def ready(p) -> str:
    """The packing file of ``p`` if it is there and readable; else a KitError that says how it is
    made (``./shpb pack``; ``./shpb run`` and ``./shpb sweep`` make it first,
    shpbkit.engines.packer: making one runs YADE, which this module never does)."""
    from .errors import KitError
    f = path(p)
    why = _unreadable(f) if os.path.exists(f) else "not made yet"
    if why is not None:
        raise KitError(f"the packing of specimen_resolution={p.specimen_resolution} packing_seed={p.packing_seed} "
                       f"({f}): {why}; expected a packing made by ./shpb pack --set specimen_resolution="
                       f"{p.specimen_resolution} --set packing_seed={p.packing_seed}")
    return f


def _read(f: str) -> Dict:
    with open(f) as fh:
        doc = json.load(fh)
    if not isinstance(doc, dict) or not all(isinstance(doc.get(k), list) for k in ("x", "y", "r")) \
            or not len(doc["x"]) == len(doc["y"]) == len(doc["r"]) or "solid_fraction" not in doc:
        raise ValueError("expected a JSON object with lists x, y, r of one length and solid_fraction")
    return doc


def _unreadable(f: str):
    """None if ``f`` is a readable packing file, else why not."""
    try:
        _read(f)
    except (OSError, ValueError, RecursionError) as e:
        return f"{type(e).__name__}: {e}"
    return None


def near_pairs(pos: np.ndarray, r: np.ndarray, gap: float = BOND_GAP) -> np.ndarray:
    """(B, 2) sorted pairs i < j with |x_i - x_j| - r_i - r_j <= gap * min(r_i, r_j), in
    lexicographic order."""
    from scipy.spatial import cKDTree
    cand = cKDTree(pos).query_pairs(float(2 * r.max() * (1 + gap)), output_type="ndarray")
    if not len(cand):
        return np.zeros((0, 2), dtype=int)
    i, j = cand[:, 0], cand[:, 1]
    d = np.hypot(*(pos[i] - pos[j]).T)
    keep = d - r[i] - r[j] <= gap * np.minimum(r[i], r[j])
    out = np.sort(cand[keep], axis=1)
    return out[np.lexsort((out[:, 1], out[:, 0]))].astype(int)


def max_overlap(pos: np.ndarray, r: np.ndarray) -> float:
    """Largest overlap of two disks relative to the smaller radius (0 if none overlap)."""
    pairs = near_pairs(pos, r, 0.0)
    if not len(pairs):
        return 0.0
    i, j = pairs[:, 0], pairs[:, 1]
    ov = (r[i] + r[j] - np.hypot(*(pos[i] - pos[j]).T)) / np.minimum(r[i], r[j])
    return float(max(0.0, ov.max()))


def arrange(x, y, r, L: float, gap: float = BOND_GAP) -> Dict:
    """Positions (x from 0 to L, y centred), radii, bonds and face contacts of a raw packing."""
    x, y, r = (np.asarray(v, dtype=float).copy() for v in (x, y, r))
    if np.any(x - r < -OVERLAP_TOL * r) or np.any(x + r > L + OVERLAP_TOL * r) \
            or np.any(np.abs(y) + r > L / 2 + OVERLAP_TOL * r):
        raise ValueError(f"packing: a disk crosses the outline {L} m x {L} m by more than {OVERLAP_TOL} of its radius")
    worst = max_overlap(np.column_stack([x, y]), r)
    if worst > OVERLAP_TOL:
        raise ValueError(f"packing: two disks overlap by {worst:.3g} of the smaller radius (allowed {OVERLAP_TOL})")
    left = x - r <= gap * r
    right = x + r >= L - gap * r
    x[left] = r[left]
    x[right] = L - r[right]
    pos = np.column_stack([x, y])
    return {"pos": pos, "radius": r, "bonds": near_pairs(pos, r, gap),
            "face_left": np.flatnonzero(left), "face_right": np.flatnonzero(right & ~left)}


_CACHE: Dict[str, Dict] = {}


def load(p) -> Dict:
    """The arranged packing of ``p`` (its file made beforehand: :func:`ready`)."""
    f = ready(p)
    if f not in _CACHE:
        doc = _read(f)
        _CACHE[f] = dict(arrange(doc["x"], doc["y"], doc["r"], float(p.specimen_length)),
                         solid_fraction=doc["solid_fraction"])
    return _CACHE[f]
