"""The toy engine's adapter: the striker, bars and grains do not move (no forces are computed), so
every recorded signal is zero and the energy stays the striker's kinetic energy.  It exercises the
contract (Engine.run's template: check, Recording, simulate, write_run), not physics."""
import numpy as np

from shpbkit import model as M


def engine_version():
    return "toy 0"


def simulate(model, rec, options, emit):
    v = model.velocity[:, 0]
    striker = model.kind == M.STRIKER
    e_kin = 0.5 * float(np.sum(model.mass[striker] * v[striker] ** 2))
    for it in range(rec.n_steps):
        rec.sig["time"][it] = it * rec.dt
        k = rec.snapshot(it)
        if k is not None:
            rec.snap_t[k] = it * rec.dt
            rec.grain_position[k] = model.pos[model.ids_grains]
            rec.bond_intact[k] = 1
            rec.energy["kinetic_striker"][k] = e_kin
        rec.tick(it)
    return {"integrator": "none (nothing moves)"}
