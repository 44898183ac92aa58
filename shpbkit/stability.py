"""The critical time step of the assembled linear model, sparse and scalable (docs/model.md, "Time
step and ensembles").

The leapfrog (central-difference) scheme of both engines is stable for an undamped linear system
M u'' + K u = 0 as long as dt < 2/omega_max, omega_max^2 the largest eigenvalue of
A = M^-1/2 K M^-1/2.  This module assembles K as a sparse matrix (vectorised over the
interactions) and finds omega_max^2 three ways:

* ``dense`` - numpy's eigvalsh on A made dense.  Used automatically for small models
  (n <= DENSE_MAX_DOF degrees of freedom; the 85-grain base case has ~480), because it gives the
  very value, bit for bit, that the kit computed before this module existed: the stiffness is summed
  in the same order and A is formed and solved the same way, so result files do not change.
* ``eigsh`` - ARPACK's Lanczos (scipy.sparse.linalg.eigsh, which='LA', k=1) to a relative residual
  tolerance EIGSH_TOL, from a fixed start vector (same model => same number).  A Ritz value is
  never above the true omega_max^2; with an isolated top eigenvalue (the grains' modes) its error
  is of the order of tol^2 relative, with a clustered top (a long bar chain) of the order of tol.
* ``gershgorin`` - the proven bound omega_max^2 <= max_i sum_j |A_ij| (Gershgorin's circle
  theorem), widened by GERSHGORIN_SLACK for rounding, so dt = 2/sqrt(bound) is always stable.
  Used when eigsh does not converge within EIGSH_MAXITER restarts (e.g. a very long bare chain,
  whose top eigenvalues are clustered; for such a chain the bound is within (pi/2n)^2 relative of
  the exact value).

``./shpb bench --stability`` (shpbkit.bench) prints the time of each step for
bar_elements = 100, 1000, 10^4, 10^5.
"""
from __future__ import annotations

import contextlib
import math
from typing import Dict, Tuple

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import ArpackNoConvergence, eigsh

DENSE_MAX_DOF = 1000        # auto: dense eigvalsh up to this many DOFs (~0.1 s), eigsh above
EIGSH_TOL = 1e-12           # ARPACK relative residual tolerance ||A x - theta x|| <= tol * theta
EIGSH_NCV = 20              # Lanczos basis size (ARPACK default for k=1)
EIGSH_MAXITER = 30          # implicit restarts before giving up (then the Gershgorin bound; ~4 s at 2e5 DOFs)
GERSHGORIN_SLACK = 1e-12    # relative widening of the Gershgorin bound against rounding
_START_SEED = 20261214      # seed of eigsh's start vector (deterministic results)

from .kinds import GRAIN as _GRAIN  # noqa: E402


def _dofs(model):
    """First DOF of every body and the mass vector: x of every bar element; x, y, theta of every
    grain, in body order."""
    grain = np.asarray(model.kind) == _GRAIN
    ndof = np.where(grain, 3, 1)
    first = np.cumsum(ndof) - ndof
    n = int(ndof.sum())
    M = np.empty(n)
    M[first] = model.mass
    M[first[grain] + 1] = model.mass[grain]
    M[first[grain] + 2] = model.inertia[grain]
    return first, grain, M


def assemble(model) -> Tuple[sp.csr_matrix, np.ndarray]:
    """Linearised stiffness K (sparse, CSR, [N/m] and [N m/rad] ...) and the mass vector M
    ([kg], [kg m^2] for rotations) of the initial configuration.

    Every initial interaction is a normal spring kn along the line of centres (for a contact with a
    bar element or a bar face: along x) and a shear spring ks on the tangential relative
    displacement of the contact point, rotations included with lever arms from each grain centre
    to the contact point (half the centre distance between two grains, the grain radius against a
    bar).  Each spring adds k B B^T, B its (up to 6-entry) displacement-to-elongation vector.
    Contributions to one entry are summed in interaction order, normal before shear, starting from
    zero: the order of a dense loop, so K.toarray() equals the dense assembly bit for bit."""
    first, grain, M = _dofs(model)
    n = len(M)
    pairs = np.asarray(model.inter_pairs, dtype=np.int64).reshape(-1, 2)
    i, j = pairs[:, 0], pairs[:, 1]
    ni = len(i)
    gi, gj = grain[i], grain[j]
    both = gi & gj
    face = np.isin(i, np.asarray(model.face_body, dtype=np.int64)) | \
        np.isin(j, np.asarray(model.face_body, dtype=np.int64))
    centre = both & ~face                       # normal along the line of centres
    pos = np.asarray(model.pos, dtype=float)
    d = pos[j] - pos[i]
    # |d| as np.linalg.norm computes it for one vector, sqrt(ddot(d, d)): matmul of stacked vectors
    # calls the same BLAS dot (d0*d0 + d1*d1 written out may round differently where ddot fuses)
    dist = np.sqrt((d[:, None, :] @ d[:, :, None])[:, 0, 0])
    nx = np.ones(ni); ny = np.zeros(ni)
    nx[centre] = d[centre, 0] / dist[centre]
    ny[centre] = d[centre, 1] / dist[centre]
    tx, ty = -ny, nx
    half = 0.5 * dist
    rad = np.asarray(model.radius, dtype=float)
    ri = np.where(both, half, np.where(gi, rad[i], 0.0))
    rj = np.where(both, half, np.where(gj, rad[j], 0.0))

    # six slots per spring: (x_i, y_i, theta_i, x_j, y_j, theta_j); -1 = no such DOF
    none = np.full(ni, -1, dtype=np.int64)
    dof = np.stack([first[i], np.where(gi, first[i] + 1, none), np.where(gi, first[i] + 2, none),
                    first[j], np.where(gj, first[j] + 1, none), np.where(gj, first[j] + 2, none)], axis=1)
    zero = np.zeros(ni)
    B_n = np.stack([-nx, -ny, zero, nx, ny, zero], axis=1)
    B_s = np.stack([-tx, -ty, -ri, tx, ty, -rj], axis=1)
    kn = np.asarray(model.inter_kn, dtype=float)
    ks = np.asarray(model.inter_ks, dtype=float)

    rows, cols, vals, keys = [], [], [], []
    for spring, (B, kk) in enumerate(((B_n, kn), (B_s, ks))):
        live = (dof >= 0) & (B != 0.0)
        for a in range(6):
            for b in range(6):
                sel = np.flatnonzero(live[:, a] & live[:, b] & (kk != 0.0))
                if len(sel) == 0:
                    continue
                rows.append(dof[sel, a]); cols.append(dof[sel, b])
                vals.append(kk[sel] * (B[sel, a] * B[sel, b]))
                keys.append(2 * sel + spring)
    if not rows:
        return sp.csr_matrix((n, n)), M
    rows = np.concatenate(rows); cols = np.concatenate(cols)
    vals = np.concatenate(vals); keys = np.concatenate(keys)
    order = np.argsort(keys, kind="stable")      # interaction order, normal before shear
    lin = rows[order] * n + cols[order]
    uniq, inverse = np.unique(lin, return_inverse=True)
    data = np.bincount(inverse, weights=vals[order], minlength=len(uniq))  # sums in array order
    r, c = uniq // n, uniq % n
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(r, minlength=n), out=indptr[1:])
    K = sp.csr_matrix((data, c, indptr), shape=(n, n))
    return K, M


def scaled(K: sp.csr_matrix, M: np.ndarray) -> sp.csr_matrix:
    """A = M^-1/2 K M^-1/2 (entry by entry (K_ij s_i) s_j with s = 1/sqrt(M), as the dense path)."""
    s = 1.0 / np.sqrt(M)
    K = sp.csr_matrix(K)
    rows = np.repeat(np.arange(K.shape[0]), np.diff(K.indptr))
    return sp.csr_matrix((K.data * s[rows] * s[K.indices], K.indices.copy(), K.indptr.copy()), shape=K.shape)


def gershgorin_bound(K: sp.csr_matrix, M: np.ndarray) -> float:
    """Proven upper bound on omega_max^2 [1/s^2]: the largest absolute row sum of A, widened by
    GERSHGORIN_SLACK against rounding."""
    A = scaled(K, M)
    if A.nnz == 0:
        return 0.0
    return float(abs(A).sum(axis=1).max()) * (1.0 + GERSHGORIN_SLACK)


def max_eigenvalue(K: sp.csr_matrix, M: np.ndarray, method: str = "auto", tol: float = EIGSH_TOL,
                   maxiter: int = EIGSH_MAXITER) -> Tuple[float, Dict]:
    """omega_max^2 [1/s^2] of M^-1/2 K M^-1/2 and how it was found.

    method: 'auto' (dense up to DENSE_MAX_DOF DOFs, else eigsh), 'dense', 'eigsh'.  If eigsh does not
    converge the Gershgorin bound is returned instead (never an underestimate, so the time step
    from it is stable).  The info dict holds 'method' (dense, eigsh or gershgorin), 'n' (DOFs),
    'gershgorin' (the bound), 'tol' and, after eigsh, 'ritz' (the Ritz value, a lower bound)."""
    if method not in ("auto", "dense", "eigsh"):
        raise ValueError(f"method: {method!r} is not one of 'auto', 'dense', 'eigsh'")
    n = len(M)
    bound = gershgorin_bound(K, M)
    info = {"n": n, "gershgorin": bound}
    if method == "auto":
        method = "dense" if n <= DENSE_MAX_DOF else "eigsh"
    if method == "dense" or n < 3:
        s = 1.0 / np.sqrt(M)
        w2 = float(np.linalg.eigvalsh(K.toarray() * s[:, None] * s[None, :]).max())
        info["method"] = "dense"
        return w2, info
    A = scaled(K, M)
    v0 = np.random.Generator(np.random.PCG64(_START_SEED)).standard_normal(n)
    info["tol"] = tol
    try:
        w = eigsh(A, k=1, which="LA", tol=tol, v0=v0, ncv=min(EIGSH_NCV, n - 1), maxiter=maxiter,
                  return_eigenvectors=False)
    except ArpackNoConvergence as e:
        info["method"] = "gershgorin"
        if len(e.eigenvalues):
            info["ritz"] = float(np.max(e.eigenvalues))
        return bound, info
    w2 = float(w.max())
    info["ritz"] = w2
    if w2 > bound:  # a Ritz value cannot exceed the true eigenvalue, nor that the bound
        raise ArithmeticError(f"eigsh gave omega^2 = {w2!r} 1/s^2 above the Gershgorin bound {bound!r} 1/s^2")
    info["method"] = "eigsh"
    return w2, info


_OPENBLAS: list = []


def _openblas_libraries() -> list:
    """The OpenBLAS libraries loaded in this process (ctypes handles), found in /proc/self/maps."""
    if not _OPENBLAS:
        import ctypes
        import re
        try:
            maps = open("/proc/self/maps").read()
        except OSError:
            maps = ""
        libs = []
        for path in sorted(set(re.findall(r"/\S*libopenblas\S*\.so\S*", maps))):
            try:
                lib = ctypes.CDLL(path)
                lib.openblas_get_num_threads, lib.openblas_set_num_threads  # noqa: B018
                libs.append(lib)
            except (OSError, AttributeError):
                pass
        _OPENBLAS.append(libs)
    return _OPENBLAS[0]


@contextlib.contextmanager
def single_threaded_blas():
    """OpenBLAS on one thread for the duration: the eigenvalue's last bits depend on its thread
    count (measured: 2 threads move the base case's critical step by 1e-15 relative), and the kit
    computes it once, in its own process, for the engine process too (shpbkit.engines.messages.Job
    ``critical_dt``), so it must be the same whatever the caller's threads (engine processes run
    with OMP_NUM_THREADS=1)."""
    libs = _openblas_libraries()
    old = [lib.openblas_get_num_threads() for lib in libs]
    for lib in libs:
        lib.openblas_set_num_threads(1)
    try:
        yield
    finally:
        for lib, n in zip(libs, old):
            lib.openblas_set_num_threads(n)


def critical_time_step(model, method: str = "auto") -> float:
    """2/omega_max [s] of the assembled linear system (exact for the undamped leapfrog scheme),
    computed once per model and cached in ``model._cache['critical_dt']`` (with the solver's info
    in ``model._cache['critical_dt_info']``)."""
    cache = model._cache
    if "critical_dt" not in cache:
        K, M = assemble(model)
        with single_threaded_blas():
            w2, info = max_eigenvalue(K, M, method=method)
        cache["critical_dt"] = 2.0 / math.sqrt(w2)
        cache["critical_dt_info"] = info
    return cache["critical_dt"]
