# -*- coding: utf-8 -*-
"""A seeded polydisperse 2D disk packing made with YADE's own tools, for specimen = 'packing'
(docs/model.md, "Resolution and packings").  Run by the kit as a subprocess (shpbkit/packing.py,
port-free: /usr/bin/python3 with YADE's python path); also ``yade -n -x yade_scripts/pack.py SPEC OUT``.

SPEC.json: {"num": N, "width": L [m], "height": H [m], "rel_fuzz": z, "phi0": loose solid fraction,
"seed": S}.  Steps:

1. ``yade.pack.SpherePack.makeCloud`` in 2D (minCorner z = maxCorner z) inside the outline
   [0, L] x [-H/2, H/2]: exactly N disks, radii uniform in r_m (1 +- z), no contacts (a gas);
2. compaction by YADE: the disks (x, y free, no rotation) between four fixed walls (Boxes) on the
   outline, frictionless, with local damping 0.5; ``utils.growParticles`` grows every radius in small
   steps, each followed by relaxation, until the mean overlap of the contacts reaches OVERLAP_STOP of
   the mean radius (the packing is jammed); then a final relaxation;
3. OUT.json: {"x": [...], "y": [...], "r": [...], "solid_fraction": ..., "steps": ..., "engine": ...}.

Bonds, masses and the face contacts are the kit's (shpbkit/packing.py), not made here.
"""
import json
import math
import os
import sys

if "yade" not in sys.modules:   # (under the yade executable YADE is imported already)
    import yade_scripts.quick_start  # noqa: F401  (YADE imported without IPython: see its docstring)
import yade  # noqa: F401  (library mode: no port)
import yade.config
from yade import O, utils
from yade import pack as ypack
from yade.wrapper import (Box, Bo1_Box_Aabb, Bo1_Sphere_Aabb, ForceResetter, FrictMat, Ig2_Box_Sphere_ScGeom,
                          Ig2_Sphere_Sphere_ScGeom, InsertionSortCollider, InteractionLoop, Ip2_FrictMat_FrictMat_FrictPhys,
                          Law2_ScGeom_FrictPhys_CundallStrack, NewtonIntegrator, Sphere)
from yade.minieigenHP import Vector3

OVERLAP_STOP = 2e-3     # stop growing at a mean contact overlap of 0.2 % of the mean radius
GROW = 1.002            # radius multiplier per growth step
RELAX_STEPS = 200       # steps after each growth
FINAL_STEPS = 4000      # final relaxation


def make(spec):
    N, L, H, z = int(spec["num"]), float(spec["width"]), float(spec["height"]), float(spec["rel_fuzz"])
    phi0, seed = float(spec["phi0"]), int(spec["seed"])
    r_m = math.sqrt(phi0 * L * H / (math.pi * N * (1 + z * z / 3.0)))   # mean of pi r^2 for r uniform in r_m(1 +- z)
    sp = ypack.SpherePack()
    made = sp.makeCloud(minCorner=Vector3(0, -H / 2, 0), maxCorner=Vector3(L, H / 2, 0), rMean=r_m, rRelFuzz=z,
                        num=N, seed=seed)
    if made != N:
        raise SystemExit(f"makeCloud placed {made} of {N} disks: lower phi0")
    O.reset()
    young = 1e8
    mat = O.materials.append(FrictMat(young=young, poisson=0.5, frictionAngle=0.0, density=2600.0))
    for c, r in sp:
        b = utils.sphere((c[0], c[1], 0.0), r, material=mat)
        b.state.blockedDOFs = "zXYZ"
        O.bodies.append(b)
    t = 10 * r_m   # wall half-thickness
    walls = [utils.box(center=(-t, 0, 0), extents=(t, H, H), fixed=True, material=mat),
             utils.box(center=(L + t, 0, 0), extents=(t, H, H), fixed=True, material=mat),
             utils.box(center=(L / 2, -H / 2 - t, 0), extents=(L, t, H), fixed=True, material=mat),
             utils.box(center=(L / 2, H / 2 + t, 0), extents=(L, t, H), fixed=True, material=mat)]
    for w in walls:
        O.bodies.append(w)
    O.engines = [ForceResetter(),
                 InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()], verletDist=0.1 * r_m),
                 InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Box_Sphere_ScGeom()], [Ip2_FrictMat_FrictMat_FrictPhys()],
                                 [Law2_ScGeom_FrictPhys_CundallStrack()]),
                 NewtonIntegrator(damping=0.5, gravity=(0, 0, 0))]
    m_min = min(b.state.mass for b in O.bodies if isinstance(b.shape, Sphere))
    O.dt = 0.2 * math.sqrt(m_min / (young * r_m))
    steps = 0

    def mean_overlap():
        pens = [i.geom.penetrationDepth for i in O.interactions if i.isReal]
        return (sum(pens) / len(pens)) if pens else 0.0

    r_now = r_m
    while mean_overlap() < OVERLAP_STOP * r_now:
        utils.growParticles(GROW, updateMass=True, dynamicOnly=True)
        r_now *= GROW
        O.run(RELAX_STEPS, True)
        steps += RELAX_STEPS
        if steps > 2_000_000:
            raise SystemExit("compaction did not jam within 2e6 steps")
    O.run(FINAL_STEPS, True)
    steps += FINAL_STEPS
    xs, ys, rs = [], [], []
    for b in O.bodies:
        if isinstance(b.shape, Sphere):
            xs.append(float(b.state.pos[0])); ys.append(float(b.state.pos[1])); rs.append(float(b.shape.radius))
    phi = sum(math.pi * r * r for r in rs) / (L * H)
    return dict(x=xs, y=ys, r=rs, solid_fraction=phi, steps=steps, engine=f"YADE {yade.config.version}",
                overlap_stop=OVERLAP_STOP, grow=GROW)


if __name__ == "__main__" or "yade" in os.path.basename(sys.argv[0]):
    args = [a for a in sys.argv[1:] if not a.startswith("-")]
    out = make(json.load(open(args[0])))
    tmp = args[1] + ".part"
    with open(tmp, "w") as f:
        json.dump(out, f)
    os.replace(tmp, args[1])
