"""Quasi-static tests of the specimen (lattice of any resolution, or packing) on YADE, for the
calibration (./shpb calibrate).

* compression: left platen fixed, right platen pushed by delta = 1e-4 l_SA, frictionless platens
  (uniaxial stress, free sides), then held until the response is static; K = F/delta;
* tension: platens glued to the end grains by normal-only bonds (free to slide laterally), pulled
  apart until the lattice breaks under the kit's parabolic criterion; F_peak = the largest force.

Both use the specimen's own bodies and bonds from the engine-neutral model (the bar elements are
removed, the two bar faces become displacement-controlled platens).  YADE's non-viscous local
damping (0.3) removes the dynamics; it does not change static equilibrium.

Loading rates are set in periods T = 2 sqrt(m_SA / K_SA) of the specimen (twice its wave transit
time), the same number of periods at every resolution: mass and stiffness of the specimen do not
depend on the resolution, so T does not either, and the tests are as quasi-static at N_side = 25 as
at 7 (docs/calibration.md: the platen force spread and a test at half the rate).
"""
from __future__ import annotations

import math

import numpy as np

import yade_adapter as Y
from yade import O
from yade.minieigenHP import Vector3

from shpbkit import model as M

LOCAL_DAMPING = 0.3


def strength_guess(p) -> float:
    """A first guess of c_S = F_peak/S_t that sets the tension test's loading rate: 7 bd_strength
    for the paper's lattice (the value every stored 7-row was measured with), scaled with the paper's
    section count 2 (n-1) cos45 + (2n-1) bd_strength for other resolutions; for a packing 0.45 times
    its own section factor (about the lattice's ratio)."""
    if p.specimen == "packing":
        m = M.build_model(p.replace(reading="paper", ks_kn=p.ks_kn), calib={"c_K": 1.0, "c_S": 1.0})
        return 0.45 * M.packing_section_factor(m.pos[m.ids_grains], m.inter_pairs[m.bond_index] - m.ids_grains[0],
                                               p.bar_length + p.specimen_length / 2)
    sec = lambda n: 2 * (n - 1) * math.cos(math.pi / 4) + (2 * n - 1) * p.bd_strength  # noqa: E731
    return 7 * p.bd_strength * (sec(p.specimen_resolution) / sec(7))


def _platen_scene(model: M.Model, glue: bool):
    dt = M.time_step(model)
    sc = Y.Scene(model, dt)
    keep = set(model.face_body) | set(int(g) for g in model.ids_grains)
    sc.erase_bodies([b.id for b in O.bodies if b.id not in keep])
    left, right = model.face_body
    for pl in (left, right):
        st = O.bodies[pl].state
        st.blockedDOFs = "xyzXYZ"
        st.vel = Vector3(0, 0, 0)
    O.engines[-1].damping = LOCAL_DAMPING
    if glue:  # normal-only glue between platens and end grains
        for (i, j), kd in zip(model.inter_pairs, model.inter_kind):
            if kd == M.FACE_CONTACT:
                sc.bond(i, j, model.kn_ab, 0.0, 0.0)
    return sc


def _platen_forces(sc):
    """(left, right) platen forces, compression positive."""
    return sc.face_force(sc.inc_face, -1.0), sc.face_force(sc.tr_face, +1.0)


def stiffness_test(model: M.Model, strain: float = 1e-4, ramp_periods: float = 40.0, hold_periods: float = 40.0):
    """Axial stiffness K [N/m] of the lattice between frictionless platens (mu = 0 for the test)."""
    if model.params.mu != 0:
        model = M.build_model(model.params.replace(mu=0.0), calib=model.calibration)
    sc = _platen_scene(model, glue=False)
    p = model.params
    delta = strain * p.specimen_length
    T = 2 * p.specimen_length * math.sqrt(p.specimen_mass / (model.K_target * p.specimen_length ** 2))
    n_ramp = int(ramp_periods * T / O.dt)
    n_hold = int(hold_periods * T / O.dt)
    right = O.bodies[sc.tr_face].state
    right.vel = Vector3(-delta / (n_ramp * O.dt), 0, 0)
    O.run(n_ramp, True)
    right.vel = Vector3(0, 0, 0)
    hist = []
    import builtins
    builtins._shpb_step = lambda: hist.append(_platen_forces(sc))
    O.run(n_hold, True)
    builtins._shpb_step = lambda: None
    h = np.array(hist[len(hist) // 2:])
    # lateral strain: mean y of the top row of grains minus that of the bottom row
    g = [int(x) for x in model.ids_grains]
    y0 = model.pos[g, 1]
    band = 1e-9 if model.params.specimen != "packing" else model.D / 2   # the outer row; a packing: a band
    top, bot = [b for b, y in zip(g, y0) if y > y0.max() - band], [b for b, y in zip(g, y0) if y < y0.min() + band]
    height = lambda: (np.mean([O.bodies[b].state.pos[1] for b in top]) - np.mean([O.bodies[b].state.pos[1] for b in bot]))
    eps_y = height() / (y0.max() - y0.min()) - 1.0
    moved = O.bodies[sc.inc_face].state.pos[0] - O.bodies[sc.tr_face].state.pos[0] + p.specimen_length + model.element_length
    F = h.mean(axis=0)
    return dict(K=float(F.mean() / moved), F_left=float(F[0]), F_right=float(F[1]), delta=float(moved),
                poisson=float(eps_y / (moved / p.specimen_length)),
                spread=float(np.ptp(h.mean(axis=1)) / abs(F.mean())), steps=n_ramp + n_hold)


def tension_test(model: M.Model, periods_to_failure: float = 100.0, compression: bool = False):
    """Peak force [N] of a quasi-static direct tension test (glued platens); with ``compression``
    the same test pushing (frictionless platens): the lattice's compressive strength."""
    if compression and model.params.mu != 0:
        model = M.build_model(model.params.replace(mu=0.0), calib=model.calibration)
    sc = _platen_scene(model, glue=not compression)
    p = model.params
    T = 2 * p.specimen_length * math.sqrt(p.specimen_mass / (model.K_target * p.specimen_length ** 2))
    d_fail = model.F_t_target / model.K_target  # expected displacement at failure
    n_fail = int(periods_to_failure * T / O.dt)
    sgn = -1.0 if compression else 1.0
    right = O.bodies[sc.tr_face].state
    right.vel = Vector3(sgn * d_fail / (n_fail * O.dt), 0, 0)
    st = {"peak": 0.0, "at": (0.0, 0.0), "last": 0.0, "steps": 0}

    def step():
        sc.check_bonds()
        fl, fr = _platen_forces(sc)
        f = 0.5 * (fl + fr) * (-sgn)  # positive in the direction of loading
        st["last"] = f
        if f > st["peak"]:
            st["peak"], st["at"] = f, (fl * -sgn, fr * -sgn)

    import builtins
    builtins._shpb_step = step
    chunk = max(1, n_fail // 20)
    for _ in range(400):
        O.run(chunk, True)
        st["steps"] += chunk
        if sc.failures and st["last"] < 0.5 * st["peak"]:
            break
    builtins._shpb_step = lambda: None
    modes = [x[2] for x in sc.failures]
    return dict(F_peak=st["peak"], F_left=st["at"][0], F_right=st["at"][1],
                failures=len(sc.failures), tensile=modes.count(0), shear=modes.count(1), steps=st["steps"],
                spread_at_peak=float(abs(st["at"][0] - st["at"][1]) / max(st["peak"], 1e-300)),
                first_failure_type=(M.INTERACTION_NAMES[model.inter_kind[model.bond_index[sc.failures[0][1]]]]
                                    if sc.failures else None))
