"""The parabolic criterion (paper eq 51) on one bond in YADE: tau^2 = (m-1) S_t (S_t - N),
m = sqrt(1+n), N tension positive, S_t the bond's own tensile limit (model.inter_St: bonds differ
when the strengths scatter).  Closed-form failure points, the right mode, and no tension ever
after failure."""
import math

import pytest

from engine_script import engine_script

pytestmark = pytest.mark.engine


@pytest.fixture(scope="module")
def res(yade_available):
    return engine_script("criterion_check.py")


def test_pure_tension_fails_at_S_t_in_tensile_mode(res):
    r, St = res["tension"], res["S_t"]
    assert r["mode"] == 0
    # failure is detected at the first step past S_t: within one force increment (1e-4 S_t)
    assert St <= r["N"] <= St * (1 + 2e-4)
    assert r["tau"] <= 1e-9 * St


def test_pure_shear_fails_at_sqrt_m_minus_1_S_t_in_shear_mode(res):
    r, St = res["shear"], res["S_t"]
    assert abs(r["N"]) <= 1e-6 * St
    assert r["tau"] == pytest.approx(math.sqrt(res["bm"]) * St, rel=2e-4)  # tau = sqrt(m-1) S_t at N = 0
    assert r["mode"] == 1


def test_shear_under_compression_follows_the_envelope(res):
    r, St = res["compression_shear"], res["S_t"]
    assert r["N_before"] == pytest.approx(-2 * St, rel=1e-3)
    tau_env = math.sqrt(res["bm"] * St * (St - r["N"]))  # closed-form envelope at the failure's N
    assert r["tau"] == pytest.approx(tau_env, rel=2e-4)
    assert r["tau"] == pytest.approx(math.sqrt(res["bm"] * 3) * St, rel=2e-3)  # N = -2 S_t
    assert r["mode"] == 1


def test_failed_bond_never_carries_tension(res):
    assert res["tension"]["max_N_after"] <= 0.0        # pulled, pushed back into contact, pulled again
    assert res["tension"]["min_N_after"] < -0.1 * res["S_t"]  # it did come back into compression
    cs = res["compression_shear"]
    # after a shear failure: compression kept, shear at the Coulomb limit, then pulled apart: no tension
    assert cs["after_N"] < 0
    assert cs["after_shear"] <= res["mu_grain"] * -cs["after_N"] * (1 + 1e-9)
    assert cs["max_N_after"] <= 0.0
