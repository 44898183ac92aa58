"""Command line of the postprocessor: ``summary``, ``report`` and ``export``.

``register(subparsers)`` adds the three subcommands to a parser (the kit's ``./shpb`` does that);
``main(argv)`` runs them standalone (``python -m postprocess.cli ...``, entry point ``shpb-post``).
A user's mistake (bad file, bad option) prints one line on stderr and exits with status 2.
"""
from __future__ import annotations

import argparse
import json
import os
import sys


def _analysis_options(p: argparse.ArgumentParser, lab_options: bool = True) -> None:
    from .lab.common import THRESHOLD_HELP      # (here, not at the top: ./shpb run needs only dispatch)
    from .waves import DEFAULT_FRACTION
    g = p.add_argument_group("wave analysis")
    g.add_argument("--dispersion", default="auto", choices=["auto", "shift", "chain", "pochhammer"],
                   help="how gauge signals are carried to the faces: auto (chain dispersion for "
                        "simulations, Pochhammer-Chree for lab records when available), shift "
                        "(non-dispersive), chain, pochhammer (default auto)")
    g.add_argument("--pulse-start", type=float, metavar="SECONDS",
                   help="start of the incident window at its gauge (default: detected)")
    g.add_argument("--window", type=float, metavar="SECONDS",
                   help="window length (default 2*min(gauge-to-face distances)/c0; lab records: the "
                        "smallest limit the bars set, named in the notes, docs/lab-format.md)")
    g.add_argument("--threshold", type=float, default=DEFAULT_FRACTION, metavar="FRACTION",
                   help=THRESHOLD_HELP)   # one meaning in every subcommand (import-lab too)
    if not lab_options:      # (export writes the time series: the span and the smoothing change none of them)
        return
    lab = p.add_argument_group("lab records (override what import-lab stored; docs/lab-format.md §8)")
    lab.add_argument("--rate-span", nargs=2, type=float, metavar=("EPS0", "EPS1"),
                     help="average the strain rate over this span of true strain (default: 25-75 %% of the true "
                          "strain at the three-wave peak stress, a span brittle specimens reach too)")
    lab.add_argument("--rate-span-time", nargs=2, type=float, metavar=("T0", "T1"),
                     help="average the strain rate over this time span at the specimen faces [s] instead")
    lab.add_argument("--peak-smoothing", type=float, metavar="SECONDS",
                     help="also report the stress peaks after a centred moving average over this time [s]")


def load_analysis(path: str, args):
    """(result, analysis) of a file with the command's analysis options."""
    from .analysis import analyze
    from .schema import read_result
    result = read_result(path)
    lab = {k: getattr(args, k, None) for k in ("rate_span", "rate_span_time", "peak_smoothing")}
    if any(v is not None for v in lab.values()):
        from .lab.common import LabRecordError
        from .lab.record import analysis_overrides
        if result["attrs"].get("source") != "lab":
            given = ", ".join("--" + k.replace("_", "-") for k, v in lab.items() if v is not None)
            raise LabRecordError(f"{given}: for lab records (source 'lab'); {path} is a simulation "
                                 f"(source {result['attrs'].get('source')!r})")
        result["geometry"] = analysis_overrides(result["geometry"], **{k: tuple(v) if isinstance(v, list) else v
                                                                           for k, v in lab.items()})
    return result, analyze(result, dispersion=args.dispersion, start=args.pulse_start,
                           length=args.window, fraction=args.threshold)


def cmd_summary(args) -> int:
    from .summary import UNITS, summarize
    files = args.file
    sums = []
    for f in files:
        result, a = load_analysis(f, args)
        sums.append(summarize(result, a))
    if len(sums) == 1:
        doc = sums[0]
    else:   # an ensemble (e.g. ./shpb run --seeds N): mean, standard error, modes of every number
        from .ensemble import ensemble_summary
        doc = ensemble_summary([dict(s, file=f) for s, f in zip(sums, files)], UNITS)
    print(json.dumps(doc, indent=None if args.compact else 1, sort_keys=False))
    return 0


def cmd_report(args) -> int:
    path = args.target
    if os.path.isdir(path):
        from .sweep_report import report_dir
        page = report_dir(path, args.out or os.path.join(path, "report"))
        sys.stderr.write(f"wrote {page}\n")
        return 0
    from .report import report
    out = args.out or os.path.splitext(path)[0] + "_report"
    result, a = load_analysis(path, args)
    page = report(result, out, analysis=a, animation=not args.no_animation)
    sys.stderr.write(f"wrote {page}; open it in a browser (file://{os.path.abspath(page)})\n")
    return 0


def cmd_export(args) -> int:
    from . import export
    from .schema import staging
    from .figures import FigureError
    csv, vtk = args.csv, args.vtk
    both = not (csv or vtk)
    if both:
        csv = vtk = True
    result, a = load_analysis(args.file, args)
    written = []
    with staging(args.out) as tmp:        # all or nothing: a failure leaves --out as it was
        if csv:
            written += export.export_csv(result, tmp, analysis=a)
        if vtk:
            try:
                written += export.export_vtk(result, tmp)
            except FigureError as e:
                if not both:                # asked for VTK explicitly: an error
                    raise
                sys.stderr.write(f"note: no VTK files: {e}\n")
        written = [os.path.join(args.out, os.path.relpath(w, tmp)) for w in written]
    for w in written:
        print(w)
    return 0


def register(sub) -> None:
    s = sub.add_parser("summary", help="print the key numbers of a result file as one JSON object",
                       description="Print one JSON object with the run's key numbers (SI units; "
                                   "'units' names each key's unit; keys that need simulation data "
                                   "are null for lab records).")
    s.add_argument("file", metavar="FILE.h5", nargs="+",
                   help="result file (simulation or imported lab record); several files (e.g. the seeds of an "
                        "ensemble): their mean, standard error and modes of every number (K_mean, K_se, ...)")
    s.add_argument("--compact", action="store_true", help="one line instead of indented JSON")
    _analysis_options(s)
    s.set_defaults(func=cmd_summary)

    r = sub.add_parser("report", help="all figures and a one-page HTML report of a run (or a sweep folder)",
                       description="Write every figure (PNG), the fracture animation and report.html "
                                   "with the summary table into --out.  Given a sweep folder, make the "
                                   "sweep's report instead.")
    r.add_argument("target", metavar="FILE.h5|DIR", help="result file, or a sweep's output folder")
    r.add_argument("--out", metavar="DIR", help="output folder (default FILE_report/ beside the file, "
                                                "or DIR/report/ for a sweep)")
    r.add_argument("--no-animation", action="store_true", help="skip the fracture animation (faster)")
    _analysis_options(r)
    r.set_defaults(func=cmd_report)

    e = sub.add_parser("export", help="CSV of every time series; the grains as a VTK time series",
                       description="Export a result file: CSV files of every time series (raw and "
                                   "derived) and the grains as a VTK PolyData time series (.vtp files "
                                   "plus a .pvd collection for ParaView).  Both unless one is chosen.")
    e.add_argument("file", metavar="FILE.h5", help="result file")
    e.add_argument("--out", required=True, metavar="DIR", help="output folder")
    e.add_argument("--csv", action="store_true", help="write the CSV files")
    e.add_argument("--vtk", action="store_true", help="write the VTK time series")
    _analysis_options(e, lab_options=False)
    e.set_defaults(func=cmd_export)


def dispatch(ap, args, user_errors=()) -> int:
    """Run the chosen subcommand; a user's mistake (an error with ``user_error``, or one of
    ``user_errors``) prints one line and gives status 2, with no traceback."""
    if not getattr(args, "func", None):
        ap.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except OSError as e:
        # a folder that cannot be written (read-only, permission denied, a file where a folder is
        # needed), a full disk (ENOSPC: "No space left on device"): one line, no traceback
        if isinstance(e, tuple(user_errors)) or getattr(e, "user_error", False):
            sys.stderr.write(f"{ap.prog} {args.command}: error: {e}\n")
            return 2
        where = f"{e.filename}: " if getattr(e, "filename", None) else ""
        sys.stderr.write(f"{ap.prog} {args.command}: error: {where}{e.strerror or e}\n")
        return 2
    except MemoryError:
        sys.stderr.write(f"{ap.prog} {args.command}: error: out of memory\n")
        return 2
    except RecursionError:      # JSON or a path nested thousands deep: a user's input, not a bug
        sys.stderr.write(f"{ap.prog} {args.command}: error: an input is nested too deeply (JSON, a path), not "
                         f"allowed: expected at most a few hundred levels\n")
        return 2
    except Exception as e:
        if not (isinstance(e, tuple(user_errors)) or getattr(e, "user_error", False)):
            raise
        sys.stderr.write(f"{ap.prog} {args.command}: error: {e}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        return 130


def main(argv=None) -> int:
    from . import lab
    ap = argparse.ArgumentParser(prog="shpb-post", description="Postprocessor of the SHPB DEM kit's "
                                 "result files (simulations and lab records).")
    sub = ap.add_subparsers(dest="command", metavar="SUBCOMMAND")
    register(sub)
    lab.register(sub)
    return dispatch(ap, ap.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
