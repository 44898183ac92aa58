"""YADE against LIGGGHTS on the same cases.  Both engines run for real.

Cases and the equations both engines solve in them: docs/crosscheck.md.  Tolerances are the
kit's targets (docs/crosscheck.md); none is loosened here: a case that does not meet one fails.

  * the model's defaults, elastic ("elastic": sigma_r = 1e9): gauge signals within 2e-3 nRMS;
  * the model's defaults with fracture, as a seeded ensemble (``weak``: sigma_r = 2 MPa, 4 seeds
    here, 8 in ./shpb crosscheck): the means of E_kr, eta and the broken fraction within 2
    combined standard errors;

  * bar alone ("bar", specimen none, incident pulse only) and bars together ("bars"): gauge
    signals within 0.5 % normalised RMS;
  * elastic specimen ("xc_elastic": no fracture, sigma_r = 1e9 Pa, base stiffness, bonds without
    shear springs, mu = mu_grain = 0): gauge signals, P1 and P2 within 1 %;
  * fracture ("xc_fracture": sigma_r = 2e6 Pa, every bond breaks; "xc_base": sigma_r = 10e6 Pa,
    176 of 216 bonds break on YADE): E_kr and eta within 10 %, failure counts within 15 %.
    The cases fix their own reading (shpbkit/cases.py), so the defaults of the model do not move them.
"""
import os
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from shpbkit.crosscheck import compare_ensembles, run_crosscheck, run_ensemble  # noqa: E402

pytestmark = pytest.mark.engine


@pytest.fixture(scope="module")
def xc(tmp_path_factory):
    folder = str(tmp_path_factory.mktemp("crosscheck"))
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = run_crosscheck([name], folder)["cases"][name]
        return cache[name]
    return get


@pytest.mark.parametrize("case", ["bar", "bars"])
def test_bars_gauges(xc, case):
    c = xc(case)
    assert c["gauge_incident_nrms"] <= 0.005, c
    if c["gauge_transmitted_nrms"] is not None:
        assert c["gauge_transmitted_nrms"] <= 0.005, c
    assert c["P1_nrms"] <= 0.005 and c["P2_nrms"] <= 0.005, c


def test_elastic_specimen(xc):
    c = xc("xc_elastic")
    assert c["failures"]["yade"] == 0 and c["failures"]["liggghts"] == 0
    for k in ("gauge_incident_nrms", "gauge_transmitted_nrms", "P1_nrms", "P2_nrms"):
        assert c[k] <= 0.01, (k, c[k])
    for k in ("E_kr", "eta", "sigma_max", "P1_max", "P2_max"):
        assert abs(c[k]["rel"]) <= 0.01, (k, c[k])


@pytest.mark.parametrize("case", ["xc_fracture", "xc_base"])
def test_fracture(xc, case):
    c = xc(case)
    assert c["failures"]["yade"] > 20, c["failures"]     # it does fracture
    assert abs(c["E_kr"]["rel"]) <= 0.10, c["E_kr"]
    assert abs(c["eta"]["rel"]) <= 0.10, c["eta"]
    assert abs(c["failures"]["rel"]) <= 0.15, c["failures"]


def test_elastic_defaults(xc):
    c = xc("elastic")
    assert c["failures"]["yade"] == 0 and c["failures"]["liggghts"] == 0
    # the target is 2e-3; both engines solve the same equations (measured ~1e-10), so a
    # regression in the add-on's law shows far below it
    assert c["gauge_incident_nrms"] <= 1e-6 and c["gauge_transmitted_nrms"] <= 1e-6, c
    assert c["P1_nrms"] <= 1e-6 and c["P2_nrms"] <= 1e-6, c


def test_fracture_ensemble_statistics(tmp_path):
    e = run_ensemble("weak", str(tmp_path), seeds=4)
    for k in ("E_kr", "eta", "broken_fraction"):
        assert e["compare"][k]["within_2se"], (k, e["yade"][k], e["liggghts"][k], e["compare"][k])
    assert e["yade"]["broken_fraction"]["mean"] > 0.2       # it does fracture
    # measured: the same failures seed by seed (the engines differ by round-off, ~1e-10)
    assert [r["broken"] for r in e["runs"]["yade"]] == [r["broken"] for r in e["runs"]["liggghts"]]


def test_ensemble_comparison_can_fail():
    """Two ensembles whose means differ by 3 combined standard errors do not agree."""
    a = {k: {"mean": 1.0, "se": 0.1, "n": 8} for k in ("E_kr", "eta", "broken_fraction")}
    b = {k: {"mean": 1.0 + 3 * 0.1 * 2 ** 0.5, "se": 0.1, "n": 8} for k in a}
    c = compare_ensembles(a, b)
    assert not any(c[k]["within_2se"] for k in a)
    c = compare_ensembles(a, {k: {"mean": 1.0 + 1.9 * 0.1 * 2 ** 0.5, "se": 0.1, "n": 8} for k in a})
    assert all(c[k]["within_2se"] for k in a)
