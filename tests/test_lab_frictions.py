"""The frictions of importing other labs' records (issue 18), on records from the closed-form 1D
wave model of tests/lab_wave_model.py (every distance, sign and arrival known) and on the real
PMMA-13 record:

* gauge distances found from the pulse timing when the record gives none, and a WARNING when
  given ones disagree with it beyond its resolution;
* the transmitted bar's far-end reflection inside the default window found and the window closed
  before it, said so;
* the sign found from the incident (and transmitted) pulse: a compression-positive record is
  flipped, said so; --invert that would make the incident pulse tensile is refused;
* HopPyBar's .raw (metadata in columns 1-2, waveforms in 3-4, t0 and dt in two header rows)
  readable as the record and as --meta;
* the messages the issue lists.
"""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "tests"))

import lab_wave_model as M  # noqa: E402
from postprocess.analysis import analyze  # noqa: E402
from postprocess.schema import read_result  # noqa: E402
from postprocess.summary import summarize  # noqa: E402

DATA = os.path.join(os.environ.get("SHPB_SHARED_DIR") or os.path.join(os.path.dirname(ROOT), "shared"),
                    "data", "lab", "hoppybar-pmma13")
DT = 0.5e-6
STEP = M.C0 * DT             # distances in whole samples of travel: the shifts to the faces are exact


def shpb(*args):
    r = subprocess.run([os.path.join(ROOT, "shpb"), *map(str, args)], capture_output=True, text=True, timeout=300)
    return r.returncode, r.stdout, r.stderr


def imported(tmp_path, rec, *args, name="r"):
    """Write the model record as a CSV, import it with the model's bar data plus ``args``;
    (result file, stderr)."""
    p = M.write_csv(str(tmp_path / f"{name}.csv"), *rec)
    out = tmp_path / f"{name}.h5"
    rc, _, err = shpb("import-lab", p, "--no-baseline", *args, "--out", out)
    assert rc == 0, err
    return str(out), err


def summary(path, dispersion="auto", length=None):
    r = read_result(path)
    return summarize(r, analyze(r, dispersion=dispersion, length=length))


def refused(*args):
    rc, out, err = shpb(*args)
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err, (rc, err)
    return err


# ------------------------------------------------------------------------------------------------
# 1. gauge distances from the pulse timing
# ------------------------------------------------------------------------------------------------
L_I, L_T = 400 * STEP, 500 * STEP           # 1.009 m, 1.262 m


def test_unknown_gauge_distances_come_from_the_timing(tmp_path):
    """No distance given: 2 L_i/c0 is the reflected front's delay (half-peak crossings), (L_i + L_t)/c0
    the transmitted foot's delay, the 2 us specimen transit included; the file and the import say
    where they came from, and the stresses are the closed-form ones."""
    out, err = imported(tmp_path, M.record(L_I, L_T, dt=DT), *M.bar_args())
    g = read_result(out)["geometry"]
    np.testing.assert_allclose(g["incident_gauge_to_face"], L_I, atol=0.2 * STEP)
    np.testing.assert_allclose(g["transmitted_gauge_to_face"], L_T + M.C0 * 2e-6, atol=2 * STEP)
    assert g["incident_gauge_to_face_source"] == g["transmitted_gauge_to_face_source"] == "pulse timing"
    assert summary(out)["transmitted_gauge_to_face_source"] == "pulse timing"
    p = json.loads(read_result(out)["attrs"]["params"])
    assert p["incident_gauge_to_face_source"] == "pulse timing"
    assert f"incident_gauge_to_face = {g['incident_gauge_to_face']:.5g} m from the pulse timing (not given)" in err
    assert "transmitted_gauge_to_face" in err and "specimen transit" in err and "WARNING" not in err
    s = summary(out)
    np.testing.assert_allclose(s["sigma_front_face_max"], M.EF * 2e-4 / M.A_S, rtol=0.01)
    np.testing.assert_allclose(s["sigma_back_face_max"], M.EF * 2e-4 / M.A_S, rtol=0.01)


def test_given_distances_that_disagree_with_the_timing_warn(tmp_path):
    """The issue's large-bar case: the timing says 2.404 / 2.851 m, 2.45 / 2.45 m were guessed."""
    rec = M.record(2.404, 2.851, dt=1e-6)
    out, err = imported(tmp_path, rec, *M.bar_args(2.45, 2.45), name="guess")
    assert "WARNING: incident_gauge_to_face = 2.45 m given, but the pulse timing says 2.404 m" in err
    assert "WARNING: transmitted_gauge_to_face = 2.45 m given" in err
    s = summary(out)                                       # the summary says it again, to whoever reads it later
    assert sum(n.startswith("import: WARNING: ") for n in s["lab_notes"]) == 2
    _, err = imported(tmp_path, rec, *M.bar_args(2.404, 2.851), name="right")
    assert "WARNING" not in err
    _, err = imported(tmp_path, rec, *M.bar_args(2.404, 3.3), name="late")      # arrives before it could
    assert "WARNING: transmitted_gauge_to_face = 3.3 m given, but the transmitted pulse arrives" in err


def test_real_record_distances_agree_with_its_timing(tmp_path):
    """PMMA-13 gives 102.02 / 101.35 mm: the timing agrees (no WARNING), 2 L_i/c0 within 1 %."""
    ch = [os.path.join(DATA, f"180303_171828_Ch{i}.csv") for i in range(1, 5)]
    out = tmp_path / "p.h5"
    rc, _, err = shpb("import-lab", "--incident-file", ch[0], "--incident-file", ch[1], "--transmitted-file", ch[2],
                      "--transmitted-file", ch[3], "--meta", os.path.join(DATA, "PMMA_13_Input.dat"), "--bridge",
                      "half", "--out", out)
    assert rc == 0, err
    assert "WARNING" not in err and "multiplied by -1" not in err     # compression is negative voltage there
    timing = json.loads(read_result(str(out))["attrs"]["lab"])["timing"]
    np.testing.assert_allclose(timing["incident_gauge_to_face"], 0.10202, rtol=0.01)


def test_unknown_distances_without_a_reflected_pulse_are_refused(tmp_path):
    rec = M.record(L_I, L_T, dt=DT, amp={"incident": -5e-4, "reflected": 0.0, "transmitted": -5e-4})
    p = M.write_csv(str(tmp_path / "n.csv"), *rec)
    err = refused("import-lab", p, *M.bar_args(), "--out", tmp_path / "n.h5")
    assert "no reflected pulse" in err and "--incident-gauge-to-face" in err
    assert not (tmp_path / "n.h5").exists()


# ------------------------------------------------------------------------------------------------
# 2. the transmitted bar's far-end reflection
# ------------------------------------------------------------------------------------------------
def test_far_end_reflection_closes_the_window(tmp_path):
    """Transmitted gauge past mid-bar, the bar's length not given: the default window (2 L_i/c0 =
    2 L_t/c0 = 396 us) would hold the reflection (tension) 200 us after the transmitted front.  The
    pulse (100 us) has ended by then: the window closes at the reflection's foot, the back face never
    reads tension, and the window is the one the bar's length would give."""
    L, Lb = 400 * STEP, 400 * STEP + 0.5 * M.C0 * 200e-6
    rec = M.record(L, L, L_bar_t=Lb, dt=DT)
    out, err = imported(tmp_path, rec, *M.bar_args(L, L))
    assert "second arrival at the transmitted gauge" in err and "far-end reflection" in err
    s = summary(out)
    assert "far-end reflection" in s["window_limit"]
    arrival = (2 * L) / M.C0 + 2e-6 + 200e-6                          # the reflection's foot at the gauge
    end = s["transmitted_window_start"] + s["window_length"] + s["transit"]     # [start, end) at the gauge
    assert arrival - 2 * DT <= end <= arrival + DT + 1e-12
    r = read_result(out)
    a = analyze(r)
    back = a["response"]["stresses"]["sigma = P2 / A_SA"][a["response"]["mask"]]
    assert back.min() > -0.01 * back.max()                            # no tension: the reflection is out
    np.testing.assert_allclose(back.max(), M.EF * 2e-4 / M.A_S, rtol=1e-3)
    out2, _ = imported(tmp_path, rec, *M.bar_args(L, L), "--transmitted-bar-length", repr(Lb), name="known")
    s2 = summary(out2)            # the bar's length gives 2 (L_bar,t - L_t)/c0 from the window's opening
    assert s2["window_length"] == pytest.approx(2 * (Lb - L) / M.C0, abs=DT) and s2["window_length"] <= s["window_length"]


def test_far_end_reflection_while_the_pulse_lasts(tmp_path):
    """The reflection arrives 50 us after the front, inside the 100 us pulse: it cancels the
    compression before the gauge turns tensile.  The window closes before the reflection arrived."""
    L, Lb = 400 * STEP, 400 * STEP + 0.5 * M.C0 * 50e-6
    out, err = imported(tmp_path, M.record(L, L, L_bar_t=Lb, dt=DT), *M.bar_args(L, L))
    assert "far-end reflection" in err and "while the pulse lasted" in err
    s = summary(out)
    arrival = (2 * L) / M.C0 + 2e-6 + 50e-6
    assert s["transmitted_window_start"] + s["window_length"] + s["transit"] <= arrival + DT + 1e-12
    a = analyze(read_result(out))
    back = a["response"]["stresses"]["sigma = P2 / A_SA"][a["response"]["mask"]]
    np.testing.assert_allclose(back.max(), M.EF * 2e-4 / M.A_S, rtol=1e-3)
    assert back.min() > -0.01 * back.max()


def test_a_given_window_holding_the_reflection_is_warned_about(tmp_path):
    L, Lb = 400 * STEP, 400 * STEP + 0.5 * M.C0 * 200e-6
    out, _ = imported(tmp_path, M.record(L, L, L_bar_t=Lb, dt=DT), *M.bar_args(L, L))
    s = summary(out, length=390e-6)
    assert s["window_length"] == pytest.approx(390e-6, abs=DT)
    assert any(n.startswith("WARNING: the window (--window) holds a second arrival") for n in s["notes"])


# ------------------------------------------------------------------------------------------------
# 3. the sign from the incident pulse
# ------------------------------------------------------------------------------------------------
def test_compression_positive_record_is_flipped_and_said(tmp_path):
    rec = M.record(L_I, L_T, dt=DT)
    ref, _ = imported(tmp_path, rec, *M.bar_args(L_I, L_T), name="neg")
    flip = M.record(L_I, L_T, dt=DT, sign=-1.0)
    out, err = imported(tmp_path, flip, *M.bar_args(L_I, L_T), name="pos")
    for bar in ("incident", "transmitted"):
        assert f"NOTE: the {bar} pulse is positive in the record (compression positive)" in err
    p = json.loads(read_result(out)["attrs"]["params"])
    assert p["incident_sign_flipped"] and p["transmitted_sign_flipped"]
    s, s0 = summary(out), summary(ref)
    assert s["sigma_max"] == s0["sigma_max"] and s["sigma_max"] > 100e6
    assert not json.loads(read_result(ref)["attrs"]["params"])["incident_sign_flipped"]


def test_transmitted_bar_of_the_other_polarity_is_flipped_alone(tmp_path):
    t, i, tr = M.record(L_I, L_T, dt=DT)
    out, err = imported(tmp_path, (t, i, -tr), *M.bar_args(L_I, L_T))
    assert "the transmitted pulse is positive in the record" in err and "the incident pulse is positive" not in err
    np.testing.assert_allclose(summary(out)["sigma_back_face_max"], M.EF * 2e-4 / M.A_S, rtol=1e-3)


def test_invert_that_makes_the_incident_pulse_tensile_is_refused(tmp_path):
    p = M.write_csv(str(tmp_path / "a.csv"), *M.record(L_I, L_T, dt=DT))
    err = refused("import-lab", p, *M.bar_args(L_I, L_T), "--invert", "--out", tmp_path / "a.h5")
    assert "--invert" in err and "tensile" in err and not (tmp_path / "a.h5").exists()
    q = M.write_csv(str(tmp_path / "b.csv"), *M.record(L_I, L_T, dt=DT, sign=-1.0))
    rc, _, err = shpb("import-lab", q, *M.bar_args(L_I, L_T), "--invert", "--out", tmp_path / "b.h5")
    assert rc == 0 and "multiplied by -1" not in err                  # --invert did it, as asked


# ------------------------------------------------------------------------------------------------
# 6, 7. HopPyBar's .raw
# ------------------------------------------------------------------------------------------------
def _raw_closed_form():
    b = M.RAW_BAR
    EF = b["E"] * np.pi * b["d"] ** 2 / 4
    return EF * 2e-4 / (np.pi * b["d_s"] ** 2 / 4)


def test_hoppybar_raw_is_the_record_and_its_metadata(tmp_path):
    raw, t, ei, et = M.raw_record(str(tmp_path / "cu.raw"))
    out = tmp_path / "cu.h5"
    rc, _, err = shpb("import-lab", raw, "--bridge", "half", "--bar-density", "4416", "--out", out)
    assert rc == 0, err
    assert "HopPyBar .raw header rows, not samples" in err and "columns 1-2 are read as the metadata" in err
    r = read_result(str(out))
    assert r["time"].size == 5000                                      # not 5002
    np.testing.assert_allclose(r["time"][0], -50e-6, rtol=1e-12)      # t0, not 0
    np.testing.assert_allclose(np.diff(r["time"]), 1e-7, rtol=1e-9)
    g = r["geometry"]
    np.testing.assert_allclose([g["incident_gauge_to_face"], g["transmitted_gauge_to_face"], g["specimen_length"],
                                g["c0"]], [0.381, 0.381, 3.204e-3, 4974.964141], rtol=1e-9)
    cal = json.loads(r["attrs"]["lab"])["calibration"]
    assert cal["transmitted"]["gain"] == 200.0                         # the test's gain, not the calibration's 500
    assert "the calibration's gain 500" in err
    np.testing.assert_allclose(r["bars/incident_gauge_strain"], ei, atol=2e-7)     # flipped, tension positive
    s = summary(str(out), dispersion="shift")
    np.testing.assert_allclose(s["sigma_back_face_max"], _raw_closed_form(), rtol=0.005)


def test_hoppybar_raw_as_meta_beside_another_table(tmp_path):
    raw, t, ei, et = M.raw_record(str(tmp_path / "cu.raw"))
    b = M.RAW_BAR
    csv = M.write_csv(str(tmp_path / "cu.csv"), t, -M.volts(ei, 0), -M.volts(et, 1))
    out = tmp_path / "m.h5"
    rc, _, err = shpb("import-lab", csv, "--meta", raw, "--bridge", "half", "--bar-density", "4416", "--out", out)
    assert rc == 0, err
    g = read_result(str(out))["geometry"]
    np.testing.assert_allclose([g["bar_E"], g["bar_diameter"], g["specimen_diameter"]], [b["E"], b["d"], b["d_s"]],
                               rtol=1e-9)


def test_hoppybar_density_label_is_named(tmp_path):
    raw, *_ = M.raw_record(str(tmp_path / "cu.raw"))
    err = refused("import-lab", raw, "--bridge", "half", "--out", tmp_path / "x.h5")
    assert "bar_density = 4.416 kg/m^3" in err and "--bar-density 4416" in err


def test_sample_interval_against_the_raw_header(tmp_path):
    raw, *_ = M.raw_record(str(tmp_path / "cu.raw"))
    err = refused("import-lab", raw, "--bridge", "half", "--bar-density", "4416", "--sample-interval", "2e-7",
                  "--out", tmp_path / "x.h5")
    assert "--sample-interval 2e-07 s disagrees" in err and "dt = 1e-07 s" in err


# ------------------------------------------------------------------------------------------------
# 8. messages
# ------------------------------------------------------------------------------------------------
def test_time_column_message_names_none(tmp_path):
    p = tmp_path / "four.csv"
    t, i, tr = M.record(L_I, L_T, dt=DT)
    p.write_text("".join(f"{a:.9e},{b:.9e},{c:.9e},{c:.9e}\n" for a, b, c in zip(t, i, tr)))
    err = refused("import-lab", p, *M.bar_args(L_I, L_T), "--out", tmp_path / "x.h5")
    assert "cannot tell which column is the time" in err and "--time-col none" in err


def test_missing_message_accepts_bar_area(tmp_path):
    p = M.write_csv(str(tmp_path / "a.csv"), *M.record(L_I, L_T, dt=DT))
    base = [a for a in M.bar_args(L_I, L_T) if a not in ("--bar-diameter", repr(M.D_BAR))]
    rc, _, err = shpb("import-lab", p, *base, "--bar-area", "3.1e-4", "--out", tmp_path / "x.h5")   # complete
    assert rc == 0, err
    err = refused("import-lab", p, *[a for a in base if a not in ("--specimen-length", repr(M.L_S))],
                  "--bar-area", "3.1e-4", "--out", tmp_path / "x.h5")
    assert "missing bar/specimen data: specimen_length" in err and "bar_diameter" not in err
    err = refused("import-lab", p, *[a for a in base if a not in ("--specimen-length", repr(M.L_S))],
                  "--out", tmp_path / "x.h5")
    assert "bar_diameter (--bar-diameter) or bar_area (--bar-area)" in err


def test_docs_state_the_bridge_of_hoppybar_and_the_conventions():
    doc = open(os.path.join(ROOT, "docs", "lab-format.md"), encoding="utf-8").read()
    assert "(2/GF)" in doc and "half bridge" in doc
    assert "Gauge distances from the pulse timing" in doc and "far-end reflection" in doc and "multiplied by -1" in doc
    assert ".raw" in doc and "t0" in doc


# ------------------------------------------------------------------------------------------------
# 5. strain-rate span: a default a brittle specimen reaches; the options on summary
# ------------------------------------------------------------------------------------------------
def test_default_rate_span_works_for_a_brittle_specimen(tmp_path):
    """A stiff, brittle-like response: reflected 1e-5 (rate 2 c0 eps_r / l_s = 20 /s) reaches only
    ~0.2 % strain: 1-3 % is never reached (null, said), the default span (25-75 % of the strain at
    the peak) gives the plateau rate."""
    amp = {"incident": -5e-4, "reflected": 1e-5, "transmitted": -4.9e-4}
    out, _ = imported(tmp_path, M.record(L_I, L_T, dt=DT, amp=amp), *M.bar_args(L_I, L_T))
    rc, so, err = shpb("summary", out, "--compact", "--rate-span", "0.01", "0.03")
    assert rc == 0, err
    s13 = json.loads(so)
    assert s13["strain_rate_true_reflected_mean"] is None
    assert any("is not reached" in n for n in s13["lab_notes"])
    s = summary(out)
    assert "the default" in s["rate_span_kind"] and 0 < s["rate_span"][0] < s["rate_span"][1] < 0.003
    r = 2 * M.C0 * 1e-5 / M.L_S
    np.testing.assert_allclose(s["strain_rate_true_reflected_mean"], r, rtol=0.02)
    assert any("strain_rate_mean is the strain at the peak over the time from the window's opening" in n
               for n in s["lab_notes"])


def test_analysis_options_on_a_simulation_are_refused(tmp_path):
    """--rate-span & co. are lab options: on a file that is not a lab record they are refused, not
    ignored (the refusal comes before anything else is read of the file)."""
    from postprocess import cli

    class Args:
        rate_span, rate_span_time, peak_smoothing = [0.01, 0.03], None, None

    class Fake(dict):
        pass
    import postprocess.schema as schema
    orig = schema.read_result
    schema.read_result = lambda path: Fake(attrs={"source": "simulation"}, geometry={})
    try:
        with pytest.raises(Exception, match=r"--rate-span: for lab records \(source 'lab'\)"):
            cli.load_analysis("sim.h5", Args())
    finally:
        schema.read_result = orig


# ------------------------------------------------------------------------------------------------
# 4. the lab report
# ------------------------------------------------------------------------------------------------
def test_lab_report_is_a_lab_report(tmp_path):
    """A record without gauge distances (found from the timing) and with given ones that disagree:
    the headline carries the three peaks, the strain at the peak, the span rate with its span and
    the equilibrium, the numbers of the summary; no DEM section or wording."""
    out, _ = imported(tmp_path, M.record(L_I, L_T, dt=DT), *M.bar_args())
    rc, _, err = shpb("report", out, "--out", tmp_path / "rep")
    assert rc == 0, err
    page = (tmp_path / "rep" / "report.html").read_text(encoding="utf-8")
    s = json.loads((tmp_path / "rep" / "summary.json").read_text())
    for name, label in (("back_face", "1-wave"), ("front_face", "2-wave"), ("mean_faces", "3-wave")):
        assert f"peak stress, {label}" in page
        assert f"{s[f'sigma_{name}_max'] * 1e-6:.4g} MPa" in page
    assert f"{s['strain_at_sigma_max']:.4g}" in page and "strain at the 3-wave peak" in page
    assert f"mean over {s['rate_span'][0]:.3g}–{s['rate_span'][1]:.3g}" in page
    assert f"{s['strain_rate_true_reflected_mean']:.4g} 1/s" in page
    assert "equilibrium" in page and "energy absorbed by the specimen" in page
    assert "FROM THE PULSE TIMING (not given)" in page
    for word in ("crushing", "efficiency", "ensemble", "seeds", "Fracture", "fracture", "Displacement", "bond",
                 "not drawn", "animation"):
        assert word not in page, word
    for png in ("pulses.png", "stress_strain.png", "strain_rate_strain.png", "face_forces.png"):
        assert (tmp_path / "rep" / png).stat().st_size > 10000 and f'src="{png}"' in page


def test_lab_report_shows_warnings_first(tmp_path):
    out, _ = imported(tmp_path, M.record(2.404, 2.851, dt=1e-6), *M.bar_args(2.45, 2.45))
    rc, _, err = shpb("report", out, "--out", tmp_path / "rep")
    assert rc == 0, err
    page = (tmp_path / "rep" / "report.html").read_text(encoding="utf-8")
    assert "WARNING(s) below" in page and '<li class="warn">WARNING: incident_gauge_to_face = 2.45 m given' in page


def test_pulse_legend_names_the_transmitted_bar(tmp_path):
    from postprocess import figures as F
    out, _ = imported(tmp_path, M.record(L_I, L_T, dt=DT), *M.bar_args(L_I, L_T))
    labels = F.plot_pulses(analyze(read_result(out))).axes[0].get_legend_handles_labels()[1]
    assert "transmitted-bar gauge (record)" in labels and not any("transmitter" in x for x in labels)


def test_real_record_without_distances(tmp_path):
    """PMMA-13 with its gauge distances left out: the timing gives L_i within its resolution of the
    102.02 mm the file states, and what does not depend on L_t — the back-face peak and the
    reflected wave's rate over HopPyBar's 1-3 % — within 1 % of HopPyBar's numbers (no correction:
    166.17 MPa, 6061 /s)."""
    from postprocess.lab import ImportOptions, Source, import_record, read_meta
    ch = [os.path.join(DATA, f"180303_171828_Ch{i}.csv") for i in range(1, 5)]
    meta = read_meta(os.path.join(DATA, "PMMA_13_Input.dat"))
    for k in ("incident_gauge_to_face", "transmitted_gauge_to_face"):
        assert meta.values.pop(k)
    rec = import_record(Source(incident_files=tuple(ch[:2]), transmitted_files=tuple(ch[2:])),
                        {"incident:bridge": "half", "transmitted:bridge": "half"},
                        ImportOptions(rate_span=(0.01, 0.03)), meta=meta)
    g = rec.geometry
    res = json.loads(rec.attrs["lab"])["timing"]["resolution_incident_gauge_to_face"]
    assert abs(g["incident_gauge_to_face"] - 0.10202) <= res < 0.005
    assert g["incident_gauge_to_face_source"] == "pulse timing"
    s = summary(rec.write(str(tmp_path / "p.h5")), dispersion="shift")
    np.testing.assert_allclose(s["sigma_back_face_max"], 166.17e6, rtol=0.01)
    np.testing.assert_allclose(s["strain_rate_true_reflected_mean"], 6061.0, rtol=0.01)


def test_brief_tensile_ringing_is_no_second_arrival(tmp_path):
    """A tensile swing after the pulse shorter than half its rise time (dispersive ringing) keeps
    the bars' window."""
    t, i, tr = M.record(L_I, L_T, dt=DT)
    k = int(np.searchsorted(t, (L_I + L_T) / M.C0 + 2e-6 + 105e-6))
    tr = tr.copy()
    tr[k:k + 4] = 0.4e-4                                     # 2 us of +20 %: rise is 10 us
    out, err = imported(tmp_path, (t, i, tr), *M.bar_args(L_I, L_T))
    assert "second arrival" not in err
    assert "second arrival" not in summary(out)["window_limit"]
