"""Baseline and pulse starts on the baseline-corrected strains."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Mapping, Optional, Tuple

import numpy as np

from .common import DEFAULT_THRESHOLD, NOISE_FACTOR, LabRecordError
from .scaling import BarData


# ================================================================================================
# baseline and pulses
# ================================================================================================
def _first_rise(t: np.ndarray, x: np.ndarray) -> Optional[int]:
    """Index of the first clear departure from the start of the record: |x - b0| above 10 sigma0
    and 10 % of the largest excursion, with b0, sigma0 the median and robust spread of the first
    5 % of the record."""
    n0 = max(16, x.size // 20)
    b0 = float(np.median(x[:n0]))
    s0 = 1.4826 * float(np.median(np.abs(x[:n0] - b0)))
    y = np.abs(x - b0)
    level = max(10.0 * s0, 0.1 * float(y.max()))
    idx = np.flatnonzero(y > level)
    return int(idx[0]) if idx.size and level > 0 else None


def baseline_window(t: np.ndarray, incident: np.ndarray) -> Tuple[float, float]:
    """The pre-trigger part: from the record's start to 10 % (of that span) before the incident
    pulse first rises."""
    i = _first_rise(t, incident)
    if i is None:
        raise LabRecordError("no incident pulse found: the incident signal is flat; check the columns")
    t1 = float(t[i] - 0.1 * (t[i] - t[0]))
    n = int(np.searchsorted(t, t1))
    if n < 16:
        raise LabRecordError(f"the record has only {n} samples before the incident pulse (at {t[i]:.6g} s), too "
                             "few for a baseline; give --baseline-window T0 T1 or --no-baseline")
    return float(t[0]), t1


def _crossing(t: np.ndarray, x: np.ndarray, level: float, i: int) -> float:
    """Interpolated time where |x| rises through ``level`` between samples i-1 and i."""
    if i <= 0:
        return float(t[0])
    a, b = abs(x[i - 1]), abs(x[i])
    f = 0.0 if b == a else (level - a) / (b - a)
    return float(t[i - 1] + min(max(f, 0.0), 1.0) * (t[i] - t[i - 1]))


def _pulse_in(t, x, t_lo, t_hi, sigma, fraction, floor):
    """(start, peak index, level) of the pulse whose peak is the largest |x| in [t_lo, t_hi):
    the start is where |x| rises through ``fraction`` of that peak on the edge just before it.
    None if the peak is below NOISE_FACTOR sigma or below ``floor``."""
    i0, i1 = np.searchsorted(t, [t_lo, t_hi])
    i1 = min(max(i1, i0 + 1), x.size)
    if i0 >= x.size:
        return None
    k = i0 + int(np.argmax(np.abs(x[i0:i1])))
    peak = abs(float(x[k]))
    if peak < NOISE_FACTOR * sigma or peak <= floor:
        return None
    level = fraction * peak
    below = np.flatnonzero(np.abs(x[:k]) < level)
    j = int(below[-1]) + 1 if below.size else 0
    return _crossing(t, x, level, j), k, level


def _half_width(t, x, k):
    """Width of the pulse with its peak at k, between the crossings of half the peak."""
    half = 0.5 * abs(float(x[k]))
    lo = np.flatnonzero(np.abs(x[:k]) < half)
    hi = np.flatnonzero(np.abs(x[k:]) < half)
    a = _crossing(t, x, half, int(lo[-1]) + 1) if lo.size else float(t[0])
    if hi.size:
        j = k + int(hi[0])
        xa, xb = abs(x[j - 1]), abs(x[j])
        b = float(t[j - 1] + (xa - half) / (xa - xb) * (t[j] - t[j - 1])) if xa != xb else float(t[j])
    else:
        b = float(t[-1])
    return b - a


@dataclass(frozen=True)
class Pulses:
    """Pulse starts at the gauges [s] (None: no such pulse) and their sources."""
    incident_start: float
    reflected_start: Optional[float]
    transmitted_start: Optional[float]
    incident_duration: Optional[float]
    threshold: float
    sources: Dict[str, str]

    def attrs(self) -> Dict[str, object]:
        a: Dict[str, object] = {"pulse_threshold": self.threshold}
        for k in ("incident", "reflected", "transmitted"):
            v = getattr(self, f"{k}_start")
            if v is not None:
                a[f"{k}_start"] = float(v)
                a[f"{k}_start_source"] = self.sources[k]
        if self.incident_duration is not None:
            a["incident_duration"] = float(self.incident_duration)
        return a


def find_pulses(t: np.ndarray, eps_i: np.ndarray, eps_t: np.ndarray, bars: BarData, sigma_i: float,
                sigma_t: float, fraction: float = DEFAULT_THRESHOLD,
                manual: Optional[Mapping[str, Optional[float]]] = None) -> Pulses:
    """Starts of the incident, reflected and transmitted pulses on baseline-corrected signals.

    Incident: the largest pulse within 2 L_i/c0 after the incident gauge first rises.
    Reflected: the largest excursion of the incident gauge from the incident pulse's end to
    2 L_i/c0 + two pulse widths after the incident start.  Transmitted: the largest excursion of the
    transmitted gauge from half a pulse width before the geometric arrival (L_i + L_t)/c0 to two
    widths after it.  Each start is the ``fraction`` crossing of its own peak on the edge just
    before the peak; a manual value replaces it (and anchors the later searches)."""
    if not 0 < fraction < 1:
        raise LabRecordError(f"pulse threshold {fraction!r} is not allowed: expected a fraction in (0, 1)")
    manual = {k: v for k, v in (manual or {}).items() if v is not None}
    for k, v in manual.items():
        if not (t[0] <= v <= t[-1]):
            raise LabRecordError(f"--{k}-start {v!r} s is outside the record ({t[0]:.6g} .. {t[-1]:.6g} s)")
    c0, L_i, L_t = bars.c0, bars.incident_gauge_to_face, bars.transmitted_gauge_to_face
    T_ref = 2.0 * L_i / c0
    src = {}
    i_rise = _first_rise(t, eps_i)
    duration = None
    if "incident" in manual:
        t_inc = manual["incident"]
        src["incident"] = "manual"
        hit = _pulse_in(t, eps_i, t_inc, t_inc + 0.9 * T_ref, sigma_i, 0.5, 0.0)
        if hit:
            duration = _half_width(t, eps_i, hit[1])
    else:
        if i_rise is None:
            raise LabRecordError("no incident pulse found: the incident signal is flat; check the columns")
        hit = _pulse_in(t, eps_i, t[i_rise], t[i_rise] + 0.9 * T_ref, sigma_i, fraction, 0.0)
        if hit is None:
            raise LabRecordError(f"no incident pulse found: the incident signal stays below {NOISE_FACTOR:g} times "
                                 f"its baseline noise ({sigma_i:.3g}); check the columns or give --incident-start")
        t_inc, k, _ = hit
        src["incident"] = "detected"
        duration = _half_width(t, eps_i, k)
    width = duration if duration and duration > 0 else 0.25 * T_ref
    peak_i = float(np.max(np.abs(eps_i[np.searchsorted(t, t_inc):np.searchsorted(t, t_inc + 0.9 * T_ref) + 1])))
    floor = 0.01 * peak_i
    out = {}
    for name, x, sig, t_lo, t_hi in (
            ("reflected", eps_i, sigma_i, t_inc + min(1.2 * width, 0.9 * T_ref), t_inc + T_ref + 2.0 * width),
            ("transmitted", eps_t, sigma_t, t_inc + (L_i + L_t) / c0 - 0.5 * width,
             t_inc + (L_i + L_t) / c0 + 2.0 * width)):
        if name in manual:
            out[name], src[name] = manual[name], "manual"
            continue
        hit = _pulse_in(t, x, t_lo, t_hi, sig, fraction, floor)
        out[name] = None if hit is None else max(hit[0], t_lo if name == "reflected" else t[0])
        src[name] = "detected"
    return Pulses(incident_start=float(t_inc), reflected_start=out["reflected"],
                  transmitted_start=out["transmitted"], incident_duration=duration, threshold=fraction,
                  sources=src)


# ================================================================================================
# gauge distances from the pulse timing (docs/lab-format.md §3)
# ================================================================================================
TIMING_LEVEL = 0.2        # a pulse is found where |x| first exceeds this share of the largest pulse


def _foot(t: np.ndarray, x: np.ndarray, a: int, b: int, fraction: float) -> Tuple[float, float, int]:
    """(foot time, half-peak time, peak index) of the pulse whose peak is the largest |x| in
    [a, b): the half-peak time is the first crossing of half that peak (interpolated), the foot
    the last sample below ``fraction`` of the peak before it (the rule of
    postprocess.waves.pulse_start)."""
    y = np.abs(x[a:b])
    k = int(np.argmax(y))
    peak = float(y[k])
    i_half = int(np.flatnonzero(y[:k + 1] >= 0.5 * peak)[0])
    below = np.flatnonzero(y[:i_half] < fraction * peak)
    i_lo = int(below[-1]) + 1 if below.size else 0
    t_half = _crossing(t[a:b], y, 0.5 * peak, i_half)
    return float(t[a + i_lo]), float(t_half), a + k


def _pulse_end(y: np.ndarray, i0: int, floor: float) -> int:
    """The first index from ``i0`` where ``y`` falls below 10 % of its running maximum (at least
    ``floor``): the end of the pulse that starts at ``i0`` (y signed: the pulse's sign positive)."""
    seg = y[i0:]
    rm = np.maximum(np.maximum.accumulate(seg), floor)
    below = np.flatnonzero(seg < 0.1 * rm)
    return i0 + int(below[0]) if below.size else y.size


@dataclass(frozen=True)
class Timing:
    """What the gauge distances follow from, at the gauges [s]: each pulse's foot (the rule of
    --threshold) and its half-peak crossing, and the timing's resolution.  ``transmitted``
    None: no transmitted pulse found.

    2 L_i/c0 is the delay of the reflected pulse's half-peak crossing after the incident's (the
    middle of each front: the reflected front is spread by its longer path and the specimen,
    its foot is not a sharp mark); (L_i + L_t)/c0 is the transmitted foot's delay after the
    incident foot, the specimen transit included (the transmitted front is aligned with the
    incident front at the specimen: the first arrival through it)."""
    incident: float
    reflected: float
    transmitted: Optional[float]
    incident_half: float
    reflected_half: float
    jitter: float          # [s] noise on a crossing time: noise / slope of the front, both fronts
    dt: float

    @property
    def rise_incident(self) -> float:
        return self.incident_half - self.incident

    @property
    def rise_reflected(self) -> float:
        return self.reflected_half - self.reflected

    def L_i(self, c0: float) -> float:
        return 0.5 * c0 * (self.reflected_half - self.incident_half)

    def L_t(self, c0: float) -> Optional[float]:
        if self.transmitted is None:
            return None
        return c0 * (self.transmitted - self.incident) - self.L_i(c0)

    def resolution(self, c0: float) -> float:
        """dL_i [m]: the half-peak crossings of two fronts of different rise times agree to half
        the difference of the rise times, plus a tenth of the longer one, the noise and a sample
        each."""
        ri, rr = self.rise_incident, self.rise_reflected
        return 0.5 * c0 * (0.5 * abs(rr - ri) + 0.1 * max(ri, rr) + self.jitter + 2 * self.dt)

    def as_dict(self, c0: float) -> Dict[str, object]:
        return {"incident_foot": self.incident, "reflected_foot": self.reflected,
                "transmitted_foot": self.transmitted, "incident_half_peak": self.incident_half,
                "reflected_half_peak": self.reflected_half,
                "incident_gauge_to_face": self.L_i(c0), "transmitted_gauge_to_face": self.L_t(c0),
                "resolution_incident_gauge_to_face": self.resolution(c0)}


def pulse_timing(t: np.ndarray, eps_i: np.ndarray, eps_t: np.ndarray, sigma_i: float, sigma_t: float,
                 fraction: float = DEFAULT_THRESHOLD) -> Timing:
    """The feet of the incident, reflected and transmitted pulses, found without any gauge
    distance: the incident pulse is the incident gauge's first clear pulse, the reflected one
    the next pulse on that gauge after the incident pulse has ended (|x| below 10 % of its
    peak), the transmitted one the transmitted gauge's first clear pulse after the incident
    foot.  A pulse is "clear" above 20 % of the incident peak and NOISE_FACTOR times the noise.
    Raises LabRecordError naming what could not be found."""
    dt = float(t[1] - t[0])
    n = t.size
    i0 = _first_rise(t, eps_i)
    if i0 is None:
        raise LabRecordError("no incident pulse found: the incident signal is flat; check the columns")
    xi = np.abs(eps_i)
    # the incident pulse: from its first rise to where it falls below 10 % of its peak
    level = max(NOISE_FACTOR * sigma_i, TIMING_LEVEL * float(xi[i0:].max()))
    first = i0 + int(np.flatnonzero(xi[i0:] >= level)[0])
    j = _pulse_end(xi, first, 0.0)               # over the incident pulse, following its peak
    t_inc, h_inc, k_i = _foot(t, eps_i, i0, j, fraction)
    peak_i = float(xi[k_i])
    # the reflected pulse: the next clear pulse on the incident gauge, its sign free
    lev_r = max(NOISE_FACTOR * sigma_i, TIMING_LEVEL * peak_i)
    nxt = np.flatnonzero(xi[j:] >= lev_r)
    if not nxt.size:
        raise LabRecordError("the gauge distances cannot be found from the pulse timing: no reflected pulse "
                             f"follows the incident one on the incident gauge (above {lev_r:.3g}); give "
                             "--incident-gauge-to-face and --transmitted-gauge-to-face")
    r0 = j + int(nxt[0])
    # its extent: until it falls below 10 % of its own peak (its sign kept)
    s = np.sign(eps_i[r0])
    r1 = _pulse_end(s * eps_i, r0, lev_r)
    a = max(j, r0 - (r1 - r0) - int(round(2 * (h_inc - t_inc) / dt)) - 1)
    # the reflected's foot: search back from its first clear sample over the quiet gap
    t_ref, h_ref, k_r = _foot(t, np.where(np.sign(eps_i) == s, eps_i, 0.0), a, r1, fraction)
    slope_i = 0.5 * peak_i / max(h_inc - t_inc, dt)
    slope_r = 0.5 * abs(float(eps_i[k_r])) / max(h_ref - t_ref, dt)
    jitter = sigma_i / slope_i + sigma_i / slope_r
    # the transmitted pulse: the transmitted gauge's first clear pulse after the incident foot
    k0 = int(np.searchsorted(t, t_inc))
    xt = np.abs(eps_t)
    big = float(xt[k0:].max()) if k0 < n else 0.0
    lev_t = max(NOISE_FACTOR * sigma_t, TIMING_LEVEL * big)
    hits = np.flatnonzero(xt[k0:] >= lev_t) if big > NOISE_FACTOR * sigma_t else np.zeros(0, int)
    t_tr = None
    if hits.size:
        q0 = k0 + int(hits[0])
        s = np.sign(eps_t[q0])
        q1 = _pulse_end(s * eps_t, q0, lev_t)
        t_tr = _foot(t, np.where(np.sign(eps_t) == s, eps_t, 0.0), k0, q1, fraction)[0]
    return Timing(incident=t_inc, reflected=t_ref, transmitted=t_tr, incident_half=h_inc, reflected_half=h_ref,
                  jitter=float(jitter), dt=dt)
