"""YADE adapter: scene from the engine-neutral model, the parabolic failure criterion, recording.

Thin on purpose: every number comes from :func:`shpbkit.model.build_model`; this module only maps
it onto YADE objects (CohFrictMat / CohFrictPhys / Law2_ScGeom6D_CohFrictPhys_CohesionMoment),
checks the criterion on every intact specimen bond at every step, records, and writes the result
file through :mod:`postprocess.schema`.

YADE mapping
  * bar and striker elements: spheres of radius a/2 (x only, ``blockedDOFs='yzXYZ'``); the two
    bar elements touching the specimen are Boxes (one face touching many grains);
  * grains: spheres (disks) with ``blockedDOFs='zXY'`` and 2D-rod mass and inertia set by hand;
  * bar links: explicit cohesive interactions (kn = EF/a, adhesion 1e30 N: never break);
  * specimen bonds (a-b, b-d): explicit cohesive interactions with kn, ks from the calibration and
    adhesion 1e30 N, so that YADE never breaks them itself: the kit's criterion does;
  * contacts that appear during the run get their stiffness from the materials (Ip2:
    kn = E*R for equal materials, ks = poisson*kn): young is chosen so that kn equals the model's.
"""
from __future__ import annotations

import math
import operator
import os

import numpy as np

import yade_scripts.quick_start  # noqa: F401  (YADE imported without IPython: see its docstring)
import yade  # noqa: F401  (library mode: no network port is opened)
from yade import O, utils
from yade.wrapper import (Box, Bo1_Box_Aabb, Bo1_Sphere_Aabb, CohFrictMat, ForceResetter,
                          Ig2_Box_Sphere_ScGeom6D, Ig2_Sphere_Sphere_ScGeom6D, InsertionSortCollider,
                          InteractionLoop, Ip2_CohFrictMat_CohFrictMat_CohFrictPhys,
                          Law2_ScGeom6D_CohFrictPhys_CohesionMoment, MatchMaker, NewtonIntegrator,
                          PyRunner)
from yade.minieigenHP import Vector3

try:
    from . import bond_view, kernel, signal_tape
except ImportError:   # imported as a top-level module (yade_scripts on sys.path)
    import bond_view
    import kernel
    import signal_tape
from shpbkit import model as M
from shpbkit.criterion import envelope, failure_mode, violated
from shpbkit.engines.base import user_command
from shpbkit.recording import Recording

BIG = 1e30  # adhesion [N] of bonds that the engine must never break by itself
_count = np.count_nonzero   # (bad.any() costs several times more on a few hundred bonds)
_ID1, _ID2 = operator.attrgetter("id1"), operator.attrgetter("id2")


def engine_version() -> str:
    import yade.config
    return f"YADE {yade.config.version}"


def elastic_energy(ph) -> float:
    """Fn^2/(2 kn) + Fs^2/(2 ks) of one interaction [J]."""
    e = ph.normalForce.squaredNorm() / (2 * ph.kn)
    return e + ph.shearForce.squaredNorm() / (2 * ph.ks) if ph.ks > 0 else e


class Scene:
    """A built YADE scene for one model, with the bookkeeping the recorder needs."""

    def __init__(self, model: M.Model, dt: float, warn=None):
        """``warn(text)``: where a fallback of the bond reader is reported (default: a ``WARNING:``
        protocol line on stdout)."""
        self.m = model
        p = model.params
        O.reset()
        prepared = bond_view.prepare()   # the bond reader's offsets, on a scratch scene (scene 0 untouched)
        O.dt = dt
        O.trackEnergy = True
        a = model.element_length
        Rg = model.D / 2
        k = model.k_link
        # materials: Ip2 gives kn = E*R for equal materials
        self.mat_bar = O.materials.append(CohFrictMat(young=k / (a / 2), poisson=0.0, density=1.0,
                                                      frictionAngle=0.0, isCohesive=True, label="bar"))
        self.mat_grain = O.materials.append(CohFrictMat(young=model.kn_ab / Rg, poisson=p.ks_kn, density=1.0,
                                                        frictionAngle=math.atan(p.mu_grain), isCohesive=True,
                                                        label="grain"))
        self.mat_face = O.materials.append(CohFrictMat(young=model.kn_ab / Rg, poisson=p.ks_kn, density=1.0,
                                                       frictionAngle=math.atan(p.mu), isCohesive=True,
                                                       label="face"))
        ids = []
        H = model.face_half_height  # box half-height: twice the specimen's half-height, so that
        # grains pushed sideways during fracture stay on the face
        for b in range(len(model.kind)):
            x, y = model.pos[b]
            if b in model.face_body:
                body = utils.box(center=(x, y, 0), extents=(a / 2, H, H), material=self.mat_face, fixed=False)
            else:
                mat = self.mat_grain if model.kind[b] == M.GRAIN else self.mat_bar
                body = utils.sphere((x, y, 0), model.radius[b], material=mat)
            body.state.mass = float(model.mass[b])
            I = float(model.inertia[b])
            body.state.inertia = Vector3(I, I, I)
            body.state.blockedDOFs = "zXY" if model.kind[b] == M.GRAIN else "yzXYZ"
            body.state.vel = Vector3(float(model.velocity[b, 0]), float(model.velocity[b, 1]), 0)
            ids.append(O.bodies.append(body))
        assert ids == list(range(len(model.kind)))
        self.law = Law2_ScGeom6D_CohFrictPhys_CohesionMoment(traceEnergy=True)
        ip2 = Ip2_CohFrictMat_CohFrictMat_CohFrictPhys(
            setCohesionNow=False, setCohesionOnNewContacts=False,
            frictAngle=MatchMaker(matches=((self.mat_face, self.mat_grain, math.atan(p.mu)),
                                           (self.mat_grain, self.mat_grain, math.atan(p.mu_grain)),
                                           (self.mat_bar, self.mat_bar, 0.0)), algo="min"))
        import builtins
        builtins._shpb_step = lambda: None  # replaced by the run's recorder
        self.runner = PyRunner(iterPeriod=1, command="_shpb_step()", label="shpbStep")
        O.engines = [
            ForceResetter(),
            InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()], verletDist=0.1 * Rg),
            InteractionLoop([Ig2_Sphere_Sphere_ScGeom6D(), Ig2_Box_Sphere_ScGeom6D()], [ip2], [self.law]),
            self.runner,
            NewtonIntegrator(damping=0.0, gravity=(0, 0, 0)),
        ]
        # explicit interactions: bar links and specimen bonds (contacts are left to the collider)
        self.bonds = []          # YADE interaction objects of the specimen bonds, model order
        self.links = []          # and of the bar links (never broken)
        for (i, j), kd, kn, ks in zip(model.inter_pairs, model.inter_kind, model.inter_kn, model.inter_ks):
            if kd == M.LINK:
                self.links.append(self.bond(i, j, kn, ks, 0.0))
            elif kd in (M.BOND_AB, M.BOND_BD):
                self.bonds.append(self.bond(i, j, kn, ks, p.mu_grain))
        self._link_of = {(min(I_.id1, I_.id2), max(I_.id1, I_.id2)): I_ for I_ in self.links}
        self.face_damping = (0.0, 0.0)   # x force of the contact dashpots on the two faces this step [N]
        self.St = [float(s_) for s_ in model.inter_St[model.bond_index]]
        self.alive = [True] * len(self.bonds)
        self.bm = model.bm
        # every bond's objects and constants once, as arrays: selecting the intact ones is then a numpy
        # mask, not a Python loop over all bonds (10^4 grains: 3 10^4 bonds, thousands of failure steps)
        nbd = len(self.bonds)
        self._all_geoms = np.empty(nbd, dtype=object)
        self._all_phys = np.empty(nbd, dtype=object)
        self._all_geoms[:] = [b.geom for b in self.bonds]
        self._all_phys[:] = [b.phys for b in self.bonds]
        self._all_kn = np.array([ph.kn for ph in self._all_phys], dtype=float)
        self._all_unp = np.array([ph.unp for ph in self._all_phys], dtype=float)
        self._all_St = np.array(self.St, dtype=float)
        self._alive = np.ones(nbd, dtype=bool)
        self.reader = bond_view.make_reader(self._all_geoms, self._all_phys, warn=warn, prepared=prepared)
        self._kernel = None      # the kit's compiled criterion (yade_scripts/kernel.py), with the view only
        if self.reader.kind == "view":
            try:
                self._kernel = kernel.load()
            except kernel.KernelError as e:
                (warn or bond_view._print_warning)(f"YADE kernel off ({e}); the criterion through numpy (same numbers)")
        self._select_intact()
        self.failures = []       # (time, bond, mode, N, tau)
        self.failure_loss = 0.0
        self.damping_work = 0.0
        self.grains = [int(g) for g in model.ids_grains]
        inc, tr = model.ids_incident, model.ids_transmitted
        self.inc_face, self.tr_face = int(inc[-1]), int(tr[0])
        (self.g_inc, self.g_tr) = [tuple(int(v) for v in g) for g in model.gauge_links]
        self.part = {int(b): int(model.kind[b]) for b in range(len(model.kind))}
        self._is_grain = [int(k) == M.GRAIN for k in model.kind]
        self._views = None       # bodies' states and links' + bonds' phys in YADE's memory (energies, snapshots)
        if self.reader.kind == "view":
            try:
                self._views = self._make_views(self.reader.offsets)
            except bond_view.LayoutError as e:
                (warn or bond_view._print_warning)(f"YADE state view off ({e}); energies and snapshots read "
                                                   f"through attributes (same numbers, slower)")
        self._energy_calls = 0
        self._snapshot_calls = 0
        self._prev_calls = 0

    @staticmethod
    def bond(i, j, kn, ks, tan_phi):
        """An explicit cohesive interaction between bodies i and j that YADE never breaks by itself
        (adhesion BIG), stress-free at creation (also across a gap); friction tan_phi once its
        cohesion is gone."""
        I_ = utils.createInteraction(int(i), int(j))
        ph = I_.phys
        ph.kn, ph.ks = float(kn), float(ks)
        ph.normalAdhesion = ph.shearAdhesion = BIG
        ph.cohesionBroken = False
        ph.fragile = True
        ph.unp = I_.geom.penetrationDepth
        ph.tangensOfFrictionAngle = float(tan_phi)
        return I_

    # ---- the per-step work ------------------------------------------------------------------------
    def check_bonds(self):
        """Parabolic criterion (paper eq 51, shpbkit.criterion) on every intact bond.

        The hot loop of the kit.  While a bond is intact the law gives exactly
        N = kn (unp - penetrationDepth) (tension positive), so N needs one value per bond; the
        values come from ``self.reader`` (yade_scripts/bond_view.py: one gather over YADE's memory,
        checked bitwise against the attribute reads, or the attribute reads themselves) and the
        criterion is evaluated in one call of the kit's kernel (yade_scripts/kernel.py: the same
        operations as numpy's, the same bits; its values checked against the attribute reads at the
        first and every ``check_every``-th read) or on numpy arrays."""
        if not len(self._idx):
            return
        kc = self._kcheck
        if kc is not None:
            r = self.reader
            r.reads += 1
            count = kc()
            if r.reads % r.check_every == 0 or r.reads == 1:
                self._validate_kernel()
            if not count:
                return
            pen, tau2, bad = kc.pen, kc.tau2, kc.bad
            N = self._kn * (self._unp - pen)
        else:
            pen, tau2 = self.reader.read()
            N = self._kn * (self._unp - pen)
            bad = violated(N, tau2, self._s, self._env)
            if not _count(bad):
                return
        # booked at the time of the force evaluation that found it (step O.iter - 1, just made):
        # the signals' time it * dt, as LIGGGHTS's add-on books it
        t = (O.iter - 1) * O.dt
        for j in np.flatnonzero(bad):
            self.fail(int(self._idx[j]), float(N[j]), math.sqrt(tau2[j]), t)
        self._select_intact()

    def _validate_kernel(self):
        """The kernel's penetration depths and |shear|^2 against the attribute reads, bit for bit."""
        r, kc = self.reader, self._kcheck
        r.checks += 1
        pen_a, tau2_a = bond_view.AttributeReader.read(r)
        for name, a, b in (("penetrationDepth", pen_a, kc.pen), ("|shearForce|^2", tau2_a, kc.tau2)):
            bad = np.flatnonzero(a.view(np.int64) != b.view(np.int64))
            if len(bad):
                raise bond_view.BondViewMismatch(
                    f"bond view (kernel): {name} of {len(bad)} of {len(a)} bonds differs from the attribute read "
                    f"at check {r.checks} (first: {b[bad[0]]!r} read, {a[bad[0]]!r} true); "
                    f"set {bond_view.ENV}=attributes")

    def _select_intact(self):
        """Arrays of the intact bonds for check_bonds (kn and unp of an intact bond never change)."""
        keep = np.flatnonzero(self._alive)
        self._idx = keep
        self.reader.select(keep)
        self._kn = self._all_kn[keep]
        self._unp = self._all_unp[keep]
        self._s = self._all_St[keep]
        self._env = envelope(self._s, self.bm)
        self._kcheck = None if self._kernel is None else \
            kernel.Check(self._kernel, self.reader._view, self.reader._flat, self._kn, self._unp, self._s, self._env)

    def fail(self, k, N, tau, t):
        """Break bond k: no cohesion from now on (compression and Coulomb friction only).

        The energy the bond cannot keep is booked as bond_failure_loss at once: the elastic energy
        before, minus that of the force the cohesionless contact keeps (compression kn*overlap of a
        pair that overlaps, shear capped at the Coulomb limit; nothing for a pair with a gap, which
        the law erases next step)."""
        I_ = self.bonds[k]
        ph = I_.phys
        kn = ph.kn
        before = elastic_energy(ph)
        ph.cohesionBroken = True
        ph.normalAdhesion = 0.0
        ph.shearAdhesion = 0.0
        ph.unp = 0.0
        # what the law will carry from the next step on: compression only (pairs that overlap), and
        # shear within the Coulomb limit; a pair with a gap is erased by the law
        un = I_.geom.penetrationDepth
        if un > 0:
            ph.normalForce = I_.geom.normal * (kn * un)
            cap = ph.tangensOfFrictionAngle * kn * un
            nrm = ph.shearForce.norm()
            if nrm > cap:
                ph.shearForce = ph.shearForce * (cap / nrm)
        else:
            ph.normalForce = Vector3(0, 0, 0)
            ph.shearForce = Vector3(0, 0, 0)
        self.failure_loss += before - elastic_energy(ph)
        self.alive[k] = False
        self._alive[k] = False
        self.failures.append((t, k, failure_mode(N, tau, self.St[k], self.bm), N, tau))

    def apply_damping(self):
        """Global (C = alpha m, C* = alpha I) and contact (cn = beta kn, cs = beta ks) viscous damping
        of the specimen, explicit form of paper eqs 26-37; their work is booked."""
        p = self.m.params
        dt = O.dt
        if p.alpha > 0:
            for g in self.grains:
                st = O.bodies[g].state
                f = st.vel * (-p.alpha * st.mass)
                tq = st.angVel * (-p.alpha * st.inertia[2])
                O.forces.addF(g, f)
                O.forces.addT(g, tq)
                self.damping_work += (-f.dot(st.vel) - tq.dot(st.angVel)) * dt
        if p.beta > 0:
            fd = {self.inc_face: 0.0, self.tr_face: 0.0}
            for I_ in O.interactions:
                if not I_.isReal:
                    continue
                i, j = I_.id1, I_.id2
                if self.part[i] != M.GRAIN and self.part[j] != M.GRAIN:
                    continue
                si, sj = O.bodies[i].state, O.bodies[j].state
                g = I_.geom
                nrm = g.normal
                c = g.contactPoint
                vi = si.vel + si.angVel.cross(c - si.pos)
                vj = sj.vel + sj.angVel.cross(c - sj.pos)
                dv = vj - vi
                vn = dv.dot(nrm)
                vt = dv - nrm * vn
                f = nrm * (p.beta * I_.phys.kn * vn) + vt * (p.beta * I_.phys.ks)
                O.forces.addF(i, f)
                O.forces.addF(j, -f)
                if i in fd:
                    fd[i] += f[0]
                if j in fd:
                    fd[j] -= f[0]
                O.forces.addT(i, (c - si.pos).cross(f))
                O.forces.addT(j, (c - sj.pos).cross(-f))
                self.damping_work += f.dot(dv) * dt
            self.face_damping = (fd[self.inc_face], fd[self.tr_face])

    def link_between(self, i, j):
        """The bar link between elements i and j (a LayoutError if they are not linked)."""
        try:
            return self._link_of[(min(i, j), max(i, j))]
        except KeyError:
            raise bond_view.LayoutError(f"bodies {i} and {j} are not joined by a bar link") from None

    def face_link(self, face):
        """The bar link of a face element to the rest of its bar."""
        inc, tr = self.m.ids_incident, self.m.ids_transmitted
        return self.link_between(int(inc[-2]), face) if face == self.inc_face else self.link_between(face, int(tr[1]))

    def face_force(self, body, sign):
        """Sum of x-forces of the grains on a bar face element, compression positive: ``sign`` is -1
        for the incident face (pushed towards -x), +1 for the transmitter face.  Per interaction
        (normalForce + shearForce)[0] acts on id2, minus on id1; summed in withBody's order (the
        same bits as adding the vectors first: x components only, two reads fewer)."""
        tot = 0.0
        grain = self._is_grain
        for I_ in O.interactions.withBody(body):
            i2 = I_.id2
            if i2 == body:
                if not grain[I_.id1] or not I_.isReal:
                    continue
                ph = I_.phys
                tot += ph.normalForce[0] + ph.shearForce[0]
            else:
                if not grain[i2] or not I_.isReal:
                    continue
                ph = I_.phys
                tot -= ph.normalForce[0] + ph.shearForce[0]
        return sign * tot

    # ---- the state one step before a snapshot -------------------------------------------------
    PREV_CHECK_EVERY = 100     # prev_velocities() calls between two bitwise checks of the fast path

    def prev_velocities(self):
        """Every body's velocity and angular velocity now, as an (n_bodies, 6) array: read just after
        YADE's step N-1 (or before the first step) it is v(N-1/2), w(N-1/2), which the snapshot after
        step N uses (whole-step velocities, kinetic energy).  From the state view when there is one
        (the first and every PREV_CHECK_EVERY-th call checked bit for bit against the attributes)."""
        if not self._views_valid():
            return self._prev_attributes()
        self._prev_calls += 1
        sv = self._views["states"]
        fast = sv.view[self._views["vel6"]]
        if self._prev_calls % self.PREV_CHECK_EVERY == 1:
            ref = self._prev_attributes()
            if not np.array_equal(ref.view(np.int64), fast.view(np.int64)):
                raise bond_view.BondViewMismatch(
                    f"state view: velocities differ from the attribute path's (call {self._prev_calls}); "
                    f"set {bond_view.ENV}=attributes")
        return fast

    def _prev_attributes(self):
        bodies = O.bodies
        out = np.zeros((len(self.m.kind), 6))
        for b in range(len(self.m.kind)):
            body = bodies[b]
            if body is not None:
                st = body.state
                out[b, :3] = tuple(st.vel)
                out[b, 3:] = tuple(st.angVel)
        return out

    # ---- snapshots ------------------------------------------------------------------------------
    SNAPSHOT_CHECK_EVERY = 100   # grain_snapshot() calls between two bitwise checks of the fast path

    def grain_snapshot(self, dt, prev):
        """The grains' state at the whole step, read just after YADE's step N: positions
        x(N) = x(N+1) - v(N+1/2) dt, velocities v(N) = (v(N-1/2) + v(N+1/2))/2 (``prev``: the
        :meth:`prev_velocities` read after step N-1) and rotations phi(N) = phi(N+1) - w(N+1/2) dt,
        as arrays (G, 2), (G, 2), (G,) in the model's grain order.  From the state view when there
        is one (checked bit for bit against the attribute path at the first and every
        SNAPSHOT_CHECK_EVERY-th call), else through attributes."""
        if not self._views_valid():
            return self._grain_snapshot_attributes(dt, prev)
        self._snapshot_calls += 1
        fast = self._grain_snapshot_view(dt, prev)
        if self._snapshot_calls % self.SNAPSHOT_CHECK_EVERY == 1:
            for name, a, b in zip(("position", "velocity", "rotation"), self._grain_snapshot_attributes(dt, prev), fast):
                if not np.array_equal(a.view(np.int64), b.view(np.int64)):
                    raise bond_view.BondViewMismatch(
                        f"state view: grain {name} differs from the attribute path's (call {self._snapshot_calls}); "
                        f"set {bond_view.ENV}=attributes")
        return fast

    def _grain_snapshot_view(self, dt, prev):
        V = self._views
        g = V["grain"]
        sv = V["states"]
        pos, vel = sv.get("pos", g), sv.get("vel", g)
        w = sv.get("angVel", g)[:, 2]
        v0 = prev[g]
        n = len(g)
        P = np.empty((n, 2))
        Vel = np.empty((n, 2))
        P[:, 0] = pos[:, 0] - vel[:, 0] * dt
        P[:, 1] = pos[:, 1] - vel[:, 1] * dt
        Vel[:, 0] = 0.5 * (v0[:, 0] + vel[:, 0])
        Vel[:, 1] = 0.5 * (v0[:, 1] + vel[:, 1])
        return P, Vel, self._rotation_view(sv.get("ori", g), w, dt)

    _EPS = float(np.finfo(float).eps)

    def _rotation_view(self, q, w, dt):
        """phi(N) = angle * axis_z - w dt of each grain from its orientation quaternion (x, y, z, w
        as Eigen stores it), as Eigen's AngleAxis(quaternion) makes it: n = |(x, y, z)|,
        angle = 2 atan2(n, |w|), axis = (x, y, z)/n, negated if w < 0.  Grains with n below the
        machine epsilon (Eigen switches to stableNorm there), or n = 0, go through toAngleAxis."""
        x, y, z, qw = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
        n = np.sqrt(x * x + (y * y + z * z))
        small = n < self._EPS
        safe = np.where(small, 1.0, n)
        ang = 2.0 * np.arctan2(n, np.abs(qw))
        axz = np.where(qw < 0, -z / safe, z / safe)
        phi = ang * axz
        if small.any():
            states = self._views["grain_states"]
            for k in np.flatnonzero(small).tolist():
                a, ax = states[k].ori.toAngleAxis()
                phi[k] = a * ax[2]
        return phi - w * dt

    def _grain_snapshot_attributes(self, dt, prev):
        bodies = O.bodies
        G = len(self.grains)
        P, Vel, R = np.empty((G, 2)), np.empty((G, 2)), np.empty(G)
        for n_, g in enumerate(self.grains):
            st = bodies[g].state
            v, v0 = st.vel, prev[g]
            P[n_] = (st.pos[0] - v[0] * dt, st.pos[1] - v[1] * dt)
            Vel[n_] = (0.5 * (v0[0] + v[0]), 0.5 * (v0[1] + v[1]))
            ang, ax = st.ori.toAngleAxis()
            R[n_] = ang * ax[2] - st.angVel[2] * dt
        return P, Vel, R

    # ---- energies -------------------------------------------------------------------------------
    ENERGY_CHECK_EVERY = 100   # energies() calls between two bitwise checks of the fast path

    def energies(self, prev):
        """Energies at the whole step N, read just after YADE's step N (velocities at N+1/2; ``prev``:
        v(N-1/2), w(N-1/2) from :meth:`prev_velocities` after step N-1).  Kinetic energy is
        1/2 m v(N-1/2).v(N+1/2): with the potential energy at x(N) this is the quantity the leapfrog
        scheme conserves exactly for linear springs.

        With the memory views (yade_scripts/bond_view.py) the same sums in the same order from
        numpy arrays; the first call and every ENERGY_CHECK_EVERY-th are checked bit for bit against
        the attribute path (:meth:`_energies_attributes`), a difference stops the run."""
        if not self._views_valid():
            return self._energies_attributes(prev)
        self._energy_calls += 1
        fast = self._energies_view(prev)
        if self._energy_calls % self.ENERGY_CHECK_EVERY == 1:
            ref = self._energies_attributes(prev)
            bad = [k for k in ref if np.float64(ref[k]).view(np.int64) != np.float64(fast[k]).view(np.int64)]
            if bad:
                raise bond_view.BondViewMismatch(
                    f"state view: energy {bad[0]} = {fast[bad[0]]!r} differs from the attribute path's "
                    f"{ref[bad[0]]!r} (call {self._energy_calls}); set {bond_view.ENV}=attributes")
        return fast

    def _views_valid(self):
        """The views stand for the scene as built: no body erased through :meth:`erase_bodies`
        (calibrate_lattice erases the bars).  A body erased behind the scene's back is caught by the
        bitwise checks against the attribute path (the attribute path skips it, the view does not)."""
        return self._views is not None

    def erase_bodies(self, ids):
        """Erase bodies from the scene (the bar elements, for a test between platens): the memory
        views no longer stand for it, energies and snapshots go through attributes."""
        for b in ids:
            O.bodies.erase(int(b))
        self._views = None

    def _make_views(self, off):
        nb = len(self.m.kind)
        self._nb = nb
        states = [O.bodies[b].state for b in range(nb)]
        sv = bond_view.Fields(states, "State", {"pos": 3, "vel": 3, "angVel": 3, "mass": 1, "inertia": 3, "ori": 4}, off)
        inters = self.links + self.bonds
        pv = bond_view.Fields([I_.phys for I_ in inters], "CohFrictPhys",
                              {"normal_force": 3, "shear_force": 3, "kn": 1, "ks": 1}, off)
        code = np.array([I_.id1 * nb + I_.id2 for I_ in inters], dtype=np.int64)
        order = np.argsort(code, kind="stable")
        part = np.array([self.part[b] for b in range(nb)], dtype=np.int64)
        grain = np.array(self.grains, dtype=np.int64)
        return {"states": sv, "phys": pv, "codes": code[order], "slots": order, "n_links": len(self.links),
                "part": part, "grain": grain, "other": np.flatnonzero(part != M.GRAIN),
                "grain_states": [states[b] for b in grain.tolist()],
                "mass": sv.get("mass")[:, 0].copy(), "I2": sv.get("inertia")[:, 2].copy(),
                "vel6": np.hstack([sv.index["vel"], sv.index["angVel"]]),
                "kin_sums": bond_view.GroupSums(part, 4)}

    def _energies_view(self, prev):
        V = self._views
        nb = self._nb
        part, gi, oi = V["part"], V["grain"], V["other"]
        sv = V["states"]
        vel = sv.get("vel")
        m, I2 = V["mass"], V["I2"]
        w1 = sv.get("angVel")[:, 2]
        e = np.empty(nb)
        # grains: 1/2 m v0.v1 + 1/2 I w0 w1
        g = gi
        v0 = prev[g]
        e[g] = 0.5 * m[g] * bond_view.dot3((v0[:, 0], v0[:, 1], v0[:, 2]), (vel[g, 0], vel[g, 1], vel[g, 2])) \
            + 0.5 * I2[g] * v0[:, 5] * w1[g]
        # bar and striker elements: x only
        o = oi
        e[o] = 0.5 * m[o] * vel[o, 0] * prev[o, 0]
        kin = V["kin_sums"](e)
        # elastic energy of every real interaction, in the container's order
        reals = O.interactions.all(True)
        n = len(reals)
        id1 = np.fromiter(map(_ID1, reals), np.int64, n)
        id2 = np.fromiter(map(_ID2, reals), np.int64, n)
        codes, slots = V["codes"], V["slots"]
        code = id1 * nb + id2
        pos = np.minimum(np.searchsorted(codes, code), max(len(codes) - 1, 0))
        slot = slots[pos] if len(codes) else np.zeros(n, np.int64)
        hit = (codes[pos] == code) if len(codes) else np.zeros(n, bool)
        nl = V["n_links"]
        bond_k = slot - nl
        alive = np.concatenate([self._alive, [False]])            # (index -1: no bonds at all)
        hit &= (slot < nl) | alive[np.where(bond_k >= 0, bond_k, -1)]   # a broken bond's phys may be new
        ee = np.empty(n)
        if hit.any():
            pv = V["phys"]
            s = slot[hit]
            nf, sf = pv.get("normal_force", s), pv.get("shear_force", s)
            kn, ks = pv.get("kn", s)[:, 0], pv.get("ks", s)[:, 0]
            en = bond_view.sq3(nf[:, 0], nf[:, 1], nf[:, 2]) / (2 * kn)
            pos_ks = ks > 0
            es = np.zeros_like(en)
            es[pos_ks] = bond_view.sq3(sf[pos_ks, 0], sf[pos_ks, 1], sf[pos_ks, 2]) / (2 * ks[pos_ks])
            ee[hit] = np.where(pos_ks, en + es, en)
        for j in np.flatnonzero(~hit).tolist():
            ee[j] = elastic_energy(reals[j].phys)
        pi, pj = part[id1], part[id2]
        cat = np.where(pi != pj, 4, np.where(pi == M.GRAIN, 3, pi))   # 0-2 striker/bars, 3 specimen, 4 contacts
        el = bond_view.seqsum(ee, cat, 5)
        return {"kinetic_striker": kin[M.STRIKER], "kinetic_incident": kin[M.INCIDENT],
                "kinetic_specimen": kin[M.GRAIN], "kinetic_transmitted": kin[M.TRANSMITTED],
                "elastic_striker": el[M.STRIKER], "elastic_incident": el[M.INCIDENT],
                "elastic_specimen": el[3], "elastic_transmitted": el[M.TRANSMITTED],
                "elastic_contacts": el[4], "friction_work": self.law.plasticDissipation(),
                "damping_work": self.damping_work, "bond_failure_loss": self.failure_loss}

    def _energies_attributes(self, prev):
        """energies() through attribute reads (the reference path)."""
        kin = [0.0] * 4
        for b in O.bodies:
            st = b.state
            v1 = st.vel
            v0 = prev[b.id]
            if self.part[b.id] == M.GRAIN:
                e = 0.5 * st.mass * Vector3(v0[0], v0[1], v0[2]).dot(v1) + 0.5 * st.inertia[2] * v0[5] * st.angVel[2]
            else:
                e = 0.5 * st.mass * v1[0] * v0[0]
            kin[self.part[b.id]] += e
        el = {"striker": 0.0, "incident": 0.0, "transmitted": 0.0, "specimen": 0.0, "contacts": 0.0}
        names = ("striker", "incident", "transmitted")
        for I_ in O.interactions:
            if not I_.isReal:
                continue
            e = elastic_energy(I_.phys)
            pi, pj = self.part[I_.id1], self.part[I_.id2]
            if pi != pj:  # striker-bar, bar-bar and face-grain contacts
                el["contacts"] += e
            else:         # links inside the striker or a bar (its face element included), or grain-grain
                el["specimen" if pi == M.GRAIN else names[pi]] += e
        fric = self.law.plasticDissipation()
        out = {"kinetic_striker": kin[M.STRIKER], "kinetic_incident": kin[M.INCIDENT],
               "kinetic_specimen": kin[M.GRAIN], "kinetic_transmitted": kin[M.TRANSMITTED],
               "elastic_striker": el["striker"], "elastic_incident": el["incident"],
               "elastic_specimen": el["specimen"], "elastic_transmitted": el["transmitted"],
               "elastic_contacts": el["contacts"], "friction_work": fric, "damping_work": self.damping_work,
               "bond_failure_loss": self.failure_loss}
        return out


# ---------------------------------------------------------------------------------------------------
# one run: the engine's part of the run template (shpbkit.engines.base.Engine.run)
# ---------------------------------------------------------------------------------------------------
ENGINE_KNOBS = {"out": "", "progress": 1}   # table columns that are not model parameters


def _print(line: str):
    print(line, flush=True)


def simulate(model: M.Model, rec: Recording, options=None, emit=_print) -> dict:
    """Build the YADE scene of ``model`` and advance it ``rec.n_steps`` steps of ``rec.dt``,
    filling ``rec`` (:func:`run_scene`); returns YADE's own /run attributes."""
    return run_scene(Scene(model, rec.dt), rec)


def run_scene(sc: "Scene", rec: Recording) -> dict:
    """Advance a built scene ``rec.n_steps`` steps, filling ``rec``.

    Per step (after YADE's step ``it``: forces of step it, positions x(it+1), velocities
    v(it+1/2)): the criterion on every intact bond, one row of the signal tape
    (yade_scripts/signal_tape.py: the signals are made of it at the end); every ``rec.every``
    steps a snapshot (grains at the whole step, which bonds are intact, energies), which uses the
    velocities read one step before it, v(it-1/2)."""
    model = sc.m
    p = model.params
    dt = rec.dt
    nsteps, every = rec.n_steps, rec.every
    snap_t, gpos, gvel, grot, intact = rec.snap_t, rec.grain_position, rec.grain_velocity, rec.grain_rotation, \
        rec.bond_intact
    energy = rec.energy
    rec.failures = sc.failures
    has_specimen = p.specimen != "none"   # a lattice or a packing between the bars
    damp = p.alpha > 0 or p.beta > 0
    grains = sc.grains
    tape = signal_tape.make_tape(sc, nsteps)
    check = sc.check_bonds if has_specimen else (lambda: None)
    record = tape.record
    tick = rec.tick
    before = every - 1                      # the step before a snapshot: v(it-1/2) is read after it
    prev = sc.prev_velocities()             # v(-1/2): the initial velocities, for the snapshot of step 0

    # The recorder runs from Python between YADE's steps (cheaper than a PyRunner, and the same
    # forces: it sees step N's interaction forces, and a bond it breaks is cohesionless from step
    # N+1 on, exactly as from a PyRunner placed before NewtonIntegrator).  Damping, which must add
    # forces before the integration, keeps the PyRunner.
    import builtins
    if damp:
        builtins._shpb_step = sc.apply_damping
    else:
        O.engines = [e for e in O.engines if e is not sc.runner]
    step = O.step
    try:
        for it in range(nsteps):
            step()
            check()
            record(it)
            k, r = divmod(it, every)
            if r == 0:
                snap_t[k] = it * dt
                if len(grains):
                    gpos[k], gvel[k], grot[k] = sc.grain_snapshot(dt, prev)
                intact[k] = sc.alive
                for name, v in sc.energies(prev).items():
                    energy[name][k] = v
            if r == before:
                prev = sc.prev_velocities()
            tick(it)
    finally:
        builtins._shpb_step = lambda: None
    bodies = O.bodies
    masses = [bodies[b].state.mass for b in list(sc.g_inc) + list(sc.g_tr)]
    signal_tape.signals(tape.primitives(), rec.sig, dt, masses, p.bar_EF, model.element_length / 2)
    return dict(integrator="YADE NewtonIntegrator (leapfrog), damping=0",
                contact_law="Law2_ScGeom6D_CohFrictPhys_CohesionMoment + kit parabolic criterion")

def read_table_row(table_line=None):
    """``utils.readParamsFromTable`` with every model parameter's default (plus the engine knobs
    ``out`` and ``progress``); ``table_line`` is 'FILE:LINE' (default: YADE_BATCH, or no table:
    the base case).  Returns ``yade.params.table``."""
    from shpbkit.params import DEFAULTS
    utils.readParamsFromTable(tableFileLine=table_line, noTableOk=True, **dict(DEFAULTS.to_full_dict(), **ENGINE_KNOBS))
    from yade.params import table
    return table


def run_table(table):
    """One case from the parameters read by readParamsFromTable: validate, run, write.  Returns
    the result path (``table.out``, else the row's description + '.h5', else shpb_base.h5)."""
    from shpbkit.params import DEFAULTS, parse_params
    try:
        description = O.tags["description"] if O.tags["line"] != "l!" else ""
    except (KeyError, IndexError):  # no table: no description
        description = ""
    if len(description) >= 2 and description[0] == description[-1] and description[0] in "'\"":
        description = description[1:-1]  # YADE keeps a quoted description's quotes; the kit's reader drops them
    from shpbkit.engines import get_engine
    from shpbkit.engines.messages import Job
    params = parse_params({k: getattr(table, k) for k in DEFAULTS.to_full_dict()})
    out = os.path.abspath(table.out or ((description or "shpb_base") + ".h5"))
    job = Job(engine="yade", params=params.to_dict(), out=out, description=description,
              progress=bool(table.progress), command=user_command())
    return get_engine("yade").run(job, _print)
