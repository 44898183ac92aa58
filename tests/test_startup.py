"""Start-up of a run (issue 19, docs/benchmarks.md "Start-up"): YADE imported without IPython
(yade_scripts/quick_start.py), the engine process started before the kit's model checks and
stopped when they refuse the run, the engine's critical step taken without scipy, the run-only
parser, the quick exit of YADE's process."""
import json
import os
import signal
import subprocess
import sys
import time
import types

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from shpbkit.engines import base as B  # noqa: E402
from shpbkit.engines import launch as L  # noqa: E402
from shpbkit.errors import ParameterError  # noqa: E402
from shpbkit.params import parse_params  # noqa: E402

QUICK = dict(specimen="none", duration=5e-5)   # the bars alone, shortened: ~1 s of engine


@pytest.fixture
def quick_start(monkeypatch):
    """yade_scripts.quick_start imported in this process without importing YADE (a stand-in
    ``yade`` module makes its import_yade() a no-op); removed again afterwards."""
    monkeypatch.setitem(sys.modules, "yade", types.ModuleType("yade"))
    monkeypatch.delitem(sys.modules, "yade_scripts.quick_start", raising=False)
    import importlib
    qs = importlib.import_module("yade_scripts.quick_start")
    yield qs
    sys.modules.pop("yade_scripts.quick_start", None)


# ------------------------------------------------------------------------------------------------
# the stand-in for IPython (in this process: no engine)
# ------------------------------------------------------------------------------------------------
def test_the_stand_in_reads_the_installed_version_and_gives_the_real_ipython(quick_start, monkeypatch):
    """Catches a version read from somewhere else than the installed IPython (yade.runtime's
    ipython_version would change), a stand-in whose attributes are not the real ones, and one that
    stays in sys.modules once the real IPython is needed."""
    import IPython as real
    assert quick_start.installed_ipython_version() == real.__version__
    monkeypatch.delitem(sys.modules, "IPython")
    lazy = quick_start.install()
    assert lazy is not None and sys.modules["IPython"] is lazy and lazy.__version__ == real.__version__
    assert quick_start.install() is None            # IPython (the stand-in) is there: nothing more
    assert lazy.get_ipython is real.get_ipython     # any other attribute: the real one's
    now = sys.modules["IPython"]                    # ... which has replaced the stand-in
    assert now is not lazy and now.__file__ == real.__file__ and now.get_ipython is real.get_ipython
    assert lazy.version_info == real.version_info
    quick_start.uninstall(lazy)                     # not the stand-in any more: left alone
    assert sys.modules["IPython"] is now


def test_no_stand_in_when_ipython_is_imported_or_not_found(quick_start, monkeypatch):
    import IPython  # noqa: F401
    assert quick_start.install() is None
    monkeypatch.delitem(sys.modules, "IPython")
    monkeypatch.setattr(quick_start, "installed_ipython_version", lambda: None)
    assert quick_start.install() is None and "IPython" not in sys.modules


def test_an_unused_stand_in_is_taken_out_after_the_import(quick_start, monkeypatch):
    """A stand-in left in sys.modules would break ``import IPython.core.release`` (the package
    would be imported twice)."""
    monkeypatch.delitem(sys.modules, "IPython", raising=False)
    lazy = quick_start.install()
    quick_start.uninstall(lazy)
    assert "IPython" not in sys.modules


# ------------------------------------------------------------------------------------------------
# the engine process's import of YADE (processes)
# ------------------------------------------------------------------------------------------------
_PROBE = ("import json, sys\n"
          "{imp}\n"
          "import yade.runtime as r\n"
          "heavy = sorted(m for m in ('IPython', 'jedi', 'prompt_toolkit', 'pygments') if m in sys.modules)\n"
          "doc = dict(heavy=heavy, version=r.ipython_version)\n"
          "{after}\n"
          "print('PROBE ' + json.dumps(doc))\n")


def _probe(imp, after="", timeout=120):
    code = _PROBE.format(imp=imp, after=after)
    p = subprocess.run([B.PYTHON, "-c", code], env=B.engine_env("yade"), capture_output=True, text=True,
                       timeout=timeout, cwd="/")
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    return json.loads([x for x in p.stdout.splitlines() if x.startswith("PROBE ")][-1][6:])


def test_the_adapter_imports_yade_without_ipython_and_the_same_ipython_version(yade_available):
    """Through the adapter (what the engine process imports): no IPython, jedi, prompt_toolkit;
    yade.runtime.ipython_version as with YADE's own import; yade.runtime.IPython still reaches the
    real IPython, and ``import IPython.core.release`` afterwards is the ordinary import.  Catches
    the stand-in not installed (or installed after YADE), a wrong version, a broken hand-over."""
    after = ("import IPython.core.release as rel\n"
             "doc.update(real=r.IPython.get_ipython.__module__, same=sys.modules['IPython'].__version__ == rel.version,"
             " cls=type(sys.modules['IPython']).__name__)")
    ours = _probe("import yade_scripts.yade_adapter", after)
    plain = _probe("import yade")
    assert ours["heavy"] == [] and "IPython" in plain["heavy"] and "jedi" in plain["heavy"]
    assert ours["version"] == plain["version"] >= 800
    assert ours["real"].startswith("IPython.") and ours["same"] and ours["cls"] == "module"


def test_the_packer_imports_yade_without_ipython():
    src = open(os.path.join(ROOT, "yade_scripts", "pack.py")).read()
    assert src.index("import yade_scripts.quick_start") < src.index("\nimport yade ")


# ------------------------------------------------------------------------------------------------
# the engine process started early, stopped when a check refuses the run
# ------------------------------------------------------------------------------------------------
def _recording_start(monkeypatch):
    started = []
    real = L.start

    def start(*a, **kw):
        proc = real(*a, **kw)
        started.append(proc)
        return proc
    monkeypatch.setattr(L, "start", start)
    return started


def test_a_check_that_fails_after_the_start_stops_the_engine_process(tmp_path, monkeypatch, yade_available):
    """The model check fails while the engine process is importing YADE (SIGTERM blocked there):
    run_case raises the error only once the process has ended (reaped), with its private temporary
    folder removed, and writes nothing.  Catches an early process not stopped, stopped but not
    waited for, or killed without its clean-up (SIGKILL)."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setenv("TMPDIR", str(tmp))
    started = _recording_start(monkeypatch)

    def refuse(p, engine="yade", options=None):
        time.sleep(1.0)                    # the engine process is under way (importing YADE)
        raise ParameterError("dt", 1.0, "at most the critical time step")
    monkeypatch.setattr(L, "prepare", refuse)
    out = tmp_path / "res" / "r.h5"
    out.parent.mkdir()
    with pytest.raises(ParameterError):
        L.run_case(parse_params(QUICK), str(out))
    assert len(started) == 1, "the engine process was not started before the model check"
    assert started[0].poll() is not None, "the engine process outlived the refused run"
    assert os.listdir(tmp) == [] and os.listdir(out.parent) == []


def test_a_refused_command_line_run_leaves_no_engine_process(tmp_path, monkeypatch, yade_available):
    """./shpb run starts the engine process before check_work: a run that check_work refuses (dt
    above the critical step) stops it.  Catches the command line's own early start left running."""
    from shpbkit import cli
    started = _recording_start(monkeypatch)
    old = signal.getsignal(signal.SIGTERM)
    try:
        rc = cli.main(["run", "--set", "dt=1e-3", "--quiet", "--out", str(tmp_path / "r.h5")])
    finally:
        signal.signal(signal.SIGTERM, old)
    assert rc == 2 and len(started) == 1
    assert started[0].poll() is not None and os.listdir(tmp_path) == []


def test_an_early_started_run_gives_the_same_file(tmp_path, yade_available):
    """The engine process started before the checks (and importing its adapter before it reads the
    job) against one started after them (the result's folder did not exist yet: start_early
    declines): the same file, bit for bit."""
    p = parse_params(QUICK)
    early_out = tmp_path / "a" / "r.h5"
    early_out.parent.mkdir()
    proc = L.start_early(p, str(early_out))
    assert proc is not None
    L.run_case(p, str(early_out), description="same", command="x", started=proc)
    late_out = tmp_path / "b" / "r.h5"
    assert L.start_early(p, str(late_out)) is None      # no folder yet: nothing started
    L.run_case(p, str(late_out), description="same", command="x")
    from postprocess.schema import compare_files
    assert compare_files(str(early_out), str(late_out)) == []


def test_start_early_starts_nothing_for_a_refused_engine_or_option(tmp_path, monkeypatch):
    """Cheap checks first: no process for an option the engine refuses (the error comes from
    run_case, as before), none for an unknown engine."""
    started = _recording_start(monkeypatch)
    p = parse_params(QUICK)
    assert L.start_early(p, str(tmp_path / "r.h5"), "yade", B.EngineOptions(mpi_ranks=2)) is None
    assert L.start_early(p, str(tmp_path / "r.h5"), "nope") is None
    assert started == []


# ------------------------------------------------------------------------------------------------
# the engine process's own start-up and exit
# ------------------------------------------------------------------------------------------------
def test_a_handed_over_critical_step_needs_no_scipy():
    """The engine process takes the kit's critical step (job.critical_dt): the model's time step
    then imports no scipy (~60 ms).  Catches a critical_time_step that always goes to the solver."""
    code = ("import sys\n"
            "from shpbkit import model as M\n"
            "from shpbkit.params import DEFAULTS\n"
            "m = M.build_model(DEFAULTS)\n"
            "m._cache.setdefault('critical_dt', 5e-7)\n"
            "dt = M.time_step(m)\n"
            "print(dt == DEFAULTS.dt_safety * 5e-7, 'scipy.sparse' in sys.modules, 'shpbkit.stability' in sys.modules)\n")
    p = subprocess.run([B.PYTHON, "-c", code], env=B.python_env(), capture_output=True, text=True, timeout=60,
                       cwd="/")
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.split() == ["True", "False", "False"]


def test_only_yade_ends_by_quick_exit(monkeypatch):
    """YADE declares quick_exit; LIGGGHTS (whose library may buffer its own files) does not; a
    process that imported an engine without it ends as usual."""
    from shpbkit.engines import REGISTRY, child
    assert REGISTRY["yade"].quick_exit is True and REGISTRY["liggghts"].quick_exit is False
    for name in ("yade_scripts.yade_adapter", "liggghts_inputs.shpb_liggghts"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    assert not child.quick_exit_allowed()           # no adapter imported
    monkeypatch.setitem(sys.modules, "yade_scripts.yade_adapter", types.ModuleType("y"))
    assert child.quick_exit_allowed()
    monkeypatch.setitem(sys.modules, "liggghts_inputs.shpb_liggghts", types.ModuleType("l"))
    assert not child.quick_exit_allowed()


def test_the_run_only_parser_parses_a_run_as_the_whole_parser():
    from shpbkit.cli import build_parser
    argv = ["run", "--set", "v0=5", "--engine", "yade", "--engine-option", "mpi_ranks=1", "--quiet", "--out", "x.h5"]
    full, _ = build_parser()
    own, sub = build_parser(argv)
    assert set(sub.choices) == {"run", "params"}
    a, b = vars(full.parse_args(argv)), vars(own.parse_args(argv))
    assert {k: v for k, v in a.items() if k != "func"} == {k: v for k, v in b.items() if k != "func"}
    assert a["func"].__name__ == b["func"].__name__ == "cmd_run"
