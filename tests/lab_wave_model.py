"""A closed-form 1D wave model of a split Hopkinson bar test, for the lab importer's tests.

Trapezoidal pulses on non-dispersive bars (c0 = sqrt(E/rho)), tension positive: the incident
pulse (compressive) at the incident gauge from t = 0, the reflected one 2 L_i/c0 later, the
transmitted one (L_i + L_t)/c0 + transit later at the transmitted gauge, and — with a
transmitted bar of length L_bar_t — the free far end's reflection of the transmitted pulse,
inverted (tensile), 2 (L_bar_t - L_t)/c0 after it.  Every time, distance and sign is known, so a
test can say what the importer must find.
"""
import numpy as np

E, RHO = 200e9, 7850.0
C0 = float(np.sqrt(E / RHO))
D_BAR, L_S, D_S = 0.02, 0.005, 0.01
EF = E * np.pi * D_BAR ** 2 / 4
A_S = np.pi * D_S ** 2 / 4
AMP = {"incident": -5e-4, "reflected": 3e-4, "transmitted": -2e-4}   # 5 - 3 = 2: equilibrium


def trapezoid(t, start, amp, rise=10e-6, plateau=80e-6):
    x = np.clip((t - start) / rise, 0, 1) - np.clip((t - start - rise - plateau) / rise, 0, 1)
    return amp * x


def record(L_i, L_t, L_bar_t=None, transit=2e-6, dt=0.5e-6, t0=-200e-6, duration=None, rise=10e-6,
           plateau=80e-6, sign=1.0, noise=0.0, seed=3, c0=C0, amp=None):
    """(t, incident gauge strain, transmitted gauge strain), times sign (-1: compression positive)."""
    C0 = c0
    AMP = amp or globals()["AMP"]
    t_end = duration if duration is not None else 2 * (L_i + L_t) / C0 + 4 * (rise + plateau)
    n = int(round((t_end - t0) / dt))
    t = t0 + dt * np.arange(n)
    kw = dict(rise=rise, plateau=plateau)
    inc = trapezoid(t, 0.0, AMP["incident"], **kw) + trapezoid(t, 2 * L_i / C0, AMP["reflected"], **kw)
    t_arr = (L_i + L_t) / C0 + transit
    tra = trapezoid(t, t_arr, AMP["transmitted"], **kw)
    if L_bar_t is not None:
        tra = tra - trapezoid(t, t_arr + 2 * (L_bar_t - L_t) / C0, AMP["transmitted"], **kw)
    if noise:
        rng = np.random.default_rng(seed)
        inc = inc + rng.normal(0, noise, n)
        tra = tra + rng.normal(0, noise, n)
    return t, sign * inc, sign * tra


def write_csv(path, t, inc, tra):
    with open(path, "w") as fh:
        fh.write("time [s],incident,transmitted\n")
        fh.writelines(f"{a:.12e},{b:.12e},{c:.12e}\n" for a, b, c in zip(t, inc, tra))
    return path


def bar_args(L_i=None, L_t=None, **extra):
    v = {"bar_E": E, "bar_density": RHO, "bar_diameter": D_BAR, "specimen_length": L_S, "specimen_diameter": D_S,
         "incident_gauge_to_face": L_i, "transmitted_gauge_to_face": L_t, **extra}
    return [a for k, x in v.items() if x is not None for a in ("--" + k.replace("_", "-"), repr(x))]


# a HopPyBar .raw (the LANL layout): tab separated, Windows-1252; columns 1-2 the test's metadata
# (unit in the key), columns 3-4 the incident/reflected and transmitted waveforms [V] after a header
# row naming them and two rows holding t0 and the sample interval [s]; compression positive.
RAW_BAR = {"E": 109.297184e9, "rho": 4416.0, "c0": 4974.964141, "d": 9.47e-3, "L": 0.381, "GF": (2.061, 2.062),
           "V_exc": 8.0, "gain": (200.0, 200.0), "cal_gain": (200.0, 500.0), "l_s": 3.204e-3, "d_s": 6.34e-3}


def raw_meta_rows(b=RAW_BAR):
    return [("Test Date", "12/1/2006"), ("Test Time", "11:48:55 AM"), ("System ID", "HE"),
            ("Test Loading", "Compression"), ("Sample Description", "OFE Cu"),
            ("Initial Sample Diameter(mm)", f"{b['d_s'] * 1e3:g}"), ("Initial Sample Length(mm)", f"{b['l_s'] * 1e3:g}"),
            ("Test Temperature(\u00b0C)", "0"), ("Striker Length(mm)", "127"),
            ("Incident/Reflected Bar Gain", f"{b['gain'][0]:g}"), ("Transmitted Bar Gain", f"{b['gain'][1]:g}"),
            ("", ""), ("Incident Bar Properties", "")] + [
        row for bar, k in (("Incident", 0), ("Transmitted", 1)) for row in (
            (f"{bar} Bar Calibrated Gage Factor", f"{b['GF'][k]:g}"),
            (f"{bar} Bar Reflected Time Sound Speed(m/s)", "4865.900383"),
            (f"{bar} Bar Young's Modulus(GPa)", f"{b['E'] / 1e9:.9g}"), (f"{bar} Bar Poisson Ratio", "0.330302"),
            (f"{bar} Bar Rod Sound Speed(m/s)", f"{b['c0']:.10g}"),
            (f"{bar} Bar Longitudinal Sound Speed(m/s)", "6059"),
            (f"{bar} Bar Density(kg/m^3)", f"{b['rho'] / 1e3:g}"),          # g/cm^3 under a kg/m^3 label
            (f"{bar} Bar Diameter(mm)", f"{b['d'] * 1e3:g}"),
            (f"{bar} Bar Strain Gage Location(mm)", f"{b['L'] * 1e3:g}"),
            (f"{bar} Bar Excitation Voltage(V)", f"{b['V_exc']:g}"),
            (f"{bar} Bar Calibrated Gain", f"{b['cal_gain'][k]:g}"), ("", ""))]


def volts(eps, k, b=RAW_BAR):
    """Half bridge, two active arms (HopPyBar: eps = (2/GF) V / (gain V_exc))."""
    return eps * b["GF"][k] * b["gain"][k] * b["V_exc"] / 2.0


def write_raw(path, t0, dt, v_i, v_t, meta=None):
    meta = raw_meta_rows() if meta is None else meta
    n = len(v_i)
    rows = [("Incident/Reflected Waveform", "Transmitted Waveform"), (f"{t0:.2E}", f"{t0:.2E}"),
            (f"{dt:.2E}", f"{dt:.2E}")] + [(f"{a:.6g}", f"{c:.6g}") for a, c in zip(v_i, v_t)]
    lines = []
    for i, (w1, w2) in enumerate(rows):
        k, v = meta[i] if i < len(meta) else ("", "")
        lines.append(f"{k}\t{v}\t{w1}\t{w2}")
    with open(path, "wb") as fh:
        fh.write(("\r\n".join(lines) + "\r\n").encode("cp1252"))
    return path


def raw_record(path, L_bar_t=None, n=5000, dt=1e-7, t0=-5e-5, noise=0.0):
    """A compression-positive Ti-bar record as a HopPyBar .raw; returns (path, t, eps_i, eps_t)
    (the strains tension positive, as the importer must find them)."""
    b = RAW_BAR
    t, ei, et = record(b["L"], b["L"], L_bar_t=L_bar_t, transit=1e-6, dt=dt, t0=t0, duration=t0 + n * dt,
                       rise=5e-6, plateau=40e-6, c0=b["c0"], noise=noise)
    write_raw(path, t0, dt, -volts(ei, 0), -volts(et, 1))
    return path, t, ei, et
