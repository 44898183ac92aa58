"""The sensitivity study's analysis and page (pure functions + one writer): Morris elementary effects
of the paper's findings against the readings the paper leaves open (shpbkit.sensitivity).

Per design point (one combination of the open readings) the Table I rows it ran form ensembles
(postprocess.reproduction.ensembles) and are judged by postprocess.reproduction.verdicts, the
reproduction page's own rules.  Outputs per point: for every finding the indicator "the verdict is
yes" (1/0), and the base case's E_kr [J], eta [1] and broken fraction [1] (ensemble means).

Estimators (Morris 1991; Campolongo, Cariboni & Saltelli 2007, Environ. Model. Softw. 22:1509):
for trajectory t and factor i, EE_i^t = (Y(x + Delta_i e_i) - Y(x)) / Delta_i with Delta_i the
step in the factor's unit range [0, 1]; mu*_i = (1/r) sum_t |EE_i^t|, mu_i = (1/r) sum_t EE_i^t,
sigma_i = sqrt(sum_t (EE_i^t - mu_i)^2 / (r - 1)).  95 % confidence intervals of mu*_i: percentile
bootstrap over the trajectories (B = 1000 resamples, a fixed seed).  The share of the reading
space in which a finding holds: the fraction of distinct design points with 'yes', with a Wilson
95 % interval (the points are a space-filling, not a random, sample: the interval is indicative).
"""
from __future__ import annotations

import json
import math
import os
from typing import Dict, List, Mapping, Optional, Sequence

import numpy as np

CONTINUOUS = {"E_kr": ("base-case E_kr", "J"), "eta": ("base-case η", "1"),
              "broken_fraction": ("base-case broken fraction", "1")}
BOOT = 1000


def _key(values: Mapping, factors: Sequence[str]) -> str:
    return json.dumps({f: round(float(values[f]), 6) for f in factors}, sort_keys=True)


def point_outputs(rows: Sequence[Mapping], factors: Sequence[str]) -> Dict[str, Dict]:
    """{point key: {'values', 'verdicts' {id: verdict}, 'holds' {id: 0/1}, 'partly' {id: 0/1}, 'y' {..}}}."""
    from . import reproduction as R
    from .findings import word
    groups: Dict[str, List[Mapping]] = {}
    for r in rows:
        groups.setdefault(_key(r["params"], factors), []).append(r)
    out = {}
    for k, rs in groups.items():
        ens = R.ensembles(rs)
        vs = R.verdicts(ens)
        base = next((e for e in ens if all(e.get(b) == v for b, v in R.BASE.items())), None)
        out[k] = {"values": {f: rs[0]["params"][f] for f in factors}, "runs": len(rs),
                  "verdicts": {v["id"]: v["verdict"] for v in vs},
                  "holds": {v["id"]: int(word(v["verdict"]) == "yes") for v in vs},
                  "partly": {v["id"]: int(word(v["verdict"]) == "partly") for v in vs},
                  "y": {c: (base or {}).get(c + "_mean") for c in CONTINUOUS},
                  "y_se": {c: (base or {}).get(c + "_se") for c in CONTINUOUS}}
    return out


def elementary_effects(points: Sequence[Mapping], outputs: Mapping[str, Mapping], factors: Sequence[str],
                       ranges: Mapping[str, Sequence[float]], get) -> Dict[str, List[float]]:
    """{factor: [EE per trajectory]} for the output ``get(point_output) -> float or None``; a step
    whose two ends lack the output is left out."""
    ee: Dict[str, List[float]] = {f: [] for f in factors}
    trajs: Dict[int, List[Mapping]] = {}
    for p in points:
        trajs.setdefault(p["traj"], []).append(p)
    for t in sorted(trajs):
        tr = sorted(trajs[t], key=lambda p: p["step"])
        for a, b in zip(tr, tr[1:]):
            moved = [f for f in factors if a["values"][f] != b["values"][f]]
            if len(moved) != 1:
                continue
            f = moved[0]
            lo, hi = min(ranges[f]), max(ranges[f])
            dx = (b["values"][f] - a["values"][f]) / (hi - lo)
            oa, ob = outputs.get(_key(a["values"], factors)), outputs.get(_key(b["values"], factors))
            ya, yb = (get(o) if o else None for o in (oa, ob))
            if ya is None or yb is None or dx == 0:
                continue
            ee[f].append((yb - ya) / dx)
    return ee


def morris_indices(ee: Mapping[str, Sequence[float]], boot: int = BOOT, seed: int = 1) -> Dict[str, Dict]:
    """{factor: {'mu_star', 'mu', 'sigma', 'ci' (2.5 %, 97.5 % of mu* by bootstrap), 'r'}}."""
    rng = np.random.default_rng(seed)
    out = {}
    for f, e in ee.items():
        e = np.asarray(e, float)
        r = len(e)
        if r == 0:
            out[f] = {"mu_star": None, "mu": None, "sigma": None, "ci": (None, None), "r": 0}
            continue
        bs = np.abs(e[rng.integers(0, r, size=(boot, r))]).mean(axis=1)
        out[f] = {"mu_star": float(np.abs(e).mean()), "mu": float(e.mean()),
                  "sigma": float(e.std(ddof=1)) if r > 1 else None,
                  "ci": (float(np.percentile(bs, 2.5)), float(np.percentile(bs, 97.5))), "r": r}
    return out


def wilson(k: int, n: int, z: float = 1.96):
    """Wilson score interval of a proportion k/n."""
    if n == 0:
        return None, None
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def analyse(rows: Sequence[Mapping], points: Sequence[Mapping], factors: Sequence[str],
            ranges: Mapping[str, Sequence[float]]) -> Dict:
    """Everything the page shows: per finding its share, verdict words per point, Morris indices of its
    indicator; the continuous outputs' indices.  ``ranges``: each factor's levels (its range = min..max)."""
    outs = point_outputs(rows, factors)
    ids = list(dict.fromkeys(i for o in outs.values() for i in o["holds"]))
    names = {}
    from . import reproduction as R
    for o in outs.values():
        for i, v in o["verdicts"].items():
            names.setdefault(i, i)
    findings = {}
    design_keys = list(dict.fromkeys(_key(p["values"], factors) for p in points))
    done = [k for k in design_keys if k in outs]
    for i in ids:
        k = sum(outs[p]["holds"].get(i, 0) for p in done)
        kp = sum(outs[p]["partly"].get(i, 0) for p in done)
        ee = elementary_effects(points, outs, factors, ranges, lambda o, i=i: o["holds"].get(i))
        findings[i] = {"yes": k, "partly": kp, "points": len(done), "share": k / len(done) if done else None,
                       "share_ci": wilson(k, len(done)), "indices": morris_indices(ee)}
    cont = {}
    for c in CONTINUOUS:
        ee = elementary_effects(points, outs, factors, ranges, lambda o, c=c: o["y"].get(c))
        cont[c] = morris_indices(ee)
    return {"outputs": outs, "findings": findings, "continuous": cont, "factors": list(factors),
            "points_done": len(done), "points_design": len(design_keys), "finding_names": _finding_names()}


def _finding_names() -> Dict[str, str]:
    from . import reproduction as R
    names = {"pulses": "the pulses look like those of a real Hopkinson bar",
             "crushes": "the base case crushes", "edges_first": "fracture runs from the edges towards the centre",
             "discontinuity": "fracture is localised on lines of velocity discontinuity",
             "eta_sigma_r": "sigma_r changes eta little", "P_v0": "P1 and P2 grow with v0"}
    names.update({k: v[3] for k, v in R.SERIES.items()})
    return names


def robustness(f: Mapping, factors: Sequence[str]) -> str:
    """'robust: holds everywhere' / 'robust: holds nowhere' / 'hinges on F (mu* ...)'."""
    if f["points"] == 0:
        return "not judged"
    if f["yes"] == f["points"]:
        return "robust: yes at every design point"
    if f["yes"] == 0:
        return "robust no: 'yes' at no design point" + (f" ('partly' at {f['partly']})" if f["partly"] else "")
    idx = f["indices"]
    ranked = sorted((x for x in factors if idx[x]["mu_star"]), key=lambda x: -idx[x]["mu_star"])
    top = [x for x in ranked if idx[x]["ci"][0] and idx[x]["ci"][0] > 0]
    if top:
        return "hinges on " + ", ".join(top)
    return ("hinges on the readings; this design does not resolve which (every μ* interval reaches 0; largest μ*: "
            + ", ".join(ranked[:2]) + ")") if ranked else "hinges on the readings (no single step flips it)"


# ------------------------------------------------------------------------------------------------
# figure and page
# ------------------------------------------------------------------------------------------------
def plot(res: Mapping, fig=None):
    """Left: the share of the reading space where each finding holds (Wilson 95 %); right: mu* of each
    factor on each finding's indicator, with bootstrap 95 % intervals."""
    from matplotlib.figure import Figure
    fs = res["factors"]
    ids = list(res["findings"])
    fig = fig or Figure(figsize=(11, 0.45 * len(ids) + 1.8))
    ax1, ax2 = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1, 2]})
    y = np.arange(len(ids))
    sh = [res["findings"][i]["share"] or 0.0 for i in ids]
    lo = [max(0.0, sh[k] - (res["findings"][i]["share_ci"][0] or 0)) for k, i in enumerate(ids)]
    hi = [max(0.0, (res["findings"][i]["share_ci"][1] or 0) - sh[k]) for k, i in enumerate(ids)]
    ax1.barh(y, sh, xerr=[lo, hi], color="tab:blue", capsize=2)
    ax1.set_yticks(y, [i for i in ids], fontsize=7)
    ax1.set(xlim=(0, 1), xlabel="share of design points with 'yes' [1]")
    ax1.invert_yaxis()
    w = 0.8 / len(fs)
    for j, f in enumerate(fs):
        m = [res["findings"][i]["indices"][f]["mu_star"] or 0.0 for i in ids]
        ci = [res["findings"][i]["indices"][f]["ci"] for i in ids]
        el = [max(0.0, m[k] - (c[0] or 0)) for k, c in enumerate(ci)]
        eh = [max(0.0, (c[1] or 0) - m[k]) for k, c in enumerate(ci)]
        ax2.barh(y + (j - len(fs) / 2 + 0.5) * w, m, height=w, xerr=[el, eh], capsize=1.5, label=f)
    ax2.set_yticks(y, ["" for _ in ids])
    ax2.invert_yaxis()
    ax2.set(xlabel="Morris μ* of the 'yes' indicator [1 per unit range]")
    ax2.legend(fontsize=7, loc="lower right")
    fig.suptitle("Findings against the paper's open readings (Morris elementary effects, 95 % CI)", fontsize=9)
    fig.tight_layout()
    return fig


def _f(v, d=3):
    return "—" if v is None else f"{v:.{d}g}"


def markdown(ctx: Mapping, figure: str) -> str:
    res = ctx["result"]
    fs = res["factors"]
    F = ctx["factors"]
    names = res["finding_names"]
    L = ["# Sensitivity of the findings to the paper's open readings", "",
         "Generated by `shpbkit.sensitivity` (analysis: `postprocess/sensitivity_report.py`) from its own runs; do "
         "not edit by hand. Regenerate with", "", f"```\n{ctx['command']}\n```", "",
         "## Design", "",
         f"Morris elementary effects (Morris 1991), trajectory design of Campolongo, Cariboni & Saltelli (2007): "
         f"{len(fs)} factors, p = 4 levels each, Δ = 2/3 of the range, **{ctx['trajectories']} trajectories** "
         f"= {res['points_design']} design points ({res['points_done']} analysed), base points from a scrambled "
         f"Sobol sequence (scipy.stats.qmc). Every point is an ensemble: the Table I rows "
         f"{', '.join(r[0] for r in ctx['rows'])} under reading `paper`, each with **{ctx['seeds']} seeds** of the "
         f"bond-strength scatter, judged by the reproduction page's own rules (postprocess/reproduction.py). "
         f"{ctx['runs']} engine runs; the sweep took {ctx['wall']:.0f} s wall, the runs' wall times sum to "
         f"{ctx['engine_cpu_s'] / 60:.1f} min (2 at a time on 2 cores shared with other work)"
         + (f", engine CPU {ctx['cpu_s'] / 60:.1f} min (getrusage of the finished engine processes)"
            if ctx.get("cpu_s") else "") + ".", "",
         "| factor | levels | why this range (docs/model.md, 'Sensitivity to the open choices') |", "|---|---|---|"]
    for f in fs:
        L.append(f"| `{f}` | {', '.join(f'{x:g}' for x in F[f]['levels'])} {F[f]['unit'] if F[f]['unit'] != '1' else ''} "
                 f"| {F[f]['why']} |")
    L += ["", "**Limits of this design (read before the numbers).** "
          f"{ctx['trajectories']} trajectories give {ctx['trajectories']} elementary effects per factor: μ* ranks the factors, "
          "its bootstrap interval over so few trajectories is wide and itself rough, and σ (interactions / "
          "non-linearity) is barely estimable. "
          f"{ctx['seeds']} seeds per row make each point's standard errors rough; a trend step must exceed 2 of them. "
          "The rows judged are the ones listed: series of two or three values, so a 'yes' on a trend here is a "
          "weaker statement than on the reproduction page (which uses every Table I value). The share of the "
          "reading space is the share of design points, which are space-filling, not random: its interval is "
          "indicative. kbd_kab (only 1.0 calibrated), damping and the bar discretisation are not varied.", "",
          "## Per finding", "",
          "Share: design points where the verdict is 'yes' (Wilson 95 %). μ* of each factor on the finding's "
          "yes-indicator (per unit range of the factor; 1 = one full-range step flips the verdict every time) "
          "with bootstrap 95 % intervals.", "",
          "| finding | yes / partly / points | share with 'yes' | verdict on the readings | " +
          " | ".join(f"μ* `{f}`" for f in fs) + " |", "|---|---|---|---|" + "---|" * len(fs)]
    for i, fr in res["findings"].items():
        ci = fr["share_ci"]
        cells = []
        for f in fs:
            x = fr["indices"][f]
            cells.append("—" if x["mu_star"] is None else f"{_f(x['mu_star'], 2)} [{_f(x['ci'][0], 2)}, {_f(x['ci'][1], 2)}]")
        L.append(f"| {names.get(i, i)} | {fr['yes']} / {fr['partly']} / {fr['points']} | "
                 f"{_f(fr['share'], 2)} [{_f(ci[0], 2)}, {_f(ci[1], 2)}] | {robustness(fr, fs)} | " + " | ".join(cells) + " |")
    groups = {"robust yes": [], "robust no": [], "hinges": []}
    for i, fr in res["findings"].items():
        r = robustness(fr, fs)
        g = "robust yes" if r.startswith("robust:") else "robust no" if r.startswith("robust no") else "hinges"
        how = r if g == "hinges" else f"yes at {fr['yes']} of {fr['points']}"
        groups[g].append(f"{names.get(i, i)} ({how})")
    L += ["", "**In short** (from the table above, computed): holds at every design point: " +
          ("; ".join(groups["robust yes"]) or "none") + ". Holds at none: " + ("; ".join(groups["robust no"]) or "none") +
          ". Depends on the readings: " + ("; ".join(groups["hinges"]) or "none") + "."]
    L += ["", f"![Morris indices]({figure})", "", "## The base case's numbers", "",
          "μ*, μ (signed) and σ of the base-case ensemble means per unit range of each factor.", "",
          "| output | " + " | ".join(f"`{f}` μ* [95 %] / μ / σ" for f in fs) + " |", "|---|" + "---|" * len(fs)]
    for c, (label, unit) in CONTINUOUS.items():
        cells = []
        for f in fs:
            x = res["continuous"][c][f]
            cells.append("—" if x["mu_star"] is None else
                         f"{_f(x['mu_star'])} [{_f(x['ci'][0])}, {_f(x['ci'][1])}] / {_f(x['mu'])} / {_f(x['sigma'])}")
        L.append(f"| {label} [{unit}] | " + " | ".join(cells) + " |")
    L += ["", "## Every design point", "",
          "| " + " | ".join(f"`{f}`" for f in fs) + " | runs | E_kr base [J] | η base [%] | broken base [%] | yes |",
          "|" + "---|" * (len(fs) + 5)]
    for k, o in sorted(res["outputs"].items()):
        y = o["y"]
        yes = ", ".join(i for i, h in o["holds"].items() if h) or "none"
        L.append("| " + " | ".join(f"{o['values'][f]:g}" for f in fs) + f" | {o['runs']} | {_f(y['E_kr'])} | "
                 f"{_f(100 * y['eta'] if y['eta'] is not None else None)} | "
                 f"{_f(100 * y['broken_fraction'] if y['broken_fraction'] is not None else None)} | {yes} |")
    return "\n".join(L) + "\n"


def summary_json(res: Mapping) -> Dict:
    """The small machine-readable result the reproduction page reads: per finding share and robustness."""
    return {"findings": {i: {"share": f["share"], "yes": f["yes"], "points": f["points"],
                             "robustness": robustness(f, res["factors"])} for i, f in res["findings"].items()},
            "factors": res["factors"], "points": res["points_done"]}


def write_page(ctx: Mapping, doc: str, figdir: str) -> str:
    """docs/sensitivity.md, its figure and sensitivity.json beside the figure (all atomic)."""
    from .figures import save
    from .schema import atomic_text
    os.makedirs(figdir, exist_ok=True)
    fig = save(plot(ctx["result"]), os.path.join(figdir, "morris.png"))
    rel = os.path.relpath(fig, os.path.dirname(os.path.abspath(doc)))
    atomic_text(os.path.join(figdir, "sensitivity.json"), json.dumps(summary_json(ctx["result"]), indent=1))
    atomic_text(doc, markdown(ctx, rel))
    return doc
