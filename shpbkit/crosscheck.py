"""``./shpb crosscheck``: the same cases on YADE and on LIGGGHTS, compared.

Both engines now solve the kit's model: LIGGGHTS through the kit's C++ add-on (YADE's CohFrict
bonds with shear springs, the frictional grain-grain and flat-face contacts, the kit's criterion).
By default the command compares

  * pairwise cases (one run per engine): the bar alone and the bars together ("bar", "bars"), the
    elastic specimen with every model default ("elastic": sigma_r = 1e9, nothing breaks) and the
    central-spring variants ("xc_elastic", "xc_fracture": no bond shear, no friction) as exact checks;
    the report gives the normalised RMS difference of the gauge signals over the pulse windows
    (normalised by the peak YADE magnitude there), the same for P1 and P2 over the analysis interval,
    the relative differences of E_kr, eta, sigma_max, P1_max, P2_max and of the failure count, overlay
    plots (PNG) and per-case JSON;
  * ensembles (fracture is chaotic: round-off separates the two engines' runs, so they are compared by
    their statistics): the base case, sigma_r = 2 MPa and v0 = 10 m/s, each with ``--seeds`` strength
    seeds (default 8) on both engines; per engine the mean and standard error of E_kr, eta and the
    broken fraction of bonds, and whether the means agree within 2 combined standard errors
    (sqrt(SE_yade^2 + SE_liggghts^2)).

Cases (parameters in shpbkit.cases.CASES and :data:`ENSEMBLES`) and the equations both engines solve:
docs/crosscheck.md.  A markdown report ``crosscheck.md`` and ``crosscheck.json`` go to --out.
:func:`bench_engines` times both engines on the base case (for ``./shpb bench``).
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from typing import Dict, Iterable, List, Optional

import numpy as np

from . import cases as C
from .engines import DEFAULT_OPTIONS, get_engine, run_case
from .engines.base import BOND_SHEAR

REFERENCE, OTHER = "yade", "liggghts"   # registry names: the reference engine and the one checked against it

DEFAULT_CASES = ("bar", "bars", "elastic", "xc_elastic", "xc_fracture")
# every pairwise case the report knows
ALL_CASES = ("bar", "bars", "xc_elastic", "xc_fracture", "xc_base", "elastic", "fracture", "base")
# ensembles: (case, extra assignments); each runs with seeds 1..N on both engines
ENSEMBLES = {"base": ("base", ()), "weak": ("fracture", ()), "fast": ("base", ("v0=10",))}
DEFAULT_ENSEMBLES = ("base", "weak", "fast")
DEFAULT_SEEDS = 8
ENSEMBLE_SCALARS = ("E_kr", "eta", "broken_fraction")
SCALARS = ("E_kr", "eta", "sigma_max", "P1_max", "P2_max")


def cases():
    return C.CASES


def case_params(name: str, sets: Iterable[str] = ()):
    return C.case_params(name, list(sets))


def options_for(engine: str, p):
    """The engine options a cross-check run uses: the defaults (drop_bond_shear only for an engine
    that has no bond shear springs, which neither registered engine is now)."""
    eng = get_engine(engine)
    if BOND_SHEAR not in eng.capabilities and p.specimen == "lattice" and p.ks_kn != 0:
        return DEFAULT_OPTIONS.replace(drop_bond_shear=True)
    return DEFAULT_OPTIONS


# ---------------------------------------------------------------------------------------------------
def _nrms(a, b, scale):
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.size == 0 or not scale:
        return None
    return float(math.sqrt(np.mean((a - b) ** 2)) / scale)


def _rel(x, ref):
    if x is None or ref is None:
        return None
    if ref == 0:
        return 0.0 if x == 0 else None
    return float((x - ref) / abs(ref))


def compare_files(yade_path: str, liggghts_path: str) -> Dict:
    """Differences of one LIGGGHTS result against one YADE result of the same case."""
    from postprocess.analysis import analyze
    from postprocess.schema import read_result
    from postprocess.summary import summarize
    ry, rl = read_result(yade_path), read_result(liggghts_path)
    try:
        ay, al = analyze(ry), analyze(rl)
    except Exception as e:  # noqa: BLE001 - a record too short for the wave analysis (bar alone)
        if not getattr(e, "user_error", False):
            raise
        return _compare_raw(ry, rl, yade_path, liggghts_path, str(e))
    sy, sl = summarize(ry, ay), summarize(rl, al)
    t = ay["t"]

    def on_yade_time(a, key):
        x = np.asarray(a["gauge"][key]) if key in ("incident", "transmitted") else np.asarray(a["direct"][key])
        if len(a["t"]) == len(t) and np.allclose(a["t"], t, rtol=0, atol=1e-12):
            return x
        return np.interp(t, a["t"], x)

    out: Dict = {"files": {"yade": yade_path, "liggghts": liggghts_path}}
    sl_ = ay["windows"].slices
    n = len(t)

    def idx(*names):
        ii = [np.arange(max(0, sl_[k][0]), min(n, sl_[k][1])) for k in names if k in sl_]
        return np.concatenate(ii) if ii else np.zeros(0, int)
    gi_y, gi_l = ay["gauge"]["incident"], on_yade_time(al, "incident")
    gt_y, gt_l = ay["gauge"]["transmitted"], on_yade_time(al, "transmitted")
    ii, it = idx("incident", "reflected"), idx("transmitted")
    sc_i = float(np.max(np.abs(gi_y[ii]))) if ii.size else 0.0
    sc_t = float(np.max(np.abs(gt_y[it]))) if it.size else 0.0
    out["gauge_incident_nrms"] = _nrms(gi_y[ii], gi_l[ii], sc_i)
    out["gauge_transmitted_nrms"] = _nrms(gt_y[it], gt_l[it], sc_t) if sc_t > 1e-3 * sc_i else None
    mask = ay["response"]["mask"]
    if ay["direct"] is not None and al["direct"] is not None and mask.any():
        p1y, p2y = ay["direct"]["P1"], ay["direct"]["P2"]
        p1l, p2l = on_yade_time(al, "P1"), on_yade_time(al, "P2")
        sc = float(np.max(np.abs(p1y[mask])))
        out["P1_nrms"] = _nrms(p1y[mask], p1l[mask], sc)
        out["P2_nrms"] = _nrms(p2y[mask], p2l[mask], sc)
    else:
        out["P1_nrms"] = out["P2_nrms"] = None
    for k in SCALARS:
        out[k] = {"yade": sy.get(k), "liggghts": sl.get(k), "rel": _rel(sl.get(k), sy.get(k))}
    fy = (sy.get("broken_tensile") or 0) + (sy.get("broken_shear") or 0)
    fl = (sl.get("broken_tensile") or 0) + (sl.get("broken_shear") or 0)
    out["failures"] = {"yade": fy, "liggghts": fl, "rel": (fl - fy) / fy if fy else (0.0 if fl == 0 else None),
                       "yade_tensile": sy.get("broken_tensile"), "yade_shear": sy.get("broken_shear"),
                       "liggghts_tensile": sl.get("broken_tensile"), "liggghts_shear": sl.get("broken_shear")}
    out["energy_drift"] = {"yade": sy.get("energy_drift"), "liggghts": sl.get("energy_drift")}
    out["wall"] = {e: {"n_steps": r["run"].get("n_steps"), "wall_time_s": r["run"].get("wall_time_s"),
                       "sim_wall_time_s": r["run"].get("sim_wall_time_s")} for e, r in (("yade", ry), ("liggghts", rl))}
    out["liggghts_run"] = {k: rl["run"].get(k) for k in ("mpi_processes", "grain_inertia_factor")}
    out["_plot"] = {"t": t, "gi": (gi_y, gi_l), "gt": (gt_y, gt_l),
                    "P1": (ay["direct"]["P1"], on_yade_time(al, "P1")) if ay["direct"] is not None else None,
                    "P2": (ay["direct"]["P2"], on_yade_time(al, "P2")) if ay["direct"] is not None else None,
                    "windows": {k: v for k, v in sl_.items()}, "interval": ay["response"]["interval"]}
    return out


def _compare_raw(ry, rl, yp, lp, why):
    """Whole-record comparison when the wave analysis cannot run (e.g. the bar alone: the record
    ends before the reflected window)."""
    t = np.asarray(ry["time"])
    out = {"files": {"yade": yp, "liggghts": lp}, "note": f"whole record compared ({why})"}
    sig = {}
    for key, name in (("bars/incident_gauge_strain", "gauge_incident_nrms"),
                      ("bars/transmitted_gauge_strain", "gauge_transmitted_nrms"),
                      ("interface/P1", "P1_nrms"), ("interface/P2", "P2_nrms")):
        y = np.asarray(ry[key]); l_ = np.interp(t, rl["time"], rl[key])
        sc = float(np.max(np.abs(y)))
        out[name] = _nrms(y, l_, sc) if sc > 0 else None
        sig[key] = (y, l_)
    for k in SCALARS:
        out[k] = {"yade": None, "liggghts": None, "rel": None}
    out["failures"] = {"yade": 0, "liggghts": 0, "rel": 0.0}
    out["energy_drift"] = {"yade": None, "liggghts": None}
    out["wall"] = {}
    out["liggghts_run"] = {k: rl["run"].get(k) for k in ("mpi_processes", "grain_inertia_factor")}
    out["_plot"] = {"t": t, "gi": sig["bars/incident_gauge_strain"], "gt": sig["bars/transmitted_gauge_strain"],
                    "P1": sig["interface/P1"], "P2": sig["interface/P2"], "windows": {}, "interval": (t[0], t[0])}
    return out


def plot_case(name: str, cmp: Dict, path: str) -> str:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    d = cmp["_plot"]
    t = d["t"] * 1e6
    fig, ax = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    for (y, l), lab, c in ((d["gi"], "incident gauge", "C0"), (d["gt"], "transmitted gauge", "C1")):
        ax[0].plot(t, y * 1e6, color=c, lw=1.6, label=f"{lab}, YADE")
        ax[0].plot(t, l * 1e6, color="k", lw=0.8, ls="--", label=f"{lab}, LIGGGHTS")
    ax[0].set_ylabel("gauge strain [µε] (tension +)")
    ax[0].legend(fontsize=7, loc="best")
    ax[0].set_title(f"{name}: gauge nRMS inc {_fmt(cmp['gauge_incident_nrms'])}, tr {_fmt(cmp['gauge_transmitted_nrms'])}")
    for key, c in (("P1", "C2"), ("P2", "C3")):
        if d[key] is not None:
            y, l = d[key]
            ax[1].plot(t, y * 1e-3, color=c, lw=1.6, label=f"{key}, YADE")
            ax[1].plot(t, l * 1e-3, color="k", lw=0.8, ls="--", label=f"{key}, LIGGGHTS")
    a0, a1 = d["interval"]
    ax[1].axvspan(a0 * 1e6, a1 * 1e6, color="0.9", zorder=0, label="analysis interval")
    ax[1].set_ylabel("face force [kN] (compression +)")
    ax[1].set_xlabel("time [µs]")
    ax[1].legend(fontsize=7, loc="best")
    ax[1].set_title(f"P1 nRMS {_fmt(cmp['P1_nrms'])}, P2 nRMS {_fmt(cmp['P2_nrms'])}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _fmt(v, pct=True):
    if v is None:
        return "–"
    return f"{100 * v:.3g} %" if pct else f"{v:.4g}"


def run_crosscheck(names: Iterable[str], out_dir: str, reuse: bool = False, sets: Iterable[str] = (),
                   on_line=None) -> Dict:
    out_dir = os.path.abspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    report = {"cases": {}, "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    for name in names:
        p = case_params(name, sets)
        folder = os.path.join(out_dir, name)
        os.makedirs(folder, exist_ok=True)
        files = {}
        for eng in (REFERENCE, OTHER):
            f = os.path.join(folder, f"{eng}.h5")
            from .sweep import reusable   # --reuse: only a file of these parameters (a resume's checks)
            if not (reuse and reusable(f, p, eng, options_for(eng, p), on_line)):
                if on_line:
                    on_line(f"running {name} on {eng}")
                run_case(p, f, engine=eng, description=name, options=options_for(eng, p))
            files[eng] = f
        cmp = compare_files(files["yade"], files["liggghts"])
        cmp["params"] = {k: v for k, v in p.to_dict().items() if v != _defaults()[k]}
        png = plot_case(name, cmp, os.path.join(folder, "overlay.png"))
        cmp["plot"] = os.path.relpath(png, out_dir)
        cmp.pop("_plot")
        with open(os.path.join(folder, "crosscheck.json"), "w") as fh:
            json.dump(cmp, fh, indent=1, sort_keys=True)
        report["cases"][name] = cmp
    with open(os.path.join(out_dir, "crosscheck.json"), "w") as fh:
        json.dump(report, fh, indent=1, sort_keys=True)
    with open(os.path.join(out_dir, "crosscheck.md"), "w") as fh:
        fh.write(markdown(report))
    return report


def _defaults():
    from .params import DEFAULTS
    return DEFAULTS.to_dict()


def markdown(report: Dict) -> str:
    lines = ["# YADE vs LIGGGHTS cross-check", "",
             "LIGGGHTS against YADE; nRMS = RMS of the difference over the pulse windows (gauges) or the "
             "analysis interval (P1, P2), divided by the peak YADE value there.  Relative differences are "
             "(LIGGGHTS − YADE)/|YADE|.  Equations solved per case: docs/crosscheck.md.", "",
             "| case | changed parameters | gauge inc nRMS | gauge tr nRMS | P1 nRMS | P2 nRMS | E_kr | η | σ_max | "
             "failures Y/L | ΔE_kr | Δη | Δσ_max | Δfailures |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, c in report["cases"].items():
        par = ", ".join(f"{k}={v}" for k, v in c["params"].items()) or "defaults"
        lines.append(
            f"| {name} | {par} | {_fmt(c['gauge_incident_nrms'])} | {_fmt(c['gauge_transmitted_nrms'])} | "
            f"{_fmt(c['P1_nrms'])} | {_fmt(c['P2_nrms'])} | {_g(c['E_kr']['yade'])} / {_g(c['E_kr']['liggghts'])} J | "
            f"{_g(c['eta']['yade'])} / {_g(c['eta']['liggghts'])} | {_g(c['sigma_max']['yade'])} / "
            f"{_g(c['sigma_max']['liggghts'])} Pa | {c['failures']['yade']} / {c['failures']['liggghts']} | "
            f"{_fmt(c['E_kr']['rel'])} | {_fmt(c['eta']['rel'])} | {_fmt(c['sigma_max']['rel'])} | "
            f"{_fmt(c['failures']['rel'])} |")
    lines.append("")
    for name, c in report["cases"].items():
        lines += [f"## {name}", "", f"![{name}]({c['plot']})", "",
                  f"Energy drift YADE {_g(c['energy_drift']['yade'])}, LIGGGHTS "
                  f"{_g(c['energy_drift']['liggghts'])}.", ""]
    return "\n".join(lines) + "\n"


def _g(v):
    return "–" if v is None else f"{v:.4g}"


# ---------------------------------------------------------------------------------------------------
def run_summary(path: str) -> Dict:
    """E_kr [J], eta [-] and the broken fraction of bonds [-] of one result file."""
    from postprocess.analysis import analyze
    from postprocess.schema import read_result
    from postprocess.summary import summarize
    r = read_result(path)
    s_ = summarize(r, analyze(r))
    bonds = s_.get("bonds") or 0
    broken = (s_.get("broken_tensile") or 0) + (s_.get("broken_shear") or 0)
    return {"E_kr": s_.get("E_kr"), "eta": s_.get("eta"),
            "broken_fraction": broken / bonds if bonds else None, "broken": broken, "bonds": bonds}


def ensemble_stats(rows: List[Dict]) -> Dict:
    """Mean and standard error (std with ddof 1 over sqrt(n)) of each ensemble scalar."""
    out = {}
    for k in ENSEMBLE_SCALARS:
        v = np.array([r[k] for r in rows if r.get(k) is not None], float)
        out[k] = {"mean": float(v.mean()) if v.size else None,
                  "se": float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else None, "n": int(v.size)}
    return out


def compare_ensembles(sy: Dict, sl: Dict) -> Dict:
    """Per scalar: difference of the means, the combined standard error and whether they agree
    within 2 combined standard errors."""
    out = {}
    for k in ENSEMBLE_SCALARS:
        a, b = sy[k], sl[k]
        if a["mean"] is None or b["mean"] is None or a["se"] is None or b["se"] is None:
            out[k] = {"diff": None, "se": None, "within_2se": None}
            continue
        se = math.sqrt(a["se"] ** 2 + b["se"] ** 2)
        d = b["mean"] - a["mean"]
        out[k] = {"diff": d, "se": se, "z": d / se if se else (0.0 if d == 0 else math.inf),
                  "within_2se": bool(abs(d) <= 2 * se)}
    return out


def run_ensemble(name: str, out_dir: str, seeds: int = DEFAULT_SEEDS, reuse: bool = False,
                 sets: Iterable[str] = (), on_line=None) -> Dict:
    case, extra = ENSEMBLES[name]
    folder = os.path.join(out_dir, "ensemble_" + name)
    os.makedirs(folder, exist_ok=True)
    res = {"case": case, "sets": list(extra) + list(sets), "seeds": seeds, "runs": {}}
    for eng in (REFERENCE, OTHER):
        rows = []
        for seed in range(1, seeds + 1):
            p = case_params(case, list(extra) + list(sets) + [f"seed={seed}"])
            f = os.path.join(folder, f"{eng}_seed{seed}.h5")
            if not (reuse and os.path.exists(f)):
                if on_line:
                    on_line(f"running ensemble {name} seed {seed} on {eng}")
                t0 = time.time()
                run_case(p, f, engine=eng, description=f"{name}_seed{seed}", options=options_for(eng, p))
                if on_line:
                    on_line(f"  {time.time() - t0:.1f} s")
            rows.append(dict(run_summary(f), seed=seed))
        res["runs"][eng] = rows
        res[eng] = ensemble_stats(rows)
    res["compare"] = compare_ensembles(res[REFERENCE], res[OTHER])
    res["params"] = {k: v for k, v in case_params(case, list(extra) + list(sets)).to_dict().items()
                     if v != _defaults()[k]}
    with open(os.path.join(folder, "ensemble.json"), "w") as fh:
        json.dump(res, fh, indent=1, sort_keys=True)
    return res


def ensemble_markdown(ens: Dict) -> str:
    if not ens:
        return ""
    lines = ["", "## Ensembles (means ± standard error over the seeds; agreement: |Δ| ≤ 2 combined SE)", "",
             "| ensemble | changed parameters | seeds | E_kr YADE | E_kr LIGGGHTS | η YADE | η LIGGGHTS | "
             "broken YADE | broken LIGGGHTS | within 2 SE (E_kr, η, broken) |",
             "|---|---|---|---|---|---|---|---|---|---|"]

    def ms(d, scale=1.0, unit=""):
        return "–" if d["mean"] is None else f"{d['mean'] * scale:.4g} ± {(d['se'] or 0) * scale:.2g}{unit}"
    for name, e in ens.items():
        par = ", ".join(f"{k}={v}" for k, v in e["params"].items()) or "defaults"
        ok = ", ".join({True: "yes", False: "NO", None: "–"}[e["compare"][k]["within_2se"]] for k in ENSEMBLE_SCALARS)
        lines.append(f"| {name} | {par} | {e['seeds']} | {ms(e['yade']['E_kr'], 1, ' J')} | "
                     f"{ms(e['liggghts']['E_kr'], 1, ' J')} | {ms(e['yade']['eta'])} | {ms(e['liggghts']['eta'])} | "
                     f"{ms(e['yade']['broken_fraction'])} | {ms(e['liggghts']['broken_fraction'])} | {ok} |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------------
def bench_engines(out_dir: Optional[str] = None, case: str = "base", sets: Iterable[str] = (),
                  engines=("yade", "liggghts"), printer=print) -> Dict:
    """Both engines on one case (default: the base case) side by side: ms per step (the stepping
    loop alone and the whole run including setup and writing) and wall time [s]."""
    import tempfile
    from postprocess.schema import read_result
    p = case_params(case, sets)
    tmp = None
    if out_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="shpb-bench-")
        out_dir = tmp.name
    os.makedirs(out_dir, exist_ok=True)
    res = {}
    for eng in engines:
        f = os.path.join(out_dir, f"bench_{case}_{eng}.h5")
        t0 = time.time()
        run_case(p, f, engine=eng, description=f"bench_{case}", options=options_for(eng, p))
        wall = time.time() - t0
        r = read_result(f)
        n = int(r["run"]["n_steps"])
        sim = float(r["run"].get("sim_wall_time_s", float("nan")))
        res[eng] = {"engine_version": r["attrs"]["engine_version"], "n_steps": n, "dt_s": float(r["run"]["dt"]),
                    "stepping_ms_per_step": 1e3 * sim / n, "total_ms_per_step": 1e3 * wall / n,
                    "wall_time_s": wall, "stepping_wall_s": sim}
    if printer:
        printer(f"benchmark, case {case} ({', '.join(f'{k}={v}' for k, v in p.to_dict().items() if v != _defaults()[k]) or 'base'}):")
        printer(f"  {'engine':<10} {'steps':>6} {'stepping [ms/step]':>19} {'whole run [ms/step]':>20} "
                f"{'wall time [s]':>14}  version")
        for eng, v in res.items():
            printer(f"  {eng:<10} {v['n_steps']:>6} {v['stepping_ms_per_step']:>19.4f} {v['total_ms_per_step']:>20.4f} "
                    f"{v['wall_time_s']:>14.2f}  {v['engine_version']}")
    if tmp is not None:
        tmp.cleanup()
    return res


# ---------------------------------------------------------------------------------------------------
def cmd_crosscheck(args) -> int:
    # neither --cases nor --ensembles: the defaults of both; one of them given: only what it names
    default = args.cases is None and args.ensembles is None
    names = args.cases if args.cases is not None else (list(DEFAULT_CASES) if default else [])
    if names == ["all"]:
        names = list(ALL_CASES)
    ens = args.ensembles if args.ensembles is not None else (list(DEFAULT_ENSEMBLES) if default else [])
    if ens == ["none"]:
        ens = []
    known = cases()
    bad = [n for n in names if n not in known]
    from .errors import KitError
    if bad:
        raise KitError(f"unknown case(s) {', '.join(bad)}: expected some of {', '.join(known)} (or 'all')")
    bad = [n for n in ens if n not in ENSEMBLES]
    if bad:
        raise KitError(f"unknown ensemble(s) {', '.join(bad)}: expected some of {', '.join(ENSEMBLES)} (or 'none')")
    if not 2 <= args.seeds <= 1000:
        raise KitError(f"--seeds = {args.seeds} is not allowed: expected an integer in [2, 1000]")
    if args.bench:
        bench_engines(out_dir=args.out)
        return 0
    say = lambda s_: sys.stderr.write(s_ + "\n")  # noqa: E731
    rep = run_crosscheck(names, args.out, reuse=args.reuse, sets=args.set or [], on_line=say) if names else \
        {"cases": {}, "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    rep["ensembles"] = {n: run_ensemble(n, os.path.abspath(args.out), args.seeds, args.reuse, args.set or [], say)
                        for n in ens}
    with open(os.path.join(os.path.abspath(args.out), "crosscheck.json"), "w") as fh:
        json.dump(rep, fh, indent=1, sort_keys=True)
    md = markdown(rep) if names else "# YADE vs LIGGGHTS cross-check\n"
    head, _, tail = md.partition("\n## ")
    md = head + ensemble_markdown(rep["ensembles"]) + ("\n## " + tail if tail else "")
    with open(os.path.join(os.path.abspath(args.out), "crosscheck.md"), "w") as fh:
        fh.write(md)
    sys.stdout.write(head + ensemble_markdown(rep["ensembles"]))
    sys.stderr.write(f"wrote {os.path.join(os.path.abspath(args.out), 'crosscheck.md')} (+ crosscheck.json, "
                     f"<case>/overlay.png, ensemble_<name>/)\n")
    return 0


def register(sub):
    c = sub.add_parser("crosscheck", help="run the same cases on YADE and LIGGGHTS and compare them",
                       description="Run cases on both engines and report gauge, P1, P2 differences (normalised "
                                   "RMS), E_kr, eta, peak stress and failure counts, with overlay plots; and "
                                   "seeded ensembles compared by their means within 2 combined standard errors. "
                                   "Cases: " + ", ".join(ALL_CASES) + f" (default: {' '.join(DEFAULT_CASES)}; 'all'). "
                                   "Ensembles: " + ", ".join(f"{k} ({v[0]}{', ' + ', '.join(v[1]) if v[1] else ''})"
                                                             for k, v in ENSEMBLES.items())
                                   + " (default: all; 'none'). See docs/crosscheck.md.")
    c.add_argument("--cases", nargs="+", metavar="CASE",
                   help=f"pairwise case names (default: {' '.join(DEFAULT_CASES)} unless --ensembles is given)")
    c.add_argument("--ensembles", nargs="+", metavar="NAME",
                   help="ensembles to run (default: all of them unless --cases is given; 'none')")
    c.add_argument("--seeds", type=int, default=DEFAULT_SEEDS, metavar="N",
                   help="strength seeds per ensemble and engine (default: %(default)s)")
    c.add_argument("--out", required=True, metavar="DIR", help="folder for the results, plots and report")
    c.add_argument("--set", action="append", metavar="KEY=VALUE", help="change a parameter in every case")
    c.add_argument("--reuse", action="store_true", help="reuse result files already in DIR")
    c.add_argument("--bench", action="store_true", help="only time both engines on the base case")
    c.set_defaults(func=cmd_crosscheck)
