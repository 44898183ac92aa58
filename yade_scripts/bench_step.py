"""Per-step cost on YADE: the bare engine, and the engine + the kit's per-step work (the failure
check on every intact bond, the signal tape, the snapshots every output_interval: what a run
records, through the run's own loop yade_adapter.run_scene),
through the fast path (yade_scripts/bond_view.py) and through the attribute path, in one process.
CPU time (time.process_time), best of ``--repeat``; the load average is printed beside.
Port-free: /usr/bin/python3 with YADE's python path (./shpb bench runs it).  Prints one JSON line.

    bench_step.py [--resolution N] [--steps N] [--repeat N] [--set name=value ...]
"""
import argparse
import json
import os
import sys
import time

_here = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [os.path.dirname(_here), _here]

import bond_view as BV  # noqa: E402
import yade_adapter as Y  # noqa: E402
from yade import O  # noqa: E402

from shpbkit import model as M  # noqa: E402
from shpbkit.params import parse_params  # noqa: E402
from shpbkit.recording import Recording  # noqa: E402


def load():
    return float(open("/proc/loadavg").read().split()[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=int, default=None, help="specimen_resolution (default: the base case's)")
    ap.add_argument("--steps", type=int, default=0, help="steps per timing (default: the whole run)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="other model parameters")
    a = ap.parse_args(argv)
    values = dict(kv.split("=", 1) for kv in a.set)
    if a.resolution:
        values["specimen_resolution"] = a.resolution
    t0 = time.process_time()
    m = M.build_model(parse_params(values))
    dt = M.time_step(m)
    t_build = time.process_time() - t0
    rec = Recording(m, dt)
    n = min(a.steps, rec.n_steps) if a.steps else rec.n_steps
    every = rec.every
    res = {"resolution": m.params.specimen_resolution, "steps": n, "of_steps": rec.n_steps, "dt_s": dt,
           "bodies": len(m.kind), "bonds": len(m.bond_index), "snapshot_every": every,
           "build_and_dt_cpu_s": t_build, "load_start": load()}

    def scene(reader):
        os.environ[BV.ENV] = reader
        t = time.process_time()
        sc = Y.Scene(m, dt)
        return sc, time.process_time() - t

    def kit_loop(sc):
        """The run's own loop (yade_adapter.run_scene) for n steps: step, criterion, signal tape,
        snapshots + energies every `every` steps, the signals made at the end."""
        r = Recording(m, dt)
        r.n_steps = n
        r.sig = {k: v[:n] for k, v in r.sig.items()}
        Y.run_scene(sc, r)
        return len(sc.failures)

    def parts_loop(sc):
        """The run's loop (run_scene's order) with a wall clock around each part: where the kit's
        per-step work goes, in µs per step (snapshot parts also per call)."""
        import signal_tape as ST
        r = Recording(m, dt)
        W = time.perf_counter
        tape = ST.make_tape(sc, n)
        t = dict.fromkeys(("step", "criterion", "signal_tape", "snapshot", "energies", "prev_velocities"), 0.0)
        calls = 0
        prev = sc.prev_velocities()
        for it in range(n):
            t0 = W(); O.step(); t1 = W(); sc.check_bonds(); t2 = W(); tape.record(it); t3 = W()
            t["step"] += t1 - t0; t["criterion"] += t2 - t1; t["signal_tape"] += t3 - t2
            k, rr = divmod(it, every)
            if rr == 0:
                calls += 1
                t0 = W(); sc.grain_snapshot(dt, prev); t1 = W(); sc.energies(prev); t2 = W()
                t["snapshot"] += t1 - t0; t["energies"] += t2 - t1
            if rr == every - 1:
                t0 = W(); prev = sc.prev_velocities(); t["prev_velocities"] += W() - t0
        out = {k: 1e6 * v / n for k, v in t.items()}
        out.update(snapshot_per_call=1e6 * t["snapshot"] / calls, energies_per_call=1e6 * t["energies"] / calls,
                   snapshots=calls)
        del r
        return out

    timings = {"bare": [], "view": [], "attributes": []}
    scene_cpu = {}
    failures = {}
    for _ in range(a.repeat):
        for label in ("bare", "view", "attributes"):
            sc, scene_cpu[label] = scene("view" if label == "bare" else label)
            t = time.process_time()
            if label == "bare":
                O.engines = [e for e in O.engines if e is not sc.runner]
                O.run(n, True)
            else:
                failures[label] = kit_loop(sc)
            timings[label].append(time.process_time() - t)
    best = {k: min(v) for k, v in timings.items()}
    res.update({
        "bare_ms_per_step": 1e3 * best["bare"] / n,
        "kit_fast_ms_per_step": 1e3 * best["view"] / n,
        "kit_attributes_ms_per_step": 1e3 * best["attributes"] / n,
        "fast_over_bare": best["view"] / best["bare"] - 1.0,
        "attributes_over_bare": best["attributes"] / best["bare"] - 1.0,
        "scene_cpu_s": scene_cpu, "failures": failures, "load_end": load()})
    res["parts_wall_us_per_step"] = parts_loop(scene("view")[0])
    if failures["view"] != failures["attributes"]:
        raise SystemExit(f"bench_step: the fast path broke {failures['view']} bonds, the attribute path "
                         f"{failures['attributes']}: they must agree")
    print("RESULT " + json.dumps(res), flush=True)


if __name__ == "__main__":
    main()
