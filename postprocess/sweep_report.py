"""Postprocessing of a sweep folder: ``sweep.csv`` / ``sweep.json``, Figs. 6 and 7, the HTML page
(``./shpb report DIR``) and the findings page (``--doc``).  Reads result files only, through
:mod:`postprocess.schema`; knows nothing of the engines (docs/sweep.md describes the folder).

:func:`summarize_sweep` takes the runs as plain dicts (what ``shpbkit.sweep`` planned and ran)::

    {"line": 3, "description": "v0=7", "status": "ran" | "skipped" | "failed" | "pending",
     "key": "0123abcd...", "result": "/abs/DIR/runs/KEY.h5", "log": "/abs/DIR/runs/KEY.log" or "",
     "wall": 4.2 [s], "values": {...table row...}, "rows": [(line, description), ...],
     "message": "", "params": {...every parameter, SI...}}

``rows`` lists every table row that shares the run (equal parameters): each becomes its own row
of ``sweep.csv`` / ``sweep.json`` pointing at the shared result, with ``same_run_as`` = the line
of the first such row (empty for the first).
"""
from __future__ import annotations

import collections
import csv
import html as H
import io
import json
import math
import os
import shutil
import time
from typing import Dict, List, Mapping, Optional, Sequence

from . import findings as FD
from .pages import ReportError, fmt, html_page, table_html
from .schema import atomic_text, inside

RUNS = "runs"
SWEPT_ORDER = ("v0", "sigma_r", "mu", "n", "lam")
FIG_NAMES = {"v0": "Fig. 6a", "sigma_r": "Fig. 6b"}
ROW_KEYS = ("line", "description", "status", "key", "same_run_as", "result", "log", "run_wall_s")
EXTRA_UNITS = {"line": "", "description": "", "status": "", "key": "", "same_run_as": "", "result": "", "log": "",
               "run_wall_s": "s", "broken_total": "1", "fractured": "", "t_first_failure": "s",
               "failure_edge_distance_first": "1", "failure_edge_distance_last": "1"}
FRACTURE_KEYS = ("broken_total", "fractured", "t_first_failure",
                 "failure_edge_distance_first", "failure_edge_distance_last")
EXTRA_DOC = {
    "status": "ran (this sweep), skipped (finished before, recognised by its parameters), failed, or unreadable",
    "key": "hash of the complete parameters + engine: the run's file name in runs/",
    "same_run_as": "line of the first table row with the same parameters (this row shares its result); empty "
                   "for that first row",
    "broken_total": "broken bonds (tensile + shear) by the end of the run",
    "fractured": "True when at least one bond broke",
    "failure_edge_distance_first": "mean edge closeness (postprocess.metrics.edge_closeness: 0 centre, 1 edge) of the first quarter of failures (same scale)",
    "failure_edge_distance_last": "mean edge distance of the last quarter of failures",
}
# spreadsheet programs run a cell starting with one of these as a formula
FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


# ------------------------------------------------------------------------------------------------
# one run's fracture pattern
# ------------------------------------------------------------------------------------------------
def fracture_pattern(result: Mapping) -> Dict:
    """Where and when bonds broke: count, first failure time, and the edge closeness of the first and
    last quarter of the failures (postprocess.metrics; the "edges first" correlation itself is the
    summary's ``corr_time_centre``, from the same registry)."""
    import numpy as np
    from . import metrics as M
    t = np.asarray(result.get("failures/time", []), float)
    out = {"broken_total": int(len(t)), "fractured": bool(len(t) > 0), "t_first_failure": None,
           "failure_edge_distance_first": None, "failure_edge_distance_last": None}
    if not len(t) or "geometry/grain_initial_position" not in result:
        return out
    first, last = M.edge_closeness_quarters(result)
    out.update(t_first_failure=float(t.min()), failure_edge_distance_first=first, failure_edge_distance_last=last)
    return out


# ------------------------------------------------------------------------------------------------
# which parameters vary
# ------------------------------------------------------------------------------------------------
def reference(rows: Sequence[Mapping], keys: Sequence[str]) -> Dict:
    """The base case of a one-at-a-time table: each varying parameter's most common value."""
    return {k: collections.Counter(r["params"][k] for r in rows).most_common(1)[0][0] for k in keys}


def swept_keys(rows: Sequence[Mapping]) -> List[str]:
    """Parameters that take more than one value over ``rows`` (SWEPT_ORDER first, then by name)."""
    names = list(dict.fromkeys(k for r in rows for k in r["params"]))
    keys = [k for k in names if len({json.dumps(r["params"].get(k)) for r in rows}) > 1]
    return sorted(keys, key=lambda k: (SWEPT_ORDER.index(k) if k in SWEPT_ORDER else len(SWEPT_ORDER), k))


def series(rows: Sequence[Mapping], key: str, keys: Sequence[str], ref: Mapping) -> List[Mapping]:
    """Rows where ``key`` varies and every other swept parameter is at the reference value."""
    s = [r for r in rows if all(r["params"][k] == ref[k] for k in keys if k != key)]
    return sorted(s, key=lambda r: r["params"][key])


# ------------------------------------------------------------------------------------------------
# sweep.csv / sweep.json
# ------------------------------------------------------------------------------------------------
def csv_cell(v) -> str:
    """A CSV cell: numbers as Python writes them (repr of floats: exact), None empty, and text that
    a spreadsheet would run as a formula (starting with = + - @ tab CR) prefixed with a quote."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, (int, float)):
        return repr(v)
    s = str(v)
    return "'" + s if s.startswith(FORMULA_START) else s


def _json_default(v):
    import numpy as np
    if isinstance(v, np.generic):
        return v.item()
    raise TypeError(type(v))


def summarize_sweep(runs: Sequence[Mapping], out: str, table: str, engine: str, jobs: int, wall: float,
                    param_units: Mapping[str, str], kit_version: str = "unknown", figures: bool = True,
                    cores: Optional[int] = None) -> Dict:
    """sweep.csv, sweep.json and the figures from the finished runs (module docstring); returns the
    sweep.json dict.  ``param_units``: every parameter's unit ("1" = dimensionless)."""
    from .analysis import analyze
    from .schema import read_result
    from .summary import UNITS as SUNITS, summarize
    per_run, analyses = [], {}
    for r in runs:
        row = {"line": r["line"], "description": r["description"], "status": r["status"], "key": r["key"],
               "result": os.path.relpath(r["result"], out) if r["status"] in ("ran", "skipped") else None,
               "log": os.path.relpath(r["log"], out) if r.get("log") else None,
               "run_wall_s": round(r["wall"], 3) if r["status"] == "ran" else None,
               "message": r.get("message") or None, "params": dict(r["params"]), "rows": list(r.get("rows") or [])}
        if r["status"] in ("ran", "skipped"):
            got = _postprocess_run(r["result"])
            if isinstance(got, str):      # a run the postprocessor cannot read is reported, not fatal
                row["status"] = "unreadable"
                row["message"] = f"postprocessing failed: {got}"
            else:
                s, wall_time, fracture, a = got
                row["summary"] = s
                if r["status"] == "skipped":   # a run of an earlier sweep: the engine's own wall time
                    row["run_wall_s"] = round(float(wall_time), 3) \
                        if isinstance(wall_time, (int, float)) and math.isfinite(wall_time) else None
                row["fracture"] = fracture
                analyses[r["key"]] = a
        per_run.append(row)
    ok = [r for r in per_run if "summary" in r]
    ens = ensemble_rows(ok, SUNITS)  # None unless some table row ran with several seeds
    view = ens if ens is not None else ok
    keys = swept_keys(view) if view else []
    ref = reference(view, keys) if view else {}
    skeys = [k for k in SUNITS if k not in ("params", "units", "file")]
    units = {k: EXTRA_UNITS[k] for k in ROW_KEYS}
    names = ok[0]["params"] if ok else per_run[0]["params"] if per_run else {}
    units.update({k: param_units.get(k, "") for k in names})
    units.update({k: SUNITS[k] for k in skeys})
    units.update({k: EXTRA_UNITS[k] for k in FRACTURE_KEYS})
    units["notes"], units["message"] = "", ""
    flat = []
    for r in per_run:
        rows = r["rows"] or [(r["line"], r["description"])]
        for i, (line, desc) in enumerate(rows):
            f = {k: r.get(k) for k in ROW_KEYS}
            f.update(line=line, description=desc, same_run_as=rows[0][0] if i else None)
            f.update(r["params"])
            s = r.get("summary", {})
            f.update({k: s.get(k) for k in skeys})
            f.update(r.get("fracture") or {k: None for k in FRACTURE_KEYS})
            f["notes"] = " | ".join(s.get("notes") or [])
            f["message"] = r.get("message")
            flat.append(f)
    flat.sort(key=lambda f: f["line"])
    columns = list(flat[0]) if flat else []
    made = make_figures(out, view, analyses, keys, ref) if figures and view else {}
    doc = {"table": os.path.abspath(table), "engine": engine, "jobs": jobs, "cores": cores or os.cpu_count(),
           "wall_s": round(wall, 3),
           "ran": sum(r["status"] == "ran" for r in per_run), "skipped": sum(r["status"] == "skipped" for r in per_run),
           "kit_version": kit_version, "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
           "swept": keys, "reference": ref, "figures": made,
           "failed": [{"line": r["line"], "description": r["description"], "log": r["log"], "message": r["message"]}
                      for r in per_run if r["status"] == "failed"],
           "unreadable": [{"line": r["line"], "description": r["description"], "result": r["result"],
                           "message": r["message"]} for r in per_run if r["status"] == "unreadable"],
           "units": {k: units.get(k, "") for k in columns}, "doc": dict(EXTRA_DOC),
           "columns": columns, "runs": flat}
    if ens is not None:   # sweep.csv: one row per table row, mean and standard error; the runs: sweep_runs.csv
        erows, ecols, eunits = ensemble_table(ens, units)
        doc.update(ensembles=erows, ensemble_columns=ecols, ensemble_units=eunits)
        atomic_text(os.path.join(out, "sweep_runs.csv"), _csv(flat, columns, units))
        atomic_text(os.path.join(out, "sweep.json"), json.dumps(doc, indent=1, default=_json_default))
        atomic_text(os.path.join(out, "sweep.csv"), _csv(erows, ecols, eunits))
        return doc
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([csv_cell(f"{c} [{units[c]}]" if units.get(c) else c) for c in columns])
    for f in flat:
        w.writerow([csv_cell(f[c]) for c in columns])
    atomic_text(os.path.join(out, "sweep.json"), json.dumps(doc, indent=1, default=_json_default))
    atomic_text(os.path.join(out, "sweep.csv"), buf.getvalue())
    return doc


def _csv(rows: Sequence[Mapping], columns: Sequence[str], units: Mapping[str, str]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([csv_cell(f"{c} [{units[c]}]" if units.get(c) else c) for c in columns])
    for f in rows:
        w.writerow([csv_cell(json.dumps(f.get(c)) if isinstance(f.get(c), (list, dict)) else f.get(c))
                    for c in columns])
    return buf.getvalue()


def ensemble_rows(ok: Sequence[Mapping], units: Mapping[str, str]) -> Optional[List[Dict]]:
    """The runs of a seeded sweep grouped by table line (None when no line ran more than one seed).
    Each group's ``stats`` is its postprocess.ensemble.ensemble_summary (K_mean, K_se, K_n, modes,
    regime shares, units); it is also a run-like row for the figures: ``summary`` holds each number's
    mean as ``K`` and standard error as ``K_se``, ``params`` the parameters without the seed, ``key``
    the first seed's run (Fig. 7 is drawn from one run per row)."""
    from .ensemble import ensemble_summary
    groups: "collections.OrderedDict[int, List[Mapping]]" = collections.OrderedDict()
    for r in ok:
        for line, _ in (r.get("rows") or [(r["line"], r["description"])]):
            groups.setdefault(line, []).append(r)
    if all(len(g) < 2 for g in groups.values()):
        return None
    out = []
    for line, g in groups.items():
        g = sorted(g, key=lambda r: r["params"].get("seed", 0))
        st = ensemble_summary([dict(r["summary"], params=r["params"]) for r in g], units)
        summary = {k[:-5]: v for k, v in st.items() if k.endswith("_mean")}
        summary.update({k: v for k, v in st.items() if k.endswith("_se")})
        desc = next(d for ln, d in (g[0].get("rows") or [(g[0]["line"], g[0]["description"])]) if ln == line)
        out.append({"line": line, "description": desc, "key": g[0]["key"], "seeds": st["seeds"],
                    "params": {k: v for k, v in g[0]["params"].items() if k != "seed"}, "stats": st,
                    "summary": summary})
    return out


def ensemble_table(ens: Sequence[Mapping], param_units: Mapping[str, str]):
    """(rows, columns, units) of sweep.csv for a seeded sweep: line, description, runs, seeds, the
    parameters, then every number's K_n, K_mean, K_se, K_bimodal (K_modes when bimodal) and the
    regime shares."""
    rows = []
    u = {"line": "", "description": ""}
    for e in ens:
        st = e["stats"]
        f = {"line": e["line"], "description": e["description"], "runs": st["runs"], "seeds": st["seeds"]}
        f.update(e["params"])
        f.update({k: v for k, v in st.items() if k not in ("files", "units", "runs", "seeds")})
        rows.append(f)
        u.update(st["units"])
    u.update({k: param_units.get(k, "") for k in ens[0]["params"]} if ens else {})
    cols = list(dict.fromkeys(k for f in rows for k in f))
    return rows, cols, {c: u.get(c, "") for c in cols}


def _postprocess_run(path):
    """One run's part of the summary: (summary, wall time, fracture pattern, analysis), or the
    error's text."""
    from .analysis import analyze
    from .schema import read_result
    from .summary import summarize
    try:
        res = read_result(path)
        a = analyze(res)
        s = summarize(res, a)
        for k in ("params", "units", "file"):
            s.pop(k, None)
        return s, (res.get("run") or {}).get("wall_time_s"), fracture_pattern(res), a
    except Exception as e:  # noqa: BLE001 - reported as an unreadable run
        return str(e) or type(e).__name__


def _draw(task):
    """One figure of :func:`make_figures`: drawn and saved, or the FigureError's text."""
    from . import figures as F
    fig_id, path, k, data, fixed = task
    try:
        fig = F.fig6_energy(data, k, fixed=fixed) if fig_id == "fig6" else F.fig7_forces(data, k, fixed=fixed)
    except F.FigureError as e:
        return str(e)
    F.save(fig, path)
    return None


def make_figures(out: str, rows: List[Dict], analyses: Dict, keys: Sequence[str], ref: Dict) -> Dict[str, Dict]:
    """Fig. 6 (E_kr and eta) and Fig. 7 (P1, P2 against deformation) for every swept parameter,
    each over the runs where only that parameter differs from the reference (base) case."""
    tasks, meta = [], []
    for k in keys:
        s = series(rows, k, keys, ref)
        if len(s) < 2:
            continue
        fixed = {kk: vv for kk, vv in s[0]["params"].items() if kk != k}
        sums = [dict(r["summary"], params=r["params"]) for r in s]
        name = FIG_NAMES.get(k, "Fig. 6 view")
        for fig_id, fname, data in (("fig6", f"fig6_{k}.png", sums),
                                    ("fig7", f"fig7_{k}.png", [analyses[r["key"]] for r in s])):
            tasks.append((fig_id, os.path.join(out, fname), k, data, fixed))
            title = (f"{name}: E_kr and η against {k}" if fig_id == "fig6" else
                     ("Fig. 7" if k == "v0" else "Fig. 7 view") + f": P1 and P2 against specimen deformation, by {k}")
            meta.append((fname, {"key": k, "figure": fig_id, "title": title, "runs": [r["description"] for r in s]}))
    made = {}
    for (fname, info), err in zip(meta, map(_draw, tasks)):
        made[fname] = {"key": info["key"], "figure": info["figure"], "error": err} if err else info
    return made


# ------------------------------------------------------------------------------------------------
# reading a sweep folder back (hostile-proof: sweep.json may have been edited)
# ------------------------------------------------------------------------------------------------
MAX_SWEEP_JSON = 64 * 2 ** 20     # bytes: far above any real sweep (Table I: ~60 kB)


def _bad(path, what):
    return ReportError(f"{os.path.join(path, 'sweep.json')}: {what}: not a sweep summary written by this kit "
                       f"(make it again with ./shpb sweep TABLE --out {path})")


def load_sweep(path: str) -> Dict:
    """DIR/sweep.json, checked: a JSON object whose fields have the types the report reads."""
    j = os.path.join(path, "sweep.json")
    if not os.path.isfile(j):
        raise ReportError(f"{path} is a folder without sweep.json: not a sweep's output folder "
                          f"(make one with ./shpb sweep TABLE --out {path})")
    if os.path.getsize(j) > MAX_SWEEP_JSON:
        raise _bad(path, f"{os.path.getsize(j)} bytes, more than the {MAX_SWEEP_JSON} allowed")
    try:
        with open(j, encoding="utf-8") as fh:
            doc = json.load(fh)
    except (ValueError, UnicodeDecodeError, RecursionError) as e:
        raise _bad(path, f"not JSON ({e or 'nested too deeply'})") from None
    if not isinstance(doc, dict):
        raise _bad(path, f"a JSON {type(doc).__name__}, not an object")
    need = {"runs": list, "units": dict, "table": str, "engine": str}
    for k, t in need.items():
        if not isinstance(doc.get(k), t):
            raise _bad(path, f"field {k!r} is {type(doc.get(k)).__name__}, expected {t.__name__}")
    opt = {"figures": dict, "swept": list, "reference": dict, "failed": list}
    for k, t in opt.items():
        if k in doc and not isinstance(doc[k], t):
            raise _bad(path, f"field {k!r} is {type(doc[k]).__name__}, expected {t.__name__}")
    for i, r in enumerate(doc["runs"]):
        if not isinstance(r, dict) or not isinstance(r.get("description"), str) or r.get("status") not in \
                ("ran", "skipped", "failed", "pending", "unreadable"):
            raise _bad(path, f"runs[{i}] is not a run row (description, status)")
    for k in doc.get("swept", []):
        if not isinstance(k, str):
            raise _bad(path, f"swept holds {k!r}, not a parameter name")
    for f in doc.get("failed", []):
        if not isinstance(f, dict):
            raise _bad(path, "failed holds a non-object")
    for name, m in doc.get("figures", {}).items():
        if not isinstance(m, dict) or not (isinstance(m.get("error"), str) or
                                           (isinstance(m.get("title"), str) and isinstance(m.get("runs"), list))):
            raise _bad(path, f"figures[{name!r}] is not a figure entry")
    return doc


def report_dir(path: str, out: Optional[str] = None) -> str:
    """The HTML page of a sweep folder (``./shpb report DIR``): the runs table, Figs. 6 and 7 and
    the views for the other swept parameters.  Figures and data are copied into ``out`` (default
    DIR/report) so the page's folder can be moved on its own: only files that lie in DIR itself
    (a name in sweep.json that leads out of DIR, also through a link, is not copied and is said so
    on the page).  Written to a staging folder first: a failure leaves ``out`` as it was."""
    from .schema import staging
    doc = load_sweep(path)
    out = out or os.path.join(path, "report")
    runs = doc["runs"]
    keys = [k for k in doc.get("swept") or [] if isinstance(k, str)]
    units = doc["units"]
    cols = ["line", "description", "status"] + keys + ["E_i", "E_kr", "eta", "P1_max", "P2_max", "sigma_max",
                                                       "broken_tensile", "broken_shear", "t_first_failure"]
    if any(r.get("same_run_as") is not None for r in runs):
        cols.insert(3, "same_run_as")
    head = [f"{c} [{units[c]}]" if isinstance(units.get(c), str) and units[c] not in ("", "1") else c for c in cols]
    body = [[_cell(r.get(c)) for c in cols] for r in runs]
    numeric = [i for i, c in enumerate(cols) if c not in ("description", "status")]
    ref = doc.get("reference") or {}
    info = (f"<p>Table <code>{H.escape(doc['table'])}</code>, engine {H.escape(doc['engine'])}, "
            f"{len(runs)} rows, {H.escape(fmt(_cell(doc.get('jobs'))))} at a time, wall "
            f"{H.escape(fmt(_cell(doc.get('wall_s'))))} s (this sweep's own runs only), "
            f"kit {H.escape(str(doc.get('kit_version')))}, {H.escape(str(doc.get('created')))}.</p>"
            f"<p class=\"note\">Reference (base) case: "
            f"{H.escape(', '.join(f'{k} = {fmt(_cell(v))}' for k, v in ref.items()))}. "
            f"Each figure shows the runs where only its parameter differs from the reference. "
            f"Data: <a href=\"sweep.csv\">sweep.csv</a> · <a href=\"sweep.json\">sweep.json</a>. "
            f"One run's own report: <code>./shpb report {H.escape(path)}/runs/KEY.h5</code>.</p>")
    sections = [("Sweep", info)]
    ens = doc.get("ensembles")
    if isinstance(ens, list) and ens and all(isinstance(e, dict) for e in ens):
        sections.append(("Ensembles: mean ± standard error over seeds (SI units)", ensemble_html(ens, keys)))
    sections.append(("Runs (SI units)", table_html(body, head, numeric=numeric)))
    if doc.get("failed"):
        sections.append(("Failed runs", table_html([(_cell(f.get("line")), str(f.get("description")),
                                                     str(f.get("log") or ""), str(f.get("message") or ""))
                                                    for f in doc["failed"]], ["line", "description", "log", "message"])))
    copies = {}
    for fname, m in doc.get("figures", {}).items():
        src = inside(path, fname)
        if src is None or not os.path.isfile(src):
            sections.append((str(fname), f'<p class="note">not shown: {H.escape(repr(fname))} is not a file in '
                                         f'{H.escape(path)}</p>'))
        elif "error" in m:
            sections.append((fname, f'<p class="note">not drawn: {H.escape(m["error"])}</p>'))
        else:
            copies[os.path.basename(src)] = src
            sections.append((m["title"], f'<p><img src="{H.escape(os.path.basename(src))}" '
                                         f'alt="{H.escape(m["title"])}"></p>'
                                         f'<p class="note">runs: {H.escape(", ".join(map(str, m["runs"])))}</p>'))
    for f in ("sweep.csv", "sweep.json"):
        src = inside(path, f)
        if src and os.path.isfile(src):
            copies[f] = src
    page = html_page(f"SHPB sweep — {os.path.basename(doc['table'])}", sections)
    with staging(out) as tmp:
        for name, src in copies.items():
            if os.path.abspath(src) != os.path.abspath(os.path.join(out, name)):
                shutil.copyfile(src, os.path.join(tmp, name))
        with open(os.path.join(tmp, "report.html"), "w", encoding="utf-8") as fh:
            fh.write(page)
    return os.path.join(out, "report.html")


def _pm(row: Mapping, key: str) -> str:
    """'mean ± se' of an ensemble row (modes when bimodal), from numbers only (sweep.json may be edited)."""
    def num(v):
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    modes = row.get(key + "_modes")
    if row.get(key + "_bimodal") is True and isinstance(modes, list):
        return "bimodal: " + " / ".join(f"{fmt(m.get('mean'))} ({100 * m.get('share'):.0f} %)" for m in modes
                                        if isinstance(m, dict) and num(m.get("mean")) and num(m.get("share")))
    m, se = row.get(key + "_mean"), row.get(key + "_se")
    if not num(m):
        return ""
    return f"{fmt(m)} ± {fmt(se)}" if num(se) else fmt(m)


def ensemble_html(ens: Sequence[Mapping], keys: Sequence[str]) -> str:
    cols = ["E_kr", "eta", "sigma_max", "P1_max", "broken_fraction", "corr_time_centre", "jump_ratio"]
    head = ["line", "description", "runs"] + list(keys) + cols + ["regimes"]
    body = []
    for e in ens:
        sh = e.get("regime_shares") if isinstance(e.get("regime_shares"), dict) else {}
        body.append([_cell(e.get("line")), str(e.get("description")), _cell(e.get("runs"))]
                    + [_cell(e.get(k)) for k in keys] + [_pm(e, c) for c in cols]
                    + [", ".join(f"{k} {100 * v:.0f} %" for k, v in sh.items() if isinstance(v, (int, float)))])
    return table_html(body, head, numeric=list(range(2, len(head) - 1)))


def _cell(v):
    """A value from sweep.json for a table cell: numbers, text, None; anything else as text."""
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    return json.dumps(v)[:200]


def write_findings(sweep_dir: str, doc_path: str, command: str = "", table_path: Optional[str] = None) -> str:
    """Render the findings page (any path) from DIR/sweep.json (atomically)."""
    text = FD.findings_markdown(load_sweep(sweep_dir), command, table_path=table_path)
    os.makedirs(os.path.dirname(os.path.abspath(doc_path)), exist_ok=True)
    atomic_text(os.path.abspath(doc_path), text)
    return doc_path
