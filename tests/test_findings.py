"""The findings logic (postprocess.findings): rank correlation, trend classes and verdicts, each
against hand-made series whose answer is known, and the findings page from a made-up sweep.

Each test names the wrong implementation it catches."""
import random

import pytest
from scipy import stats

from postprocess import findings as FD


# ------------------------------------------------------------------------------------------------
# Spearman: against scipy (an independent implementation), ties included
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(6))
def test_spearman_equals_scipy_with_ties(seed):
    """Catches: ranks without tie averaging, Pearson on raw values instead of ranks."""
    rnd = random.Random(seed)
    n = rnd.randint(3, 40)
    x = [rnd.choice([0.0, 1.0, 2.0, 3.5, rnd.random()]) for _ in range(n)]
    y = [xi ** 3 + rnd.choice([0.0, 0.0, 5.0, rnd.random()]) for xi in x]
    if len(set(x)) < 2 or len(set(y)) < 2:
        x[0], y[0] = -1.0, -7.0
    ref = stats.spearmanr(x, y).statistic
    assert FD.spearman(x, y) == pytest.approx(ref, abs=1e-12)


def test_spearman_signs_and_limits():
    """Catches: a correlation of the wrong sign; a value for too few or constant data."""
    x = [1.0, 2.0, 3.0, 4.0]
    assert FD.spearman(x, [10.0, 20.0, 25.0, 100.0]) == pytest.approx(1.0, abs=1e-15)
    assert FD.spearman(x, [5.0, 3.0, 2.0, -1.0]) == pytest.approx(-1.0, abs=1e-15)
    assert FD.spearman([1.0, 2.0], [1.0, 2.0]) is None
    assert FD.spearman(x, [3.0] * 4) is None
    assert FD.spearman(x, [1.0, float("nan"), 2.0, 3.0]) is None
    with pytest.raises(ValueError, match="x has 4 values, y has 3"):
        FD.spearman(x, [1.0, 2.0, 3.0])


def test_ranks_average_ties():
    assert FD.ranks([3.0, 1.0, 3.0, 2.0]) == [2.5, 0.0, 2.5, 1.0]


# ------------------------------------------------------------------------------------------------
# trend classes
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("y,want", [
    ([1.0, 2.0, 3.0, 10.0], "increasing"),
    ([10.0, 3.0, 2.0, 1.0], "decreasing"),
    ([5.0, 5.0, 5.0, 5.0], "constant"),
    ([1.0, 2.0, 2.0, 3.0], "non-decreasing (2 of 3 steps up, the others equal)"),
    ([3.0, 2.0, 2.0, 1.0], "non-increasing (2 of 3 steps down, the others equal)"),
    ([1.0, 3.0, 2.0, 4.0], "mixed (2 of 3 steps up, 1 down)"),
    ([1.0], "n/a"),
    ([None, None, 2.0], "n/a"),
])
def test_trend_classes(y, want):
    """Catches: a rising series called "decreasing" (or the reverse), equal steps counted as
    steps, a class for a single value."""
    assert FD.trend([1, 2, 3, 4][:len(y)], y) == want


def test_trend_sorts_by_x_and_drops_missing_values():
    """Catches: a trend read in table order instead of x order; None taken as 0."""
    assert FD.trend([3, 1, 2], [30.0, 10.0, 20.0]) == "increasing"
    assert FD.trend([1, 2, 3, 4], [1.0, None, 3.0, 4.0]) == "increasing"


def test_trend_relative_tolerance():
    """A step below 1e-3 of the largest value is no step (round-off is not a trend); above it is."""
    assert FD.trend([1, 2, 3], [1.0, 1.0 + 5e-4, 1.0 + 5e-4 + 2e-3]) == \
        "non-decreasing (1 of 2 steps up, the others equal)"
    assert FD.trend([1, 2, 3], [1.0, 1.0 + 2e-3, 1.0 + 4e-3]) == "increasing"


def test_trend_with_standard_errors():
    """Steps within 2 combined standard errors do not count: noise is not a trend.  Catches an
    implementation that ignores ``se`` (it would call the noisy series increasing)."""
    x, y = [1, 2, 3], [1.0, 1.1, 1.2]
    assert FD.trend(x, y) == "increasing"
    assert FD.trend(x, y, se=[0.1, 0.1, 0.1]) == "constant"           # 0.1 < 2 * sqrt(2) * 0.1
    assert FD.trend(x, y, se=[0.01, 0.01, 0.01]) == "increasing"      # 0.1 > 2 * sqrt(2) * 0.01
    assert FD.trend(x, y, se=[None, 0.01, None]) == "increasing"
    with pytest.raises(ValueError, match="unequal length"):
        FD.trend(x, y, se=[0.1])


def test_column_returns_standard_errors_when_rows_carry_them():
    rows = [{"E_kr": 1.0, "E_kr_se": 0.1}, {"E_kr": 2.0, "E_kr_se": 0.2}]
    assert FD.column(rows, "E_kr") == ([1.0, 2.0], [0.1, 0.2])
    assert FD.column([{"eta": 0.1}], "eta") == ([0.1], None)


# ------------------------------------------------------------------------------------------------
# verdicts: every one can say no
# ------------------------------------------------------------------------------------------------
def test_grows_verdict():
    """Catches a verdict that is always "yes", and a 'partly' that does not say what holds."""
    W = FD.word
    assert FD.grows("increasing") == "yes"
    v = FD.grows("non-decreasing (1 of 2 steps up, the others equal)")
    assert W(v) == "partly" and "1 of 2 steps up" in v
    for t in ("constant", "decreasing", "mixed (1 of 2 steps up, 1 down)", "non-increasing (1 of 2 steps down, the "
              "others equal)", "n/a"):
        assert W(FD.grows(t)) == "no", t


def test_falls_verdict():
    W = FD.word
    assert FD.falls_verdict("decreasing", 0.3) == "yes"
    assert W(FD.falls_verdict("decreasing", 0.05)) == "partly"
    assert W(FD.falls_verdict("decreasing", None)) == "partly"
    assert W(FD.falls_verdict("increasing", 0.3)) == "no"
    assert W(FD.falls_verdict("constant", 0.0)) == "no"


def test_other_verdicts():
    W = FD.word
    assert FD.both_grow("increasing", "increasing") == "yes"
    assert W(FD.both_grow("increasing", "mixed (1 of 2 steps up, 1 down)")) == "no"
    assert W(FD.both_grow("increasing", "non-decreasing (1 of 2 steps up, the others equal)")) == "partly"
    assert W(FD.both_grow("decreasing", "constant")) == "no"
    assert FD.little_change(0.01) == "yes" and W(FD.little_change(0.05)) == "no" and W(FD.little_change(None)) == "no"
    assert FD.pulse_verdict(1.01, 0.99) == "yes"
    assert W(FD.pulse_verdict(1.2, 1.0)) == "partly" and W(FD.pulse_verdict(None, 1.0)) == "partly"
    assert "duration" in FD.pulse_verdict(1.2, 1.0)
    assert FD.edges_first_verdict([-0.5, -0.2]) == ("yes", 2, 2)
    v, k, n = FD.edges_first_verdict([-0.5, 0.2, None])
    assert W(v) == "partly" and (k, n) == (1, 2)
    assert FD.edges_first_verdict([0.5, 0.2]) == ("no", 0, 2)
    assert FD.edges_first_verdict([]) == ("no", 0, 0)


# ------------------------------------------------------------------------------------------------
# the defects of issue 17, each caught by a synthetic series (each test fails on the code at 031a92a)
# ------------------------------------------------------------------------------------------------
def test_inverted_P2_is_no():
    """P1 rises and P2 falls: an inverted trend is no half-success (the old both_grow said 'partly')."""
    v = [1.0, 2.0, 5.0, 10.0]
    t1 = FD.trend(v, [1e3, 2e3, 5e3, 1e4])
    t2 = FD.trend(v, [9e3, 7e3, 4e3, 1e3])
    assert t1 == "increasing" and t2 == "decreasing"
    out = FD.both_grow(t1, t2)
    assert FD.word(out) == "no" and "P2" in out


def test_rising_series_with_small_early_steps_is_yes():
    """E_kr against v0 under 'paper' (issue 17): rising at every step, the first steps far smaller than
    a thousandth of the last value; the old global tolerance called them 'equal' and said 'partly'."""
    v = [1.0, 2.0, 4.0, 5.0, 7.0, 10.0]
    E = [0.000248, 0.000992, 0.0206, 0.364, 1.15, 2.67]
    se = [0.0, 0.0, 0.0015, 0.021, 0.024, 0.048]
    assert FD.steps(v, E, se) == [1] * 5
    assert FD.trend(v, E, se) == "increasing"
    assert FD.grows(FD.trend(v, E, se)) == "yes"
    # each step against its own SE: a step inside 2 combined SE does not count, whatever the others do
    assert FD.steps([1, 2, 3], [1.0, 1.05, 3.0], [0.03, 0.03, 0.03]) == [0, 1]


def test_intact_artefact_is_no_crushing_finding():
    """An intact elastic specimen: E_kr ∝ v0², η drifts by 1 %; neither is a crushing finding."""
    v = [1.0, 2.0, 4.0, 5.0, 7.0, 10.0]
    E = [0.000431 * x * x for x in v]
    eta = [0.00176, 0.00176, 0.00175, 0.00175, 0.00175, 0.00174]
    intact = [False] * 6
    j = FD.judge_trend(v, E, [0.0] * 6, 1, intact, xname="v0", xunit="m/s", what="E_kr")
    assert j["word"] == "no" and "intact" in j["verdict"]
    j = FD.judge_trend(v, eta, [0.0] * 6, -1, intact, xname="v0", xunit="m/s", what="η")
    assert j["word"] == "no"
    # the same numbers from a crushing specimen are judged
    assert FD.judge_trend(v, E, [0.0] * 6, 1, [True] * 6)["word"] == "yes"
    assert FD.crushes(0.0) is False and FD.crushes(0.6) is True and FD.crushes(None) is None


def test_verdict_across_the_fracture_onset_states_its_regime():
    """E_kr against sigma_r under 'paper' (issue 17): rises over 2-8 MPa where it crushes, falls to the
    onset, intact beyond: 'partly' stating the stretch (old: 'no'); with every crushing step up it is
    'yes where the specimen crushes', and the trend over all runs is kept beside it."""
    s = [2e6, 5e6, 8e6, 10e6, 12e6, 15e6, 20e6]
    E = [0.41, 0.485, 0.533, 0.364, 0.0429, 0.00623, 0.00623]
    se = [0.004, 0.008, 0.0079, 0.021, 0.0017, 0.0, 0.0]
    cr = [True, True, True, True, True, False, False]
    j = FD.judge_trend(s, E, se, 1, cr, xname="σ_r", xscale=1e-6, xunit="MPa", what="E_kr")
    assert j["word"] == "partly" and "2–8 MPa" in j["verdict"] and "intact" in j["verdict"]
    assert j["regime"] == "σ_r = 2–8 MPa"
    # ks/kn = 2: rises over 2-10 MPa where it crushes, intact above
    s2, E2 = [2e6, 5e6, 8e6, 10e6, 20e6], [0.450, 0.529, 0.637, 0.661, 0.0107]
    j = FD.judge_trend(s2, E2, [0.005] * 5, 1, [True] * 4 + [False], xname="σ_r", xscale=1e-6, xunit="MPa",
                       what="E_kr")
    assert j["word"] == "yes" and j["verdict"].startswith("yes where the specimen crushes (σ_r = 2–10 MPa)")
    assert j["all"].startswith("mixed")


def test_bimodal_point_is_left_out_and_said():
    """A bimodal ensemble has no mean: it is not judged and the verdict cannot be a plain 'yes'."""
    v = [4.0, 5.0, 7.0, 10.0]
    j = FD.judge_trend(v, [0.1, 0.3, None, 1.0], [0.01] * 4, 1, [True] * 4, [False, False, True, False],
                       xname="v0", xunit="m/s", what="E_kr")
    assert j["word"] == "partly" and "bimodal" in j["verdict"]
    assert FD.crushes(None, bimodal=True, shares={"faces": 0.75, "intact": 0.25}) is True


def test_word_refuses_other_verdicts():
    for bad in ("formally only", "bimodal", "", "maybe"):
        with pytest.raises(ValueError):
            FD.word(bad)
    assert FD.word("**no** — stays intact") == "no" and FD.word("yes where the specimen crushes") == "yes"


def test_rel_change_and_spread():
    assert FD.rel_change([2.0, 1.0, 4.0]) == pytest.approx(0.75, abs=1e-15)
    assert FD.rel_change([0.0, 0.0]) is None and FD.rel_change([1.0]) is None
    assert FD.spread([0.1, None, 0.4]) == pytest.approx(0.3, abs=1e-15) and FD.spread([None]) is None


# ------------------------------------------------------------------------------------------------
# the findings of a made-up sweep
# ------------------------------------------------------------------------------------------------
BASE = {"v0": 5.0, "sigma_r": 10e6, "mu": 0.3, "n": 8.0, "lam": 0.1}


def row(line, desc, E_kr, eta, P1, broken=0, util=0.3, **params):
    r = dict(BASE, **params)
    r.update(line=line, description=desc, status="ran", same_run_as=None, key=f"k{line}",
             E_i=E_kr / eta, E_r=1.0, E_t=4.0, E_kr=E_kr, eta=eta, P1_max=P1, P2_max=0.99 * P1,
             sigma_max=60e6, eps_i=5.1e-4, eps_i_expected=5.13e-4, t_i=82.9e-6, t_i_expected=82.1e-6,
             broken_total=broken, broken_tensile=broken, broken_shear=0, bonds=216,
             bond_utilisation_max=util, corr_time_centre=-0.4 if broken else None,
             broken_fraction=broken / 216, strain_at_sigma_max=1e-3 * params.get("v0", 5.0),
             failure_edge_distance_first=0.9 if broken else None, failure_edge_distance_last=0.3 if broken else None,
             t_first_failure=2e-4 if broken else None)
    return r


def sweep_doc(E_by_v0, eta_by_v0, util=0.31, broken=30):
    runs = [row(2 + i, f"v0={v}", E, eta, 1e4 * v, broken=broken, util=util, v0=float(v))
            for i, (v, E, eta) in enumerate(zip((2, 5, 7), E_by_v0, eta_by_v0))]
    runs.append(row(9, "sigma_r=2MPa", 0.5, 0.08, 5e4, broken=30, sigma_r=2e6))
    return {"table": "/x/t.table", "engine": "yade", "kit_version": "abc", "jobs": 2, "cores": 2, "wall_s": 1.0,
            "ran": len(runs), "skipped": 0, "swept": ["v0", "sigma_r"], "reference": dict(v0=5.0, sigma_r=10e6),
            "failed": [], "runs": runs}


def verdicts(doc):
    return {f["finding"]: f["verdict"] for f in FD.findings(doc)}


def test_findings_follow_the_numbers():
    """The same page with rising and with falling E_kr: the verdicts change with the data.  Catches
    verdicts that are always "yes" and trend classes with the sign turned round."""
    up = verdicts(sweep_doc([0.1, 0.4, 0.9], [0.3, 0.2, 0.1]))
    down = verdicts(sweep_doc([0.9, 0.4, 0.1], [0.1, 0.2, 0.3]))
    W = FD.word
    k = "E_kr grows with v0 (Fig. 6a)"
    assert W(up[k]) == "yes" and W(down[k]) == "no"
    k = "η is higher at lower velocities (Fig. 6a)"
    assert W(up[k]) == "yes" and W(down[k]) == "no"
    flat = verdicts(sweep_doc([0.1, 0.4, 0.9], [0.2, 0.199, 0.198]))
    assert W(flat[k]) == "partly" and "only" in flat[k]
    k = "A higher σ_r needs more crushing energy (Fig. 6b)"
    assert W(up[k]) == "no"         # sigma_r = 2 MPa has more E_kr than 10 MPa here: E_kr falls with sigma_r
    assert {"yes", "no"} <= {W(x) for x in up.values()}


def test_base_case_verdict_reads_the_stored_utilisation():
    """The intact base case's verdict quotes the utilisation the analysis stored, not a number
    typed into the code; without it, it says so."""
    a = FD.findings(sweep_doc([0.1, 0.4, 0.9], [0.3, 0.2, 0.1], util=0.31, broken=0))
    b = FD.findings(sweep_doc([0.1, 0.4, 0.9], [0.3, 0.2, 0.1], util=0.57, broken=0))
    c = FD.findings(sweep_doc([0.1, 0.4, 0.9], [0.3, 0.2, 0.1], util=None, broken=0))
    pick = [f["verdict"] for f in a if f["finding"].startswith("The base case")][0]
    assert pick.startswith("**no**") and "0.31" in pick
    assert "0.57" in [f["verdict"] for f in b if f["finding"].startswith("The base case")][0]
    assert "not recorded" in [f["verdict"] for f in c if f["finding"].startswith("The base case")][0]


def test_duplicate_rows_counted_once_in_findings_but_listed():
    doc = sweep_doc([0.1, 0.4, 0.9], [0.3, 0.2, 0.1])
    dup = dict(doc["runs"][0], line=20, description="v0=2 again", same_run_as=2)
    doc["runs"].append(dup)
    f = {x["finding"]: x["numbers"] for x in FD.findings(doc)}
    assert f["E_kr grows with v0 (Fig. 6a)"].startswith("v0 = 2, 5, 7 m/s")     # not 2, 2, 5, 7
    md = FD.findings_markdown(doc)
    assert "| v0=2 again |" in md


def test_markdown_page_has_every_finding_row():
    doc = sweep_doc([0.1, 0.4, 0.9], [0.3, 0.2, 0.1])
    md = FD.findings_markdown(doc, command="./shpb sweep t.table --out x")
    for f in FD.findings(doc):
        assert f"| {f['finding']} | {f['numbers']} | {f['verdict']} |" in md
    assert "./shpb sweep t.table --out x" in md and "Table: `t.table`" in md
