"""One a-b bond of the base model driven kinematically on YADE (library mode): pure tension, pure
shear, shear under compression.  Prints one JSON object with what the kit's criterion recorded.
Run by tests/test_yade_criterion.py with /usr/bin/python3 and YADE's python path."""
import json
import math
import os
import sys

here = os.path.dirname(os.path.abspath(__file__))
root = os.path.dirname(os.path.dirname(here))
sys.path[:0] = [root, os.path.join(root, "yade_scripts")]

import builtins  # noqa: E402

import yade_adapter as Y  # noqa: E402
from yade import O  # noqa: E402
from yade.minieigenHP import Vector3  # noqa: E402

from shpbkit import model as M  # noqa: E402
from shpbkit.params import DEFAULTS  # noqa: E402

model = M.build_model(DEFAULTS)
BOND = 0  # the first a-b bond
i, j = (int(v) for v in model.inter_pairs[model.bond_index[BOND]])


def setup():
    sc = Y.Scene(model, M.time_step(model))
    sc.erase_bodies([b.id for b in O.bodies if b.id not in (i, j)])
    for b in (i, j):
        O.bodies[b].state.blockedDOFs = "xyzXYZ"
        O.bodies[b].state.vel = Vector3(0, 0, 0)
    I_ = sc.bonds[BOND]
    n = I_.geom.normal
    t = Vector3(-n[1], n[0], 0)
    return sc, I_, n, t


def normal_force(I_):
    if I_ is None or not I_.isReal:
        return 0.0
    return -I_.phys.normalForce.dot(I_.geom.normal)


def drive(sc, vel, steps, stop_on_failure=True, keep_distance=False, record=None):
    """Move grain j with velocity vel (fixed direction), or along the circle |x_j - x_i| = const."""
    st = O.bodies[j].state
    r0 = (st.pos - O.bodies[i].state.pos).norm()

    def step():
        sc.check_bonds()
        if record is not None:
            I_ = O.interactions[i, j]
            record.append(normal_force(I_))
        if keep_distance:  # tangential motion that keeps the distance: pure shear, N = 0
            d = st.pos - O.bodies[i].state.pos
            nn = d / d.norm()
            tt = Vector3(-nn[1], nn[0], 0)
            target = O.bodies[i].state.pos + (d + tt * (vel.norm() * O.dt))
            target = O.bodies[i].state.pos + (target - O.bodies[i].state.pos) * (r0 / (target - O.bodies[i].state.pos).norm())
            st.vel = (target - st.pos) / O.dt
        else:
            st.vel = vel
    builtins._shpb_step = step
    for _ in range(steps):
        O.step()
        if stop_on_failure and sc.failures:
            break
    st.vel = Vector3(0, 0, 0)
    builtins._shpb_step = lambda: None


# the bond's own tensile limit (bonds may differ: seeded strength scatter); the criterion must use it
out = {"S_t": float(model.inter_St[model.bond_index[BOND]]), "S_t_nominal": model.S_t, "bm": model.bm, "kn": model.kn_ab, "ks": model.ks_ab, "mu_grain": DEFAULTS.mu_grain}
speed_n = 1e-4 * model.S_t / model.kn_ab / M.time_step(model)  # force step 1e-4 S_t per step

# 1. pure tension, then: pull on, push back into contact, pull apart again -> never any tension
sc, I_, n, t = setup()
drive(sc, n * speed_n, 10 ** 6)
f = sc.failures[0]
out["tension"] = dict(N=f[3], tau=f[4], mode=f[2], force_step=1e-4 * model.S_t)
rec = []
drive(sc, n * speed_n, 2000, stop_on_failure=False, record=rec)      # on to 1.2 x the failure opening
drive(sc, n * (-speed_n), 14000, stop_on_failure=False, record=rec)   # back to an overlap of 0.2 x
drive(sc, n * speed_n, 4000, stop_on_failure=False, record=rec)       # and apart again
out["tension"]["max_N_after"] = max(rec)
out["tension"]["min_N_after"] = min(rec)

# 2. pure shear at N = 0
sc, I_, n, t = setup()
speed_s = 1e-4 * model.S_t / model.ks_ab / M.time_step(model)
drive(sc, t * speed_s, 10 ** 6, keep_distance=True)
f = sc.failures[0]
out["shear"] = dict(N=f[3], tau=f[4], mode=f[2])

# 3. compress to N = -2 S_t, then shear; afterwards pull apart: never tension
sc, I_, n, t = setup()
steps = int(round(2 * out["S_t"] / (model.kn_ab * speed_n * O.dt)))   # to N = -2 S_t of this bond
drive(sc, n * (-speed_n), steps, stop_on_failure=False)
N_before = normal_force(I_)
drive(sc, t * speed_s, 10 ** 6, keep_distance=True)
f = sc.failures[0]
out["compression_shear"] = dict(N=f[3], tau=f[4], mode=f[2], N_before=N_before)
rec = []
I2 = O.interactions[i, j]
out["compression_shear"]["after_shear"] = I2.phys.shearForce.norm() if I2 is not None and I2.isReal else 0.0
out["compression_shear"]["after_N"] = normal_force(I2)
drive(sc, n * speed_n, 6000, stop_on_failure=False, record=rec)
out["compression_shear"]["max_N_after"] = max(rec)
print("RESULT " + json.dumps(out))
