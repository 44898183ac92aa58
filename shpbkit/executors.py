"""Where a sweep's runs run: the local pool (the default) or a Dask distributed cluster.

The sweep (shpbkit/sweep.py) plans the runs, checks what is finished, shows the progress and
writes the summary; an executor only runs the runs it is given and reports each one back through
the sweep's :class:`Hooks`:

``LocalExecutor(jobs)``
    ``jobs`` worker threads in this process, each calling :func:`shpbkit.engines.run_case` with a
    persistent engine process per thread.  Opens no network port and imports no Dask module.
``DaskExecutor(address)``  (``./shpb sweep TABLE --scheduler tcp://HOST:PORT``)
    each run is one task on a Dask distributed cluster (``distributed.Client(address)``): the
    task calls ``run_case`` on the worker (one engine process per run, tied to the worker's
    thread) and writes the result into the sweep folder, which must be on a file system that the
    workers and this process share.  This process only connects to the scheduler: it opens no
    listening port.  docs/cluster.md shows how to start a scheduler and workers.

What a task receives is plain data (:func:`task_job`): the run's complete parameters, the engine,
the engine options, the absolute paths of its result and its log, its description, the sweep's
command line (stored as provenance) and a token naming the sweep.  The result file is the one the
local pool would write (same parameters + engine => same file contents; tested).
"""
from __future__ import annotations

import collections
import os
import re
import signal
import threading
import time
import uuid
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Optional, Sequence

from .errors import KitError

_ADDRESS = re.compile(r"^(tcp)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):([0-9]{1,5})$")
CONNECT_TIMEOUT_S = 10.0
# the scheduler is asked whether it is there every PROBE_EVERY_S seconds while tasks are out (each
# question waits PROBE_TIMEOUT_S); when it has not answered for SILENCE_S seconds (environment
# variable SHPB_DASK_SILENCE_S), the runs still out whose results are not on disk fail
PROBE_EVERY_S = 10.0
PROBE_TIMEOUT_S = 10.0
SILENCE_S = 60.0
# loggers whose messages (Dask's tracebacks of a lost scheduler or worker) the sweep replaces by its
# own one line per run
DASK_LOGGERS = ("distributed", "tornado", "asyncio")


def silence_s() -> float:
    try:
        v = float(os.environ.get("SHPB_DASK_SILENCE_S", SILENCE_S))
    except ValueError:
        return SILENCE_S
    return v if v > 0 else SILENCE_S


def quiet_dask_logs() -> None:
    """Only critical messages from Dask and its event loop: a lost scheduler is reported by the
    sweep, once per run, not by ~60 lines of tracebacks."""
    import logging
    names = set(DASK_LOGGERS) | {n for n in list(logging.root.manager.loggerDict)
                                 if n.split(".")[0] in DASK_LOGGERS}
    for name in names:      # Dask's configuration gives some of them levels of their own
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


class ExecutorError(KitError):
    """The executor cannot start (bad scheduler address, no scheduler there, a worker that cannot run
    the kit)."""


@dataclass
class Hooks:
    """What the sweep's run loop hands an executor.  ``begin(run)`` marks a run as running,
    ``on_line(run, line)`` passes an engine output line (PROGRESS lines move the display),
    ``end(run, before, error, wall)`` records the outcome (``error`` None = the engine finished;
    ``before`` is ``snapshot(run)`` taken before the run started: the identity of an old result that
    the run must replace), ``tick()`` refreshes the progress display, ``stop`` is set when the
    sweep is interrupted.  ``log(run)`` is the path of the run's running log."""
    engine: str
    options: Any
    log: Callable
    snapshot: Callable
    begin: Callable
    on_line: Callable
    end: Callable
    tick: Callable
    stop: threading.Event
    done_on_disk: Callable = lambda r: False   # run's result is on disk and finished (shpbkit.sweep.reason_to_rerun)


# ------------------------------------------------------------------------------------------------
# the local pool (default): threads + persistent engine processes, no port, no Dask
# ------------------------------------------------------------------------------------------------
class LocalExecutor:
    """``jobs`` runs at once in worker threads of this process (each with its persistent engine
    process, shpbkit.engines.launch)."""
    name = "local"

    def __init__(self, jobs: int):
        self.jobs = self.lanes = jobs
        self._ex: Optional[ThreadPoolExecutor] = None

    def describe(self) -> str:
        return f"{self.jobs} at a time"

    def run(self, todo: Sequence, h: Hooks) -> None:
        from .engines import run_case

        def work(r):
            if h.stop.is_set():
                return
            h.begin(r)
            before = h.snapshot(r)      # an old result (--force) is kept until the rerun replaces it
            error = None
            try:
                run_case(r.params, r.result, engine=h.engine, log=h.log(r),
                         on_line=lambda line, r=r: h.on_line(r, line), description=r.description, persistent=True,
                         options=h.options)
            except Exception as e:  # noqa: BLE001 - one failed run must not stop the others
                error = e
            h.end(r, before, error)

        self._ex = ThreadPoolExecutor(max_workers=self.jobs, thread_name_prefix="sweep")
        futs = [self._ex.submit(work, r) for r in todo]
        while not all(f.done() for f in futs):
            time.sleep(0.2)
            h.tick()
        for f in futs:
            f.result()

    def interrupt(self) -> None:
        for pid in _own_children():        # only the engine processes this sweep started
            try:
                os.kill(pid, signal.SIGTERM)
            except OSError:
                pass
        if self._ex is not None:
            self._ex.shutdown(wait=True, cancel_futures=True)

    def close(self) -> None:
        if self._ex is not None:
            self._ex.shutdown(wait=True)


# ------------------------------------------------------------------------------------------------
# a Dask distributed cluster
# ------------------------------------------------------------------------------------------------
def check_address(address: str) -> str:
    """``tcp://HOST:PORT``, else ExecutorError naming the value and what is allowed."""
    m = _ADDRESS.match(address) if isinstance(address, str) and len(address) <= 300 else None
    host = m.group(2) if m else ""
    if m and not host.startswith("[") and (len(host) > 253 or any(not 1 <= len(x) <= 63 for x in host.split("."))):
        raise ExecutorError(f"--scheduler {address[:80]!r}{'...' if len(address) > 80 else ''} is not allowed: "
                            f"expected a host name of at most 253 characters, each dot-separated label 1 to 63 "
                            f"(tcp://HOST:PORT; docs/cluster.md)")
    if not m or not 1 <= int(m.group(3)) <= 65535:
        raise ExecutorError(f"--scheduler {str(address)[:80]!r} is not allowed: expected a Dask scheduler's address "
                            f"tcp://HOST:PORT (PORT 1-65535; docs/cluster.md)")
    return address


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split()) or type(e).__name__
    return text if len(text) <= 300 else text[:297] + "..."


class DaskExecutor:
    """Every run a task on the Dask cluster whose scheduler is at ``address``.  Connecting (and
    checking that every worker runs this kit's commit) happens here, before the sweep writes
    anything: an ExecutorError is one line."""
    name = "dask"

    def __init__(self, address: str, jobs: Optional[int] = None, timeout: float = CONNECT_TIMEOUT_S):
        check_address(address)
        try:
            import distributed
        except ImportError:
            raise ExecutorError(f"--scheduler {address}: Dask distributed is not installed here (Debian: apt-get "
                                f"install python3-distributed; tools/install-deps.sh)") from None
        self.address, self.cap = address, jobs
        quiet_dask_logs()
        try:
            self.client = distributed.Client(address, timeout=timeout, set_as_default=False)
        except Exception as e:  # noqa: BLE001 - any failure to connect is the user's address or cluster
            raise ExecutorError(f"--scheduler {address}: cannot connect to a Dask scheduler there within "
                                f"{timeout:g} s ({_one_line(e)}); start one with `dask scheduler` "
                                f"(docs/cluster.md)") from None
        try:
            self.workers = self._check_workers()
        except BaseException:
            self.client.close()
            raise
        threads = sum(w.get("nthreads", 1) for w in self.client.scheduler_info().get("workers", {}).values())
        self.threads = threads
        self.lanes = max(1, min(threads or 1, jobs or threads or 1))
        self.token = uuid.uuid4().hex[:16]
        self._left: Dict = {}

    def _check_workers(self) -> Dict:
        """Every connected worker imports this kit and computes with the same model sources: its
        ``physics_sha256`` (shpbkit/fingerprint.py, what resume trusts; two checkouts at the same
        commit with different uncommitted edits differ there) is this kit's."""
        from .engines import kit_version
        from .fingerprint import physics_sha256
        try:
            info = self.client.run(worker_info, on_error="return")
        except Exception as e:  # noqa: BLE001
            raise ExecutorError(f"--scheduler {self.address}: cannot ask the workers ({_one_line(e)})") from None
        mine = self.kit_version = kit_version()
        phys = self.physics_sha256 = physics_sha256()
        for addr, v in sorted(info.items()):
            if isinstance(v, BaseException) or not isinstance(v, dict):
                raise ExecutorError(f"--scheduler {self.address}: worker {addr} cannot run the kit ({_one_line(v)}): "
                                    f"start `dask worker` with PYTHONPATH set to the kit's checkout "
                                    f"(docs/cluster.md)")
            if v.get("physics_sha256") != phys:
                raise ExecutorError(f"--scheduler {self.address}: worker {addr} computes with other model sources "
                                    f"(physics_sha256 {str(v.get('physics_sha256'))[:12]}..., kit "
                                    f"{v.get('kit_version')}, {v.get('kit_root')}), this kit's are {phys[:12]}... "
                                    f"(kit {mine}): every node needs the same kit checkout (docs/cluster.md)")
        return info

    def _probe(self) -> bool:
        """True if the scheduler answers within PROBE_TIMEOUT_S (a stopped or lost one does not)."""
        if self.client.status not in ("running", "connecting"):
            return False

        async def ask():
            await self.client.scheduler.identity()
        try:
            self.client.sync(ask, callback_timeout=PROBE_TIMEOUT_S)
            return True
        except Exception:  # noqa: BLE001 - a time-out, a closed connection: not there
            return False

    def describe(self) -> str:
        cap = f", at most {self.cap} at a time" if self.cap else ""
        return (f"on the Dask cluster at {self.address} ({len(self.workers)} workers, {self.threads} threads"
                f"{cap})")

    def run(self, todo: Sequence, h: Hooks) -> None:
        from .engines.base import user_command
        topic = "shpb-sweep-" + self.token
        events: collections.deque = collections.deque()
        self.client.subscribe_topic(topic, events.append)   # called on the client's event-loop thread
        by_key = {r.key: r for r in todo}
        queue = list(todo)
        before: Dict[str, Any] = {}
        begun = set()
        command = user_command()

        def submit(r):
            before[r.key] = h.snapshot(r)
            job = task_job(r, h.engine, h.options, h.log(r), command, self.token, self.kit_version,
                           getattr(self, "physics_sha256", None))
            f = self.client.submit(run_remote, job, key=f"shpb-run-{r.key}-{self.token}", pure=False)
            self._left[f] = r

        def start(r):
            if r.key not in begun:
                begun.add(r.key)
                h.begin(r)

        heard = last_probe = time.time()
        silence = silence_s()
        checked: Dict[str, Any] = {}
        while queue or self._left:
            while queue and (not self.cap or len(self._left) < self.cap):
                submit(queue.pop(0))
            if events:
                heard = time.time()
            while events:
                _, msg = events.popleft()
                r = by_key.get(msg.get("key")) if isinstance(msg, dict) else None
                if r is None or r.status not in ("pending", "running"):
                    continue
                if msg.get("event") == "start":
                    start(r)
                elif msg.get("event") == "line" and r.key in begun:
                    h.on_line(r, str(msg.get("line", "")))
            for f, r in list(self._left.items()):
                if not f.done():
                    # a result on disk counts (the shared folder is the record): the task's answer may
                    # never come back from a stopped scheduler
                    now = h.snapshot(r)
                    if now != before[r.key] and checked.get(r.key) != now and h.done_on_disk(r):
                        del self._left[f]
                        start(r)
                        h.end(r, before[r.key], None, None)
                        heard = time.time()
                    else:
                        checked[r.key] = now       # (not finished: looked at again only when it changes)
                    continue
                heard = time.time()
                del self._left[f]
                start(r)
                error, wall = None, None
                try:
                    out = f.result()
                except Exception as e:  # noqa: BLE001 - a lost worker, a cancelled task: that run failed
                    error = KitError(f"the Dask task did not finish ({type(e).__name__}: {_one_line(e)})")
                else:
                    wall = out.get("wall")
                    if not out.get("ok"):
                        error = KitError(f"on worker {out.get('worker')}: {out.get('message')}")
                h.end(r, before[r.key], error, wall)
            now = time.time()
            if self._left and now - last_probe >= PROBE_EVERY_S:
                last_probe = now
                if self._probe():
                    heard = time.time()
            if self._left and time.time() - heard > silence:
                why = KitError(f"the Dask scheduler at {self.address} did not answer for {silence:.0f} s "
                               f"(SHPB_DASK_SILENCE_S): the run's result is not on disk")
                for f, r in list(self._left.items()):
                    del self._left[f]
                    start(r)
                    h.end(r, before[r.key], why, None)
                for r in queue:
                    start(r)
                    h.end(r, h.snapshot(r), why, None)
                queue.clear()
                self.lost = True
                break
            time.sleep(0.2)
            h.tick()

    def interrupt(self) -> None:
        """Cancel the tasks not started yet and stop the engine processes of the running ones (the
        workers send them SIGTERM; a stopped engine removes its partial result)."""
        try:
            self.client.cancel(list(self._left))
            self.client.run(stop_engines, self.token, on_error="ignore")
        except Exception:  # noqa: BLE001 - the cluster may be gone already
            pass

    def close(self) -> None:
        if self.client.status in ("closed", "closing"):
            return
        if not getattr(self, "lost", False):
            try:
                self.client.unsubscribe_topic("shpb-sweep-" + self.token)
            except Exception:  # noqa: BLE001
                pass
        try:
            self.client.close(timeout=PROBE_TIMEOUT_S)   # a stopped scheduler must not hold the sweep
        except Exception:  # noqa: BLE001 - a lost scheduler: nothing left to close
            pass


def make_executor(scheduler: Optional[str], jobs: Optional[int]):
    """The sweep's executor: the local pool unless ``scheduler`` names a Dask scheduler."""
    if scheduler is None:
        return LocalExecutor(len(os.sched_getaffinity(0)) if jobs is None else jobs)
    return DaskExecutor(scheduler, jobs)


# ------------------------------------------------------------------------------------------------
# what runs on a Dask worker (this module must be importable there: the kit on PYTHONPATH)
# ------------------------------------------------------------------------------------------------
def task_job(r, engine: str, options, log: str, command: str, token: str, kit_version: Optional[str] = None,
             physics_sha256: Optional[str] = None) -> Dict:
    """The data a task gets: nothing in it is evaluated, the parameters are checked again on the
    worker (shpbkit.engines.run_case)."""
    return {"params": dict(r.params.to_dict()), "engine": engine,
            "options": None if options is None else options.to_dict(), "result": r.result, "log": log,
            "description": r.description, "command": command, "token": token, "key": r.key,
            "kit_version": kit_version, "physics_sha256": physics_sha256}


_ACTIVE: Dict[str, set] = collections.defaultdict(set)   # sweep token -> native ids of threads running its tasks
_ACTIVE_LOCK = threading.Lock()
_KIT: Dict[str, str] = {}          # this worker process's kit commit, asked once (worker_info)


def worker_info() -> Dict:
    """Run on every worker before a sweep: the kit it imports and that kit's commit (kept for the
    tasks, which compare it with the sweep's)."""
    from .engines import ROOT, kit_version
    from .fingerprint import physics_sha256
    _KIT["kit_version"] = kit_version()
    _KIT["physics_sha256"] = physics_sha256()
    return {"kit_root": ROOT, "kit_version": _KIT["kit_version"], "physics_sha256": _KIT["physics_sha256"]}


def run_remote(job: Dict) -> Dict:
    """One run, in a Dask worker: ``run_case`` with one engine process, the result written into the
    sweep folder (atomically, by the engine).  Returns {"ok", "message", "wall" [s], "worker"};
    never raises for a failed run."""
    import socket
    t0 = time.time()
    try:
        from distributed import get_worker
        worker = get_worker()
        where = worker.address
    except (ImportError, ValueError):
        worker, where = None, socket.gethostname()
    last = [0.0]

    def event(msg):
        if worker is not None:
            try:
                worker.log_event("shpb-sweep-" + job["token"], dict(msg, key=job["key"]))
            except Exception:  # noqa: BLE001 - progress is only a display
                pass

    def on_line(line: str):
        now = time.time()
        if line.startswith("PROGRESS") and (now - last[0] >= 0.5 or "100.0%" in line):
            last[0] = now
            event({"event": "line", "line": line})

    tid = threading.get_native_id()
    with _ACTIVE_LOCK:
        _ACTIVE[job["token"]].add(tid)
    try:
        folder = os.path.dirname(job["result"])
        if not os.path.isdir(folder):
            return {"ok": False, "worker": where, "wall": time.time() - t0,
                    "message": f"the sweep folder {folder} does not exist on this worker: the workers and the "
                               f"sweep command need a shared file system (docs/cluster.md)"}
        if "physics_sha256" not in _KIT:        # a worker that joined after the sweep started
            worker_info()
        if job.get("physics_sha256") is not None and job["physics_sha256"] != _KIT["physics_sha256"]:
            return {"ok": False, "worker": where, "wall": time.time() - t0,
                    "message": f"this worker computes with other model sources (physics_sha256 "
                               f"{_KIT['physics_sha256'][:12]}..., kit {_KIT['kit_version']}), the sweep's are "
                               f"{job['physics_sha256'][:12]}... (kit {job.get('kit_version')}): every node needs "
                               f"the same kit checkout (docs/cluster.md)"}
        from .engines import EngineOptions, run_case
        from .params import parse_params
        p = parse_params(job["params"])
        options = None if job["options"] is None else EngineOptions.from_dict(job["options"])
        event({"event": "start"})
        run_case(p, job["result"], engine=job["engine"], log=job["log"], on_line=on_line,
                 description=job["description"], persistent=False, options=options, command=job["command"])
        return {"ok": True, "worker": where, "wall": time.time() - t0, "message": ""}
    except Exception as e:  # noqa: BLE001 - reported by the sweep as this run's failure
        return {"ok": False, "worker": where, "wall": time.time() - t0, "message": str(e)}
    finally:
        with _ACTIVE_LOCK:
            _ACTIVE[job["token"]].discard(tid)


def stop_engines(token: str) -> int:
    """Run on every worker when a sweep is interrupted: SIGTERM to the engine processes started by
    this sweep's running tasks (the children of their threads, each leading its process group).
    Returns how many were signalled."""
    n = 0
    with _ACTIVE_LOCK:
        tids = list(_ACTIVE.get(token, ()))
    for tid in tids:
        try:
            with open(f"/proc/self/task/{tid}/children") as fh:
                pids: List[int] = [int(x) for x in fh.read().split()]
        except OSError:
            continue
        for pid in pids:
            try:
                os.killpg(pid, signal.SIGTERM)
                n += 1
            except OSError:
                try:
                    os.kill(pid, signal.SIGTERM)
                    n += 1
                except OSError:
                    pass
    return n


def _own_children() -> List[int]:
    """Pids of this process's direct children (the engine processes run_case started)."""
    pids = []
    base = f"/proc/{os.getpid()}/task"
    try:
        for t in os.listdir(base):
            with open(os.path.join(base, t, "children")) as fh:
                pids += [int(x) for x in fh.read().split()]
    except OSError:
        pass
    return sorted(set(pids))
