"""Everything that passes between the kit and an engine process, defined in one place.

The kit hands an engine process its job as data: ONE line of JSON (:func:`job_line`) on its
stdin, or, for the ranks of an MPI run, the same text in the environment variable ``SHPB_JOB``.
Nothing in it is ever evaluated: a description or a file name is a string, whatever it contains.

The engine process answers with lines on its stdout; every line that is not one of these is the
engine's own output and goes to the run's log file::

  PROGRESS  12.3% t =   67.8 us, broken bonds 4      done fraction of the steps, simulated time [us]
  WARNING <text>                                     shown to the user
  RESULT <path>                                      the result file is complete (renamed into place)
  SHPB-DONE {"ok": true, "out": "<path>"}            end of one job of a persistent engine process
  SHPB-DONE {"ok": false, "error": "<text>"}         ... that failed (the process goes on)
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from typing import Dict, Optional

PROGRESS, WARNING, RESULT, DONE = "PROGRESS", "WARNING", "RESULT", "SHPB-DONE"
JOB_ENV = "SHPB_JOB"
_PCT = re.compile(r"PROGRESS\s+([0-9.]+)%")


@dataclass(frozen=True)
class Job:
    """One run: the engine's name, every model parameter (SI), the result file, the engine
    options, the run's description and the user's command line (stored as provenance), and the
    critical time step [s] the kit has already solved for these parameters (0: not given; the
    engine process then solves it; the same bits either way: shpbkit.stability solves it on one
    BLAS thread)."""
    engine: str
    params: Dict
    out: str
    options: Dict = field(default_factory=dict)
    description: str = ""
    command: str = ""
    progress: bool = True
    critical_dt: float = 0.0


def job_line(job: Job) -> str:
    """The job as one line of JSON (ASCII-escaped: any file name or description survives)."""
    return json.dumps({"engine": job.engine, "params": job.params, "out": job.out, "options": job.options,
                       "description": job.description, "command": job.command, "progress": job.progress,
                       "critical_dt": job.critical_dt},
                      sort_keys=True, ensure_ascii=True)


def read_job(line: str) -> Job:
    d = json.loads(line)
    if not isinstance(d, dict) or not {"engine", "params", "out"} <= set(d):
        raise ValueError("a job is a JSON object with at least 'engine', 'params' and 'out'")
    return Job(engine=str(d["engine"]), params=dict(d["params"]), out=str(d["out"]),
               options=dict(d.get("options") or {}), description=str(d.get("description", "")),
               command=str(d.get("command", "")), progress=bool(d.get("progress", True)),
               critical_dt=_critical_dt(d.get("critical_dt", 0.0)))


def _critical_dt(v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= float(v) < 1.0:
        raise ValueError(f"a job's critical_dt is {v!r}: expected a number of seconds in [0, 1)")
    return float(v)


def progress(step: int, n_steps: int, t: float, broken: int) -> str:
    """The progress line after step ``step`` (0-based) of ``n_steps``, at simulated time t [s]."""
    return f"{PROGRESS} {100.0 * (step + 1) / n_steps:5.1f}% t = {t * 1e6:7.1f} us, broken bonds {broken}"


def progress_percent(line: str) -> Optional[float]:
    """The percentage of a progress line, or None for any other line."""
    m = _PCT.match(line)
    return float(m.group(1)) if m else None


def warning(text: str) -> str:
    return f"{WARNING}: {text}"


def result(path: str) -> str:
    return f"{RESULT} {path}"


def done(ok: bool, out: str = "", error: str = "") -> str:
    return f"{DONE} " + json.dumps({"ok": True, "out": out} if ok else {"ok": False, "error": error})


def is_done(line: str) -> bool:
    return line.startswith(DONE + " ")


def read_done(line: str) -> Dict:
    return json.loads(line[len(DONE) + 1:])
