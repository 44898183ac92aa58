"""The command line: ./shpb import-lab."""
from __future__ import annotations

import argparse
import shlex
import sys
from typing import Dict, List, Optional, Sequence, Tuple

from .common import DEFAULT_THRESHOLD, THRESHOLD_HELP, LabRecordError
from .metadata import FIELDS, read_meta
from .record import ImportOptions, import_record
from .signals import Source
from .tables import is_hoppybar_raw


# ================================================================================================
# command line
# ================================================================================================
_EPILOG = """\
examples (run from the kit's folder; a test runs each as printed):
  # a scope export: volts, a rounded time column, strain per volt, bar data in a file
  ./shpb import-lab examples/lab/scope_volts.csv --incident-col CH1 --transmitted-col CH2 \\
      --sample-interval 4e-7 --meta examples/lab/scope_meta.txt --out scope.h5

  # an Excel workbook, one sheet per shot, time in microseconds
  ./shpb import-lab examples/lab/scope_record.xlsx --sheet "shot 2" --time-units us \\
      --meta examples/lab/scope_meta.txt --out shot2.h5

  # one table (time, two incident gauges, transmitted; bridge voltages), bar data as options
  ./shpb import-lab examples/lab/example_gauges.csv --time-units us --bar-E 200e9 \\
      --bar-density 7850 --bar-diameter 0.02 --incident-gauge-to-face 0.5 \\
      --transmitted-gauge-to-face 0.5 --specimen-length 0.01 --specimen-diameter 0.01 \\
      --bridge quarter --gauge-factor 2 --excitation 5 --gain 100 --out ex.h5

  # one oscilloscope file per gauge, two gauges per bar, bar data from the test's input file
  D=../shared/data/lab/hoppybar-pmma13
  ./shpb import-lab --incident-file $D/180303_171828_Ch1.csv --incident-file $D/180303_171828_Ch2.csv \\
      --transmitted-file $D/180303_171828_Ch3.csv --transmitted-file $D/180303_171828_Ch4.csv \\
      --meta $D/PMMA_13_Input.dat --bridge half --out pmma13.h5

A HopPyBar .raw is one TABLE with its own metadata (columns 1-2): ./shpb import-lab X.raw --bridge half
(its "Bar Density(kg/m^3)" row holds g/cm^3: the import says to give --bar-density).  Gauge distances
left out are found from the pulse timing (and said so).

All values on the command line are SI (m, Pa, kg/m^3, m/s, V, s).  Options that take one value
for both bars also take two: incident then transmitted.  See docs/lab-format.md."""


def _two(values, name) -> Dict[str, object]:
    if values is None:
        return {}
    if len(values) > 2:
        raise LabRecordError(f"--{name} takes one value (both bars) or two (incident, transmitted), got {len(values)}")
    v = list(values) * (2 if len(values) == 1 else 1)
    return {"incident": v[0], "transmitted": v[1]}


def _cols(text: Optional[Sequence[str]]) -> Tuple[str, ...]:
    out: List[str] = []
    for item in text or ():
        out += [c for c in (s.strip() for s in item.split(",")) if c]
    return tuple(out)


def register(sub) -> None:
    p = sub.add_parser(
        "import-lab", help="turn a lab record (gauge signals + bar data) into a result file",
        description="Import a split Hopkinson bar lab record: gauge signals (CSV/TXT, one table or one file "
                    "per channel; strain or bridge voltage) and the bar and specimen data (options and/or "
                    "--meta FILE) into the kit's HDF5 schema (source 'lab'), so summary, report and export "
                    "work on it.  Nothing is written unless the whole record checks out.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("table", nargs="?", metavar="TABLE", help="one table with time, incident and transmitted columns")
    p.add_argument("--out", required=True, metavar="FILE.h5", help="result file to write (atomically)")
    g = p.add_argument_group("record layout")
    g.add_argument("--incident-file", action="append", metavar="FILE",
                   help="one channel of the incident bar (time + signal); repeat for several gauges (averaged)")
    g.add_argument("--transmitted-file", action="append", metavar="FILE",
                   help="one channel of the transmitted bar; repeat for several gauges (averaged)")
    g.add_argument("--time-col", metavar="COL", help="time column: header name or number from 1 (default: found)")
    g.add_argument("--incident-col", action="append", metavar="COL[,COL]",
                   help="incident gauge column(s) of TABLE; several are averaged (default: found)")
    g.add_argument("--transmitted-col", action="append", metavar="COL[,COL]",
                   help="transmitted gauge column(s) of TABLE; several are averaged (default: found)")
    g.add_argument("--signal-col", metavar="COL", help="signal column of each per-channel file (default: found)")
    g.add_argument("--delimiter", metavar="D", help="column delimiter: a character or tab, comma, semicolon, bar, "
                                                    "space (default: detected)")
    g.add_argument("--time-units", default="s", metavar="U", help="units of the time column: s, ms, us, ns "
                                                                  "(default s)")
    g.add_argument("--sample-interval", type=float, metavar="DT",
                   help="rebuild the time base as t0 + i*DT [s] (a rounded time column, or none: --time-col none)")
    g.add_argument("--sheet", metavar="NAME|N", help="worksheet of an .xlsx workbook: name or number from 1 "
                                                     "(default the first)")
    g.add_argument("--encoding", metavar="CODEC", help="text encoding of the files, e.g. gbk, cp1252, utf-8 "
                                                       "(default: detected)")
    c = p.add_argument_group("signal to strain (one value for both bars, or two: incident transmitted)")
    c.add_argument("--signal-units", nargs="+", metavar="U", help="strain, microstrain, V or mV (default: V when "
                                                                  "a gauge factor is known, else strain)")
    c.add_argument("--gauge-factor", nargs="+", type=float, metavar="GF", help="gauge factor")
    c.add_argument("--bridge", nargs="+", metavar="TYPE", help="quarter, half or full bridge")
    c.add_argument("--active-arms", nargs="+", type=float, metavar="N",
                   help="active arms of the bridge (default 1, 2, 4 for quarter, half, full)")
    c.add_argument("--excitation", nargs="+", type=float, metavar="VOLTS", help="bridge excitation voltage [V]")
    c.add_argument("--gain", nargs="+", type=float, metavar="G", help="amplifier gain (default 1)")
    c.add_argument("--strain-per-volt", nargs="+", type=float, metavar="K",
                   help="calibration factor, strain per volt at the recorder (instead of the bridge equation)")
    c.add_argument("--invert", action="store_true", help="multiply the signals by -1 first (not needed: each bar's "
                                                         "sign is found from its pulse, compressive in a compression "
                                                         "test, and a flip is stated; refused if it leaves the "
                                                         "incident pulse tensile)")
    b = p.add_argument_group("bars and specimen (SI; the command line overrides --meta)")
    b.add_argument("--meta", metavar="FILE", help="metadata file: key<TAB>value[<TAB>unit] lines, e.g. a "
                                                  "HopPyBar *_Input.dat (see docs/lab-format.md)")
    si = {"pressure": "Pa", "density": "kg/m^3", "speed": "m/s", "length": "m", "area": "m^2", "-": "-"}
    for name, (dim, doc) in FIELDS.items():
        b.add_argument("--" + name.replace("_", "-"), type=float, dest=name, metavar="X", help=f"{doc} [{si[dim]}]")
    q = p.add_argument_group("baseline and pulses")
    q.add_argument("--baseline-window", nargs=2, type=float, metavar=("T0", "T1"),
                   help="baseline = mean over T0..T1 [s] (default: the record's start to just before the "
                        "incident pulse)")
    q.add_argument("--no-baseline", action="store_true", help="keep the signals' offsets")
    q.add_argument("--threshold", type=float, default=DEFAULT_THRESHOLD, metavar="FRACTION", help=THRESHOLD_HELP)
    for k in ("incident", "reflected", "transmitted"):
        q.add_argument(f"--{k}-start", type=float, metavar="SECONDS",
                       help=f"start of the {k} pulse at its gauge (default: detected)" + (
                           "; the analysis moves the pulse so that this start lands on its geometric place"
                           if k != "incident" else ""))
    s = p.add_argument_group("what the summary reports for this record")
    s.add_argument("--peak-smoothing", type=float, metavar="SECONDS",
                   help="also report the stress peaks of the signals smoothed by a centred moving average over "
                        "this time (default: raw peaks only)")
    s.add_argument("--rate-span", nargs=2, type=float, metavar=("EPS0", "EPS1"),
                   help="average the strain rate over this span of true strain (default 0.01 0.03)")
    s.add_argument("--rate-span-time", nargs=2, type=float, metavar=("T0", "T1"),
                   help="average the strain rate over this time span at the specimen faces [s] instead")
    p.set_defaults(func=cmd_import_lab)


def cmd_import_lab(args) -> int:
    from ..schema import check_distinct, check_target     # issue 20: one file for two roles, special files
    check_distinct([("--incident-file", f) for f in args.incident_file or ()] + [("--transmitted-file", f) for f in
                   args.transmitted_file or ()] + [("TABLE", args.table), ("--meta", args.meta), ("--out", args.out)],
                   error=LabRecordError)
    check_target(args.out, "--out")
    src = Source(table=args.table, incident_files=tuple(args.incident_file or ()),
                 transmitted_files=tuple(args.transmitted_file or ()), time_col=args.time_col,
                 incident_cols=_cols(args.incident_col), transmitted_cols=_cols(args.transmitted_col),
                 signal_col=args.signal_col, delimiter=args.delimiter, time_units=args.time_units,
                 sample_interval=args.sample_interval, sheet=args.sheet, encoding=args.encoding)
    values: Dict[str, object] = {k: getattr(args, k) for k in FIELDS}
    for name in ("signal_units", "gauge_factor", "bridge", "active_arms", "excitation", "gain", "strain_per_volt"):
        for bar, v in _two(getattr(args, name), name.replace("_", "-")).items():
            values[f"{bar}:{name}"] = v
    meta = read_meta(args.meta) if args.meta else None
    raw_meta = None
    if meta is None and args.table and is_hoppybar_raw(args.table):
        meta = read_meta(args.table)       # a HopPyBar .raw holds the test's metadata in columns 1-2
        raw_meta = f"NOTE: {args.table}: a HopPyBar .raw: its columns 1-2 are read as the metadata (--meta)"
    opts = ImportOptions(baseline_window=tuple(args.baseline_window) if args.baseline_window else None,
                         no_baseline=args.no_baseline, invert=args.invert, threshold=args.threshold,
                         incident_start=args.incident_start, reflected_start=args.reflected_start,
                         transmitted_start=args.transmitted_start, peak_smoothing=args.peak_smoothing,
                         rate_span=tuple(args.rate_span) if args.rate_span else None,
                         rate_span_time=tuple(args.rate_span_time) if args.rate_span_time else None)
    command = shlex.join(["shpb", "import-lab"] + sys.argv[2:]) if len(sys.argv) > 1 and \
        sys.argv[1] == "import-lab" else "shpb import-lab"
    rec = import_record(src, values, opts, meta=meta, command=command)
    if raw_meta:
        rec.notes.insert(0, raw_meta)
    out = rec.write(args.out)
    for n in rec.notes:
        sys.stderr.write(n + "\n")
    g = rec.geometry
    starts = ", ".join(f"{k} {g[k + '_start'] * 1e6:.2f} us" for k in ("incident", "reflected", "transmitted")
                       if k + "_start" in g)
    win = f"; window {g['window_length'] * 1e6:.2f} us" if "window_length" in g else ""
    what = "analysis windows start at the gauges" if win else "pulse fronts at the gauges (no analysis windows)"
    sys.stderr.write(f"wrote {out} ({rec.datasets['time'].size} samples; {what}: "
                     f"{starts}{win}); see it with ./shpb summary {args.out}\n")
    return 0
