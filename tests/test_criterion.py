"""The one Criterion object (shpbkit.criterion): its utilisation is >= 1 exactly where the engines'
hot-path test `violated` says a bond fails, its factor is sqrt(1 + n) - 1, and the postprocessor's
bond utilisation uses it.  No engine: these run in well under a second."""
import math

import numpy as np

from shpbkit.criterion import Criterion, SHEAR, TENSILE, envelope, failure_mode, violated
from shpbkit.params import DEFAULTS


def test_factor_is_sqrt_one_plus_n_minus_one():
    assert Criterion(8.0).m_minus_1 == 2.0                     # n = 8: m = 3
    assert Criterion.of(DEFAULTS).m_minus_1 == math.sqrt(1 + DEFAULTS.n) - 1
    from shpbkit import model as M
    assert M.build_model(DEFAULTS).bm == Criterion.of(DEFAULTS).m_minus_1


def test_utilisation_one_exactly_on_the_envelope():
    c = Criterion(8.0)                                          # m - 1 = 2
    St = 2.0
    # pure tension at the limit, pure shear at tau_0 = sqrt(m-1) S_t, a point on the parabola
    assert c.utilisation(2.0, 0.0, St) == 1.0
    assert math.isclose(float(c.utilisation(0.0, math.sqrt(2.0) * St, St)), 1.0, rel_tol=1e-15)
    N = -3.0
    tau = math.sqrt(2.0 * St * (St - N))
    assert math.isclose(float(c.utilisation(N, tau, St)), 1.0, rel_tol=1e-15)
    # half the shear strength at N = 0: u = 1/2; tension N = S_t / 4 with no shear: u = 1/4
    assert math.isclose(float(c.utilisation(0.0, 0.5 * math.sqrt(2.0) * St, St)), 0.5, rel_tol=1e-15)
    assert c.utilisation(0.5, 0.0, St) == 0.25


def test_utilisation_and_violated_agree_on_a_grid():
    """u >= 1 <=> violated, on a grid of N, tau, S_t and n away from the boundary by 1e-9."""
    rng = np.random.default_rng(3)
    for n in (0.5, 3.0, 8.0, 24.0):
        c = Criterion(n)
        St = rng.uniform(0.5, 5.0, 4000)
        N = rng.uniform(-4.0, 1.3, 4000) * St
        tau = rng.uniform(0.0, 4.0, 4000) * St
        u = c.utilisation(N, tau, St)
        far = np.abs(u - 1.0) > 1e-9
        assert far.sum() > 3900
        v = c.violated(N, tau ** 2, St)
        assert np.array_equal(v[far], (u >= 1.0)[far])
        assert np.array_equal(v, violated(N, tau ** 2, St, envelope(St, c.m_minus_1)))
        assert np.array_equal(c.mode(N, tau, St), failure_mode(N, tau, St, c.m_minus_1))


def test_modes():
    c = Criterion(8.0)
    assert c.mode(1.0, 0.0, 1.0) == TENSILE and c.mode(0.0, 1.0, 1.0) == SHEAR and c.mode(-1.0, 0.0, 1.0) == SHEAR


def test_one_comparison_is_the_two_test_criterion_bit_for_bit():
    """violated() drops the tensile test (N >= S_t implies tau^2 >= env (S_t - N) for env >= 0):
    the same booleans as the paper's two-test form on random values, on the tensile boundary
    N = S_t exactly, beyond it, at tau = 0, with n = 0 (env = 0), and NaN."""
    rng = np.random.default_rng(11)
    for n in (0.0, 3.0, 8.0, 1e6):
        bm = Criterion(n).m_minus_1
        St = rng.uniform(0.1, 5.0, 20000)
        N = np.concatenate([rng.uniform(-4.0, 2.0, 17000) * St[:17000], St[17000:18000],
                            St[18000:19000] * (1 + 1e-16), np.full(1000, np.nan)])
        tau2 = np.concatenate([(rng.uniform(0, 4, 18000) * St[:18000]) ** 2, np.zeros(2000)])
        env = envelope(St, bm)
        two = (N >= St) | (tau2 >= env * (St - N))
        assert np.array_equal(violated(N, tau2, St, env), two)
        assert violated(N, tau2, St, env)[17000:19000].all()      # at and beyond S_t: always
        assert not violated(N, tau2, St, env)[19000:].any()       # NaN never fails a bond
