"""The bond view's guard on YADE (yade_scripts/bond_view.py): what happens when the layout it
found is wrong.  Prints one JSON object.  Run by tests/test_yade_fastpath.py.

* the offsets found in this build, and the view's reads equal to the attribute reads;
* a wrong offset at start: SHPB_YADE_BOND_READER=view raises LayoutError, auto falls back to the
  attribute path with one warning;
* a view that goes wrong during the run (its gather indices pointed at another field after the
  start check): the next periodic check raises BondViewMismatch;
* the arithmetic check: a wrong summation order for |shearForce|^2 is refused.
"""
import json
import os
import sys

here = os.path.dirname(os.path.abspath(__file__))
root = os.path.dirname(os.path.dirname(here))
sys.path[:0] = [root, os.path.join(root, "yade_scripts")]

import numpy as np  # noqa: E402

import bond_view as BV  # noqa: E402
import yade_adapter as Y  # noqa: E402
from yade import O  # noqa: E402

from shpbkit import model as M  # noqa: E402
from shpbkit.params import parse_params  # noqa: E402

out = {}
m = M.build_model(parse_params({"sigma_r": 3e6}))
dt = M.time_step(m)

os.environ[BV.ENV] = "view"
sc = Y.Scene(m, dt)
out["kind"] = sc.reader.kind
out["offsets"] = sc.reader.offsets
O.engines = [e for e in O.engines if e is not sc.runner]
import signal_tape as ST  # noqa: E402
tape, ref_tape = ST.make_tape(sc, 1600), ST.AttributeTape(sc, 1600)
out["tape_kind"] = tape.kind
prev = sc.prev_velocities()
for it in range(1600):          # the wave reaches the specimen and bonds break (the set changes)
    O.step()
    sc.check_bonds()
    tape.record(it)
    ref_tape.record(it)
    if it == 1598:
        prev = sc.prev_velocities()
pv, pa = tape.primitives(), ref_tape.primitives()
out["tape_equal"] = bool(np.array_equal(pv.view(np.int64), pa.view(np.int64)))
out["tape_checks"] = tape.checks
out["tape_nonzero"] = {k: int(np.count_nonzero(pa[:, n])) for k, n in ST.COL.items()}
pen_v, tau2_v = sc.reader.read()
pen_a, tau2_a = BV.AttributeReader.read(sc.reader)
out["reads_equal"] = bool(np.array_equal(pen_v, pen_a) and np.array_equal(tau2_v, tau2_a))
out["intact"] = int(len(sc._idx))
out["failures"] = len(sc.failures)
out["periodic_checks"] = sc.reader.checks
out["nonzero_shear"] = int((tau2_a > 0).sum())
# energies and grain snapshots: the view's arrays are the attribute path's, bit for bit
ev, ea = sc._energies_view(prev), sc._energies_attributes(prev)
out["prev_equal"] = bool(np.array_equal(sc.prev_velocities().view(np.int64), sc._prev_attributes().view(np.int64)))
out["energies_equal"] = sorted(ev) == sorted(ea) and all(
    np.float64(ev[k]).view(np.int64) == np.float64(ea[k]).view(np.int64) for k in ea)
out["energy_terms_nonzero"] = sum(1 for k in ea if ea[k] != 0)
sv, sa = sc._grain_snapshot_view(dt, prev), sc._grain_snapshot_attributes(dt, prev)
out["snapshot_equal"] = all(np.array_equal(a.view(np.int64), b.view(np.int64)) for a, b in zip(sv, sa))
out["rotation_nonzero"] = int((sa[2] != 0).sum())

# the rotation from quaternions (Eigen's AngleAxis replayed in numpy) on 20000 random unit and
# non-unit quaternions, w of both signs, rotations from 1e-15 rad to pi
from yade.minieigenHP import Quaternion  # noqa: E402
rng = np.random.default_rng(7)
qs = rng.standard_normal((20000, 4)) * np.where(rng.random((20000, 1)) < 0.5, 1.0, 10.0 ** rng.integers(-15, 0, (20000, 1)))
qs[:, 3] = np.where(rng.random(20000) < 0.5, -1.0, 1.0) * rng.random(20000)
qs[:, :3] *= 10.0 ** rng.integers(-15, 1, (20000, 1))
qs = qs[np.sqrt((qs[:, :3] ** 2).sum(1)) > 1e-15]
ref = []
for x, y, z, w in qs.tolist():
    a, ax = Quaternion(w, x, y, z).toAngleAxis()
    ref.append(a * ax[2])
got = sc._rotation_view(qs, np.zeros(len(qs)), 0.0)
out["rotation_replay_equal"] = bool(np.array_equal(np.array(ref).view(np.int64), got.view(np.int64)))
out["rotation_replay_n"] = len(qs)
out["rotation_replay_negative_w"] = int((qs[:, 3] < 0).sum())

# a wrong offset at start
good = BV.discover_offsets
for field in ("pen", "shear_force"):
    BV.discover_offsets = lambda field=field: dict(good(), **{field: good()[field] + 8})
    try:
        Y.Scene(m, dt)
        out[f"wrong_{field}_view"] = "no error"
    except BV.LayoutError as e:
        out[f"wrong_{field}_view"] = str(e)
    warnings = []
    os.environ[BV.ENV] = "auto"
    sc2 = Y.Scene(m, dt, warn=warnings.append)
    out[f"wrong_{field}_auto"] = {"kind": sc2.reader.kind, "warnings": warnings}
    os.environ[BV.ENV] = "view"
BV.discover_offsets = good

# wrong during the run: after the start check, the gather reads unp's neighbour instead of pen
os.environ[BV.ENV] = "view"
sc3 = Y.Scene(m, dt)
O.engines = [e for e in O.engines if e is not sc3.runner]
r = sc3.reader
r.check_every = 7
out["kernel"] = sc3._kcheck is not None
try:
    for i in range(20):
        O.step()
        if i == 2:              # after the first reads (checked): pen -> the next double of ScGeom6D,
            r._flat[: r._n] += 1    # in place, so that the kernel reads it wrong too
        sc3.check_bonds()
    out["midrun"] = "no error"
except BV.BondViewMismatch as e:
    out["midrun"] = str(e)
    out["midrun_step"] = i + 1

# the signal tape read wrong during the run: from step 3 on, the incident face's x position is
# read from the next double (its y: 0), the first periodic check (step 5) must stop the run
tape4 = ST.make_tape(sc3, 40)
tape4.check_every = 5
try:
    for i in range(40):
        O.step()
        if i == 3:
            tape4._index = tape4._index.copy()
            tape4._index[16] += 1
        tape4.record(i)
    out["tape_midrun"] = "no error"
except BV.BondViewMismatch as e:
    out["tape_midrun"] = str(e)
    out["tape_midrun_step"] = i

# the summation order of |v|^2 is checked
sq = BV.sq3
BV.sq3 = lambda x, y, z: (x * x + y * y) + z * z
try:
    BV.check_arithmetic()
    out["order"] = "no error"
except BV.LayoutError as e:
    out["order"] = str(e)
BV.sq3 = sq
print("RESULT " + json.dumps(out), flush=True)
