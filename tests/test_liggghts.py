"""The LIGGGHTS path on its own: the default model runs with no engine option, the result schema,
chunked native runs equal to a step-by-step run, the scene's private working folder, no MPI.
LIGGGHTS runs for real (a missing engine is a failure)."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from shpbkit.engines import run_case  # noqa: E402
from shpbkit.params import DEFAULTS  # noqa: E402
from postprocess.schema import read_result, validate  # noqa: E402

pytestmark = pytest.mark.engine
SHORT = DEFAULTS


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    """./shpb run --engine liggghts with the default model, no parameter and no engine option: exit 0."""
    d = tmp_path_factory.mktemp("lig")
    out = str(d / "default.h5")
    r = subprocess.run([os.path.join(ROOT, "shpb"), "run", "--quiet", "--engine", "liggghts",
                        "--out", out], capture_output=True, text=True,
                       cwd=str(d), timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    return out


def test_schema_and_engine(default_run):
    validate(default_run)
    r = read_result(default_run)
    assert r["attrs"]["engine"] == "liggghts"
    assert r["attrs"]["engine_version"].startswith("LIGGGHTS") and "add-on" in r["attrs"]["engine_version"]
    assert json.loads(r["attrs"]["engine_options"]) == {"drop_bond_shear": False}
    assert r["run"]["mpi_processes"] == 1
    assert r["run"]["grain_inertia_factor"] == 0.5
    assert r["run"]["bond_shear_stiffness_used"] > 0          # the model's bonds: normal + shear springs
    assert len(r["failures/time"]) > 0                         # the criterion ran in the add-on
    assert set(np.unique(r["failures/mode"])) <= {0, 1}
    assert np.asarray(r["energy/friction_work"])[-1] > 0      # friction on, booked
    # no working folder beside the result (a private temporary one, removed)
    assert not [f for f in os.listdir(os.path.dirname(default_run)) if f.endswith(".liggghts")]


def test_summary_and_report_cli(default_run, tmp_path):
    for cmd in (["summary", default_run], ["report", default_run, "--out", str(tmp_path / "rep")]):
        p = subprocess.run([os.path.join(ROOT, "shpb")] + cmd, capture_output=True, text=True, cwd=ROOT)
        assert p.returncode == 0, p.stderr[-2000:]


def test_reproducible_bit_for_bit(default_run, tmp_path):
    """The same inputs, the same numbers (every dataset), also with another working folder."""
    out = str(tmp_path / "again.h5")
    run_case(SHORT, out, engine="liggghts")
    a, b = read_result(default_run), read_result(out)
    for k in ("time", "bars/incident_gauge_strain", "bars/transmitted_gauge_strain", "interface/P1", "interface/P2",
              "snapshots/grain_position", "snapshots/bond_intact", "energy/total", "failures/time", "failures/N"):
        assert np.array_equal(np.asarray(a[k]), np.asarray(b[k])), k


def test_chunked_run_equals_steps(tmp_path):
    """Native ``run N`` chunks (the driver's way) and runs of 7 steps give the same bits: a
    fix re-set-up at the start of a chunk re-applies that step's forces and changes no state."""
    env = dict(os.environ, OMPI_MCA_ess_singleton_isolated="1", OMPI_MCA_btl="self,vader")
    code = r"""
import sys, numpy as np
sys.path.insert(0, %r)
from shpbkit import model as M
from shpbkit.params import DEFAULTS
from liggghts_inputs.shpb_liggghts import Scene
m = M.build_model(DEFAULTS.replace(sigma_r=2e6))
dt = M.time_step(m)
out = []
for steps in ((1999,), tuple(range(0, 2000, 7)) + (1999,)):
    sc = Scene(m, dt, 2000, 50)
    for it in steps:
        sc.step_to(it)
    out.append((sc.signals(0, 2000), sc.failures(), sc.snapshot(39)[0]))
    sc.close()
(a, fa, pa), (b, fb, pb) = out
assert len(fa) > 0, "no failure in the window"
assert np.array_equal(a, b) and np.array_equal(fa, fb) and np.array_equal(pa, pb)
print("OK")
""" % ROOT
    r = subprocess.run(["/usr/bin/python3", "-c", code], capture_output=True, text=True, env=env, timeout=900)
    assert r.returncode == 0 and "OK" in r.stdout, r.stderr[-3000:]


def test_mpi_is_refused_with_one_line():
    from shpbkit.engines import get_engine
    from shpbkit.engines.base import EngineOptions
    from shpbkit.errors import OptionError
    with pytest.raises(OptionError) as e:
        get_engine("liggghts").check(DEFAULTS, EngineOptions(mpi_ranks=2))
    assert "mpi_ranks" in str(e.value) and "\n" not in str(e.value)


def test_private_folder_and_no_session_files_after_sigkill(tmp_path):
    """A run's scene files and OpenMPI's session files live in a private folder of its own in
    TMPDIR (two runs never share one, whatever their --out); a run killed with SIGKILL leaves only
    that folder, and the next LIGGGHTS run removes it (its process is gone).  Nothing of OpenMPI is
    left in TMPDIR itself."""
    env = dict(os.environ, TMPDIR=str(tmp_path), OMPI_MCA_ess_singleton_isolated="1", OMPI_MCA_btl="self,vader")
    code = r"""
import os, signal, sys
sys.path.insert(0, %r)
from shpbkit import model as M
from shpbkit.params import DEFAULTS
from liggghts_inputs.shpb_liggghts import Scene
m = M.build_model(DEFAULTS)
a, b = Scene(m, M.time_step(m), 50, 10), Scene(m, M.time_step(m), 50, 10)
assert a.dir != b.dir and os.stat(a.dir).st_mode & 0o077 == 0
a.step_to(20); b.step_to(10)
print(a.dir, flush=True)
if sys.argv[1] == "kill":
    os.kill(os.getpid(), signal.SIGKILL)
a.close(); b.close()
""" % ROOT
    r = subprocess.run(["/usr/bin/python3", "-c", code, "kill"], capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == -9, r.stderr[-2000:]
    left = sorted(os.listdir(tmp_path))
    assert len(left) == 2 and all(f.startswith("shpb-liggghts-") for f in left), left   # no ompi.* in TMPDIR
    assert any(f.startswith("ompi.") for d in left for f in os.listdir(tmp_path / d))   # the session files were inside
    r = subprocess.run(["/usr/bin/python3", "-c", code, "close"], capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert os.listdir(tmp_path) == []          # the killed run's folders removed, this run's own too
