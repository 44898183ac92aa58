"""Running one case on an engine: the port-free launcher and the process boundary.

``run_case`` checks everything before it writes anything or hands over a job (engine, options,
parameters, the time step against the critical one); the engine process, ``engine.command(options)``
(by default ``/usr/bin/python3 -m shpbkit.engines.child``), gets the job as ONE line of JSON on its
stdin (shpbkit.engines.messages): never a yade-batch table, never YADE's ``eval``.  So that the
engine's import (YADE: ~1 s) overlaps the kit's own checks, the process is started as soon as the
cheap checks pass (engine known, options allowed, the result's folder exists: :func:`start_early`)
and waits for its job, having imported its adapter; a check that fails after that stops it (its
process group, waited for) before the error goes on: a refused run leaves nothing running and
nothing written.

The engine process is tied to the kit's process: it asks the kernel for SIGTERM when its parent
dies (``prctl(PR_SET_DEATHSIG)``, shpbkit.engines.child), runs in a process group of its own,
and when the kit's process is interrupted (SIGINT, or SIGTERM through the command line's
handler) the whole group is stopped before the error goes on.  An engine process that is
stopped removes its partial result (results are written to a temporary file and renamed): a
killed run leaves no result and no temporary folder.
"""
from __future__ import annotations

import os
import signal
import subprocess
import tempfile
import threading
from typing import Callable, Dict, Optional

from ..errors import EngineError
from ..params import DEFAULTS, Params
from . import messages as MSG
from .base import (DEFAULT_OPTIONS, PERSISTENT, PRELOAD_ENV, EngineOptions, python_env, refuse_retired_env,
                   user_command)

from .base import PARENT_ENV, engine_env  # noqa: E402,F401


def changed(p: Params) -> Dict:
    """Parameters that differ from the defaults."""
    d, base = p.to_dict(), DEFAULTS.to_dict()
    return {k: v for k, v in d.items() if v != base[k]}


def check_engine(p: Params, engine="yade", options: Optional[EngineOptions] = None):
    """The cheap part of :func:`prepare` (no model built): no retired environment variable, the
    engine exists and can run these parameters with these options.  Returns (engine, options)."""
    from .base import get_engine
    refuse_retired_env()
    eng = get_engine(engine) if isinstance(engine, str) else engine
    options = DEFAULT_OPTIONS if options is None else options
    eng.check(p, options)
    return eng, options


def prepare(p: Params, engine="yade", options: Optional[EngineOptions] = None):
    """Everything checked before a run starts: the engine exists, it can run these parameters with
    these options, the model builds (calibration found) and ``dt`` is not above the critical step.
    Returns (engine, options, model).  Raises the kit's one-line errors; writes nothing."""
    from ..model import build_model, time_step
    eng, options = check_engine(p, engine, options)
    from .packer import ensure
    ensure(p)                 # a packing is made (by YADE) before the model is built of it
    model = build_model(p)    # built once in this process (shared with check_work and the sweep's plan)
    time_step(model)          # ParameterError if dt is above the critical step
    return eng, options, model


def pump(lines, lf, on_line, tail, stop=None):
    """Copy an engine's output lines to the log file ``lf`` (if any) and to ``on_line``, keeping
    the last 20 in ``tail``; return the first line for which ``stop(line)`` is true (not copied)."""
    for line in lines:
        if stop and stop(line):
            return line
        if lf:
            lf.write(line)
        tail[:] = (tail + [line.rstrip()])[-20:]
        if on_line:
            on_line(line.rstrip("\n"))
    return None


def stop_group(proc: subprocess.Popen, grace: float = 5.0):
    """SIGTERM to the process group of ``proc`` (it leads its own), SIGKILL after ``grace`` s."""
    if proc.poll() is not None:
        return
    for sig, wait in ((signal.SIGTERM, grace), (signal.SIGKILL, grace)):
        try:
            os.killpg(proc.pid, sig)
        except OSError:
            pass
        try:
            proc.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


def start(eng, options: EngineOptions, cwd: str, serve: bool = False) -> subprocess.Popen:
    """Start an engine process in ``cwd`` (own process group; stdin, stdout piped; stderr joined to
    stdout).  It imports the engine's adapter at once (``SHPB_PRELOAD``, shpbkit.engines.child)
    and then waits for its job on stdin.  ``proc.shpb_for`` says what it was started for."""
    env = engine_env(eng, options)
    env[PRELOAD_ENV] = eng.name
    proc = subprocess.Popen(eng.command(options, serve=serve), cwd=cwd, env=env,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            bufsize=1, process_group=0)
    proc.shpb_for = (eng.name, options, os.path.abspath(cwd), serve)
    return proc


def start_early(p: Params, out: str, engine="yade", options: Optional[EngineOptions] = None):
    """The engine process of ``run_case(p, out, engine, options=options)``, started now, before the
    model is built and its critical step solved, so that the engine's import overlaps that work;
    hand it to run_case (``started=``), which stops it if a check fails.  Only after the cheap
    checks (:func:`check_engine`) and if the result's folder exists (the process runs there);
    else None: nothing is started, and run_case reports the error, or starts the process itself.
    A caller that does not hand it over stops it (:func:`stop_group`)."""
    from ..errors import KitError
    try:
        eng, options = check_engine(p, engine, options)
    except KitError:
        return None
    folder = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(folder):
        return None
    try:
        return start(eng, options, folder)
    except OSError:      # (the engine's command cannot start: run_case reports it after its checks)
        return None


class _Worker:
    """A long-lived engine process (``child --serve``): the engine imported once, one job per line
    (saves YADE's ~1.4 s start-up per run in sweeps).  Used by one thread."""

    def __init__(self, eng, options):
        self.key = (eng.name, options)
        self.proc = start(eng, options, tempfile.gettempdir(), serve=True)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def run(self, job: MSG.Job, lf, on_line):
        """Returns (ok, message, tail)."""
        tail = []
        try:
            self.proc.stdin.write(MSG.job_line(job) + "\n")
            self.proc.stdin.flush()
        except BrokenPipeError:
            pass                           # it has ended: reported below with its exit code
        done = pump(self.proc.stdout, lf, on_line, tail, stop=MSG.is_done)
        if done is not None:
            msg = MSG.read_done(done)
            return msg["ok"], msg.get("error", ""), tail
        return False, f"the worker process ended (exit code {self.proc.wait()})", tail

    def close(self):
        stop_group(self.proc, grace=2.0)


_local = threading.local()


def _worker(eng, options) -> _Worker:
    w = getattr(_local, "worker", None)
    if w is None or not w.alive() or w.key != (eng.name, options):
        if w is not None:
            w.close()
        w = _local.worker = _Worker(eng, options)
    return w


def run_case(p: Params, out: str, engine="yade", log: Optional[str] = None,
             on_line: Optional[Callable[[str], None]] = None, description: str = "",
             persistent: bool = False, options: Optional[EngineOptions] = None,
             command: Optional[str] = None, on_start: Optional[Callable[[], None]] = None,
             started: Optional[subprocess.Popen] = None) -> str:
    """Run one case; return the result path.  Everything is checked first (:func:`prepare`).  The
    engine's output goes to ``log`` (default: beside ``out`` with suffix .log) and line by line to
    ``on_line``.  ``persistent`` (engines with capability 'persistent') reuses this thread's engine
    process instead of starting one per case (unless the environment says SHPB_PERSISTENT=0); the
    result file is the same (tested).  ``command`` is stored as the result's provenance (default:
    this process's command line); ``on_start`` is called once everything is checked.  ``started``:
    the process :func:`start_early` started for this run (run_case owns it from here: it is used,
    or stopped); otherwise, without a persistent process, run_case starts one itself before the
    model is built (:func:`start_early`).  If a check fails, the process is stopped before the error
    goes on."""
    procs = [started]
    try:
        return _run_case(p, out, engine, log, on_line, description, persistent, options, command, on_start,
                         procs)
    except BaseException:   # a failed check, or interrupted (SIGINT, the command line's SIGTERM handler)
        for proc in procs:
            if proc is not None:
                stop_group(proc)
        raise


def _use_worker(eng, persistent: bool) -> bool:
    return persistent and PERSISTENT in eng.capabilities and os.environ.get("SHPB_PERSISTENT", "1") != "0"


def _run_case(p, out, engine, log, on_line, description, persistent, options, command, on_start, procs) -> str:
    """run_case's body; ``procs[-1]`` is the engine process started for it (run_case stops every
    process in ``procs`` if this raises)."""
    from ..errors import KitError
    from ..model import critical_time_step
    from .base import get_engine
    proc = procs[-1]
    if proc is None:
        try:
            eng0 = get_engine(engine) if isinstance(engine, str) else engine
        except KitError:
            eng0 = None             # prepare reports it
        if eng0 is not None and not _use_worker(eng0, persistent):
            proc = start_early(p, out, eng0, options)
            procs.append(proc)
    eng, options, model = prepare(p, engine, options)
    if on_start:
        on_start()
    out = os.path.abspath(out)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    log = log or os.path.splitext(out)[0] + ".log"
    # unnamed: the changed parameters name the case (as a yade-batch table would)
    description = description or (",".join(f"{k}={v}" for k, v in sorted(changed(p).items())) or "base")
    job = MSG.Job(engine=eng.name, params=p.to_dict(), out=out, options=eng.stored_options(options),
                  description=description, command=user_command() if command is None else command,
                  critical_dt=critical_time_step(model))   # solved here once: the engine takes it
    tail = []
    argv = " ".join(eng.command(options))
    worker = _use_worker(eng, persistent)
    if proc is not None and (worker or getattr(proc, "shpb_for", None)
                             != (eng.name, options, os.path.dirname(out), False)):
        stop_group(proc)            # not the process this run needs
        proc = None
    with open(log, "w") as lf:
        if worker:
            w = _worker(eng, options)
            argv = " ".join(eng.command(options, serve=True))
            try:
                ok, err, tail = w.run(job, lf, on_line)
            except BaseException:
                w.close()
                raise
            rc = 0 if ok else 1
            if err:
                tail.append(err)
        else:
            if proc is None:
                proc = start(eng, options, os.path.dirname(out))
                procs.append(proc)
            try:
                try:
                    proc.stdin.write(MSG.job_line(job) + "\n")
                    proc.stdin.close()
                except BrokenPipeError:    # it ended before reading its job: its output says why
                    pass
                pump(proc.stdout, lf, on_line, tail)
                rc = proc.wait()
            except BaseException:   # interrupted (SIGINT, the command line's SIGTERM handler): stop the engine
                stop_group(proc)
                raise
    if rc != 0 or not os.path.exists(out):
        errs = [t for t in tail if "Error" in t or "ERROR" in t] or tail[-3:]
        raise EngineError(eng.name, argv, os.path.dirname(out), rc, (errs[-1] if errs else "no output")
                          + f" (log: {log})")
    return out
