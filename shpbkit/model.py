"""The engine-neutral model of the modified split Hopkinson bar (docs/model.md, "The bar" and "The specimen").

:func:`build_model` turns :class:`~shpbkit.params.Params` into plain numpy arrays: bodies (kind,
position, radius, mass, inertia), the initial interactions (bar links, the striker contact, the
specimen's a-b and b-d bonds, the bar-face contacts) with their stiffnesses and strengths, and the
stiffnesses of contacts that appear during the run.  Both engine adapters build their scene from
this and nothing else.

Coordinates: x along the bar axis, from the striker towards the transmitter bar; y across; the
incident bar occupies 0 <= x <= l, its specimen face is at x = l.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np

from .params import READINGS, Params
from . import calibration

from .kinds import (BAR_CONTACT, BOND_AB, BOND_BD, FACE_CONTACT, GRAIN, INCIDENT, INTERACTION_NAMES,  # noqa: F401
                    KIND_NAMES, LINK, STRIKER, STRIKER_CONTACT, TRANSMITTED, bond_counts, grain_count)

N_SIDE = 7  # 7x7 corner grains + 6x6 centre grains = 85 (the default specimen_resolution)


@dataclass(frozen=True)
class Model:
    params: Params
    # bars
    element_length: float          # a = l/N [m]
    element_mass: float            # m/N [kg]
    k_link: float                  # EF/a [N/m]
    c0: float                      # sqrt(EF*l/m) [m/s]
    n_striker: int
    # specimen
    s: float                       # lattice spacing along x between corner grains [m]
    D: float                       # grain diameter [m]
    F_SA: float                    # specimen cross-section [m^2]
    kn_ab: float                   # a-b (and dynamic contact) normal stiffness [N/m]
    ks_ab: float
    kn_bd: float
    ks_bd: float
    S_t: float                     # a-b tensile limit [N]
    K_target: float                # lam*EF/l_SA [N/m]
    F_t_target: float              # sigma_r*F_SA [N]
    calibration: Dict = field(repr=False)
    # bodies
    kind: np.ndarray = field(repr=False)        # (nb,) int
    index_in_part: np.ndarray = field(repr=False)  # (nb,) 1-based element number, or grain number 0..84
    pos: np.ndarray = field(repr=False)         # (nb, 2) [m]
    radius: np.ndarray = field(repr=False)      # (nb,) [m] half element length for bar elements
    mass: np.ndarray = field(repr=False)        # (nb,) [kg]
    inertia: np.ndarray = field(repr=False)     # (nb,) [kg m^2] about z
    velocity: np.ndarray = field(repr=False)    # (nb, 2) initial [m/s]
    face_body: tuple = ()                       # bodies that are bar faces touching grains (boxes)
    n_side: int = N_SIDE                        # lattice corner grains per side (specimen_resolution)
    n_corner: int = N_SIDE ** 2                 # corner grains (they come first); 0 for a packing
    face_half_height: float = 0.0               # half-height of a bar-face box [m]: twice the specimen's
    # initial interactions
    inter_pairs: np.ndarray = field(default=None, repr=False)   # (ni, 2) body ids
    inter_kind: np.ndarray = field(default=None, repr=False)    # (ni,)
    inter_kn: np.ndarray = field(default=None, repr=False)
    inter_ks: np.ndarray = field(default=None, repr=False)
    inter_St: np.ndarray = field(default=None, repr=False)      # tensile limit [N] (inf for links, 0 for contacts)
    _cache: Dict = field(default_factory=dict, repr=False, compare=False)  # derived values (critical dt)

    # ---- convenience ---------------------------------------------------------------------------
    @property
    def ids_striker(self):
        return np.flatnonzero(self.kind == STRIKER)

    @property
    def ids_incident(self):
        return np.flatnonzero(self.kind == INCIDENT)

    @property
    def ids_transmitted(self):
        return np.flatnonzero(self.kind == TRANSMITTED)

    @property
    def ids_grains(self):
        return np.flatnonzero(self.kind == GRAIN)

    @property
    def bond_index(self):
        """Indices into inter_* of the specimen bonds (a-b then b-d)."""
        return np.flatnonzero((self.inter_kind == BOND_AB) | (self.inter_kind == BOND_BD))

    @property
    def gauge_links(self):
        """(incident, transmitted) gauge links: body pairs between elements N/2 and N/2+1."""
        h = self.params.bar_elements // 2
        inc, tr = self.ids_incident, self.ids_transmitted
        return (inc[h - 1], inc[h]), (tr[h - 1], tr[h])

    @property
    def gauge_to_face(self):
        """Distance from each gauge to the bar's specimen face [m] (incident, transmitted)."""
        h = self.params.bar_elements // 2
        return (self.params.bar_elements - h) * self.element_length, h * self.element_length

    @property
    def m_striker(self):
        return self.n_striker * self.element_mass

    @property
    def criterion(self):
        """The bonds' failure criterion (:class:`shpbkit.criterion.Criterion` of ``params.n``)."""
        from .criterion import Criterion
        return Criterion.of(self.params)

    @property
    def bm(self) -> float:
        """Parabolic-criterion factor (m - 1) with m = sqrt(1 + n): ``criterion.m_minus_1``."""
        return self.criterion.m_minus_1


def lattice_positions(s: float, D: float, x0: float = 0.0, n_side: int = N_SIDE):
    """Grain centres of the centred square lattice (docs/model.md, "The specimen" [reading]).

    Returns (pos (G,2), corner (G,) bool, ij (G,2) int lattice indices), G = grain_count(n_side)
    (85 for 7): corner grains first, row-major (j = row along y, i along x), then centre grains.
    x0 is the left face of the specimen (left corner grains touch it); y = 0 on the axis."""
    pos, corner, ij = [], [], []
    h = (n_side - 1) // 2   # 3 for the paper's lattice
    for j in range(n_side):
        for i in range(n_side):
            pos.append((x0 + D / 2 + i * s, (j - h) * s)); corner.append(True); ij.append((2 * i, 2 * j))
    for j in range(n_side - 1):
        for i in range(n_side - 1):
            pos.append((x0 + D / 2 + (i + 0.5) * s, (j - (h - 0.5)) * s)); corner.append(False)
            ij.append((2 * i + 1, 2 * j + 1))
    return np.array(pos), np.array(corner), np.array(ij)


def lattice_bonds(ij: np.ndarray):
    """a-b pairs (diagonal nearest neighbours) and b-d pairs (second neighbours along x)."""
    where = {tuple(v): k for k, v in enumerate(ij)}
    ab, bd = [], []
    for k, (i, j) in enumerate(ij):
        for di, dj in ((1, 1), (1, -1)):
            o = where.get((i + di, j + dj))
            if o is not None:
                ab.append((k, o))
        o = where.get((i + 2, j))
        if o is not None:
            bd.append((k, o))
    return np.array(ab, dtype=int), np.array(bd, dtype=int)


def section_factor(pos: np.ndarray, ab: np.ndarray, bd: np.ndarray, ij: np.ndarray, bd_strength: float) -> float:
    """c_S of the paper's reading (docs/model.md): the tension-along-x argument of the paper, "the
    ruptured section holds a-b contacts breaking at S_t and b-d contacts breaking at 0.828 S_t", on an
    interior vertical section of the lattice: sigma_r F_SA = S_t (sum_ab |cos theta| + bd_strength
    sum_bd |cos theta|), theta the bond's angle to x.  The section runs between the middle column of
    corner grains and the next column of centre grains (index columns c and c+1 of ``ij``)."""
    c = int(ij[:, 0].max()) // 2
    total = 0.0
    for pairs, w in ((ab, 1.0), (bd, bd_strength)):
        i1, i2 = ij[pairs[:, 0], 0], ij[pairs[:, 1], 0]
        cut = (np.minimum(i1, i2) <= c) & (np.maximum(i1, i2) > c)
        d = pos[pairs[cut, 1]] - pos[pairs[cut, 0]]
        total += w * float(np.sum(np.abs(d[:, 0]) / np.hypot(d[:, 0], d[:, 1])))
    return total


def strength_factors(n: int, scatter: float, seed: int) -> np.ndarray:
    """Relative tensile limits of ``n`` bonds (model order: a-b, then b-d): 1 + scatter*z, z standard
    normal from numpy's PCG64 seeded with ``seed``, values beyond +-3 redrawn (docs/model.md).  With
    scatter = 0 every factor is exactly 1."""
    if scatter == 0:
        return np.ones(n)
    rng = np.random.Generator(np.random.PCG64(seed))
    z = rng.standard_normal(n)
    bad = np.abs(z) > 3.0
    while bad.any():
        z[bad] = rng.standard_normal(int(bad.sum()))
        bad = np.abs(z) > 3.0
    return 1.0 + scatter * z


def specimen_dimensions(p: Params):
    """s and D from l_SA = (N_side - 1) s + D with D = s/sqrt(2) (touching diagonal neighbours);
    N_side = specimen_resolution (7: l_SA = 6 s + D)."""
    s = p.specimen_length / ((p.specimen_resolution - 1) + 1.0 / math.sqrt(2.0))
    return s, s / math.sqrt(2.0)


def packing_section_factor(pos: np.ndarray, pairs: np.ndarray, x_mid: float) -> float:
    """c_S of the paper's reading on a random packing (docs/model.md, "Resolution and packings"): one
    bond class; the section is the vertical line x = x_mid through the specimen's middle, and
    sigma_r F_SA = S_t sum over the bonds crossing it of |cos theta|, theta each bond's own angle to x."""
    if not len(pairs):
        return 0.0
    a, b = pos[pairs[:, 0]], pos[pairs[:, 1]]
    cut = (np.minimum(a[:, 0], b[:, 0]) <= x_mid) & (np.maximum(a[:, 0], b[:, 0]) > x_mid)
    d = b[cut] - a[cut]
    return float(np.sum(np.abs(d[:, 0]) / np.hypot(d[:, 0], d[:, 1])))


def build_model(p: Params, calib: Dict | None = None) -> Model:
    """The model of ``p``: built once per process and parameter set (the launcher's checks, the
    sweep's plan and the engine process's run share it, and with it its critical time step), its
    arrays read-only.  With ``calib`` (the calibration itself) a fresh, private model."""
    if calib is not None:
        return _build_model(p, calib)
    return _shared_model(p)


@functools.lru_cache(maxsize=32)
def _shared_model(p: Params) -> Model:
    m = _build_model(p)
    for f in dataclasses.fields(m):
        v = getattr(m, f.name)
        if isinstance(v, np.ndarray):
            v.setflags(write=False)
    return m


def _build_model(p: Params, calib: Dict | None = None) -> Model:
    """Assemble the whole model from the parameters.

    The lattice's contact stiffness and strength come from the stored quasi-static calibration
    (shpbkit/calibration.json, recomputed by ``./shpb calibrate``): kn_ab = K_target / c_K and
    S_t = sigma_r * F_SA / c_S.  Pass ``calib`` (c_K, c_S) to bypass the table (the calibration
    itself does that; c_S None: the section rule computes it)."""
    N = p.bar_elements
    a = p.bar_length / N
    me = p.bar_mass / N
    k = p.bar_EF / a
    c0 = math.sqrt(p.bar_EF * p.bar_length / p.bar_mass)
    ns = int(round(p.striker_length / a))
    s, D = specimen_dimensions(p)
    F = math.pi * p.bar_diameter ** 2 / 4
    F_SA = p.specimen_area_factor * F
    K_target = p.lam * p.bar_EF / p.specimen_length
    F_t_target = p.sigma_r * F_SA
    n_side = p.specimen_resolution
    packed = p.specimen == "packing"
    lattice = p.specimen == "lattice" or packed   # a specimen between the bars
    face_half_height = 2 * ((n_side - 1) // 2 * s + D)   # twice the lattice's half-height (7: 2 (3 s + D))
    rule = READINGS[p.reading]["strength_rule"]
    if calib is None:    # looked up first: a missing calibration is said before a packing is built
        calib = calibration.lookup(p, strength=(rule == "tension_test"))
    if packed:
        from . import packing
        pk = packing.load(p)
        gpos = pk["pos"] + np.array([p.bar_length, 0.0])
        grad = pk["radius"]
        ab, bd = pk["bonds"], np.zeros((0, 2), dtype=int)
        corner = np.zeros(len(gpos), dtype=bool)
        face_left, face_right = pk["face_left"], pk["face_right"]
        D = 2.0 * float(grad.mean())       # the mean grain diameter (material stiffness of new contacts)
        s = float(np.mean(np.hypot(*(gpos[ab[:, 1]] - gpos[ab[:, 0]]).T)))   # mean bond length
        face_half_height = 2 * (float(np.max(np.abs(gpos[:, 1]) + grad)))
    elif lattice:
        gpos, corner, ij = lattice_positions(s, D, x0=p.bar_length, n_side=n_side)
        ab, bd = lattice_bonds(ij)
    if calib is not None and calib.get("c_S") is None and rule != "section":
        raise ValueError("calib: c_S is needed for the 'tension_test' strength rule")
    if rule == "section" and calib.get("c_S") is None:   # the paper's section argument (docs/model.md)
        if packed:
            c_S = packing_section_factor(gpos, ab, p.bar_length + p.specimen_length / 2)
        else:
            c_S = section_factor(gpos, ab, bd, ij, p.bd_strength) if lattice else math.nan
        calib = dict(calib, c_S=c_S)
    calib = dict(calib, strength_rule=calib.get("strength_rule", rule))
    kn_ab = K_target / calib["c_K"]
    S_t = F_t_target / calib["c_S"]
    ks_ab = p.ks_kn * kn_ab
    kn_bd = p.kbd_kab * kn_ab
    ks_bd = p.ks_kn * kn_bd

    kind, idx, pos, rad, mass, inert = [], [], [], [], [], []

    def add_bar(part, n, x_left):
        for e in range(n):
            kind.append(part); idx.append(e + 1); pos.append((x_left + (e + 0.5) * a, 0.0))
            rad.append(a / 2); mass.append(me); inert.append(0.4 * me * (a / 2) ** 2)

    add_bar(STRIKER, ns, -ns * a)
    add_bar(INCIDENT, N, 0.0)
    x_tr = p.bar_length + (p.specimen_length if lattice else 0.0)
    add_bar(TRANSMITTED, N, x_tr)
    nbars = len(kind)
    if packed:   # masses proportional to the disk areas, summing to specimen_mass
        mgs = p.specimen_mass * grad ** 2 / np.sum(grad ** 2)
        for g, (xy, rg, mg) in enumerate(zip(gpos, grad, mgs)):
            kind.append(GRAIN); idx.append(g); pos.append(tuple(xy)); rad.append(float(rg)); mass.append(float(mg))
            inert.append(0.5 * float(mg) * float(rg) ** 2)
    elif lattice:
        mg = p.specimen_mass / len(gpos)
        for g, xy in enumerate(gpos):
            kind.append(GRAIN); idx.append(g); pos.append(tuple(xy)); rad.append(D / 2); mass.append(mg)
            inert.append(0.5 * mg * (D / 2) ** 2)
    kind = np.array(kind); pos = np.array(pos, dtype=float)
    vel = np.zeros_like(pos)
    vel[kind == STRIKER, 0] = p.v0

    pairs, ikind, kn, ks, St = [], [], [], [], []

    def add(i, j, kd, kn_, ks_, st):
        pairs.append((i, j)); ikind.append(kd); kn.append(kn_); ks.append(ks_); St.append(st)

    inc = np.flatnonzero(kind == INCIDENT); tr = np.flatnonzero(kind == TRANSMITTED)
    stk = np.flatnonzero(kind == STRIKER)
    for ids in (stk, inc, tr):
        for i, j in zip(ids[:-1], ids[1:]):
            add(i, j, LINK, k, 0.0, math.inf)
    add(stk[-1], inc[0], STRIKER_CONTACT, k, 0.0, 0.0)
    face_body = ()
    if lattice:
        scatter = strength_factors(len(ab) + len(bd), p.strength_scatter, p.seed)
        for (i, j), f in zip(ab, scatter[:len(ab)]):
            add(nbars + i, nbars + j, BOND_AB, kn_ab, ks_ab, S_t * f)
        for (i, j), f in zip(bd, scatter[len(ab):]):
            add(nbars + i, nbars + j, BOND_BD, kn_bd, ks_bd, p.bd_strength * S_t * f)
        if packed:
            left, right = face_left, face_right
        else:
            left = np.flatnonzero(corner & (ij[:, 0] == 0))
            right = np.flatnonzero(corner & (ij[:, 0] == 2 * (n_side - 1)))
        for g in left:
            add(inc[-1], nbars + g, FACE_CONTACT, kn_ab, ks_ab, 0.0)
        for g in right:
            add(nbars + g, tr[0], FACE_CONTACT, kn_ab, ks_ab, 0.0)
        face_body = (int(inc[-1]), int(tr[0]))
    else:
        add(inc[-1], tr[0], BAR_CONTACT, k, 0.0, 0.0)

    return Model(params=p, element_length=a, element_mass=me, k_link=k, c0=c0, n_striker=ns, s=s, D=D,
                 F_SA=F_SA, kn_ab=kn_ab, ks_ab=ks_ab, kn_bd=kn_bd, ks_bd=ks_bd, S_t=S_t, K_target=K_target,
                 F_t_target=F_t_target, calibration=dict(calib), kind=kind, index_in_part=np.array(idx),
                 pos=pos, radius=np.array(rad), mass=np.array(mass), inertia=np.array(inert), velocity=vel,
                 face_body=face_body, n_side=n_side, n_corner=int(np.count_nonzero(corner)) if lattice else 0,
                 face_half_height=face_half_height, inter_pairs=np.array(pairs, dtype=int), inter_kind=np.array(ikind),
                 inter_kn=np.array(kn), inter_ks=np.array(ks), inter_St=np.array(St))


# ---------------------------------------------------------------------------------------------------
# Critical time step from the assembled stiffness
# ---------------------------------------------------------------------------------------------------
def stiffness_and_mass(m: Model):
    """Dense linearised stiffness and mass matrices of the initial configuration, for small models
    and inspection: :func:`shpbkit.stability.assemble` (sparse, vectorised) made dense.

    DOFs: x of every bar element; x, y, theta of every grain.  Every initial interaction is a
    normal spring kn along the line of centres (for a face contact: along x) and a shear spring ks
    on the tangential relative displacement of the contact point (rotations included)."""
    from .stability import assemble
    K, M = assemble(m)
    return K.toarray(), M


def critical_time_step(m: Model) -> float:
    """2/omega_max of the assembled linear system (exact for the undamped leapfrog scheme), by
    :func:`shpbkit.stability.critical_time_step` (sparse assembly; dense eigvalsh for small models,
    ARPACK above, a proven Gershgorin bound if ARPACK does not converge).  Computed once per model
    (cached in ``m._cache["critical_dt"]``)."""
    if "critical_dt" in m._cache:     # (solved already, or handed over by the kit: no scipy import)
        return m._cache["critical_dt"]
    from .stability import critical_time_step as _critical_time_step
    return _critical_time_step(m)


def time_step(m: Model) -> float:
    """The run's time step: ``dt`` if given (checked against the critical step), else
    ``dt_safety`` times the critical step."""
    try:
        crit = critical_time_step(m)
    except (np.linalg.LinAlgError, ValueError, FloatingPointError):
        crit = math.nan
    p = m.params
    if not (math.isfinite(crit) and crit > 0):
        from .errors import ParameterError
        raise ParameterError("bar_mass, specimen_mass and the stiffnesses", "(together)",
                             "values whose mass-spring system has a finite critical time step")
    if p.dt > 0:
        if p.dt > crit:
            from .errors import ParameterError
            raise ParameterError("dt", p.dt, f"at most the critical time step {crit:.4g} s")
        return p.dt
    return p.dt_safety * crit


# a run is "large" (its cost is stated before it starts) above this many times the base case's work
LARGE_WORK = 10.0


def work(p: Params, m: "Model" = None) -> Dict:
    """What a run of ``p`` costs and makes, from the model alone (nothing runs): steps, time step,
    bar elements, grains, bonds, snapshots and the bytes of the result's datasets."""
    import math as _m
    m = build_model(p) if m is None else m
    dt = time_step(m)
    steps = int(_m.ceil(p.duration / dt))
    every = max(1, int(round(p.output_interval / dt)))
    snaps = (steps - 1) // every + 1
    G, B = int(len(m.ids_grains)), int(len(m.bond_index))
    elements = int(p.bar_elements)
    nbytes = 8.0 * (7 * steps + 14 * snaps) + snaps * (G * (2 * 8 * 2 + 8) + B)
    return {"steps": steps, "dt": dt, "elements": elements, "grains": G, "bonds": B, "snapshots": snaps,
            "bytes": nbytes, "work": float(steps) * (elements + G + B)}


def check_work(p: Params, m: "Model" = None) -> Optional[str]:
    """Refuse, before it runs, a run whose result the postprocessor could not read back (more
    samples than postprocess.schema.max_samples, more data than max_read_bytes); return a note
    stating the cost of a large run (more than LARGE_WORK times the base case's work), else None."""
    from postprocess.schema import max_read_bytes, max_samples
    from .errors import ParameterError
    w = work(p, m)
    if w["steps"] > max_samples():
        raise ParameterError("duration", p.duration,
                             f"at most {max_samples() * w['dt']:.4g} s at this run's time step {w['dt']:.4g} s: "
                             f"{w['steps']} steps would record more samples than the {max_samples()} the "
                             f"postprocessor reads (fewer bar_elements or a larger dt_safety give fewer steps; "
                             f"SHPB_MAX_SAMPLES)")
    if w["bytes"] > max_read_bytes():
        raise ParameterError("output_interval", p.output_interval,
                             f"a larger interval: the result would hold {w['bytes'] / 2 ** 20:.0f} MiB of data, more "
                             f"than the {max_read_bytes() / 2 ** 20:.0f} MiB the postprocessor reads "
                             f"(SHPB_MAX_READ_BYTES)")
    base = _base_work()
    if base and w["work"] > LARGE_WORK * base:
        return (f"NOTE: a large run: {w['steps']} steps of {w['elements']} bar elements, {w['grains']} grains and "
                f"{w['bonds']} bonds, about {w['work'] / base:.0f} times the base case's work")
    return None


_BASE_WORK: list = []


def _base_work() -> float:
    if not _BASE_WORK:
        try:
            from .params import DEFAULTS
            _BASE_WORK.append(work(DEFAULTS)["work"])
        except Exception:  # noqa: BLE001 - only for the note
            _BASE_WORK.append(0.0)
    return _BASE_WORK[0]
