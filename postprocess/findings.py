"""The paper's findings against a sweep: trend classes, rank correlation, verdicts (pure functions).

Everything here works on plain Python numbers: a *series* is a list of x values and a list of y
values (``None`` = not available), a *row* is a dict of numbers as in ``sweep.json``'s ``runs``
(keys = parameters and summary keys, SI units).  Nothing reads or writes a file, nothing draws,
nothing depends on the kit's engines.  :func:`findings_markdown` renders the findings page
(``./shpb sweep --doc FILE.md``) from a ``sweep.json`` dict; the rest are its building blocks, each tested on its
own (tests/test_findings.py).

Uncertainties.  Wherever a function takes ``y`` it also takes an optional ``se`` of the same
length: the standard error of each ``y`` (``None`` entries = unknown, counted 0).  A row may carry
``KEY_se`` beside ``KEY`` (e.g. ``E_kr_se`` for an ensemble mean of E_kr); :func:`column` returns
both.  A step between two neighbours counts as up or down only when it exceeds ``z`` combined
standard errors of its own two ends (default z = 2), so that noise is not called a trend, and a
relative floor of ``TREND_REL`` times the larger of its own two |y| (never of the whole series: a
0.25 mJ -> 1 mJ step is a step even when the series ends at 2.7 J).

Trend classes (:func:`trend`): ``increasing`` / ``decreasing`` (every step up / down),
``constant`` (no step counts), ``non-decreasing (k of m steps up, the others equal)``,
``non-increasing (...)``, ``mixed (k of m steps up, j down)``, ``n/a`` (fewer than two values).
:func:`trend_word` gives the class without its parenthesis.

Verdicts are ``yes`` (the numbers show the finding), ``partly: <what holds>`` or ``no: <why>``,
nothing else (:func:`word` reads the first word).  Trends are judged step by step, each step
against its own standard errors (:func:`steps`); a crushing finding (E_kr, η) is judged on the
points where the specimen crushes (:func:`crushes`: broken fraction >= 2 % of the bonds) and states
that regime (:func:`judge_trend`).
"""
from __future__ import annotations

import math
import os
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

Number = Optional[float]

# the paper's findings need a real change: a relative fall of eta smaller than this is "formally only"
ETA_FALL_MIN = 0.1
# "changes eta little": spread of eta [percentage points / 100] below which sigma_r leaves eta alone
ETA_SPREAD_MAX = 0.02
# the base case's pulses: plateau and duration within this share of v0/(2 c0) and 2 l0/c0
PULSE_TOLERANCE = 0.05
TREND_REL = 1e-3
TREND_Z = 2.0


# ------------------------------------------------------------------------------------------------
# statistics
# ------------------------------------------------------------------------------------------------
from .stats import ranks, spearman  # noqa: E402,F401  (rank statistics: postprocess/stats.py)


# ------------------------------------------------------------------------------------------------
# series
# ------------------------------------------------------------------------------------------------
def _pairs(x, y, se):
    se = list(se) if se is not None else [None] * len(y)
    if not (len(x) == len(y) == len(se)):
        raise ValueError(f"series of unequal length: x {len(x)}, y {len(y)}, se {len(se)}")
    pts = [(a, b, s) for a, b, s in zip(x, y, se) if b is not None and math.isfinite(b)]
    return sorted(pts, key=lambda p: p[0])


def steps(x: Sequence[float], y: Sequence[Number], se: Optional[Sequence[Number]] = None,
          rel: float = TREND_REL, z: float = TREND_Z) -> List[int]:
    """+1, -1 or 0 for each step between neighbours of the series sorted by x (``None`` values
    dropped).  Each step is judged on its own: it counts when it exceeds ``z`` combined standard
    errors of its two ends, sqrt(se1^2 + se2^2), and ``rel`` times the larger of its two |y| (the
    floor for runs without a standard error: bitwise-equal intact runs are equal, a 0.25 mJ -> 1 mJ
    step is a step however large the series' last value is)."""
    pts = _pairs(x, y, se)
    if len(pts) < 2:
        return []
    out = []
    for (_, y1, s1), (_, y2, s2) in zip(pts, pts[1:]):
        t = max(rel * max(abs(y1), abs(y2)), z * math.sqrt((s1 or 0.0) ** 2 + (s2 or 0.0) ** 2))
        d = y2 - y1
        out.append(1 if d > t else -1 if d < -t else 0)
    return out


def trend(x: Sequence[float], y: Sequence[Number], se: Optional[Sequence[Number]] = None,
          rel: float = TREND_REL, z: float = TREND_Z) -> str:
    """The trend class of y against x (module docstring)."""
    d = steps(x, y, se, rel, z)
    if not d:
        return "n/a"
    up, down = d.count(1), d.count(-1)
    if up == len(d):
        return "increasing"
    if down == len(d):
        return "decreasing"
    if up == down == 0:
        return "constant"
    if down == 0:
        return f"non-decreasing ({up} of {len(d)} steps up, the others equal)"
    if up == 0:
        return f"non-increasing ({down} of {len(d)} steps down, the others equal)"
    return f"mixed ({up} of {len(d)} steps up, {down} down)"


def trend_word(t: str) -> str:
    """The class of a :func:`trend` string without its parenthesis."""
    return t.split(" (", 1)[0]


VERDICT_WORDS = ("yes", "partly", "no")


def word(verdict: str) -> str:
    """'yes', 'partly' or 'no': the first word of a verdict (markdown emphasis and punctuation dropped)."""
    w = verdict.strip().lstrip("*").split(None, 1)[0].rstrip("*:,;—") if verdict and verdict.strip() else ""
    if w not in VERDICT_WORDS:
        raise ValueError(f"verdict {verdict!r} does not start with yes, partly or no")
    return w


def _has_down(t: str) -> bool:
    return trend_word(t) in ("decreasing", "non-increasing", "mixed")


def grows(t: str) -> str:
    """Verdict on "y grows with x" from a :func:`trend` class: yes (increasing), partly (some steps
    up, none down: stated), else no (stated)."""
    w = trend_word(t)
    if w == "increasing":
        return "yes"
    if w == "non-decreasing":
        return f"partly: {t.split(' (', 1)[1].rstrip(')')}, none down"
    return f"no: {t}"


def rel_change(y: Sequence[Number]) -> Optional[float]:
    """(max - min) / max |y| over the known values; None for fewer than two or all zero."""
    ys = [v for v in y if v is not None and math.isfinite(v)]
    if len(ys) < 2 or not max(abs(v) for v in ys):
        return None
    return (max(ys) - min(ys)) / max(abs(v) for v in ys)


def spread(y: Sequence[Number]) -> Optional[float]:
    """max - min over the known values (None if there are none)."""
    ys = [v for v in y if v is not None and math.isfinite(v)]
    return (max(ys) - min(ys)) if ys else None


def falls_verdict(t: str, change: Optional[float], minimum: float = ETA_FALL_MIN) -> str:
    """Verdict on "y is higher at lower x" from a trend class: yes when it decreases at every step by
    at least ``minimum`` of itself overall, partly (stated) when it decreases by less or only at some
    steps with none up, no otherwise."""
    w = trend_word(t)
    if w == "decreasing":
        if change is not None and change >= minimum:
            return "yes"
        return (f"partly: falls at every step, but by only {100 * (change or 0.0):.2g} % of itself over the "
                f"range (less than {100 * minimum:g} %)")
    if w == "non-increasing":
        return f"partly: {t.split(' (', 1)[1].rstrip(')')}, none up"
    return f"no: {t}"


def both_grow(t1: str, t2: str, names=("P1", "P2")) -> str:
    """Verdict on "P1 and P2 grow": yes if both increase at every step; partly if neither has a step
    down and at least one has a step up (stated); no if either falls anywhere (stated: an inverted
    trend of one of them is no half-success)."""
    w = (trend_word(t1), trend_word(t2))
    if w == ("increasing", "increasing"):
        return "yes"
    down = [n for n, t in zip(names, (t1, t2)) if _has_down(t)]
    if down:
        return "no: " + "; ".join(f"{n} {t}" for n, t in zip(names, (t1, t2)) if n in down)
    if any(x in ("increasing", "non-decreasing") for x in w):
        return "partly: " + "; ".join(f"{n} {t}" for n, t in zip(names, (t1, t2)))
    return f"no: {names[0]} {t1}; {names[1]} {t2}"


def little_change(s: Optional[float], limit: float = ETA_SPREAD_MAX) -> str:
    """Verdict on "changes y little": yes if the spread is known and below ``limit``."""
    if s is None:
        return "no: the spread is not known"
    return "yes" if s < limit else f"no: spread {s:.3g} (little: below {limit:g})"


def pulse_verdict(ratio_eps: Optional[float], ratio_t: Optional[float], tol: float = PULSE_TOLERANCE) -> str:
    """Verdict on "the pulses look like a Hopkinson bar's": yes if the plateau and the duration are
    both within ``tol`` of their closed forms, else partly (stating which holds)."""
    ok = [r is not None and abs(r - 1.0) < tol for r in (ratio_eps, ratio_t)]
    if all(ok):
        return "yes"
    held = [n for n, o in zip(("plateau", "duration"), ok) if o]
    return (f"partly: {' and '.join(held) if held else 'neither plateau nor duration'} within "
            f"{100 * tol:g} % of the closed form; the pulses are square bar pulses")


def edges_first_verdict(corr: Sequence[Number]) -> Tuple[str, int, int]:
    """Verdict on "fracture runs from the edges inwards" from each fracturing run's edges-first
    correlation (postprocess.metrics; negative = edges first): (verdict, runs with a negative
    correlation, runs with a correlation)."""
    c = [v for v in corr if v is not None]
    inwards = sum(v < 0 for v in c)
    verdict = "yes" if c and inwards == len(c) else \
        f"partly: {inwards} of {len(c)} runs break edges first" if inwards else "no"
    return verdict, inwards, len(c)


def _xs(x: float, scale: float) -> str:
    return f"{x * scale:g}"


def judge_trend(x: Sequence[float], y: Sequence[Number], se: Optional[Sequence[Number]] = None,
                direction: int = 1, crushes: Optional[Sequence[Optional[bool]]] = None,
                bimodal: Optional[Sequence[bool]] = None, xname: str = "x", xscale: float = 1.0,
                xunit: str = "", what: str = "y", z: float = TREND_Z) -> Dict[str, str]:
    """The verdict on "``what`` rises (``direction`` +1) / falls (-1) with x", judged step by step
    against each step's own standard errors (:func:`steps`).

    ``crushes``: per point, whether the specimen crushes (:func:`crushes`); when given, the finding
    is a crushing finding and only the crushing points are judged (an intact specimen's energy is
    elastic, kinetic and face friction, not crushing); the verdict then states the regime it holds
    in.  ``bimodal``: per point, the ensemble splits into two outcomes (its y is None): such points
    are left out and the verdict is at most 'partly', saying so.

    Returns {'verdict', 'word', 'all' (the trend over every point), 'judged' (the trend over the
    judged points), 'regime' (where it holds, or '')}."""
    n = len(x)
    crushes = list(crushes) if crushes is not None else None
    bim = list(bimodal) if bimodal is not None else [False] * n
    se = list(se) if se is not None else [None] * n
    up, down = ("rises", "falls") if direction > 0 else ("falls", "rises")
    unit = f" {xunit}" if xunit else ""
    full = trend(x, y, se, z=z)

    def rng(xs):
        xs = sorted(xs)
        return f"{xname} = {_xs(xs[0], xscale)}–{_xs(xs[-1], xscale)}{unit}" if len(xs) > 1 else \
            f"{xname} = {_xs(xs[0], xscale)}{unit}"
    idx = list(range(n))
    notes = []
    if crushes is not None:
        intact = [i for i in idx if crushes[i] is False]
        idx = [i for i in idx if crushes[i]]
        if intact:
            notes.append(f"intact at {xname} = {', '.join(_xs(x[i], xscale) for i in sorted(intact, key=lambda i: x[i]))}"
                         f"{unit} (not judged: no crushing)")
        if not idx:
            return {"verdict": f"no: the specimen stays intact at every {xname}; an intact specimen's {what} is no "
                               f"crushing finding", "word": "no", "all": full, "judged": "n/a", "regime": ""}
    bi = [i for i in idx if bim[i] or y[i] is None]
    idx = [i for i in idx if i not in bi]
    if bi:
        notes.append(f"{', '.join(_xs(x[i], xscale) for i in bi)}{unit}: bimodal or unknown, not judged")
    idx.sort(key=lambda i: x[i])
    if len(idx) < 2:
        where = rng([x[i] for i in idx]) if idx else "no value"
        return {"verdict": f"no: only one value to judge ({where}{'; ' + '; '.join(notes) if notes else ''})",
                "word": "no", "all": full, "judged": "n/a", "regime": ""}
    xs, ys, ss = [x[i] for i in idx], [y[i] for i in idx], [se[i] for i in idx]
    d = [direction * v for v in steps(xs, ys, ss, z=z)]
    judged = trend(xs, ys, ss, z=z)
    tail = ("; " + "; ".join(notes)) if notes else ""
    regime = ""
    if all(v == 1 for v in d):
        restricted = crushes is not None and len(idx) < n
        regime = rng(xs) if restricted or bi else ""
        if bi:
            verdict = f"partly: {what} {up} at every step over {rng(xs)} (each step > {z:g} SE){tail}"
            w = "partly"
        elif restricted:
            verdict = f"yes where the specimen crushes ({rng(xs)}): {what} {up} at every step (each > {z:g} SE){tail}"
            w = "yes"
        else:
            verdict, w = "yes", "yes"
    elif -1 not in d and 1 in d:
        verdict = (f"partly: {d.count(1)} of {len(d)} steps {'up' if direction > 0 else 'down'} "
                   f"(> {z:g} SE), the others within the noise, none the other way ({rng(xs)}){tail}")
        w = "partly"
    else:
        # the longest stretch of consecutive steps the finding's way
        best, cur, start, bstart = 0, 0, 0, 0
        for k, v in enumerate(d):
            if v == 1:
                if cur == 0:
                    start = k
                cur += 1
                if cur > best:
                    best, bstart = cur, start
            else:
                cur = 0
        if best and (best >= 2 or 2 * best >= len(d)) and best * 2 >= d.count(-1):
            a, b = xs[bstart], xs[bstart + best]
            others = [k for k in range(len(d)) if not bstart <= k < bstart + best and d[k] == -1]
            against = ", ".join(f"{_xs(xs[k], xscale)} → {_xs(xs[k + 1], xscale)}" for k in others)
            regime = f"{xname} = {_xs(a, xscale)}–{_xs(b, xscale)}{unit}"
            verdict = (f"partly: {what} {up} at every step over {regime} (each > {z:g} SE) but {down} over "
                       f"{xname} = {against}{unit}{tail}")
            w = "partly"
        else:
            verdict, w = f"no: {judged}{tail}", "no"
    return {"verdict": verdict, "word": w, "all": full, "judged": judged, "regime": regime}


def crushes(broken_fraction: Number, bimodal: bool = False, shares: Optional[Mapping] = None) -> Optional[bool]:
    """Whether a run or an ensemble crushes: its (mean) broken fraction is at least
    postprocess.metrics.CRUSH_BELOW (2 % of the bonds, the regime classifier's 'intact' line).  A
    bimodal ensemble crushes when most of its runs are not intact (``shares``: the regime shares);
    None when unknown."""
    from .metrics import CRUSH_BELOW
    if bimodal:
        if shares:
            return (1.0 - float(shares.get("intact", 0.0))) > 0.5
        return None
    if broken_fraction is None:
        return None
    return broken_fraction >= CRUSH_BELOW


# ------------------------------------------------------------------------------------------------
# rows of a one-at-a-time table
# ------------------------------------------------------------------------------------------------
def column(rows: Sequence[Mapping], key: str) -> Tuple[List[Number], Optional[List[Number]]]:
    """(values, standard errors or None) of ``key`` over ``rows`` (``KEY_se`` when present)."""
    vals = [r.get(key) for r in rows]
    se = [r.get(key + "_se") for r in rows]
    return vals, (se if any(v is not None for v in se) else None)


def series_rows(rows: Sequence[Mapping], key: str, swept: Sequence[str], reference: Mapping) -> List[Mapping]:
    """Rows where only ``key`` differs from the reference (every other swept parameter at its
    reference value), sorted by ``key``."""
    s = [r for r in rows if all(r.get(k) == reference.get(k) for k in swept if k != key)]
    return sorted(s, key=lambda r: r[key])


def base_row(rows: Sequence[Mapping], swept: Sequence[str], reference: Mapping) -> Optional[Mapping]:
    """The first row at the reference value of every swept parameter (None if there is none)."""
    return next((r for r in rows if all(r.get(k) == reference.get(k) for k in swept)), None)


def _g(v, scale=1.0, digits=3):
    return "—" if v is None else f"{v * scale:.{digits}g}"


def _base_fracture_verdict(base: Mapping) -> str:
    if base.get("broken_total"):
        return "yes"
    u = base.get("bond_utilisation_max")
    why = (f"the largest bond utilisation of the failure criterion at the snapshots is {_g(u, 1, 2)} "
           f"in this run" if u is not None else "the run's largest bond utilisation was not recorded")
    return f"**no** — the base case stays intact ({why})"


def findings(doc: Mapping) -> List[Dict]:
    """The paper's findings (docs/model.md, "Table I and what the paper shows") against a sweep summary (``sweep.json`` as a dict):
    a list of {"finding", "numbers", "verdict"} (strings), in the page's order.  A row that shares
    its run with an earlier row (``same_run_as``) is counted once."""
    runs = [r for r in doc["runs"] if r.get("status") in ("ran", "skipped") and r.get("same_run_as") is None]
    keys = list(doc.get("swept") or [])
    ref = doc.get("reference") or {}
    out: List[Dict] = []

    def add(finding, numbers, verdict):
        out.append({"finding": finding, "numbers": numbers, "verdict": verdict})

    base = base_row(runs, keys, ref)
    if base:
        def ratio(k):
            return base[k] / base[k + "_expected"] if base.get(k) is not None and base.get(k + "_expected") else None
        re_, rt = ratio("eps_i"), ratio("t_i")
        add("The pulses look like those of a real Hopkinson bar (Fig. 5a)",
            f"base case: incident plateau ε_i = {_g(base.get('eps_i'), 1, 4)} = {_g(re_, 1, 4)} × v0/(2c0); "
            f"duration t_i = {_g(base.get('t_i'), 1e6)} µs = {_g(rt, 1, 4)} × 2l0/c0; reflected and transmitted "
            f"pulses carry E_r = {_g(base.get('E_r'))} J and E_t = {_g(base.get('E_t'))} J of E_i = "
            f"{_g(base.get('E_i'))} J",
            f"{pulse_verdict(re_, rt)} (square incident pulse of the right height and length; the chain's "
            f"ripple is visible)")
        add("The base case (v0 = 5 m/s, σ_r = 10 MPa, μ = 0.3, n = 8) fractures (Fig. 5c: growing number of "
            "broken contacts)",
            f"base case: {base.get('broken_tensile')} tensile + {base.get('broken_shear')} shear failures of "
            f"{base.get('bonds')} bonds; peak specimen stress σ_max = {_g(base.get('sigma_max'), 1e-6)} MPa "
            f"(compressive)", _base_fracture_verdict(base))
    frac = [r for r in runs if r.get("broken_total")]
    if frac:
        from .metrics import EDGES_FIRST, METRICS
        corr = [r for r in frac if r.get(EDGES_FIRST) is not None]
        verdict, inwards, n = edges_first_verdict([r[EDGES_FIRST] for r in corr])
        txt = "; ".join(f"{r['description']}: {int(r['broken_total'])} broken, ρ = {_g(r[EDGES_FIRST])}, "
                        f"edge closeness {_g(r.get('failure_edge_distance_first'))} → "
                        f"{_g(r.get('failure_edge_distance_last'))}" for r in corr) or \
            ", ".join(f"{r['description']}: {r['broken_total']} broken" for r in frac)
        add("Fracture runs from the specimen edges towards its centre, localised on lines of velocity "
            "discontinuity (Fig. 5c, d)",
            f"runs that fracture: {len(frac)} of {len(runs)} — {txt}. ρ ({EDGES_FIRST}): "
            f"{METRICS[EDGES_FIRST].meaning}",
            f"{verdict} ({inwards} of {n} fracturing runs with ≥ 3 failures break edges first); the "
            f"velocity-discontinuity lines are judged on the reproduction page (jump_ratio)")
    else:
        add("Fracture runs from the specimen edges towards its centre", "no run fractures",
            "no: no run fractures, nothing to judge")

    def crush_of(r):
        bf = r.get("broken_fraction")
        if bf is None and r.get("bonds"):
            bf = (r.get("broken_total") or 0) / r["bonds"]
        return crushes(bf)

    def judged(s, key, k, direction, what, scale, unit, crush=True):
        x = [r[key] for r in s]
        y, se = column(s, k)
        return judge_trend(x, y, se, direction, [crush_of(r) for r in s] if crush else None,
                           xname=key.replace("sigma_r", "σ_r"), xscale=scale, xunit=unit, what=what)
    if "v0" in keys:
        s = series_rows(runs, "v0", keys, ref)
        v = [r["v0"] for r in s]
        (E, Ese), (eta, etase) = column(s, "E_kr"), column(s, "eta")
        jE = judged(s, "v0", "E_kr", 1, "E_kr", 1.0, "m/s")
        add("E_kr grows with v0 (Fig. 6a)",
            f"v0 = {', '.join(f'{x:g}' for x in v)} m/s: E_kr = {', '.join(_g(x) for x in E)} J (all runs: "
            f"{jE['all']})", jE["verdict"])
        jeta = judged(s, "v0", "eta", -1, "η", 1.0, "m/s")
        verdict = jeta["verdict"]
        if jeta["word"] == "yes":   # a fall by less than ETA_FALL_MIN of itself is only partly the paper's claim
            cr = [r for r in s if crush_of(r)]
            rc = rel_change([r.get("eta") for r in cr])
            if rc is not None and rc < ETA_FALL_MIN:
                verdict = f"partly: η falls at every step but by only {100 * rc:.2g} % of itself ({verdict})"
        add("η is higher at lower velocities (Fig. 6a)",
            f"η = {', '.join(_g(x, 100, 4) for x in eta)} % (all runs: {jeta['all']})", verdict)
        (P1, P1se), (P2, P2se) = column(s, "P1_max"), column(s, "P2_max")
        t1, t2 = trend(v, P1, P1se), trend(v, P2, P2se)
        add("P1 and P2 grow with v0 (Fig. 7)",
            f"P1_max = {', '.join(_g(x, 1e-3) for x in P1)} kN ({t1}); P2_max = "
            f"{', '.join(_g(x, 1e-3) for x in P2)} kN ({t2})", both_grow(t1, t2))
        if any(r.get("strain_at_sigma_max") is not None for r in s):
            jd = judged(s, "v0", "strain_at_sigma_max", 1, "the strain at σ_max", 1.0, "m/s", crush=False)
            add("The specimen's deformation grows with the limit strengths it reaches (Fig. 7; here as v0 "
                "raises σ_max)",
                f"strain at σ_max = {', '.join(_g(r.get('strain_at_sigma_max'), 1, 3) for r in s)} for σ_max = "
                f"{', '.join(_g(r.get('sigma_max'), 1e-6) for r in s)} MPa", jd["verdict"])
    if "sigma_r" in keys:
        s = series_rows(runs, "sigma_r", keys, ref)
        sr = [r["sigma_r"] for r in s]
        (E, Ese), (eta, _) = column(s, "E_kr"), column(s, "eta")
        jE = judged(s, "sigma_r", "E_kr", 1, "E_kr", 1e-6, "MPa")
        add("A higher σ_r needs more crushing energy (Fig. 6b)",
            f"σ_r = {', '.join(f'{x / 1e6:g}' for x in sr)} MPa: E_kr = {', '.join(_g(x) for x in E)} J (all runs: "
            f"{jE['all']})", jE["verdict"])
        cr = [r for r in s if crush_of(r)]
        sp = spread([r.get("eta") for r in cr])
        add("… but changes η little (Fig. 6b)",
            f"η = {', '.join(_g(x, 100) for x in eta)} % (spread over the crushing runs {_g(sp, 100)} percentage "
            f"points)", little_change(sp) if len(cr) >= 2 else "no: fewer than two runs crush")
        if any(r.get("strain_at_sigma_max") is not None for r in s):
            jd = judged(s, "sigma_r", "strain_at_sigma_max", 1, "the strain at σ_max", 1e-6, "MPa", crush=False)
            add("The specimen's deformation grows with the limit strength σ_r (Fig. 7)",
                f"strain at σ_max = {', '.join(_g(r.get('strain_at_sigma_max'), 1, 3) for r in s)}", jd["verdict"])
    return out


def findings_markdown(doc: Mapping, command: str = "", table_path: Optional[str] = None) -> str:
    """The findings page (``--doc``) from a sweep summary (``sweep.json``): the runs and which of the paper's
    findings (docs/model.md, "Table I and what the paper shows") the kit reproduces, with the sweep's own numbers.  ``table_path``
    is how the page names the table (default: the table's file name)."""
    runs = [r for r in doc["runs"] if r.get("status") in ("ran", "skipped")]
    keys = list(doc.get("swept") or [])
    ref = doc.get("reference") or {}
    table = table_path or os.path.basename(str(doc.get("table", "")))
    L = ["# Table I on the kit: what the sweep reproduces", "",
         "Generated from the sweep summary by `postprocess.findings.findings_markdown` — do not edit by hand; "
         "regenerate with", "", "```",
         command or "./shpb sweep yade_scripts/table1.table --out results/table1 --doc results/table1/findings.md", "```", "",
         f"Engine {doc.get('engine')}, kit {doc.get('kit_version')}, {len(runs)} of {len(doc['runs'])} runs finished"
         f"{', failed: ' + ', '.join(f['description'] for f in doc['failed']) if doc.get('failed') else ''}. "
         f"This sweep ran {doc.get('ran', '?')} of them in {float(doc.get('wall_s') or 0):.1f} s wall with "
         f"{doc.get('jobs')} jobs on {doc.get('cores', '?')} cores ({doc.get('skipped', 0)} finished before and were "
         f"skipped). Table: `{table}`.",
         "", "E_kr = E_i − (E_r + E_t) from the bar pulses (docs/model.md, 'Wave analysis and energies'); η = E_kr/E_i; P1_max, P2_max are the "
         "peaks of the recorded face contact forces; 'broken' counts bonds broken in tension / in shear "
         "(parabolic criterion, docs/model.md). Units SI unless stated.", "",
         "## The runs", "",
         "| run | v0 [m/s] | σ_r [MPa] | μ | n | λ | E_i [J] | E_kr [J] | η [%] | P1_max [kN] | P2_max [kN] | "
         "σ_max [MPa] | broken (t/s) | first failure [µs] |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        L.append(f"| {r['description']} | {r['v0']:g} | {r['sigma_r'] / 1e6:g} | {r['mu']:g} | {r['n']:g} | "
                 f"{r['lam']:g} | {_g(r.get('E_i'))} | {_g(r.get('E_kr'))} | {_g(r.get('eta'), 100)} | "
                 f"{_g(r.get('P1_max'), 1e-3)} | {_g(r.get('P2_max'), 1e-3)} | {_g(r.get('sigma_max'), 1e-6)} | "
                 f"{r.get('broken_tensile')}/{r.get('broken_shear')} | {_g(r.get('t_first_failure'), 1e6)} |")
    L += ["", "## The paper's findings (docs/model.md) against the sweep", "",
          "| finding (paper) | the sweep's numbers | reproduced? |", "|---|---|---|"]
    L += [f"| {f['finding']} | {f['numbers']} | {f['verdict']} |" for f in findings(doc)]
    frac = [r for r in runs if r.get("broken_total")]
    nofrac = [r["description"] for r in runs if not r.get("broken_total")]
    L += ["", "## Which runs fracture", "",
          "- fracture (at least one bond broken): " + (", ".join(f"{r['description']} ({r['broken_total']})"
                                                                 for r in frac) or "none"),
          f"- intact: {', '.join(nofrac) or 'none'}", ""]
    extra = [k for k in keys if k not in ("v0", "sigma_r")]
    if extra:
        L += ["## Views the paper does not show (μ, n, λ)", "",
              "| parameter | values | E_kr [J] | η [%] | P1_max [kN] | broken |", "|---|---|---|---|---|---|"]
        for k in extra:
            s = series_rows(runs, k, keys, ref)
            L.append(f"| {k} | {', '.join(f'{r[k]:g}' for r in s)} | {', '.join(_g(r.get('E_kr')) for r in s)} | "
                     f"{', '.join(_g(r.get('eta'), 100) for r in s)} | "
                     f"{', '.join(_g(r.get('P1_max'), 1e-3) for r in s)} | "
                     f"{', '.join(str(r.get('broken_total')) for r in s)} |")
        L.append("")
    L += ["## Reading these numbers", "",
          "- In a run that does not fracture, E_kr is not crushing energy: it is what the intact specimen holds "
          "(elastic and kinetic energy, friction at the faces) when the wave windows close, plus the error of "
          "the wave separation; compare `E_kr_internal` and `energy_drift` in `sweep.csv`.",
          "- The kit's lattice is calibrated so that a quasi-static tension test fails at σ_r·F_SA "
          "(docs/calibration.md). Under the bar's compressive pulse the lattice's bonds are loaded well "
          "below that (`bond_utilisation_max` in `sweep.csv`: the largest utilisation of the failure criterion "
          "over the intact bonds at the snapshots, 1 = failure), so fracture needs a low σ_r or no face "
          "friction (μ = 0). Where the base case stays intact (the verdict above says so), the σ_r trend of "
          "E_kr measures the fracture/no-fracture split rather than a smooth growth.",
          "- Figures: `fig6_v0.png` (Fig. 6a), `fig6_sigma_r.png` (Fig. 6b), `fig7_v0.png` (Fig. 7) and "
          "`fig6_*`/`fig7_*` for μ, n, λ in the sweep folder; `./shpb report DIR` puts them on one page.", ""]
    return "\n".join(L)
