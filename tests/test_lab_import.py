"""./shpb import-lab: the real HopPyBar PMMA-13 record, the example file, bad records, round trip.

Reference numbers are stated inline with their tolerances.  The real record lives outside the
repository, beside the checkout (../shared/data/lab/hoppybar-pmma13, as CI clones it); a missing
record is a failure, not a skip.
"""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from postprocess import lab  # noqa: E402
from postprocess.lab import ImportOptions, LabRecordError, Source  # noqa: E402
from postprocess.schema import PostprocessError, compare_files, read_result, validate  # noqa: E402

DATA = os.path.join(os.environ.get("SHPB_SHARED_DIR") or os.path.join(os.path.dirname(ROOT), "shared"), "data", "lab", "hoppybar-pmma13")  # SHPB_SHARED_DIR: the shared folder elsewhere (a worktree)
CH = [os.path.join(DATA, f"180303_171828_Ch{i}.csv") for i in range(1, 5)]
META = os.path.join(DATA, "PMMA_13_Input.dat")
EXAMPLE = os.path.join(ROOT, "examples", "lab", "example_gauges.csv")
EXAMPLE_META = os.path.join(ROOT, "examples", "lab", "example_meta.txt")
US = 1e-6
VOLT = 2.0 / 2.1 / (100 * 10)            # half bridge, 2 active arms, GF 2.1, gain 100, 10 V: 9.524e-4 /V



def shpb(*args):
    """Run the postprocessor's command line (shpb-post: the subcommands ./shpb dispatches to);
    (exit status, stdout, stderr)."""
    r = subprocess.run([sys.executable, "-m", "postprocess.cli", *args], cwd=ROOT, capture_output=True, text=True, timeout=300)
    return r.returncode, r.stdout, r.stderr


def prov(r):
    """The import's provenance (root attribute 'lab', JSON) of a loaded record."""
    return json.loads(r["attrs"]["lab"])


def real_source():
    return Source(incident_files=tuple(CH[:2]), transmitted_files=tuple(CH[2:]))


# ------------------------------------------------------------------------------------------------
# the real record
# ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def pmma(tmp_path_factory):
    """The PMMA-13 record imported through the command line, and loaded back."""
    missing = [p for p in CH + [META] if not os.path.exists(p)]
    assert not missing, f"the HopPyBar PMMA-13 record is missing beside the checkout: {missing}"
    out = str(tmp_path_factory.mktemp("pmma") / "pmma13.h5")
    args = ["import-lab", "--out", out, "--meta", META, "--bridge", "half"]
    for p in CH[:2]:
        args += ["--incident-file", p]
    for p in CH[2:]:
        args += ["--transmitted-file", p]
    rc, _, err = shpb(*args)
    assert rc == 0, err
    return out, read_result(out)


def test_real_record_time_base(pmma):
    _, r = pmma
    t = r["time"]
    assert t.size == 50000
    np.testing.assert_allclose(np.diff(t), 8e-9, rtol=1e-6)        # the scope's sample interval
    np.testing.assert_allclose(t[0], -80 * US, rtol=1e-9)
    assert r["attrs"]["source"] == "lab" and r["attrs"]["engine"] == "lab"


def test_real_record_geometry_from_meta(pmma):
    g = pmma[1]["geometry"]
    np.testing.assert_allclose(g["c0"], 5051.306803, rtol=1e-9)      # rod wave speed, not 4865.9
    np.testing.assert_allclose(g["bar_E"], 71.7e9, rtol=1e-12)
    np.testing.assert_allclose(g["bar_density"], 2810.0, rtol=1e-12)
    np.testing.assert_allclose(g["bar_diameter"], 2.380880043e-3, rtol=1e-12)
    np.testing.assert_allclose(g["bar_area"], 2.11e-3 ** 2, rtol=1e-6)   # the square 2.11 mm bar
    np.testing.assert_allclose(g["bar_EF"], 71.7e9 * 2.11e-3 ** 2, rtol=1e-6)
    np.testing.assert_allclose(g["bar_poisson"], 0.332713755, rtol=1e-12)
    np.testing.assert_allclose(g["incident_gauge_to_face"], 0.10202, rtol=1e-12)
    np.testing.assert_allclose(g["transmitted_gauge_to_face"], 0.10135, rtol=1e-12)
    np.testing.assert_allclose(g["specimen_length"], 1.47e-3, rtol=1e-12)
    np.testing.assert_allclose(g["specimen_area"], 1.33e-3 * 1.40e-3, rtol=2e-3)   # d_equiv = 1.54 mm
    # consistency the README points out: 2 L_i / c0 = the calibrated reflection time 40.394 us
    np.testing.assert_allclose(2 * g["incident_gauge_to_face"] / g["c0"], 40.394 * US, rtol=1e-4)


def test_real_record_pulses(pmma):
    """README: incident starts near -0.3 us, ~10 us long, ~1.16 V * 9.524e-4/V; reflected near
    39.6 us, transmitted near 42.3 us."""
    _, r = pmma
    g, t = r["geometry"], r["time"]
    inc, tra = r["bars/incident_gauge_strain"], r["bars/transmitted_gauge_strain"]
    assert g["incident_start_source"] == "detected"
    front = prov(r)["detected_fronts"]                                 # 20 % of each pulse's own peak
    assert abs(front["incident"] - (-0.3 * US)) < 0.3 * US
    assert abs(g["incident_duration"] - 10 * US) < 1.0 * US
    assert abs(front["reflected"] - 39.6 * US) < 0.4 * US
    assert abs(front["transmitted"] - 42.3 * US) < 0.3 * US
    # the stored starts are the analysis windows': one rise time before the incident's foot
    # (HopPyBar's own incident window opens at -1.68 us), the others dead-reckoned from it
    assert -2.5 * US < g["incident_start"] < front["incident"] - 0.5 * US
    c0 = g["c0"]
    np.testing.assert_allclose(g["reflected_start"] - g["incident_start"], 2 * 0.10202 / c0, atol=8e-9)
    np.testing.assert_allclose(g["transmitted_start"] - g["incident_start"], (0.10202 + 0.10135) / c0, atol=8e-9)
    pulse = (t >= front["incident"]) & (t < front["incident"] + g["incident_duration"])
    eps_i = inc[pulse].mean()                                         # mean over the ~10 us pulse
    assert eps_i < 0                                                   # compression: negative
    np.testing.assert_allclose(-eps_i, 1.16 * VOLT, rtol=0.05)        # 1.1e-3 strain, within 5 %
    # reflected is tensile (soft specimen), transmitted compressive
    refl = (t > front["reflected"]) & (t < front["reflected"] + 5 * US)
    trans = (t > front["transmitted"]) & (t < front["transmitted"] + 5 * US)
    assert inc[refl].mean() > 3e-4 and tra[trans].mean() < -3e-4
    # baseline removed: the pre-trigger part averages to zero
    w0, w1 = prov(r)["baseline"]["window"]
    assert w0 == t[0] and -10 * US < w1 < -1 * US                     # up to just before the pulse
    pre = (t >= w0) & (t <= w1)
    assert abs(inc[pre].mean()) < 1e-12 and abs(tra[pre].mean()) < 1e-12


def test_real_record_params(pmma):
    p = prov(pmma[1])
    for b in ("incident", "transmitted"):
        c = p["calibration"][b]
        assert c["bridge"] == "half" and c["active_arms"] == 2 and c["signal_units"] == "V"
        np.testing.assert_allclose(c["strain_per_unit"], VOLT, rtol=1e-12)
    assert p["record"]["gauges"] == {"incident": 2, "transmitted": 2}
    assert p["record"]["channels"][0]["metadata"]["Sample Interval"].startswith("8.00000000e-009")
    assert p["sources"]["c0"].endswith("Rod Sound Speed (m/s)")
    # the raw baselines were about -0.006 .. -0.02 V
    assert -0.02 < p["baseline"]["removed"]["incident"] < -0.006


def test_real_record_round_trip(pmma, tmp_path):
    """The file validates; the API gives the same arrays; two imports differ in volatile attrs only."""
    out, r = pmma
    validate(out)
    meta = lab.read_meta(META)
    vals = {"incident:bridge": "half", "transmitted:bridge": "half"}
    rec = lab.import_record(real_source(), vals, meta=meta)
    np.testing.assert_array_equal(rec.datasets["time"], r["time"])
    np.testing.assert_array_equal(rec.datasets["bars/incident_gauge_strain"], r["bars/incident_gauge_strain"])
    second = str(tmp_path / "again.h5")
    rec.write(second)
    diffs = compare_files(out, second, ignore_attrs=("created", "command"))
    assert diffs == []


def test_real_record_manual_start(tmp_path):
    missing = [p for p in CH + [META] if not os.path.exists(p)]
    assert not missing, f"the HopPyBar PMMA-13 record is missing beside the checkout: {missing}"
    rec = lab.import_record(real_source(), {"incident:bridge": "half", "transmitted:bridge": "half"},
                            ImportOptions(incident_start=-1.0 * US, transmitted_start=41.0 * US),
                            meta=lab.read_meta(META))
    g = rec.geometry
    assert g["incident_start"] == -1.0 * US and g["incident_start_source"] == "manual"
    assert g["transmitted_start"] == 41.0 * US and g["transmitted_start_source"] == "manual"
    assert g["reflected_start_source"] == "detected"


def test_real_record_c0_trap():
    """The reflection-time sound speed (4865.9 m/s) contradicts E and rho: refused, one line."""
    if not os.path.exists(META):
        pytest.skip("the HopPyBar PMMA-13 record is not available")
    with pytest.raises(LabRecordError, match=r"c0 = 4865.9 m/s but sqrt\(E/rho\) = 5051.3"):
        lab.import_record(real_source(), {"c0": 4865.900383, "incident:bridge": "half",
                                          "transmitted:bridge": "half"}, meta=lab.read_meta(META))


def test_meta_file_is_read_as_windows_1252():
    if not os.path.exists(META):
        pytest.skip("the HopPyBar PMMA-13 record is not available")
    m = lab.read_meta(META)
    assert "Test Temperature (\u00baC)" in m.raw
    assert m.values["incident:gauge_factor"][0][0] == 2.1
    assert m.values["transmitted:excitation"][0][0] == 10.0
    assert [v[0] for v in m.values["incident:gain"]] == [100.0]          # the test's gain ...
    assert [v[0] for v in m.values["incident:calibrated_gain"]] == [100.0]   # ... and the calibration's
    assert all(v[0] == 5051.306803 for v in m.values["incident:c0"])    # never the 4865.9 speed


# ------------------------------------------------------------------------------------------------
# the example file (synthetic, known answer: examples/lab/make_example_gauges.py)
# ------------------------------------------------------------------------------------------------
C0_STEEL = np.sqrt(200e9 / 7850.0)
EX_ARGS = ["--time-units", "us", "--incident-col", "2,3", "--transmitted-col", "4"]
EX_CLI = ["--bar-E", "200e9", "--bar-density", "7850", "--bar-diameter", "0.02", "--bar-poisson", "0.29",
          "--incident-gauge-to-face", "0.5", "--transmitted-gauge-to-face", "0.5", "--specimen-length", "0.01",
          "--specimen-diameter", "0.01", "--gauge-factor", "2.0", "--excitation", "5", "--gain", "100",
          "--bridge", "quarter"]


def test_example_file_is_small_and_documented():
    assert os.path.getsize(EXAMPLE) < 100_000
    doc = open(os.path.join(ROOT, "docs", "lab-format.md"), encoding="utf-8").read()
    assert "example_gauges.csv" in doc and "--meta" in doc


def test_example_imports_with_meta(tmp_path):
    out = str(tmp_path / "ex.h5")
    rc, _, err = shpb("import-lab", EXAMPLE, *EX_ARGS, "--meta", EXAMPLE_META, "--out", out)
    assert rc == 0, err
    r = read_result(out)
    g, t = r["geometry"], r["time"]
    inc, tra = r["bars/incident_gauge_strain"], r["bars/transmitted_gauge_strain"]
    np.testing.assert_allclose(np.diff(t), 0.5 * US, rtol=1e-9)     # --time-units us
    np.testing.assert_allclose(g["c0"], C0_STEEL, rtol=1e-12)
    np.testing.assert_allclose(g["bar_EF"], 200e9 * np.pi * 0.01 ** 2, rtol=1e-12)
    # the trapezoids' feet are at 50 us, +2 L/c0 and +2 L/c0 + 2 us; rise 10 us: 20 % is 2 us later
    L = 0.5
    front = prov(r)["detected_fronts"]
    assert abs(front["incident"] - 52 * US) < 0.3 * US
    assert abs(front["reflected"] - (52 * US + 2 * L / C0_STEEL)) < 0.3 * US
    assert abs(front["transmitted"] - (54 * US + 2 * L / C0_STEEL)) < 0.5 * US
    # the analysis windows: the foot (3 % of the peak, ~50.3 us) less one rise time to half the
    # peak (~4.7 us); reflected and transmitted dead-reckoned 2 L/c0 later (L_i = L_t = L)
    assert abs(g["incident_start"] - 45.6 * US) < 0.6 * US
    np.testing.assert_allclose(g["reflected_start"] - g["incident_start"], 2 * L / C0_STEEL, atol=0.5 * US)
    np.testing.assert_allclose(g["transmitted_start"] - g["incident_start"], 2 * L / C0_STEEL, atol=0.5 * US)
    assert abs(g["incident_duration"] - 90 * US) < 1 * US              # half-height width
    # quarter bridges (4e-3 strain per volt); bending (+-1e-4) cancels; offsets removed
    plateau = (t > 70 * US) & (t < 130 * US)
    np.testing.assert_allclose(inc[plateau].mean(), -5e-4, rtol=0.01)
    tp = (t > 270 * US) & (t < 330 * US)
    np.testing.assert_allclose(tra[tp].mean(), -2e-4, rtol=0.02)
    w0, w1 = prov(r)["baseline"]["window"]                           # the pre-trigger part
    assert 0 <= w0 and 40 * US < w1 < 50 * US
    assert abs(inc[(t >= w0) & (t <= w1)].mean()) < 1e-12


def test_example_command_line_equals_meta(tmp_path):
    """The same data given as options give the same datasets; options override --meta."""
    a, b, c = (str(tmp_path / n) for n in ("a.h5", "b.h5", "c.h5"))
    assert shpb("import-lab", EXAMPLE, *EX_ARGS, "--meta", EXAMPLE_META, "--out", a)[0] == 0
    assert shpb("import-lab", EXAMPLE, *EX_ARGS, *EX_CLI, "--out", b)[0] == 0
    assert shpb("import-lab", EXAMPLE, *EX_ARGS, "--meta", EXAMPLE_META, "--specimen-length", "0.02",
                "--gain", "100", "200", "--out", c)[0] == 0
    ra, rb, rc_ = read_result(a), read_result(b), read_result(c)
    for k in ("time", "bars/incident_gauge_strain", "bars/transmitted_gauge_strain"):
        np.testing.assert_allclose(ra[k], rb[k], rtol=1e-12, atol=0)
    assert rc_["geometry"]["specimen_length"] == 0.02
    np.testing.assert_allclose(rc_["bars/transmitted_gauge_strain"], ra["bars/transmitted_gauge_strain"] / 2,
                               rtol=1e-12)
    assert prov(rc_)["sources"]["specimen_length"] == "command line"


def test_help_documents_options():
    rc, out, _ = shpb("import-lab", "--help")
    assert rc == 0
    for opt in ("--incident-file", "--meta", "--bridge", "--active-arms", "--incident-start", "--threshold"):
        assert opt in out


# ------------------------------------------------------------------------------------------------
# other table shapes
# ------------------------------------------------------------------------------------------------
def _synthetic(n=400, dt=1e-6):
    t = np.arange(n) * dt
    inc = np.where((t > 50e-6) & (t < 150e-6), -1e-3, 0.0) + np.where(t > 250e-6, 6e-4, 0.0) * (t < 350e-6)
    tra = np.where((t > 252e-6) & (t < 352e-6), -4e-4, 0.0)
    return t, inc, tra


BARS = {"bar_E": 200e9, "bar_density": 7850.0, "bar_diameter": 0.02, "incident_gauge_to_face": 0.5,
        "transmitted_gauge_to_face": 0.5, "specimen_length": 0.01, "specimen_diameter": 0.01}


@pytest.mark.parametrize("fmt", ["whitespace", "semicolon-decimal-comma", "tab-header"])
def test_table_shapes_detected(tmp_path, fmt):
    t, inc, tra = _synthetic()
    p = tmp_path / f"{fmt}.txt"
    if fmt == "whitespace":
        p.write_text("".join(f"  {a:.9e}   {b:.6e}  {c:.6e}\n" for a, b, c in zip(t, inc, tra)))
    elif fmt == "semicolon-decimal-comma":
        p.write_text("".join(f"{a:.9f};{b:.7f};{c:.7f}\r\n".replace(".", ",") for a, b, c in zip(t, inc, tra)))
    else:
        p.write_text("Time\tTransmitted\tIncident\n" + "".join(f"{a:.9e}\t{c:.6e}\t{b:.6e}\n"
                                                              for a, b, c in zip(t, inc, tra)))
    rec = lab.import_record(Source(table=str(p)), BARS, ImportOptions(no_baseline=True))
    np.testing.assert_allclose(rec.datasets["bars/incident_gauge_strain"], inc, atol=1e-9)
    np.testing.assert_allclose(rec.datasets["bars/transmitted_gauge_strain"], tra, atol=1e-9)
    # the step reaches the incident gauge between 50 and 51 us; its 20 % level lies 0.2 dt after the last zero
    assert 50e-6 <= rec.geometry["incident_start"] <= 51.2e-6


# ------------------------------------------------------------------------------------------------
# bad records: one line naming the problem, exit status 2, nothing written
# ------------------------------------------------------------------------------------------------
def _bad(tmp_path, *args):
    out = tmp_path / "never.h5"
    rc, stdout, err = shpb("import-lab", *args, "--out", str(out))
    assert rc == 2, err
    assert not out.exists() and not any(tmp_path.glob(".never.h5*"))
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_bad_missing_column(tmp_path):
    msg = _bad(tmp_path, EXAMPLE, *EX_ARGS[:2], "--incident-col", "strain", "--transmitted-col", "4",
               "--meta", EXAMPLE_META)
    assert "no column named 'strain'" in msg and "'incident A [V]'" in msg


def test_bad_column_number(tmp_path):
    msg = _bad(tmp_path, EXAMPLE, *EX_ARGS[:4], "--transmitted-col", "9", "--meta", EXAMPLE_META)
    assert "transmitted column 9 does not exist" in msg and "1..4" in msg


def test_bad_non_numeric(tmp_path):
    lines = open(EXAMPLE).read().splitlines()
    lines[100] = lines[100].split(",")[0] + ",abc," + ",".join(lines[100].split(",")[2:])
    p = tmp_path / "bad.csv"
    p.write_text("\n".join(lines) + "\n")
    msg = _bad(tmp_path, str(p), *EX_ARGS, "--meta", EXAMPLE_META)
    assert "line 101" in msg and "'abc'" in msg and "expected a number" in msg


def test_bad_bridge(tmp_path):
    msg = _bad(tmp_path, EXAMPLE, *EX_ARGS, "--meta", EXAMPLE_META, "--bridge", "quater")
    assert "unknown bridge type 'quater'" in msg and "quarter, half or full" in msg


def test_bad_active_arms(tmp_path):
    msg = _bad(tmp_path, EXAMPLE, *EX_ARGS, "--meta", EXAMPLE_META, "--active-arms", "2")
    assert "active arms = 2.0" in msg and "quarter bridge" in msg and "(0, 1]" in msg


def test_bad_missing_bar_data(tmp_path):
    msg = _bad(tmp_path, EXAMPLE, *EX_ARGS, "--gauge-factor", "2", "--excitation", "5", "--bridge", "quarter")
    assert msg.count("missing bar/specimen data") == 1
    for f in ("bar_E", "bar_diameter", "incident_gauge_to_face", "specimen_length", "specimen_diameter"):
        assert f in msg


def test_bad_voltage_without_gauge_factor():
    with pytest.raises(LabRecordError, match="need the gauge factor"):
        lab.Calibration(bar="incident", signal_units="V", bridge="half", excitation=10.0)


def test_bad_files(tmp_path):
    assert "no such file" in _bad(tmp_path, str(tmp_path / "nothere.csv"), *EX_ARGS, "--meta", EXAMPLE_META)
    empty = tmp_path / "empty.csv"
    empty.write_text("# nothing\n\n")
    assert "no data rows" in _bad(tmp_path, str(empty), "--meta", EXAMPLE_META)
    msg = _bad(tmp_path, "--incident-file", EXAMPLE, "--meta", EXAMPLE_META)
    assert "no transmitted gauge file" in msg
    msg = _bad(tmp_path, EXAMPLE, *EX_ARGS, "--meta", EXAMPLE_META, "--signal-units", "volts")
    assert "signal units 'volts'" in msg and "strain, microstrain, V" in msg


def test_bad_meta_unit(tmp_path):
    m = tmp_path / "meta.txt"
    m.write_text(open(EXAMPLE_META).read().replace("bar_diameter\t20\tmm", "bar_diameter\t20\tGPa"))
    msg = _bad(tmp_path, EXAMPLE, *EX_ARGS, "--meta", str(m))
    assert "'bar_diameter'" in msg and "'GPa' is not a unit of length" in msg


def test_errors_are_postprocess_errors():
    assert issubclass(LabRecordError, PostprocessError) and issubclass(LabRecordError, ValueError)
    assert LabRecordError.user_error is True


def test_postprocess_imports_no_scipy_no_shpbkit():
    code = ("import sys, pkgutil, importlib; sys.path.insert(0, %r); import postprocess.lab, postprocess.pochhammer; "
            "[importlib.import_module('postprocess.lab.' + m.name) for m in pkgutil.iter_modules(postprocess.lab.__path__)]; "
            "v = postprocess.lab.kit_version(); "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('scipy', 'shpbkit')]; "
            "assert not bad, bad; assert v != 'unknown' and len(v) >= 40, v" % ROOT)
    subprocess.run([sys.executable, "-c", code], check=True)


def test_per_channel_files_other_time_base(tmp_path):
    """Channel files with headers, in mV; the transmitted channel sampled half a
    sample later and over a shorter range: interpolated onto the incident's time base, cut to the
    common range."""
    t, inc, tra = _synthetic()
    fi, ft = tmp_path / "inc.csv", tmp_path / "tra.csv"
    fi.write_text("Time (s),Voltage (mV)\n" + "".join(f"{a:.9e},{b / 4e-3 * 1e3:.6f}\n" for a, b in zip(t, inc)))
    ts = t[:-20] + 0.5e-6
    ft.write_text("Time (s),Voltage (mV)\n" + "".join(f"{a:.9e},{np.interp(a, t, tra) / 4e-3 * 1e3:.6f}\n"
                                                     for a in ts))
    vals = dict(BARS, **{f"{b}:{k}": v for b in ("incident", "transmitted")
                        for k, v in (("signal_units", "mV"), ("gauge_factor", 2.0), ("excitation", 5.0),
                                     ("gain", 100.0), ("bridge", "quarter"))})
    rec = lab.import_record(Source(incident_files=(str(fi),), transmitted_files=(str(ft),)), vals,
                            ImportOptions(no_baseline=True))
    tt = rec.datasets["time"]
    assert tt[0] == t[1] and tt[-1] == t[-21] and tt.size == t.size - 21     # the common range
    np.testing.assert_allclose(rec.datasets["bars/incident_gauge_strain"], inc[1:-20], atol=1e-9)
    np.testing.assert_allclose(rec.datasets["bars/transmitted_gauge_strain"],
                               np.interp(tt, ts, np.interp(ts, t, tra)), atol=1e-9)
    assert rec.attrs["source"] == "lab"
    p = json.loads(rec.attrs["lab"])
    assert p["record"]["channels"][1]["interpolated"] is True


def test_meta_conflicts_need_the_command_line(tmp_path):
    m = tmp_path / "meta.dat"
    m.write_text("Incident Bar Young's Modulus (GPa)\t71.7\tGPa\r\nTransmitted Bar Young's Modulus (GPa)\t69\tGPa\r\n"
                 "Incident/Reflected Bar Gain\t100\r\nIncident Bar Calibrated Gain\t50\r\n", encoding="cp1252")
    meta = lab.read_meta(str(m))
    with pytest.raises(LabRecordError, match=r"incident and transmitted bars differ in bar_E .* give --bar-E"):
        lab._merge(meta, {"incident:gain": 100.0})
    v, _ = lab._merge(meta, {"bar_E": 70e9})     # the test's gain converts; the calibration's is kept beside it
    assert v["incident:gain"] == 100.0 and v["incident:calibrated_gain"] == 50.0
    values, sources = lab._merge(meta, {"bar_E": 70e9, "incident:gain": 100.0})
    assert values["bar_E"] == 70e9 and sources["bar_E"] == "command line"
