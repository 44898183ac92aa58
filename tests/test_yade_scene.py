"""The YADE scene as built from the model: bonds present and stress-free at t = 0, stiffnesses as
the model says; interface forces zero until the wave reaches the specimen."""
import json

import numpy as np
import pytest

from postprocess.schema import read_result
from engine_script import engine_script

pytestmark = pytest.mark.engine


def test_bonds_present_and_stress_free(yade_available):
    r = engine_script("initial_state.py", timeout=300)
    assert r["all_real"] and r["n"] == 216 and r["ab"] == 144 and r["bd"] == 72
    # stress-free: below 1e-9 S_t (round-off of the gap lengths)
    assert r["max_fn"] <= 1e-9 * r["S_t"] and r["max_fs"] <= 1e-9 * r["S_t"]
    assert r["kn"] == pytest.approx(r["kn_model"], rel=1e-12)
    assert r["per_bond_St"]          # the criterion checks each bond against its own S_t


def test_interface_silent_until_the_wave_arrives(runs):
    """No force on the specimen before the front (l/c0 = 205 us; the discrete chain's dispersive
    precursor starts earlier, 0.9 N at 0.9 l/c0): below 1e-6 of the plateau force EF v0/(2 c0) = 30 kN up to
    0.8 l/c0 (what is left is the round-off of the touching faces, ~1e-8 N)."""
    r = read_result(runs())
    t = r["time"]
    before = t < 0.8 * 1.0 / 4870.33
    plateau = 58.47e6 * 5.0 / (2 * 4870.33)
    assert np.abs(r["interface/P1"][before]).max() <= 1e-6 * plateau
    assert np.abs(r["interface/P2"][before]).max() <= 1e-6 * plateau
    assert r["interface/P1"].max() > 0.5 * plateau


@pytest.mark.parametrize("engine", ["yade", "liggghts"])
def test_every_stored_number_has_its_unit(runs, engine):
    """Datasets carry a 'units' attribute; every numeric attribute of /geometry and /run is named
    in its group's 'units' JSON (both engines: one schema)."""
    import h5py
    extra = {"ks_kn": 0.0} if engine == "liggghts" else {}   # LIGGGHTS's bonds have no shear spring
    with h5py.File(runs(engine=engine, duration=1e-4, **extra), "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                assert "units" in obj.attrs, name
        f.visititems(visit)
        for g in ("geometry", "run"):
            units = json.loads(f[g].attrs["units"])
            for k, v in f[g].attrs.items():
                if k != "units" and isinstance(v, (int, float, np.integer, np.floating)):
                    assert k in units, f"/{g}@{k}"


def _mirror(p0):
    """Index of each grain's mirror image about the bar axis (y -> -y)."""
    m = np.array([int(np.argmin(np.abs(p0[:, 0] - x) + np.abs(p0[:, 1] + y))) for x, y in p0])
    assert np.allclose(p0[m, 1], -p0[:, 1], atol=1e-15) and np.allclose(p0[m, 0], p0[:, 0], atol=1e-15)
    return m


def test_mirror_symmetry_about_the_bar_axis(runs):
    """The set-up is symmetric about y = 0, so is the response: without fracture the grains'
    positions are mirror images of each other to round-off (1e-9 of the largest displacement)."""
    r = read_result(runs(sigma_r=1e9))
    p0 = r["geometry/grain_initial_position"]
    m = _mirror(p0)
    P = r["snapshots/grain_position"]
    disp = np.abs(P - p0[None]).max()
    asym = max(np.abs(P[:, :, 0] - P[:, m, 0]).max(), np.abs(P[:, :, 1] + P[:, m, 1]).max())
    assert disp > 1e-5 and asym <= 1e-9 * disp


def test_fracture_starts_symmetric(runs):
    """With fracture the first failures come in mirror pairs (same step, mirrored bonds); the
    asymmetry then grows from round-off (the reason E_kr does not converge pointwise in dt).  Equal
    bond strengths (strength_scatter = 0): seeded scatter is not mirror symmetric."""
    r = read_result(runs(sigma_r=2e6, strength_scatter=0.0))
    p0 = r["geometry/grain_initial_position"]
    m = _mirror(p0)
    pairs = [tuple(sorted(p)) for p in r["geometry/bond_pairs"].tolist()]
    index = {p: k for k, p in enumerate(pairs)}
    mirror_bond = [index[tuple(sorted((m[a], m[b])))] for a, b in pairs]
    t, bond = r["failures/time"], r["failures/bond"]
    early = t <= t[0] + 2e-6
    assert early.sum() >= 4
    when = dict(zip(bond[early].tolist(), t[early].tolist()))
    for b, tb in when.items():
        assert when.get(mirror_bond[b]) == tb  # the mirrored bond failed in the same step
