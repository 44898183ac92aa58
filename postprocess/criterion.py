"""The parabolic failure criterion of the specimen's bonds (docs/model.md, "failure criterion";
paper eq 51) and the failure mode: the :class:`Criterion` object that the engine adapters, the
postprocessor (postprocess/specimen.py) and the LIGGGHTS add-on's test all use.

A bond with tensile limit S_t [N] (per bond: ``model.inter_St``), tension-positive normal force
N [N] and shear force magnitude tau [N] fails when

    N >= S_t    or    tau^2 >= (m - 1) S_t (S_t - N),      m = sqrt(1 + n)

(the parabola through N = S_t, tau = 0 with pure-shear strength tau_0 = sqrt(m - 1) S_t; n is the
brittleness parameter of Table I, ``params.n``).  Its utilisation is

    u = max(N / S_t,  tau / sqrt((m - 1) S_t (S_t - N)))          (u >= 1: the bond fails)

The module-level functions :func:`envelope`, :func:`violated` and :func:`failure_mode` are the
same formulas on the engines' hot path (arrays of bonds, the envelope precomputed once).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TENSILE, SHEAR = 0, 1
MODE_NAMES = ("tensile", "shear")


@dataclass(frozen=True)
class Criterion:
    """The parabolic criterion for brittleness parameter ``n`` [-] (m = sqrt(1 + n))."""
    n: float

    @classmethod
    def of(cls, params) -> "Criterion":
        """The criterion of a parameter set (:class:`shpbkit.params.Params`)."""
        return cls(float(params.n))

    @property
    def m_minus_1(self) -> float:
        """(m - 1) = sqrt(1 + n) - 1, the parabola's factor [-]."""
        return math.sqrt(1.0 + self.n) - 1.0

    def envelope(self, St):
        """(m - 1) S_t [N] per bond (precomputed once per set of bonds for :meth:`violated`)."""
        return envelope(St, self.m_minus_1)

    def violated(self, N, tau2, St, env=None):
        """Boolean array: which bonds fail (``N`` tension positive [N], ``tau2`` = tau^2 [N^2])."""
        return violated(N, tau2, St, self.envelope(St) if env is None else env)

    def mode(self, N, tau, St):
        """0 = tensile, 1 = shear (:func:`failure_mode`)."""
        return failure_mode(N, tau, St, self.m_minus_1)

    def utilisation(self, N, tau, St):
        """u = max(N/S_t, tau/sqrt((m-1) S_t (S_t - N))) [-]; u >= 1 exactly where :meth:`violated`
        (a bond with tau > 0 at N >= S_t has u = inf in its shear term).  Arrays broadcast."""
        N, tau, St = np.broadcast_arrays(np.asarray(N, float), np.asarray(tau, float), np.asarray(St, float))
        env = self.m_minus_1 * St * (St - N)
        with np.errstate(divide="ignore", invalid="ignore"):
            u_s = np.where(env > 0, tau / np.sqrt(np.where(env > 0, env, 1.0)), np.where(tau > 0, np.inf, 0.0))
        return np.maximum(N / St, u_s)


def envelope(St, bm):
    """The factor (m - 1) S_t of the parabola, per bond; ``bm`` = m - 1."""
    return bm * np.asarray(St, dtype=float)


def violated(N, tau2, St, env):
    """Boolean array: which bonds fail.  ``N`` tension positive [N], ``tau2`` = tau^2 [N^2],
    ``St`` tensile limits [N], ``env`` = :func:`envelope` (St, bm).

    One comparison, ``tau2 >= env (S_t - N)``, is the whole criterion ``N >= S_t or tau^2 >=
    env (S_t - N)``: with env >= 0 (m - 1 >= 0: the brittleness n >= 0) and tau^2 >= 0, N >= S_t
    makes the right-hand side <= 0 (a zero or negative number times env; -0.0 included), so the
    second test holds whenever the first does (NaN fails both).  Half the work on the engines' hot
    path; tests/test_criterion.py checks it against the two-test form."""
    return tau2 >= env * (St - N)


def failure_mode(N, tau, St, bm):
    """0 = tensile, 1 = shear.  Under compression (N <= 0) always shear (the paper: rupture under a
    tensile normal force, shear under a compressive one); under tension the larger of the two
    utilisations decides: tensile if N/S_t >= tau/tau_0, tau_0 = sqrt(m-1) S_t the pure-shear
    strength.  Pure tension is tensile, pure shear is shear.  Scalars or arrays; ``bm`` = m - 1."""
    if np.ndim(N) == 0 and np.ndim(tau) == 0 and np.ndim(St) == 0:
        return TENSILE if N > 0 and N / St >= tau / (math.sqrt(bm) * St) else SHEAR
    N, tau, St = np.broadcast_arrays(np.asarray(N, float), np.asarray(tau, float), np.asarray(St, float))
    return np.where((N > 0) & (N / St >= tau / (math.sqrt(bm) * St)), TENSILE, SHEAR).astype(np.int8)
