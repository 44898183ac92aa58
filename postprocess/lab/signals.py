"""Where the signals are: which columns/files hold time and the gauges; one uniform time base.

Columns are chosen by their headers first (a header that names a channel always wins over its
position), by position only for what no header names, and never silently: a column taken by
position in a table that has a header is said so in the notes.  See docs/lab-format.md §1."""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

import numpy as np

from .common import BARS, TIME_UNITS, LabRecordError
from .tables import Table, read_table

IRREGULAR_RTOL = 1e-3     # a sample interval varying by more than this (relative) is resampled (and said so)


@dataclass(frozen=True)
class Source:
    """Where the gauge signals are: one ``table`` with a time column and the incident and
    transmitted columns (several columns per bar are averaged), or one file per channel
    (``incident_files``, ``transmitted_files``; time and signal column in each).  Columns: a
    header name or a 1-based number; None = found from the headers (or position).  ``time_col``
    "none": the table has no time column (needs ``sample_interval``).  ``sample_interval`` [s]:
    rebuild the time base as t0 + i * DT (t0 = the first time value, or 0 without a time column),
    for a rounded or absent time column.  ``sheet``: the worksheet of an Excel workbook (name or
    1-based number); ``encoding``: the text encoding (default detected)."""
    table: Optional[str] = None
    incident_files: Tuple[str, ...] = ()
    transmitted_files: Tuple[str, ...] = ()
    time_col: Optional[str] = None
    incident_cols: Tuple[str, ...] = ()
    transmitted_cols: Tuple[str, ...] = ()
    signal_col: Optional[str] = None
    delimiter: Optional[str] = None
    time_units: str = "s"
    sample_interval: Optional[float] = None
    sheet: Optional[str] = None
    encoding: Optional[str] = None

    def __post_init__(self):
        if self.time_units not in TIME_UNITS:
            raise LabRecordError(f"time units {self.time_units!r} are not allowed: expected one of "
                                 f"{', '.join(TIME_UNITS)}")
        if self.sample_interval is not None and not (isinstance(self.sample_interval, (int, float))
                                                     and math.isfinite(self.sample_interval)
                                                     and self.sample_interval > 0):
            raise LabRecordError(f"--sample-interval {self.sample_interval!r} is not allowed: expected a positive "
                                 "number of seconds (e.g. 8e-9)")
        if self.time_col is not None and str(self.time_col).strip().lower() == "none" \
                and self.sample_interval is None:
            raise LabRecordError("--time-col none (no time column) needs --sample-interval DT [s]")
        per_channel = bool(self.incident_files or self.transmitted_files)
        if self.table and per_channel:
            raise LabRecordError("give either one TABLE with all columns or --incident-file/--transmitted-file "
                                 "(one file per channel), not both")
        if not self.table and not per_channel:
            raise LabRecordError("no record given: name a TABLE file or --incident-file and --transmitted-file")
        if per_channel:
            for bar, files in (("incident", self.incident_files), ("transmitted", self.transmitted_files)):
                if not files:
                    raise LabRecordError(f"no {bar} gauge file: give --{bar}-file (once per gauge)")
            if self.incident_cols or self.transmitted_cols:
                raise LabRecordError("--incident-col/--transmitted-col pick columns of one TABLE; with one file "
                                     "per channel use --signal-col (and --time-col)")
        elif self.signal_col is not None:
            raise LabRecordError("--signal-col is for one file per channel; with one TABLE use "
                                 "--incident-col and --transmitted-col")

    @property
    def no_time_column(self) -> bool:
        return self.time_col is not None and str(self.time_col).strip().lower() == "none"


@dataclass
class Signals:
    """The raw record on one uniform time base: time [s] and, per bar, the averaged gauge signal
    (in the record's signal units), a description of every channel for the provenance, and the
    notes of what was done to the record (resampling, dropped rows, columns taken by position)."""
    time: np.ndarray
    bars: Dict[str, np.ndarray]
    channels: List[Dict]
    gauges: Dict[str, int]
    notes: List[str] = field(default_factory=list)
    time_base: Dict[str, object] = field(default_factory=dict)


# header patterns (English and Chinese: 时间 time, 入射 incident, 透射 transmitted)
_TIME_RE = r"^\s*t\s*(\[|\(|$)|time|时间"
_INC_RE = r"inc|入射"
_TRANS_RE = r"trans|透射"


def _by_name(table: Table, pattern: str, exclude: Tuple[str, ...] = ()) -> List[int]:
    """The columns whose header name matches ``pattern`` (and none of ``exclude``)."""
    if not table.names:
        return []
    return [j for j, n in enumerate(table.names)
            if n and re.search(pattern, n, re.I) and not any(re.search(x, n, re.I) for x in exclude)]


def _table_columns(tab: Table, src: Source, notes: List[str]) -> Tuple[Optional[int], List[int], List[int]]:
    """(time or None, incident columns, transmitted columns) of one table, 0-based.

    Each role: as given (--time-col, --incident-col, --transmitted-col); else every column whose
    header names it (time; inc...; trans...: several incident or transmitted columns are averaged);
    else — for roles no header names — the numeric columns left over, in the order time,
    incident, transmitted, when exactly as many are left as roles are open (said in a note when
    the table has a header)."""
    no_time = src.no_time_column or (tab.time_base is not None and src.time_col is None)
    jt = None if no_time or src.time_col is None else tab.index(src.time_col, "time")
    ji = [tab.index(c, "incident") for c in src.incident_cols]
    jr = [tab.index(c, "transmitted") for c in src.transmitted_cols]
    if not ji:
        ji = _by_name(tab, _INC_RE, exclude=(_TIME_RE,))
    if not jr:
        jr = _by_name(tab, _TRANS_RE, exclude=(_TIME_RE,))
    if jt is None and not no_time:
        hits = [j for j in _by_name(tab, _TIME_RE) if j not in ji + jr]
        if len(hits) == 1:
            jt = hits[0]
    open_roles = [r for r, have in (("time", jt is not None or no_time), ("incident", bool(ji)),
                                    ("transmitted", bool(jr))) if not have]
    if open_roles:
        rest = [j for j in tab.numeric if j not in ji + jr + ([jt] if jt is not None else [])]
        if no_time is False and jt is None and src.sample_interval is not None and len(rest) == len(open_roles) - 1:
            open_roles.remove("time")         # no time column: the sample interval makes the time base
            no_time = True
        if len(rest) != len(open_roles):
            raise LabRecordError(f"{tab.path}: cannot tell which column is the {' and the '.join(open_roles)}: the "
                                 f"numeric columns are {', '.join(tab.label(j) for j in tab.numeric)}; give "
                                 + ", ".join(f"--{r}-col" for r in open_roles)
                                 + (" (--time-col none with --sample-interval DT when the table has no time column)"
                                    if "time" in open_roles else ""))
        for role, j in zip(open_roles, rest):
            if role == "time":
                jt = j
            elif role == "incident":
                ji = [j]
            else:
                jr = [j]
            if tab.names:
                notes.append(f"NOTE: {tab.path}: {tab.label(j)} taken as the {role} column by its position (no "
                             f"header names the {role}); give --{role}-col to choose another")
    used = ji + jr + ([jt] if jt is not None else [])
    if len(set(used)) != len(used):
        raise LabRecordError(f"{tab.path}: one column is used twice (time {jt + 1 if jt is not None else 'none'}, "
                             f"incident {', '.join(str(j + 1) for j in ji)}, transmitted "
                             f"{', '.join(str(j + 1) for j in jr)}): give --time-col, --incident-col and "
                             "--transmitted-col")
    return jt, ji, jr


def _channel_columns(tab: Table, src: Source) -> Tuple[Optional[int], int]:
    """(time or None, signal) columns of a one-channel file, 0-based: as given, else the two
    numeric columns (the one named time, else the first, is time); with --sample-interval and a
    single numeric column, that column is the signal."""
    no_time = src.no_time_column
    jt = None if no_time or src.time_col is None else tab.index(src.time_col, "time")
    js = tab.index(src.signal_col, "signal") if src.signal_col is not None else None
    if no_time:
        if js is None:
            if len(tab.numeric) != 1:
                raise LabRecordError(f"{tab.path}: cannot tell the signal column: the numeric columns are "
                                     f"{', '.join(tab.label(j) for j in tab.numeric)}; give --signal-col")
            js = tab.numeric[0]
        return None, js
    if jt is None or js is None:
        given = [j for j in (jt, js) if j is not None]
        rest = [j for j in tab.numeric if j not in given]
        if jt is None and js is None and len(rest) == 1 and src.sample_interval is not None:
            return None, rest[0]
        if len(rest) != 2 - len(given):
            raise LabRecordError(f"{tab.path}: cannot tell the time and signal columns apart: the numeric "
                                 f"columns are {', '.join(tab.label(j) for j in tab.numeric)}; give --time-col "
                                 "and --signal-col")
        if jt is None and js is None:
            named = [j for j in _by_name(tab, _TIME_RE) if j in rest]
            jt = named[0] if len(named) == 1 else rest[0]
            js = [j for j in rest if j != jt][0]
        elif jt is None:
            jt = rest[0]
        else:
            js = rest[0]
    if jt == js:
        raise LabRecordError(f"{tab.path}: the time and the signal are the same {tab.label(jt)}")
    return jt, js


def _info(tab: Table, bar: str, jt: Optional[int], j: int) -> Dict:
    return {"bar": bar, "file": tab.path, "time_column": None if jt is None else jt + 1, "column": j + 1,
            "name": tab.names[j] if tab.names else None, "delimiter": tab.delimiter, "encoding": tab.encoding,
            "metadata": tab.metadata}


def _time_base(tab: Table, jt: Optional[int], scale: float, src: Source, notes: List[str]) -> np.ndarray:
    """The time of one table [s]: its time column, or rebuilt from --sample-interval."""
    n = len(tab.lines)
    if n < 16:
        raise LabRecordError(f"{tab.path}: only {n} data rows; a record needs at least 16 samples")
    dt = src.sample_interval
    if jt is None and tab.time_base is not None:       # HopPyBar .raw: t0 and dt in header rows
        t0, dt0 = tab.time_base[0] * scale, tab.time_base[1] * scale
        if dt is not None and abs(dt - dt0) > 1e-6 * dt0:
            raise LabRecordError(f"--sample-interval {dt:.6g} s disagrees with {tab.path}'s header row: dt = "
                                 f"{dt0:.6g} s; drop --sample-interval")
        return t0 + dt0 * np.arange(n)
    if jt is None:
        notes.append(f"NOTE: {tab.path}: no time column: time base rebuilt as i * {dt:.6g} s (--sample-interval)")
        return dt * np.arange(n)
    t = tab.column(jt, "time") * scale
    if dt is None:
        d = np.diff(t)
        if np.any(d <= 0):
            i = int(np.flatnonzero(d <= 0)[0])
            distinct = int(np.unique(t).size)
            raise LabRecordError(
                f"{tab.path}: time is not increasing at data row {i + 2} ({t[i]:g} -> {t[i + 1]:g} s; {distinct} "
                f"distinct values in {n} rows): if the time column is rounded or absent give --sample-interval DT "
                "[s] to rebuild the time base, else check --time-col")
        return t
    tb = t[0] + dt * np.arange(n)
    steps = np.diff(np.unique(t))
    quantum = float(steps.max()) if steps.size else 0.0
    err = float(np.max(np.abs(tb - t)))
    if err > quantum + 2.0 * dt + 1e-3 * abs(t[-1] - t[0]):
        raise LabRecordError(
            f"--sample-interval {dt:.6g} s disagrees with {tab.path}'s time column: {n} samples every {dt:.6g} s "
            f"end at {tb[-1]:.6g} s, the column at {t[-1]:.6g} s (median step {(t[-1] - t[0]) / (n - 1):.6g} s)")
    notes.append(f"NOTE: {tab.path}: time base rebuilt as {t[0]:.6g} s + i * {dt:.6g} s (--sample-interval); the "
                 f"time column has {int(np.unique(t).size)} distinct values in {n} rows, off by at most "
                 f"{err:.3g} s from it")
    return tb


def load_signals(src: Source) -> Signals:
    """Read the record, put every channel on one uniform time base (the first channel's, cut to
    the range all channels cover; an irregular one resampled onto its median interval, others
    interpolated onto it when their times differ — each said in the notes) and average the gauges
    of each bar."""
    scale = TIME_UNITS[src.time_units]
    notes: List[str] = []
    chans: List[Tuple[str, np.ndarray, np.ndarray, Dict]] = []   # (bar, time, signal, info)
    if src.table:
        tab = read_table(src.table, src.delimiter, sheet=src.sheet, encoding=src.encoding)
        notes += [f"NOTE: {n}" for n in tab.notes]
        jt, ji, jr = _table_columns(tab, src, notes)
        t = _time_base(tab, jt, scale, src, notes)
        for bar, js in (("incident", ji), ("transmitted", jr)):
            chans += [(bar, t, tab.column(j, bar), _info(tab, bar, jt, j)) for j in js]
    else:
        for bar, files in (("incident", src.incident_files), ("transmitted", src.transmitted_files)):
            for path in files:
                tab = read_table(path, src.delimiter, sheet=src.sheet, encoding=src.encoding)
                notes += [f"NOTE: {n}" for n in tab.notes]
                jt, js = _channel_columns(tab, src)
                chans.append((bar, _time_base(tab, jt, scale, src, notes), tab.column(js, "signal"),
                              _info(tab, bar, jt, js)))
    ref = chans[0][1]
    lo = max(c[1][0] for c in chans)
    hi = min(c[1][-1] for c in chans)
    if hi <= lo:
        raise LabRecordError("the channels' time ranges do not overlap: " + "; ".join(
            f"{c[3]['file']} {c[1][0]:.6g}..{c[1][-1]:.6g} s" for c in chans))
    d = np.diff(ref)
    dt = float(np.median(d))
    keep = (ref >= lo) & (ref <= hi)
    t = ref[keep]
    base = {"sample_interval": dt, "resampled": False}
    if np.max(np.abs(d - dt)) > IRREGULAR_RTOL * dt:
        t = lo + dt * np.arange(int(math.floor((hi - lo) / dt * (1 + 1e-12))) + 1)
        base.update(resampled=True, interval_min=float(d.min()), interval_max=float(d.max()))
        notes.append(f"NOTE: the time base is irregular (sample interval {d.min():.4g} .. {d.max():.4g} s): "
                     f"resampled linearly onto a uniform {dt:.4g} s base ({t.size} samples)")
    bars: Dict[str, List[np.ndarray]] = {b: [] for b in BARS}
    for bar, tc, x, info in chans:
        if not base["resampled"] and tc.size == ref.size and np.max(np.abs(tc - ref)) <= 1e-3 * dt:
            bars[bar].append(x[keep])
        else:
            bars[bar].append(np.interp(t, tc, x))
            info["interpolated"] = True
            if tc is not ref:
                notes.append(f"NOTE: {info['file']}: interpolated onto the first channel's time base")
    if t.size < 16:
        raise LabRecordError(f"the channels share only {t.size} samples of time; a record needs at least 16")
    return Signals(time=t, bars={b: np.mean(np.vstack(v), axis=0) for b, v in bars.items()},
                   channels=[c[3] for c in chans], gauges={b: len(v) for b, v in bars.items()},
                   notes=list(dict.fromkeys(notes)), time_base=base)
