"""The kit's LIGGGHTS add-on (liggghts_inputs/addon/shpb_addon.cpp) against its oracle, YADE.

* two-grain scenes (tests/two_grain.py) run on both engines: bonds (touching, across a gap), an
  oblique collision with Coulomb sliding, a bond failing by the criterion and continuing as a
  sliding contact, a grain hitting the flat bar face; the grains' trajectories, spins, energies and
  failures agree to 1e-12 (relative to each array's largest magnitude; displacements from the
  start, not positions);
* the criterion as the add-on applies it, on a grid, against shpbkit/criterion.py (modes included);
* the build step's one-line errors (compiler, headers) and its cache;
* the disk inertia (0.5 m R^2) and the stored attribute;
* the elastic base case (sigma_r = 1e9, all else default) within 2e-3 gauge nRMS of YADE.
"""
import ctypes
import os
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "tests"))

from postprocess.schema import read_result  # noqa: E402

SERIAL = {"OMPI_MCA_ess_singleton_isolated": "1", "OMPI_MCA_btl": "self,vader"}


def _yade_path():
    from yade_scripts.engine import yade_pythonpath
    return yade_pythonpath()


def _run(engine, case, out):
    env = dict(os.environ, **SERIAL, OMP_NUM_THREADS="1")
    if engine == "yade":
        env["PYTHONPATH"] = _yade_path()
    r = subprocess.run(["/usr/bin/python3", os.path.join(ROOT, "tests", "two_grain.py"), engine, case, out],
                       capture_output=True, text=True, env=env, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    return read_result(out)


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    s = float(np.max(np.abs(a)))
    return float(np.max(np.abs(a - b))) / s if s else float(np.max(np.abs(b)))


# the face case is compared until the striker's wave reaches the bar face (step ~1450): after it the
# bar chain's round-off (link strains are differences of positions 1 m from the origin, ~1e-11
# relative) enters the grain's contact
UNTIL = {"face": 1300}


@pytest.mark.engine
@pytest.mark.parametrize("case", ["touching", "gap", "sliding", "failing", "face"])
def test_two_grains_match_yade(case, tmp_path):
    ry = _run("yade", case, str(tmp_path / "y.h5"))
    rl = _run("liggghts", case, str(tmp_path / "l.h5"))
    n = UNTIL.get(case)
    sl = slice(0, n)
    py, pl = np.asarray(ry["snapshots/grain_position"])[sl], np.asarray(rl["snapshots/grain_position"])[sl]
    got = {"displacement": _rel(py - py[0], pl - pl[0]),
           "velocity": _rel(np.asarray(ry["snapshots/grain_velocity"])[sl], np.asarray(rl["snapshots/grain_velocity"])[sl]),
           "rotation": _rel(np.asarray(ry["snapshots/grain_rotation"])[sl], np.asarray(rl["snapshots/grain_rotation"])[sl])}
    for k in ("kinetic_specimen", "elastic_specimen", "friction_work", "bond_failure_loss"):
        got[k] = _rel(np.asarray(ry["energy/" + k])[sl], np.asarray(rl["energy/" + k])[sl])
    if case in ("sliding", "failing", "face"):      # the Coulomb cap was reached: friction work booked
        assert np.asarray(rl["energy/friction_work"])[sl][-1] > 0
    assert max(got.values()) <= 1e-12, got
    assert np.max(np.abs(np.asarray(ry["snapshots/grain_rotation"])[sl])) > 0     # the grains did spin
    fy = [np.asarray(ry["failures/" + k]) for k in ("time", "mode", "N", "tau")]
    fl = [np.asarray(rl["failures/" + k]) for k in ("time", "mode", "N", "tau")]
    assert len(fy[0]) == len(fl[0]) == (1 if case == "failing" else 0)
    if case == "failing":
        dt = float(rl["run"]["dt"])
        # both engines book the failure at the time of the force evaluation that found it (the
        # signals' time step * dt): the same number, not one step apart
        assert abs(fy[0][0] - fl[0][0]) <= 1e-9 * dt
        assert abs(fy[0][0] / dt - round(fy[0][0] / dt)) <= 1e-9
        assert fy[1][0] == fl[1][0] == 1                       # shear under compression
        assert abs(fl[2][0] - fy[2][0]) <= 1e-12 * abs(fy[2][0]) and fl[2][0] < 0
        assert abs(fl[3][0] - fy[3][0]) <= 1e-12 * abs(fy[3][0])


def test_criterion_grid_matches_shpbkit():
    """The add-on's criterion and failure mode on a grid of N, tau, S_t and m against
    shpbkit/criterion.py: every point the same decision and the same mode."""
    from liggghts_inputs import addon
    from shpbkit.criterion import envelope, failure_mode, violated
    A = addon.load()
    St = np.array([0.5, 1.0, 3.0])
    N = np.linspace(-4, 4, 81)
    tau = np.linspace(0, 6, 61)
    for n_ in (0.3, 1.0, 3.0, 8.0):
        bm = np.sqrt(1 + n_) - 1
        NN, TT, SS = (x.ravel().copy() for x in np.meshgrid(N, tau, St, indexing="ij"))
        # points exactly on the parabola and on N = S_t
        NN = np.concatenate([NN, SS[:40], SS[:40] * 0.5]); TT = np.concatenate([TT, TT[:40] * 0, np.sqrt(bm * SS[:40] * (SS[:40] - SS[:40] * 0.5))])
        SS = np.concatenate([SS, SS[:40], SS[:40]])
        tau2 = TT * TT
        fail = np.zeros(len(NN), dtype=np.int32); mode = np.zeros(len(NN), dtype=np.int32)
        D, I = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int)
        A.shpb_criterion(len(NN), NN.ctypes.data_as(D), tau2.ctypes.data_as(D), SS.ctypes.data_as(D), float(bm),
                         fail.ctypes.data_as(I), mode.ctypes.data_as(I))
        ref = violated(NN, tau2, SS, envelope(SS, bm))
        assert np.array_equal(fail.astype(bool), ref)
        assert 0 < ref.sum() < len(ref)
        ref_mode = failure_mode(NN, np.sqrt(tau2), SS, bm)
        assert np.array_equal(mode, ref_mode)
        assert set(np.unique(ref_mode[ref])) == {0, 1}


def test_build_names_the_missing_compiler_and_headers(tmp_path, monkeypatch):
    from liggghts_inputs import addon
    monkeypatch.setenv("SHPB_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("SHPB_CXX", str(tmp_path / "no-such-g++"))
    with pytest.raises(addon.AddonError) as e:
        addon.build()
    msg = str(e.value)
    assert "compiler" in msg and "no-such-g++" in msg and "\n" not in msg
    monkeypatch.delenv("SHPB_CXX")
    monkeypatch.setenv("SHPB_LIGGGHTS_INCLUDE", str(tmp_path / "noinclude"))
    with pytest.raises(addon.AddonError) as e:
        addon.build()
    assert "libliggghts-dev" in str(e.value) and "noinclude" in str(e.value)
    monkeypatch.delenv("SHPB_LIGGGHTS_INCLUDE")
    monkeypatch.setenv("SHPB_MPI_INCLUDE", str(tmp_path / "nompi"))
    with pytest.raises(addon.AddonError) as e:
        addon.build()
    assert "libopenmpi-dev" in str(e.value)
    assert not os.path.exists(tmp_path / "cache") or not os.listdir(tmp_path / "cache")


def test_build_reports_a_compile_error_and_caches(tmp_path, monkeypatch):
    """A compiler that fails: one line with its first error, no library left behind; a good build
    is cached (the second call compiles nothing: same path, same mtime)."""
    from liggghts_inputs import addon
    monkeypatch.setenv("SHPB_CACHE_DIR", str(tmp_path / "cache"))
    bad = tmp_path / "badcxx"
    bad.write_text("#!/bin/sh\n[ \"$1\" = --version ] && { echo 'fake 1.0'; exit 0; }\n"
                   "echo 'shpb_addon.cpp:1:1: error: nothing compiles here' >&2; exit 1\n")
    bad.chmod(0o755)
    monkeypatch.setenv("SHPB_CXX", str(bad))
    with pytest.raises(addon.AddonError) as e:
        addon.build()
    assert "nothing compiles here" in str(e.value)
    assert [f for f in os.listdir(tmp_path / "cache")] == []
    monkeypatch.delenv("SHPB_CXX")
    p1 = addon.build()
    m1 = os.stat(p1).st_mtime_ns
    assert addon.build() == p1 and os.stat(p1).st_mtime_ns == m1
    assert os.path.dirname(p1) == str(tmp_path / "cache")


def test_disk_inertia_in_the_scene():
    """LIGGGHTS 3.8's fix nve/sphere uses 0.5 m R^2 in 2D: the model's disk inertia is passed
    unscaled (the kit's old 0.4 factor is gone) and the run stores grain_inertia_factor = 0.5."""
    from shpbkit import model as M
    from shpbkit.params import DEFAULTS
    from liggghts_inputs import generate as G
    m = M.build_model(DEFAULTS)
    L = G.layout(m)
    g = np.array(L["grains"]) - 1
    assert np.array_equal(np.array(L["inertia"])[g], 0.5 * m.mass[g] * m.radius[g] ** 2)
    src = open(os.path.join(ROOT, "liggghts_inputs", "shpb_liggghts.py")).read()
    assert "grain_inertia_factor=0.5" in src and "0.4 *" not in src


@pytest.mark.engine
def test_elastic_base_case_matches_yade(tmp_path):
    """sigma_r = 1e9 (no failure), every other parameter the default (friction on, bond shear
    springs): gauge nRMS within 2e-3 of YADE, and no bond fails on either engine."""
    from shpbkit.crosscheck import compare_files
    from shpbkit.engines import run_case
    from shpbkit.params import DEFAULTS
    p = DEFAULTS.replace(sigma_r=1e9)
    y, l_ = str(tmp_path / "y.h5"), str(tmp_path / "l.h5")
    run_case(p, y, engine="yade")
    run_case(p, l_, engine="liggghts")
    c = compare_files(y, l_)
    assert c["gauge_incident_nrms"] < 2e-3 and c["gauge_transmitted_nrms"] < 2e-3, c
    assert c["failures"]["yade"] == c["failures"]["liggghts"] == 0
    r = read_result(l_)
    assert r["run"]["grain_inertia_factor"] == 0.5
    assert abs(c["E_kr"]["rel"]) < 0.02
