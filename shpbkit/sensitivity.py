"""``./shpb sensitivity``: how the paper's findings depend on the readings the paper leaves open.

The paper fixes Table I's five parameters but not the grain friction, the ks/kn ratio, the bonds'
strength scatter, the b-d bonds' tensile limit (its derivation from the lattice geometry) or the
striker length (docs/model.md, "Sensitivity to the open choices").  This study varies those
readings by the elementary-effects design of Morris (1991), in the trajectory form of Campolongo,
Cariboni & Saltelli (2007):

* each factor i takes ``p`` = 4 levels x_i in {0, 1/3, 2/3, 1} of its range (FACTORS), Delta = p / (2 (p - 1))
  = 2/3; a trajectory starts at a base point whose level indices come from a scrambled Sobol
  sequence (scipy.stats.qmc.Sobol) and moves one factor at a time by +-Delta, in a random order,
  k + 1 points for k factors;
* every point is an *ensemble*: the Table I rows its findings need (ROWS) under reading 'paper',
  each with ``seeds`` seeds of the bond-strength scatter, and the findings are judged on it by
  postprocess.reproduction.verdicts, exactly as on the reproduction page;
* the elementary effect of factor i on an output Y in a trajectory is EE_i = (Y(x + e_i Delta) -
  Y(x)) / (+-Delta); mu*_i = mean |EE_i| (Campolongo et al. 2007, eq. 3), sigma_i = standard deviation of EE_i
  (Morris 1991), over the trajectories; 95 % confidence intervals by a bootstrap over trajectories
  (percentile, 1000 resamples).  Outputs Y: each finding's indicator (1 = the verdict is 'yes'),
  so mu*_i is the rate at which a step of factor i flips the verdict per unit range, and the continuous
  base-case numbers E_kr, eta and the broken fraction.

The runs go through the kit's sweep (shpbkit.sweep: resumable, ``--scheduler`` for Dask), one
table for the whole design.  The analysis and the page: postprocess/sensitivity_report.py.
"""
from __future__ import annotations

import json
import math
import os
import sys
from typing import Dict, List, Optional, Sequence

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

LEVELS = 4
# factor -> (levels [SI], why this range); levels are the p = 4 grid values, exactly what runs
FACTORS: Dict[str, Dict] = {
    "mu_grain": {"levels": (0.2, 0.4667, 0.7333, 1.0), "unit": "1",
                 "why": "inter-grain Coulomb friction tan(phi_mu); the paper names phi_mu but gives no value. "
                        "0.2-1.0 spans lubricated to rough rock-on-rock contacts (friction angles 11-45 deg)"},
    "ks_kn": {"levels": (0.25, 0.5, 1.0, 2.0), "unit": "1",
              "why": "shear/normal contact stiffness; the paper gives kn, ks (eqs 17-18) but no ratio. The four "
                     "calibrated values (shpbkit/calibration.json), log-spaced: lattice Poisson ratio 0.28 at 0.5 "
                     "to 0.08 at 1 and below at 2"},
    "strength_scatter": {"levels": (0.0, 0.05, 0.10, 0.15), "unit": "1",
                         "why": "relative scatter of the bond limits; the paper's bonds are equal (0), the kit "
                                "adds scatter to break mirror-symmetry ties; 15 % is a strongly heterogeneous "
                                "rock at the grain scale"},
    "bd_strength": {"levels": (0.6, 0.7333, 0.8667, 1.0), "unit": "1",
                    "why": "b-d limit / S_t; the paper states 0.828 = 2(sqrt 2 - 1) without its derivation. "
                           "0.6-1.0 covers cos 45 deg = 0.707, the paper's 0.828 and equal bonds (1); it also "
                           "moves S_t under the section rule"},
    "striker_length": {"levels": (0.10, 0.17, 0.23, 0.30), "unit": "m",
                       "why": "the paper does not give l0; 0.2 m is the kit's reading. 0.1-0.3 m (multiples of "
                              "the 0.01 m element, pulse 41-123 us) keeps the pulse inside the gauge windows"},
}
# the Table I rows the judged findings need (v0 [m/s], sigma_r [Pa]); the base case is the first
ROWS = (("base", 5.0, 10e6), ("v0=10", 10.0, 10e6), ("sigma_r=2MPa", 5.0, 2e6), ("sigma_r=5MPa", 5.0, 5e6))
ROWS_FULL = ROWS + (("v0=7", 7.0, 10e6), ("v0=2", 2.0, 10e6), ("sigma_r=20MPa", 5.0, 20e6))


def morris_design(r: int, k: int, p: int = LEVELS, seed: int = 17) -> List[List[List[int]]]:
    """r trajectories of k + 1 points each, as level indices 0..p-1 (p even): the base point from a
    scrambled Sobol sequence (scipy.stats.qmc), every later point one factor moved by Delta = p/2
    levels (up if it fits, else down), the factors in a random order per trajectory."""
    import numpy as np
    from scipy.stats import qmc
    if p % 2:
        raise ValueError("Morris levels p must be even (Delta = p / (2 (p - 1)))")
    jump = p // 2
    u = qmc.Sobol(d=k, scramble=True, seed=seed).random(max(2, 1 << max(1, math.ceil(math.log2(r)))))[:r]
    rng = np.random.default_rng(seed)
    out = []
    for t in range(r):
        x = [min(p - 1, int(v * p)) for v in u[t]]
        traj = [list(x)]
        for i in rng.permutation(k):
            x[i] = x[i] + jump if x[i] + jump <= p - 1 else x[i] - jump
            traj.append(list(x))
        out.append(traj)
    return out


def design_points(r: int, factors: Sequence[str] = tuple(FACTORS), seed: int = 17) -> List[Dict]:
    """[{'traj', 'step', 'levels', 'values'}] for the design (values in SI)."""
    pts = []
    for t, traj in enumerate(morris_design(r, len(factors), seed=seed)):
        for s, lv in enumerate(traj):
            pts.append({"traj": t, "step": s, "levels": lv,
                        "values": {f: FACTORS[f]["levels"][i] for f, i in zip(factors, lv)}})
    return pts


def point_name(values: Dict) -> str:
    return "_".join(f"{k}{values[k]:g}" for k in sorted(values))


def write_table(path: str, points: Sequence[Dict], rows=ROWS) -> str:
    """One yade-batch table for the whole design: every distinct point x every row (atomic)."""
    from postprocess.schema import atomic_text
    factors = list(points[0]["values"])
    lines = ["# Morris design of ./shpb sensitivity (written by shpbkit.sensitivity; reading 'paper')",
             "description v0 sigma_r " + " ".join(factors)]
    seen = set()
    for pt in points:
        key = point_name(pt["values"])
        if key in seen:
            continue
        seen.add(key)
        for name, v0, sr in rows:
            lines.append(f"{key}__{name} {v0!r} {sr!r} " + " ".join(repr(pt["values"][f]) for f in factors))
    atomic_text(path, "\n".join(lines) + "\n")
    return path


def study(out: str, trajectories: int = 10, seeds: int = 4, rows=ROWS_FULL, jobs: Optional[int] = None,
          engine: str = "yade", scheduler: Optional[str] = None, doc: Optional[str] = None, quiet: bool = False,
          report_only: bool = False, seed: int = 17, command: str = "./shpb sensitivity") -> Dict:
    """Run the design in ``out`` (resumable) and write the page (docs/sensitivity.md by default)."""
    from .params import parse_params
    from .reproduce import collect
    from .sweep import sweep
    import time
    out = os.path.abspath(out)
    os.makedirs(out, exist_ok=True)
    pts = design_points(trajectories, seed=seed)
    table = write_table(os.path.join(out, "design.table"), pts, rows)
    from postprocess.schema import atomic_text
    atomic_text(os.path.join(out, "design.json"),
                json.dumps({"trajectories": trajectories, "seeds": seeds, "rows": rows, "points": pts, "seed": seed}))
    runs_dir = os.path.join(out, "sweep")
    t0 = time.time()
    cpu_file = os.path.join(out, "cpu.json")
    if not report_only:
        import resource
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        sweep(table, runs_dir, jobs=jobs, engine=engine, base=parse_params({"reading": "paper"}), quiet=quiet,
              figures=False, seeds=seeds, scheduler=scheduler)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        atomic_text(cpu_file, json.dumps({"cpu_s": (after.ru_utime + after.ru_stime) -
                                          (before.ru_utime + before.ru_stime)}))
    wall = time.time() - t0
    # the design's runs: DIR/sweep, and any other sweep folder in DIR that ran part of the same design (e.g. a
    # design extended by more trajectories afterwards); a run is identified by its parameters, so none counts twice
    import glob
    dirs = [runs_dir] + sorted(d for d in glob.glob(os.path.join(out, "*")) if d != runs_dir and
                               os.path.isfile(os.path.join(d, "sweep.json")))
    rows_, seen = [], set()
    for d in dirs:
        for r in collect(d, jobs or len(os.sched_getaffinity(0)), trust=not report_only):
            k = json.dumps(r["params"], sort_keys=True)
            if k not in seen:
                seen.add(k)
                rows_.append(r)
    from postprocess import sensitivity_report as SR
    res = SR.analyse(rows_, pts, list(FACTORS), {f: FACTORS[f]["levels"] for f in FACTORS})
    wall_s, cpu = 0.0, 0.0
    for d in dirs:
        try:
            with open(os.path.join(d, "sweep.json")) as f:
                sw = json.load(f)
            wall_s += float(sw.get("wall_s") or 0.0)
            cpu += sum(float(r.get("run_wall_s") or 0) for r in sw.get("runs", []) if r.get("same_run_as") is None)
        except (OSError, ValueError, TypeError):
            pass
    wall_s = wall_s or wall
    doc = doc or os.path.join(ROOT, "docs", "sensitivity.md")
    figdir = os.path.join(os.path.dirname(doc), "figures", "sensitivity")
    cpu_s = None
    if os.path.exists(cpu_file):
        with open(cpu_file) as f:
            cpu_s = json.load(f).get("cpu_s")
    ctx = {"cpu_s": cpu_s, "command": command, "trajectories": trajectories, "seeds": seeds, "rows": rows, "factors": FACTORS,
           "points": pts, "runs": len(rows_), "wall": wall_s, "engine_cpu_s": cpu, "result": res}
    SR.write_page(ctx, doc, figdir)
    return ctx


def cmd_sensitivity(args) -> int:
    rows = ROWS if args.quick else ROWS_FULL
    traj = args.trajectories if args.trajectories else (5 if args.quick else 10)
    seeds = args.seeds if args.seeds else (2 if args.quick else 4)
    cmd = "./shpb sensitivity" + (" --quick" if args.quick else "") + \
        (f" --trajectories {args.trajectories}" if args.trajectories else "") + \
        (f" --seeds {args.seeds}" if args.seeds else "")
    ctx = study(args.out, traj, seeds, rows, args.jobs, scheduler=args.scheduler, doc=args.doc, quiet=args.quiet,
                report_only=args.report_only, command=cmd)
    sys.stderr.write(f"[sensitivity] {ctx['runs']} runs; wrote {args.doc or 'docs/sensitivity.md'}\n")
    return 0


def register(sub):
    import argparse
    s = sub.add_parser("sensitivity", help="Morris elementary-effects study of the findings against the readings "
                                           "the paper leaves open; writes docs/sensitivity.md",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("--out", default="results/sensitivity", metavar="DIR",
                   help="study folder (its sweep is resumed from DIR/sweep; default results/sensitivity)")
    s.add_argument("--quick", action="store_true",
                   help="the reduced design (the committed page ran it with --trajectories 8): 5 trajectories, 2 seeds, rows base, v0=10, "
                        "sigma_r=2, 5 MPa (default: 10 trajectories, 4 seeds, + v0=2, 7 and sigma_r=20 MPa)")
    s.add_argument("--trajectories", type=int, default=None, metavar="R", help="Morris trajectories")
    s.add_argument("--seeds", type=int, default=None, metavar="N", help="seeds per row and point")
    s.add_argument("--jobs", "-j", type=int, default=None, metavar="N", help="runs at once (default: the cores)")
    s.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT", help="a Dask scheduler (docs/cluster.md)")
    s.add_argument("--doc", default=None, metavar="FILE.md", help="page to write (default docs/sensitivity.md)")
    s.add_argument("--quiet", action="store_true", help="no progress display")
    s.add_argument("--report-only", action="store_true", help="run nothing: analyse the runs already in --out")
    s.set_defaults(func=cmd_sensitivity)
