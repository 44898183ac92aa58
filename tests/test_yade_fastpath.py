"""The YADE bond view (yade_scripts/bond_view.py): the fast path reads the specimen bonds from
YADE's memory; it must give the same bits as the attribute path, and its guard must trip when the
layout it relies on is wrong (never silently wrong)."""
import os

import numpy as np
import pytest

from postprocess.schema import compare_files, read_result
from shpbkit.engines import run_case
from shpbkit.params import parse_params
from yade_scripts import bond_view as BV
from engine_script import engine_script

PROVENANCE = ("created", "wall_time_s", "sim_wall_time_s", "command")


# ---- no engine ---------------------------------------------------------------------------------
def test_reader_choice_from_the_environment():
    assert BV.reader_choice({}) == "auto"
    assert BV.reader_choice({BV.ENV: " Attributes "}) == "attributes"
    assert BV.reader_choice({BV.ENV: "view"}) == "view"
    with pytest.raises(ValueError, match=r"SHPB_YADE_BOND_READER='fast' is not a bond reader: allowed auto, view, attributes"):
        BV.reader_choice({BV.ENV: "fast"})


def test_offset_search_wants_one_offset_holding_every_sentinel():
    w1 = np.arange(16, dtype=float)
    w2 = np.arange(16, dtype=float) + 100
    w1[5], w2[5] = 0.5, 0.25         # the field: one offset, different values in the two objects
    assert BV._offsets_of([w1, w2], [[0.5], [0.25]], 1) == [40]
    w1[9], w2[9] = 0.5, 7.0          # holds the first sentinel by chance only
    assert BV._offsets_of([w1, w2], [[0.5], [0.25]], 1) == [40]
    w1[12:15], w2[12:15] = (1, 2, 3), (4, 5, 6)
    assert BV._offsets_of([w1, w2], [(1, 2, 3), (4, 5, 6)], 3) == [96]
    w2[9] = 0.25                     # a second offset holds both: refused, not guessed
    with pytest.raises(BV.LayoutError, match="not unique"):
        BV._unique(BV._offsets_of([w1, w2], [[0.5], [0.25]], 1), "x")
    with pytest.raises(BV.LayoutError, match="not unique"):
        BV._unique([], "x")


def test_address_from_repr():
    class Fake:
        def __repr__(self):
            return "<ScGeom6D instance at 0xa7e9050>"
    assert BV.address(Fake()) == 0xa7e9050
    with pytest.raises(BV.LayoutError, match="names no address"):
        BV.address(object())


def test_group_sums_are_the_python_loops_bit_for_bit():
    """seqsum (one cumulative sum over a padded table) gives each group's left-to-right sum from
    0.0, as `tot[g] += v` does: random values over 25 decades, negative zeros, empty groups."""
    rng = np.random.default_rng(0)
    for trial in range(200):
        n, G = int(rng.integers(0, 300)), int(rng.integers(1, 7))
        v = rng.standard_normal(n) * 10.0 ** rng.integers(-20, 5, n)
        if n:
            v[rng.integers(0, n, 3)] = -0.0
        g = rng.integers(0, G, n)
        ref = [0.0] * G
        for x, k in zip(v.tolist(), g.tolist()):
            ref[k] += x
        got = BV.seqsum(v, g, G)
        assert np.array_equal(np.array(ref).view(np.int64), np.array(got).view(np.int64)), trial
    assert BV.seqsum([1e16, 1.0, 1.0], [0, 0, 0], 1) == [1e16]        # sequential, not pairwise
    assert BV.seqsum([], [], 3) == [0.0, 0.0, 0.0]
    g = rng.integers(0, 4, 500)
    v = rng.standard_normal(500) * 10.0 ** rng.integers(-10, 5, 500)
    fixed = BV.GroupSums(g, 4)                    # the same sums with the layout made once
    assert np.array_equal(np.array(fixed(v)).view(np.int64), np.array(BV.seqsum(v, g, 4)).view(np.int64))


def test_kernel_is_the_numpy_criterion_bit_for_bit():
    """yade_scripts/kernel.py (the criterion in one compiled call) against the numpy path it
    replaces: pen, tau^2 and the decisions bit for bit on random views (values over 15 decades,
    zeros, every bond a random place), 0 to 3000 bonds."""
    from postprocess.criterion import envelope, violated
    from yade_scripts import kernel as K
    lib = K.load()
    rng = np.random.default_rng(3)
    seen_bad = 0
    for trial in range(40):
        n = int(rng.integers(0, 3000))
        view = rng.standard_normal(20000) * 10.0 ** rng.integers(-12, 3, 20000)
        view[rng.integers(0, 20000, 50)] = 0.0
        flat = rng.integers(0, 20000, 4 * n)
        kn, unp = rng.uniform(1e5, 1e9, n), rng.standard_normal(n) * 1e-6
        St = rng.uniform(1, 100, n)
        env = envelope(St, 2.0)
        c = K.Check(lib, view, flat, kn, unp, St, env)
        count = c()
        g = view[flat]
        pen, s = g[:n], g[n:].reshape(3, n)
        q = s * s
        tau2 = q[0] + (q[1] + q[2])
        bad = violated(kn * (unp - pen), tau2, St, env)
        assert count == int(bad.sum()) and np.array_equal(c.bad, bad)
        assert np.array_equal(c.pen.view(np.int64), pen.view(np.int64))
        assert np.array_equal(c.tau2.view(np.int64), tau2.view(np.int64))
        seen_bad += count
    assert seen_bad > 1000
    with pytest.raises(ValueError, match="outside the view"):
        K.Check(lib, np.zeros(4), np.array([0, 1, 2, 4]), [1.0], [0.0], [1.0], [1.0])


def test_kernel_without_a_compiler_says_so_in_one_line(tmp_path, monkeypatch):
    from yade_scripts import kernel as K
    monkeypatch.setenv("SHPB_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("SHPB_CXX", str(tmp_path / "no-such-compiler"))
    with pytest.raises(K.KernelError, match=r"cannot build the YADE kernel: C\+\+ compiler .* not found"):
        K.build()
    assert os.listdir(tmp_path) == []


def test_one_window_reads_every_field_in_order_and_refuses_bad_addresses():
    """bond_view.window (behind the bond reader, the state and phys views and the signal tape):
    fields of different widths at scattered addresses come back in the order given; a field off
    the 8-byte grid or outside the process's memory is refused, not read."""
    x = np.arange(100.0)
    base = x.ctypes.data
    view, idx = BV.window([base + 8 * 10, base + 8 * 3, base + 8 * 50], [1, 3, 2])
    assert view[idx].tolist() == [10.0, 3.0, 4.0, 5.0, 50.0, 51.0]
    assert not view.flags.writeable
    with pytest.raises(BV.LayoutError, match="not 8-byte aligned"):
        BV.window([base + 4], [1])
    with pytest.raises(BV.LayoutError, match="not in readable memory"):
        BV.window([8], [1])
    assert BV.window([], [])[1].size == 0


def test_memory_outside_the_process_is_refused():
    r = BV.readable_ranges()
    assert BV._inside(r, id(r), id(r) + 8)
    assert not BV._inside(r, 8, 16)               # page zero is never mapped


# ---- on YADE -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def guard(yade_available):
    return engine_script("bond_view_guard.py")


def test_view_reads_what_the_attributes_read(guard):
    assert guard["kind"] == "view"
    assert guard["reads_equal"]
    assert 0 < guard["failures"] and guard["intact"] > 0 and guard["nonzero_shear"] > 0
    assert guard["periodic_checks"] >= 1          # 1600 reads: the check every 1000th ran


def test_energies_and_grain_snapshots_from_the_view_are_the_attribute_paths(guard):
    assert guard["prev_equal"]
    assert guard["energies_equal"] and guard["energy_terms_nonzero"] >= 8
    assert guard["snapshot_equal"] and guard["rotation_nonzero"] > 10


def test_rotations_from_the_quaternion_view_are_eigens_angle_axis(guard):
    """Eigen's AngleAxis(quaternion) replayed in numpy: the same bits as toAngleAxis on ~20000
    random quaternions (rotation axes anywhere, w of both signs, |vec| from 1e-15 to 10)."""
    assert guard["rotation_replay_equal"]
    assert guard["rotation_replay_n"] > 14000 and guard["rotation_replay_negative_w"] > 5000


def test_signal_tape_from_the_view_is_the_attribute_paths_every_step(guard):
    """1600 steps, the incident wave through the incident gauge (its two elements' forces made of
    their links' pushes), both faces loaded: every primitive of every step is the same bits."""
    assert guard["tape_kind"] == "view" and guard["tape_equal"]
    assert guard["tape_checks"] >= 2                       # step 0, 1000 and the last
    nz = guard["tape_nonzero"]
    for k in ("dot_i", "va_i", "vb_i", "fa_i", "fb_i", "x_1", "x_2", "vx_1", "F_1", "F_2"):
        assert nz[k] > 1000, (k, nz[k])
    assert nz["c_1"] > 400 and nz["c_2"] > 200         # the faces' links, once the wave is there


def test_signal_tape_read_wrong_during_the_run_stops_it(guard):
    assert guard["tape_midrun"].startswith("signal view: x_1 = 0.0 at step 5 differs from the attribute read")
    assert guard["tape_midrun_step"] == 5


@pytest.mark.parametrize("field", ["pen", "shear_force"])
def test_wrong_offset_at_start_fails_loudly_or_falls_back_with_a_warning(guard, field):
    assert "differs from the attribute read" in guard[f"wrong_{field}_view"]
    assert guard[f"wrong_{field}_view"].startswith("SHPB_YADE_BOND_READER=view: ")
    auto = guard[f"wrong_{field}_auto"]
    assert auto["kind"] == "attributes"
    assert len(auto["warnings"]) == 1 and "reading bonds through attributes" in auto["warnings"][0]


def test_view_that_goes_wrong_during_the_run_stops_it(guard):
    assert guard["kernel"]                        # the compiled criterion is what ran (g++ is installed)
    assert "penetrationDepth" in guard["midrun"] and "differs from the attribute read" in guard["midrun"]
    assert guard["midrun_step"] == 7              # the first periodic check


def test_summation_order_is_checked(guard):
    assert "do not sum in the order" in guard["order"]


@pytest.fixture(scope="module")
def both_paths(tmp_path_factory, yade_available):
    """One fracturing case run through the kit with each reader (the view forced: no fallback)."""
    folder = tmp_path_factory.mktemp("fastpath")
    p = parse_params({"sigma_r": 4e6, "duration": 4.5e-4})
    files = {}
    old = os.environ.get(BV.ENV)
    try:
        for reader in ("view", "attributes"):
            os.environ[BV.ENV] = reader
            files[reader] = str(folder / f"{reader}.h5")
            run_case(p, files[reader], engine="yade")
    finally:
        if old is None:
            os.environ.pop(BV.ENV, None)
        else:
            os.environ[BV.ENV] = old
    return files


def test_fast_path_and_attribute_path_agree_bit_for_bit(both_paths):
    """Every dataset and attribute of the two files is equal (provenance aside), on a run where
    bonds break and others stay intact for more than 1000 checks."""
    assert compare_files(both_paths["view"], both_paths["attributes"], ignore_attrs=PROVENANCE) == []
    r = read_result(both_paths["view"])
    n_fail = len(r["failures/time"])
    n_bonds = r["snapshots/bond_intact"].shape[1]
    assert 10 <= n_fail < n_bonds, n_fail
    assert len(r["time"]) > 2000
