"""The stored lattice calibration, re-measured on the engine: axial stiffness and tensile
strength within 2 % of target for the base case, lam = 0.05 and 0.2, sigma_r = 2e6 and 30e6."""
import json
import os
import subprocess

import pytest

from shpbkit import calibration
from shpbkit.calibrate import CHECKS, PAPER_CHECKS
from shpbkit.model import build_model
from shpbkit.params import parse_params
from shpbkit.engines import PYTHON, ROOT, engine_env



@pytest.fixture(scope="module")
def checks(tmp_path_factory, yade_available):
    d = tmp_path_factory.mktemp("cal")
    spec = d / "spec.json"
    spec.write_text(json.dumps({"sets": [], "checks": [dict(c) for c in CHECKS + PAPER_CHECKS]}))
    out = d / "out.json"
    p = subprocess.run([PYTHON, os.path.join(ROOT, "yade_scripts", "calibrate.py"), str(spec), str(out)],
                       env=engine_env("yade"), capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    return json.loads(out.read_text())["checks"]


@pytest.mark.engine
@pytest.mark.slow
def test_five_cases_checked(checks):
    assert [c["params"] for c in checks] == [dict(c) for c in CHECKS + PAPER_CHECKS]


@pytest.mark.engine
@pytest.mark.slow
def test_the_paper_reading_lattice_fails_where_the_two_strength_rules_say(checks):
    """The paper's section rule gives S_t = sigma_r F_SA / c_S(section); the tension test of that
    lattice then peaks at c_S(tension test) S_t: their ratio of sigma_r F_SA (0.504 at ks/kn = 1),
    from the stored calibration and a closed form on one side, a fresh simulation on the other."""
    c = next(c for c in checks if c["params"] == dict(PAPER_CHECKS[0]))
    p = parse_params({"strength_scatter": 0.0})
    section = build_model(p).calibration["c_S"]
    tension = calibration.lookup(p)["c_S"]
    assert c["F_t_achieved"] / c["F_t_target"] == pytest.approx(tension / section, rel=0.02)
    assert c["K_achieved"] == pytest.approx(c["K_target"], rel=0.02)


@pytest.mark.engine
@pytest.mark.slow
@pytest.mark.parametrize("k", range(len(CHECKS)))
def test_stiffness_and_strength_within_2_percent(checks, k):
    c = checks[k]
    assert c["K_achieved"] == pytest.approx(c["K_target"], rel=0.02)
    assert c["F_t_achieved"] == pytest.approx(c["F_t_target"], rel=0.02)


def test_stored_table_covers_table1_and_is_documented():
    tab = calibration.load()
    ns = sorted(r["n"] for r in tab["strength"] if r["ks_kn"] == 0.5)
    assert {3.0, 8.0, 24.0} <= set(ns)
    doc = open(os.path.join(ROOT, "docs", "calibration.md")).read()
    for r in tab["stiffness"]:
        assert f"{r['c_K']:.6f}" in doc
