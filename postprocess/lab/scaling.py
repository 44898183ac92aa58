"""Signal to strain (bridge equation) and the bar and specimen data."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, Mapping, Optional

from .common import BRIDGE_ARMS, C0_RTOL, SIGNAL_UNITS, VOLTAGE_UNITS, LabRecordError
from .metadata import FIELDS


# ================================================================================================
# calibration and bar data
# ================================================================================================
@dataclass(frozen=True)
class Calibration:
    """How one bar's signal becomes strain.  ``signal_units`` strain / microstrain need nothing
    else; V / mV need ``gauge_factor``, ``excitation`` [V] and ``bridge`` (quarter, half, full)
    with ``active_arms`` (default 1, 2, 4; may be fractional, e.g. 1 + nu for an axial plus a
    transverse gauge) and ``gain``: eps = 4 V / (active_arms * gauge_factor * gain * excitation)."""
    bar: str
    signal_units: str = "strain"
    gauge_factor: Optional[float] = None
    gain: float = 1.0
    excitation: Optional[float] = None
    bridge: Optional[str] = None
    active_arms: Optional[float] = None
    strain_per_volt: Optional[float] = None

    def __post_init__(self):
        who = f"{self.bar} bar"
        if self.signal_units not in SIGNAL_UNITS:
            raise LabRecordError(f"{who}: signal units {self.signal_units!r} are not allowed: expected one of "
                                 f"{', '.join(SIGNAL_UNITS)}")
        if self.strain_per_volt is not None:
            k = self.strain_per_volt
            if not (isinstance(k, (int, float)) and math.isfinite(k) and k != 0):
                raise LabRecordError(f"{who}: --strain-per-volt {k!r} is not allowed: expected a non-zero number "
                                     "(strain per volt at the recorder, e.g. 9.524e-4)")
            if self.signal_units not in VOLTAGE_UNITS:
                raise LabRecordError(f"{who}: --strain-per-volt is given but the signal units are "
                                     f"{self.signal_units!r}: give --signal-units V or mV")
            return
        if self.signal_units not in VOLTAGE_UNITS:
            return
        if self.bridge is None:
            raise LabRecordError(f"{who}: voltage signals need --strain-per-volt K, or the bridge type: give --bridge "
                                 "quarter, half or full (with the gauge factor and excitation)")
        if self.bridge not in BRIDGE_ARMS:
            raise LabRecordError(f"{who}: unknown bridge type {self.bridge!r}: expected quarter, half or full")
        arms = BRIDGE_ARMS[self.bridge]
        if self.active_arms is None:
            object.__setattr__(self, "active_arms", float(arms))
        for name, v in (("gauge_factor", self.gauge_factor), ("excitation", self.excitation)):
            if v is None:
                raise LabRecordError(f"{who}: voltage signals need the {name.replace('_', ' ')}: give "
                                     f"--{name.replace('_', '-')} (or --meta)")
        for name, v in (("gauge_factor", self.gauge_factor), ("gain", self.gain), ("excitation", self.excitation)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise LabRecordError(f"{who}: {name.replace('_', ' ')} = {v!r} is not allowed: expected a "
                                     "positive number")
        if not (0 < self.active_arms <= arms):
            raise LabRecordError(f"{who}: active arms = {self.active_arms!r} is not allowed for a {self.bridge} "
                                 f"bridge: expected a number in (0, {arms}]")

    @property
    def strain_per_unit(self) -> float:
        """Strain per unit of the signal (per volt, per millivolt, 1 or 1e-6)."""
        u = SIGNAL_UNITS[self.signal_units]
        if self.signal_units not in VOLTAGE_UNITS:
            return u
        if self.strain_per_volt is not None:
            return u * self.strain_per_volt
        return u * 4.0 / (self.active_arms * self.gauge_factor * self.gain * self.excitation)

    def as_dict(self) -> Dict:
        d = {"signal_units": self.signal_units, "strain_per_unit": self.strain_per_unit}
        if self.strain_per_volt is not None:
            d["strain_per_volt"] = self.strain_per_volt
        elif self.signal_units in VOLTAGE_UNITS:
            d.update(gauge_factor=self.gauge_factor, gain=self.gain, excitation=self.excitation,
                     bridge=self.bridge, active_arms=self.active_arms)
        return d


@dataclass(frozen=True)
class BarData:
    """Bars and specimen, SI: the /geometry attributes of a lab record."""
    bar_E: float
    bar_density: float
    c0: float
    bar_diameter: float
    bar_area: float
    incident_gauge_to_face: float
    transmitted_gauge_to_face: float
    specimen_length: float
    specimen_area: float
    bar_poisson: Optional[float] = None
    specimen_diameter: Optional[float] = None
    incident_bar_length: Optional[float] = None
    transmitted_bar_length: Optional[float] = None

    @classmethod
    def from_values(cls, v: Mapping[str, object], unknown_ok: tuple = ()) -> "BarData":
        """Resolve c0, density and E (two of them suffice; all three must agree to 1 %), the
        areas from the diameters, and check every value; all missing fields in one message.
        Fields named in ``unknown_ok`` (the gauge distances, which the pulse timing can give) may
        be missing when nothing else is: they are then NaN, to be filled by the caller."""
        E, rho, c0 = (v.get(k) for k in ("bar_E", "bar_density", "c0"))
        for k in FIELDS:
            x = v.get(k)
            if x is not None and not (isinstance(x, (int, float)) and math.isfinite(x)):
                raise LabRecordError(f"{k} = {x!r} is not allowed: expected a number")
        missing = []
        if E is None and (rho is None or c0 is None):
            missing.append("bar_E (--bar-E), or bar_density and c0")
        elif c0 is None and rho is None:
            missing.append("bar_density (--bar-density) or c0 (--c0)")
        if v.get("bar_diameter") is None and v.get("bar_area") is None:
            missing.append("bar_diameter (--bar-diameter) or bar_area (--bar-area)")
        if v.get("specimen_length") is None:
            missing.append("specimen_length (--specimen-length)")
        if v.get("specimen_diameter") is None and v.get("specimen_area") is None:
            missing.append("specimen_diameter (--specimen-diameter) or specimen_area (--specimen-area)")
        gauges = [k for k in ("incident_gauge_to_face", "transmitted_gauge_to_face") if v.get(k) is None]
        if missing or any(k not in unknown_ok for k in gauges):
            missing[1:1] = [f"{k} (--{k.replace('_', '-')})" for k in gauges]
            raise LabRecordError("missing bar/specimen data: " + "; ".join(missing) + " (command line or --meta)")
        v = dict(v, **{k: math.nan for k in gauges})
        for k in FIELDS:
            x = v.get(k)
            if x is None:
                continue
            if k == "bar_poisson":
                if not -1.0 < x < 0.5:
                    raise LabRecordError(f"bar_poisson = {x!r} is not allowed: expected a number in (-1, 0.5)")
            elif not x > 0 and not (k in gauges and math.isnan(x)):
                raise LabRecordError(f"{k} = {x!r} is not allowed: expected a positive number (SI units)")
        for bar in ("incident", "transmitted"):
            Lb, Lg = v.get(f"{bar}_bar_length"), v.get(f"{bar}_gauge_to_face")
            if Lb is not None and Lb <= Lg:   # (an unknown gauge distance, NaN, is checked once found)
                raise LabRecordError(f"{bar}_bar_length = {Lb!r} m is not allowed: expected more than the gauge's "
                                     f"distance to the specimen face ({Lg!r} m)")
        if c0 is None:
            c0 = math.sqrt(E / rho)
        elif E is None:
            E = rho * c0 * c0
        if rho is None:
            rho = E / (c0 * c0)
        if abs(math.sqrt(E / rho) - c0) > C0_RTOL * c0 and v.get("bar_density") is not None and \
                abs(math.sqrt(E / (1e3 * rho)) - c0) <= C0_RTOL * c0:
            raise LabRecordError(f"bar_density = {rho:.6g} kg/m^3 is not the density of a bar (c0 = {c0:.6g} m/s "
                                 f"and E = {E:.6g} Pa give {E / c0 ** 2:.6g} kg/m^3): the value is in g/cm^3 "
                                 f"(HopPyBar files label it kg/m^3); give --bar-density {1e3 * rho:.6g}")
        if abs(math.sqrt(E / rho) - c0) > C0_RTOL * c0:
            raise LabRecordError(f"bar data disagree: c0 = {c0:.6g} m/s but sqrt(E/rho) = {math.sqrt(E / rho):.6g} m/s "
                                 f"(E = {E:.6g} Pa, density = {rho:.6g} kg/m^3); give two of the three, or the "
                                 "rod wave speed as c0 (not a speed from the reflection time)")
        d = v.get("bar_diameter")
        A = v.get("bar_area")
        if A is None:
            A = math.pi * d * d / 4.0
        if d is None:
            d = math.sqrt(4.0 * A / math.pi)
        ds = v.get("specimen_diameter")
        As = v.get("specimen_area")
        if As is None:
            As = math.pi * ds * ds / 4.0
        return cls(bar_E=float(E), bar_density=float(rho), c0=float(c0), bar_diameter=float(d), bar_area=float(A),
                   incident_gauge_to_face=float(v["incident_gauge_to_face"]),
                   transmitted_gauge_to_face=float(v["transmitted_gauge_to_face"]),
                   specimen_length=float(v["specimen_length"]), specimen_area=float(As),
                   bar_poisson=None if v.get("bar_poisson") is None else float(v["bar_poisson"]),
                   specimen_diameter=None if ds is None else float(ds),
                   **{k: float(v[k]) for k in ("incident_bar_length", "transmitted_bar_length")
                      if v.get(k) is not None})

    def geometry_attrs(self) -> Dict[str, float]:
        g = {"c0": self.c0, "bar_EF": self.bar_E * self.bar_area, "bar_area": self.bar_area, "bar_E": self.bar_E,
             "bar_density": self.bar_density, "bar_diameter": self.bar_diameter,
             "incident_gauge_to_face": self.incident_gauge_to_face,
             "transmitted_gauge_to_face": self.transmitted_gauge_to_face,
             "specimen_length": self.specimen_length, "specimen_area": self.specimen_area}
        if self.bar_poisson is not None:
            g["bar_poisson"] = self.bar_poisson
        if self.specimen_diameter is not None:
            g["specimen_diameter"] = self.specimen_diameter
        for k in ("incident_bar_length", "transmitted_bar_length"):
            if getattr(self, k) is not None:
                g[k] = getattr(self, k)
        return g
