"""The sparse critical time step (shpbkit.stability) against a dense reference assembled here,
independently, and against closed forms.

The reference below builds K from the contact kinematics, one interaction at a time: a spring of
stiffness k on the elongation e = B.u adds k B B^T.  Normal springs act along the line of centres
between two grains and along x against a bar element or a bar face; shear springs act on the
tangential relative displacement of the contact point, t.(u_j - u_i) - r_i theta_i - r_j theta_j
(a rotation theta of a grain moves a point at distance r along n by r theta along t = z x n), with
the contact point half-way between two grain centres (also across the gap of a b-d bond) and on
the grain's surface against a bar."""
import math
import subprocess
import sys
import os

import numpy as np
import pytest

from shpbkit import model as M
from shpbkit import stability as S
from shpbkit.params import DEFAULTS

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# micro-parameters vary below; the stiffness scale from any calibration row serves the eigenvalue
# problem equally, so the model is built with a fixed one (no calibration table needed)
CALIB = {"c_K": 1.1854103251146209, "c_S": 1.0}


def build(**kw):
    return M.build_model(DEFAULTS.replace(**kw), calib=CALIB)


def dense_reference(m):
    """(K, M) dense, DOFs in body order: x for a bar element; x, y, theta for a grain."""
    grain = [k == M.GRAIN for k in m.kind]
    dofs, masses = [], []
    for b, g in enumerate(grain):
        start = len(masses)
        if g:
            dofs.append({"x": start, "y": start + 1, "t": start + 2})
            masses += [m.mass[b], m.mass[b], m.inertia[b]]
        else:
            dofs.append({"x": start})
            masses.append(m.mass[b])
    n = len(masses)
    K = np.zeros((n, n))
    for (i, j), kn, ks in zip(m.inter_pairs, m.inter_kn, m.inter_ks):
        if grain[i] and grain[j]:
            d = m.pos[j] - m.pos[i]
            nrm = d / np.linalg.norm(d)
            r_i = r_j = np.linalg.norm(d) / 2.0        # contact point half-way between the centres
        else:
            nrm = np.array([1.0, 0.0])
            r_i = m.radius[i] if grain[i] else 0.0    # contact point on the grain's surface
            r_j = m.radius[j] if grain[j] else 0.0
        tng = np.array([-nrm[1], nrm[0]])
        for k, direction, with_rotation in ((kn, nrm, False), (ks, tng, True)):
            if k == 0.0:
                continue
            idx, coef = [], []
            for body, sign, lever in ((i, -1.0, r_i), (j, 1.0, r_j)):
                idx.append(dofs[body]["x"]); coef.append(sign * direction[0])
                if "y" in dofs[body]:
                    idx.append(dofs[body]["y"]); coef.append(sign * direction[1])
                    if with_rotation:
                        idx.append(dofs[body]["t"]); coef.append(-lever)
            coef = np.array(coef)
            K[np.ix_(idx, idx)] += k * np.outer(coef, coef)
    return K, np.array(masses)


def dense_omega2(K, Mv):
    s = 1.0 / np.sqrt(Mv)
    return np.linalg.eigvalsh(K * s[:, None] * s[None, :]).max()


@pytest.fixture(scope="module")
def base():
    return build()


# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kw", [{}, {"specimen": "none"}, {"ks_kn": 0.0}], ids=["base", "none", "ks_kn=0"])
def test_sparse_stiffness_equals_dense_reference(kw):
    m = build(**kw)
    K, Mv = S.assemble(m)
    Kref, Mref = dense_reference(m)
    assert K.format == "csr" and K.shape == Kref.shape
    np.testing.assert_array_equal(Mv, Mref)
    Kd = K.toarray()
    assert np.abs(Kd - Kref).max() <= 1e-12 * np.abs(Kref).max()
    np.testing.assert_array_equal(Kd, Kd.T)
    # rigid-body translation along x stores no energy
    ux = np.zeros(len(Mv))
    grain = m.kind == M.GRAIN
    ndof = np.where(grain, 3, 1); first = np.cumsum(ndof) - ndof
    ux[first] = 1.0
    assert np.abs(K @ ux).max() <= 1e-9 * np.abs(Kref).max()


def test_sparse_stiffness_sums_like_the_dense_loop(base):
    """Bit for bit: entries summed in interaction order from zero, lengths as np.linalg.norm gives
    them.  This is what keeps the base case's time step, and so its result file, unchanged."""
    K, Mv = S.assemble(base)
    Kref, Mref = dense_reference(base)
    np.testing.assert_array_equal(K.toarray(), Kref)
    dt = S.critical_time_step(build())                      # auto: the dense path for ~480 DOFs
    with S.single_threaded_blas():                          # the kit's eigenvalue runs on one BLAS thread
        assert dt == 2.0 / math.sqrt(dense_omega2(Kref, Mref))


@pytest.mark.parametrize("kw", [{}, {"ks_kn": 0.0}, {"kbd_kab": 2.0}, {"lam": 0.2}, {"bar_elements": 300}],
                         ids=["base", "ks_kn=0", "kbd_kab=2", "lam=0.2", "N=300"])
def test_eigsh_time_step_equals_dense(kw):
    m = build(**kw)
    K, Mv = S.assemble(m)
    w2, info = S.max_eigenvalue(K, Mv, method="eigsh")
    assert info["method"] == "eigsh"
    dt_dense = 2.0 / math.sqrt(dense_omega2(*dense_reference(m)))
    assert 2.0 / math.sqrt(w2) == pytest.approx(dt_dense, rel=1e-9)


def test_uniform_chain_closed_form():
    """specimen='none': striker, incident and transmitted bar form one free chain of n equal masses
    m and springs k (the striker contact linearised closed; once it opens the striker is a shorter
    chain with a lower top frequency, so the closed chain gives the critical step).  Exactly
    omega_max^2 = (4k/m) cos^2(pi/2n); for n -> inf omega_max -> 2 sqrt(k/m), dt -> sqrt(m/k), which
    the finite chain exceeds by 1/cos(pi/2n) - 1 ~ (pi/2n)^2/2 = 2.5e-5 relative for n = 220."""
    m = build(specimen="none")
    n = len(m.kind)
    k, me = m.k_link, m.element_mass
    exact = 2.0 / math.sqrt(4.0 * k / me * math.cos(math.pi / (2 * n)) ** 2)
    limit = math.sqrt(me / k)
    dt = S.critical_time_step(m)
    assert dt == pytest.approx(exact, rel=1e-12)
    assert limit < dt < limit * (1 + 3e-5)
    # a long chain (n = 2200) beyond the dense path: the Gershgorin bound (4k/m for interior
    # rows) or eigsh, never above the exact step and within (pi/2n)^2 of it
    m = build(specimen="none", bar_elements=1000)
    n = len(m.kind)
    exact = 2.0 / math.sqrt(4.0 * k * 10 / (me / 10) * math.cos(math.pi / (2 * n)) ** 2)
    assert m.k_link == pytest.approx(10 * k, rel=1e-12) and m.element_mass == pytest.approx(me / 10, rel=1e-12)
    dt = S.critical_time_step(m)
    assert m._cache["critical_dt_info"]["method"] in ("eigsh", "gershgorin")
    assert exact * (1 - 1e-6) <= dt <= exact * (1 + 1e-12)


@pytest.mark.parametrize("kw", [{}, {"specimen": "none"}, {"ks_kn": 0.0}, {"kbd_kab": 2.0}, {"lam": 0.2},
                                {"bar_elements": 20}],
                         ids=["base", "none", "ks_kn=0", "kbd_kab=2", "lam=0.2", "N=20"])
def test_gershgorin_bound_is_safe(kw):
    m = build(**kw)
    K, Mv = S.assemble(m)
    true = dense_omega2(*dense_reference(m))
    bound = S.gershgorin_bound(K, Mv)
    assert bound >= true
    assert 2.0 / math.sqrt(bound) <= 2.0 / math.sqrt(true)
    assert bound <= 2.0 * true  # a bound, not a wild one (the lattice's is ~1.5 x, a chain's ~1 x)


def test_eigsh_not_converging_falls_back_to_the_bound(base):
    K, Mv = S.assemble(base)
    w2, info = S.max_eigenvalue(K, Mv, method="eigsh", maxiter=1)
    assert info["method"] == "gershgorin"
    assert w2 == info["gershgorin"] == S.gershgorin_bound(K, Mv)
    assert w2 >= dense_omega2(K.toarray(), Mv)


def test_eigsh_is_deterministic():
    """Same model => same number to the last bit (the start vector is seeded, not ARPACK's own)."""
    vals = []
    for _ in range(2):
        K, Mv = S.assemble(build(lam=0.2))
        vals.append(S.max_eigenvalue(K, Mv, method="eigsh")[0])
    assert vals[0] == vals[1]


def test_model_delegates_and_caches(base):
    m = build()
    dt = M.critical_time_step(m)
    assert m._cache["critical_dt"] == dt == S.critical_time_step(m)
    assert m._cache["critical_dt_info"]["method"] == "dense"
    Kd, Mv = M.stiffness_and_mass(m)
    np.testing.assert_array_equal(Kd, dense_reference(m)[0])


@pytest.mark.heavy
def test_hundred_thousand_bar_elements():
    """Size sanity check (no timing): 2 x 10^5 bar elements assemble into O(n) non-zeros and the step
    lies in the bracket of the bare striker + incident chain (a principal part of the system, so
    its exact omega_max^2 is a lower bound) and the Gershgorin bound."""
    m = build(bar_elements=100000)
    K, Mv = S.assemble(m)
    n = len(Mv)
    assert n == len(m.kind) + 2 * len(m.ids_grains)
    assert K.nnz < 4 * n
    dt = S.critical_time_step(m)
    nch = m.n_striker + 100000
    chain = 2.0 / math.sqrt(4.0 * m.k_link / m.element_mass * math.cos(math.pi / (2 * nch)) ** 2)
    assert 2.0 / math.sqrt(S.gershgorin_bound(K, Mv)) <= dt <= chain
    assert dt >= chain * (1 - 1e-6)


def test_the_stability_benchmark_times_the_same_critical_step_the_runs_use():
    """./shpb bench --stability (shpbkit.bench.bench_stability): its critical step is the model's."""
    from shpbkit.bench import bench_stability
    from shpbkit.model import build_model, critical_time_step
    from shpbkit.params import DEFAULTS
    (row,) = bench_stability((200,))
    assert row["bar_elements"] == 200 and row["method"] == "dense"
    assert math.isclose(row["critical_dt_s"], critical_time_step(build_model(DEFAULTS.replace(bar_elements=200))),
                        rel_tol=1e-12)


def test_the_critical_step_has_the_same_bits_whatever_the_blas_threads():
    """The kit solves the critical step once, in its own process, and hands it to the engine
    process (which runs on one thread): it must not depend on the caller's OpenBLAS threads
    (unguarded, 2 threads moved the base case's by 1e-15 relative)."""
    import subprocess
    import sys
    code = ("from shpbkit import model as M; from shpbkit.params import DEFAULTS\n"
            "print(repr(M.critical_time_step(M.build_model(DEFAULTS))))")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    vals = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root,
                           env=dict(os.environ, OMP_NUM_THREADS=str(t), OPENBLAS_NUM_THREADS=str(t),
                                    PYTHONPATH=root)).stdout.strip() for t in (1, 2)}
    assert len(vals) == 1 and float(vals.pop()) > 0


def test_a_job_carries_the_kits_critical_step_exactly():
    from shpbkit.engines import messages as MSG
    j = MSG.Job(engine="yade", params={}, out="x.h5", critical_dt=5.320765520695435e-07)
    assert MSG.read_job(MSG.job_line(j)).critical_dt == 5.320765520695435e-07
    with pytest.raises(ValueError, match="critical_dt"):
        MSG.read_job('{"engine": "yade", "params": {}, "out": "x", "critical_dt": -1}')
