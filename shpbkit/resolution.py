"""``./shpb resolution``: the resolution study that regenerates docs/resolution.md; ``./shpb pack``: make
a random packing ahead of time; :func:`bench_resolutions`: the cost against the model size
(``./shpb bench --resolution 7,13,25``).

The study runs, through the kit's port-free sweep (resumable: a rerun reuses every finished run), the
base case at each resolution (N_side corner grains per side; a packing has as many grains) under every
reading (shpbkit.params.READINGS), for the lattice and the random packing (packing_seed 1), each with
``--seeds`` seeds of the bond-strength scatter.  It then reads every result file, computes its
summary and fracture pattern (postprocess), and hands the rows to postprocess.resolution for the
ensembles, the convergence verdicts, the page and its figures.  Every (specimen, resolution) needs a
calibration (./shpb calibrate --set specimen_resolution=N [--set specimen=packing]).
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import resource
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Dict, List, Optional, Sequence

from .errors import KitError
from .params import READINGS

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_RESOLUTIONS = (7, 13, 25)
DEFAULT_SPECIMENS = ("lattice", "packing")
COST_JSON = os.path.join(ROOT, "docs", "figures", "resolution_cost.json")
COST_PNG = os.path.join(ROOT, "docs", "figures", "resolution_cost.png")


def parse_list(text: str, name: str, kind=int, allowed=None) -> List:
    try:
        vals = [kind(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise KitError(f"{name} {text!r}: expected a comma-separated list") from None
    if not vals or (allowed is not None and any(v not in allowed for v in vals)):
        raise KitError(f"{name} {text!r}: expected a comma-separated list of {allowed or 'values'}")
    return vals


def _resolutions_of(spec, resolutions, packing_resolutions):
    return packing_resolutions if (spec == "packing" and packing_resolutions) else resolutions


def study_table(path: str, resolutions: Sequence[int], specimens: Sequence[str],
                packing_resolutions: Optional[Sequence[int]] = None) -> str:
    """The study's sweep table: one row per (reading, specimen, resolution)."""
    lines = ["# resolution study (written by shpbkit.resolution)", "description reading specimen specimen_resolution"]
    for reading in READINGS:
        for spec in specimens:
            for n in _resolutions_of(spec, resolutions, packing_resolutions):
                lines.append(f"{reading}_{spec}_n{n} '{reading}' '{spec}' {n}")
    from postprocess.schema import atomic_text
    atomic_text(path, "\n".join(lines) + "\n")
    return path


def run_row(path: str) -> Dict:
    """One run's numbers (postprocess.resolution.row)."""
    from postprocess.resolution import row
    from postprocess.schema import read_result
    return row(read_result(path), path)


def collect(folder: str, jobs: int, trust: bool = True) -> List[Dict]:
    """The rows of the runs a resume would trust (shpbkit.reproduce.collect)."""
    from .sweep import usable_results
    files = usable_results(folder, trust=trust) if os.path.isdir(folder) else []
    if not files:
        return []
    with ProcessPoolExecutor(max(1, jobs)) as ex:
        return list(ex.map(run_row, files, chunksize=2))


def check_calibrations(resolutions, specimens, packing_resolutions=None):
    """Every geometry the study needs is calibrated (else one line naming the command)."""
    from . import calibration
    from .params import parse_params
    missing = []
    for reading in READINGS:
        for spec in specimens:
            for n in _resolutions_of(spec, resolutions, packing_resolutions):
                p = parse_params({"reading": reading, "specimen": spec, "specimen_resolution": n})
                try:
                    calibration.lookup(p, strength=READINGS[reading]["strength_rule"] == "tension_test")
                except KitError:
                    cmd = f"./shpb calibrate --set specimen_resolution={n}" + (" --set specimen=packing"
                                                                               if spec == "packing" else "")
                    if cmd not in missing:
                        missing.append(cmd)
    if missing:
        raise KitError("the study needs calibrations that are not stored yet; measure them with: "
                       + "; ".join(missing))


def study(out: str, resolutions=DEFAULT_RESOLUTIONS, specimens=DEFAULT_SPECIMENS, seeds: int = 4,
          jobs: Optional[int] = None, engine: str = "yade", doc: Optional[str] = None,
          figures_dir: Optional[str] = None, quiet: bool = False, packing_resolutions=None,
          report_only: bool = False) -> Dict:
    from postprocess import resolution as R
    from postprocess.figures import save
    from postprocess.schema import atomic_text
    from .engines import kit_version
    from .sweep import sweep
    if not report_only:
        check_calibrations(resolutions, specimens, packing_resolutions)
    jobs = jobs or len(os.sched_getaffinity(0))
    out = os.path.abspath(out)
    if not report_only:
        os.makedirs(out, exist_ok=True)
    t0 = time.time()
    if not report_only:
        table = study_table(os.path.join(out, "resolution.table"), resolutions, specimens, packing_resolutions)
        sweep(table, os.path.join(out, "sweep"), jobs=jobs, engine=engine, quiet=quiet, figures=False, seeds=seeds)
    rows = collect(os.path.join(out, "sweep"), jobs, trust=not report_only)
    if report_only and not rows:
        raise KitError(f"--report-only with --out {out!r}: the folder holds no finished runs (sweep/runs/*.h5), not "
                       f"allowed: expected the folder of a study run before")
    if report_only:   # the runs in the folder, whatever they are; the page says what it found
        seeds = max((len([r for r in rows if (r["reading"], r["specimen"], r["resolution"]) == k])
                     for k in {(r["reading"], r["specimen"], r["resolution"]) for r in rows}), default=0)
    wall = time.time() - t0
    groups = R.ensembles(rows)
    verdicts = R.convergence(groups)
    doc = doc or os.path.join(ROOT, "docs", "resolution.md")
    figures_dir = figures_dir or os.path.join(os.path.dirname(doc), "figures", "resolution")
    os.makedirs(figures_dir, exist_ok=True)
    rel = os.path.relpath(figures_dir, os.path.dirname(doc))
    figs = {"convergence": save(R.plot_convergence(groups), os.path.join(figures_dir, "convergence.png"))}
    figs = {k: os.path.join(rel, os.path.basename(v)) for k, v in figs.items()}
    cost = json.load(open(COST_JSON)) if os.path.exists(COST_JSON) else None
    if cost is not None:
        figs["cost"] = os.path.relpath(COST_PNG, os.path.dirname(doc))
    argv = sys.argv[2:] if len(sys.argv) > 2 and sys.argv[1] == "resolution" else []
    ctx = {"command": "./shpb resolution" + "".join(" " + a for a in argv if a != "--report-only"),
           "kit_version": kit_version(),
           "engine": engine, "seeds": seeds, "wall": wall, "jobs": jobs, "runs": len(rows), "groups": groups,
           "verdicts": verdicts, "figures": figs, "cost": cost, "resolutions": list(resolutions),
           "specimens": list(specimens), "run_wall_sum": float(sum(r.get("run_wall_s") or 0.0 for r in rows))}
    atomic_text(doc, R.markdown(ctx))
    return ctx


# ---------------------------------------------------------------------------------------------------
# cost against size
# ---------------------------------------------------------------------------------------------------
def bench_resolutions(resolutions: Sequence[int], engine: str = "yade", options=None, keep: Optional[str] = None,
                      printer=None, write: bool = True) -> Dict:
    """Run the base case ('paper' reading, which needs only c_K) once per resolution on ``engine`` and
    measure: steps, time step, grains, bonds, the simulation's wall time (the engine loop with the
    criterion and the recording, as stored in the result: run/sim_wall_time_s), ms per step, the CPU
    time of the engine process (user + sys: what one core spends, also when other work shares the
    cores) and the result file's size.  Writes docs/figures/resolution_cost.json and .png (``write``)."""
    from postprocess.schema import read_result
    from .engines import DEFAULT_OPTIONS, run_case
    from .params import parse_params
    printer = printer or (lambda s: print(s, file=sys.stderr, flush=True))
    rows = []
    tmp = keep or tempfile.mkdtemp(prefix="shpb-bench-res-")
    for n in resolutions:
        p = parse_params({"specimen_resolution": n})
        out = os.path.join(tmp, f"base-n{n}-{engine}.h5")
        t = time.perf_counter()
        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        run_case(p, out, engine=engine, options=options or DEFAULT_OPTIONS)
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        whole = time.perf_counter() - t
        cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)   # the engine process(es), all ranks
        r = read_result(out)
        run = r["run"]
        row = {"resolution": n, "engine": engine, "grains": int(len(r["geometry/grain_radius"])),
               "bonds": int(len(r["geometry/bond_pairs"])), "steps": int(run["n_steps"]), "dt_s": float(run["dt"]),
               "sim_wall_time_s": float(run["sim_wall_time_s"]), "whole_run_s": whole,
               "ms_per_step": 1e3 * float(run["sim_wall_time_s"]) / int(run["n_steps"]),
               "whole_run_cpu_s": cpu, "max_rss_MB": ru1.ru_maxrss / 1024.0,
               "file_bytes": os.path.getsize(out), "snapshots": int(len(r["snapshots/time"])),
               "broken_fraction": float(len(r["failures/time"]) / max(1, len(r["geometry/bond_pairs"])))}
        if options is not None:
            row["options"] = {k: v for k, v in options.to_dict().items()}
        rows.append(row)
        printer(f"  N_side {n:>3}: {row['grains']:>6} grains {row['bonds']:>6} bonds {row['steps']:>7} steps "
                f"{row['ms_per_step']:8.3f} ms/step  simulation {row['sim_wall_time_s']:8.1f} s  whole run "
                f"{whole:8.1f} s (CPU {cpu:8.1f} s)  file {row['file_bytes'] / 1e6:7.1f} MB")
        if not keep:
            os.remove(out)
    res = {"rows": rows, "machine": os.uname().nodename, "cores": len(os.sched_getaffinity(0)),
           "load_average_1min": os.getloadavg()[0], "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    from .engines import kit_version
    res["kit_version"] = kit_version()
    if write:
        from postprocess.resolution import plot_cost
        from postprocess.figures import save
        from postprocess.schema import atomic_text
        old = json.load(open(COST_JSON)) if os.path.exists(COST_JSON) else {"rows": []}
        mine = {(r["engine"], r["resolution"]) for r in rows}
        res["rows"] = sorted([r for r in old.get("rows", []) if (r["engine"], r["resolution"]) not in mine] + rows,
                             key=lambda r: (r["engine"], r["resolution"]))
        os.makedirs(os.path.dirname(COST_JSON), exist_ok=True)
        atomic_text(COST_JSON, json.dumps(res, indent=1, sort_keys=True) + "\n")
        save(plot_cost(res["rows"]), COST_PNG)
        printer(f"wrote {COST_JSON} and {COST_PNG}")
    return res


# ---------------------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------------------
def cmd_resolution(args) -> int:
    res = parse_list(args.resolutions, "--resolutions", int, None)
    from .params import parse_params
    for n in res:
        parse_params({"specimen_resolution": n})   # one line naming the field if not allowed
    specs = parse_list(args.specimens, "--specimens", str, ("lattice", "packing"))
    from .reproduce import check_study_args
    check_study_args(args.out, args.doc, args.report_only, **{"--seeds": (args.seeds, 1000)})
    pres = parse_list(args.packing_resolutions, "--packing-resolutions", int, None) if args.packing_resolutions \
        else None
    for n in pres or ():
        parse_params({"specimen_resolution": n})
    ctx = study(args.out, resolutions=res, specimens=specs, seeds=args.seeds, jobs=args.jobs, doc=args.doc,
                quiet=args.quiet, packing_resolutions=pres, report_only=args.report_only)
    sys.stderr.write(f"[resolution] {ctx['runs']} runs, {ctx['wall']:.0f} s; wrote {args.doc or 'docs/resolution.md'}\n")
    return 0


def cmd_pack(args) -> int:
    from . import packing
    from .engines.packer import make
    from .params import parse_assignments
    p = parse_assignments((args.set or []) + ["specimen=packing"]) if not any(
        s.startswith("specimen=") for s in args.set or []) else parse_assignments(args.set)
    t = time.time()
    f = make(p)
    pk = packing.load(p)
    sys.stderr.write(f"{f}: {len(pk['radius'])} grains, {len(pk['bonds'])} bonds, solid fraction "
                     f"{pk['solid_fraction']:.3f} [-], {time.time() - t:.1f} s\n")
    return 0


def register(sub):
    s = sub.add_parser("resolution", help="the resolution study: grain count x reading x lattice/packing x seeds; "
                                          "regenerates docs/resolution.md",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("--out", default="results/resolution", metavar="DIR",
                   help="study folder (its sweep is resumed from it; default results/resolution)")
    s.add_argument("--resolutions", default=",".join(map(str, DEFAULT_RESOLUTIONS)), metavar="N,N,...",
                   help="N_side values (odd, 3..141; default 7,13,25; each calibrated first)")
    s.add_argument("--packing-resolutions", default=None, metavar="N,N,...",
                   help="resolutions of the random packing, if not those of --resolutions")
    s.add_argument("--specimens", default=",".join(DEFAULT_SPECIMENS), metavar="S,S",
                   help="lattice and/or packing (default both)")
    s.add_argument("--seeds", type=int, default=4, metavar="N", help="seeds per case (default 4)")
    s.add_argument("--jobs", "-j", type=int, default=None, metavar="N", help="runs at once (default: the cores)")
    s.add_argument("--doc", default=None, metavar="FILE.md", help="page to write (default docs/resolution.md)")
    s.add_argument("--quiet", action="store_true", help="no progress display")
    s.add_argument("--report-only", action="store_true",
                   help="run nothing: rewrite the page from the runs already in --out (and the stored cost rows)")
    s.set_defaults(func=cmd_resolution)
    k = sub.add_parser("pack", help="make (once) the random packing of --set specimen_resolution=N "
                                    "--set packing_seed=S with YADE, stored under shpbkit/packings/",
                       description="Make the random disk packing of the given parameters with YADE "
                                   "(yade_scripts/pack.py) and store it (shpbkit/packing.py); a run makes it "
                                   "on first use otherwise.")
    k.add_argument("--set", action="append", metavar="KEY=VALUE", help="specimen_resolution, packing_seed, ...")
    k.set_defaults(func=cmd_pack)
