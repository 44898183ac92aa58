"""The engine process's entry: ``/usr/bin/python3 -m shpbkit.engines.child [--serve]``.

Reads its job (shpbkit.engines.messages.Job) as one JSON line on stdin (or, for the ranks of an
MPI run, from the environment variable SHPB_JOB), finds the engine in the registry and calls
``engine.run(job, emit)``, which imports the engine's adapter here, in this process.  With
``--serve`` it runs one job per stdin line and answers each with a SHPB-DONE line (a failing job
does not stop it).

Tied to its parent: the kernel sends it SIGTERM when the process that started it dies
(prctl PR_SET_DEATHSIG), and SIGTERM ends it through SystemExit, so that the result writer's
``finally`` removes a partial file.  If the parent is already gone when it starts, it exits.

Started by the kit (shpbkit.engines.launch.start), its environment names the engine
(``SHPB_PRELOAD``): it imports that engine's adapter (YADE: ~1 s) *before* it reads its job, so
that the import overlaps the kit's own checks (model, critical time step), which the kit does
after it has started this process (docs/benchmarks.md, "Start-up").  The job's engine is still the
one that runs (the same module, imported once).  An engine that declares ``quick_exit`` ends this
process, once its job is done and every ``finally`` has run, by ``os._exit`` after the ``atexit``
handlers and a flush of stdout/stderr: the interpreter's teardown of YADE's plugins (~0.1 s)
writes nothing.
"""
from __future__ import annotations

import ctypes
import os
import shutil
import signal
import sys
import tempfile
import traceback

PR_SET_DEATHSIG = 1


def tie_to_parent(expected_parent=None):
    """SIGTERM to this process when its parent dies; exit now if the parent is already gone."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_DEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):
        pass
    if expected_parent is not None and (os.getppid() == 1 or not _exists(expected_parent)):
        sys.exit(143)


def _exists(pid: int) -> bool:
    """(A wrapper between the kit and this process may be its parent: the kit must still exist.)"""
    from postprocess.schema import pid_alive
    return pid_alive(pid)
    return True


def _on_term(signum, frame):
    raise SystemExit(128 + signum)


def emit(line: str):
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


def load(eng):
    """Import the engine's adapter.  The engine's libraries are imported with SIGTERM blocked: a
    SIGTERM that arrives during their (C-level) initialisation is then delivered after it, as
    SystemExit in Python code, so that the temporary folder and a partial result are still removed
    (measured: killed during YADE's import, the process ended without its `finally`)."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
    try:
        return eng.load_adapter()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def preload(serve: bool):
    """Import the adapter of the engine named by ``SHPB_PRELOAD`` (if any) before the job is read.
    An engine that is not known here, or (for a persistent process) an adapter that fails to
    import, is left to the job, which reports it as before."""
    from .base import PRELOAD_ENV, REGISTRY
    eng = REGISTRY.get(os.environ.get(PRELOAD_ENV, ""))
    if eng is None:
        return None
    if serve:
        try:
            load(eng)
        except Exception:  # noqa: BLE001 - the first job imports it again and reports the error
            return None
    else:
        load(eng)
    return eng


def run_one(job):
    from .base import get_engine
    eng = get_engine(job.engine)
    load(eng)
    return eng.run(job, emit)


def main(argv=None) -> int:
    from . import messages as MSG
    argv = sys.argv[1:] if argv is None else argv
    env_job = os.environ.get(MSG.JOB_ENV)
    parent = os.environ.get("SHPB_PARENT_PID")
    # an MPI rank's parent is mpirun, not the kit: it is tied to mpirun
    tie_to_parent(int(parent) if parent and not env_job else None)
    signal.signal(signal.SIGTERM, _on_term)
    if env_job:                      # an MPI rank: mpirun's process owns the temporary folder
        return _main(argv, env_job)
    # a private temporary folder for whatever the engine's libraries put there (OpenMPI's session
    # folder, which it leaves behind when it is not finalised), removed on the way out
    tmp = tempfile.mkdtemp(prefix="shpb-engine-")
    os.environ["TMPDIR"] = tmp
    try:
        return _main(argv, None)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _main(argv, env_job) -> int:
    from . import messages as MSG
    if not env_job:
        preload("--serve" in argv)
    if "--serve" in argv:
        for line in sys.stdin:
            if not line.strip():
                continue
            try:
                out = run_one(MSG.read_job(line))
                emit(MSG.done(True, out=out or ""))
            except Exception as e:  # noqa: BLE001 - report and go on with the next job
                traceback.print_exc(file=sys.stdout)
                emit(MSG.done(False, error=f"{type(e).__name__}: {e}"))
        return 0
    line = env_job if env_job else sys.stdin.readline()
    if not line.strip():
        sys.stderr.write("ERROR: no job on stdin (expected one JSON line, see shpbkit/engines/messages.py)\n")
        return 2
    out = run_one(MSG.read_job(line))
    if out:
        emit(MSG.result(out))
    return 0


def quick_exit_allowed() -> bool:
    """True if every engine whose adapter this process imported declares ``quick_exit``."""
    from .base import REGISTRY
    loaded = [e for e in REGISTRY.values() if e.adapter and e.adapter in sys.modules]
    return bool(loaded) and all(getattr(e, "quick_exit", False) for e in loaded)


def end(rc: int):
    """Exit with ``rc``: by ``os._exit`` after the atexit handlers and a flush of stdout/stderr
    when :func:`quick_exit_allowed`, else as usual (``sys.exit``)."""
    if quick_exit_allowed():
        import atexit
        atexit._run_exitfuncs()
        for f in (sys.stdout, sys.stderr):
            try:
                f.flush()
            except (OSError, ValueError):
                pass
        os._exit(rc if isinstance(rc, int) else 1)
    sys.exit(rc)


if __name__ == "__main__":
    end(main())
