"""What ./shpb summary says about a lab record: the real PMMA-13 record against HopPyBar's own
numbers, and synthetic records with closed-form answers for the windows, the manual starts, the
face stresses, the strain rate over a stated span, the noise and the smoothed peaks.

The synthetic record: steel bars (c0 = sqrt(200 GPa / 7850 kg/m^3)), gauge distances whole
multiples of c0 * dt (so the shifts to the faces are whole samples and exact), no Poisson ratio
(no dispersion correction), trapezoidal pulses (rise 10 us, plateau 80 us): incident -5e-4,
reflected +3e-4 after 2 L_i/c0, transmitted -1.5e-4 after (L_i + L_t)/c0 + 2 us.  At the faces,
on the plateau: P1 = -EF (eps_i + eps_r) = EF * 2e-4, P2 = -EF eps_t = EF * 1.5e-4.
"""
import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from postprocess import lab  # noqa: E402
from postprocess.analysis import analyze  # noqa: E402
from postprocess.schema import read_result  # noqa: E402
from postprocess.summary import DOC, summarize  # noqa: E402

# the real record lives beside the checkout (CI clones the kit next to shared/)
DATA = os.path.join(os.environ.get("SHPB_SHARED_DIR") or os.path.join(os.path.dirname(ROOT), "shared"), "data", "lab", "hoppybar-pmma13")  # SHPB_SHARED_DIR: the shared folder elsewhere (a worktree)
US = 1e-6
E, RHO = 200e9, 7850.0
C0 = float(np.sqrt(E / RHO))
DT = 0.5e-6
D_BAR, L_S, D_S = 0.02, 0.005, 0.01
EF = E * np.pi * D_BAR ** 2 / 4
A_S = np.pi * D_S ** 2 / 4


def shpb(*args, env=None):
    r = subprocess.run([os.path.join(ROOT, "shpb"), *map(str, args)], capture_output=True, text=True,
                       timeout=300, env=env)
    return r.returncode, r.stdout, r.stderr


def trapezoid(t, start, amp, rise=10e-6, plateau=80e-6):
    x = np.clip((t - start) / rise, 0, 1) - np.clip((t - start - rise - plateau) / rise, 0, 1)
    return amp * x


def synthetic(tmp_path, name="rec.csv", n_i=198, n_t=198, delay_r=0.0, eps_t=-1.5e-4, noise=(0.0, 0.0),
              spike=0.0, t0=-200e-6, n=2400):
    """Write a strain table; returns (path, bar values, arrays)."""
    L_i, L_t = n_i * DT * C0, n_t * DT * C0
    t = t0 + DT * np.arange(n)
    inc = trapezoid(t, 0.0, -5e-4) + trapezoid(t, 2 * L_i / C0 + delay_r, 3e-4)
    tra = trapezoid(t, (L_i + L_t) / C0 + 2e-6, eps_t)
    if spike:
        k = int(np.argmin(np.abs(t - ((L_i + L_t) / C0 + 50e-6))))
        tra[k] -= spike                                   # one sample, compression
    rng = np.random.default_rng(7)
    inc = inc + rng.normal(0, noise[0], n) if noise[0] else inc
    tra = tra + rng.normal(0, noise[1], n) if noise[1] else tra
    p = tmp_path / name
    p.write_text("time [s],incident,transmitted\n" + "".join(f"{a:.12e},{b:.12e},{c:.12e}\n"
                                                           for a, b, c in zip(t, inc, tra)))
    vals = {"bar_E": E, "bar_density": RHO, "bar_diameter": D_BAR, "incident_gauge_to_face": L_i,
            "transmitted_gauge_to_face": L_t, "specimen_length": L_S, "specimen_diameter": D_S}
    return p, vals, (t, inc, tra)


def cli_args(vals):
    return [a for k, v in vals.items() for a in ("--" + k.replace("_", "-"), repr(v))]


def summary_of(path, *extra):
    rc, out, err = shpb("summary", path, "--compact", *extra)
    assert rc == 0, err
    return json.loads(out)


def imported(tmp_path, p, vals, *extra, name="x.h5"):
    out = tmp_path / name
    rc, _, err = shpb("import-lab", p, *cli_args(vals), "--no-baseline", *extra, "--out", out)
    assert rc == 0, err
    return out, err


# ------------------------------------------------------------------------------------------------
# the real record against HopPyBar (../shared/data/lab/README.md)
# ------------------------------------------------------------------------------------------------
HOPPYBAR = {   # (Bragov 2022 dispersion correction, no correction)
    "sigma_max": (172.17e6, 176.79e6),                       # peak three-wave (mean of both faces)
    "strain_at_sigma_max": (0.04116, 0.04064),
    "sigma_back_face_max": (164.71e6, 166.17e6),             # its "1-wave"
    "sigma_front_face_max": (185.45e6, 190.76e6),            # its "2-wave"
    "strain_rate_true_reflected_mean": (5970.0, 6061.0),     # 1-wave true rate over 1-3 % true strain
}


@pytest.fixture(scope="module")
def pmma13(tmp_path_factory):
    ch = [os.path.join(DATA, f"180303_171828_Ch{i}.csv") for i in range(1, 5)]
    meta = os.path.join(DATA, "PMMA_13_Input.dat")
    missing = [p for p in ch + [meta] if not os.path.exists(p)]
    assert not missing, f"the PMMA-13 record is missing beside the checkout: {missing}"
    d = tmp_path_factory.mktemp("pmma13")
    env = dict(os.environ, SHPB_CACHE_DIR=str(d / "cache"))
    out = d / "pmma13.h5"
    rc, _, err = shpb("import-lab", "--incident-file", ch[0], "--incident-file", ch[1], "--transmitted-file", ch[2],
                      "--transmitted-file", ch[3], "--meta", meta, "--bridge", "half", "--out", out, env=env)
    assert rc == 0, err
    return out, env, err


@pytest.mark.parametrize("case", [0, 1], ids=["pochhammer", "no-correction"])
def test_pmma13_matches_hoppybar_within_1_percent(pmma13, case):
    out, env, _ = pmma13
    rc, so, err = shpb("summary", out, "--compact", "--rate-span", "0.01", "0.03",      # HopPyBar's span, given
                       *(["--dispersion", "shift"] if case else []), env=env)
    assert rc == 0, err
    s = json.loads(so)
    assert s["dispersion"] == ("pochhammer" if case == 0 else "shift")
    assert s["rate_span"] == [0.01, 0.03] and s["rate_span_kind"] == "true strain"
    for k, ref in HOPPYBAR.items():
        np.testing.assert_allclose(s[k], ref[case], rtol=0.01, err_msg=k)
    assert s["sigma_mean_faces_max"] == s["sigma_max"]
    assert s["units"]["sigma_back_face_max"] == "Pa" and s["units"]["strain_rate_true_reflected_mean"] == "1/s"


def test_pmma13_printed_starts_are_the_analysis_starts(pmma13):
    out, env, err = pmma13
    m = re.search(r"incident (-?[\d.]+) us, reflected (-?[\d.]+) us, transmitted (-?[\d.]+) us", err)
    assert m, err
    s = summary_of(out)
    for printed, key in zip(m.groups(), ("window_start", "reflected_window_start", "transmitted_window_start")):
        assert abs(float(printed) * US - s[key]) <= 0.006 * US, key


# ------------------------------------------------------------------------------------------------
# windows and pulse starts
# ------------------------------------------------------------------------------------------------
def test_window_length_follows_the_bars(tmp_path):
    """Transmitted gauge 0.4x as far as the incident one: 2 L_t/c0 would cut the window; with
    the transmitted bar's length known the limit is 2 L_i/c0, and the notes say which limit."""
    p, vals, _ = synthetic(tmp_path, n_i=200, n_t=80)
    L_i, L_t = vals["incident_gauge_to_face"], vals["transmitted_gauge_to_face"]
    out, _ = imported(tmp_path, p, vals, name="a.h5")
    s = summary_of(out)
    np.testing.assert_allclose(s["window_length"], 2 * L_t / C0, atol=DT)
    assert "2 L_t/c0" in s["window_limit"] and "unknown" in s["window_limit"]
    out, err = imported(tmp_path, p, dict(vals, transmitted_bar_length=1.0), name="b.h5")
    s = summary_of(out)
    np.testing.assert_allclose(s["window_length"], 2 * L_i / C0, atol=DT)
    assert s["window_limit"].startswith("window length") and "set by 2 L_i/c0" in s["window_limit"]
    assert "set by 2 L_i/c0" in err                                          # import says it too
    out, _ = imported(tmp_path, p, dict(vals, transmitted_bar_length=0.5), name="c.h5")
    s = summary_of(out)                                                      # far end closer: it limits
    np.testing.assert_allclose(s["window_length"], 2 * (0.5 - L_t) / C0, atol=DT)
    assert "far-end reflection" in s["window_limit"]


def test_manual_reflected_and_transmitted_starts_take_effect(tmp_path):
    """The reflected pulse arrives 3 us later than 2 L_i/c0 says (a mis-measured gauge distance)
    and the transmitted 2 us after its dead-reckoned place: dead-reckoned, the front face sees the
    incident's 10 us ramp with the reflected one 3 us behind, P1 peaking at the top of the
    incident ramp, EF (5e-4 - 0.7 * 3e-4) = EF 2.9e-4; with the starts given, the pulses are
    aligned and the plateau values come back: front EF 2e-4/A_s, back EF 1.5e-4/A_s."""
    p, vals, _ = synthetic(tmp_path, delay_r=3e-6)
    out, err = imported(tmp_path, p, vals, name="dead.h5")
    s0 = summary_of(out)
    np.testing.assert_allclose(s0["sigma_front_face_max"], EF * 2.9e-4 / A_S, rtol=0.01)
    t_inc = s0["window_start"]
    L_i, L_t = vals["incident_gauge_to_face"], vals["transmitted_gauge_to_face"]
    r_start = t_inc + 2 * L_i / C0 + 3e-6
    t_start = s0["transmitted_window_start"] + 2e-6                         # the transit, aligned away
    out, err = imported(tmp_path, p, vals, f"--reflected-start={r_start!r}", f"--transmitted-start={t_start!r}",
                        name="manual.h5")
    s1 = summary_of(out)
    assert abs(s1["reflected_window_start"] - r_start) <= DT / 2
    assert abs(s1["transmitted_window_start"] - t_start) <= DT / 2
    np.testing.assert_allclose(s1["sigma_front_face_max"], EF * 2e-4 / A_S, rtol=0.005)
    np.testing.assert_allclose(s1["sigma_back_face_max"], EF * 1.5e-4 / A_S, rtol=0.005)
    r = read_result(str(out))
    assert r["geometry"]["reflected_start_source"] == "manual"
    assert r["geometry"]["transmitted_start_source"] == "manual"


def test_one_threshold_meaning_across_subcommands(tmp_path):
    """Same help, same default, same function: a threshold given at import is the one the
    summary uses (unless the summary is given another)."""
    import argparse
    from postprocess import cli
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers()
    cli.register(sub)
    lab.register(sub)
    acts = {name: next(a for a in p._actions if "--threshold" in a.option_strings)
            for name, p in sub.choices.items() if name in ("summary", "report", "export", "import-lab")}
    assert len(acts) == 4
    assert len({a.help for a in acts.values()}) == 1 and len({a.default for a in acts.values()}) == 1
    p, vals, _ = synthetic(tmp_path)
    out, _ = imported(tmp_path, p, vals, "--threshold", "0.3", name="t.h5")
    r = read_result(str(out))
    assert r["geometry"]["pulse_threshold"] == 0.3
    s_def, s_03, s_01 = summary_of(out), summary_of(out, "--threshold", "0.3"), summary_of(out, "--threshold", "0.1")
    assert s_def["window_start"] == s_03["window_start"] == pytest.approx(r["geometry"]["incident_start"], abs=1e-12)
    assert s_01["window_start"] < s_03["window_start"]              # a lower threshold: an earlier foot


# ------------------------------------------------------------------------------------------------
# stresses, strain rates, noise, smoothing: closed forms
# ------------------------------------------------------------------------------------------------
def test_face_stresses_have_their_faces_names(tmp_path):
    p, vals, _ = synthetic(tmp_path)
    out, _ = imported(tmp_path, p, vals)
    s = summary_of(out)
    np.testing.assert_allclose(s["sigma_front_face_max"], EF * 2e-4 / A_S, rtol=0.003)     # P1/A_s
    np.testing.assert_allclose(s["sigma_back_face_max"], EF * 1.5e-4 / A_S, rtol=0.003)    # P2/A_s
    np.testing.assert_allclose(s["sigma_mean_faces_max"], EF * 1.75e-4 / A_S, rtol=0.003)
    assert s["sigma_max"] == s["sigma_mean_faces_max"]
    assert s["sigma_back_face_max_smoothed"] is None and s["peak_smoothing"] is None      # not asked for


def test_strain_rate_over_a_stated_span(tmp_path):
    """Constant engineering rates r on the plateau (reflected: 2 c0 eps_r / l_s; three waves:
    c0 (5 + 3 - 1.5)e-4 / l_s).  The true rate r/(1 - e) averaged over samples uniform in time
    from true strain a to b is r (b - a) / (e_b - e_a), e = 1 - exp(-true)."""
    p, vals, _ = synthetic(tmp_path)
    out, _ = imported(tmp_path, p, vals)
    s = summary_of(out)

    def mean_true(r, a, b):
        ea, eb = 1 - np.exp(-a), 1 - np.exp(-b)
        return r * (b - a) / (eb - ea)
    e_pk = -np.log1p(-s["strain_at_sigma_max"])               # the default span: 25-75 % of the strain at the peak
    np.testing.assert_allclose(s["rate_span"], [0.25 * e_pk, 0.75 * e_pk], rtol=1e-12)
    assert "25-75 %" in s["rate_span_kind"] and s["rate_span_units"] == "1"
    np.testing.assert_allclose(s["strain_rate_true_reflected_mean"],          # (the strain at a flat peak is
                               mean_true(2 * C0 * 3e-4 / L_S, 0.25 * e_pk, 0.75 * e_pk), rtol=0.02)  # early: ramp)
    out, _ = imported(tmp_path, p, vals, "--rate-span", "0.01", "0.03", name="a.h5")
    s = summary_of(out)
    np.testing.assert_allclose(s["strain_rate_true_reflected_mean"], mean_true(2 * C0 * 3e-4 / L_S, 0.01, 0.03),
                               rtol=0.002)
    np.testing.assert_allclose(s["strain_rate_true_3wave_mean"], mean_true(C0 * 6.5e-4 / L_S, 0.01, 0.03),
                               rtol=0.002)
    assert s["rate_span"] == [0.01, 0.03] and s["rate_span_units"] == "1" and s["rate_span_kind"] == "true strain"
    s_cli = summary_of(imported(tmp_path, p, vals, name="d.h5")[0], "--rate-span", "0.01", "0.03")
    assert s_cli["strain_rate_true_reflected_mean"] == s["strain_rate_true_reflected_mean"]   # summary option
    assert s_cli["rate_span"] == [0.01, 0.03]
    out, _ = imported(tmp_path, p, vals, "--rate-span", "0.02", "0.04", name="b.h5")
    s2 = summary_of(out)
    np.testing.assert_allclose(s2["strain_rate_true_reflected_mean"], mean_true(2 * C0 * 3e-4 / L_S, 0.02, 0.04),
                               rtol=0.002)
    # a time span on the plateau: the mean of r / (1 - e(t)), e linear in t
    r = 2 * C0 * 3e-4 / L_S
    t_face = s["window_start"] + vals["incident_gauge_to_face"] / C0
    out, _ = imported(tmp_path, p, vals, "--rate-span-time", repr(t_face + 30e-6), repr(t_face + 60e-6),
                      name="c.h5")
    s3 = summary_of(out)
    assert s3["rate_span_kind"].startswith("time") and s3["rate_span_units"] == "s"
    assert r < s3["strain_rate_true_reflected_mean"] < r * 1.05     # above r: 1/(1 - e) > 1, e < 5 %
    assert s3["strain_rate_true_reflected_mean"] != s["strain_rate_true_reflected_mean"]


def test_strain_rate_mean_is_what_its_definition_says(tmp_path):
    p, vals, _ = synthetic(tmp_path)
    out, _ = imported(tmp_path, p, vals)
    s = summary_of(out)
    t_face = s["window_start"] + vals["incident_gauge_to_face"] / C0
    np.testing.assert_allclose(s["strain_rate_mean"], s["strain_at_sigma_max"] / (s["t_sigma_max"] - t_face),
                               rtol=1e-9)
    assert "window_start" in DOC["strain_rate_mean"] and "start of loading" not in DOC["strain_rate_mean"]


def test_noise_is_the_baseline_rms_of_each_channel(tmp_path):
    p, vals, _ = synthetic(tmp_path, noise=(2e-6, 5e-7))
    out = tmp_path / "n.h5"
    rc, _, err = shpb("import-lab", p, *cli_args(vals), "--out", out)             # baseline removed
    assert rc == 0, err
    s = summary_of(out)
    np.testing.assert_allclose(s["noise_rms_incident_gauge"], 2e-6, rtol=0.12)
    np.testing.assert_allclose(s["noise_rms_transmitted_gauge"], 5e-7, rtol=0.12)
    np.testing.assert_allclose(s["noise_sigma_back_face"], EF / A_S * s["noise_rms_transmitted_gauge"], rtol=1e-12)
    assert s["units"]["noise_sigma_back_face"] == "Pa"


def test_smoothed_peaks_are_reported_beside_the_raw_ones(tmp_path):
    """One sample of the transmitted plateau 2e-5 higher (a quantisation step): the raw back-face
    peak has all of it, a 5-sample moving average a fifth."""
    p, vals, _ = synthetic(tmp_path, spike=2e-5)
    out, _ = imported(tmp_path, p, vals, "--peak-smoothing", "2.5e-6")
    s = summary_of(out)
    k = EF / A_S
    np.testing.assert_allclose(s["sigma_back_face_max"], k * (1.5e-4 + 2e-5), rtol=1e-3)
    np.testing.assert_allclose(s["sigma_back_face_max_smoothed"], k * (1.5e-4 + 2e-5 / 5), rtol=1e-3)
    assert s["peak_smoothing"] == 2.5e-6 and any("moving average over 5 samples" in n for n in s["lab_notes"])


def test_in_process_summary_equals_the_command(tmp_path):
    p, vals, _ = synthetic(tmp_path)
    out, _ = imported(tmp_path, p, vals)
    r = read_result(str(out))
    s = summarize(r, analyze(r))
    c = summary_of(out)
    for k in ("sigma_back_face_max", "strain_rate_true_reflected_mean", "window_length"):
        assert s[k] == c[k]
