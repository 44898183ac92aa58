"""Command line, summary, report, exports, sign conventions and bad files of the postprocessor."""
import json
import math
import os
import subprocess
import sys
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from postprocess import cli, figures as F
from postprocess.analysis import analyze
from postprocess.schema import read_result
from postprocess.summary import summarize

import synthetic as syn

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHPB = os.path.join(ROOT, "shpb")
REQUIRED = ("engine", "c0", "eps_i", "t_i", "E_i", "E_r", "E_t", "E_kr", "eta", "P1_max", "P2_max", "bonds",
            "broken_tensile", "broken_shear", "params", "sigma_max", "strain_at_sigma_max", "strain_rate_mean",
            "equilibrium_error", "E_kr_internal", "units")
SIM_ONLY = ("bonds", "broken_tensile", "broken_shear", "E_kr_internal", "sigma_max_direct")


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    p = str(tmp_path_factory.mktemp("chain") / "chain.h5")
    syn.chain_file(p)
    return p


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    p = str(tmp_path_factory.mktemp("lab") / "lab.h5")
    syn.analytic_file(p, "spring")
    return p


def shpb(*args):
    return subprocess.run([SHPB, *args], capture_output=True, text=True, timeout=300)


def test_summary_command_prints_one_json_object(chain):
    r = shpb("summary", chain)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    for k in REQUIRED:
        assert k in s, k
    assert set(s["units"]) == set(s) - {"units"}
    assert s["units"]["E_kr"] == "J" and s["units"]["sigma_max"] == "Pa" and s["units"]["strain_rate_mean"] == "1/s"
    assert s["engine"] == "numpy-chain" and s["dispersion"] == "chain"
    assert s["bonds"] == 84 and s["broken_tensile"] + s["broken_shear"] > 0
    # the striker's energy reaches the incident bar (1.5 %), the specimen absorbs little (elastic)
    assert s["E_i"] == pytest.approx(s["E_striker"], rel=0.015)
    assert 0 <= s["eta"] < 0.01


def test_summary_of_a_lab_record_has_nulls_for_simulation_keys(lab):
    s = summarize(read_result(lab))
    for k in SIM_ONLY:
        assert s[k] is None, k
    assert s["E_i"] > 0 and s["sigma_max"] > 0
    json.dumps(s)                                           # JSON-safe (no NaN, no numpy types)


def test_sign_conventions(chain):
    """Bar strains tension positive (the incident pulse is negative); P1, P2, stress, strain
    compression positive; the faces move along +x."""
    a = analyze(read_result(chain))
    m = a["response"]["mask"]
    assert a["pulses"]["incident"].min() < 0 < -a["pulses"]["incident"].min()
    assert a["pulses"]["transmitted"].min() < 0              # compressive transmitted pulse
    f = a["faces"]["chain"]
    assert f["P1"][m].max() > 0 and f["P2"][m].max() > 0
    assert a["direct"]["P1"].max() > 0                       # the recorded contact force agrees
    r = a["response"]
    assert r["u1"][m].max() > 0 and r["u2"][m].max() > 0
    assert r["sigma_max"] > 0 and r["strain_at_sigma_max"] > 0 and r["strain_rate_mean"] > 0
    # the wave strain follows the strain from the face positions (5 % of its peak)
    d = a["direct"]["eps"][m]
    assert np.max(np.abs(r["eps"][m] - d)) < 0.05 * d.max()


@pytest.mark.parametrize("case", ["not_hdf5", "version", "missing_dataset", "no_file", "folder_as_file"])
def test_bad_files_one_line_exit_2(tmp_path, chain, case):
    p = str(tmp_path / "bad.h5")
    if case == "not_hdf5":
        open(p, "w").write("time,eps\n0,0\n")
        expect = "not an HDF5 file"
    elif case == "version":
        syn.analytic_file(p, "free")
        with h5py.File(p, "a") as f:
            f.attrs["schema_version"] = "0"
        expect = "schema_version"
    elif case == "missing_dataset":
        syn.chain_file(p, with_grains=False, duration=300e-6)
        with h5py.File(p, "a") as f:
            del f["interface/P1"]
        expect = "/interface/P1"
    elif case == "no_file":
        p = str(tmp_path / "nothing.h5")
        expect = "no such file"
    else:
        p = str(tmp_path)
        expect = "folder"
    for cmd in (["summary", p], ["export", p, "--out", str(tmp_path / "x")]):
        r = shpb(*cmd)
        assert r.returncode == 2
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and expect in lines[0] and "Traceback" not in r.stderr, r.stderr


def test_standalone_main(chain, capsys):
    assert cli.main(["summary", chain, "--compact"]) == 0
    out = capsys.readouterr().out
    assert len(out.strip().splitlines()) == 1 and json.loads(out)["engine"] == "numpy-chain"
    assert cli.main(["summary", "/nonexistent.h5"]) == 2
    assert "no such file" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["summary", "--help"])


def test_help_of_each_subcommand():
    for sub in ("summary", "report", "export"):
        r = shpb(sub, "--help")
        assert r.returncode == 0 and "usage" in r.stdout


def test_report_writes_figures_and_page(chain, tmp_path):
    out = tmp_path / "rep"
    r = shpb("report", chain, "--out", str(out), "--no-animation")
    assert r.returncode == 0, r.stderr
    for f in ("report.html", "summary.json", "fig5a_pulses.png", "fig5b_response.png", "fig5c_fracture.png",
              "fig5d_displacements.png", "face_forces.png", "energy.png", "data/timeseries.csv"):
        assert (out / f).is_file(), f
    page = (out / "report.html").read_text()
    assert 'src="fig5a_pulses.png"' in page and "E_kr_internal" in page and "http" not in page


def test_report_of_a_lab_record(lab, tmp_path):
    out = tmp_path / "rep"
    assert shpb("report", lab, "--out", str(out), "--no-animation").returncode == 0
    page = (out / "report.html").read_text()
    assert "not drawn" not in page and "Fracture" not in page  # the lab report (postprocess/lab/report.py):
    assert "peak stress, 3-wave" in page                       # no DEM sections
    assert (out / "stress_strain.png").is_file() and (out / "strain_rate_strain.png").is_file()


def test_report_of_a_folder_that_is_not_a_sweep(tmp_path):
    """A folder is a sweep's output only with its sweep.json: one line, exit 2, nothing written."""
    r = shpb("report", str(tmp_path))
    assert r.returncode == 2 and "sweep.json" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_animation(chain, tmp_path):
    r = read_result(chain)
    p = F.animate_fracture(r, str(tmp_path / "anim.gif"), max_frames=4)
    if p is None:
        assert "neither" in F.animate_fracture.reason
    else:
        assert os.path.getsize(p) > 1000


def test_exports(chain, tmp_path):
    r = shpb("export", chain, "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    res = read_result(chain)
    n = len(res["time"])
    with open(tmp_path / "timeseries.csv") as fh:
        rows = fh.read().splitlines()
    assert len(rows) == n + 1 and rows[0].startswith("time [s],bars/incident_face_x [m]")
    header = open(tmp_path / "analysis.csv").readline()
    assert "eps_dot = 2 c0 eps_r / l_SA [1/s]" in header and "P1_waves_chain [N]" in header
    for f in ("energy.csv", "snapshots.csv", "grains.csv", "failures.csv"):
        assert (tmp_path / f).is_file()
    M = len(res["snapshots/time"])
    pvd = ET.parse(tmp_path / "grains.pvd").getroot()
    sets = pvd.findall("./Collection/DataSet")
    assert len(sets) == M
    piece = ET.parse(tmp_path / sets[-1].get("file")).getroot().find("./PolyData/Piece")
    G, B = res["geometry/grain_radius"].size, len(res["geometry/bond_pairs"])
    assert piece.get("NumberOfPoints") == str(G) and piece.get("NumberOfLines") == str(B)
    pts = piece.find("./Points/DataArray").text.split()
    np.testing.assert_allclose(np.array(pts, float).reshape(-1, 3)[:, :2], res["snapshots/grain_position"][-1],
                               rtol=1e-8)


def test_export_vtk_of_a_lab_record_is_a_clear_error(lab, tmp_path):
    r = shpb("export", lab, "--out", str(tmp_path), "--vtk")
    assert r.returncode == 2 and "no grains" in r.stderr


def test_sweep_figures(chain, tmp_path):
    res = read_result(chain)
    a = analyze(res)
    s1 = summarize(res, a)
    s2 = json.loads(json.dumps(s1))
    s2["params"]["v0"] = 2.0
    F.save(F.fig6_energy([s1, s2], "v0"), str(tmp_path / "f6.png"))
    F.save(F.fig7_forces([a, chain], "v0"), str(tmp_path / "f7.png"))
    assert (tmp_path / "f6.png").stat().st_size > 1000 and (tmp_path / "f7.png").stat().st_size > 1000


def test_postprocess_imports_only_numpy_h5py_matplotlib():
    code = ("import sys; import postprocess.cli, postprocess.report, postprocess.export, postprocess.figures, "
            "postprocess.summary, postprocess.analysis; "
            "bad = [m for m in ('scipy', 'shpbkit') if m in sys.modules]; print(bad); sys.exit(bool(bad))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.engine
def test_bond_utilisation_on_engine_runs(runs):
    """The largest utilisation before the first failure, measured from the snapshots.  Intact runs
    (same motion, only the strength differs): the tensile part N/S_t falls as 1/S_t, the shear part
    tau/sqrt((m-1) S_t (S_t - N)) between 1/S_t (S_t >> |N|) and 1/sqrt(S_t |N|) (compression
    dominant), so ten times the strength divides the utilisation by sqrt(10) to 10 (measured
    8.7).  A run that fractures comes close to 1 before its first failure (measured 0.85 at
    sigma_r = 2 MPa, one snapshot before) and is never above 1 while every bond holds."""
    u = {}
    for s in (2e6, 1e8, 1e9):
        r = read_result(runs(sigma_r=s))
        u[s] = summarize(r)["bond_utilisation_max"]
        if s == 2e6:
            assert len(r["failures/time"]) > 0
        else:
            assert len(r["failures/time"]) == 0
    assert math.sqrt(10) <= u[1e8] / u[1e9] <= 10 and u[1e8] < 1
    assert 0.8 < u[2e6] <= 1.0


def test_export_of_a_lab_record_by_default_writes_the_csv_and_says_why_no_vtk(lab, tmp_path):
    r = shpb("export", lab, "--out", str(tmp_path / "x"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "x" / "timeseries.csv").is_file() and "no VTK files: no grains" in r.stderr
    assert not [n for n in os.listdir(tmp_path / "x") if n.endswith((".vtp", ".pvd", ".part"))]


def test_a_figure_is_written_whole_or_not_at_all(tmp_path):
    """figures.save draws into memory and renames a complete file into place: a drawing that fails
    leaves the figure that was there untouched and no temporary file; a good one is a PNG."""
    from matplotlib.figure import Figure
    from postprocess import figures as F
    path = tmp_path / "fig.png"
    path.write_bytes(b"the old figure")
    fig = Figure()
    fig.add_subplot().plot([0, 1], [1, 0])

    def broken(*a, **k):
        a[0].write(b"\x89PNG half")          # part of a file, then the error
        raise RuntimeError("drawing failed")
    good = fig.savefig
    fig.savefig = broken
    with pytest.raises(RuntimeError, match="drawing failed"):
        F.save(fig, str(path))
    assert path.read_bytes() == b"the old figure" and sorted(os.listdir(tmp_path)) == ["fig.png"]
    fig.savefig = good
    F.save(fig, str(path))
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and sorted(os.listdir(tmp_path)) == ["fig.png"]
