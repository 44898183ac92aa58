"""``./shpb sweep TABLE --out DIR``: run a yade-batch table port-free, resumably, N jobs at once.

The table is the one ``yade-batch TABLE yade_scripts/shpb.py`` reads (Table I is
``yade_scripts/table1.table``); every model parameter (``./shpb params``) may be a column.  The
whole table is validated first (``shpbkit.table.read_table`` and ``build_model`` for each row):
an unknown column or a bad value is one line on stderr, exit status 2, and nothing runs.

Each row runs through :func:`shpbkit.engines.run_case` (``/usr/bin/python3`` + ``import yade``:
no network port, unlike ``yade-batch`` and ``yade``) in a worker thread, ``--jobs`` at a time.

Layout of DIR::

    runs/KEY.h5            a finished run (written atomically by the engine adapter)
    runs/KEY.log           its engine log
    runs/KEY.running.log   the log of a run in progress or killed midway (never a result)
    runs/KEY.failed.log    the log of a failed run
    sweep.csv, sweep.json  one row per table row: parameters + summary keys (units in the header
                           / in "units"); written by postprocess.sweep_report
    fig6_KEY.png, fig7_KEY.png   Figs. 6 and 7 for each swept parameter
    report/report.html     ``./shpb report DIR`` (postprocess.sweep_report.report_dir)

KEY is the first 16 hex digits of the SHA-256 of the canonical JSON of the run's parameters
(every one, except the later keys of shpbkit.params.LATER_KEYS while they hold their default, so
that the keys of older sweeps stay valid), the engine and its non-default options, so a run is
recognised by what it computes, not by its description or its line: a rerun skips every row whose
``runs/KEY.h5`` is a result file this kit would write now (:func:`reason_to_rerun`: schema, data
checksum, parameters, engine, engine version, the fingerprint of the sources that compute a run
(``physics_sha256``, shpbkit/fingerprint.py; not the commit: a commit to the docs or the batch
tools reruns nothing), calibration).  ``--force`` reruns every row; each old result stays until its rerun
replaces it.  Anything else in ``runs/`` (temporary
``.*.part`` files of a killed writer, ``*.running.log``) is never taken for a result.
"""
from __future__ import annotations

import collections
import fcntl
import hashlib
import io
import json
import os
import re
import shutil
import signal
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence

from .errors import KitError
from .params import FIELDS, Params, parse_assignments

RUNS = "runs"
TABLE1 = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "yade_scripts", "table1.table")


class SweepError(KitError):
    """A sweep cannot start (bad table, busy folder, unknown engine)."""


# ------------------------------------------------------------------------------------------------
# planning: rows -> keys -> what is finished
# ------------------------------------------------------------------------------------------------
def run_key(p: Params, engine: str, options=None) -> str:
    """The run's identity: hash of the canonical JSON of every parameter, the engine and the engine
    options it reads (shpbkit.engines.EngineOptions; left out while they are the defaults, so that
    such keys stay what they were)."""
    d = {"engine": engine, "params": p.to_dict()}
    if options is not None:
        from .engines import DEFAULT_OPTIONS, get_engine
        stored = get_engine(engine).stored_options(options)
        if stored != get_engine(engine).stored_options(DEFAULT_OPTIONS):
            d["options"] = stored
    text = json.dumps(d, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass
class Run:
    line: int
    description: str
    values: Dict
    params: Params
    key: str
    result: str
    status: str = "pending"          # pending, skipped, running, ran, failed
    message: str = ""
    log: str = ""
    wall: float = 0.0
    progress: float = 0.0
    started: float = 0.0
    rows: List = field(default_factory=list)   # (line, description) of duplicate rows sharing this run
    calibration: Dict = field(default_factory=dict)   # c_K, c_S of the current calibration table
    note: str = ""                   # the cost of a large run (shpbkit.model.check_work), said before it runs


def reason_to_rerun(path: str, p: Params, engine: str, trust: Optional[Dict] = None, options=None) -> Optional[str]:
    """None when ``path`` is a finished result of these parameters on this engine, else why not.

    What resume trusts (docs/sweep.md): a file that passes the schema check, whose data still match
    the checksum stored when it was written (``data_sha256``), whose stored ``params`` and
    ``engine`` equal the row's, and, given ``trust``, whose sources' fingerprint
    (``physics_sha256``, shpbkit/fingerprint.py; a file without it: its ``kit_version``),
    ``engine_version`` and lattice calibration (/run c_K, c_S) equal ``trust["physics_sha256"]``
    (``trust["kit_version"]``), ``trust["engine_version"]`` and ``trust["calibration"]`` (a key that
    is absent or None is not checked)."""
    if not os.path.isfile(path):
        return "no result file"
    from postprocess.schema import SchemaError, data_checksum, validate
    trust = trust or {}
    try:
        validate(path)
        import h5py
        with h5py.File(path, "r") as f:
            stored = json.loads(_s(f.attrs["params"]))
            eng = _s(f.attrs["engine"])
            kit = _s(f.attrs["kit_version"])
            phys = _s(f.attrs["physics_sha256"]) if "physics_sha256" in f.attrs else None
            eng_v = _s(f.attrs["engine_version"])
            calib = {k: f["run"].attrs.get(k) for k in ("c_K", "c_S")} if "run" in f else {}
            sha = _s(f.attrs["data_sha256"]) if "data_sha256" in f.attrs else None
            eopts = json.loads(_s(f.attrs["engine_options"])) if "engine_options" in f.attrs else None
            if sha is not None and sha != data_checksum(f):
                return "its data do not match the checksum stored when it was written (edited or damaged)"
    except (SchemaError, OSError, ValueError, KeyError, TypeError, RecursionError) as e:
        return f"not a valid result file ({e})"
    if sha is None:
        return "it has no data checksum (data_sha256: written by an older kit)"
    if eng != engine:
        return f"made by engine {eng!r}, not {engine!r}"
    if stored != json.loads(p.to_json()):
        return "its stored parameters differ from the row's"
    from .engines import DEFAULT_OPTIONS, get_engine
    want_opts = get_engine(engine).stored_options(DEFAULT_OPTIONS if options is None else options)
    if (eopts if eopts is not None else get_engine(engine).stored_options(DEFAULT_OPTIONS)) != want_opts:
        return f"made with engine options {eopts}, not {want_opts}"
    if phys is not None and trust.get("physics_sha256") is not None:
        if phys != trust["physics_sha256"]:   # the sources that compute a run differ (shpbkit/fingerprint.py)
            return (f"computed by other model sources (physics_sha256 {phys[:12]}..., this kit's "
                    f"{trust['physics_sha256'][:12]}...; kit {kit})")
    elif trust.get("kit_version") is not None and kit != trust["kit_version"]:
        return f"made by kit {kit}, this kit is {trust['kit_version']}"
    if trust.get("engine_version") is not None and eng_v != trust["engine_version"]:
        return f"made by {eng_v}, the installed engine is {trust['engine_version']}"
    want = trust.get("calibration")
    if want is not None:
        for k in ("c_K", "c_S"):
            v = calib.get(k)
            if v is None or not abs(float(v) - float(want[k])) <= 1e-12 * abs(float(want[k])):
                return f"made with lattice calibration {k} = {v}, the current calibration gives {want[k]}"
    return None


def current_trust(engine: str) -> Dict:
    """What resume trusts of this kit (:func:`reason_to_rerun`'s ``trust``, calibration aside)."""
    from .engines import kit_version
    from .fingerprint import physics_sha256
    return {"kit_version": kit_version(), "physics_sha256": physics_sha256(),
            "engine_version": installed_engine_version(engine)}


_KEY_NAME = re.compile(r"^[0-9a-f]{16}\.h5$")


def result_problem(path: str, trust: bool = True, _calib: Optional[Dict] = None) -> Optional[str]:
    """None when ``path`` (a file in a sweep's runs/) is a run that a resume would trust, else why
    not: its name is KEY.h5 with KEY the key of the parameters, engine and engine options stored in
    it (so a renamed, a rejected or a copied file is not counted), it is a simulation of this kit's
    parameters, and :func:`reason_to_rerun` accepts it: schema, data checksum, and, with ``trust``, this
    kit's model sources, engine version and calibration."""
    from .errors import ParameterError
    from .params import parse_params
    name = os.path.basename(path)
    if not _KEY_NAME.match(name):
        return "its name is not KEY.h5 of a finished run (a rejected, renamed or copied file)"
    from postprocess.schema import SchemaError, validate
    try:
        validate(path)
        import h5py
        with h5py.File(path, "r") as f:
            source = _s(f.attrs["source"])
            stored = json.loads(_s(f.attrs["params"]))
            engine = _s(f.attrs["engine"])
            eopts = json.loads(_s(f.attrs["engine_options"])) if "engine_options" in f.attrs else None
    except (SchemaError, OSError, ValueError, KeyError, TypeError, RecursionError) as e:
        return f"not a valid result file ({e})"
    if source != "simulation":
        return f"a {source!r} record, not a run"
    from .engines import REGISTRY, EngineOptions
    if engine not in REGISTRY:
        return f"made by engine {engine!r}, not one of {', '.join(REGISTRY)}"
    try:
        p = parse_params(stored)
        options = EngineOptions.from_dict(eopts) if isinstance(eopts, dict) else None
    except (ParameterError, TypeError, ValueError) as e:
        return f"its stored parameters or engine options are not this kit's ({e})"
    if run_key(p, engine, options) + ".h5" != name:
        return "its name is not the key of the parameters stored in it (renamed or edited)"
    t = None
    if trust:
        t = dict(current_trust(engine))
        ck = p.replace(seed=1).to_json()
        cache = _calib if _calib is not None else {}
        if ck not in cache:
            from .model import build_model
            try:
                cache[ck] = dict(build_model(p).calibration)
            except KitError as e:
                cache[ck] = f"no current calibration for it ({e})"
        if isinstance(cache[ck], str):
            return cache[ck]
        t["calibration"] = cache[ck]
    return reason_to_rerun(path, p, engine, t, options)


def usable_results(folder: str, trust: bool = True, stream=None) -> List[str]:
    """The result files in ``folder``/runs that :func:`result_problem` accepts; each other .h5 file
    there is named on ``stream`` (default stderr) with why it is not counted."""
    import glob
    stream = stream or sys.stderr
    good, calib = [], {}
    for f in sorted(glob.glob(os.path.join(glob.escape(folder), RUNS, "*.h5"))):
        why = result_problem(f, trust, calib)
        if why is None:
            good.append(f)
        else:
            stream.write(f"[collect] {f}: not counted: {why}\n")
    return good


def reusable(path: str, p: Params, engine: str, options=None, on_line=None) -> bool:
    """True if ``path`` is a finished result of exactly these parameters, engine and options that a
    resume would trust (``./shpb crosscheck --reuse``); else says why on ``on_line`` (a file made
    with other parameters is run again, never reported as these)."""
    if not os.path.exists(path):
        return False
    from .model import build_model
    trust = dict(current_trust(engine), calibration=dict(build_model(p).calibration))
    why = reason_to_rerun(path, p, engine, trust, options)
    if why is not None and on_line:
        on_line(f"{path} runs again: {why}")
    return why is None


_ENGINE_VERSION: Dict[str, Optional[str]] = {}


def installed_engine_version(engine: str) -> Optional[str]:
    """The version string the installed engine writes into its result files (``engine_version``),
    or None when the kit cannot ask it without a run (then resume does not check it).  YADE: asked
    once per process (``import yade.config`` in a child, ~1 s)."""
    if engine in _ENGINE_VERSION:
        return _ENGINE_VERSION[engine]
    v = None
    if engine == "yade":
        import subprocess
        from .engines import ROOT, yade_pythonpath
        try:   # (yade_scripts.quick_start: YADE imported without IPython, as in an engine process)
            env = dict(os.environ, PYTHONPATH=os.pathsep.join([yade_pythonpath(), ROOT]), PYTHONSAFEPATH="1")
            r = subprocess.run(["/usr/bin/python3", "-c", "import yade_scripts.quick_start, yade.config; "
                                "print('YADE ' + yade.config.version)"],
                               capture_output=True, text=True, timeout=60, env=env)
            lines = [x for x in r.stdout.splitlines() if x.startswith("YADE ")]
            v = lines[-1].strip() if r.returncode == 0 and lines else None
        except (OSError, KitError, subprocess.SubprocessError):
            v = None
    _ENGINE_VERSION[engine] = v
    return v


def _s(v):
    return v.decode() if isinstance(v, bytes) else str(v)


def table_message(e) -> str:
    """One line naming the file, line, column and value of a table's ParameterError."""
    if str(e.allowed).startswith("a parameter key"):
        return (f"{e.field}: unknown column (value {e.value!r}): not a model parameter; ./shpb params lists "
                f"them, and 'description' and 'out' columns are allowed")
    return f"{e.field}: value {e.value!r} is not allowed: expected {e.allowed}"


def plan(table: str, out: str, engine: str = "yade", base: Optional[Params] = None,
         seeds: Optional[int] = None, options=None) -> List[Run]:
    """Read and validate the whole table (ParameterError / CalibrationMissing naming the line) and
    map every row to its run; rows with equal parameters share one run.  ``seeds`` = N runs every
    row that has no ``seed`` column with seeds 1..N (an ensemble per row, docs/model.md)."""
    if seeds is not None and (isinstance(seeds, bool) or not isinstance(seeds, int) or not 1 <= seeds <= 10000):
        raise SweepError(f"--seeds {seeds!r} is not allowed: expected an integer from 1 to 10000")
    from .model import build_model
    from .table import read_table
    from .errors import ParameterError
    if not os.path.isfile(table):
        from postprocess.schema import check_input
        check_input(table, "table", error=SweepError)    # a FIFO or a device: one line, never opened
        raise SweepError(f"table {table!r}: no such file")
    try:
        jobs = read_table(table)
    except ParameterError as e:
        raise SweepError(table_message(e)) from None
    runs: Dict[str, Run] = {}
    order = []
    work_notes: Dict[str, Optional[str]] = {}
    for j in jobs:
        if j.env:
            raise SweepError(f"{table}:{j.line} column '!{sorted(j.env)[0]}' = {j.env[sorted(j.env)[0]]!r} is not "
                             f"allowed: ./shpb sweep does not set environment variables per row ('!' columns are "
                             f"yade-batch's); remove the column, or run the table with yade-batch")
        p = j.params
        if base is not None:
            from .params import parse_params
            try:
                p = parse_params(j.values, base=base)
            except ParameterError as e:
                raise SweepError(table_message(ParameterError(f"{table}:{j.line} column '{e.field}'", e.value,
                                                              e.allowed))) from None
        variants = [p] if not seeds or "seed" in j.values else [p.replace(seed=s_) for s_ in range(1, seeds + 1)]
        for p in variants:
            try:
                from .engines import get_engine
                from .engines import DEFAULT_OPTIONS
                # what the engine cannot do is refused before anything runs
                get_engine(engine).check(p, DEFAULT_OPTIONS if options is None else options)
                from .engines.packer import ensure
                ensure(p)          # a packing is made (by YADE) before a model is built of it
                m = build_model(p)
                from .model import check_work
                # dt against the critical step; a run whose result could not be read back is refused
                # (~0.1 s a model: once per row, the seeds of an ensemble share masses and stiffnesses)
                wk = p.replace(seed=1).to_json()
                if wk not in work_notes:
                    work_notes[wk] = check_work(p, m)
                note = work_notes[wk]
            except KitError as e:
                raise SweepError(f"{table}:{j.line} ({j.description}): {e}") from None
            k = run_key(p, engine, options)
            if k in runs:
                runs[k].rows.append((j.line, j.description))
                continue
            r = Run(j.line, j.description, dict(j.values), p, k, os.path.join(out, RUNS, k + ".h5"),
                    calibration=dict(m.calibration), note=note or "")
            r.rows.append((j.line, j.description))
            runs[k] = r
            order.append(r)
    return order


# ------------------------------------------------------------------------------------------------
# running
# ------------------------------------------------------------------------------------------------
class Progress:
    """done/total, running, failed, elapsed and estimated time left, on stderr."""

    def __init__(self, runs: Sequence[Run], jobs: int, stream=None, quiet: bool = False):
        self.runs, self.jobs, self.quiet = runs, jobs, quiet
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = time.time()
        self.lock = threading.Lock()
        self.last = 0.0

    def eta(self) -> Optional[float]:
        ran = [r.wall for r in self.runs if r.status == "ran"]
        running = [r for r in self.runs if r.status == "running"]
        if ran:
            per = sum(ran) / len(ran)
        else:
            est = [(time.time() - r.started) / r.progress for r in running if r.progress >= 0.1]
            if not est:
                return None
            per = sum(est) / len(est)
        pending = sum(r.status == "pending" for r in self.runs)
        work = pending + sum(max(0.0, 1.0 - r.progress) for r in running)
        lanes = max(1, min(self.jobs, pending + len(running)))
        return work * per / lanes

    def line(self) -> str:
        c = collections.Counter(r.status for r in self.runs)
        done = c["ran"] + c["skipped"]
        eta = self.eta()
        left = "?" if eta is None else _hms(eta)
        extra = f", {c['skipped']} skipped" if c["skipped"] else ""
        fail = f", {c['failed']} FAILED" if c["failed"] else ""
        run = ", ".join(f"{r.description} {100 * r.progress:.0f}%" for r in self.runs if r.status == "running")
        return (f"[sweep] {done}/{len(self.runs)} done{extra}{fail}; running {c['running']}"
                f"{' (' + run + ')' if run else ''}; elapsed {_hms(time.time() - self.t0)}, ~{left} left")

    def show(self, force: bool = False):
        if self.quiet:
            return
        with self.lock:
            now = time.time()
            if not force and now - self.last < (0.5 if self.tty else 10.0):
                return
            self.last = now
            text = self.line()
            if self.tty:
                self.stream.write("\r\033[K" + text[:max(40, shutil.get_terminal_size().columns - 1)])
            else:
                self.stream.write(text + "\n")
            self.stream.flush()

    def event(self, text: str):
        with self.lock:
            if self.tty and not self.quiet:
                self.stream.write("\r\033[K")
            self.stream.write(text + "\n")
            self.stream.flush()
        self.show(force=True)


def _hms(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


_PCT = re.compile(r"PROGRESS\s+([0-9.]+)%")


def _identity(path: str):
    """(inode, size, mtime) of a file, or None: tells a replaced file from the one that was there."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_ino, st.st_size, st.st_mtime_ns


class _Stop(Exception):
    pass


def clean_stale(out: str) -> List[str]:
    """Remove what a killed sweep left in runs/ (temporary .part files, logs of unfinished runs).
    Called with the folder's lock held, so no other sweep is writing there."""
    gone = []
    d = os.path.join(out, RUNS)
    if not os.path.isdir(d):
        return gone
    for name in os.listdir(d):
        if (name.startswith(".") and name.endswith(".part")) or name.endswith(".running.log"):
            try:
                os.unlink(os.path.join(d, name))
                gone.append(name)
            except OSError:
                pass
    return gone


def check_targets(out: str, runs: Sequence[Run]) -> None:
    """Every file a sweep may write (or rename onto) that exists must be a regular file: one line
    (SweepError) naming it otherwise, before anything runs."""
    from postprocess.schema import PostprocessError, check_target
    names = [os.path.join(out, n) for n in ("sweep.csv", "sweep.json")]
    for r in runs:
        stem = os.path.join(out, RUNS, r.key)
        names += [r.result, stem + ".log", stem + ".failed.log", stem + ".rejected.h5"]
    try:
        for n in names:
            check_target(n)
    except PostprocessError as e:
        raise SweepError(f"--out {out}: {e}") from None


def open_lock(path: str):
    """The sweep folder's lock file, opened without following a link and without blocking (a FIFO
    there would hang an ordinary open); anything but a regular file is refused."""
    import stat as _stat
    from postprocess.schema import file_kind
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK, 0o666)
    except OSError as e:
        if e.errno in (40, 6):          # ELOOP (a link), ENXIO (a FIFO nobody reads)
            raise SweepError(f"{path}: is a link or a FIFO, not allowed: expected the sweep's own lock file "
                             f"(remove it)") from None
        raise
    st = os.fstat(fd)
    if not _stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise SweepError(f"{path}: is {file_kind(st.st_mode)}, not allowed: expected the sweep's own lock file "
                         f"(remove it)")
    return os.fdopen(fd, "w")


def sweep(table: str, out: str, jobs: Optional[int] = None, engine: str = "yade", base: Optional[Params] = None,
          quiet: bool = False, figures: bool = True, stream=None, force: bool = False,
          seeds: Optional[int] = None, options=None, scheduler: Optional[str] = None) -> Dict:
    """Validate, run what is not finished, summarise.  ``options``: the engine options
    (shpbkit.engines.EngineOptions), part of every run's key.  ``scheduler``: a Dask scheduler's
    address (tcp://HOST:PORT) to run every run on that cluster instead of the local pool
    (shpbkit.executors, docs/cluster.md).  Returns the sweep summary dict (also written to
    DIR/sweep.json); ``summary['failed']`` lists the failed runs."""
    from .engines import REGISTRY
    from .executors import check_address, make_executor
    if engine not in REGISTRY:
        raise SweepError(f"engine {engine!r} is not known: expected one of {', '.join(REGISTRY)}")
    if jobs is not None and jobs < 1:
        raise SweepError(f"--jobs {jobs}: expected at least 1")
    if scheduler is not None:
        check_address(scheduler)
    out = os.path.abspath(out)
    runs = plan(table, out, engine, base, seeds, options)   # everything validated before anything is written
    stream = stream or sys.stderr
    check_targets(out, runs)     # nothing of the sweep's may replace a device node, a FIFO or a folder
    executor = make_executor(scheduler, jobs)   # a Dask cluster is connected to (and checked) before writing
    jobs = executor.lanes
    try:
        os.makedirs(os.path.join(out, RUNS), exist_ok=True)
        lockf = open_lock(os.path.join(out, ".sweep.lock"))
    except BaseException:
        executor.close()
        raise
    try:
        fcntl.flock(lockf, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        lockf.close()
        executor.close()
        raise SweepError(f"{out}: another sweep is writing into this folder (lock {out}/.sweep.lock)") from None
    try:
        clean_stale(out)
        trust = None
        for r in runs:
            # --force: every row runs again; its old result stays until the new one replaces it
            # (atomically, when the rerun finishes)
            if force or not os.path.exists(r.result):
                continue
            if trust is None:
                from .engines import kit_version
                from .fingerprint import physics_sha256
                trust = {"kit_version": kit_version(), "physics_sha256": physics_sha256(),
                         "engine_version": installed_engine_version(engine)}
            why = reason_to_rerun(r.result, r.params, engine, dict(trust, calibration=r.calibration), options)
            if why is None:
                r.status = "skipped"
                r.log = os.path.join(out, RUNS, r.key + ".log")
            elif not quiet:
                stream.write(f"[sweep] line {r.line} ({r.description}) runs again: {os.path.basename(r.result)}: "
                             f"{why}\n")
        prog = Progress(runs, jobs, stream, quiet)
        todo = [r for r in runs if r.status == "pending"]
        for r in todo:
            if r.note:
                stream.write(f"[sweep] line {r.line} ({r.description}): {r.note}\n")
        nskip = len(runs) - len(todo)
        stream.write(f"[sweep] {os.path.basename(table)}: {len(runs)} runs on {engine}, {nskip} finished before "
                     f"(skipped), {len(todo)} to run, {executor.describe()} -> {out}\n")
        stop = threading.Event()
        t0 = time.time()

        def running_log(r: Run) -> str:
            return os.path.join(out, RUNS, r.key + ".running.log")

        def begin(r: Run):
            r.status, r.started = "running", time.time()
            prog.show(force=prog.tty)

        def on_line(r: Run, line: str):
            m = _PCT.match(line)
            if m:
                r.progress = float(m.group(1)) / 100.0
                prog.show()

        def end(r: Run, before, error: Optional[BaseException], wall: Optional[float] = None):
            """The outcome of a run (error None: the engine finished), wherever it ran."""
            if error is None:
                try:
                    why = ("the run ended without writing a new result" if before is not None and
                           _identity(r.result) == before else reason_to_rerun(r.result, r.params, engine, options=options))
                    if why:
                        raise KitError(f"the run ended but its result is not usable: {why}")
                except Exception as e:  # noqa: BLE001 - one failed run must not stop the others
                    error = e
            r.wall = time.time() - r.started if wall is None else wall
            if error is not None:
                if stop.is_set():
                    r.status = "pending"   # interrupted, not failed: its .running.log is removed next time
                    return
                r.status = "failed"
                r.log = os.path.join(out, RUNS, r.key + ".failed.log")
                if os.path.exists(running_log(r)):
                    os.replace(running_log(r), r.log)
                r.message = str(error).replace(running_log(r), r.log)
                now = _identity(r.result)
                if now is not None and now != before:    # an unusable new result must not look finished
                    os.replace(r.result, os.path.join(out, RUNS, r.key + ".rejected.h5"))
                prog.event(f"[sweep] FAILED line {r.line} ({r.description}): {r.message}\n"
                           f"        log: {r.log}")
                return
            r.log = os.path.join(out, RUNS, r.key + ".log")
            if os.path.exists(running_log(r)):
                os.replace(running_log(r), r.log)
            r.status, r.progress = "ran", 1.0
            if not quiet:
                prog.event(f"[sweep] done line {r.line} ({r.description}) in {r.wall:.1f} s")

        def on_signal(signum, frame):
            raise _Stop(signum)

        old = {}
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
                old[s] = signal.signal(s, on_signal)
        from .executors import Hooks
        hooks = Hooks(engine=engine, options=options, log=running_log, snapshot=lambda r: _identity(r.result),
                      begin=begin, on_line=on_line, end=end, tick=prog.show, stop=stop,
                      done_on_disk=lambda r: reason_to_rerun(r.result, r.params, engine, options=options) is None)
        try:
            executor.run(todo, hooks)
        except _Stop as e:
            stop.set()
            executor.interrupt()       # only the engine processes (or tasks) this sweep started
            stream.write(f"\n[sweep] interrupted (signal {e.args[0]}): finished runs are kept, unfinished ones "
                         f"leave no result; run the same command again to resume\n")
            raise KeyboardInterrupt from None
        finally:
            executor.close()
            for s, h in old.items():
                signal.signal(s, h)
        wall = time.time() - t0
        if prog.tty and not quiet:
            prog.show(force=True)
            stream.write("\n")
        summary = summarize_sweep(runs, out, table, engine, jobs, wall, figures=figures)
    finally:
        executor.close()
        fcntl.flock(lockf, fcntl.LOCK_UN)
        lockf.close()
    c = collections.Counter(r.status for r in runs)
    stream.write(f"[sweep] {len(runs)} runs: {c['ran']} ran, {c['skipped']} skipped (finished before), "
                 f"{c['failed']} failed; wall {wall:.1f} s\n")
    for r in runs:
        if r.status == "failed":
            stream.write(f"[sweep] FAILED line {r.line} ({r.description}); log: {r.log}\n")
    for u in summary["unreadable"]:
        stream.write(f"[sweep] WARNING line {u['line']} ({u['description']}): finished, but not in the summary: "
                     f"{u['message']}\n")
    stream.write(f"[sweep] wrote {os.path.join(out, 'sweep.csv')}, {os.path.join(out, 'sweep.json')} and "
                 f"{len(summary.get('figures', {}))} figures; HTML page: ./shpb report {out}\n")
    return summary


# ------------------------------------------------------------------------------------------------
# summary: handed to the postprocessor (postprocess.sweep_report), which reads the result files
# ------------------------------------------------------------------------------------------------
def run_record(r: Run) -> Dict:
    """A run as the plain dict :func:`postprocess.sweep_report.summarize_sweep` takes."""
    return {"line": r.line, "description": r.description, "status": r.status, "key": r.key, "result": r.result,
            "log": r.log, "wall": r.wall, "values": dict(r.values), "rows": [tuple(x) for x in r.rows],
            "message": r.message, "params": r.params.to_dict()}


def param_units() -> Dict[str, str]:
    """Every model parameter's unit ("1" = dimensionless)."""
    return {k: FIELDS[k].metadata["unit"].replace("-", "1") for k in FIELDS}


def summarize_sweep(runs: Sequence[Run], out: str, table: str, engine: str, jobs: int, wall: float,
                    figures: bool = True) -> Dict:
    """sweep.csv, sweep.json and the figures (postprocess.sweep_report.summarize_sweep)."""
    from postprocess.sweep_report import summarize_sweep as summarize
    from .engines import kit_version
    from .params import LATER_KEYS
    recs = [run_record(r) for r in runs]
    # a key left out at its default (shpbkit.params.LATER_KEYS) but set in some run: every run states it
    later = {k for rec in recs for k in rec["params"] if k in LATER_KEYS}
    for rec, r in zip(recs, runs):
        rec["params"].update({k: getattr(r.params, k) for k in later})
    return summarize(recs, out, table, engine, jobs, wall, param_units(),
                     kit_version=kit_version(), figures=figures, cores=os.cpu_count())


def _root():
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def write_findings(sweep_dir: str, doc_path: str, command: str = "") -> str:
    """Render the findings page (any path) from DIR/sweep.json (postprocess.findings)."""
    from postprocess.sweep_report import load_sweep, write_findings as write
    table = load_sweep(sweep_dir).get("table", "")
    rel = os.path.relpath(table, _root()) if isinstance(table, str) and table else None
    return write(sweep_dir, doc_path, command, table_path=rel)


# ------------------------------------------------------------------------------------------------
# benchmark (./shpb bench)
# ------------------------------------------------------------------------------------------------
def bench_table1(jobs: Optional[int] = None, table: str = TABLE1, out: Optional[str] = None,
                 figures: bool = True, quiet: bool = True, seeds: Optional[int] = None) -> Dict:
    """The full Table I from scratch (a fresh folder, nothing to resume): wall time of the runs,
    of the summary and figures, and in total, against the target (30 s; with ``seeds``: 3 minutes
    for 8 seeds, scaled with the number of runs).  Returns a dict."""
    jobs = jobs or len(os.sched_getaffinity(0))
    tmp = None
    if out is None:
        tmp = tempfile.mkdtemp(prefix="shpb-bench-table1-")
        out = tmp
    t0 = time.time()
    try:
        doc = sweep(table, out, jobs=jobs, quiet=quiet, figures=figures, stream=io.StringIO(), seeds=seeds)
        total = time.time() - t0
        walls = [r["run_wall_s"] for r in doc["runs"] if r.get("run_wall_s")]
        sims = []
        for r in doc["runs"]:
            if r.get("result"):
                try:
                    import h5py
                    with h5py.File(os.path.join(out, r["result"]), "r") as f:
                        sims.append(float(f["run"].attrs["sim_wall_time_s"]))
                except Exception:  # noqa: BLE001
                    pass
        target = 30.0 if not seeds else 180.0 * seeds / 8   # issue 19: 21 rows in 30 s, x 8 seeds in 3 min
        return {"name": "table1", "seeds": seeds, "runs": len(doc["runs"]), "failed": len(doc["failed"]),
                "jobs": jobs, "cores": os.cpu_count(), "wall_s": round(total, 2), "runs_wall_s": doc["wall_s"],
                "summary_s": round(total - doc["wall_s"], 2), "target_s": target, "met": total <= target,
                "run_wall_mean_s": round(sum(walls) / len(walls), 2) if walls else None,
                "sim_wall_mean_s": round(sum(sims) / len(sims), 2) if sims else None}
    finally:
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)


# ------------------------------------------------------------------------------------------------
# command line
# ------------------------------------------------------------------------------------------------
def cmd_sweep(args) -> int:
    from .engines import parse_options
    from .params import refuse_seed_with_seeds
    refuse_seed_with_seeds(args.set, args.seeds)
    base = parse_assignments(args.set) if args.set else None
    options = parse_options(args.engine_option) if args.engine_option else None
    try:
        doc = sweep(args.table, args.out, jobs=args.jobs, engine=args.engine, base=base, quiet=args.quiet,
                    figures=not args.no_figures, force=args.force, seeds=args.seeds, options=options,
                    scheduler=args.scheduler)
    except KeyboardInterrupt:
        return 130
    if args.doc:
        cmd = "./shpb sweep " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else ""
        write_findings(args.out, args.doc, cmd)
        sys.stderr.write(f"[sweep] wrote {args.doc}\n")
    return 1 if doc["failed"] else 0


def register(sub):
    from .engines import REGISTRY
    s = sub.add_parser(
        "sweep", help="run a yade-batch table port-free, N jobs at once, resumable; summary CSV/JSON and Figs. 6, 7",
        description="Run every row of a yade-batch parameter table (e.g. yade_scripts/table1.table, the paper's "
                    "Table I) without opening a network port: --jobs runs at once, each through the library way "
                    "(/usr/bin/python3 + import yade).  The whole table is checked first: an unknown column or a "
                    "bad value is one line on stderr, exit status 2, nothing runs.  Resumable: a rerun skips every "
                    "run whose result is already in DIR/runs, recognised by its complete parameters (file name = "
                    "hash of the parameters and the engine, and the parameters stored in the file), not by its "
                    "name, and only if its data checksum, the fingerprint of the sources that compute a run (physics_sha256, not the "
                    "commit), engine version and calibration are this "
                    "kit's (docs/sweep.md); a run killed midway leaves no result.  A failing run is reported "
                    "with its log and the "
                    "others go on (exit status 1 at the end).  Writes DIR/sweep.csv and DIR/sweep.json (a row per "
                    "table row: parameters + summary keys, units in the header / 'units') and the figures "
                    "fig6_v0.png (Fig. 6a), fig6_sigma_r.png (Fig. 6b), fig7_v0.png (Fig. 7) and the same views "
                    "for every other swept parameter.  ./shpb report DIR makes the HTML page.  The YADE users' "
                    "way, which opens ports 9080, 9000 and 21000: yade-batch TABLE yade_scripts/shpb.py.")
    s.add_argument("table", metavar="TABLE", help="yade-batch table: a header of column names (model parameters, "
                                                 "'description'), one run per line, values as Python literals (SI)")
    s.add_argument("--out", required=True, metavar="DIR", help="sweep folder (created; reused to resume)")
    s.add_argument("--jobs", "-j", type=int, default=None, metavar="N",
                   help=f"runs at once (default: the number of cores, {len(os.sched_getaffinity(0))})")
    s.add_argument("--engine", default="yade", choices=sorted(REGISTRY), help="DEM engine (default yade)")
    s.add_argument("--scheduler", metavar="tcp://HOST:PORT", default=None,
                   help="run every run as a task on the Dask distributed cluster whose scheduler is there (the "
                        "sweep folder must be on a file system the workers share; with --jobs N: at most N tasks "
                        "at once; docs/cluster.md).  Default: the local pool, which opens no network port")
    s.add_argument("--engine-option", action="append", metavar="KEY=VALUE",
                   help="an engine option for every run (stored in each result and part of its key; repeatable; "
                        "./shpb run --help lists them)")
    s.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="change a parameter for every row that does not set it (SI units); repeatable")
    s.add_argument("--quiet", action="store_true", help="no progress display (failures are still reported)")
    s.add_argument("--no-figures", action="store_true", help="summary CSV/JSON only (figures not drawn; the HTML page then shows none)")
    s.add_argument("--force", action="store_true",
                   help="rerun every row even if its result exists; each old result stays until its rerun has "
                        "finished and replaces it")
    s.add_argument("--seeds", type=int, default=None, metavar="N",
                   help="run every row (that has no 'seed' column) with seeds 1..N of the bond-strength scatter; "
                        "the summary then gives each number's ensemble mean and standard error (K_mean, K_se)")
    s.add_argument("--doc", metavar="FILE.md", help="also write the findings page of this one sweep (e.g. results/table1/findings.md); the study across readings and seeds is ./shpb reproduce")
    s.set_defaults(func=cmd_sweep)
