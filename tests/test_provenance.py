"""One kit_version for simulations and lab records: the checkout's commit, '-dirty' with uncommitted
changes to tracked files, 'unknown' outside git."""
import os
import subprocess

import numpy as np

import postprocess.lab
import shpbkit.engines
import shpbkit.results
from postprocess.provenance import kit_version


def _checkout_version():
    """The checkout's commit as git itself tells it (independent of kit_version's code)."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    head = subprocess.run(["git", "-C", root, "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", root, "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True).stdout.strip()
    return head + ("-dirty" if dirty else "")


def test_a_simulation_file_records_the_checkout_commit_and_its_command(tmp_path):
    """write_run (the engines' writer) stores the commit git reports and the command line it is
    given; a file of the toy recording (no engine: nothing moves) is enough."""
    from postprocess.schema import read_result
    from shpbkit import model as M
    from shpbkit.params import parse_params
    from shpbkit.recording import Recording
    model = M.build_model(parse_params({"duration": 2e-6, "specimen": "none"}))
    rec = Recording(model, 1e-7).finish()
    rec.sig["time"][:] = np.arange(rec.n_steps) * 1e-7
    out = shpbkit.results.write_run(model, str(tmp_path / "r.h5"), rec, {"dt": 1e-7}, "toy", "toy 0",
                                    command="shpb run --out r.h5")
    r = read_result(out)
    a = r["attrs"]
    assert a["kit_version"] == _checkout_version() != "unknown"
    assert a["command"] == "shpb run --out r.h5" and a["engine"] == "toy" and a["engine_version"] == "toy 0"


def test_one_implementation_serves_runs_and_lab_records():
    assert shpbkit.engines.kit_version is kit_version
    assert shpbkit.results.kit_version is kit_version
    assert postprocess.lab.kit_version is kit_version


def test_commit_dirty_and_unknown(tmp_path):
    assert kit_version(str(tmp_path)) == "unknown"
    git = ["git", "-C", str(tmp_path), "-c", "user.email=t@t", "-c", "user.name=t"]
    subprocess.run(git + ["init", "-q"], check=True)
    (tmp_path / "f.txt").write_text("a\n")
    subprocess.run(git + ["add", "f.txt"], check=True)
    subprocess.run(git + ["commit", "-qm", "x"], check=True)
    head = subprocess.run(git + ["rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    assert kit_version(str(tmp_path)) == head
    (tmp_path / "new.txt").write_text("untracked files do not count\n")
    assert kit_version(str(tmp_path)) == head
    (tmp_path / "f.txt").write_text("b\n")
    assert kit_version(str(tmp_path)) == head + "-dirty"
