"""The reproduction study's verdicts (postprocess.reproduction) on hand-made ensembles whose
answers are known: each verdict must follow the numbers, and flip when the numbers do."""
import copy

import pytest

from postprocess import reproduction as R

BASE = dict(R.BASE)
V0 = (1.0, 2.0, 4.0, 5.0, 7.0, 10.0)
SIG = (2e6, 5e6, 10e6, 20e6)


def run(seed, **kw):
    """One run's row as shpbkit.reproduce collects it, with the paper's trends built in:
    E_kr ~ v0^1.5 sigma_r^0.5, eta falling with v0, P1, P2 ~ v0, edges first, failures on jumps."""
    p = dict(BASE, **kw, seed=seed, ks_kn=1.0, reading="paper")
    noise = 1 + 0.01 * ((seed * 7919) % 11 - 5) / 5
    v, s = p["v0"], p["sigma_r"]
    E_i = 0.245 * v ** 2
    E_kr = 0.02 * v ** 1.5 * (s / 1e7) ** 0.5 * noise
    return {"params": p, "E_i": E_i, "E_kr": E_kr, "eta": E_kr / E_i, "P1_max": 6e3 * v * noise,
            "P2_max": 5.9e3 * v * noise, "sigma_max": 1.2e7 * v, "eps_i": v / (2 * 4870) * 0.999,
            "eps_i_expected": v / (2 * 4870), "t_i": 8.3e-5, "t_i_expected": 8.21e-5, "bonds": 216,
            "broken_fraction": 0.6 * noise, "strain_at_sigma_max": 1e-3 * v * noise, "corr_time_centre": -0.2 * noise, "jump_ratio": 1.5 * noise,
            "regime": "faces"}


def table1(make=run, seeds=8):
    rows = [make(s) for s in range(1, seeds + 1)]
    for v in V0:
        if v != BASE["v0"]:
            rows += [make(s, v0=v) for s in range(1, seeds + 1)]
    for sg in SIG:
        if sg != BASE["sigma_r"]:
            rows += [make(s, sigma_r=sg) for s in range(1, seeds + 1)]
    return rows


def by_id(vs):
    """id -> yes / partly / no (every verdict must start with one of them)."""
    from postprocess.findings import word
    return {v["id"]: word(v["verdict"]) for v in vs}


def test_ensembles_group_the_seeds_of_each_row():
    ens = R.ensembles(table1())
    assert len(ens) == 1 + 5 + 3
    assert all(e["runs"] == 8 and e["seeds"] == list(range(1, 9)) for e in ens)
    base = next(e for e in ens if e["v0"] == 5.0 and e["sigma_r"] == 10e6)
    assert base["E_kr_mean"] == pytest.approx(0.02 * 5 ** 1.5, rel=0.01)
    assert base["E_kr_se"] > 0 and base["regime_shares"] == {"faces": 1.0}


def test_the_papers_trends_built_in_give_yes_everywhere_but_where_they_should_not():
    v = by_id(R.verdicts(R.ensembles(table1())))
    assert v["pulses"] == "yes" and v["crushes"] == "yes" and v["edges_first"] == "yes"
    assert v["discontinuity"] == "yes" and v["E_kr_v0"] == "yes" and v["E_kr_sigma_r"] == "yes"
    assert v["P_v0"] == "yes" and v["eta_v0"] == "yes"
    # eta = E_kr/E_i with E_kr ~ sigma_r^0.5 moves by more than the 0.02 allowed: "little" is not true here
    assert v["eta_sigma_r"] == "no"


def test_inverted_trends_give_no():
    def falling(seed, **kw):
        r = run(seed, **kw)
        v, s = r["params"]["v0"], r["params"]["sigma_r"]
        r["E_kr"] = 2.0 / v / (s / 1e7)          # falls with v0 and with sigma_r
        r["eta"] = r["E_kr"] / r["E_i"] * v ** 3  # rises with v0
        r["P1_max"] = r["P2_max"] = 1e5 / v
        r["corr_time_centre"], r["jump_ratio"], r["broken_fraction"] = 0.3, 0.7, 0.0
        return r
    v = by_id(R.verdicts(R.ensembles(table1(falling))))
    for k in ("E_kr_v0", "E_kr_sigma_r", "eta_v0", "P_v0", "crushes", "edges_first", "discontinuity"):
        assert v[k] == "no", k


def test_noise_larger_than_the_effect_is_not_a_finding():
    # edges first by a mean of -0.01 with a standard error of ~0.03: the mean points the paper's way only
    def noisy(seed, **kw):
        r = run(seed, **kw)
        r["corr_time_centre"] = -0.01 + 0.04 * (seed - 4.5)
        return r
    v = by_id(R.verdicts(R.ensembles(table1(noisy))))
    assert v["edges_first"] == "partly"

    # two outcomes, half the seeds each: no mean is judged, the verdict says bimodal
    def split(seed, **kw):
        r = run(seed, **kw)
        r["corr_time_centre"] = -0.01 + (0.3 if seed % 2 else -0.3)
        return r
    vs = {v["id"]: v["verdict"] for v in R.verdicts(R.ensembles(table1(split)))}
    assert vs["edges_first"].startswith("partly: bimodal")


def test_significance_rule():
    assert R.significance(-0.3, 0.1, 0.0, "below") == "yes"
    assert R.significance(-0.15, 0.1, 0.0, "below").startswith("partly")
    assert R.significance(0.1, 0.01, 0.0, "below") == "no"
    assert R.significance(1.5, 0.2, 1.0, "above") == "yes"
    assert R.significance(None, None, 1.0, "above").startswith("no")
    assert R.crush_verdict(0.6, 0.02) == "yes" and R.crush_verdict(0.0, 0.0).startswith("no")
    assert R.crush_verdict(0.03, 0.01).startswith("no")      # 3 % of bonds, not 2 SE above the 2 % line


def test_regime_cells_take_the_dominant_regime():
    rows = []
    for seed, reg in zip(range(1, 5), ("front", "front", "faces", "front")):
        r = run(seed, sigma_r=0.5e6)
        r["regime"] = reg
        r["params"]["ks_kn"] = 0.5
        rows.append(r)
    cells = R.regime_cells(R.ensembles(rows))
    assert len(cells) == 1
    c = cells[0]
    assert c["regime"] == "front" and c["shares"] == {"front": 0.75, "faces": 0.25}
    assert c["sigma_r_over_v0"] == pytest.approx(0.5e6 / 5.0) and c["ks_kn"] == 0.5


def test_markdown_states_every_verdict_and_the_unreproduced_findings():
    ens = R.ensembles(table1())
    bad = copy.deepcopy(ens)
    vs, vb = R.verdicts(ens), R.verdicts(bad)
    vb = [dict(x, verdict="no") for x in vb]
    ctx = {"command": "./shpb reproduce", "kit_version": "abc", "engine": "yade", "seeds": 8, "map_seeds": 4,
           "wall": 10.0, "jobs": 2, "runs": 100, "cells": [], "figures": {},
           "readings": {"paper": {"doc": "d1", "ens": ens, "verdicts": vs},
                        "kit": {"doc": "d2", "ens": bad, "verdicts": vb}}}
    md = R.markdown(ctx)
    for v in vs:
        assert v["finding"] in md
    # the one finding that neither reading reproduces here is named as such
    line = next(ln for ln in md.splitlines() if ln.startswith("Findings that no text-supported reading"))
    assert "sigma_r changes eta little" in line and "E_kr grows with v0" not in line


# ------------------------------------------------------------------------------------------------
# issue 17: the defects of the verdicts at 031a92a, each on a synthetic ensemble
# ------------------------------------------------------------------------------------------------
def _intact(seed, **kw):
    """The 'kit' reading's intact specimen: nothing breaks, E_kr ∝ v0² (elastic), η drifts by ~1 %."""
    r = run(seed, **kw)
    v = r["params"]["v0"]
    r.update(E_kr=0.000431 * v * v * (1 - 0.001 * v), broken_fraction=0.0, corr_time_centre=None, jump_ratio=None,
             regime="intact")
    r["eta"] = r["E_kr"] / r["E_i"]
    return r


def test_an_intact_specimens_energy_is_no_crushing_finding():
    """Old code: 'yes' for E_kr grows with v0 and 'formally only' for η on an intact specimen."""
    vs = {v["id"]: v["verdict"] for v in R.verdicts(R.ensembles(table1(_intact)))}
    from postprocess.findings import word
    for k in ("E_kr_v0", "eta_v0", "E_kr_sigma_r", "crushes", "edges_first"):
        assert word(vs[k]) == "no", (k, vs[k])
    assert "intact" in vs["E_kr_v0"]


def test_every_verdict_is_yes_partly_or_no_and_the_list_names_every_finding_without_a_yes():
    """Old code: 'formally only' / 'bimodal' verdicts, and a list that needed every reading to say
    exactly 'no', so a finding one reading called 'formally only' was silently dropped."""
    from postprocess.findings import word

    def etaflat(seed, **kw):   # crushes, but η falls by < 10 % of itself: partly
        r = run(seed, **kw)
        r["eta"] = 0.06 * (1 - 0.005 * r["params"]["v0"]) * (1 + 0.0005 * (seed - 4.5))
        return r
    paper = R.verdicts(R.ensembles(table1(etaflat)))
    kit = R.verdicts(R.ensembles(table1(_intact)))
    for v in paper + kit:
        word(v["verdict"])
    assert word(next(v for v in paper if v["id"] == "eta_v0")["verdict"]) == "partly"
    none = R.unreproduced({"paper": {"verdicts": paper}, "kit": {"verdicts": kit}})
    assert "eta_v0" in none and "E_kr_v0" not in none and "pulses" not in none
    ctx = {"command": "./shpb reproduce", "kit_version": "abc", "engine": "yade", "seeds": 8, "map_seeds": 4,
           "wall": 10.0, "jobs": 2, "runs": 100, "cells": [], "figures": {},
           "readings": {"paper": {"doc": "d1", "ens": R.ensembles(table1(etaflat)), "verdicts": paper},
                        "kit": {"doc": "d2", "ens": R.ensembles(table1(_intact)), "verdicts": kit}}}
    line = next(ln for ln in R.markdown(ctx).splitlines() if ln.startswith("Findings that no text-supported"))
    assert "eta is higher at lower velocities" in line


def test_bimodal_base_case_is_partly_and_said():
    """Old code: the verdict 'bimodal', which is none of yes / partly / no."""
    def split(seed, **kw):
        r = run(seed, **kw)
        if not kw:
            r["broken_fraction"] = 0.9 if seed % 2 else 0.05
        return r
    vs = {v["id"]: v["verdict"] for v in R.verdicts(R.ensembles(table1(split)))}
    assert vs["crushes"].startswith("partly: bimodal")


def test_inverted_P2_in_the_ensembles_is_no():
    def inv(seed, **kw):
        r = run(seed, **kw)
        r["P2_max"] = 1e5 / r["params"]["v0"]
        return r
    vs = {v["id"]: v["verdict"] for v in R.verdicts(R.ensembles(table1(inv)))}
    assert vs["P_v0"].startswith("no") and "P2" in vs["P_v0"]


def test_deformation_finding_is_judged():
    v = by_id(R.verdicts(R.ensembles(table1())))
    assert v["deformation_v0"] == "yes"

    def shrink(seed, **kw):
        r = run(seed, **kw)
        r["strain_at_sigma_max"] = 1e-2 / r["params"]["v0"]
        return r
    assert by_id(R.verdicts(R.ensembles(table1(shrink))))["deformation_v0"] == "no"
