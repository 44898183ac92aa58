"""Fast, read-only access to the specimen bonds (and the bodies' states, the links' forces) in
YADE's own memory, guarded.

YADE has no batch accessor for interactions: reading ``geom.penetrationDepth`` and
``phys.shearForce`` of every intact bond through boost.python costs 1-3 µs per bond per step,
more than YADE's own step at 10^4 grains.  This module reads the same doubles straight from the C++
objects with one numpy gather per step:

* each object's address comes from its repr (``<ScGeom6D instance at 0x...>``);
* the byte offsets of the fields read (ScGeom6D ``penetrationDepth``, ``normal``; CohFrictPhys
  ``normalForce``, ``shearForce``, ``kn``, ``ks``; State ``pos``, ``vel``, ``angVel``, ``mass``,
  ``inertia``) are found once per scene on *scratch* interactions (two sphere pairs in a YADE scene
  of their own, reset afterwards): sentinel overlaps, directions, forces and states are written
  through the attributes, and the only offset that holds a field's sentinel in both is the field's;
* a read-only float64 numpy array spans the fields; per step one indexed gather reads every intact
  bond's penetration depth and shear force, and tau^2 is formed in Eigen's summation order
  (x^2 + (y^2 + z^2)), checked against ``Vector3.squaredNorm`` and ``dot`` at start.

The guard.  At start every bond's values are compared bit for bit with the attribute reads, and
again at every ``CHECK_EVERY``-th read.  An unknown layout (repr without an address, no unique
offset, an address outside the process's readable memory, an object of another class, a start
check that differs) is a :class:`LayoutError`: with the default reader the scene falls back to the
attribute path and says so in a ``WARNING:`` protocol line; with ``SHPB_YADE_BOND_READER=view`` it
is an error.  A mismatch during the run is a :class:`BondViewMismatch`, always an error (the steps
since the last check cannot be trusted).  So the fast path is never silently wrong.

``SHPB_YADE_BOND_READER`` (about the process, not the physics: both readers give the same bits,
tested): ``auto`` (default: the view, the attribute path if the layout is not recognised),
``view`` (the view or an error), ``attributes`` (the attribute path only).
"""
from __future__ import annotations

import ctypes
import operator
import os
import re

import numpy as np

ENV = "SHPB_YADE_BOND_READER"
CHOICES = ("auto", "view", "attributes")
CHECK_EVERY = 1000          # reads between two bitwise checks against the attributes
SCAN_BYTES = 1024           # bytes of an object searched for a field
USER_SPACE = 1 << 47        # bytes of a process's address space (x86-64): the widest window a view may span.
# A window is a numpy array over [lowest field, highest field]: nothing is copied or mapped, and only
# the fields' own addresses (each checked against /proc/self/maps) are ever read.
_ADDR = re.compile(r"^<(\w+) instance at (0x[0-9a-fA-F]+)>$")
_PEN = operator.attrgetter("penetrationDepth")
_SHEAR = operator.attrgetter("shearForce")


class LayoutError(RuntimeError):
    """This build's memory layout is not the one the view understands (nothing was read wrong)."""


class BondViewMismatch(RuntimeError):
    """The view read a value that differs from the attribute read: the run is not to be trusted."""


def reader_choice(environ=None) -> str:
    v = (os.environ if environ is None else environ).get(ENV, "").strip().lower() or "auto"
    if v not in CHOICES:
        raise ValueError(f"{ENV}={v!r} is not a bond reader: allowed {', '.join(CHOICES)}")
    return v


def address(obj) -> int:
    """The C++ address of a YADE object, from its repr."""
    m = _ADDR.match(repr(obj))
    if not m:
        raise LayoutError(f"repr {repr(obj)[:60]!r} of a {type(obj).__name__} names no address")
    return int(m.group(2), 16)


def readable_ranges():
    """(starts, ends) arrays of the readable mappings of this process (Linux /proc/self/maps),
    contiguous ones merged."""
    spans = []
    try:
        with open("/proc/self/maps") as f:
            for line in f:
                rng, perms = line.split()[:2]
                if perms[0] == "r":
                    a, b = rng.split("-")
                    spans.append((int(a, 16), int(b, 16)))
    except OSError as e:
        raise LayoutError(f"/proc/self/maps is not readable ({e}): no memory view") from None
    merged = []
    for a, b in sorted(spans):
        if merged and a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    arr = np.array(merged, dtype=np.int64).reshape(-1, 2)
    return arr[:, 0], arr[:, 1]


def _inside(ranges, lo, hi):
    """Whether every [lo, hi) (scalars or arrays) lies in one readable mapping."""
    starts, ends = ranges
    lo, hi = np.asarray(lo, dtype=np.int64), np.asarray(hi, dtype=np.int64)
    k = np.searchsorted(starts, lo, side="right") - 1
    ok = (k >= 0) & (hi <= ends[np.maximum(k, 0)])
    return bool(np.all(ok))


def _words(addr, ranges, n=SCAN_BYTES):
    if not _inside(ranges, addr, addr + n):
        raise LayoutError(f"object at {addr:#x} (+{n} bytes) is not in readable memory")
    return np.frombuffer(ctypes.string_at(addr, n), dtype=np.float64)


def _offsets_of(words_list, values_list, width):
    """Byte offsets o (multiples of 8) at which, in every object, the ``width`` doubles equal the
    given values bitwise."""
    cand = None
    for words, vals in zip(words_list, values_list):
        w = words.view(np.int64)
        v = np.asarray(vals, dtype=np.float64).view(np.int64)
        hit = np.ones(len(w) - width + 1, dtype=bool)
        for c in range(width):
            hit &= w[c:len(w) - width + 1 + c] == v[c]
        s = set((np.flatnonzero(hit) * 8).tolist())
        cand = s if cand is None else cand & s
    return sorted(cand)


def _unique(offs, what):
    if len(offs) != 1:
        raise LayoutError(f"the offset of {what} is not unique in this build: candidates {offs[:8]} "
                          f"(exactly one allowed)")
    return offs[0]


def discover_offsets():
    """Byte offsets of the fields read by the view, on scratch interactions in a scene of their own
    (scene 0, the caller's, is not touched; call it after O.reset() and before building).  Returns
    {'pen', 'normal' (ScGeom6D), 'normal_force', 'shear_force', 'kn', 'ks' (CohFrictPhys), 'pos',
    'vel', 'angVel', 'mass', 'inertia', 'ori' (State; the quaternion as Eigen stores it: x, y, z, w)}."""
    from yade import O, utils
    from yade.minieigenHP import Quaternion, Vector3
    from yade.wrapper import (Bo1_Sphere_Aabb, CohFrictMat, ForceResetter, Ig2_Sphere_Sphere_ScGeom6D,
                              InsertionSortCollider, InteractionLoop, Ip2_CohFrictMat_CohFrictMat_CohFrictPhys,
                              Law2_ScGeom6D_CohFrictPhys_CohesionMoment)
    home = O.thisScene
    k = O.addScene()
    O.switchToScene(k)
    try:
        O.engines = [ForceResetter(), InsertionSortCollider([Bo1_Sphere_Aabb()]),
                     InteractionLoop([Ig2_Sphere_Sphere_ScGeom6D()], [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys()],
                                     [Law2_ScGeom6D_CohFrictPhys_CohesionMoment()])]
        mat = O.materials.append(CohFrictMat(young=1e7, poisson=0.5, density=1000.0, isCohesive=True))
        gw, pw, sw, pens, normals, nfs, sfs, kns, kss = [], [], [], [], [], [], [], [], []
        st_vals = {"pos": [], "vel": [], "angVel": [], "mass": [], "inertia": [], "ori": []}
        # two scratch pairs with sentinel overlaps and directions, and sentinel forces
        for n_, (ov, ang, nf, sf) in enumerate((
                (0.0123456789, 0.3141592653, (1.1e3, -2.2e3, 3.3e3), (-4.4e3, 5.5e3, -6.6e3)),
                (0.0234567891, 1.2345678901, (7.7e3, 8.8e3, -9.9e3), (1.23e3, -3.21e3, 2.13e3)))):
            d = 2.0 - ov
            c = (10.0 * n_, 0.0, 0.0)
            a = O.bodies.append(utils.sphere(c, 1.0, material=mat))
            b = O.bodies.append(utils.sphere((c[0] + d * np.cos(ang), d * np.sin(ang), 0.0), 1.0, material=mat))
            I_ = utils.createInteraction(a, b)
            g, ph = I_.geom, I_.phys
            if type(g).__name__ != "ScGeom6D" or type(ph).__name__ != "CohFrictPhys":
                raise LayoutError(f"scratch interaction is {type(g).__name__}/{type(ph).__name__} "
                                  f"(ScGeom6D/CohFrictPhys expected)")
            ph.normalForce = Vector3(*nf)
            ph.shearForce = Vector3(*sf)
            ph.kn, ph.ks = 1.234567e5 * (n_ + 1), 2.345678e4 * (n_ + 1)
            st = O.bodies[a].state
            st.vel = Vector3(0.111 + n_, -0.222, 0.333)
            st.angVel = Vector3(-0.444, 0.555 + n_, -0.666)
            st.mass = 0.777 + n_
            st.inertia = Vector3(0.888, 0.999 + n_, 1.111)
            st.pos = Vector3(1.2121 + n_, 3.4343, -5.6565)
            st.ori = Quaternion(0.5 + 0.1 * n_, -0.4321, 0.1234 + n_, 0.8765)   # w, x, y, z (not normalised)
            ranges = readable_ranges()
            sw.append(_words(address(st), ranges))
            for name in st_vals:
                v = getattr(st, name)
                st_vals[name].append([v] if isinstance(v, float) else [v[i] for i in range(len(v))])
            kns.append([ph.kn])
            kss.append([ph.ks])
            gw.append(_words(address(g), ranges))
            pw.append(_words(address(ph), ranges))
            pens.append([g.penetrationDepth])
            normals.append(list(g.normal))
            nfs.append(list(ph.normalForce))
            sfs.append(list(ph.shearForce))
            if pens[-1][0] == 0.0 or nfs[-1] != list(nf) or sfs[-1] != list(sf):
                raise LayoutError("the scratch interaction did not keep its sentinel values")
        return {"pen": _unique(_offsets_of(gw, pens, 1), "ScGeom6D.penetrationDepth"),
                "normal": _unique(_offsets_of(gw, normals, 3), "ScGeom6D.normal"),
                "normal_force": _unique(_offsets_of(pw, nfs, 3), "CohFrictPhys.normalForce"),
                "shear_force": _unique(_offsets_of(pw, sfs, 3), "CohFrictPhys.shearForce"),
                "kn": _unique(_offsets_of(pw, kns, 1), "CohFrictPhys.kn"),
                "ks": _unique(_offsets_of(pw, kss, 1), "CohFrictPhys.ks"),
                **{k: _unique(_offsets_of(sw, v, len(v[0])), f"State.{k}") for k, v in st_vals.items()}}
    finally:
        O.resetThisScene()
        O.switchToScene(home)


def sq3(x, y, z):
    """|v|^2 in Eigen's order for a 3-vector (x^2 + (y^2 + z^2)); checked against Vector3.squaredNorm
    by :func:`check_arithmetic`."""
    return x * x + (y * y + z * z)


def dot3(a, b):
    """a.b in Eigen's order (a0 b0 + (a1 b1 + a2 b2)); checked by :func:`check_arithmetic`."""
    return a[0] * b[0] + (a[1] * b[1] + a[2] * b[2])


def check_arithmetic(n=2000, seed=12345):
    """The summation order of this build's Vector3.squaredNorm and dot is the one sq3/dot3 use
    (random vectors over 20 decades, bitwise); LayoutError otherwise."""
    from yade.minieigenHP import Vector3
    rng = np.random.default_rng(seed)
    v = rng.standard_normal((n, 6)) * 10.0 ** rng.integers(-10, 10, (n, 6))
    ref = np.array([Vector3(*r[:3]).squaredNorm() for r in v])
    dref = np.array([Vector3(*r[:3]).dot(Vector3(*r[3:])) for r in v])
    got = sq3(v[:, 0], v[:, 1], v[:, 2])
    dgot = dot3(v[:, :3].T, v[:, 3:].T)
    if not (np.array_equal(ref.view(np.int64), got.view(np.int64))
            and np.array_equal(dref.view(np.int64), dgot.view(np.int64))):
        raise LayoutError("Vector3.squaredNorm/dot of this build do not sum in the order x^2 + (y^2 + z^2)")


def window(addresses, widths, what="a field"):
    """A read-only float64 array from the lowest of ``addresses`` to the end of the highest field
    (nothing is copied or mapped), and the indices of every field's doubles in it, field after
    field in the given order.  Each field (``widths`` doubles at its address) must be 8-byte
    aligned and inside the process's readable memory, the whole span at most USER_SPACE bytes:
    LayoutError (naming ``what``) otherwise."""
    a = np.asarray(addresses, dtype=np.int64).reshape(-1)
    w = np.broadcast_to(np.asarray(widths, dtype=np.int64), a.shape)
    if not len(a):
        return np.zeros(1), np.zeros(0, dtype=np.int64)
    if (a % 8).any():
        raise LayoutError(f"{what}: not 8-byte aligned, no float64 view")
    if not _inside(readable_ranges(), a, a + 8 * w):
        raise LayoutError(f"{what}: not in readable memory")
    lo, hi = int(a.min()), int((a + 8 * w).max())
    if hi - lo > USER_SPACE:
        raise LayoutError(f"{what}: spans {hi - lo} bytes of address space (at most {USER_SPACE} allowed)")
    view = np.ctypeslib.as_array((ctypes.c_double * ((hi - lo) // 8)).from_address(lo))
    view.flags.writeable = False
    first = np.cumsum(w) - w
    return view, np.repeat((a - lo) // 8, w) + (np.arange(int(w.sum())) - np.repeat(first, w))


class AttributeReader:
    """The reference path: attribute reads through boost.python (map over the kept objects)."""

    kind = "attributes"

    def __init__(self, geoms, phys):
        from yade.minieigenHP import Vector3
        self._sqnorm = Vector3.squaredNorm
        self.geoms, self.phys = geoms, phys          # numpy object arrays, every bond
        self.select(np.arange(len(geoms)))

    def select(self, keep):
        self._g = self.geoms[keep]
        self._p = self.phys[keep]

    def read(self):
        """(penetrationDepth, |shearForce|^2) of the selected bonds, float arrays."""
        n = len(self._g)
        pen = np.fromiter(map(_PEN, self._g), float, n)
        tau2 = np.fromiter(map(self._sqnorm, map(_SHEAR, self._p)), float, n)
        return pen, tau2


class ViewReader(AttributeReader):
    """The same numbers from one gather over the objects' memory, checked against the attributes."""

    kind = "view"

    def __init__(self, geoms, phys, offsets=None, check_every=CHECK_EVERY):
        self.offsets = offsets or discover_offsets()
        check_arithmetic()
        for g, ph in zip(geoms, phys):
            if type(g).__name__ != "ScGeom6D" or type(ph).__name__ != "CohFrictPhys":
                raise LayoutError(f"a bond is {type(g).__name__}/{type(ph).__name__} (ScGeom6D/CohFrictPhys expected)")
        ga = np.array([address(g) for g in geoms], dtype=np.int64)
        pa = np.array([address(p) for p in phys], dtype=np.int64)
        self.check_every = int(check_every)
        self.reads = 0
        self.checks = 0
        n = len(ga)
        self._view, index = window(np.concatenate([ga + self.offsets["pen"], pa + self.offsets["shear_force"]]),
                                   np.repeat([1, 3], n), "a bond's fields")
        self._pen_all = index[:n]
        self._sf_all = index[n:].reshape(n, 3)
        super().__init__(geoms, phys)
        try:
            self.validate()
        except BondViewMismatch as e:   # at start nothing was computed from the view: a layout problem
            raise LayoutError(str(e)) from None
        self.checks = 0

    def select(self, keep):
        super().select(keep)
        self._n = len(keep)
        self._flat = np.concatenate([self._pen_all[keep], self._sf_all[keep].T.ravel()])  # pen, x, y, z

    def read(self):
        """(penetrationDepth, |shearForce|^2) of the selected bonds: one gather (pen, shear x, y, z);
        every ``check_every``-th read first checks the view against the attributes."""
        self.reads += 1
        if self.reads % self.check_every == 0:
            self.validate()
        return self._read()

    def _read(self):
        g = self._view[self._flat]        # (fancy indexing: a third of np.take's call cost)
        n = self._n
        s = g[n:].reshape(3, n)
        q = s * s
        return g[:n], q[0] + (q[1] + q[2])   # = sq3(x, y, z), elementwise the same operations

    def validate(self):
        """Bitwise equality of the view's values and the attribute reads, every selected bond."""
        self.checks += 1
        if not self._n:
            return
        pen_v, tau2_v = self._read()
        s = self._view[self._flat[self._n:]].reshape(3, self._n).T
        pen_a, tau2_a = AttributeReader.read(self)
        sf_a = np.array([tuple(p.shearForce) for p in self._p], dtype=float).reshape(-1, 3)
        for name, a, b in (("penetrationDepth", pen_a, pen_v), ("shearForce", sf_a, s),
                           ("|shearForce|^2", tau2_a, tau2_v)):
            bad = np.flatnonzero((a.view(np.int64) != b.view(np.int64)).reshape(len(a), -1).any(axis=1))
            if len(bad):
                raise BondViewMismatch(
                    f"bond view: {name} of {len(bad)} of {len(a)} bonds differs from the attribute read at "
                    f"check {self.checks} (first: {b.reshape(len(b), -1)[bad[0]].tolist()} read, "
                    f"{a.reshape(len(a), -1)[bad[0]].tolist()} true); set {ENV}=attributes")


def prepare(choice=None):
    """Before a scene is built (just after O.reset()): the reader choice and, unless it is
    'attributes', this build's offsets (or the LayoutError that stands for them)."""
    choice = choice or reader_choice()
    if choice == "attributes":
        return choice, None
    try:
        return choice, discover_offsets()
    except LayoutError as e:
        return choice, e


def make_reader(geoms, phys, warn=None, prepared=None):
    """The bond reader the environment asks for (:data:`ENV`), over the bonds' geom and phys objects
    (numpy object arrays); ``prepared`` from :func:`prepare`; ``warn(text)`` reports a fallback."""
    choice, offsets = prepared or prepare()
    if choice == "attributes":
        return AttributeReader(geoms, phys)
    try:
        if isinstance(offsets, LayoutError):
            raise offsets
        return ViewReader(geoms, phys, offsets=offsets)
    except LayoutError as e:
        if choice == "view":
            raise LayoutError(f"{ENV}=view: {e}") from None
        (warn or _print_warning)(f"YADE bond view off ({e}); reading bonds through attributes "
                                 f"(same numbers, slower)")
        return AttributeReader(geoms, phys)


def _print_warning(text):
    print(f"WARNING: {text}", flush=True)


class Fields:
    """A read-only float64 window over chosen fields of many C++ objects of one class (offsets from
    :func:`discover_offsets`), and one gather per field.  The objects (Python wrappers holding the
    C++ objects) are kept, so their memory stays valid."""

    def __init__(self, objects, cls, fields, offsets):
        """``fields``: {name: width in doubles}; ``offsets``: {name: byte offset}."""
        self.objects = list(objects)
        for o in self.objects:
            if type(o).__name__ != cls:
                raise LayoutError(f"an object is {type(o).__name__} ({cls} expected)")
        addrs = np.array([address(o) for o in self.objects], dtype=np.int64)
        names, n = list(fields), len(addrs)
        self.view, index = window(np.concatenate([addrs + offsets[k] for k in names]),
                                  np.repeat([fields[k] for k in names], n), f"a {cls} field")
        self.index, at = {}, 0
        for k in names:
            self.index[k] = index[at:at + n * fields[k]].reshape(n, fields[k])
            at += n * fields[k]

    def get(self, name, sel=None):
        """(n, width) array of the field of the objects ``sel`` (indices; default all)."""
        idx = self.index[name] if sel is None else self.index[name][sel]
        return self.view[idx]


class GroupSums:
    """:func:`seqsum` for groups that do not change (the bodies' parts): the table's layout is
    made once, a call is one scatter and one cumulative sum."""

    def __init__(self, groups, n_groups):
        groups = np.asarray(groups, dtype=np.int64)
        count = np.bincount(groups, minlength=n_groups)[:n_groups]
        self.shape = (n_groups, int(count.max(initial=0)) + 1)
        order = np.argsort(groups, kind="stable")
        g = groups[order]
        start = np.concatenate([[0], np.cumsum(count)[:-1]])
        self.order, self.rows, self.cols = order, g, np.arange(len(g)) - start[g] + 1

    def __call__(self, values):
        table = np.zeros(self.shape)
        table[self.rows, self.cols] = values[self.order]
        return np.cumsum(table, axis=1)[:, -1].tolist()


def seqsum(values, groups, n_groups):
    """Per group, 0.0 + v_1 + v_2 + ... in the order given (what a Python loop ``tot[g] += v``
    gives, bit for bit: np.cumsum is sequential).  One cumulative sum along the rows of a
    (n_groups, longest + 1) table that holds each group's values in order after a leading 0.0, the
    rest padded with 0.0 (adding +0.0 to a sum that starts at +0.0 changes no bit)."""
    values = np.asarray(values, dtype=float)
    groups = np.asarray(groups, dtype=np.int64)
    count = np.bincount(groups, minlength=n_groups)[:n_groups]
    table = np.zeros((n_groups, int(count.max(initial=0)) + 1))
    if len(values):
        order = np.argsort(groups, kind="stable")
        g = groups[order]
        start = np.concatenate([[0], np.cumsum(count)[:-1]])
        table[g, np.arange(len(g)) - start[g] + 1] = values[order]
    return np.cumsum(table, axis=1)[:, -1].tolist()


class Window:
    """One read-only float64 window over chosen fields of C++ objects of any classes, read by one
    gather: ``spans`` = [(object, class name, byte offset from :func:`discover_offsets`, width in
    doubles)], in the order the gather returns them (``w.view[w.index]``).  The objects are kept,
    so their memory stays valid; each field's address is checked against the process's readable
    memory and the class of its object against ``class name``."""

    def __init__(self, spans):
        self.objects = [sp[0] for sp in spans]
        for obj, cls, _, _ in spans:
            if type(obj).__name__ != cls:
                raise LayoutError(f"an object is {type(obj).__name__} ({cls} expected)")
        self.view, self.index = window([address(sp[0]) + int(sp[2]) for sp in spans], [sp[3] for sp in spans])
