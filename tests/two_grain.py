"""Small scenes for the exactness tests of the LIGGGHTS add-on against YADE (the oracle): the kit's
bars with their specimen replaced by a few grains and bonds chosen here.

    /usr/bin/python3 tests/two_grain.py ENGINE CASE OUT      (ENGINE yade or liggghts)

Cases: ``touching`` (a bond between touching grains), ``gap`` (a bond across a gap), ``sliding``
(an oblique collision without a bond: a new contact, Coulomb sliding, separation), ``failing`` (a
compressed, sheared bond that fails by the kit's criterion and continues as a sliding contact),
``face`` (a grain hitting the incident bar's flat face obliquely, with friction)."""
from __future__ import annotations

import dataclasses
import math
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

CASES = ("touching", "gap", "sliding", "failing", "face")
N_STEPS = 3000


def build(case: str):
    from shpbkit import model as M
    from shpbkit.params import DEFAULTS
    base = M.build_model(DEFAULTS)
    dt = M.time_step(base)
    p = base.params.replace(duration=N_STEPS * dt * (1 - 1e-9), output_interval=dt, dt=dt)
    keep = np.flatnonzero(base.kind != M.GRAIN)
    nb = len(keep)
    R = base.D / 2
    m = 2e-3                       # [kg] per grain
    kn, ks = 2e6, 1.2e6            # [N/m]
    x0 = p.bar_length + 0.3 * p.specimen_length
    st = [1e30]
    if case == "touching":
        pos, vel = [(x0, 0.0), (x0 + 2 * R, 0.0)], [(0.4, -0.3), (-0.2, 0.5)]
    elif case == "gap":
        pos, vel = [(x0, 0.0), (x0 + 2.3 * R * math.cos(0.4), 2.3 * R * math.sin(0.4))], [(0.4, -0.3), (-0.2, 0.5)]
    elif case == "sliding":
        pos, vel = [(x0, 0.0), (x0 + 2.05 * R * math.cos(0.7), 2.05 * R * math.sin(0.7))], [(0.6, 0.1), (-0.5, -0.4)]
        st = None
    elif case == "failing":
        pos, vel = [(x0, 0.0), (x0 + 2 * R, 0.0)], [(0.5, -0.6), (-0.5, 0.6)]
        st = [4.0]                 # [N]: fails in shear under compression within the run
    elif case == "face":
        pos, vel = [(p.bar_length + 1.05 * R, 0.3 * R), (p.bar_length + 6 * R, 0.0)], [(-0.8, 0.5), (0.0, 0.0)]
        st = None
    else:
        raise ValueError(case)
    kind = np.concatenate([base.kind[keep], [M.GRAIN, M.GRAIN]])
    ids = [nb, nb + 1]
    pairs, ikind, ikn, iks, iSt = [], [], [], [], []
    for (i, j), kd, a, b, s in zip(base.inter_pairs, base.inter_kind, base.inter_kn, base.inter_ks, base.inter_St):
        if kd in (M.LINK, M.STRIKER_CONTACT):
            pairs.append((i, j)); ikind.append(kd); ikn.append(a); iks.append(b); iSt.append(s)
    if st is not None:
        pairs.append((ids[0], ids[1])); ikind.append(M.BOND_AB); ikn.append(kn); iks.append(ks); iSt.append(st[0])
    mdl = dataclasses.replace(
        base, params=p, kind=kind, index_in_part=np.concatenate([base.index_in_part[keep], [0, 1]]),
        pos=np.concatenate([base.pos[keep], np.array(pos)]), radius=np.concatenate([base.radius[keep], [R, R]]),
        mass=np.concatenate([base.mass[keep], [m, m]]),
        inertia=np.concatenate([base.inertia[keep], [0.5 * m * R * R] * 2]),
        velocity=np.concatenate([base.velocity[keep], np.array(vel)]),
        n_corner=0, inter_pairs=np.array(pairs, dtype=int), inter_kind=np.array(ikind), inter_kn=np.array(ikn),
        inter_ks=np.array(iks), inter_St=np.array(iSt), kn_ab=kn, ks_ab=ks, _cache={})
    mdl._cache["critical_dt"] = M.critical_time_step(base)
    return mdl


def main(engine, case, out):
    mdl = build(case)
    from shpbkit.engines import get_engine
    get_engine(engine).run_model(mdl, out)     # the run template's second half, on this model


if __name__ == "__main__":
    main(*sys.argv[1:4])
