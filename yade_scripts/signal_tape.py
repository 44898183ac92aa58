"""The per-step signals of a YADE run (gauge strains and velocities, face forces and positions),
recorded as a tape of raw numbers during the run and turned into the signals once, at its end.

What a step records (after YADE's step ``it``: forces F(it), positions x(it+1), velocities
v(it+1/2)) are the *primitives* below, one row per step; :func:`signals` makes the run's signals
from them with numpy, the same arithmetic for both readers:

  ``dot_i``, ``dot_t``   normalForce . normal of each gauge link [N] (tension negative);
  ``v*_i``, ``v*_t``     x velocity v(it+1/2) of the gauge link's two elements [m/s];
  ``f*_i``, ``f*_t``     x force F(it) on them [N];
  ``x_1``, ``x_2``       x position x(it+1) of the incident and transmitter face elements [m];
  ``vx_1``, ``vx_2``     their x velocity v(it+1/2) [m/s];
  ``F_1``, ``F_2``       the x force F(it) on them [N] (``O.forces``);
  ``c_1``, ``c_2``       the x force of each face's own bar link on it [N];
  ``d_1``, ``d_2``       the x force of the contact dashpots on it [N] (damping beta > 0, else 0).

so that P1 = -((F_1 - c_1) - d_1), P2 = (F_2 - c_2) - d_2: the force of everything but the bar
(the grains' contacts) on each face, compression positive.

Two readers fill the same rows (yade_scripts/bond_view.py, ``SHPB_YADE_BOND_READER``):

* :class:`AttributeTape`, the reference: attribute reads through boost.python every step;
* :class:`ViewTape`: one gather per step over YADE's memory (the gauge and face links' forces
  and normals, the elements' states) and two ``O.forces`` reads (the faces); the gauge elements'
  forces are the sum of their two links' (an interior bar element has no other interaction, and a
  sum of two terms does not depend on their order).  Its rows are checked bit for bit against the
  attribute reads at the first step, every ``CHECK_EVERY``-th and the last: a difference ends the
  run (:class:`bond_view.BondViewMismatch`).
"""
from __future__ import annotations

import numpy as np

from yade import O

try:
    from . import bond_view
except ImportError:   # imported as a top-level module (yade_scripts on sys.path)
    import bond_view

PRIMITIVES = ("dot_i", "dot_t", "va_i", "vb_i", "va_t", "vb_t", "fa_i", "fb_i", "fa_t", "fb_t",
              "x_1", "x_2", "vx_1", "vx_2", "F_1", "F_2", "c_1", "c_2", "d_1", "d_2")
COL = {k: n for n, k in enumerate(PRIMITIVES)}
CHECK_EVERY = 1000


def link_push(I_, body) -> float:
    """The x force of interaction I_ on ``body`` [N]: YADE's law adds -(Fn + Fs) to id1 and
    Fn + Fs to id2."""
    ph = I_.phys
    s = ph.normalForce[0] + ph.shearForce[0]
    return s if body == I_.id2 else -s


class AttributeTape:
    """The primitives through attribute reads, row by row (the reference path)."""

    kind = "attributes"

    def __init__(self, sc, n_steps, rows=True):
        """``rows``: keep a row per step (the reference path's tape; the view keeps its own)."""
        self.sc = sc
        self.rows = np.zeros((n_steps, len(PRIMITIVES))) if rows else None
        self.n = n_steps
        bodies = O.bodies
        self._gauge_bodies = list(sc.g_inc) + list(sc.g_tr)
        self._gauge_states = [bodies[b].state for b in self._gauge_bodies]
        self._face_states = [bodies[sc.inc_face].state, bodies[sc.tr_face].state]
        self._gauge_links = [sc.link_between(*sc.g_inc), sc.link_between(*sc.g_tr)]
        self._face_links = [sc.face_link(sc.inc_face), sc.face_link(sc.tr_face)]

    def row(self, out):
        """The primitives of the step just made, into ``out`` (a float array of len(PRIMITIVES))."""
        sc, forces = self.sc, O.forces
        for k, I_ in enumerate(self._gauge_links):
            out[k] = I_.phys.normalForce.dot(I_.geom.normal)
        for k, (st, b) in enumerate(zip(self._gauge_states, self._gauge_bodies)):
            out[2 + k] = st.vel[0]
            out[6 + k] = forces.f(b)[0]
        for k, (st, b, I_) in enumerate(zip(self._face_states, (sc.inc_face, sc.tr_face), self._face_links)):
            out[10 + k] = st.pos[0]
            out[12 + k] = st.vel[0]
            out[14 + k] = forces.f(b)[0]
            out[16 + k] = link_push(I_, b)
        out[18], out[19] = sc.face_damping

    def record(self, it):
        self.row(self.rows[it])

    def primitives(self):
        return self.rows


class ViewTape(AttributeTape):
    """The same rows from one gather over YADE's memory per step (see the module docstring)."""

    kind = "view"

    def __init__(self, sc, n_steps, offsets, check_every=CHECK_EVERY):
        super().__init__(sc, n_steps, rows=False)
        self.check_every = int(check_every)
        self.checks = 0
        spans = []          # (object, class, byte offset, doubles) in the raw row's order
        for I_ in self._gauge_links:
            spans += [(I_.phys, "CohFrictPhys", offsets["normal_force"], 3), (I_.geom, "ScGeom6D", offsets["normal"], 3)]
        for st in self._gauge_states:
            spans.append((st, "State", offsets["vel"], 1))
        for st in self._face_states:
            spans += [(st, "State", offsets["pos"], 1), (st, "State", offsets["vel"], 1)]
        base = sum(w for *_, w in spans)
        links = {}          # (id1, id2) -> (raw column of its Fn_x, the link), in column order

        def push(b, I_):
            """(raw column of Fn_x, of Fs_x, sign) of link I_'s x force on body b."""
            key = (I_.id1, I_.id2)
            if key not in links:
                links[key] = (base + 2 * len(links), I_)
            c = links[key][0]
            return c, c + 1, 1.0 if b == I_.id2 else -1.0

        # the force on a gauge element: its two links' pushes; on a face: its own link's
        self._push = [[push(b, sc.link_between(*pair)) for pair in ((b - 1, b), (b, b + 1))]
                      for b in self._gauge_bodies]
        self._face_push = [push(b, I_) for b, I_ in zip((sc.inc_face, sc.tr_face), self._face_links)]
        for _, I_ in links.values():
            ph = I_.phys
            spans += [(ph, "CohFrictPhys", offsets["normal_force"], 1), (ph, "CohFrictPhys", offsets["shear_force"], 1)]
        self._links = [I_ for _, I_ in links.values()]      # kept: their memory stays valid
        self._window = bond_view.Window(spans)
        self._view, self._index = self._window.view, self._window.index
        self.raw = np.zeros((n_steps, len(self._index)))
        self.faces = np.zeros((n_steps, 2))
        self.damp = np.zeros((n_steps, 2))
        self._f = O.forces.f
        self._ids = (sc.inc_face, sc.tr_face)

    def record(self, it):
        self.raw[it] = self._view[self._index]
        f, (a, b) = self._f, self._ids
        fr = self.faces[it]
        fr[0] = f(a)[0]
        fr[1] = f(b)[0]
        d = self.sc.face_damping
        if d[0] or d[1]:
            self.damp[it] = d
        if it % self.check_every == 0 or it == self.n - 1:
            self.check(it)

    def check(self, it):
        """The view's row of step ``it`` against the attribute reads, bit for bit."""
        self.checks += 1
        ref = np.zeros(len(PRIMITIVES))
        AttributeTape.row(self, ref)
        got = self._primitives(slice(it, it + 1))[0]
        bad = np.flatnonzero(ref.view(np.int64) != got.view(np.int64))
        if len(bad):
            k = int(bad[0])
            raise bond_view.BondViewMismatch(
                f"signal view: {PRIMITIVES[k]} = {got[k]!r} at step {it} differs from the attribute read "
                f"{ref[k]!r}; set {bond_view.ENV}=attributes")

    def _primitives(self, rows=slice(None)):
        raw, n = self.raw[rows], len(self.raw[rows])
        out = np.zeros((n, len(PRIMITIVES)))
        nf_i, nn_i, nf_t, nn_t = raw[:, 0:3], raw[:, 3:6], raw[:, 6:9], raw[:, 9:12]
        out[:, 0] = bond_view.dot3(nf_i.T, nn_i.T)
        out[:, 1] = bond_view.dot3(nf_t.T, nn_t.T)
        out[:, 2:6] = raw[:, 12:16]
        for k, mine in enumerate(self._push):
            tot = np.zeros(n)                      # the force container starts each step at +0
            for cn, cs, sign in mine:
                s = raw[:, cn] + raw[:, cs]
                tot = tot + (s if sign > 0 else -s)
            out[:, 6 + k] = tot
        out[:, 10] = raw[:, 16]
        out[:, 11] = raw[:, 18]
        out[:, 12] = raw[:, 17]
        out[:, 13] = raw[:, 19]
        out[:, 14:16] = self.faces[rows]
        for k, (cn, cs, sign) in enumerate(self._face_push):
            s = raw[:, cn] + raw[:, cs]
            out[:, 16 + k] = s if sign > 0 else -s
        out[:, 18:20] = self.damp[rows]
        return out

    def primitives(self):
        return self._primitives()


def make_tape(sc, n_steps):
    """The tape of the scene's reader: the view when the scene reads bonds from memory, else the
    attribute path; a layout the view does not recognise falls back (and says so)."""
    if sc.reader.kind == "view":
        try:
            return ViewTape(sc, n_steps, sc.reader.offsets)
        except bond_view.LayoutError as e:
            if bond_view.reader_choice() == "view":
                raise
            bond_view._print_warning(f"YADE signal view off ({e}); signals read through attributes (same numbers)")
    return AttributeTape(sc, n_steps)


def signals(prim, sig, dt, masses, EF, a2):
    """The run's signals (shpbkit.recording.SIGNALS) from the primitives, into ``sig``.
    ``masses`` = the four gauge elements' masses [kg] (incident a, b, transmitted a, b)."""
    c = {k: prim[:, n] for k, n in COL.items()}
    n = len(prim)
    sig["time"][:] = np.arange(n) * dt
    sig["eps_i"][:] = -c["dot_i"] / EF
    sig["eps_t"][:] = -c["dot_t"] / EF
    for g, (ma, mb) in (("i", masses[:2]), ("t", masses[2:])):
        wa = c[f"va_{g}"] - c[f"fa_{g}"] * dt / (2 * ma)
        wb = c[f"vb_{g}"] - c[f"fb_{g}"] * dt / (2 * mb)
        sig[f"v_{g}"][:] = 0.5 * ((0.0 + wa) + wb)
    sig["P1"][:] = -((c["F_1"] - c["c_1"]) - c["d_1"])
    sig["P2"][:] = (c["F_2"] - c["c_2"]) - c["d_2"]
    sig["x1"][:] = c["x_1"] - c["vx_1"] * dt + a2
    sig["x2"][:] = c["x_2"] - c["vx_2"] * dt - a2
