"""The random packing (specimen = 'packing'): made by YADE, deterministic per seed, inside the
outline, no overlaps beyond the stated tolerance, bonds exactly between near neighbours, masses by
area, the paper's section argument on its bonds."""
import json
import math
import os

import numpy as np
import pytest

from shpbkit import model as M
from shpbkit import packing as PK
from shpbkit.engines.packer import make
from shpbkit.params import parse_params

UNIT = {"c_K": 1.0, "c_S": 1.0}


def packed(n=7, seed=1):
    return parse_params({"specimen": "packing", "specimen_resolution": n, "packing_seed": seed})


def test_packing_is_deterministic_per_seed(tmp_path, monkeypatch, yade_available):
    """Two makes of the same inputs (YADE subprocesses, fresh folders) give the same bytes; another
    seed gives another packing.  Catches an unseeded makeCloud (seed=-1) or a thread-dependent run."""
    files = []
    for k, seed in enumerate((3, 3, 4)):
        monkeypatch.setenv("SHPB_PACKINGS", str(tmp_path / f"f{k}"))
        files.append(open(make(packed(3, seed))).read())
    assert files[0] == files[1]
    assert files[0] != files[2]
    d = json.loads(files[0])
    assert len(d["r"]) == 13 and d["spec"]["seed"] == 3


@pytest.mark.parametrize("n", [7, 13])
def test_packing_inside_outline_without_overlaps_and_bonded_to_near_neighbours(n):
    """As many grains as the lattice, radii within r_m (1 +- 0.25), inside l_SA x l_SA (2 % of a radius
    allowed), overlaps of at most 2 % of the smaller radius, and the bonds are exactly the pairs with a
    gap of at most 0.10 of the smaller radius (a brute-force oracle over all pairs).  Catches a
    bond search with a too small cutoff (misses pairs), bonds to second neighbours, an unsnapped face."""
    p = packed(n)
    pk = PK.load(p)
    pos, r, L = pk["pos"], pk["radius"], p.specimen_length
    assert len(r) == M.grain_count(n)
    assert r.max() / r.min() <= 1.25 / 0.75 + 1e-9
    tol = PK.OVERLAP_TOL * r
    assert np.all(pos[:, 0] - r >= -tol) and np.all(pos[:, 0] + r <= L + tol)
    assert np.all(np.abs(pos[:, 1]) + r <= L / 2 + tol)
    d = np.hypot(pos[:, None, 0] - pos[None, :, 0], pos[:, None, 1] - pos[None, :, 1])
    gap = (d - r[:, None] - r[None, :]) / np.minimum(r[:, None], r[None, :])
    iu = np.triu_indices(len(r), 1)
    assert gap[iu].min() >= -PK.OVERLAP_TOL
    oracle = {(int(i), int(j)) for i, j in zip(*iu) if gap[i, j] <= PK.BOND_GAP}
    assert {tuple(b) for b in pk["bonds"].tolist()} == oracle
    # face grains touch the faces exactly; nobody else is nearer than the gap tolerance
    assert np.allclose(pos[pk["face_left"], 0], r[pk["face_left"]], rtol=0, atol=1e-15)
    assert np.allclose(pos[pk["face_right"], 0] + r[pk["face_right"]], L, rtol=1e-15)
    others = np.setdiff1d(np.arange(len(r)), np.concatenate([pk["face_left"], pk["face_right"]]))
    assert np.all(pos[others, 0] - r[others] > PK.BOND_GAP * r[others] * 0.999)
    assert len(pk["face_left"]) >= 3 and len(pk["face_right"]) >= 3


def test_packing_model_masses_by_area_and_one_bond_class():
    """Masses proportional to the disk areas summing to specimen_mass, disk inertia m r^2/2, F_SA
    that of the lattice, only a-b bonds, the faces' contacts are the snapped grains.  Catches equal
    masses (the lattice's rule) on a polydisperse packing."""
    m = M.build_model(packed(7), calib=UNIT)
    g = m.ids_grains
    area = math.pi * m.radius[g] ** 2
    assert m.mass[g].sum() == pytest.approx(m.params.specimen_mass, rel=1e-12)
    assert np.allclose(m.mass[g] / area, m.params.specimen_mass / area.sum(), rtol=1e-12)
    assert np.allclose(m.inertia[g], 0.5 * m.mass[g] * m.radius[g] ** 2, rtol=1e-12)
    assert m.F_SA == M.build_model(parse_params({}), calib=UNIT).F_SA
    assert np.count_nonzero(m.inter_kind == M.BOND_BD) == 0
    assert np.count_nonzero(m.inter_kind == M.BOND_AB) == len(PK.load(packed(7))["bonds"])
    assert m.n_corner == 0


def test_packing_section_factor_counts_the_bonds_crossing_the_middle():
    """Hand case: three bonds, at 0, 60 and 90 degrees to x, the first two crossing x = 1 and the
    third beside it: c_S = cos 0 + cos 60 = 1.5.  Catches bonds counted on one side of the section
    only or without their angle."""
    pos = np.array([[0.5, 0.0], [1.5, 0.0], [0.8, 0.0], [0.8 + 0.5, math.sqrt(3) * 0.5], [0.2, 0.0], [0.2, 1.0]])
    pairs = np.array([[0, 1], [2, 3], [4, 5]])
    assert M.packing_section_factor(pos, pairs, 1.0) == pytest.approx(1.5, rel=1e-12)
    # the paper reading on a packing: S_t = sigma_r F_SA / (sum over the bonds crossing the middle)
    p = packed(7)
    m = M.build_model(p, calib={"c_K": 1.0, "c_S": None})
    g = m.ids_grains
    ab = m.inter_pairs[m.inter_kind == M.BOND_AB] - g[0]
    mid = p.bar_length + p.specimen_length / 2
    x = m.pos[g]
    cross = [(a, b) for a, b in ab if min(x[a, 0], x[b, 0]) <= mid < max(x[a, 0], x[b, 0])]
    want = sum(abs(x[b, 0] - x[a, 0]) / math.hypot(*(x[b] - x[a])) for a, b in cross)
    assert m.calibration["c_S"] == pytest.approx(want, rel=1e-12) and len(cross) >= 5


def test_liggghts_refuses_a_packing():
    from shpbkit.engines import get_engine
    from shpbkit.errors import ParameterError
    with pytest.raises(ParameterError, match="specimen"):
        get_engine("liggghts").check(packed(7))
