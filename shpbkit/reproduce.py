"""``./shpb reproduce``: the reproduction study that regenerates docs/reproduction.md.

Runs, through the kit's port-free sweep (resumable: a rerun reuses every finished run):

* Table I (yade_scripts/table1.table) under every reading (shpbkit.params.READINGS), each row with
  ``--seeds`` seeds of the bond-strength scatter;
* the regime map: v0 = 5 m/s, sigma_r and ks/kn on a grid, S_t by the paper's section rule, each
  cell with ``--map-seeds`` seeds;

then reads every result file, computes its summary and fracture pattern (postprocess), forms the
ensembles and the verdicts (postprocess.reproduction) and writes the page and its figures.
"""
from __future__ import annotations

import glob
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Dict, List, Optional

from .params import READINGS

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TABLE1 = os.path.join(ROOT, "yade_scripts", "table1.table")
MAP_SIGMA = (0.25e6, 0.5e6, 1e6, 2e6, 3e6, 5e6, 10e6, 20e6)     # [Pa] at v0 = 5 m/s
MAP_KS = (0.0, 0.25, 0.5, 1.0, 2.0)
SUMMARY_KEYS = ("E_i", "E_r", "E_t", "E_kr", "eta", "P1_max", "P2_max", "sigma_max", "strain_at_sigma_max", "eps_i",
                "eps_i_expected",
                "t_i", "t_i_expected", "bonds", "broken_tensile", "broken_shear", "E_kr_internal", "E_kr_eps2",
                "E_kr_flux", "E_kr_bond_failure", "E_kr_friction", "E_kr_kinetic", "E_kr_elastic", "E_kr_damping",
                "E_kr_contacts")


def run_row(path: str) -> Dict:
    """One run's row: its parameters, summary numbers and fracture-pattern numbers (SI)."""
    from postprocess.fracture import UNITS as FRACTURE_KEYS
    from postprocess.schema import read_result
    from postprocess.summary import summarize
    r = read_result(path)
    s = summarize(r)   # the fracture-pattern numbers are part of every simulation's summary
    row = {"params": r["params"], "file": path, "kit_version": r["attrs"].get("kit_version")}
    row.update({k: s.get(k) for k in SUMMARY_KEYS + tuple(FRACTURE_KEYS)})
    return row


def map_table(path: str, sigmas=MAP_SIGMA, kss=MAP_KS) -> str:
    """The regime map's yade-batch table (reading 'paper' strength rule, v0 = 5 m/s)."""
    lines = ["# regime map of the reproduction study (written by shpbkit.reproduce)", "description sigma_r ks_kn"]
    for ks in kss:
        for s in sigmas:
            lines.append(f"map_s{s:g}_ks{ks:g} {s!r} {ks!r}")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")
    return path


def collect(folder: str, jobs: int, trust: bool = True) -> List[Dict]:
    """The rows of the runs in ``folder``/runs that a resume would trust (shpbkit.sweep.usable_results:
    rejected, tampered, renamed files, lab records are named on stderr and not counted; ``trust``
    False, for --report-only: the runs' own kit, engine version and calibration are accepted)."""
    from .sweep import usable_results
    files = usable_results(folder, trust=trust) if os.path.isdir(folder) else []
    if not files:
        return []
    with ProcessPoolExecutor(max(1, jobs)) as ex:
        return list(ex.map(run_row, files, chunksize=4))


def study(out: str, seeds: int = 8, map_seeds: int = 4, jobs: Optional[int] = None, engine: str = "yade",
          doc: Optional[str] = None, figures_dir: Optional[str] = None, quiet: bool = False,
          table: str = TABLE1, map_sigma=MAP_SIGMA, map_ks=MAP_KS, report_only: bool = False) -> Dict:
    """Run (or, with ``report_only``, only read back) the study's sweeps in ``out`` and write the page."""
    from postprocess import reproduction as R
    from postprocess.figures import save
    from postprocess.schema import read_result
    from .engines import kit_version
    from .params import parse_params
    from .sweep import sweep
    jobs = jobs or len(os.sched_getaffinity(0))
    out = os.path.abspath(out)
    if not report_only:
        os.makedirs(out, exist_ok=True)
    t0 = time.time()
    readings = {}
    nruns = 0
    for name, spec in READINGS.items():
        d = os.path.join(out, f"table1-{name}")
        if not report_only:
            sweep(table, d, jobs=jobs, engine=engine, base=parse_params({"reading": name}), quiet=quiet,
                  figures=False, seeds=seeds)
        rows = collect(d, jobs, trust=not report_only)
        nruns += len(rows)
        ens = R.ensembles(rows)
        readings[name] = {"doc": spec["doc"], "ens": ens, "verdicts": R.verdicts(ens), "rows": rows}
    md = os.path.join(out, "regime-map")
    if not report_only:
        os.makedirs(md, exist_ok=True)
        sweep(map_table(os.path.join(out, "regime-map.table"), map_sigma, map_ks), md, jobs=jobs, engine=engine,
              base=parse_params({"reading": "paper"}), quiet=quiet, figures=False, seeds=map_seeds)
    map_rows = collect(md, jobs, trust=not report_only)
    nruns += len(map_rows)
    if report_only and not nruns:
        from .errors import KitError
        raise KitError(f"--report-only with --out {out!r}: the folder holds no finished runs (table1-*/runs/*.h5, "
                       f"regime-map/runs/*.h5), not allowed: expected the folder of a study run before")
    cells = R.regime_cells(R.ensembles(map_rows))
    wall = time.time() - t0
    all_rows = [x for rd in readings.values() for x in rd["rows"]] + map_rows
    kits = sorted({str(x.get("kit_version")) for x in all_rows})
    if report_only:   # the runs' own numbers: their kit, seeds and the sweeps' wall time
        import json
        wall = 0.0
        for d in [os.path.join(out, f"table1-{n}") for n in readings] + [md]:
            try:
                wall += float(json.load(open(os.path.join(d, "sweep.json")))["wall_s"])
            except (OSError, ValueError, KeyError, TypeError):
                pass
        seeds = max((e["runs"] for rd in readings.values() for e in rd["ens"]), default=seeds)
        map_seeds = max((c["runs"] or 0 for c in cells), default=map_seeds)

    doc = doc or os.path.join(ROOT, "docs", "reproduction.md")
    figures_dir = figures_dir or os.path.join(os.path.dirname(doc), "figures", "reproduction")
    os.makedirs(figures_dir, exist_ok=True)
    rel = os.path.relpath(figures_dir, os.path.dirname(doc))
    figs = {}
    ens_by = {n: rd["ens"] for n, rd in readings.items()}
    for key in ("v0", "sigma_r"):
        figs[f"fig6_{key}"] = save(R.plot_fig6(ens_by, key), os.path.join(figures_dir, f"fig6_{key}.png"))
    # the base case under each reading at its effective paper-rule strength
    from .model import build_model
    marks = {}
    for name in readings:
        m = build_model(parse_params({"reading": name}))
        sec = build_model(parse_params({"reading": "paper", "ks_kn": m.params.ks_kn}))
        # the sigma_r whose section-rule S_t equals this reading's S_t
        marks[f"base, reading '{name}'"] = (m.params.sigma_r * m.S_t / sec.S_t / m.params.v0, m.params.ks_kn)
    figs["regime_map"] = save(R.plot_regime_map(cells, marks), os.path.join(figures_dir, "regime_map.png"))
    for name, rd in readings.items():
        base = [r for r in rd["rows"] if all(r["params"][k] == v for k, v in R.BASE.items())]
        if base:
            first = min(base, key=lambda r: r["params"]["seed"])
            from postprocess.report import pattern_figure
            fig = pattern_figure(read_result(first["file"]))
            fig.suptitle(f"base case, reading '{name}', seed {first['params']['seed']}", fontsize=9)
            figs[f"pattern_{name}"] = save(fig, os.path.join(figures_dir, f"pattern_{name}.png"))
    figs = {k: os.path.join(rel, os.path.basename(v)) for k, v in figs.items()}
    cmd = "./shpb reproduce" + (f" --seeds {seeds}" if seeds != 8 else "") + \
        (f" --map-seeds {map_seeds}" if map_seeds != 4 else "")
    sens = None   # the sensitivity study's per-finding robustness (./shpb sensitivity), when it has run
    sj = os.path.join(os.path.dirname(doc), "figures", "sensitivity", "sensitivity.json")
    if os.path.exists(sj):
        import json
        with open(sj) as f:
            sens = json.load(f)
    ctx = {"sensitivity": sens, "command": cmd, "kit_version": ", ".join(kits) if report_only else kit_version(), "engine": engine, "seeds": seeds, "map_seeds": map_seeds,
           "wall": wall, "jobs": jobs, "runs": nruns, "readings": readings, "cells": cells, "figures": figs,
           "report_only": report_only}
    from postprocess.schema import atomic_text
    atomic_text(doc, R.markdown(ctx))
    return ctx


def check_study_args(out: str, doc: Optional[str], report_only: bool, **counts) -> None:
    """Everything a study's page needs, checked before any sweep runs: seed counts, the page's path
    (a file, not a folder), and for --report-only a folder that exists (KitError, one line)."""
    from .errors import KitError
    from postprocess.schema import PostprocessError, check_target
    for name, (n, top) in counts.items():
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= top:
            raise KitError(f"{name} {n!r} is not allowed: expected an integer from 1 to {top}")
    if doc is not None:
        if doc.endswith(os.sep) or os.path.isdir(doc):
            raise KitError(f"--doc {doc!r} is a folder, not allowed: expected a page's file name such as "
                           f"{os.path.join(doc, 'page.md')}")
        try:
            check_target(doc, "--doc")
        except PostprocessError as e:
            raise KitError(str(e)) from None
    if report_only and not os.path.isdir(out):
        raise KitError(f"--report-only with --out {out!r}: no such folder, not allowed: expected the folder of a "
                       f"study run before")


def cmd_reproduce(args) -> int:
    check_study_args(args.out, args.doc, args.report_only, **{"--seeds": (args.seeds, 10000),
                                                                 "--map-seeds": (args.map_seeds, 10000)})
    ctx = study(args.out, seeds=args.seeds, map_seeds=args.map_seeds, jobs=args.jobs, doc=args.doc, quiet=args.quiet,
                report_only=args.report_only)
    sys.stderr.write(f"[reproduce] {ctx['runs']} runs, {ctx['wall']:.0f} s; wrote {args.doc or 'docs/reproduction.md'}\n")
    return 0


def register(sub):
    s = sub.add_parser("reproduce", help="the reproduction study: Table I x readings x seeds, regime map; "
                                         "regenerates docs/reproduction.md",
                       description=__doc__, formatter_class=__import__("argparse").RawDescriptionHelpFormatter)
    s.add_argument("--out", default="results/reproduction", metavar="DIR",
                   help="study folder (sweeps are resumed from it; default results/reproduction)")
    s.add_argument("--seeds", type=int, default=8, metavar="N", help="seeds per Table I row (default 8)")
    s.add_argument("--map-seeds", type=int, default=4, metavar="N", help="seeds per regime-map cell (default 4)")
    s.add_argument("--jobs", "-j", type=int, default=None, metavar="N", help="runs at once (default: the cores)")
    s.add_argument("--doc", default=None, metavar="FILE.md", help="page to write (default docs/reproduction.md)")
    s.add_argument("--quiet", action="store_true", help="no progress display")
    s.add_argument("--report-only", action="store_true",
                   help="run nothing: read the runs already in --out and write the page (the kit commit, seeds and "
                        "wall time it states are the runs' own)")
    s.set_defaults(func=cmd_reproduce)
