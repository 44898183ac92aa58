"""``./shpb bench``: the kit's benchmark (numbers for the notes, never timed assertions in tests).

Base case on YADE: wall time of the simulation alone (the engine's O.run, as recorded in the
result file) and of the whole ``./shpb run`` process (and its CPU time); CPU ms per step of YADE's
bare loop and of the engine plus the kit's per-step work (failure check on every intact bond,
signals, snapshots and energies) through the fast path (yade_scripts/bond_view.py) and through the
attribute path, in one process (best of three each; the load average is reported beside).  With
--floor N also the same per-step numbers at specimen_resolution N (--floor-steps steps, default
1000), with --table1 also the full Table I sweep, with --engines both engines side by side (when
those parts of the kit are present).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

from .engines import PYTHON, ROOT, engine_env


def load_average() -> float:
    return os.getloadavg()[0]


def bench_steps(resolution=None, steps=0, repeat=3) -> dict:
    """yade_scripts/bench_step.py: CPU per step, bare engine against the kit's loop (fast and
    attribute paths), in one engine process."""
    argv = [PYTHON, os.path.join(ROOT, "yade_scripts", "bench_step.py"), "--repeat", str(repeat)]
    if resolution:
        argv += ["--resolution", str(resolution)]
    if steps:
        argv += ["--steps", str(steps)]
    p = subprocess.run(argv, env=engine_env("yade"), capture_output=True, text=True)
    lines = [l for l in p.stdout.splitlines() if l.startswith("RESULT ")]
    if p.returncode or not lines:
        raise SystemExit(f"shpb bench: {' '.join(argv[1:])} failed (exit code {p.returncode}): "
                         f"{(p.stderr or p.stdout).strip().splitlines()[-1:]}")
    return json.loads(lines[-1][7:])


def bench_base(repeat: int = 3) -> dict:
    from postprocess.schema import read_result
    walls, cpus, sims = [], [], []
    with tempfile.TemporaryDirectory(prefix="shpb-bench-") as tmp:
        out = os.path.join(tmp, "base.h5")
        load0 = load_average()
        for _ in range(repeat):
            c0 = os.times()
            t = time.perf_counter()
            subprocess.run([os.path.join(ROOT, "shpb"), "run", "--quiet", "--out", out], check=True,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            walls.append(time.perf_counter() - t)
            c1 = os.times()
            cpus.append((c1.children_user - c0.children_user) + (c1.children_system - c0.children_system))
            sims.append(read_result(out)["run"]["sim_wall_time_s"])
    steps = bench_steps(repeat=repeat)
    return {"whole_process_s": min(walls), "whole_process_cpu_s": min(cpus), "simulation_s": min(sims),
            "repeat": repeat, "load_whole_process": load0, **steps}


def _print_steps(b, file):
    print(f"  bare engine step       {b['bare_ms_per_step']:.4f} ms CPU", file=file)
    print(f"  + kit, fast path       {b['kit_fast_ms_per_step']:.4f} ms CPU "
          f"(+{100 * b['fast_over_bare']:.0f} % over bare; target <= 15 %)", file=file)
    print(f"  + kit, attribute path  {b['kit_attributes_ms_per_step']:.4f} ms CPU "
          f"(+{100 * b['attributes_over_bare']:.0f} %)", file=file)
    parts = b.get("parts_wall_us_per_step")
    if parts:
        print("  the kit's parts [us per step, wall]: " + ", ".join(
            f"{k} {parts[k]:.1f}" for k in ("criterion", "signal_tape", "snapshot", "energies", "prev_velocities"))
            + f" (snapshot {parts['snapshot_per_call']:.0f} us and energies {parts['energies_per_call']:.0f} us "
              f"per call, {parts['snapshots']} calls)", file=file)
    print(f"  load average           {b['load_start']:.1f} .. {b['load_end']:.1f}", file=file)


def bench_stability(sizes=(100, 1000, 10_000, 100_000)) -> list:
    """Wall times [s] of the model build, the stiffness assembly and the eigenvalue step of the
    critical time step (shpbkit.stability) per bar_elements."""
    import math
    from .model import build_model
    from .params import DEFAULTS
    from .stability import assemble, max_eigenvalue
    out = []
    for N in sizes:
        t0 = time.perf_counter()
        m = build_model(DEFAULTS.replace(bar_elements=N))
        t1 = time.perf_counter()
        K, M = assemble(m)
        t2 = time.perf_counter()
        w2, info = max_eigenvalue(K, M)
        t3 = time.perf_counter()
        out.append(dict(bar_elements=N, dof=len(M), nnz=K.nnz, build_s=t1 - t0, assemble_s=t2 - t1,
                        eigen_s=t3 - t2, method=info["method"], critical_dt_s=2.0 / math.sqrt(w2)))
    return out


def _print_stability(rows) -> None:
    print(f"{'bar_elements':>12} {'DOFs':>8} {'nnz(K)':>9} {'build [s]':>10} {'assemble [s]':>13} "
          f"{'eigen [s]':>10} {'method':>10} {'critical dt [s]':>16}")
    for r in rows:
        print(f"{r['bar_elements']:>12d} {r['dof']:>8d} {r['nnz']:>9d} {r['build_s']:>10.3f} "
              f"{r['assemble_s']:>13.3f} {r['eigen_s']:>10.3f} {r['method']:>10} {r['critical_dt_s']:>16.9e}")


def cmd_bench(args) -> int:
    if args.stability:
        _print_stability(bench_stability())
        return 0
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
    if args.floor:
        b = bench_steps(args.floor, args.floor_steps, args.repeat)
        print(f"YADE at specimen_resolution {b['resolution']} ({b['bodies']} bodies, {b['bonds']} bonds; "
              f"{b['steps']} of {b['of_steps']} steps; best of {args.repeat}):", file=sys.stderr)
        _print_steps(b, sys.stderr)
        print(json.dumps({"floor_yade": b}, indent=1))
        return 0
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
    print(f"  whole ./shpb run       {b['whole_process_s']:.3f} s wall, {b['whole_process_cpu_s']:.3f} s CPU "
          f"(target <= 2.5 s at low load; load {b['load_whole_process']:.1f})", file=sys.stderr)
    _print_steps(b, sys.stderr)
    print(json.dumps(res, indent=1))
    return 0


def register(sub):
    b = sub.add_parser("bench", help="benchmark: base case timings, optionally Table I and both engines",
                       description=__doc__, formatter_class=__import__("argparse").RawDescriptionHelpFormatter)
    b.add_argument("--repeat", type=int, default=3, help="repetitions of the base-case run (best is kept)")
    b.add_argument("--table1", action="store_true", help="also time the full Table I sweep")
    b.add_argument("--stability", action="store_true",
                   help="only the critical time step's cost (model build, assembly, eigenvalue) for 10^2..10^5 "
                        "bar elements")
    b.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="jobs for --table1")
    b.add_argument("--seeds", type=int, default=None, metavar="N",
                   help="with --table1: every row with N seeds (target: 8 seeds, 168 runs, in 3 minutes)")
    b.add_argument("--engines", action="store_true", help="also both engines side by side")
    b.add_argument("--floor", type=int, metavar="N", default=None,
                   help="instead: YADE's per-step cost, bare against the kit's loop (fast and attribute paths), at "
                        "specimen_resolution N (e.g. 71: 10^4 grains)")
    b.add_argument("--floor-steps", type=int, default=1000, metavar="N", help="with --floor: steps per timing")
    b.add_argument("--resolution", metavar="N,N,...", default=None,
                   help="instead: time per step against the model size, the base case at these specimen_resolution "
                        "values (e.g. 7,13,25,49,71); writes docs/figures/resolution_cost.json and .png")
    b.add_argument("--engine", default="yade", help="with --resolution: the engine (default yade)")
    b.add_argument("--engine-option", action="append", metavar="KEY=VALUE", help="with --resolution: engine options")
    b.set_defaults(func=cmd_bench)
