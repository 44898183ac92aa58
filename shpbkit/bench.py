"""``./shpb bench``: the kit's benchmark (numbers for the notes, never timed assertions in tests).

Base case on YADE: wall time of the simulation alone (the engine's O.run, as recorded in the
result file) and of the whole ``./shpb run`` process; ms per step of YADE's bare loop and of
the engine plus the failure check on every intact bond (best of three each).  With --table1 also the full Table I sweep, with
--engines both engines side by side (when those parts of the kit are present).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

from .engines import PYTHON, ROOT, engine_env


def bench_base(repeat: int = 3) -> dict:
    from postprocess.schema import read_result
    walls, sims = [], []
    with tempfile.TemporaryDirectory(prefix="shpb-bench-") as tmp:
        out = os.path.join(tmp, "base.h5")
        for _ in range(repeat):
            t = time.perf_counter()
            subprocess.run([os.path.join(ROOT, "shpb"), "run", "--quiet", "--out", out], check=True,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            walls.append(time.perf_counter() - t)
            sims.append(read_result(out)["run"]["sim_wall_time_s"])
    p = subprocess.run([PYTHON, os.path.join(ROOT, "yade_scripts", "bench_step.py")], env=engine_env("yade"),
                       capture_output=True, text=True, check=True)
    steps = json.loads([l for l in p.stdout.splitlines() if l.startswith("RESULT ")][-1][7:])
    return {"whole_process_s": min(walls), "simulation_s": min(sims), "repeat": repeat, **steps}


def cmd_bench(args) -> int:
    if args.resolution:   # cost against size (shpbkit/resolution.py, docs/resolution.md)
        from .engines import parse_options
        from .resolution import bench_resolutions, parse_list
        res = bench_resolutions(parse_list(args.resolution, "--resolution"), engine=args.engine,
                                options=parse_options(args.engine_option or []) if args.engine_option else None)
        print(json.dumps(res, indent=1))
        return 0
    if isinstance(args.repeat, bool) or not 1 <= args.repeat <= 1000:
        from .errors import KitError
        raise KitError(f"--repeat {args.repeat!r} is not allowed: expected an integer from 1 to 1000")
    res = {"base_case_yade": bench_base(args.repeat)}
    if args.table1:
        from .sweep import bench_table1
        res["table1"] = bench_table1(args.jobs, seeds=args.seeds)
    if args.engines:
        from .crosscheck import bench_engines
        res["engines"] = bench_engines()
    b = res["base_case_yade"]
    print(f"base case on YADE ({b['steps']} steps of {b['dt_s'] * 1e6:.4f} us, {b['bodies']} bodies, "
          f"{b['bonds']} bonds; best of {b['repeat']}):", file=sys.stderr)
    print(f"  simulation alone       {b['simulation_s']:.3f} s   (target <= 1 s)", file=sys.stderr)
    print(f"  whole ./shpb run       {b['whole_process_s']:.3f} s   (target <= 3 s)", file=sys.stderr)
    print(f"  bare engine step       {b['bare_ms_per_step']:.4f} ms", file=sys.stderr)
    print(f"  + failure check        {b['with_failure_check_ms_per_step']:.4f} ms "
          f"({b['failure_check_over_bare']:.2f} x bare; target <= 2 x)", file=sys.stderr)
    print(json.dumps(res, indent=1))
    return 0


def register(sub):
    b = sub.add_parser("bench", help="benchmark: base case timings, optionally Table I and both engines",
                       description=__doc__, formatter_class=__import__("argparse").RawDescriptionHelpFormatter)
    b.add_argument("--repeat", type=int, default=3, help="repetitions of the base-case run (best is kept)")
    b.add_argument("--table1", action="store_true", help="also time the full Table I sweep")
    b.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="jobs for --table1")
    b.add_argument("--seeds", type=int, default=None, metavar="N",
                   help="with --table1: every row with N seeds (target: 8 seeds, 168 runs, in 5 minutes)")
    b.add_argument("--engines", action="store_true", help="also both engines side by side")
    b.add_argument("--resolution", metavar="N,N,...", default=None,
                   help="instead: time per step against the model size, the base case at these specimen_resolution "
                        "values (e.g. 7,13,25,49,71); writes docs/figures/resolution_cost.json and .png")
    b.add_argument("--engine", default="yade", help="with --resolution: the engine (default yade)")
    b.add_argument("--engine-option", action="append", metavar="KEY=VALUE", help="with --resolution: engine options")
    b.set_defaults(func=cmd_bench)
