"""Wave analysis of the two bar gauges (docs/model.md, "Wave analysis and energies"): pulse windows, dispersion, energies.

Arrays in, arrays out; no file access.  Sign convention of the kit: bar strains are tension
positive (the incident pulse is negative).

Pulse windows come from the geometry, never from force equilibrium
---------------------------------------------------------------------
* **Incident window** opens one rise time before the foot of the incident pulse: the foot is
  where the pulse's rising edge (its first crossing of 50 % of the peak magnitude) last exceeds
  ``fraction`` (default 3 %) of the peak, found walking back from the edge so that noise earlier
  in the record does not matter; the rise time is foot -> 50 %, so the whole foot lies inside
  the window.  A manual ``start`` overrides the detection.
* **Window length** ``T_w`` (default): the longest time during which each gauge sees one wave
  alone, ``2*min(L_i, L_t)/c0`` with ``L_i``, ``L_t`` the gauge-to-face distances.  The incident
  window then ends exactly where the reflected wave reaches the gauge, and the whole dispersive
  tail of each pulse and the slow part of the specimen's response are counted in the energies.
  The nominal pulse duration ``2*l0/c0`` (striker length ``l0``) is reported separately as a
  check of the measured half-height width ``t_i``; a manual ``length`` overrides ``T_w``.
* **Reflected window** = incident window shifted by ``2*L_i/c0``.
* **Transmitted window** = incident window shifted by ``(L_i + L_t)/c0`` and *extended* at its
  end by the specimen transit ``delta``: the time from that geometric arrival to the
  transmitted gauge's own first rise (same ``fraction`` rule, of the transmitted peak; 0 if
  the transmitted signal has no rise).  The start stays geometric, so a slow rise is never cut.
* Windows are clipped to the record; a clipped window is noted in ``Windows.notes``.

Dispersion
----------
:func:`propagate` carries a gauge signal a distance along the bar by an FFT phase shift with a
wavenumber ``q(omega)``: ``S(omega) -> S(omega)*exp(-i q(omega) L)`` (``L`` > 0 in the direction the
wave travels).  Three relations are provided:

* non-dispersive: ``q = omega/c0`` (a pure time shift ``L/c0``);
* the discrete mass-spring chain of the simulated bars (element length ``a``, mass ``m``,
  stiffness ``k``), exact: ``omega(q) = 2 sqrt(k/m) |sin(q a/2)|``, inverted as
  ``q = (2/a) arcsin(omega/omega_max)``.  Components above ``omega_max = 2 sqrt(k/m)`` do not
  propagate in a chain (they are evanescent) and are removed;
* Pochhammer-Chree for real (lab) bars, from :mod:`postprocess.pochhammer` when present.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Optional, Tuple

import numpy as np

from .schema import PostprocessError

DEFAULT_FRACTION = 0.03


class AnalysisError(PostprocessError):
    """The signals cannot be analysed (no pulse, too short a record, bad option)."""


# ------------------------------------------------------------------------------------------------
# time base
# ------------------------------------------------------------------------------------------------
def uniform_time(time: np.ndarray, *signals: np.ndarray, rtol: float = 1e-3):
    """Return ``(t, dt, signals)`` on a uniform time base.

    A record whose sample interval varies by more than ``rtol`` is resampled linearly onto the
    uniform grid with its median interval (the FFT-based shifts need uniform sampling)."""
    t = np.asarray(time, dtype=float)
    if t.ndim != 1 or t.size < 8:
        raise AnalysisError(f"time has {t.size} samples; at least 8 are needed")
    d = np.diff(t)
    if np.any(d <= 0):
        raise AnalysisError("time is not strictly increasing")
    dt = float(np.median(d))
    sig = [np.asarray(s, dtype=float) for s in signals]
    if np.max(np.abs(d - dt)) > rtol * dt:
        tu = t[0] + dt * np.arange(int(math.floor((t[-1] - t[0]) / dt)) + 1)
        sig = [np.interp(tu, t, s) for s in sig]
        t = tu
    return t, dt, sig


# ------------------------------------------------------------------------------------------------
# dispersion relations and propagation
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Chain:
    """A uniform mass-spring chain: element length a [m], mass m [kg], link stiffness k [N/m]."""
    a: float
    m: float
    k: float

    @property
    def omega_max(self) -> float:
        """Cut-off angular frequency 2 sqrt(k/m) [rad/s]."""
        return 2.0 * math.sqrt(self.k / self.m)

    @property
    def c0(self) -> float:
        """Long-wave speed a sqrt(k/m) [m/s]."""
        return self.a * math.sqrt(self.k / self.m)

    def omega(self, q):
        """Exact dispersion relation omega(q) = 2 sqrt(k/m) |sin(q a/2)|."""
        return self.omega_max * np.abs(np.sin(np.asarray(q) * self.a / 2.0))

    def wavenumber(self, omega):
        """q(omega) >= 0 for omega >= 0; NaN above the cut-off (no propagating wave)."""
        w = np.abs(np.asarray(omega, dtype=float)) / self.omega_max
        with np.errstate(invalid="ignore"):
            q = np.where(w <= 1.0, 2.0 / self.a * np.arcsin(np.minimum(w, 1.0)), np.nan)
        return q


def chain_from_geometry(geometry: Mapping) -> Optional[Chain]:
    """The bars' chain from /geometry attributes (element_length, element_mass,
    element_stiffness), or None if they are not all there (lab records)."""
    try:
        a, m, k = (float(geometry[n]) for n in ("element_length", "element_mass", "element_stiffness"))
    except (KeyError, TypeError, ValueError):
        return None
    if not (a > 0 and m > 0 and k > 0):
        return None
    return Chain(a, m, k)


def _fft_size(n: int, extra: int) -> int:
    size = 2 * n + 2 * extra
    return 1 << int(math.ceil(math.log2(max(size, 16))))


def propagate(signal: np.ndarray, dt: float, distance: float, c0: float,
              chain: Optional[Chain] = None) -> np.ndarray:
    """The signal carried ``distance`` metres along the bar (> 0: in the direction of travel).

    ``chain=None``: non-dispersive, a time delay ``distance/c0`` (band-limited).  With a
    :class:`Chain`: the chain's exact dispersion; frequencies above its cut-off are removed.
    The signal is zero-padded (no wrap-around); the result has the input's length and time base
    (what a gauge at the new place records at the same instants)."""
    s = np.asarray(signal, dtype=float)
    n = s.size
    if distance == 0 or n == 0:
        return s.copy()
    extra = int(math.ceil(abs(distance) / (c0 * dt))) + 1
    nfft = _fft_size(n, extra)
    spec = np.fft.rfft(s, nfft)
    omega = 2.0 * math.pi * np.fft.rfftfreq(nfft, dt)
    if chain is None:
        phase = np.exp(-1j * omega * distance / c0)
    else:
        q = chain.wavenumber(omega)
        ok = np.isfinite(q)
        phase = np.zeros_like(spec)
        phase[ok] = np.exp(-1j * q[ok] * distance)
    return np.fft.irfft(spec * phase, nfft)[:n]


def shift(signal: np.ndarray, dt: float, distance: float, c0: float) -> np.ndarray:
    """Non-dispersive propagation: the trivial time shift by distance/c0."""
    return propagate(signal, dt, distance, c0, chain=None)


def pochhammer_available() -> bool:
    try:
        from . import pochhammer  # noqa: F401
    except ImportError:
        return False
    return hasattr(pochhammer, "propagate_pc")


def make_propagator(method: str, geometry: Mapping):
    """A function ``(signal, dt, distance) -> signal`` for a correction method:

    ``"shift"`` non-dispersive; ``"chain"`` exact discrete-chain dispersion (needs the element
    attributes of /geometry); ``"pochhammer"`` Pochhammer-Chree (needs bar_poisson and
    bar_diameter, and postprocess/pochhammer.py)."""
    c0 = float(geometry["c0"])
    if method == "shift":
        return lambda s, dt, L: propagate(s, dt, L, c0)
    if method == "chain":
        ch = chain_from_geometry(geometry)
        if ch is None:
            raise AnalysisError("dispersion 'chain' needs /geometry element_length, element_mass, "
                                "element_stiffness (simulation files)")
        return lambda s, dt, L: propagate(s, dt, L, c0, chain=ch)
    if method == "pochhammer":
        if not pochhammer_available():
            raise AnalysisError("dispersion 'pochhammer' needs postprocess/pochhammer.py (not installed)")
        from .pochhammer import propagate_pc
        try:
            radius = float(geometry["bar_diameter"]) / 2.0
            nu = float(geometry["bar_poisson"])
        except KeyError as e:
            raise AnalysisError(f"dispersion 'pochhammer' needs /geometry attribute {e.args[0]}") from None
        return lambda s, dt, L: np.asarray(propagate_pc(s, dt, L, c0, radius, nu), dtype=float)
    raise AnalysisError(f"unknown dispersion correction {method!r}; expected auto, shift, chain or pochhammer")


def default_method(geometry: Mapping) -> Tuple[str, str]:
    """(method, note): 'chain' for simulation files; 'pochhammer' for lab files with
    bar_poisson when postprocess/pochhammer.py exists, else 'shift' with a note saying so."""
    if chain_from_geometry(geometry) is not None:
        return "chain", "exact discrete-chain dispersion (omega = 2 sqrt(k/m) |sin(q a/2)|)"
    if "bar_poisson" in geometry:
        if pochhammer_available() and "bar_diameter" in geometry:
            return "pochhammer", "Pochhammer-Chree dispersion correction (postprocess/pochhammer.py)"
        return "shift", ("non-dispersive shift: the file asks for the Pochhammer-Chree correction but "
                         "postprocess/pochhammer.py (or bar_diameter) is not available")
    return "shift", "non-dispersive shift (no dispersion data in /geometry)"


# ------------------------------------------------------------------------------------------------
# pulse detection and windows
# ------------------------------------------------------------------------------------------------
def _first_crossing(x: np.ndarray, level: float, i0: int = 0) -> Optional[int]:
    idx = np.flatnonzero(np.abs(x[i0:]) >= level)
    return None if idx.size == 0 else int(idx[0]) + i0


def pulse_start(t: np.ndarray, signal: np.ndarray, fraction: float = DEFAULT_FRACTION,
                i0: int = 0) -> Optional[float]:
    """Start time of the first pulse after sample ``i0``, or None if the signal is all zero.

    The pulse's rising edge is the first crossing of 50 % of the peak magnitude (after ``i0``);
    its foot is found by walking back from there to the last sample below ``fraction`` of the
    peak (so noise earlier in the record does not matter); the start is one rise time
    (foot -> 50 %) before the foot."""
    x = np.abs(np.asarray(signal, dtype=float))
    peak = float(np.max(x[i0:])) if x.size > i0 else 0.0
    if peak <= 0 or not np.isfinite(peak):
        return None
    i_hi = _first_crossing(x, 0.5 * peak, i0)
    below = np.flatnonzero(x[i0:i_hi] < fraction * peak)
    i_lo = int(below[-1]) + 1 + i0 if below.size else i0
    rise = t[i_hi] - t[i_lo]
    return max(float(t[0]), float(t[i_lo] - rise))


@dataclass(frozen=True)
class Windows:
    """Time windows [start, end) at the gauges, in seconds of the record's time base.

    Each window is a whole number of samples (``slices``): the shifts are rounded to the sample
    interval once, so two windows that should abut never share or skip a sample."""
    incident: Tuple[float, float]
    reflected: Tuple[float, float]
    transmitted: Tuple[float, float]
    slices: Mapping[str, Tuple[int, int]]   # [i0, i1) sample ranges of the three windows
    length: float                  # nominal window length T_w [s]
    shift_reflected: float         # 2 L_i / c0 [s]
    shift_transmitted: float       # (L_i + L_t) / c0 [s]
    transit: float                 # specimen transit delta [s]
    start_source: str              # "detected" or "manual"
    notes: Tuple[str, ...] = field(default=())

    def mask(self, t: np.ndarray, which: str) -> np.ndarray:
        i0, i1 = self.slices[which]
        m = np.zeros(np.shape(t), bool)
        m[i0:i1] = True
        return m


def find_windows(t: np.ndarray, eps_incident_gauge: np.ndarray, eps_transmitted_gauge: np.ndarray,
                 c0: float, L_i: float, L_t: float, start: Optional[float] = None,
                 length: Optional[float] = None, fraction: float = DEFAULT_FRACTION) -> Windows:
    """The three windows from the geometry (module docstring); ``t`` uniform."""
    if not (0 < fraction < 0.5):
        raise AnalysisError(f"pulse threshold fraction {fraction!r} must be in (0, 0.5)")
    n = t.size
    dt = float(t[1] - t[0])
    notes = []
    src = "manual"
    if start is None:
        start = pulse_start(t, eps_incident_gauge, fraction)
        src = "detected"
        if start is None:
            raise AnalysisError("the incident gauge signal is zero: no pulse to analyse")
    T = 2.0 * min(L_i, L_t) / c0 if length is None else float(length)
    if not T > 0:
        raise AnalysisError(f"window length {T!r} s must be positive")
    if not (t[0] <= start < t[-1]):
        raise AnalysisError(f"pulse start {start!r} s is outside the record ({t[0]!r} .. {t[-1]!r} s)")
    sr = 2.0 * L_i / c0
    st = (L_i + L_t) / c0
    i0 = int(round((start - t[0]) / dt))
    nT, nr, nt = (int(round(x / dt)) for x in (T, sr, st))
    i_arr = i0 + nt
    ntr = 0
    if i_arr < n:
        tt = pulse_start(t, eps_transmitted_gauge, fraction, i0=i_arr)
        if tt is not None:
            ntr = max(0, int(round((tt - t[0]) / dt)) - i_arr)
    sl = {"incident": (i0, i0 + nT), "reflected": (i0 + nr, i0 + nr + nT),
          "transmitted": (i_arr, i_arr + ntr + nT)}
    for k, (a, b) in sl.items():
        if a >= n:
            raise AnalysisError(f"the record ends before the {k} window opens "
                                f"(at {(t[0] + a * dt) * 1e6:.1f} us); record a longer time")
        if b > n:
            notes.append(f"{k} window clipped by the end of the record ({(b - n) * dt * 1e6:.1f} us short)")
            sl[k] = (a, n)
    tw = {k: (float(t[0] + a * dt), float(t[0] + b * dt)) for k, (a, b) in sl.items()}
    return Windows(tw["incident"], tw["reflected"], tw["transmitted"], sl, nT * dt, sr, st, ntr * dt, src,
                   tuple(notes))


def separate(t: np.ndarray, eps_incident_gauge: np.ndarray, eps_transmitted_gauge: np.ndarray,
             w: Windows) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(incident, reflected, transmitted) at their gauges: the full-length signals, zero outside
    their windows."""
    inc = np.where(w.mask(t, "incident"), eps_incident_gauge, 0.0)
    ref = np.where(w.mask(t, "reflected"), eps_incident_gauge, 0.0)
    tr = np.where(w.mask(t, "transmitted"), eps_transmitted_gauge, 0.0)
    return inc, ref, tr


def to_faces(inc: np.ndarray, ref: np.ndarray, tr: np.ndarray, dt: float, L_i: float, L_t: float,
             propagator) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The separated pulses carried from the gauges to the specimen faces, on the same (absolute)
    time base: the incident travels +L_i, the reflected came from the face (-L_i), the transmitted
    came from its face (-L_t)."""
    return propagator(inc, dt, L_i), propagator(ref, dt, -L_i), propagator(tr, dt, -L_t)


# ------------------------------------------------------------------------------------------------
# pulse measures and energies
# ------------------------------------------------------------------------------------------------
GAUGE_VELOCITY = {"incident": "bars/incident_gauge_velocity", "transmitted": "bars/transmitted_gauge_velocity"}
ENERGY_ESTIMATORS = {
    "flux": "exact energy flux of the chain through each gauge link, int -EF eps v dt over each window (eps tension "
            "positive, v the mean x velocity of the link's two elements; reflected counted towards -x)",
    "eps2": "EF c0 int eps^2 dt over each window (exact for a continuous, non-dispersive bar; lab records, and "
            "simulation files without the gauge velocities)",
}


def flux_energies(eps_i_gauge: np.ndarray, eps_t_gauge: np.ndarray, v_i_gauge: np.ndarray, v_t_gauge: np.ndarray,
                  w: "Windows", dt: float, EF: float) -> dict:
    """E_i, E_r, E_t [J] (and E_kr) as the energy that flows through the gauge links in each window.

    The power through a link towards +x is -EF eps v (eps tension positive, v its mean velocity [m/s]):
    the incident and transmitted pulses carry energy towards +x, the reflected one towards -x, so
    E_i = int_inc -EF eps v dt, E_r = int_ref +EF eps v dt, E_t = int_tr -EF eps v dt (rectangle rule
    over each window's samples, as :func:`pulse_energy`).  Exact for the discrete chain, whose
    high-frequency ripple carries less energy than EF c0 eps^2 says (its impedance and group
    velocity fall with frequency)."""
    p_i = -EF * np.asarray(eps_i_gauge, float) * np.asarray(v_i_gauge, float)
    p_t = -EF * np.asarray(eps_t_gauge, float) * np.asarray(v_t_gauge, float)

    def integral(p, which):
        a, b = w.slices[which]
        return float(np.sum(p[a:b]) * dt)
    out = {"E_i": integral(p_i, "incident"), "E_r": -integral(p_i, "reflected"), "E_t": integral(p_t, "transmitted")}
    out["E_kr"] = out["E_i"] - (out["E_r"] + out["E_t"])
    return out


def pulse_energy(eps: np.ndarray, dt: float, EF: float, c0: float) -> float:
    """W = EF c0 integral eps^2 dt [J] (rectangle rule on the uniform base; eps zero outside its
    window)."""
    return float(EF * c0 * np.sum(np.square(eps)) * dt)


def _crossing_time(t, x, level, i, direction):
    """Interpolated time where x crosses level next to sample i (direction -1: before, +1: after)."""
    j = i + direction
    if j < 0 or j >= x.size:
        return float(t[i])
    a, b = x[j], x[i]
    if a == b:
        return float(t[i])
    f = (level - a) / (b - a)
    return float(t[j] + f * (t[i] - t[j]))


def plateau(t: np.ndarray, eps: np.ndarray) -> Tuple[float, float, Tuple[float, float]]:
    """(eps_i, t_i, (t_a, t_b)) of a pulse (zero outside its window).

    ``t_i`` = half-height width, between the first and the last crossing of half the plateau;
    ``eps_i`` = magnitude of the mean over the central half of that interval.  Starts from half
    the peak, then refines once with half the plateau (insensitive to the front's overshoot)."""
    x = np.asarray(eps, dtype=float)
    x = x * np.sign(x[np.argmax(np.abs(x))])   # the pulse's own polarity positive
    level = 0.5 * float(np.max(x))
    if level <= 0:
        return 0.0, 0.0, (float(t[0]), float(t[0]))
    eps_i = 0.0
    for _ in range(2):
        above = np.flatnonzero(x >= level)
        i, j = int(above[0]), int(above[-1])
        ta = _crossing_time(t, x, level, i, -1)
        tb = _crossing_time(t, x, level, j, +1)
        w = tb - ta
        c = (t >= ta + 0.25 * w) & (t <= tb - 0.25 * w)
        eps_i = float(np.mean(x[c])) if np.any(c) else float(x[i])
        level = 0.5 * eps_i
    return eps_i, tb - ta, (ta, tb)


def cumulative(x: np.ndarray, dt: float) -> np.ndarray:
    """Cumulative trapezoidal integral, starting at 0."""
    x = np.asarray(x, dtype=float)
    out = np.zeros_like(x)
    if x.size > 1:
        out[1:] = np.cumsum(0.5 * (x[1:] + x[:-1])) * dt
    return out
