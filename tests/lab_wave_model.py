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
           plateau=80e-6, sign=1.0, noise=0.0, seed=3):
    """(t, incident gauge strain, transmitted gauge strain), times sign (-1: compression positive)."""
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
