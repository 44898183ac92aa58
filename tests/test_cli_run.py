"""./shpb run: bad input writes nothing, the same case gives the same file, no listening socket."""
import os
import subprocess

import pytest

from postprocess.schema import compare_files, read_result
from sockets import control, listeners_while_running
from shpbkit.engines import ROOT, engine_env

SHPB = os.path.join(ROOT, "shpb")


def shpb(*args, **kw):
    return subprocess.run([SHPB, *args], capture_output=True, text=True, timeout=600, **kw)


@pytest.mark.parametrize("setting,words", [
    ("v0=-3", ["'v0'", "-3", "(0, 100]"]),
    ("nonsense=1", ["'nonsense'", "a parameter key"]),
    ("specimen=cube", ["'specimen'", "cube", "'lattice'"]),
    ("n=1", ["'n'", "[3,"]),
])
def test_bad_value_exits_nonzero_and_writes_nothing(tmp_path, setting, words):
    out = tmp_path / "r.h5"
    p = shpb("run", "--set", setting, "--out", str(out))
    assert p.returncode == 2
    for w in words:
        assert w in p.stderr
    assert "Traceback" not in p.stderr
    assert list(tmp_path.iterdir()) == []


def test_existing_result_survives_a_bad_run(tmp_path):
    out = tmp_path / "r.h5"
    out.write_bytes(b"precious")
    p = shpb("run", "--set", "lam=-1", "--out", str(out))
    assert p.returncode == 2 and out.read_bytes() == b"precious"


def test_help_on_every_subcommand():
    from shpbkit.cli import build_parser
    _, sub = build_parser()
    subs = list(sub.choices)
    assert {"run", "summary", "report", "calibrate", "import-lab"} <= set(subs)
    for s in subs:
        h = shpb(s, "--help")
        assert h.returncode == 0 and "usage" in h.stdout, s


@pytest.mark.engine
def test_same_case_twice_gives_identical_datasets(tmp_path, yade_available):
    """Fracturing case (sigma_r = 2 MPa), shortened: every dataset and attribute identical apart
    from the creation time, wall times and the command line."""
    files = []
    for k in range(2):
        f = tmp_path / f"r{k}.h5"
        p = shpb("run", "--quiet", "--set", "sigma_r=2e6", "--set", "duration=3e-4", "--out", str(f))
        assert p.returncode == 0, p.stderr
        files.append(str(f))
    assert len(read_result(files[0])["failures/time"]) > 10
    assert compare_files(*files, ignore_attrs=("created", "wall_time_s", "sim_wall_time_s", "command")) == []


@pytest.mark.engine
def test_run_opens_no_listening_socket(tmp_path, yade_available):
    seen, rc = listeners_while_running([SHPB, "run", "--quiet", "--set", "duration=3e-4",
                                         "--out", str(tmp_path / "r.h5")])
    assert rc == 0
    assert seen == set()


@pytest.mark.engine
def test_socket_detector_sees_yade_executable_ports(tmp_path, yade_available):
    """Control for the test above: the `yade` executable does open its ports (9000, 21000), and
    the detector sees them.  Detector and yade run together in a private network namespace, so
    the control itself opens nothing reachable from outside."""
    script = tmp_path / "idle.py"
    script.write_text("import time\ntime.sleep(3)\n")
    seen, rc = control(["yade", "-n", "-x", str(script)], cwd=str(tmp_path))
    assert seen >= 2, "the detector saw fewer than 2 listening sockets of `yade -n -x` (expected 9000, 21000)"


def test_the_command_runs_its_own_code_from_any_folder(tmp_path):
    """Started from a folder that holds a package named shpbkit (another checkout, a user's
    folder), ./shpb still runs this checkout's code: the current folder is not on its module path."""
    fake = tmp_path / "shpbkit"
    fake.mkdir()
    (fake / "__init__.py").write_text("")
    (fake / "cli.py").write_text("print('HIJACKED')\n")
    r = shpb("params", cwd=str(tmp_path))
    assert r.returncode == 0 and "HIJACKED" not in r.stdout and "v0" in r.stdout, r.stdout + r.stderr
