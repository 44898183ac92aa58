"""Engine options reach every run of a sweep: checked before anything runs, part of each run's key,
stored in each result."""
import glob
import json
import os
import subprocess

import h5py
import pytest

from shpbkit.engines import parse_options
from shpbkit.sweep import SweepError, plan

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture
def table(tmp_path):
    t = tmp_path / "t.table"
    t.write_text("description v0 duration\nbase 5.0 3e-4\n")
    return str(t)


def test_options_are_checked_and_keyed(table, tmp_path):
    a = plan(table, str(tmp_path / "o"), engine="liggghts")          # the model's defaults run on liggghts
    b = plan(table, str(tmp_path / "o"), engine="liggghts", options=parse_options(["drop_bond_shear=1"]))
    assert a[0].key != b[0].key
    with pytest.raises(SweepError, match="drop_bond_shear"):
        plan(table, str(tmp_path / "o"), engine="yade", options=parse_options(["drop_bond_shear=1"]))
    with pytest.raises(SweepError, match="mpi_ranks"):
        plan(table, str(tmp_path / "o"), engine="yade", options=parse_options(["mpi_ranks=2"]))


@pytest.mark.engine
def test_sweep_engine_option_reaches_the_result(table, tmp_path):
    out = tmp_path / "sw"
    cmd = [os.path.join(ROOT, "shpb"), "sweep", table, "--engine", "liggghts", "--out", str(out), "--quiet"]
    r = subprocess.run(cmd + ["--engine-option", "drop_bond_shear=1"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    (f,) = glob.glob(str(out / "runs" / "*.h5"))
    with h5py.File(f, "r") as h:
        assert json.loads(h.attrs["engine_options"])["drop_bond_shear"] is True
        assert h.attrs["engine"] == "liggghts"
