"""The crushing energy's estimators against an independent oracle: a small numpy mass-spring chain
(striker -> incident bar -> a two-mass specimen -> transmitted bar), integrated here by velocity
Verlet, whose energy bookkeeping is exact.  The specimen's absorbed energy at the time the wave
windows close (E_true = energy that left the striker minus what the striker and both bars hold,
friction-free, so anything not in the bars is in or was dissipated by the specimen) is compared with

* E_kr from the exact flux through the gauge links (postprocess.waves.flux_energies), and
* E_kr from EF c0 int eps^2 dt (postprocess.waves.pulse_energy), the continuous-bar formula.

No engine is involved."""
import math

import numpy as np
import pytest

from postprocess import waves as W

A, M_EL, EF, NB, NS = 0.01, 0.02465, 58.47e6, 100, 20      # element [m], mass [kg], EF [N], bar and striker elements
K = EF / A
C0 = A * math.sqrt(K / M_EL)


def simulate(k_spec, c_spec, m_spec=0.0155, v0=5.0, dt=5e-8, duration=5.5e-4, faces=None):
    """Velocity-Verlet chain; returns the gauge records and the true specimen energy at each step.
    ``faces`` (a dict) receives the bar faces' records as the engines write them: P1, P2 (the
    bar-specimen contact forces, compression positive) and x1, x2 (the face elements' positions)."""
    n = NS + NB + 2 + NB
    s0, s1 = NS + NB, NS + NB + 1          # the specimen's two masses
    m = np.full(n, M_EL)
    m[[s0, s1]] = m_spec
    # link i joins i and i+1: striker links, the striker-bar contact (compression only), bar links,
    # bar -> specimen (k_spec, compression only), the specimen's inner spring + dashpot, specimen -> bar
    kl = np.full(n - 1, K)
    kl[[s0 - 1, s1]] = 4 * k_spec
    kl[s0] = k_spec
    comp_only = np.zeros(n - 1, bool)
    comp_only[[NS - 1, s0 - 1, s1]] = True
    u = np.zeros(n)
    v = np.zeros(n)
    v[:NS] = v0
    gi = NS + NB // 2 - 1                  # incident gauge link (between elements gi and gi + 1)
    gt = s1 + 1 + NB // 2 - 1
    outside = np.ones(n, bool)
    outside[[s0, s1]] = False
    out_links = np.ones(n - 1, bool)
    out_links[[s0 - 1, s0, s1]] = False

    def forces(u, v):
        ext = u[1:] - u[:-1]
        f = kl * np.where(comp_only, np.minimum(ext, 0.0), ext)
        f[s0] += c_spec * (v[s1] - v[s0])
        F = np.zeros(n)
        F[:-1] += f
        F[1:] -= f
        return F, ext

    steps = int(duration / dt)
    eps_i, eps_t, vel_i, vel_t, e_out, e_between = (np.zeros(steps) for _ in range(6))
    inner = np.zeros(n, bool)
    inner[gi + 1:gt + 1] = True            # the elements between the two gauge links
    inner_links = np.zeros(n - 1, float)
    inner_links[gi + 1:gt] = 1.0
    inner_links[[gi, gt]] = 0.5            # half of each gauge link: the flux is taken at its midpoint
    E0 = 0.5 * M_EL * NS * v0 ** 2
    F, ext = forces(u, v)
    P1, P2, x1, x2 = (np.zeros(steps) for _ in range(4))
    for s in range(steps):
        eps_i[s], eps_t[s] = ext[gi] / A, ext[gt] / A
        P1[s] = -kl[s0 - 1] * min(ext[s0 - 1], 0.0)
        P2[s] = -kl[s1] * min(ext[s1], 0.0)
        x1[s], x2[s] = u[s0 - 1], u[s1 + 1]
        vel_i[s], vel_t[s] = 0.5 * (v[gi] + v[gi + 1]), 0.5 * (v[gt] + v[gt + 1])
        pe = 0.5 * kl * np.where(comp_only, np.minimum(ext, 0.0), ext) ** 2
        e_out[s] = 0.5 * np.sum(m[outside] * v[outside] ** 2) + np.sum(pe[out_links])
        # what entered the stretch between the gauge links: E0 minus what is outside it (so the dashpot's
        # dissipation counts as inside)
        e_between[s] = E0 - 0.5 * np.sum(m[~inner] * v[~inner] ** 2) - np.sum((1.0 - inner_links) * pe)
        vh = v + 0.5 * dt * F / m
        u = u + dt * vh
        F, ext = forces(u, vh)
        v = vh + 0.5 * dt * F / m
    t = dt * np.arange(steps)
    if faces is not None:
        faces.update(P1=P1, P2=P2, x1=x1, x2=x2)
    return t, eps_i, eps_t, vel_i, vel_t, E0 - e_out, e_between


def estimate(t, eps_i, eps_t, vel_i, vel_t, e_true, e_between):
    dt = t[1] - t[0]
    L = (NB // 2) * A                       # gauge-to-face distance
    win = W.find_windows(t, eps_i, eps_t, C0, L, L)
    inc, ref, tr = W.separate(t, eps_i, eps_t, win)
    e2 = [W.pulse_energy(x, dt, EF, C0) for x in (inc, ref, tr)]
    fl = W.flux_energies(eps_i, eps_t, vel_i, vel_t, win, dt, EF)
    tf0 = win.incident[0] + L / C0
    tf1 = min(tf0 + win.length, win.reflected[1] - L / C0, win.transmitted[1] - L / C0)
    # the flux integrals end with the windows: the reflected one at the incident gauge, the transmitted one
    # at the transmitted gauge; the region between the gauges then holds what the flux says
    i_end = win.slices["reflected"][1]
    assert win.slices["transmitted"][1] >= i_end
    return {"flux": fl["E_kr"], "eps2": e2[0] - e2[1] - e2[2], "true": float(np.interp(tf1, t, e_true)),
            "between": float(e_between[i_end]), "E_i_flux": fl["E_i"], "E_i_eps2": e2[0],
            "win": win, "P_t": -EF * eps_t * vel_t, "dt": dt}


@pytest.fixture(scope="module")
def intact():
    return estimate(*simulate(k_spec=2e9, c_spec=0.0))


@pytest.fixture(scope="module")
def crushing():
    return estimate(*simulate(k_spec=2e9, c_spec=4e3))


def test_flux_is_exact_for_the_energy_between_the_gauges(intact, crushing):
    """The flux estimator counts exactly the energy that entered the stretch between the two gauge
    links: the specimen plus what still travels in the two bar segments when the windows close.
    Checked against the oracle's own state (E0 minus the kinetic + elastic energy outside the links; the
    transmitted window runs on past the reflected one by the transit, and the energy that crossed
    the transmitted gauge in that extra time is added back).  EF c0 int eps^2 is not exact for it."""
    for r in (intact, crushing):
        a, b = r["win"].slices["reflected"][1], r["win"].slices["transmitted"][1]
        late_out = float(np.sum(r["P_t"][a:b]) * r["dt"])
        assert r["flux"] + late_out == pytest.approx(r["between"], rel=2e-3, abs=2e-5), r
        assert abs(r["eps2"] + late_out - r["between"]) > 5 * abs(r["flux"] + late_out - r["between"])


def test_neither_wave_estimator_reaches_the_specimen_energy_on_the_chain(intact, crushing):
    """What the oracle says about issue 17's goal (E_kr within 10 % of the accounting on the intact
    case, 1 % on a crushing one): the chain's near-cut-off ripple travels slowly, so when the windows
    close some of the reflected ripple is still between the face and the gauge (~16 mJ here, of a
    6.09 J pulse).  The flux counts it as absorbed; so does EF c0 int eps^2, less exactly.  This
    test pins the finding down so that a later estimator that meets the goal must change it."""
    assert intact["between"] - intact["true"] > 5e-3          # energy in the bars between gauge and face
    assert abs(intact["flux"] - intact["true"]) > 0.1 * abs(intact["true"])
    assert abs(crushing["flux"] - crushing["true"]) > 0.01 * crushing["true"]
    # the crushing case: absorbed energy a few per cent of E_i, the error the same ripple energy
    assert crushing["true"] > 0.02 * crushing["E_i_flux"]
    assert (crushing["flux"] - crushing["true"]) == pytest.approx(intact["flux"] - intact["true"], rel=0.2)


@pytest.mark.parametrize("c_spec", [0.0, 4e3])
def test_the_faces_work_is_the_specimens_energy(c_spec):
    """The simulations' headline estimator (postprocess.specimen.interface_work: the bar faces' work
    on the specimen from the recorded face forces and positions) against the oracle's exact specimen
    energy at the time the wave windows close, intact and crushing: within 0.05 mJ or 1e-3 relative
    (the oracle's own energy split at whole steps of velocity Verlet is good to ~0.02 mJ: it reads
    -0.023 mJ before any wave reaches the specimen), where the wave estimators miss by ~16 mJ
    (more than 10 % intact and 1 % crushing: test above)."""
    from postprocess.specimen import interface_work
    f = {}
    t, eps_i, eps_t, vel_i, vel_t, e_true, e_between = simulate(k_spec=2e9, c_spec=c_spec, faces=f)
    r = estimate(t, eps_i, eps_t, vel_i, vel_t, e_true, e_between)
    L = (NB // 2) * A
    tf1 = min(r["win"].incident[0] + L / C0 + r["win"].length, r["win"].reflected[1] - L / C0,
              r["win"].transmitted[1] - L / C0)
    W_faces = interface_work(f["P1"], f["P2"], f["x1"], f["x2"], r["dt"], tf1)
    true = float(e_true[int(math.ceil(tf1 / r["dt"] - 1e-9))])
    assert W_faces == pytest.approx(true, rel=1e-3, abs=5e-5)
    assert abs(r["flux"] - true) > 10 * abs(W_faces - true)


def test_flux_sign_conventions():
    """A right-going compressive pulse carries energy +x (E_i > 0); a left-going tensile one in the
    reflected window counts as E_r > 0; the result equals EF c0 int eps^2 for a non-dispersive pulse."""
    t = np.arange(4000) * 1e-7
    L = 0.5
    pulse = lambda t0: np.where((t >= t0) & (t < t0 + 8e-5), 1.0, 0.0)   # noqa: E731
    eps_i = -2e-4 * pulse(5e-5) + 1e-4 * pulse(5e-5 + 2 * L / C0)
    v_i = -C0 * (-2e-4 * pulse(5e-5)) + C0 * (1e-4 * pulse(5e-5 + 2 * L / C0))
    eps_t = np.zeros_like(t)
    win = W.find_windows(t, eps_i, eps_t + 1e-30, C0, L, L)
    fl = W.flux_energies(eps_i, eps_t, v_i, eps_t, win, 1e-7, EF)
    inc, ref, _ = W.separate(t, eps_i, eps_t, win)
    assert fl["E_i"] == pytest.approx(W.pulse_energy(inc, 1e-7, EF, C0), rel=1e-12)
    assert fl["E_r"] == pytest.approx(W.pulse_energy(ref, 1e-7, EF, C0), rel=1e-12)
    assert fl["E_r"] > 0 and fl["E_i"] > 0
