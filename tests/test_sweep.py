"""./shpb sweep: Table I as a yade-batch table, validation before anything runs, the same datasets as
yade-batch, resume after a kill (recognised by parameters), a failing run, the summary and report.

Engine runs are short: a half-length bar set-up (0.5 m bars of 50 elements, the same c0 and
impedance, a 0.1 m striker, 260 µs) that still leaves the postprocessor its three wave windows.
"""
import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from sockets import in_private_netns

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from postprocess.findings import findings_markdown  # noqa: E402
from postprocess.schema import VOLATILE_ATTRS, compare_files  # noqa: E402
from shpbkit import sweep as SW  # noqa: E402
from shpbkit.params import DEFAULTS, parse_params  # noqa: E402
from shpbkit.table import read_table  # noqa: E402

SHPB = os.path.join(ROOT, "shpb")
SCRIPT = os.path.join(ROOT, "yade_scripts", "shpb.py")
TABLE1 = os.path.join(ROOT, "yade_scripts", "table1.table")
PY = "/usr/bin/python3"
# provenance that differs between two runs of the same row (not data)
IGNORE = tuple(VOLATILE_ATTRS) + ("sim_wall_time_s", "kit_version")

SHORT_COLS = "bar_length bar_elements bar_mass striker_length duration"
SHORT_VALS = "0.5 50 1.2325 0.1 2.6e-4"


def short_table(path, rows):
    """rows: (description, v0, sigma_r); the short set-up in every row."""
    with open(path, "w") as f:
        f.write(f"# short test runs\ndescription v0 sigma_r {SHORT_COLS}\n")
        for d, v, s in rows:
            f.write(f"{d} {v} {s} {SHORT_VALS}\n")
    return str(path)


SMALL = [("base", 5, "10e6"), ("v0=7", 7, "10e6"), ("sigma_r=2MPa", 5, "2e6")]


def shpb(*args, env=None, **kw):
    return subprocess.run([SHPB, *args], capture_output=True, text=True, env=env, **kw)


# ------------------------------------------------------------------------------------------------
# no engine
# ------------------------------------------------------------------------------------------------
def test_table1_is_table_one():
    jobs = read_table(TABLE1)
    assert len(jobs) == 21
    keys = {SW.run_key(j.params, "yade") for j in jobs}
    assert len(keys) == 21                                         # 21 distinct runs
    descs = [j.description for j in jobs]
    assert len(set(descs)) == 21 and "base" in descs and "v0=7" in descs and "sigma_r=2MPa" in descs
    vals = {k: sorted({getattr(j.params, k) for j in jobs}) for k in ("v0", "sigma_r", "mu", "n", "lam")}
    assert vals["v0"] == [1, 2, 4, 5, 7, 10]
    assert vals["sigma_r"] == [x * 1e6 for x in (2, 5, 8, 10, 12, 15, 16, 20, 25, 30)]   # SI: Pa
    assert vals["mu"] == [0, 0.3, 1] and vals["n"] == [3, 8, 24] and vals["lam"] == [0.05, 0.1, 0.2]
    base = [j for j in jobs if j.description == "base"][0]
    assert base.params == DEFAULTS.replace(v0=5.0, sigma_r=10e6, mu=0.3, n=8.0, lam=0.1)
    # one parameter changed at a time around the base case
    for j in jobs:
        changed = [k for k in vals if getattr(j.params, k) != getattr(base.params, k)]
        assert len(changed) <= 1, (j.description, changed)


def test_run_key_is_the_parameters_not_the_name():
    p = DEFAULTS
    assert SW.run_key(p, "yade") == SW.run_key(parse_params({"v0": "5"}), "yade")
    assert SW.run_key(p, "yade") != SW.run_key(p.replace(v0=5.000001), "yade")
    assert SW.run_key(p, "yade") != SW.run_key(p, "liggghts")
    assert SW.run_key(p, "yade") != SW.run_key(p.replace(output_interval=1e-6), "yade")   # any parameter


@pytest.mark.parametrize("text,needle", [
    ("description v0 sigma_r bogus\nok 5 10e6 1\nbad 5 10e6 1\n", ["bad.table:2", "bogus", "unknown column"]),
    ("description v0 sigma_r\nok 5 10e6\nbad -5 10e6\n", ["bad.table:3", "'v0'", "-5"]),
    ("description v0 specimen\nok 5 'lattice'\nbad 5 lattice\n", ["bad.table:3", "'specimen'", "lattice", "quote"]),
    ("description v0 n\nok 5 8\nbad 5 2\n", ["bad.table:3", "'n'", "2"]),
    ("description v0 ks_kn\nok 5 0.5\nbad 5 0.3\n", ["bad.table:3", "calibration"]),
    ("description v0 sigma_r\nok 5 10e6\nbad 5\n", ["bad.table:3", "3 values"]),
])
def test_bad_table_is_rejected_before_anything_runs(tmp_path, text, needle):
    t = tmp_path / "bad.table"
    t.write_text(text)
    out = tmp_path / "out"
    r = shpb("sweep", str(t), "--out", str(out))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    for n in needle:
        assert n in lines[0], (n, lines[0])
    assert not out.exists()                                     # nothing written, nothing run


def test_bad_arguments(tmp_path):
    r = shpb("sweep", str(tmp_path / "missing.table"), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "no such file" in r.stderr
    r = shpb("sweep", TABLE1, "--out", str(tmp_path / "o"), "--jobs", "0")
    assert r.returncode == 2 and "--jobs" in r.stderr
    r = shpb("sweep", "--help")
    assert r.returncode == 0 and "resum" in r.stdout.lower() and "--jobs" in r.stdout


def test_report_of_a_folder_that_is_not_a_sweep(tmp_path):
    r = shpb("report", str(tmp_path))
    assert r.returncode == 2 and "sweep.json" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_stale_files_never_look_finished(tmp_path):
    runs = tmp_path / "runs"
    runs.mkdir()
    p = DEFAULTS
    k = SW.run_key(p, "yade")
    (runs / f".{k}.h5.abc123.part").write_bytes(b"\x89HDF\r\n\x1a\n partial")
    (runs / f"{k}.running.log").write_text("PROGRESS 40%\n")
    (runs / f"{k}.h5").write_bytes(b"\x89HDF\r\n\x1a\n truncated")      # even a truncated file at the name
    assert SW.reason_to_rerun(str(runs / f"{k}.h5"), p, "yade") is not None
    assert sorted(SW.clean_stale(str(tmp_path))) == sorted([f".{k}.h5.abc123.part", f"{k}.running.log"])


# ------------------------------------------------------------------------------------------------
# engine runs
# ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def small(tmp_path_factory):
    d = tmp_path_factory.mktemp("small")
    t = short_table(d / "small.table", SMALL)
    out = d / "sweep"
    t0 = time.time()
    r = shpb("sweep", t, "--out", str(out), "--jobs", "2")
    return dict(dir=d, table=t, out=out, proc=r, wall=time.time() - t0)


@pytest.mark.engine
def test_sweep_runs_summarises_and_reports(small):
    r, out = small["proc"], small["out"]
    assert r.returncode == 0, r.stderr
    assert "3/3 done" in r.stderr and "left" in r.stderr                  # progress display
    doc = json.load(open(out / "sweep.json"))
    assert [x["status"] for x in doc["runs"]] == ["ran"] * 3
    assert doc["swept"] == ["v0", "sigma_r"] and doc["reference"] == {"v0": 5.0, "sigma_r": 10e6}
    assert doc["units"]["sigma_r"] == "Pa" and doc["units"]["E_kr"] == "J" and doc["units"]["eta"] == "1"
    for x in doc["runs"]:
        assert SW.reason_to_rerun(str(out / x["result"]), parse_params(
            {k: x[k] for k in DEFAULTS.to_dict()}), "yade") is None
        assert x["E_kr"] is not None and x["P1_max"] > 0
    by = {x["description"]: x for x in doc["runs"]}
    assert by["v0=7"]["P1_max"] > by["base"]["P1_max"]
    assert by["sigma_r=2MPa"]["broken_total"] > 0                # a weak specimen fractures
    with open(out / "sweep.csv") as f:
        rows = list(csv.reader(f))
    assert len(rows) == 4 and "sigma_r [Pa]" in rows[0] and "E_kr [J]" in rows[0] and "description" in rows[0]
    for fig in ("fig6_v0.png", "fig7_v0.png", "fig6_sigma_r.png", "fig7_sigma_r.png"):
        assert (out / fig).stat().st_size > 1000
    rep = shpb("report", str(out))
    assert rep.returncode == 0, rep.stderr
    page = (out / "report" / "report.html").read_text()
    assert "fig6_v0.png" in page and "fig7_v0.png" in page and "sigma_r=2MPa" in page
    assert (out / "report" / "fig6_v0.png").exists()
    md = findings_markdown(doc)
    assert "| E_kr grows with v0" in md and "P1 and P2 grow with v0" in md


@pytest.mark.engine
def test_rerun_skips_everything_by_parameters(small, tmp_path):
    out = small["out"]
    doc = json.load(open(out / "sweep.json"))
    mt = {x["result"]: os.stat(out / x["result"]).st_mtime_ns for x in doc["runs"]}
    # the same runs under other names and in another order: still recognised
    t = short_table(tmp_path / "renamed.table", [("b", 5, "2e6"), ("a", 5, "10.0e6"), ("c", 7, "1e7")])
    r = shpb("sweep", t, "--out", str(out), "--no-figures")
    assert r.returncode == 0, r.stderr
    doc2 = json.load(open(out / "sweep.json"))
    assert [x["status"] for x in doc2["runs"]] == ["skipped"] * 3
    assert {x["result"]: os.stat(out / x["result"]).st_mtime_ns for x in doc2["runs"]} == mt
    assert "3 skipped" in r.stderr


@pytest.mark.engine
def test_yade_batch_gives_the_same_datasets(small, tmp_path):
    assert shutil.which("yade-batch"), "yade-batch is missing: run tools/install-deps.sh"
    # the YADE users' way: files land in the cwd.  It opens ports 9080, 9000 and 21000 while it
    # runs, so the test runs it in a private network namespace (only a loopback, reachable from
    # nowhere)
    cmd = ["yade-batch", "--disable-pynotify", "--job-threads", "1", "--log", "@.log", "-j", "2",
           small["table"], SCRIPT]
    r = subprocess.run(in_private_netns(cmd), cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    for j in read_table(small["table"]):           # the same row: yade-batch's DESCRIPTION.h5, the sweep's KEY.h5
        yb = tmp_path / (j.description + ".h5")
        assert yb.exists(), r.stdout
        mine = small["out"] / "runs" / (SW.run_key(j.params, "yade") + ".h5")
        assert compare_files(str(yb), str(mine), ignore_attrs=IGNORE) == []


@pytest.mark.engine
def test_resume_after_kill(tmp_path):
    t = short_table(tmp_path / "k.table", SMALL)
    out = tmp_path / "sweep"
    runs = out / "runs"
    proc = subprocess.Popen([SHPB, "sweep", t, "--out", str(out), "--jobs", "1"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.time() + 120
        while time.time() < deadline:       # one run finished and the next one under way
            names = os.listdir(runs) if runs.exists() else []
            if any(n.endswith(".h5") and not n.startswith(".") for n in names) and \
                    any(n.endswith(".running.log") for n in names):
                break
            time.sleep(0.05)
        time.sleep(0.8)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)     # the sweep and its engine processes (our own session)
        proc.wait()
    names = sorted(os.listdir(runs))
    done = [n for n in names if n.endswith(".h5") and not n.startswith(".")]
    assert 1 <= len(done) < 3, names
    jobs = read_table(t)
    keys = {SW.run_key(j.params, "yade"): j for j in jobs}
    for n in done:                              # whatever looks finished is finished and complete
        j = keys[n[:-3]]
        assert SW.reason_to_rerun(str(runs / n), j.params, "yade") is None
    assert not (out / "sweep.json").exists()
    mt = {n: os.stat(runs / n).st_mtime_ns for n in done}
    r = shpb("sweep", t, "--out", str(out), "--jobs", "2", "--no-figures")
    assert r.returncode == 0, r.stderr
    doc = json.load(open(out / "sweep.json"))
    st = {x["key"]: x["status"] for x in doc["runs"]}
    assert {k for k, s in st.items() if s == "skipped"} == {n[:-3] for n in done}
    assert sum(s == "ran" for s in st.values()) == 3 - len(done)
    assert {n: os.stat(runs / n).st_mtime_ns for n in done} == mt
    left = os.listdir(runs)
    assert not [n for n in left if n.endswith((".part", ".running.log"))], left


@pytest.mark.engine
def test_a_failing_run_is_reported_and_the_others_go_on(tmp_path):
    wrapper = tmp_path / "engine-python"
    wrapper.write_text("#!/bin/sh\n# fails the row described fail-me, runs the others\n"
                       "read -r job\n"   # the job: one JSON line on stdin (shpbkit/engines/messages.py)
                       "case \"$job\" in *fail-me*) echo 'ERROR: injected engine failure'; exit 3;; esac\n"
                       f"printf '%s\\n' \"$job\" | exec {PY} \"$@\"\n")
    wrapper.chmod(0o755)
    t = short_table(tmp_path / "f.table", [("good", 5, "10e6"), ("fail-me", 6, "10e6")])
    out = tmp_path / "sweep"
    # one process per run (SHPB_PERSISTENT=0), so that the wrapper sees each run's job
    env = dict(os.environ, SHPB_ENGINE_PYTHON=str(wrapper), SHPB_PERSISTENT="0")
    r = shpb("sweep", t, "--out", str(out), "--no-figures", env=env)
    assert r.returncode == 1, r.stderr
    assert "FAILED line 4 (fail-me)" in r.stderr and "injected engine failure" in r.stderr
    doc = json.load(open(out / "sweep.json"))
    by = {x["description"]: x for x in doc["runs"]}
    assert by["good"]["status"] == "ran" and by["fail-me"]["status"] == "failed"
    log = out / by["fail-me"]["log"]
    assert log.name.endswith(".failed.log") and "injected engine failure" in log.read_text()
    assert str(log) in r.stderr
    assert [f["description"] for f in doc["failed"]] == ["fail-me"]
    assert not (out / by["fail-me"]["key"]).with_suffix(".h5").exists()
    assert not (out / "runs" / (by["fail-me"]["key"] + ".h5")).exists()


@pytest.mark.engine
def test_sigterm_stops_the_engines_it_started(tmp_path):
    t = short_table(tmp_path / "s.table", SMALL[:2])
    out = tmp_path / "sweep"
    proc = subprocess.Popen([SHPB, "sweep", t, "--out", str(out), "--jobs", "2"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.time() + 60
        while time.time() < deadline:           # both runs under way
            runs = out / "runs"
            if runs.exists() and sum(n.endswith(".running.log") for n in os.listdir(runs)) == 2:
                break
            time.sleep(0.05)
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)        # the sweep only, not its group
        err = proc.communicate(timeout=60)[1]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "resume" in err
    time.sleep(0.5)
    with pytest.raises(ProcessLookupError):     # no engine process of this session left running
        os.killpg(proc.pid, 0)
    assert not [n for n in os.listdir(out / "runs") if n.endswith(".h5") and not n.startswith(".")]


@pytest.mark.engine
def test_bench_function_on_a_small_table(tmp_path):
    t = short_table(tmp_path / "b.table", SMALL[:2])
    b = SW.bench_table1(2, table=t, figures=False)
    assert b["runs"] == 2 and b["failed"] == 0 and b["wall_s"] > 0 and b["target_s"] == 30.0
    assert b["sim_wall_mean_s"] is not None and b["run_wall_mean_s"] >= b["sim_wall_mean_s"]


@pytest.mark.engine
def test_resume_trusts_only_what_this_kit_would_write(small, tmp_path):
    """A finished file is reused only if its data match the checksum stored at write time and its
    kit, engine version and calibration are this kit's (docs/sweep.md).  Each edit below is one
    a wrong implementation would let through."""
    import h5py
    from shpbkit.engines import kit_version
    from shpbkit.model import build_model
    doc = json.load(open(small["out"] / "sweep.json"))
    row = doc["runs"][0]
    p = parse_params({k: row[k] for k in DEFAULTS.to_dict()})
    src = small["out"] / row["result"]
    with h5py.File(src, "r") as f:
        made_by = f.attrs["kit_version"]
    # the kit's commit when the file was made (other commits may have landed in this checkout since:
    # then kit_version() differs, and that is the "made by kit" case below)
    assert made_by == kit_version() or "made by kit" in SW.reason_to_rerun(str(src), p, "yade", {"kit_version": kit_version()})
    trust = {"kit_version": made_by, "engine_version": SW.installed_engine_version("yade"),
             "calibration": build_model(p).calibration}
    assert trust["engine_version"].startswith("YADE ")
    assert SW.reason_to_rerun(str(src), p, "yade", trust) is None

    def edited(name, edit):
        dst = tmp_path / (name + ".h5")
        shutil.copyfile(src, dst)
        with h5py.File(dst, "a") as f:
            edit(f)
        return SW.reason_to_rerun(str(dst), p, "yade", trust)

    def scale(f, name, k):
        x = f[name][()]
        f[name][...] = x * k
    assert "checksum" in edited("data", lambda f: scale(f, "bars/incident_gauge_strain", 1.001))
    assert "made by kit" in edited("kit", lambda f: f.attrs.__setitem__("kit_version", "0" * 40))
    # with the sources' fingerprint: another commit of the same model sources is trusted, other sources are not
    from shpbkit.fingerprint import physics_sha256
    with h5py.File(src, "r") as f:
        assert f.attrs["physics_sha256"] == physics_sha256()
    trust_phys = dict(trust, physics_sha256=physics_sha256(), kit_version="f" * 40)
    dst = tmp_path / "phys.h5"
    shutil.copyfile(src, dst)
    assert SW.reason_to_rerun(str(dst), p, "yade", trust_phys) is None
    with h5py.File(dst, "a") as f:
        f.attrs["physics_sha256"] = "0" * 64
    assert "other model sources" in SW.reason_to_rerun(str(dst), p, "yade", trust_phys)
    old = tmp_path / "old_kit.h5"        # an older file without the fingerprint falls back to the commit
    shutil.copyfile(src, old)
    with h5py.File(old, "a") as f:
        del f.attrs["physics_sha256"]
    assert "made by kit" in SW.reason_to_rerun(str(old), p, "yade", trust_phys)
    assert "installed engine" in edited("engine", lambda f: f.attrs.__setitem__("engine_version", "YADE 2019.01"))
    assert "calibration c_K" in edited("calib", lambda f: f["run"].attrs.__setitem__("c_K", 1.0))
    assert "no data checksum" in edited("old", lambda f: f.attrs.__delitem__("data_sha256"))
    assert "parameters differ" in edited("params", lambda f: f.attrs.__setitem__(
        "params", json.dumps(dict(json.loads(f.attrs["params"]), v0=6.0))))


@pytest.mark.engine
def test_force_keeps_every_old_result_until_its_rerun_replaces_it(small, tmp_path):
    """--force killed 1.5 s in (before any rerun can finish): every old result is still there and
    valid; an old result is replaced only by a finished new one."""
    out = tmp_path / "copy"
    shutil.copytree(small["out"], out)
    runs = out / "runs"
    before = {n: (runs / n).read_bytes() for n in os.listdir(runs) if n.endswith(".h5") and not n.startswith(".")}
    assert len(before) == 3
    proc = subprocess.Popen([SHPB, "sweep", small["table"], "--out", str(out), "--jobs", "1", "--force",
                             "--no-figures"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        time.sleep(1.5)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    after = {n: (runs / n).read_bytes() for n in os.listdir(runs) if n.endswith(".h5") and not n.startswith(".")}
    assert after == before
    keys = {SW.run_key(j.params, "yade"): j.params for j in read_table(small["table"])}
    for n in after:
        assert SW.reason_to_rerun(str(runs / n), keys[n[:-3]], "yade") is None


@pytest.mark.engine
def test_duplicate_rows_keep_their_rows(tmp_path):
    t = short_table(tmp_path / "d.table", [("first", 5, "10e6"), ("again", 5, "10.0e6")])
    out = tmp_path / "sweep"
    r = shpb("sweep", t, "--out", str(out), "--no-figures")
    assert r.returncode == 0, r.stderr
    doc = json.load(open(out / "sweep.json"))
    assert [x["description"] for x in doc["runs"]] == ["first", "again"]
    a, b = doc["runs"]
    assert a["result"] == b["result"] and b["same_run_as"] == a["line"] and a["E_kr"] == b["E_kr"]
    with open(out / "sweep.csv") as f:
        assert len(list(csv.reader(f))) == 3
    assert shpb("report", str(out)).returncode == 0
    assert "again" in (out / "report" / "report.html").read_text()

