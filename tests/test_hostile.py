"""Hostile but fair input: crafted result files, crafted sweep folders, full disks, read-only and
permission-denied folders, killed writers.  Every case: one line on stderr, exit status 2, no
traceback, nothing written outside the output folder, nothing already there lost.

Runs as root on the test machines: read-only and full folders are small tmpfs mounts made inside
a private mount namespace (``unshare --mount``: gone when the command ends), permission denied is
the same command run as user nobody (``setpriv``)."""
import csv
import json
import os
import resource
import shlex
import stat
import subprocess
import sys

import h5py
import numpy as np
import pytest

import synthetic as syn
from postprocess import schema
from postprocess.schema import SchemaError, read_result, write_result
from postprocess.sweep_report import csv_cell, summarize_sweep

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHPB = os.path.join(ROOT, "shpb")
MEMORY_LIMIT = 1024 * 2 ** 20     # address space of the command under test [bytes]


def _limit():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def shpb(*args, limit=True, **kw):
    return subprocess.run([SHPB, *map(str, args)], capture_output=True, text=True, timeout=300,
                          preexec_fn=_limit if limit else None, **kw)


def one_line(r, *needles):
    """The command failed cleanly: status 2, one line on stderr, no traceback, naming ``needles``
    (``./shpb run`` first says what it runs: that line is not an error)."""
    lines = [x for x in r.stderr.strip().splitlines() if not x.startswith("running ")]
    assert r.returncode == 2, r.stderr
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def in_namespace(script):
    """Run a shell script in a private mount namespace (its mounts vanish with it)."""
    return subprocess.run(["unshare", "--mount", "--propagation", "private", "sh", "-c", script],
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    p = str(tmp_path_factory.mktemp("chain") / "chain.h5")
    syn.chain_file(p)
    return p


def copy_of(src, dst):
    with open(src, "rb") as a, open(dst, "wb") as b:
        b.write(a.read())
    return str(dst)


# ------------------------------------------------------------------------------------------------
# crafted result files
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("gib", [2, 80])
def test_a_huge_declared_dataset_is_refused_before_reading(tmp_path, chain, gib):
    """An unfilled, compressed dataset declaring 2 GB or 80 GB in a small file: refused from its
    declared shape (memory limited to 1 GiB: a reader that loads it dies)."""
    p = copy_of(chain, tmp_path / "big.h5")
    with h5py.File(p, "a") as f:
        M, G = f["snapshots/grain_velocity"].shape[:2]
        del f["snapshots/grain_velocity"]
        n = gib * 2 ** 30 // (8 * 2 * M)
        f.create_dataset("snapshots/grain_velocity", shape=(M, n, 2), dtype="f8", chunks=(1, 4096, 2),
                         compression="gzip")
    assert os.path.getsize(p) < 2 * 2 ** 20
    for cmd in (["summary", p], ["report", p, "--out", tmp_path / "rep"], ["export", p, "--out", tmp_path / "x"]):
        one_line(shpb(*cmd), "/snapshots/grain_velocity", "expected")
    assert not (tmp_path / "rep").exists() and not (tmp_path / "x").exists()


def test_a_consistent_but_huge_file_is_refused_by_its_declared_size(tmp_path, chain):
    """Shapes that agree with each other but declare 2 GiB of signals: the size check."""
    p = str(tmp_path / "huge.h5")
    n = 2 ** 28
    with h5py.File(chain, "r") as src, h5py.File(p, "w") as f:
        for k, v in src.attrs.items():
            f.attrs[k] = v
        g = f.create_group("geometry")
        for k, v in src["geometry"].attrs.items():
            g.attrs[k] = v
        for name in schema.REQUIRED["simulation"]:
            if name.startswith("energy/"):
                f.create_dataset(name, data=src[name][()])
            else:
                f.create_dataset(name, shape=(n,), dtype="f8", chunks=(65536,), compression="gzip")
    one_line(shpb("summary", p), f"declares {n} samples", "SHPB_MAX_SAMPLES")


def test_the_declared_size_is_bounded(tmp_path, chain):
    """The sum of the declared sizes of what the reader would load, against its limit (set low
    here: the synthetic file holds a few MB)."""
    r = shpb("summary", chain, env=dict(os.environ, SHPB_MAX_READ_BYTES="100000"))
    one_line(r, "MiB of data, more than the 0 MiB", "SHPB_MAX_READ_BYTES")
    assert shpb("summary", chain).returncode == 0


def test_datasets_the_schema_does_not_name_are_never_read(tmp_path, chain):
    p = copy_of(chain, tmp_path / "extra.h5")
    with h5py.File(p, "a") as f:
        f.create_dataset("junk/huge", shape=(80 * 2 ** 27,), dtype="f8", chunks=(2 ** 16,), compression="gzip")
    r = shpb("summary", p, "--compact")
    assert r.returncode == 0, r.stderr
    assert set(read_result(p)) >= {"time", "attrs"} and "junk/huge" not in read_result(p)


def test_the_reader_is_lazy(chain):
    """``summary`` needs no snapshot: the reader does not load them until asked."""
    r = read_result(chain)
    assert "snapshots/grain_position" in r and "snapshots/grain_position" not in r._data
    assert r["snapshots/grain_position"].ndim == 3 and "snapshots/grain_position" in r._data


@pytest.mark.parametrize("case,needle", [
    ("nan_gauge", "/bars/incident_gauge_strain holds NaN"),
    ("inf_gauge", "/bars/transmitted_gauge_strain holds inf"),
    ("negative_length", "specimen_length = -0.0227 is not allowed"),
    ("nan_n_elements", "n_elements = nan is not allowed"),
    ("params_list", "params is a JSON list"),
    ("params_nested", "params['v0'] = {'a': 1} is not allowed"),
    ("params_not_json", "params is not JSON"),
    ("string_data", "/interface/P1 holds"),
    ("group_for_dataset", "/interface/P2 is a group"),
    ("snapshots_without_time", "without its time base /snapshots/time"),
    ("bond_intact_wrong", "/snapshots/bond_intact has shape"),
    ("failures_inconsistent", "/failures/mode has shape"),
    ("radius_missing_grains", "/snapshots/grain_position has shape"),
])
def test_crafted_result_files(tmp_path, chain, case, needle):
    p = copy_of(chain, tmp_path / "bad.h5")
    with h5py.File(p, "a") as f:
        if case == "nan_gauge":
            d = f["bars/incident_gauge_strain"]
            x = d[()]
            x[100] = np.nan
            d[...] = x
        elif case == "inf_gauge":
            d = f["bars/transmitted_gauge_strain"]
            x = d[()]
            x[-1] = np.inf
            d[...] = x
        elif case == "negative_length":
            f["geometry"].attrs["specimen_length"] = -0.0227
        elif case == "nan_n_elements":
            f["geometry"].attrs["n_elements"] = np.nan
        elif case == "params_list":
            f.attrs["params"] = "[1, 2]"
        elif case == "params_nested":
            f.attrs["params"] = json.dumps({"v0": {"a": 1}})
        elif case == "params_not_json":
            f.attrs["params"] = "{v0: 5"
        elif case == "string_data":
            n = len(f["time"])
            del f["interface/P1"]
            f.create_dataset("interface/P1", data=np.array([b"x"] * n))
        elif case == "group_for_dataset":
            del f["interface/P2"]
            f.create_group("interface/P2")
        elif case == "snapshots_without_time":
            del f["snapshots/time"]
        elif case == "bond_intact_wrong":
            b = f["snapshots/bond_intact"][()]
            del f["snapshots/bond_intact"]
            f.create_dataset("snapshots/bond_intact", data=b[:, :-1])
        elif case == "failures_inconsistent":
            m = f["failures/mode"][()]
            del f["failures/mode"]
            f.create_dataset("failures/mode", data=np.r_[m, m])
        elif case == "radius_missing_grains":
            r_ = f["geometry/grain_radius"][()]
            del f["geometry/grain_radius"]
            f.create_dataset("geometry/grain_radius", data=r_[:-1])
            ip = f["geometry/grain_initial_position"][()]
            del f["geometry/grain_initial_position"]
            f.create_dataset("geometry/grain_initial_position", data=ip[:-1])
            c = f["geometry/grain_corner"][()]
            del f["geometry/grain_corner"]
            f.create_dataset("geometry/grain_corner", data=c[:-1])
    out = tmp_path / "out"
    for cmd in (["summary", p], ["report", p, "--out", out, "--no-animation"], ["export", p, "--out", out]):
        one_line(shpb(*cmd), needle)
        assert not out.exists(), cmd                       # no partial report or export folder


def test_mathtext_in_text_parameters_is_shown_as_text(tmp_path, chain):
    p = copy_of(chain, tmp_path / "dollar.h5")
    with h5py.File(p, "a") as f:
        params = json.loads(f.attrs["params"])
        params["specimen"] = r"$\frac{1}{$ and $x^$"
        f.attrs["params"] = json.dumps(params)
        f.attrs["engine"] = "$\\undefinedcommand$"
    r = shpb("report", p, "--out", tmp_path / "rep", "--no-animation")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "rep" / "fig5a_pulses.png").stat().st_size > 1000


def test_optional_datasets_missing_give_notes_not_failures(tmp_path, chain):
    """A file without grains or failures is still reported (figures that need them say so)."""
    p = copy_of(chain, tmp_path / "nograins.h5")
    with h5py.File(p, "a") as f:
        for k in [k for k in list(f["snapshots"]) if k != "time"]:
            del f["snapshots/" + k]
        del f["failures"]
    r = shpb("report", p, "--out", tmp_path / "rep", "--no-animation")
    assert r.returncode == 0, r.stderr
    assert "not drawn" in (tmp_path / "rep" / "report.html").read_text()
    r = shpb("export", p, "--out", tmp_path / "x", "--vtk")
    one_line(r, "no grains")
    assert not (tmp_path / "x").exists()


# ------------------------------------------------------------------------------------------------
# the output folder: a file, read-only, permission denied, full
# ------------------------------------------------------------------------------------------------
def test_out_is_a_file(tmp_path, chain):
    f = tmp_path / "afile"
    f.write_text("mine")
    one_line(shpb("report", chain, "--out", f), "is a file")
    one_line(shpb("export", chain, "--out", f), "is a file")
    table = tmp_path / "t.table"
    table.write_text("description v0\na 5\n")
    one_line(shpb("sweep", table, "--out", f), str(f))
    one_line(shpb("run", "--out", f / "x.h5"), str(f))
    assert f.read_text() == "mine"


def _mount(d, opts):
    return f"mount -t tmpfs -o {opts} tmpfs {shlex.quote(str(d))}"


@pytest.mark.parametrize("cmd", ["report", "export", "sweep", "run", "import-lab"])
def test_read_only_out(tmp_path, chain, cmd):
    d = tmp_path / "ro"
    d.mkdir()
    out = d / "out"
    table = tmp_path / "t.table"
    table.write_text("description v0\na 5\n")
    csvf = tmp_path / "lab.csv"
    args = {"report": ["report", chain, "--out", out, "--no-animation"], "export": ["export", chain, "--out", out],
            "sweep": ["sweep", table, "--out", out], "run": ["run", "--out", out / "r.h5"],
            "import-lab": ["import-lab", csvf, "--out", out / "lab.h5"]}[cmd]
    if cmd == "import-lab":
        t = np.arange(10000) * 1e-7
        eps = np.where((t > 2e-5) & (t < 1e-4), -5e-4, 0.0)
        np.savetxt(csvf, np.c_[t, eps, 0.5 * eps], delimiter=",", header="time,incident,transmitted", comments="")
        args += ["--bar-E", "200e9", "--bar-diameter", "0.02", "--bar-density", "7800", "--incident-gauge-to-face",
                 "0.5", "--transmitted-gauge-to-face", "0.5", "--specimen-length", "0.02", "--specimen-diameter",
                 "0.02", "--no-baseline"]
    line = " ".join(shlex.quote(str(a)) for a in [SHPB] + args)
    r = in_namespace(f"{_mount(d, 'ro,size=1m')} && {line}; echo \"rc=$?\" >&2")
    err = [x for x in r.stderr.strip().splitlines() if not x.startswith(("rc=", "running "))]
    assert r.stderr.strip().endswith("rc=2"), r.stderr
    assert len(err) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "Read-only file system" in err[0], err


@pytest.fixture
def public(chain):
    """A folder user nobody can read (pytest's own are root's, mode 0700), with the chain file."""
    import shutil
    import tempfile
    d = tempfile.mkdtemp(prefix="shpb-hostile-")
    os.chmod(d, 0o755)
    copy_of(chain, os.path.join(d, "chain.h5"))
    os.chmod(os.path.join(d, "chain.h5"), 0o644)
    with open(os.path.join(d, "t.table"), "w") as fh:
        fh.write("description v0\na 5\n")
    os.chmod(os.path.join(d, "t.table"), 0o644)
    os.mkdir(os.path.join(d, "mpl"), 0o777)
    os.chmod(os.path.join(d, "mpl"), 0o777)
    yield d
    shutil.rmtree(d)


@pytest.mark.parametrize("cmd", ["report", "export", "sweep"])
def test_permission_denied_out(public, cmd):
    d = os.path.join(public, "locked")
    os.mkdir(d, 0o755)                              # root's folder: user nobody may not write in it
    out = os.path.join(d, "out")
    chain = os.path.join(public, "chain.h5")
    args = {"report": ["report", chain, "--out", out, "--no-animation"], "export": ["export", chain, "--out", out],
            "sweep": ["sweep", os.path.join(public, "t.table"), "--out", out]}[cmd]
    r = subprocess.run(["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", SHPB, *args],
                       capture_output=True, text=True, timeout=300,
                       env=dict(os.environ, HOME=public, MPLCONFIGDIR=os.path.join(public, "mpl")))
    one_line(r, "Permission denied")
    assert os.listdir(d) == []


@pytest.mark.parametrize("cmd", ["report", "export"])
def test_full_disk_says_no_space_and_leaves_nothing(tmp_path, chain, cmd):
    """A 64 kB tmpfs as --out: the message is the system's "No space left on device", and the
    folder holds afterwards exactly what it held before (one file of the user's)."""
    d = tmp_path / "full"
    d.mkdir()
    args = {"report": ["report", chain, "--out", d, "--no-animation"], "export": ["export", chain, "--out", d]}[cmd]
    line = " ".join(shlex.quote(str(a)) for a in [SHPB] + args)
    r = in_namespace(f"{_mount(d, 'size=64k')} && echo mine > {d}/keep.txt && {line}; echo \"rc=$?\" >&2; "
                     f"ls -A {d} >&2")
    lines = r.stderr.strip().splitlines()
    assert lines[-2:] == ["rc=2", "keep.txt"], r.stderr
    assert len(lines) == 3 and "No space left on device" in lines[0] and "Traceback" not in r.stderr, r.stderr


def test_full_disk_in_the_writer_leaves_no_part_file(tmp_path, monkeypatch):
    """The result writer on a full disk: OSError ENOSPC (not h5py's "Can't decrement id ref
    count"), no temporary file left, an older file of that name kept."""
    import errno
    target = tmp_path / "r.h5"
    target.write_bytes(b"old")
    real = os.write
    calls = {"n": 0}

    def full(fd, data):
        calls["n"] += 1
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(os, "write", full)
    with pytest.raises(OSError, match="No space left on device"):
        write_result(str(target), {"time": np.arange(10.0)}, {"schema_version": "1"})
    monkeypatch.setattr(os, "write", real)
    assert calls["n"] == 1 and target.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["r.h5"]


# ------------------------------------------------------------------------------------------------
# leftovers of killed writers; ordinary permissions
# ------------------------------------------------------------------------------------------------
def test_part_files_of_dead_writers_are_cleaned(tmp_path, chain):
    dead = 2 ** 22 + 12345                       # above pid_max's default: no such process
    assert not os.path.exists(f"/proc/{dead}")
    live = os.getppid()
    (tmp_path / f".r.h5.{dead}.abc.part").write_bytes(b"half")
    (tmp_path / f".other.h5.{dead}.q1w2e3r4.part").write_bytes(b"half of another run")
    (tmp_path / f".r.h5.{live}.abc.part").write_bytes(b"being written")
    (tmp_path / ".notes.12345678.part").write_bytes(b"not one of ours: no random part")
    write_result(str(tmp_path / "r.h5"), {"time": np.arange(10.0)}, {"schema_version": "1"})
    assert sorted(os.listdir(tmp_path)) == sorted(["r.h5", f".r.h5.{live}.abc.part", ".notes.12345678.part"])
    out = tmp_path / "exp"
    (out / f".out.{dead}.xyz.part").mkdir(parents=True)
    (out / f".out.{dead}.xyz.part" / "timeseries.csv").write_text("half")
    r = shpb("export", chain, "--out", out, "--csv")
    assert r.returncode == 0, r.stderr
    assert not [n for n in os.listdir(out) if n.endswith(".part")]


def test_result_files_have_ordinary_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        write_result(str(tmp_path / "r.h5"), {"time": np.arange(10.0)}, {"schema_version": "1"})
        schema.atomic_text(str(tmp_path / "s.json"), "{}")
    finally:
        os.umask(old)
    for n in ("r.h5", "s.json"):
        assert stat.S_IMODE(os.stat(tmp_path / n).st_mode) == 0o644, n


# ------------------------------------------------------------------------------------------------
# a sweep folder's files, without an engine (the summary of synthetic results)
# ------------------------------------------------------------------------------------------------
def fake_runs(chain, out):
    """Runs as shpbkit.sweep hands them over: one real (synthetic) result shared by two table rows,
    a second row whose description would be a spreadsheet formula, and a failed run."""
    os.makedirs(os.path.join(out, "runs"), exist_ok=True)
    a = copy_of(chain, os.path.join(out, "runs", "aaaa.h5"))
    b = os.path.join(out, "runs", "bbbb.h5")
    syn.chain_file(b, v0=7.0)
    return [{"line": 2, "description": "base", "status": "ran", "key": "aaaa", "result": a, "log": "", "wall": 1.5,
             "values": {}, "rows": [(2, "base"), (5, "base again")], "message": "", "params": {"v0": 5.0, "x": 1.0}},
            {"line": 3, "description": "=HYPERLINK(\"http://x\")", "status": "skipped", "key": "bbbb", "result": b,
             "log": "", "wall": 0.0, "values": {}, "rows": [(3, "=HYPERLINK(\"http://x\")")], "message": "",
             "params": {"v0": 7.0, "x": -1.5}},
            {"line": 4, "description": "@fail", "status": "failed", "key": "cccc", "result": "", "log": "",
             "wall": 0.0, "values": {}, "rows": [(4, "@fail")], "message": "-boom", "params": {"v0": 9.0, "x": 1.0}}]


def test_sweep_files_keep_every_row_and_neutralise_formulas(tmp_path, chain):
    out = str(tmp_path / "sw")
    old = os.umask(0o022)
    try:
        doc = summarize_sweep(fake_runs(chain, out), out, "t.table", "yade", 1, 1.0, {"v0": "m/s", "x": "1"},
                              figures=False)
    finally:
        os.umask(old)
    assert [r["line"] for r in doc["runs"]] == [2, 3, 4, 5]
    by = {r["line"]: r for r in doc["runs"]}
    assert by[5]["description"] == "base again" and by[5]["result"] == by[2]["result"] == "runs/aaaa.h5"
    assert by[5]["same_run_as"] == 2 and by[2]["same_run_as"] is None and by[5]["E_kr"] == by[2]["E_kr"]
    for n in ("sweep.csv", "sweep.json"):
        assert stat.S_IMODE(os.stat(os.path.join(out, n)).st_mode) == 0o644
    rows = list(csv.DictReader(open(os.path.join(out, "sweep.csv"))))
    assert len(rows) == 4
    r3 = [r for r in rows if r["line"] == "3"][0]
    assert r3["description"] == "'=HYPERLINK(\"http://x\")"
    assert float(r3["x [1]"]) == -1.5                       # a negative number stays a number
    r4 = [r for r in rows if r["line"] == "4"][0]
    assert r4["description"] == "'@fail" and r4["message"] == "'-boom"
    assert float(rows[0]["E_kr [J]"]) == by[2]["E_kr"]


@pytest.mark.parametrize("v,cell", [(-1.5, "-1.5"), (3, "3"), (None, ""), (True, "True"), ("=1+1", "'=1+1"),
                                    ("+x", "'+x"), ("-x", "'-x"), ("@x", "'@x"), ("\tx", "'\tx"), ("a=b", "a=b")])
def test_csv_cell(v, cell):
    assert csv_cell(v) == cell


def test_report_of_a_crafted_sweep_folder_copies_nothing_from_outside(tmp_path, chain):
    secret = tmp_path / "secret.txt"
    secret.write_text("secret")
    sw = tmp_path / "a" / "b" / "sweep"
    out = str(sw)
    summarize_sweep(fake_runs(chain, out), out, "t.table", "yade", 1, 1.0, {"v0": "m/s", "x": "1"}, figures=False)
    doc = json.load(open(sw / "sweep.json"))
    os.symlink(secret, sw / "link.png")
    doc["figures"] = {"../../../secret.txt": {"title": "x", "runs": []}, str(secret): {"title": "y", "runs": []},
                      "link.png": {"title": "z", "runs": []}}
    (sw / "sweep.json").write_text(json.dumps(doc))
    r = shpb("report", sw)
    assert r.returncode == 0, r.stderr
    rep = sw / "report"
    assert sorted(os.listdir(rep)) == ["report.html", "sweep.csv", "sweep.json"]
    assert "secret" not in (rep / "report.html").read_text().replace("secret.txt", "")


@pytest.mark.parametrize("edit,needle", [
    (lambda d: [], "a JSON list"),
    (lambda d: dict(d, runs="x"), "field 'runs'"),
    (lambda d: dict(d, runs=[1]), "runs[0]"),
    (lambda d: dict(d, figures={"f.png": 3}), "figures['f.png']"),
    (lambda d: dict(d, swept=[{"a": 1}]), "swept holds"),
])
def test_report_of_a_broken_sweep_json(tmp_path, chain, edit, needle):
    sw = tmp_path / "sweep"
    summarize_sweep(fake_runs(chain, str(sw)), str(sw), "t.table", "yade", 1, 1.0, {"v0": "m/s"}, figures=False)
    doc = json.load(open(sw / "sweep.json"))
    (sw / "sweep.json").write_text(json.dumps(edit(doc)))
    one_line(shpb("report", sw), needle)
    assert not (sw / "report").exists()


def test_sweep_json_that_is_not_json(tmp_path):
    (tmp_path / "sweep.json").write_bytes(b"\x00\xff{")
    one_line(shpb("report", tmp_path), "not JSON")


# ------------------------------------------------------------------------------------------------
# tables
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("data,needle", [
    (b"description v0\n", "at least one row"),
    (b"", "at least one row"),
    (bytes(range(256)), "binary"),
    (b"description v0\n\xff\xfe 5\n", "not UTF-8"),
    (b"description v0\n'open 5\n", "quotes closed"),
    (b"description v0 !OMP_NUM_THREADS\na 5 2\n", "'!OMP_NUM_THREADS'"),
    (b"description bar_elements\na 1e999\n", "finite"),
])
def test_bad_tables(tmp_path, data, needle):
    t = tmp_path / "t.table"
    t.write_bytes(data)
    one_line(shpb("sweep", t, "--out", tmp_path / "out"), needle)
    assert not (tmp_path / "out").exists()


def test_nan_for_an_integer_parameter():
    one_line(shpb("run", "--set", "bar_elements=nan", "--out", "/nonexistent/x.h5"), "bar_elements", "integer")


def test_a_bad_result_file_raises_one_catchable_one_line_error(tmp_path):
    """A caller that catches ValueError (or the postprocessor's own error) gets a crafted file's
    refusal as one line naming the file, not a KeyError or an h5py traceback."""
    from postprocess.schema import PostprocessError
    bad = tmp_path / "bad.h5"
    with h5py.File(bad, "w") as f:
        f.attrs["schema_version"] = "1"
        f["time"] = np.arange(10.0)
    for catch in (ValueError, PostprocessError, SchemaError):
        with pytest.raises(catch) as e:
            read_result(str(bad))
        msg = str(e.value)
        assert "\n" not in msg and str(bad) in msg and "source" in msg


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))
