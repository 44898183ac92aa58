"""The reproduction study: the paper's findings against ensembles of runs, per reading (pure).

Input: per-run rows (dicts: parameters, summary numbers, fracture-pattern numbers; SI units), as
``shpbkit.reproduce`` collects them from its sweeps.  Output: ensembles (postprocess.ensemble),
verdicts (:func:`verdicts`), the regime map (:func:`regime_cells`), figures and the markdown page
docs/reproduction.md (:func:`markdown`).  Every verdict is computed here from the numbers, by the
rules of postprocess.findings and the ones below, each unit-tested (tests/test_reproduction.py).
"""
from __future__ import annotations

import json
import math
from typing import Dict, List, Mapping, Optional, Sequence

from . import ensemble as E
from . import findings as FD
from .fracture import FRONT_BROKEN, FRONT_SPREAD, INTACT_BELOW

BASE = {"v0": 5.0, "sigma_r": 10e6, "mu": 0.3, "n": 8.0, "lam": 0.1}
SWEPT = tuple(BASE)
Z = 2.0   # a mean counts as different from a reference when it is Z standard errors away
REGIMES = ("intact", "faces", "front")


def ensemble_key(row: Mapping, ignore=("seed",)) -> str:
    """Rows of one ensemble share every parameter but the seed."""
    return json.dumps({k: row["params"][k] for k in sorted(row["params"]) if k not in ignore}, sort_keys=True)


def ensembles(runs: Sequence[Mapping]) -> List[Dict]:
    """Per-run rows (each with a 'params' dict) -> one row per ensemble: the swept parameters, means,
    standard errors, modes of every number, and the regime shares."""
    rows = []
    for r in runs:
        flat = {k: v for k, v in r.items() if k != "params"}
        flat.update({k: r["params"][k] for k in SWEPT + ("ks_kn", "reading", "seed")})
        flat["_key"] = ensemble_key(r)
        rows.append(flat)
    ens = E.aggregate(rows, by="_key", keep=SWEPT + ("ks_kn", "reading"), categories=("regime",),
                      exclude=("seed",))
    return sorted(ens, key=table_order)


def table_order(r: Mapping):
    """Table I's order: the base case, then each swept parameter's values in turn (ascending)."""
    diff = [k for k in SWEPT if r.get(k) != BASE[k]]
    k = diff[0] if diff else None
    return (len(diff), SWEPT.index(k) if k else -1, r.get(k) if k else 0, r.get("ks_kn") or 0,
            r.get("sigma_r") or 0)


def _means(rows: Sequence[Mapping], keys: Sequence[str]) -> List[Dict]:
    """Rows as postprocess.findings reads them: KEY = the ensemble mean, KEY_se its standard error."""
    out = []
    for r in rows:
        d = {k: r.get(k) for k in SWEPT}
        for k in keys:
            d[k], d[k + "_se"] = r.get(k + "_mean"), r.get(k + "_se")
        out.append(d)
    return out


def significance(mean: Optional[float], se: Optional[float], ref: float, side: str, z: float = Z) -> str:
    """'yes' if ``mean`` is beyond ``ref`` on ``side`` ('below'/'above') by at least z standard errors,
    'partly: ...' if only the mean is, 'no' otherwise (or when unknown)."""
    if mean is None:
        return "no: not measured"
    s = se or 0.0
    d = (ref - mean) if side == "below" else (mean - ref)
    if d > z * s and d > 0:
        return "yes"
    return f"partly: the mean is {side} {ref:g} by less than {z:g} SE" if d > 0 else "no"


def crush_verdict(broken_fraction_mean: Optional[float], se: Optional[float]) -> str:
    """'yes' if the base case breaks at least INTACT_BELOW of its bonds (beyond z SE), else 'no'."""
    if significance(broken_fraction_mean, se, INTACT_BELOW, "above") == "yes":
        return "yes"
    return f"no: fewer than {100 * INTACT_BELOW:g} % of the bonds break (beyond {Z:g} SE)"


def _bimodal_text(row: Mapping, key: str, scale: float = 1.0, unit: str = "") -> str:
    return " / ".join(f"{m['mean'] * scale:.3g}{unit} in {100 * m['share']:.0f} % of the seeds"
                      for m in row.get(key + "_modes") or [])


def crushes_row(r: Mapping) -> Optional[bool]:
    """Whether an ensemble crushes (postprocess.findings.crushes on its mean broken fraction)."""
    return FD.crushes(r.get("broken_fraction_mean"), bool(r.get("broken_fraction_bimodal")), r.get("regime_shares"))


SERIES = {  # id -> (swept key, y key, direction, finding, crushing finding?)
    "E_kr_v0": ("v0", "E_kr", 1, "E_kr grows with v0", True),
    "eta_v0": ("v0", "eta", -1, "eta is higher at lower velocities", True),
    "E_kr_sigma_r": ("sigma_r", "E_kr", 1, "a higher sigma_r needs more crushing energy", True),
    "deformation_v0": ("v0", "strain_at_sigma_max", 1,
                       "the deformation at the peak grows with the limit strength reached (Fig. 7, v0 raising "
                       "sigma_max)", False),
    "deformation_sigma_r": ("sigma_r", "strain_at_sigma_max", 1,
                            "the deformation at the peak grows with the limit strength sigma_r (Fig. 7)", False),
}
KEYS = ("E_kr", "eta", "P1_max", "P2_max", "broken_fraction", "corr_time_centre", "jump_ratio",
        "eps_i", "eps_i_expected", "t_i", "t_i_expected", "sigma_max", "strain_at_sigma_max")


def verdicts(ens: Sequence[Mapping]) -> List[Dict]:
    """The paper's findings (docs/model.md section "What the paper shows") against one reading's
    ensembles of Table I: [{'id', 'finding', 'verdict', 'evidence', 'all', 'regime'}].  Every
    verdict starts with yes, partly or no (postprocess.findings.word); 'all' is the trend over every
    run of the series, 'regime' where a regime-restricted verdict holds."""
    rows = _means(ens, KEYS)
    for r, e in zip(rows, ens):
        r["_crushes"] = crushes_row(e)
        r["_bimodal"] = e
    base = next((r for r in ens if all(r.get(k) == v for k, v in BASE.items())), None)
    out = []

    def add(i, finding, verdict, evidence, all_="", regime=""):
        FD.word(verdict)   # every verdict is yes / partly / no
        out.append({"id": i, "finding": finding, "verdict": verdict, "evidence": evidence, "all": all_,
                    "regime": regime})

    if base is None:
        return out
    m = {k: (base.get(k + "_mean"), base.get(k + "_se")) for k in KEYS}
    ratio_e = m["eps_i"][0] / m["eps_i_expected"][0] if m["eps_i"][0] and m["eps_i_expected"][0] else None
    ratio_t = m["t_i"][0] / m["t_i_expected"][0] if m["t_i"][0] and m["t_i_expected"][0] else None
    add("pulses", "the pulses look like those of a real Hopkinson bar", FD.pulse_verdict(ratio_e, ratio_t),
        f"incident plateau {_r(ratio_e)} of v0/(2c0), duration {_r(ratio_t)} of 2 l0/c0 (base case)")

    def sig(key, ref, side):   # a bimodal outcome has no mean to judge: say so
        if base.get(key + "_bimodal"):
            return f"partly: bimodal ({_bimodal_text(base, key)}); no mean to judge"
        return significance(*m[key], ref, side)

    if base.get("broken_fraction_bimodal"):
        cv = f"partly: bimodal — broken fraction {_bimodal_text(base, 'broken_fraction', 100, ' %')}"
    else:
        cv = crush_verdict(*m["broken_fraction"])
    add("crushes", "the base case crushes: a growing number of broken contacts (Fig. 5c)", cv,
        f"broken fraction {E.text(base, 'broken_fraction', 100, ' %')} of {base.get('bonds_mean') or 216:.0f} bonds "
        f"(crushes: at least {100 * INTACT_BELOW:g} % of the bonds break)")
    crushed = FD.word(cv) == "yes"
    add("edges_first", "fracture runs from the edges of the specimen towards its centre",
        sig("corr_time_centre", 0.0, "below") if crushed or base.get("corr_time_centre_mean") is not None
        else "no: the base case does not crush",
        f"edges first (postprocess/metrics.py: Spearman of failure time with edge closeness) "
        f"{E.text(base, 'corr_time_centre')} (negative: edges first)")
    add("discontinuity", "fracture is localised on lines of velocity discontinuity",
        sig("jump_ratio", 1.0, "above") if base.get("jump_ratio_mean") is not None or base.get("jump_ratio_bimodal")
        else "no: no failures to judge",
        f"velocity jump across failing bonds / median bond {E.text(base, 'jump_ratio')} (above 1: on jumps)")
    ref = dict(BASE)
    for i in ("E_kr_v0", "eta_v0", "E_kr_sigma_r"):
        key, k, direction, finding, crushing = SERIES[i]
        s = FD.series_rows(rows, key, SWEPT, ref)
        x = [r[key] for r in s]
        y, se = FD.column(s, k)
        bim = [bool(r["_bimodal"].get(k + "_bimodal")) for r in s]
        scale, unit, name = (1.0, "m/s", "v0") if key == "v0" else (1e-6, "MPa", "σ_r")
        j = FD.judge_trend(x, y, se, direction, [r["_crushes"] for r in s] if crushing else None, bim,
                           xname=name, xscale=scale, xunit=unit, what="η" if k == "eta" else k)
        verdict = j["verdict"]
        if i == "eta_v0" and j["word"] == "yes":
            rc = FD.rel_change([yy for yy, r in zip(y, s) if r["_crushes"]])
            if rc is not None and rc < FD.ETA_FALL_MIN:
                verdict = f"partly: η falls at every step but by only {100 * rc:.2g} % of itself ({verdict})"
        add(i, finding, verdict, f"{k} [{'1' if k == 'eta' else 'J'}] against {key}: {_series(x, s, k)}; all runs: "
            f"{j['all']}; crushing (broken ≥ {100 * INTACT_BELOW:g} %): "
            f"{', '.join(_r(a * scale, 3) for a, r in zip(x, s) if r['_crushes']) or 'none'} {unit}",
            j["all"], j["regime"])
    s = FD.series_rows(rows, "sigma_r", SWEPT, ref)
    cr = [r for r in s if r["_crushes"]]
    sp = FD.spread([r.get("eta") for r in cr])
    add("eta_sigma_r", "sigma_r changes eta little",
        FD.little_change(sp) if len(cr) >= 2 else "no: fewer than two σ_r crush",
        f"spread of eta over the crushing sigma_r {_r(sp)} (little: below {FD.ETA_SPREAD_MAX}); "
        f"{_series([r['sigma_r'] for r in s], s, 'eta')}")
    s = FD.series_rows(rows, "v0", SWEPT, ref)
    x = [r["v0"] for r in s]
    t1 = FD.trend(x, *FD.column(s, "P1_max"))
    t2 = FD.trend(x, *FD.column(s, "P2_max"))
    add("P_v0", "P1 and P2 grow with v0", FD.both_grow(t1, t2), f"P1_max {t1}; P2_max {t2}")
    for i in ("deformation_v0", "deformation_sigma_r"):
        key, k, direction, finding, _ = SERIES[i]
        s = FD.series_rows(rows, key, SWEPT, ref)
        x = [r[key] for r in s]
        y, se = FD.column(s, k)
        scale, unit, name = (1.0, "m/s", "v0") if key == "v0" else (1e-6, "MPa", "σ_r")
        j = FD.judge_trend(x, y, se, direction, None, [bool(r["_bimodal"].get(k + "_bimodal")) for r in s],
                           xname=name, xscale=scale, xunit=unit, what="the strain at σ_max")
        add(i, finding, j["verdict"], f"strain at sigma_max [1] against {key}: {_series(x, s, k)}", j["all"],
            j["regime"])
    return out


def unreproduced(readings: Mapping[str, Mapping]) -> List[str]:
    """Ids of the findings that no reading gives 'yes' (a regime-restricted 'yes where ...' counts as yes)."""
    ids = list(dict.fromkeys(v["id"] for rd in readings.values() for v in rd["verdicts"]))
    return [i for i in ids if not any(FD.word(v["verdict"]) == "yes" for rd in readings.values()
                                      for v in rd["verdicts"] if v["id"] == i)]


MAKEUP_ROWS = ({}, {"sigma_r": 2e6}, {"v0": 10.0}, {"sigma_r": 20e6})


def _makeup_row(r: Mapping) -> bool:
    """The make-up table's rows: the base case, sigma_r = 2 and 20 MPa, v0 = 10 m/s."""
    return any(all(r.get(k) == dict(BASE, **d)[k] for k in SWEPT) for d in MAKEUP_ROWS)


def _row_name(r: Mapping) -> str:
    diff = [k for k in SWEPT if r.get(k) != BASE[k]]
    if not diff:
        return "base"
    return ", ".join(f"{k} = {r[k] / 1e6:g} MPa" if k == "sigma_r" else f"{k} = {r[k]:g}" for k in diff)


def regime_cells(ens: Sequence[Mapping], v0: float = 5.0) -> List[Dict]:
    """The regime map: per ensemble, sigma_r/v0 [Pa s/m], ks/kn, the dominant regime and the shares."""
    out = []
    for r in ens:
        sh = r.get("regime_shares") or {}
        dom = max(sh, key=sh.get) if sh else None
        out.append({"sigma_r_over_v0": r["sigma_r"] / r["v0"], "ks_kn": r["ks_kn"], "regime": dom, "shares": sh,
                    "broken_fraction_mean": r.get("broken_fraction_mean"), "eta_mean": r.get("eta_mean"),
                    "runs": r.get("runs")})
    return sorted(out, key=lambda c: (c["ks_kn"], c["sigma_r_over_v0"]))


def _r(v, digits=4):
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{digits}g}"


def _series(x, rows, key):
    return ", ".join(f"{_r(a, 3)}: {_r(r.get(key), 3)}" + (f"±{_r(r.get(key + '_se'), 2)}" if r.get(key + "_se")
                                                         else "") for a, r in zip(x, rows))


# ------------------------------------------------------------------------------------------------
# figures (matplotlib, no pyplot state)
# ------------------------------------------------------------------------------------------------
def plot_fig6(ens_by_reading: Mapping[str, Sequence[Mapping]], key: str, fig=None):
    """Fig. 6 with error bars: E_kr and eta against v0 or sigma_r, one line per reading."""
    from matplotlib.figure import Figure
    fig = fig or Figure(figsize=(8, 3.6))
    ax1, ax2 = fig.subplots(1, 2)
    scale, unit = (1.0, "m/s") if key == "v0" else (1e-6, "MPa")
    for reading, ens in ens_by_reading.items():
        s = FD.series_rows(_means(ens, ("E_kr", "eta")), key, SWEPT, BASE)
        x = [r[key] * scale for r in s]
        for ax, k, f in ((ax1, "E_kr", 1.0), (ax2, "eta", 100.0)):
            y = [(r[k] * f) if r[k] is not None else math.nan for r in s]
            e = [(r[k + "_se"] or 0.0) * f for r in s]
            ax.errorbar(x, y, yerr=e, marker="o", capsize=3, label=f"reading '{reading}'")
    ax1.set(xlabel=f"{key} [{unit}]", ylabel="E_kr [J]")
    ax2.set(xlabel=f"{key} [{unit}]", ylabel="η [%]")
    ax1.legend(fontsize=7)
    fig.suptitle(f"Fig. 6{'a' if key == 'v0' else 'b'}: crushing energy and efficiency against {key} "
                 f"(ensemble mean ± SE)", fontsize=9)
    fig.tight_layout()
    return fig


def plot_regime_map(cells: Sequence[Mapping], marks: Mapping[str, tuple] = (), fig=None):
    """The regime map: sigma_r/v0 against ks/kn, a marker per cell coloured by its dominant regime,
    its size by the broken fraction; ``marks`` = {label: (sigma_r/v0 [Pa s/m], ks_kn)} drawn as stars."""
    from matplotlib.figure import Figure
    fig = fig or Figure(figsize=(8, 4))
    ax = fig.subplots()
    colour = {"intact": "tab:green", "faces": "tab:orange", "front": "tab:red", None: "0.7"}
    for reg in REGIMES:
        cs = [c for c in cells if c["regime"] == reg]
        if cs:
            ax.scatter([c["sigma_r_over_v0"] * 1e-6 for c in cs], [c["ks_kn"] for c in cs], c=colour[reg],
                       s=[30 + 250 * (c["broken_fraction_mean"] or 0) for c in cs], label=reg, edgecolors="k")
    for label, (x, y) in dict(marks).items():
        ax.scatter([x * 1e-6], [y], marker="*", s=250, c="k", zorder=4)
        ax.annotate(label, (x * 1e-6, y), textcoords="offset points", xytext=(6, 6), fontsize=7)
    ax.set_xscale("log")
    ax.set(xlabel="effective strength σ_r,eff / v0 [MPa per m/s] (S_t by the paper's section rule)",
           ylabel="ks/kn [-]")
    ax.legend(title="dominant regime\n(size: broken fraction)", fontsize=7, title_fontsize=7, loc="upper left",
              bbox_to_anchor=(1.01, 1.0))
    fig.suptitle("Regime map: intact, progressive from the faces, one sweeping front", fontsize=9)
    fig.tight_layout()
    return fig


# ------------------------------------------------------------------------------------------------
# the page
# ------------------------------------------------------------------------------------------------
def markdown(ctx: Mapping) -> str:
    """docs/reproduction.md from the study's context: 'command', 'kit_version', 'engine', 'seeds',
    'wall', 'readings' {name: {'doc', 'ens', 'verdicts'}}, 'cells', 'figures' {name: path}."""
    L = ["# The paper's findings, reproduced with ensembles", "",
         "Generated by `shpbkit.reproduce` from its own runs; do not edit by hand. Regenerate with", "",
         f"```\n{ctx['command']}\n```", "",
         *(["(This page was written from the study's finished runs with `--report-only`; the commit, seeds and "
            "wall time below are those runs' own.)", ""] if ctx.get("report_only") else []),
         f"Engine {ctx['engine']}, kit {ctx['kit_version']}; {ctx['seeds']} seeds per Table I row, "
         f"{ctx['map_seeds']} per regime-map cell; {ctx['runs']} runs in {ctx['wall']:.0f} s wall "
         f"({ctx['jobs']} jobs). Each number is an ensemble mean ± standard error over seeds of the bond-strength "
         f"scatter (docs/model.md); verdicts come from `postprocess/reproduction.py` and "
         f"`postprocess/findings.py` (unit-tested), never typed by hand.", "",
         "**How a verdict is reached.** Every verdict is *yes*, *partly* (stating what holds) or *no* (stating "
         f"why). A trend is judged step by step: each step between neighbouring values must exceed {Z:g} combined "
         "standard errors of its own two ensembles. A finding about crushing (E_kr, η) is judged only on the rows "
         f"where the specimen crushes (ensemble mean broken fraction ≥ {100 * INTACT_BELOW:g} % of the bonds, the "
         "regime classifier's intact line): an intact specimen's E_kr is its elastic and kinetic energy and face "
         "friction, no crushing energy. Such a verdict states the regime it holds in ('yes where the specimen "
         "crushes (…)'), and the evidence gives the trend over all rows beside it. A bimodal ensemble has no mean "
         "and is left out, which caps the verdict at 'partly'. Fracture numbers come from the one registry "
         "`postprocess/metrics.py` (edges first: Spearman of failure time with the failed bond's max-norm edge "
         "closeness).", "",
         *([f"**Robust or a reading?** The last column is from the sensitivity study "
            f"([sensitivity.md](sensitivity.md), {ctx['sensitivity'].get('points')} design points over "
            f"{', '.join(ctx['sensitivity'].get('factors', []))}): 'robust' when the verdict is 'yes' at every "
            f"point (or at none), else the reading it hinges on.", ""] if ctx.get("sensitivity") else
           ["The sensitivity of each finding to the readings the paper leaves open: [sensitivity.md](sensitivity.md) "
            "(`./shpb sensitivity`; not yet run for this page).", ""]),
         "## Readings", ""]
    for name, rd in ctx["readings"].items():
        L.append(f"* **{name}**: {rd['doc']}")
    sens = (ctx.get("sensitivity") or {}).get("findings") or {}
    L += ["", "## The findings", "", "| finding (paper, section 4) | " +
          " | ".join(f"reading '{n}'" for n in ctx["readings"]) + " | robust? (sensitivity.md) |",
          "|---|" + "---|" * len(ctx["readings"]) + "---|"]
    ids = [v["id"] for v in next(iter(ctx["readings"].values()))["verdicts"]]
    for i in ids:
        cells = []
        finding = None
        for rd in ctx["readings"].values():
            v = next((v for v in rd["verdicts"] if v["id"] == i), None)
            finding = finding or (v and v["finding"])
            cells.append(f"**{v['verdict']}**. Evidence: {v['evidence']}" if v else "n/a")
        sv = sens.get(i)
        rob = (f"{sv['robustness']} (yes at {sv['yes']} of {sv['points']} points)" if sv else "not in the study")
        L.append(f"| {finding} | " + " | ".join(cells) + f" | {rob} |")
    none = unreproduced(ctx["readings"])
    names = {v["id"]: v["finding"] for rd in ctx["readings"].values() for v in rd["verdicts"]}
    L += ["", "Findings that no text-supported reading reproduces (no reading says 'yes'): " +
          (", ".join(f"'{names[i]}'" for i in none) if none else "none") + " (the evidence is in the row of each).", ""]
    for name, rd in ctx["readings"].items():
        L += [f"## Table I, reading '{name}' (ensemble means ± SE)", "",
              "E_kr is the bar faces' work on the specimen; η = E_kr / E_i (docs/model.md, \"The crushing energy's "
              "estimators\").", "",
              "| v0 [m/s] | σ_r [MPa] | μ | n | λ | E_kr [J] | η [%] | σ_max [MPa] | broken [%] | regime shares |",
              "|---|---|---|---|---|---|---|---|---|---|"]
        for r in rd["ens"]:
            sh = ", ".join(f"{k} {100 * v:.0f} %" for k, v in (r.get("regime_shares") or {}).items())
            L.append(f"| {r['v0']:g} | {r['sigma_r'] * 1e-6:g} | {r['mu']:g} | {r['n']:g} | {r['lam']:g} | "
                     f"{E.text(r, 'E_kr')} | {E.text(r, 'eta', 100)} | {E.text(r, 'sigma_max', 1e-6)} | "
                     f"{E.text(r, 'broken_fraction', 100)} | {sh} |")
        L.append("")
    L += ["## What E_kr is made of", "",
          "The run's own energy accounting at the time the wave windows close at the faces (E_kr_internal, "
          "postprocess/specimen.py), split into its terms, ensemble means [J] and shares of the accounting. Friction is "
          "one total: the engines record grain–grain and grain–face friction together. Beside it the page's "
          "E_kr (the bar faces' work on the specimen, ∫(P1 v1 − P2 v2) dt from the recorded face forces and "
          "positions: docs/model.md, \"The crushing energy's estimators\") and E_kr from the waves by "
          "EF·c0·∫ε²dt and, where the files record the gauge velocities, by the exact flux through the gauge "
          "links (both also count the bars' ripple left between gauge and face).", "",
          "| reading | row | E_kr faces' work [J] | E_kr waves ∫ε² [J] | E_kr flux [J] | E_kr accounting [J] | "
          "bond failure | friction | kinetic | elastic | damping | face contacts |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, rd in ctx["readings"].items():
        for r in rd["ens"]:
            tot = r.get("E_kr_internal_mean")
            if not tot or not (r.get("broken_fraction_mean") or 0) >= 0 or not _makeup_row(r):
                continue
            cells = []
            for k in ("E_kr_bond_failure", "E_kr_friction", "E_kr_kinetic", "E_kr_elastic", "E_kr_damping",
                      "E_kr_contacts"):
                m = r.get(k + "_mean")
                cells.append("n/a" if m is None else f"{m:.3g} ({100 * m / tot:.0f} %)")
            L.append(f"| {name} | {_row_name(r)} | {E.text(r, 'E_kr')} | {E.text(r, 'E_kr_eps2')} | "
                     f"{E.text(r, 'E_kr_flux')} | "
                     f"{E.text(r, 'E_kr_internal')} | " + " | ".join(cells) + " |")
    L += ["", "## Regime map", "",
          "S_t by the paper's section rule, v0 = 5 m/s, σ_r varied; the kit reading's base case is drawn at the "
          "σ_r that gives its bonds the same S_t. Regime of a run (postprocess/fracture.py): intact (fewer than "
          f"{100 * INTACT_BELOW:g} % of the bonds broken), front (one sweep as the wave passes: at least "
          f"{100 * FRONT_BROKEN:g} % of the bonds break, 90 % of the failures within {FRONT_SPREAD:g} of a pulse "
          f"duration of the first, later ones further along x), faces "
          "(progressive over the loading, from the loaded faces and edges).", "",
          f"![regime map]({ctx['figures'].get('regime_map', '')})", "",
          "| σ_r/v0 [MPa per m/s] | ks/kn | dominant regime | shares | broken [%] | η [%] |", "|---|---|---|---|---|---|"]
    for c in ctx["cells"]:
        sh = ", ".join(f"{k} {100 * v:.0f} %" for k, v in c["shares"].items())
        L.append(f"| {c['sigma_r_over_v0'] * 1e-6:.3g} | {c['ks_kn']:g} | {c['regime']} | {sh} | "
                 f"{_r(100 * c['broken_fraction_mean'] if c['broken_fraction_mean'] is not None else None, 3)} | "
                 f"{_r(100 * c['eta_mean'] if c['eta_mean'] is not None else None, 3)} |")
    L += ["", "## Figures", ""]
    for name, path in ctx["figures"].items():
        if name != "regime_map":
            L += [f"![{name}]({path})", ""]
    return "\n".join(L) + "\n"
