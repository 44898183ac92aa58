"""The bar on YADE: independent oracle, control quantities (paper eqs 38-40), bars together,
time-step convergence.  Tolerances are written next to each assertion."""
import math

import numpy as np
import pytest

from oracle_chain import gauge_force
from postprocess.analysis import analyze
from postprocess.schema import read_result
from postprocess.summary import summarize
from shpbkit import model as M
from shpbkit.params import DEFAULTS

pytestmark = pytest.mark.engine
C0 = math.sqrt(58.47e6 * 1.0 / 2.465)  # 4870.3 m/s, the discrete model's own wave speed


def test_gauge_force_against_scipy_oracle(runs):
    """YADE's gauge force over the first pulse against scipy's integration of the same chain:
    largest difference <= 1 % of the plateau EF v0/(2 c0), at dt = 0.1 us (at 0.4 us the chain's
    ringing alone is off by ~8 %)."""
    f = read_result(runs(specimen="none", dt=1e-7, duration=2.5e-4))
    m = M.build_model(DEFAULTS.replace(specimen="none"))
    t = f["time"]
    yade_force = f["bars/incident_gauge_strain"] * 58.47e6
    ref = gauge_force(m.n_striker, 100, m.element_mass, m.k_link, 5.0, t, 50)
    plateau = 58.47e6 * 5.0 / (2 * C0)
    assert np.abs(ref).max() > 0.9 * plateau  # the pulse is inside the window
    err = np.abs(yade_force - ref).max() / plateau
    assert err <= 0.01, f"largest difference {100 * err:.2f} % of the plateau"


def test_control_quantities(runs):
    """Incident plateau within 1 % of v0/(2 c0); pulse length within 2 % of 2 l0/c0; incident
    pulse energy by EF c0 int eps^2 within 1 % of the striker's kinetic energy 1/2 m_s v0^2.  The
    chain's exact energy flux through the gauge (E_i) counts only the incident window: the slow
    ripple near the chain's cut-off arrives after it (measured 1.2 % of the pulse), so it lies
    within 1.5 % of that energy and below the continuous-bar formula."""
    s = summarize(read_result(runs()))
    e_striker = 0.5 * 20 * 0.02465 * 5.0 ** 2
    assert s["c0"] == pytest.approx(C0, rel=1e-12)
    assert s["eps_i"] == pytest.approx(5.0 / (2 * C0), rel=0.01)
    assert s["t_i"] == pytest.approx(2 * 0.2 / C0, rel=0.02)
    assert s["E_i_eps2"] == pytest.approx(e_striker, rel=0.01)
    assert s["E_i"] == pytest.approx(e_striker, rel=0.015) and s["E_i"] < s["E_i_eps2"] < e_striker


def test_control_quantities_other_striker(runs):
    """Same controls for another striker and velocity (l0 = 0.3 m, v0 = 2 m/s)."""
    s = summarize(read_result(runs(striker_length=0.3, v0=2.0, duration=6e-4)))
    assert s["eps_i"] == pytest.approx(2.0 / (2 * C0), rel=0.01)
    assert s["t_i"] == pytest.approx(2 * 0.3 / C0, rel=0.02)
    assert s["E_i"] == pytest.approx(0.5 * 30 * 0.02465 * 2.0 ** 2, rel=0.01)


def test_bars_together(runs):
    """specimen = none: transmitted equals incident within 2 %; reflected energy <= 2 % of incident."""
    r = read_result(runs(specimen="none"))
    s = summarize(r)
    assert s["E_t"] == pytest.approx(s["E_i"], rel=0.02)
    assert s["E_r"] <= 0.02 * s["E_i"]
    a = analyze(r)
    inc = np.abs(r["bars/incident_gauge_strain"]).max()
    tr = np.abs(r["bars/transmitted_gauge_strain"]).max()
    assert tr == pytest.approx(inc, rel=0.02)


HALF = DEFAULTS.dt_safety / 2   # half the default step


def _ratios(s):
    return {"E_r/E_i": s["E_r"] / s["E_i"], "E_t/E_i": s["E_t"] / s["E_i"], "P1_max": s["P1_max"],
            "E_kr": s["E_kr"], "eta": s["eta"]}


@pytest.mark.slow
def test_time_step_convergence_without_fracture(runs):
    """Halving the default step changes E_r/E_i, E_t/E_i and P1_max by <= 1 % (no fracture)."""
    a = _ratios(summarize(read_result(runs(sigma_r=1e9))))
    b = _ratios(summarize(read_result(runs(sigma_r=1e9, dt_safety=HALF))))
    for k in ("E_r/E_i", "E_t/E_i", "P1_max"):
        assert b[k] == pytest.approx(a[k], rel=0.01), k


@pytest.mark.slow
@pytest.mark.parametrize("case", [{}, {"sigma_r": 2e6}], ids=["base", "sigma_r=2MPa"])
def test_time_step_convergence_P1(runs, case):
    """Halving the default step changes P1_max by <= 3 % (base case and a fracturing case)."""
    a = _ratios(summarize(read_result(runs(**case))))
    b = _ratios(summarize(read_result(runs(dt_safety=HALF, **case))))
    assert b["P1_max"] == pytest.approx(a["P1_max"], rel=0.03)


@pytest.mark.slow
def test_time_step_convergence_internal_crushing_energy_base_case(runs):
    """Without fracture the specimen's energy from the run's own accounting (E_kr_internal)
    changes by <= 3 % when the step is halved (measured 0.8 %); the wave-based E_kr is the
    difference of pulse energies that themselves move by 0.03 % of E_i (0.0017 J), more than
    E_kr's own change (0.0013 J of 0.0095 J)."""
    intact = dict(reading="kit", strength_scatter=0.0)   # the reading under which the base case stays intact
    a = summarize(read_result(runs(dt_safety=0.5, **intact)))
    b = summarize(read_result(runs(dt_safety=0.25, **intact)))
    assert a["broken_tensile"] + a["broken_shear"] == 0
    assert b["E_kr_internal"] == pytest.approx(a["E_kr_internal"], rel=0.03)
    assert abs(b["E_kr"] - a["E_kr"]) <= abs(b["E_i"] - a["E_i"])


# Fracture results converge as ensemble means, not run by run: tests/test_crushing.py
