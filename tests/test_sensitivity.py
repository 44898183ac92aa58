"""The sensitivity study's design and estimators (shpbkit.sensitivity, postprocess.sensitivity_report)
on functions whose Morris indices are known; no engine runs."""
import pytest

from shpbkit import sensitivity as S
from postprocess import sensitivity_report as SR


def test_morris_design_moves_one_factor_per_step_by_delta():
    d = S.morris_design(6, 5)
    assert len(d) == 6 and all(len(t) == 6 for t in d)
    for t in d:
        moved = []
        for a, b in zip(t, t[1:]):
            diff = [i for i in range(5) if a[i] != b[i]]
            assert len(diff) == 1 and abs(a[diff[0]] - b[diff[0]]) == 2      # Delta = p / 2 levels
            moved.append(diff[0])
            assert all(0 <= x <= 3 for x in b)
        assert sorted(moved) == list(range(5))                                 # each factor once
    assert S.morris_design(6, 5) == d                                          # seeded: reproducible


def _points(r=8):
    return S.design_points(r)


def _unit(p, f):
    lv = S.FACTORS[f]["levels"]
    return (p["values"][f] - lv[0]) / (lv[-1] - lv[0])


def test_indices_of_a_linear_function_are_its_slopes():
    pts = _points()
    fs = list(S.FACTORS)
    outs = {SR._key(p["values"], fs): {"y": 3.0 * _unit(p, "mu_grain") - 1.0 * _unit(p, "ks_kn")} for p in pts}
    ranges = {f: S.FACTORS[f]["levels"] for f in fs}
    ee = SR.elementary_effects(pts, outs, fs, ranges, lambda o: o["y"])
    idx = SR.morris_indices(ee)
    assert idx["mu_grain"]["mu_star"] == pytest.approx(3.0) and idx["mu_grain"]["sigma"] == pytest.approx(0, abs=1e-9)
    assert idx["ks_kn"]["mu"] == pytest.approx(-1.0) and idx["ks_kn"]["mu_star"] == pytest.approx(1.0)
    assert idx["strength_scatter"]["mu_star"] == 0.0
    lo, hi = idx["mu_grain"]["ci"]
    assert lo <= 3.0 <= hi
    assert all(idx[f]["r"] == 8 for f in fs)


def test_an_interaction_shows_in_sigma_and_a_threshold_in_mu_star():
    pts = _points()
    fs = list(S.FACTORS)
    ranges = {f: S.FACTORS[f]["levels"] for f in fs}
    # the finding holds while the grain friction stays below 0.6: only mu_grain decides it
    outs = {SR._key(p["values"], fs): {"y": float(p["values"]["mu_grain"] < 0.6)} for p in pts}
    idx = SR.morris_indices(SR.elementary_effects(pts, outs, fs, ranges, lambda o: o["y"]))
    assert idx["mu_grain"]["mu_star"] > 0.5 and all(idx[f]["mu_star"] == 0 for f in fs if f != "mu_grain")
    outs = {SR._key(p["values"], fs): {"y": _unit(p, "mu_grain") * _unit(p, "bd_strength")} for p in pts}
    idx = SR.morris_indices(SR.elementary_effects(pts, outs, fs, ranges, lambda o: o["y"]))
    assert idx["mu_grain"]["sigma"] > 0.1          # its effect depends on bd_strength


def test_wilson_interval():
    lo, hi = SR.wilson(0, 10)
    assert lo == 0.0 and 0.25 < hi < 0.35
    lo, hi = SR.wilson(10, 10)
    assert hi == 1.0 and 0.65 < lo < 0.75
    assert SR.wilson(0, 0) == (None, None)


def test_robustness_words():
    base = {"points": 10, "partly": 0, "indices": {"a": {"mu_star": 0.0, "ci": (0.0, 0.0)},
                                                   "b": {"mu_star": 0.6, "ci": (0.2, 0.9)}}}
    assert SR.robustness(dict(base, yes=10), ["a", "b"]).startswith("robust")
    assert SR.robustness(dict(base, yes=0), ["a", "b"]).startswith("robust no")
    assert SR.robustness(dict(base, yes=4), ["a", "b"]) == "hinges on b"
    loose = dict(base, yes=4, indices={"a": {"mu_star": 0.0, "ci": (0.0, 0.0)}, "b": {"mu_star": 0.6, "ci": (0.0, 0.9)}})
    assert SR.robustness(loose, ["a", "b"]).startswith("hinges on the readings; this design does not resolve")


def test_the_table_holds_every_point_and_row(tmp_path):
    pts = S.design_points(2)
    p = S.write_table(str(tmp_path / "d.table"), pts, S.ROWS)
    lines = [ln for ln in open(p) if ln.strip() and not ln.startswith("#")]
    assert lines[0].split() == ["description", "v0", "sigma_r"] + list(S.FACTORS)
    assert len(lines) - 1 == len({S.point_name(x["values"]) for x in pts}) * len(S.ROWS)


def test_analyse_end_to_end_finds_the_deciding_reading(tmp_path):
    """Synthetic ensembles at every design point: E_kr grows with v0 only while mu_grain < 0.6.  The
    analysis must find 'E_kr_v0' hinging on mu_grain alone, and write the page, figure and JSON."""
    import json
    import test_reproduction as TR
    pts = S.design_points(4)
    fs = list(S.FACTORS)
    rows = []
    for p in pts:
        for name, v0, sr in S.ROWS:
            for seed in (1, 2, 3):
                r = TR.run(seed, v0=v0, sigma_r=sr)
                r["params"].update(p["values"])
                if p["values"]["mu_grain"] > 0.6:
                    r["E_kr"] = 2.0 / v0
                rows.append(r)
    res = SR.analyse(rows, pts, fs, {f: S.FACTORS[f]["levels"] for f in fs})
    f = res["findings"]["E_kr_v0"]
    assert 0 < f["yes"] < f["points"]
    assert SR.robustness(f, fs) == "hinges on mu_grain"
    assert all(f["indices"][x]["mu_star"] == 0 for x in fs if x != "mu_grain")
    assert res["findings"]["pulses"]["yes"] == res["findings"]["pulses"]["points"]
    ctx = {"command": "./shpb sensitivity --quick", "trajectories": 4, "seeds": 3, "rows": S.ROWS,
           "factors": S.FACTORS, "points": pts, "runs": len(rows), "wall": 1.0, "engine_cpu_s": 60.0, "result": res}
    doc = SR.write_page(ctx, str(tmp_path / "sensitivity.md"), str(tmp_path / "fig"))
    text = open(doc).read()
    assert "hinges on mu_grain" in text and "![Morris indices](fig/morris.png)" in text
    js = json.load(open(tmp_path / "fig" / "sensitivity.json"))
    assert js["findings"]["E_kr_v0"]["robustness"] == "hinges on mu_grain"
