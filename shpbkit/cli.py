"""``./shpb``: the kit's command line.  ``./shpb SUBCOMMAND --help`` documents each one.

Subcommands are registered by the modules listed in ``MODULES``: each has
``register(subparsers)`` which adds its parsers with ``set_defaults(func=...)``; ``func(args)``
returns the exit status.  A user's mistake (bad parameter, bad file) prints one line on stderr
and exits with status 2; nothing is written.  SIGTERM ends the command like Ctrl-C: an engine
process it started is stopped first (its partial result removed), exit status 143.
"""
from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import time

from .errors import KitError
from . import params as P

MODULES = ["shpbkit.cli", "postprocess.cli", "postprocess.lab", "shpbkit.calibrate", "shpbkit.sweep", "shpbkit.crosscheck",
           "shpbkit.bench", "shpbkit.reproduce", "shpbkit.resolution", "shpbkit.sensitivity"]
# subcommands registered by this module: ``./shpb run ...`` builds only this module's parsers (the
# others' imports are ~0.06 s of a run's start-up, docs/benchmarks.md); ``./shpb --help`` and every
# other subcommand build them all
OWN_COMMANDS = ("run", "params")


def _progress_printer(quiet: bool):
    from .engines import messages as MSG
    state = {"last": 0.0}

    def on_line(line: str):
        if line.startswith(MSG.PROGRESS + " "):
            if quiet:
                return
            now = time.time()
            if now - state["last"] > 0.25 or "100.0%" in line:
                state["last"] = now
                sys.stderr.write("\r  " + line[9:] + "   ")
                sys.stderr.flush()
        elif line.startswith((MSG.WARNING, "NOTE")):
            sys.stderr.write("\n" + line + "\n")
    return on_line


def cmd_run(args) -> int:
    from .engines import changed, parse_options, run_case
    p = P.parse_assignments(args.set or [])
    options = parse_options(args.engine_option or [])
    from postprocess.schema import check_target
    out = os.path.abspath(args.out)
    if os.path.isdir(out):
        raise KitError(f"--out {args.out!r} is a folder; give a file name such as {args.out}/run.h5")
    P.refuse_seed_with_seeds(args.set, args.seeds)
    # every file the run writes, before it starts: never over a device node, a FIFO or a folder
    stems = [os.path.splitext(out)[0]] if args.seeds is None else \
        [f"{os.path.splitext(out)[0]}.seed{k}" for k in range(1, min(args.seeds, 10000) + 1)]
    check_target(args.out if args.seeds is None else os.path.splitext(out)[0] + ".ensemble.json", "--out")
    for stem in stems:
        for f in ((stem + ".h5",) if args.seeds is not None else ()) + (stem + ".log",):
            check_target(f, "--out")
    from .model import check_work
    from .engines.launch import start_early, stop_group
    # the engine process starts now and imports the engine while the model is checked here; it is
    # stopped if a check refuses the run (run_case checks engine, options, parameters and dt
    # before it writes anything or hands over the job)
    early = start_early(p, out, engine=args.engine, options=options) if args.seeds is None else None
    try:
        note = check_work(p)          # a run the postprocessor could not read back is refused here
        if note:
            sys.stderr.write(note + "\n")
        t0 = time.time()
        desc = ", ".join(f"{k}={v}" for k, v in changed(p).items()) or "base case"
        if args.seeds is None:
            run_case(p, out, engine=args.engine, options=options, on_line=_progress_printer(args.quiet),
                     on_start=lambda: sys.stderr.write(f"running {args.engine}: {desc}\n"), started=early)
            sys.stderr.write(f"\nwrote {out} ({time.time() - t0:.1f} s); see it with ./shpb summary {args.out}\n")
            return 0
    except BaseException:
        if early is not None:
            stop_group(early)         # (a no-op once run_case has used or stopped it)
        raise
    return run_ensemble(p, out, args, options, desc, t0)


def run_ensemble(p, out, args, options, desc, t0) -> int:
    """``--seeds N``: the case with seeds 1..N of the bond-strength scatter, one file each
    (OUT.seedK.h5), and their ensemble summary OUT.ensemble.json (mean, standard error, modes)."""
    import json
    from .engines import run_case
    from postprocess.ensemble import ensemble_summary, text
    from postprocess.schema import atomic_text, read_result
    from postprocess.summary import UNITS, summarize
    n = args.seeds
    if isinstance(n, bool) or not 1 <= n <= 10000:
        raise KitError(f"--seeds {n!r} is not allowed: expected an integer from 1 to 10000")
    stem = os.path.splitext(out)[0]
    sums = []
    for seed in range(1, n + 1):
        ps = p.replace(seed=seed)
        f = f"{stem}.seed{seed}.h5"
        run_case(ps, f, engine=args.engine, options=options, on_line=_progress_printer(args.quiet),
                 on_start=lambda: sys.stderr.write(f"running {args.engine}: {desc}, seed {seed} of {n}\n"))
        sums.append(dict(summarize(read_result(f)), file=f))   # fracture-pattern numbers included
        sys.stderr.write("\n")
    doc = ensemble_summary(sums, UNITS)
    path = atomic_text(stem + ".ensemble.json", json.dumps(doc, indent=1) + "\n")
    sys.stderr.write(f"{n} seeds in {time.time() - t0:.1f} s: E_kr {text(doc, 'E_kr', unit=' J')}, "
                     f"eta {text(doc, 'eta', 100, ' %')}, sigma_max {text(doc, 'sigma_max', 1e-6, ' MPa')}, broken "
                     f"bonds {text(doc, 'broken_fraction', 100, ' %')}; regimes "
                     + ", ".join(f"{k} {100 * v:.0f} %" for k, v in doc["regime_shares"].items())
                     + f"\nwrote {stem}.seed1..{n}.h5 and {path}\n")
    return 0


def cmd_params(args) -> int:
    print(P.describe())
    return 0


def register(sub):
    r = sub.add_parser("run", help="run one case on an engine and write one HDF5 result file",
                       description="Run one case (the paper's base case unless --set says otherwise). "
                                   "Parameters (./shpb params lists them):\n" + P.describe(),
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    from .engines import REGISTRY, EngineOptions
    r.add_argument("--engine", default="yade", choices=list(REGISTRY), help="DEM engine (default yade): "
                   + "; ".join(f"{n}: {e.description}" for n, e in REGISTRY.items()))
    r.add_argument("--engine-option", action="append", metavar="KEY=VALUE",
                   help="an engine option (stored in the result; repeatable):\n" + EngineOptions.describe())
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="change a parameter (SI units); repeatable")
    r.add_argument("--out", required=True, metavar="FILE.h5", help="result file to write (atomically)")
    r.add_argument("--quiet", action="store_true", help="no progress display")
    r.add_argument("--seeds", type=int, default=None, metavar="N",
                   help="an ensemble: run the case with seeds 1..N of the bond-strength scatter (FILE.seedK.h5) "
                        "and write their mean and standard error of every number to FILE.ensemble.json")
    r.set_defaults(func=cmd_run)
    q = sub.add_parser("params", help="list every model parameter with its default and unit",
                       description="List every model parameter: key, default, unit, meaning.")
    q.set_defaults(func=cmd_params)


def build_parser(argv=None):
    """The command line's parser.  Given ``argv`` whose first word is one of :data:`OWN_COMMANDS`,
    only this module's subcommands are registered (the parse of such a command line is the same)."""
    ap = argparse.ArgumentParser(prog="shpb", description="SHPB DEM study kit: run, sweep, cross-check and "
                                 "postprocess modified split Hopkinson bar simulations (YADE, LIGGGHTS) and lab records.")
    sub = ap.add_subparsers(dest="command", metavar="SUBCOMMAND")
    own = bool(argv) and argv[0] in OWN_COMMANDS
    for name in (["shpbkit.cli"] if own else MODULES):
        importlib.import_module(name).register(sub)
    return ap, sub


def _on_sigterm(signum, frame):
    raise SystemExit(128 + signum)   # unwinds like Ctrl-C: run_case stops its engine process group


def main(argv=None) -> int:
    from postprocess.cli import dispatch
    if threading_main():
        signal.signal(signal.SIGTERM, _on_sigterm)
    argv = sys.argv[1:] if argv is None else list(argv)
    ap, _ = build_parser(argv)
    return dispatch(ap, ap.parse_args(argv), user_errors=(KitError,))


def threading_main() -> bool:
    import threading
    return threading.current_thread() is threading.main_thread()


if __name__ == "__main__":
    sys.exit(main())
