"""A toy third engine for the registry test: the striker, bars and grains do not move (no forces
are computed), so every recorded signal is zero and the energy stays the striker's kinetic energy.
It exercises the contract, not physics: check(), the launcher, the job line, Recording, write_run."""
import numpy as np

from shpbkit.engines.base import Engine


class ToyEngine(Engine):
    name = "toy"
    description = "toy engine of the tests (nothing moves but the clock)"
    adapter = "toy_engine"
    capabilities = frozenset()
    option_names = ()


def engine_version():
    return "toy 0"


def simulate(model, rec, options, emit):
    from shpbkit import model as M
    v = model.velocity[:, 0]
    e_kin = 0.5 * float(np.sum(model.mass[model.kind == M.STRIKER] * v[model.kind == M.STRIKER] ** 2))
    for it in range(rec.n_steps):
        rec.sig["time"][it] = it * rec.dt
        k = rec.snapshot(it)
        if k is not None:
            rec.snap_t[k] = it * rec.dt
            rec.grain_position[k] = model.pos[model.ids_grains]
            rec.bond_intact[k] = 1
            rec.energy["kinetic_striker"][k] = e_kin
        rec.tick(it)
    return {}
