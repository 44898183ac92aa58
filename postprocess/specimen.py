"""The specimen's response from the pulses at the faces (paper eqs 43-47, docs/model.md) and the energy check.

Arrays in, arrays out.  Sign convention of the kit: bar strains tension positive; forces P1, P2,
specimen stress and strain compression positive; displacements and velocities positive along +x.

With tension-positive bar strains a right-running wave has particle velocity ``v = -c0 eps`` and
a left-running one ``v = +c0 eps``, so at the faces

    P1 = -EF (eps_i + eps_r)        P2 = -EF eps_t                                (eqs 43-44)
    v1 = -c0 (eps_i - eps_r)        v2 = -c0 eps_t
    u1 = -c0 int (eps_i - eps_r) dt u2 = -c0 int eps_t dt,  eps_SA = (u1 - u2)/l_SA  (eqs 45-47)

(the paper writes the same with compression-positive strains and no minus signs).

Strain-rate formulas, each labelled by what it computes (with this sign convention):
    "eps_dot = -c0 (eps_i - eps_r - eps_t) / l_SA"   all three waves, (v1 - v2)/l_SA
    "eps_dot = 2 c0 eps_r / l_SA"                     reflected wave only (assumes equilibrium)
    "eps_dot = -2 c0 (eps_i - eps_t) / l_SA"          incident and transmitted (assumes equilibrium)
Stress formulas: "sigma = P1 / A_SA" (front face), "sigma = P2 / A_SA" (back face),
"sigma = (P1 + P2) / (2 A_SA)" (mean).  The strain matching each rate is its time integral.
"""
from __future__ import annotations

from typing import Dict, Mapping, Optional, Tuple

import math

import numpy as np

from .waves import cumulative

RATE_3 = "eps_dot = -c0 (eps_i - eps_r - eps_t) / l_SA"
RATE_R = "eps_dot = 2 c0 eps_r / l_SA"
RATE_IT = "eps_dot = -2 c0 (eps_i - eps_t) / l_SA"
STRESS_FRONT = "sigma = P1 / A_SA"
STRESS_BACK = "sigma = P2 / A_SA"
STRESS_MEAN = "sigma = (P1 + P2) / (2 A_SA)"
RATE_FORMULAS = (RATE_3, RATE_R, RATE_IT)
STRESS_FORMULAS = (STRESS_FRONT, STRESS_BACK, STRESS_MEAN)

# the specimen's share of the run's energy accounting (schema ENERGY_TERMS), see internal_energy
SPECIMEN_ENERGY_TERMS = ("kinetic_specimen", "elastic_specimen", "friction_work", "damping_work",
                         "bond_failure_loss", "elastic_contacts")


def face_forces(eps_i: np.ndarray, eps_r: np.ndarray, eps_t: np.ndarray, EF: float):
    """(P1, P2) [N], compression positive, from the pulses at the faces (eqs 43-44)."""
    return -EF * (np.asarray(eps_i) + eps_r), -EF * np.asarray(eps_t)


def face_motion(eps_i: np.ndarray, eps_r: np.ndarray, eps_t: np.ndarray, dt: float, c0: float):
    """(v1, v2, u1, u2): face velocities [m/s] and displacements [m], positive along +x."""
    v1 = -c0 * (np.asarray(eps_i) - eps_r)
    v2 = -c0 * np.asarray(eps_t)
    return v1, v2, cumulative(v1, dt), cumulative(v2, dt)


def strain_rates(eps_i, eps_r, eps_t, c0: float, l_SA: float) -> Dict[str, np.ndarray]:
    """The three strain-rate formulas [1/s], keyed by their formula (compression positive)."""
    eps_i, eps_r, eps_t = (np.asarray(x) for x in (eps_i, eps_r, eps_t))
    return {RATE_3: -c0 * (eps_i - eps_r - eps_t) / l_SA,
            RATE_R: 2.0 * c0 * eps_r / l_SA,
            RATE_IT: -2.0 * c0 * (eps_i - eps_t) / l_SA}


def strains(rates: Mapping[str, np.ndarray], dt: float) -> Dict[str, np.ndarray]:
    """The strain matching each rate formula: its time integral from the start of the record."""
    return {k: cumulative(v, dt) for k, v in rates.items()}


def stresses(P1: np.ndarray, P2: np.ndarray, area: float) -> Dict[str, np.ndarray]:
    """Front-face, back-face and mean stress [Pa], keyed by their formula."""
    return {STRESS_FRONT: np.asarray(P1) / area, STRESS_BACK: np.asarray(P2) / area,
            STRESS_MEAN: (np.asarray(P1) + P2) / (2.0 * area)}


def equilibrium_ratio(P1: np.ndarray, P2: np.ndarray, floor: float = 0.05) -> np.ndarray:
    """R(t) = P2/P1, NaN where |P1| is below ``floor`` times its peak (meaningless there)."""
    P1 = np.asarray(P1, dtype=float)
    P2 = np.asarray(P2, dtype=float)
    big = np.abs(P1) >= floor * np.max(np.abs(P1)) if P1.size and np.max(np.abs(P1)) > 0 else np.zeros(P1.shape, bool)
    out = np.full(P1.shape, np.nan)
    out[big] = P2[big] / P1[big]
    return out


def equilibrium_error(P1: np.ndarray, P2: np.ndarray, level: float = 0.2,
                      floor: float = 0.0) -> Optional[float]:
    """One equilibrium measure: mean |P1 - P2| over mean (P1 + P2)/2, taken over the samples
    where the mean force exceeds ``level`` times its peak (0 = perfect equilibrium).  None when
    the mean force never exceeds ``floor`` [N] (no load: nothing to compare)."""
    Pm = 0.5 * (np.asarray(P1) + P2)
    if Pm.size == 0 or np.max(Pm) <= max(floor, 0.0):
        return None
    sel = Pm >= level * np.max(Pm)
    return float(np.mean(np.abs(np.asarray(P1)[sel] - np.asarray(P2)[sel])) / np.mean(Pm[sel]))


def direct_strain(face_x_incident: np.ndarray, face_x_transmitted: np.ndarray, l_SA: float) -> np.ndarray:
    """Specimen strain from the recorded face positions, compression positive:
    (l0 - l(t))/l_SA with l = x_transmitted_face - x_incident_face."""
    gap = np.asarray(face_x_transmitted, dtype=float) - np.asarray(face_x_incident, dtype=float)
    return (gap[0] - gap) / l_SA


def peak(x: np.ndarray, t: np.ndarray) -> Tuple[float, float, int]:
    """(max value, its time, its index)."""
    i = int(np.nanargmax(x))
    return float(x[i]), float(t[i]), i


def interface_work(P1: np.ndarray, P2: np.ndarray, x1: np.ndarray, x2: np.ndarray, dt: float,
                   t_eval: float, t0: float = 0.0) -> float:
    """The work the two bar faces do on the specimen up to ``t_eval`` [J] (simulations: the face
    forces and positions are recorded every step):

        W = int (P1 v1 - P2 v2) dt,      v = dx/dt of each face (central differences)

    with P1, P2 compression positive and x along the bar axis.  This is the energy the specimen
    (and its face contacts) took from the bars, whatever the bars' waves look like: unlike
    E_i - E_r - E_t from the gauges it does not count the bars' own ripple between gauge and face
    (docs/model.md, "The crushing energy's estimators").  Rectangle rule over the samples t < t_eval."""
    P1, P2 = np.asarray(P1, float), np.asarray(P2, float)
    v1, v2 = np.gradient(np.asarray(x1, float), dt), np.gradient(np.asarray(x2, float), dt)
    n = int(min(len(P1), max(0, math.ceil((t_eval - t0) / dt - 1e-9))))
    return float(np.sum((P1[:n] * v1[:n] - P2[:n] * v2[:n])) * dt)


def internal_energy(energy: Mapping[str, np.ndarray], t_eval: float) -> Optional[Dict[str, float]]:
    """The specimen's absorbed energy from the run's own energy accounting, at time ``t_eval``.

    What the waves count as E_kr = E_i - (E_r + E_t) is the net energy that crossed the two bar
    faces into the specimen until the waves' windows close, i.e. everything that is not carried
    by the bars' waves.  In the run's accounting that is

        E_kr_internal = kinetic_specimen + elastic_specimen + friction_work + damping_work
                        + bond_failure_loss + elastic_contacts

    (the specimen's kinetic energy includes its rigid translation; ``elastic_contacts`` holds the
    bar-face contacts and the striker-bar contact, which is unloaded once the striker has left,
    long before ``t_eval``).  Equivalently: total minus the striker's and both bars' kinetic and
    elastic energy.  Terms missing from the file count as 0 and are listed under 'missing'.
    Linear interpolation in /energy/time; None without /energy."""
    if "energy/time" not in energy:
        return None
    te = np.asarray(energy["energy/time"], dtype=float)
    if te.size == 0:
        return None
    t_eval = float(min(max(t_eval, te[0]), te[-1]))
    parts = {}
    missing = []
    for k in SPECIMEN_ENERGY_TERMS:
        key = "energy/" + k
        if key in energy:
            parts[k] = float(np.interp(t_eval, te, np.asarray(energy[key], dtype=float)))
        else:
            missing.append(k)
    out = {"t_eval": t_eval, "E_kr_internal": float(sum(parts.values())), "parts": parts, "missing": missing}
    diss = [k for k in ("friction_work", "damping_work", "bond_failure_loss") if k in parts]
    out["E_dissipated"] = float(sum(parts[k] for k in diss))
    if "energy/total" in energy:
        tot = np.asarray(energy["energy/total"], dtype=float)
        out["total_drift"] = float((tot[-1] - tot[0]) / tot[0]) if tot[0] else None
        out["total_drift_J"] = float(tot[-1] - tot[0])
    return out


BOND_UTILISATION_NEEDS = ("snapshots/time", "snapshots/grain_position", "geometry/grain_initial_position",
                          "geometry/bond_pairs", "geometry/bond_S_t")


def bond_utilisation(result: Mapping) -> Optional[Dict[str, float]]:
    """The largest utilisation of the parabolic failure criterion over the bonds at the snapshots
    taken before the first bond failure (all snapshots if none fails) (docs/model.md, "The specimen"): u = max(N / S_t, tau / sqrt((m - 1) S_t (S_t - N))), 1 = failure,
    with m = sqrt(1 + n), N tension positive.

    N = kn (L - L0) is exact while a bond is intact (it starts stress-free at its initial length
    L0); the shear displacement of the contact point is linearised about the initial
    configuration, u_s = t0 . (x_j - x_i) - (L0/2)(theta_i + theta_j), tau = ks |u_s|, with kn, ks
    of the bond's type from /run (kn_ab, ks_ab, kn_bd, ks_bd).  Sampled at the snapshots only, so
    a peak between two snapshots is missed: a lower bound of the largest utilisation.  After the
    first failure the linearisation no longer holds (and the run has reached 1 anyway).
    Returns {"max": u, "time": t [s], "bond": index, "snapshots": count used} or None when the
    file lacks what it needs (lab records, a specimen without bonds)."""
    if any(k not in result for k in BOND_UTILISATION_NEEDS):
        return None
    run = result.get("run") or {}
    params = result.get("params") or {}
    n = params.get("n")
    try:
        kn = {0: float(run["kn_ab"]), 1: float(run["kn_bd"])}
        ks = {0: float(run["ks_ab"]), 1: float(run["ks_bd"])}
        n = float(n)
    except (KeyError, TypeError, ValueError):
        return None
    pairs = np.asarray(result["geometry/bond_pairs"], dtype=np.int64)
    if pairs.ndim != 2 or pairs.shape[0] == 0:
        return None
    pos = np.asarray(result["snapshots/grain_position"], dtype=float)           # (M, G, 2)
    p0 = np.asarray(result["geometry/grain_initial_position"], dtype=float)      # (G, 2)
    G = p0.shape[0]
    if pairs.min() < 0 or pairs.max() >= G or pos.ndim != 3 or pos.shape[1] != G:
        return None
    M = pos.shape[0]
    rot = np.asarray(result["snapshots/grain_rotation"], float) if "snapshots/grain_rotation" in result \
        else np.zeros((M, G))
    btype = np.asarray(result["geometry/bond_type"], int) if "geometry/bond_type" in result \
        else np.zeros(len(pairs), int)
    St = np.asarray(result["geometry/bond_S_t"], dtype=float)
    intact = np.asarray(result["snapshots/bond_intact"], bool) if "snapshots/bond_intact" in result \
        else np.ones((M, len(pairs)), bool)
    ts = np.asarray(result["snapshots/time"], dtype=float)
    tf = np.asarray(result["failures/time"], dtype=float) if "failures/time" in result else np.zeros(0)
    keep = ts < tf.min() if tf.size else np.ones(M, bool)
    if not keep.any():
        return None
    ts, pos, rot, intact = ts[keep], pos[keep], rot[keep], intact[keep]
    i, j = pairs[:, 0], pairs[:, 1]
    d0 = p0[j] - p0[i]
    L0 = np.hypot(d0[:, 0], d0[:, 1])
    if not np.all(L0 > 0):
        return None
    t0 = np.stack([-d0[:, 1], d0[:, 0]], axis=1) / L0[:, None]
    kn_b = np.where(btype == 1, kn[1], kn[0])
    ks_b = np.where(btype == 1, ks[1], ks[0])
    d = pos[:, j] - pos[:, i]                                                   # (M, B, 2)
    N = kn_b * (np.hypot(d[..., 0], d[..., 1]) - L0)
    us = np.einsum("mbk,bk->mb", d - d0[None], t0) - 0.5 * L0 * (rot[:, i] + rot[:, j])
    tau = ks_b * np.abs(us)
    from .criterion import Criterion             # the engines' criterion
    u = np.where(intact, Criterion(n).utilisation(N, tau, St), -np.inf)
    m_, b_ = divmod(int(np.argmax(u)), u.shape[1])
    if not u[m_, b_] > -np.inf:
        return None
    return {"max": float(u[m_, b_]), "time": float(ts[m_]), "bond": int(b_), "snapshots": int(len(ts))}
