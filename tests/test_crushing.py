"""Crushing on the engine: seeded heterogeneity, the readings' consequences, ensembles, and the
convergence of fracture results in dt as a statistical statement (docs/model.md, "Ensembles")."""
import json
import math
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

from postprocess.fracture import pattern
from postprocess.schema import compare_files, read_result
from postprocess.summary import summarize

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHPB = [os.path.join(ROOT, "shpb")]


def failures(path):
    with h5py.File(path, "r") as f:
        return np.asarray(f["failures/bond"]), np.asarray(f["failures/time"])


@pytest.mark.engine
def test_same_seed_same_file_other_seed_other_failure_sequence(runs, tmp_path):
    a = runs(seed=7)
    from shpbkit.engines import run_case
    from shpbkit.params import parse_params
    b = run_case(parse_params({"seed": 7}), str(tmp_path / "again.h5"))
    assert compare_files(a, b) == []            # bitwise, provenance aside
    c = runs(seed=8)
    ba, ta = failures(a)
    bc, tc = failures(c)
    assert len(ba) > 20 and len(bc) > 20
    n = min(len(ba), len(bc))
    assert not (np.array_equal(ba[:n], bc[:n]) and np.array_equal(ta[:n], tc[:n]))
    with h5py.File(a, "r") as f:
        p = json.loads(f.attrs["params"])
        st = np.asarray(f["geometry/bond_S_t"])
    assert (p["reading"], p["strength_scatter"], p["seed"]) == ("paper", 0.05, 7)
    assert len(np.unique(st)) == len(st)        # every bond its own limit


@pytest.mark.engine
def test_the_paper_reading_crushes_the_base_case_and_the_kit_reading_does_not(runs):
    paper = read_result(runs(seed=1))
    kit = read_result(runs(seed=1, reading="kit"))
    pp, pk = pattern(paper), pattern(kit)
    # measured (16 seeds, docs/model.md): 65 +- 2 % of the 216 bonds under the paper's reading, none under the kit's
    assert pp["broken_fraction"] > 0.4 and pp["regime"] == "faces"
    assert pk["broken_total"] == 0 and pk["regime"] == "intact"
    # the specimen that crushes takes energy out of the transmitted pulse
    sp, sk = summarize(paper), summarize(kit)
    assert sp["E_kr"] > 10 * sk["E_kr"] and sp["E_t"] < sk["E_t"]
    # the headline is the faces' work; the waves' estimate is the paper's identity
    assert sp["E_kr"] == sp["E_kr_interface"] and sp["energy_estimator"] == "interface"
    assert sp["E_kr_waves"] == pytest.approx(sp["E_i"] - sp["E_r"] - sp["E_t"], rel=1e-9)


@pytest.mark.slow
def test_ensemble_mean_crushing_energy_converges_in_dt(runs):
    """The ensemble-mean E_kr of the fracturing base case at the default step and at a quarter of
    it agree within 3 combined standard errors (8 seeds each).  Single runs do not converge (the
    failure sequence is chaotic), the means do; measured with 16 seeds: 0.380 +- 0.012 J at
    dt_safety 0.25 against 0.381 +- 0.010 J at 0.125."""
    from shpbkit.params import DEFAULTS
    e = {}
    for f in (1.0, 0.25):
        v = [summarize(read_result(runs(seed=s, dt_safety=DEFAULTS.dt_safety * f)))["E_kr"] for s in range(1, 9)]
        e[f] = (np.mean(v), np.std(v, ddof=1) / math.sqrt(len(v)))
    (m1, s1), (m2, s2) = e[1.0], e[0.25]
    assert m1 > 0.1 and m2 > 0.1                # it does fracture (E_kr of the intact lattice: 0.01 J)
    assert abs(m1 - m2) <= 3 * math.hypot(s1, s2), e


@pytest.mark.engine
def test_run_seeds_writes_each_seed_and_their_mean_and_standard_error(tmp_path):
    out = tmp_path / "ens.h5"
    r = subprocess.run(SHPB + ["run", "--seeds", "2", "--quiet", "--set", "duration=3e-4", "--out", str(out)],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    files = [tmp_path / f"ens.seed{k}.h5" for k in (1, 2)]
    doc = json.loads((tmp_path / "ens.ensemble.json").read_text())
    e = [summarize(read_result(str(f)))["E_kr"] for f in files]
    assert [json.loads(h5py.File(f, "r").attrs["params"])["seed"] for f in files] == [1, 2]
    assert doc["seeds"] == [1, 2] and doc["runs"] == 2
    assert doc["E_kr_mean"] == pytest.approx(np.mean(e), rel=1e-12)
    assert doc["E_kr_se"] == pytest.approx(abs(e[0] - e[1]) / 2, rel=1e-9)   # s/sqrt(2) of two values
    assert doc["units"]["E_kr_mean"] == "J" and doc["units"]["E_kr_se"] == "J"
    # ./shpb summary of the two files gives the same ensemble
    s = subprocess.run(SHPB + ["summary", "--compact"] + [str(f) for f in files], capture_output=True, text=True,
                       cwd=ROOT)
    assert s.returncode == 0, s.stderr
    assert json.loads(s.stdout)["E_kr_mean"] == pytest.approx(doc["E_kr_mean"], rel=1e-12)


def test_sweep_seeds_expand_every_row_without_a_seed_column(tmp_path):
    from shpbkit.sweep import SweepError, plan
    t = tmp_path / "t.table"
    t.write_text("description v0 seed\na 5.0 3\n")
    t2 = tmp_path / "t2.table"
    t2.write_text("description v0\na 5.0\nb 7.0\n")
    runs = plan(str(t2), str(tmp_path / "o"), seeds=3)
    assert [(r.line, r.params.seed, r.params.v0) for r in runs] == [(2, 1, 5.0), (2, 2, 5.0), (2, 3, 5.0),
                                                                    (3, 1, 7.0), (3, 2, 7.0), (3, 3, 7.0)]
    assert len({r.key for r in runs}) == 6
    assert [r.params.seed for r in plan(str(t), str(tmp_path / "o"), seeds=3)] == [3]   # the table's seed wins
    with pytest.raises(SweepError, match="--seeds 0"):
        plan(str(t2), str(tmp_path / "o"), seeds=0)


@pytest.mark.engine
def test_seeded_sweep_reports_each_rows_mean_and_standard_error(tmp_path):
    import csv
    t = tmp_path / "t.table"
    t.write_text("description v0 duration\nbase 5.0 3e-4\nfast 7.0 3e-4\n")
    out = tmp_path / "sw"
    r = subprocess.run(SHPB + ["sweep", str(t), "--seeds", "3", "--out", str(out), "--quiet", "--jobs", "2"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    runs = list(csv.DictReader(open(out / "sweep_runs.csv")))
    rows = list(csv.DictReader(open(out / "sweep.csv")))
    assert len(runs) == 6 and len(rows) == 2
    for row in rows:
        e = [float(x["E_kr [J]"]) for x in runs if x["line"] == row["line"]]
        assert sorted(int(x["seed [1]"]) for x in runs if x["line"] == row["line"]) == [1, 2, 3]
        assert float(row["E_kr_mean [J]"]) == pytest.approx(np.mean(e), rel=1e-12)
        assert float(row["E_kr_se [J]"]) == pytest.approx(np.std(e, ddof=1) / math.sqrt(3), rel=1e-9)
        assert row["runs [1]"] == "3"
    doc = json.loads((out / "sweep.json").read_text())
    assert [e["line"] for e in doc["ensembles"]] == [2, 3] and doc["swept"] == ["v0"]
    assert (out / "fig6_v0.png").is_file()
