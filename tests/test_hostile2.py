"""Hostile input, round two (issue 20): device nodes and FIFOs as outputs and inputs, unbounded reads
(resume included), HDF5 files whose data live elsewhere, xlsx bombs, unbounded work, duplicate
options, odd encodings.  Every refusal: one line, exit status 2, nothing replaced or left behind.

No test touches a real system device: every node and FIFO is made inside tmp_path (a character
node is ``makedev(1, 3)``, the null device's numbers, but a node of our own)."""
import io
import json
import os
import stat
import subprocess
import sys
import time
import zipfile

import h5py
import numpy as np
import pytest

import synthetic as syn
from postprocess import schema
from postprocess.schema import SchemaError
from test_hostile import SHPB, _limit, copy_of, one_line

TIMEOUT = float(os.environ.get("SHPB_TEST_TIMEOUT", "300"))


def shpb(*args, **kw):
    """./shpb with the memory limit of test_hostile; a hang ends (and fails the test) after TIMEOUT."""
    return subprocess.run([SHPB, *map(str, args)], capture_output=True, text=True, timeout=TIMEOUT,
                          preexec_fn=_limit, **kw)

LAB_ARGS = ["--bar-E", "200e9", "--bar-diameter", "0.02", "--bar-density", "7800", "--incident-gauge-to-face",
            "0.5", "--transmitted-gauge-to-face", "0.5", "--specimen-length", "0.02", "--specimen-diameter",
            "0.02", "--no-baseline"]


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    p = str(tmp_path_factory.mktemp("chain2") / "chain.h5")
    syn.chain_file(p)
    return p


def node(path):
    """A character device node of our own (never a system one), inside the test's folder."""
    os.mknod(str(path), 0o666 | stat.S_IFCHR, os.makedev(1, 3))
    return str(path)


def fifo(path):
    os.mkfifo(str(path))
    return str(path)


def is_char(path):
    return stat.S_ISCHR(os.lstat(str(path)).st_mode)


def lab_csv(path, n=10000):
    t = np.arange(n) * 1e-7
    eps = np.where((t > 2e-5) & (t < 1e-4), -5e-4, 0.0)
    np.savetxt(str(path), np.c_[t, eps, 0.5 * eps], delimiter=",", header="time,incident,transmitted", comments="")
    return str(path)


# ------------------------------------------------------------------------------------------------
# item 1: an output target that exists and is not a regular file
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("make", [node, fifo, os.mkdir])
def test_atomic_writer_never_replaces_a_special_file(tmp_path, make):
    t = tmp_path / "target"
    make(str(t))
    kind = stat.S_IFMT(os.lstat(t).st_mode)
    with pytest.raises(schema.PostprocessError) as e:
        schema.atomic_bytes(str(t), b"data")
    assert "not allowed" in str(e.value) and "\n" not in str(e.value)
    assert stat.S_IFMT(os.lstat(t).st_mode) == kind
    assert os.listdir(tmp_path) == ["target"]          # no temporary file left


def test_run_and_import_lab_out_onto_a_device_node(tmp_path):
    n = node(tmp_path / "n")
    r = shpb("run", "--out", n)
    one_line(r, "--out", "character device", "not allowed")
    assert is_char(n)
    f = fifo(tmp_path / "f.h5")
    one_line(shpb("run", "--out", f), "--out", "FIFO", "not allowed")
    csvf = lab_csv(tmp_path / "lab.csv")
    one_line(shpb("import-lab", csvf, "--out", n, *LAB_ARGS), "character device", "not allowed")
    assert is_char(n)
    assert sorted(os.listdir(tmp_path)) == ["f.h5", "lab.csv", "n"]


def test_export_into_a_folder_with_a_device_node_moves_nothing(tmp_path, chain):
    out = tmp_path / "x"
    out.mkdir()
    n = node(out / "timeseries.csv")
    one_line(shpb("export", chain, "--out", out, "--csv"), "timeseries.csv", "character device")
    assert is_char(n) and os.listdir(out) == ["timeseries.csv"]


def test_sweep_refuses_special_files_in_its_folder(tmp_path):
    from shpbkit.sweep import plan
    table = tmp_path / "t.table"
    table.write_text("description v0\na 5\n")
    out = tmp_path / "out"
    (out / "runs").mkdir(parents=True)
    key = plan(str(table), str(out))[0].key
    n = node(out / "runs" / f"{key}.log")
    one_line(shpb("sweep", table, "--out", out), f"{key}.log", "character device", "not allowed")
    assert is_char(n)
    os.unlink(n)
    fifo(out / ".sweep.lock")
    one_line(shpb("sweep", table, "--out", out), ".sweep.lock", "not allowed")


def test_a_path_too_long_is_one_line(tmp_path):
    deep = str(tmp_path) + "/d" * 2100 + "/r.h5"
    one_line(shpb("run", "--out", deep), "not allowed", "at most 4095 bytes")
    one_line(shpb("export", "x.h5", "--out", deep))


# ------------------------------------------------------------------------------------------------
# item 16: non-regular input files
# ------------------------------------------------------------------------------------------------
def test_a_fifo_as_any_input_is_refused_without_hanging(tmp_path):
    f = fifo(tmp_path / "in.h5")
    csvf = lab_csv(tmp_path / "lab.csv")
    cases = [["summary", f], ["report", f, "--out", tmp_path / "rep"], ["export", f, "--out", tmp_path / "x"],
             ["import-lab", f, "--out", tmp_path / "l.h5", *LAB_ARGS],
             ["import-lab", csvf, "--meta", f, "--out", tmp_path / "l.h5", *LAB_ARGS],
             ["import-lab", "--incident-file", f, "--transmitted-file", csvf, "--out", tmp_path / "l.h5", *LAB_ARGS],
             ["sweep", f, "--out", tmp_path / "sw"]]
    for argv in cases:
        one_line(shpb(*argv), "FIFO", "not allowed")
    n = node(tmp_path / "zero")
    one_line(shpb("import-lab", n, "--out", tmp_path / "l.h5", *LAB_ARGS), "character device")
    assert not (tmp_path / "l.h5").exists() and not (tmp_path / "sw").exists()


# ------------------------------------------------------------------------------------------------
# item 2: the resume check reads bounded data
# ------------------------------------------------------------------------------------------------
CHECK = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (1024 * 2 ** 20, 1024 * 2 ** 20))
from shpbkit.sweep import reason_to_rerun
from shpbkit.params import DEFAULTS
print(reason_to_rerun(sys.argv[1], DEFAULTS, "yade"))
"""


def test_resume_check_of_a_file_declaring_1_gib_is_bounded(tmp_path, chain):
    p = copy_of(chain, tmp_path / "KEY.h5")
    with h5py.File(p, "a") as f:
        f.create_dataset("junk/huge", shape=(2 ** 27,), dtype="f8", chunks=(2 ** 16,), compression="gzip")
    assert os.path.getsize(p) < 4 * 2 ** 20
    t = time.time()
    r = subprocess.run([sys.executable, "-c", CHECK, p], capture_output=True, text=True, timeout=120,
                       cwd=os.path.dirname(SHPB), env=dict(os.environ, PYTHONPATH=os.path.dirname(SHPB)))
    assert r.returncode == 0, r.stderr[-2000:]
    assert "MiB of data" in r.stdout and "SHPB_MAX_READ_BYTES" in r.stdout, r.stdout
    assert time.time() - t < 60


def test_blockwise_checksum_is_the_stored_one(tmp_path, chain, monkeypatch):
    monkeypatch.setattr(schema, "CHECKSUM_BLOCK", 1000)       # many blocks per dataset
    with h5py.File(chain, "r") as f:
        assert schema.data_checksum(f) == f.attrs["data_sha256"]


# ------------------------------------------------------------------------------------------------
# item 3: HDF5 data stored outside the file
# ------------------------------------------------------------------------------------------------
def _secret(tmp_path):
    s = tmp_path / "secret.txt"
    s.write_bytes(b"top secret " * 2000)
    return str(s)


def test_external_links_external_storage_and_virtual_datasets_are_refused(tmp_path, chain):
    secret = _secret(tmp_path)
    other = str(tmp_path / "other.h5")
    with h5py.File(chain, "r") as src, h5py.File(other, "w") as f:
        f["x"] = src["bars/incident_gauge_strain"][()]
    n = h5py.File(chain, "r")["time"].shape[0]
    n.__class__  # noqa: B018
    files = {}
    p = files["link"] = copy_of(chain, tmp_path / "link.h5")
    with h5py.File(p, "a") as f:
        f["junk"] = h5py.ExternalLink(other, "/x")
    p = files["external"] = copy_of(chain, tmp_path / "ext.h5")
    with h5py.File(p, "a") as f:
        del f["bars/incident_gauge_strain"]
        f.create_dataset("bars/incident_gauge_strain", shape=(n,), dtype="u1", external=[(secret, 0, n)])
    p = files["fifo"] = copy_of(chain, tmp_path / "fifo.h5")
    fifo(tmp_path / "pipe")
    with h5py.File(p, "a") as f:
        f.create_dataset("junk/pipe", shape=(10,), dtype="u1", external=[(str(tmp_path / "pipe"), 0, 10)])
    p = files["virtual"] = copy_of(chain, tmp_path / "vds.h5")
    with h5py.File(p, "a") as f:
        del f["bars/incident_gauge_strain"]
        lay = h5py.VirtualLayout(shape=(n,), dtype="f8")
        lay[:] = h5py.VirtualSource(other, "x", shape=(n,))
        f["bars"].create_virtual_dataset("incident_gauge_strain", lay)
    for what, p in files.items():
        for cmd in (["summary", p], ["export", p, "--out", tmp_path / f"x-{what}", "--csv"]):
            line = one_line(shpb(*cmd), "not allowed", "stored in the file itself")
            assert {"link": "external link", "external": "external file", "fifo": "external file",
                    "virtual": "virtual dataset"}[what] in line
        assert not (tmp_path / f"x-{what}").exists()


# ------------------------------------------------------------------------------------------------
# item 4 (and 15): xlsx bounds, DTDs
# ------------------------------------------------------------------------------------------------
def workbook(path, rows=100):
    import openpyxl
    wb = openpyxl.Workbook()
    ws = wb.active
    ws.append(["time", "incident", "transmitted"])
    for i in range(rows):
        ws.append([i * 1e-7, -5e-4 if 20 < i < 60 else 0.0, -2e-4 if 30 < i < 70 else 0.0])
    wb.save(str(path))
    return str(path)


def rewrite(src, dst, part, edit, compress=zipfile.ZIP_DEFLATED):
    with zipfile.ZipFile(src) as a, zipfile.ZipFile(dst, "w", compress) as b:
        for i in a.infolist():
            data = a.read(i)
            if i.filename == part:
                data = edit(data)
            b.writestr(i.filename, data)
    return str(dst)


SHEET = "xl/worksheets/sheet1.xml"


def _read(path):
    from postprocess.lab.tables import read_table
    return read_table(path)


def test_xlsx_claiming_the_whole_sheet_with_empty_rows_is_read_quickly(tmp_path):
    base = workbook(tmp_path / "a.xlsx")
    empty = b"".join(b'<row r="%d" ht="15" customHeight="1"/>' % r for r in range(200, 1048577, 1))

    def edit(x):
        x = x.replace(b'<dimension ref="A1:C101"/>', b'<dimension ref="A1:XFD1048576"/>')
        return x.replace(b"</sheetData>", empty + b"</sheetData>")
    p = rewrite(base, tmp_path / "claim.xlsx", SHEET, edit)
    assert os.path.getsize(p) < 3 * 2 ** 20          # the 2.5 MB file (over 150 s before)
    code = ("import resource, sys; resource.setrlimit(resource.RLIMIT_AS, (2 ** 30, 2 ** 30)); "
            "from postprocess.lab.tables import read_table; t = read_table(sys.argv[1]); print(t.ncols, len(t.lines))")
    t = time.time()
    r = subprocess.run([sys.executable, "-c", code, p], capture_output=True, text=True, timeout=TIMEOUT,
                       cwd=os.path.dirname(SHPB))
    assert r.returncode == 0, r.stderr[-1000:]
    assert r.stdout.split() == ["3", "100"] and time.time() - t < 30


def test_xlsx_shared_strings_bomb_is_refused_by_its_size(tmp_path):
    base = workbook(tmp_path / "a.xlsx")
    with zipfile.ZipFile(base) as z:
        names = z.namelist()
    bomb = b'<?xml version="1.0"?><sst xmlns="http://schemas.openxmlformats.org/spreadsheetml/2006/main">' \
        + b"<si><t>x</t></si>" * (80 * 2 ** 20 // 17) + b"</sst>"
    p = str(tmp_path / "bomb.xlsx")
    with zipfile.ZipFile(base) as a, zipfile.ZipFile(p, "w", zipfile.ZIP_DEFLATED) as b:
        for i in a.infolist():
            b.writestr(i.filename, a.read(i))
        if "xl/sharedStrings.xml" not in names:
            b.writestr("xl/sharedStrings.xml", bomb)
    assert os.path.getsize(p) < 2 * 2 ** 20
    from postprocess.lab.common import LabRecordError
    with pytest.raises(LabRecordError, match="shared strings size"):
        _read(p)


def test_xlsx_cells_and_columns_are_bounded(tmp_path, monkeypatch):
    from postprocess.lab import tables
    from postprocess.lab.common import LabRecordError
    base = workbook(tmp_path / "a.xlsx", rows=300)
    monkeypatch.setattr(tables, "XLSX_MAX_CELLS", 500)
    with pytest.raises(LabRecordError, match="limit 'cells'"):
        _read(base)
    monkeypatch.undo()
    p = rewrite(base, tmp_path / "wide.xlsx", SHEET,
                lambda x: x.replace(b"</row>", b'<c r="XFD1"><v>1</v></c></row>', 1))
    with pytest.raises(LabRecordError, match="limit 'column'"):
        _read(p)


@pytest.mark.parametrize("dtd", [
    b'<!DOCTYPE x [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">'
    b'<!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;"><!ENTITY d "&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;">]>',
    b'<!DOCTYPE x [<!ENTITY e SYSTEM "file:///etc/hostname">]>'])
def test_xlsx_entity_declarations_are_refused(tmp_path, dtd):
    from postprocess.lab.common import LabRecordError
    base = workbook(tmp_path / "a.xlsx")
    def edit(x):
        x = x.replace(b"?>", b"?>" + dtd, 1) if b"?>" in x[:100] else dtd + x
        return x.replace(b"<v>0</v>", b"<v>&d;</v>" if b"&d" in dtd else b"<v>&e;</v>", 1)
    p = rewrite(base, tmp_path / "dtd.xlsx", SHEET, edit)
    with pytest.raises(LabRecordError, match="declares a DTD"):
        _read(p)
    r = shpb("import-lab", p, "--out", tmp_path / "l.h5", *LAB_ARGS)
    one_line(r, "declares a DTD")


# ------------------------------------------------------------------------------------------------
# item 21: encodings
# ------------------------------------------------------------------------------------------------
def test_a_utf16_lab_file_is_read_and_a_bom_table_too(tmp_path):
    from postprocess.lab.tables import read_table
    csvf = lab_csv(tmp_path / "lab.csv", n=500)
    text = open(csvf).read()
    u16 = tmp_path / "u16.csv"
    u16.write_bytes(text.encode("utf-16"))
    t = read_table(str(u16))
    assert t.names == ["time", "incident", "transmitted"] and len(t.lines) == 500
    raw = tmp_path / "raw16.csv"
    raw.write_bytes(text.encode("utf-16-le"))
    from postprocess.lab.common import LabRecordError
    with pytest.raises(LabRecordError, match="utf-16-le"):
        read_table(str(raw))
    from shpbkit.sweep import plan
    table = tmp_path / "bom.table"
    table.write_bytes(b"\xef\xbb\xbfdescription v0\na 5\n")
    assert plan(str(table), str(tmp_path / "o"))[0].params.v0 == 5


def test_the_same_file_as_incident_and_transmitted_is_refused(tmp_path):
    csvf = lab_csv(tmp_path / "lab.csv")
    r = shpb("import-lab", "--incident-file", csvf, "--transmitted-file", csvf, "--out", tmp_path / "l.h5",
             *LAB_ARGS)
    one_line(r, "--transmitted-file", "same file as --incident-file", "not allowed")
    assert not (tmp_path / "l.h5").exists()


# ------------------------------------------------------------------------------------------------
# items 5, 6, 18 and 15 (scheduler address): the Dask executor, with a stand-in client (no port)
# ------------------------------------------------------------------------------------------------
class _NeverDone:
    def done(self):
        return False


class _StoppedClient:
    """What a sweep sees of a scheduler stopped with SIGSTOP: tasks never finish, questions time out."""
    status = "running"

    def subscribe_topic(self, topic, handler):
        pass

    def submit(self, *a, **kw):
        return _NeverDone()

    def sync(self, *a, **kw):
        raise TimeoutError("no answer")

    def cancel(self, futs):
        pass

    def run(self, *a, **kw):
        raise TimeoutError("no answer")

    def close(self, timeout=None):
        self.status = "closed"


def _executor(client):
    from shpbkit.executors import DaskExecutor
    ex = DaskExecutor.__new__(DaskExecutor)
    ex.address, ex.cap, ex.client, ex.token, ex._left = "tcp://127.0.0.1:1", None, client, "t" * 16, {}
    ex.kit_version, ex.physics_sha256 = "k", "p" * 64
    return ex


def test_a_stopped_scheduler_times_out_and_results_on_disk_count(tmp_path, monkeypatch):
    import threading
    from types import SimpleNamespace
    from shpbkit import executors
    from shpbkit.executors import Hooks
    from shpbkit.params import DEFAULTS
    monkeypatch.setattr(executors, "PROBE_EVERY_S", 0.1)
    monkeypatch.setenv("SHPB_DASK_SILENCE_S", "1.5")
    runs = [SimpleNamespace(key=k, params=DEFAULTS, result=str(tmp_path / f"{k}.h5"), description=k, status="pending")
            for k in ("a", "b")]
    ended = {}

    def snapshot(r):
        return os.path.exists(r.result) and os.stat(r.result).st_mtime_ns

    hooks = Hooks(engine="yade", options=None, log=lambda r: r.result + ".log", snapshot=snapshot,
                  begin=lambda r: None, on_line=lambda r, line: None,
                  end=lambda r, before, error, wall=None: ended.setdefault(r.key, error), tick=lambda: None,
                  stop=threading.Event(), done_on_disk=lambda r: os.path.exists(r.result))
    ex = _executor(_StoppedClient())
    t = threading.Thread(target=ex.run, args=(runs, hooks), daemon=True)
    t.start()
    time.sleep(0.5)
    open(runs[0].result, "w").write("the worker wrote this result before the scheduler stopped")
    t.join(30)
    assert not t.is_alive(), "the sweep waits forever on a stopped scheduler"
    assert ended["a"] is None                                   # its result on disk counts
    assert "did not answer" in str(ended["b"]) and "SHPB_DASK_SILENCE_S" in str(ended["b"])
    ex.close()


def test_workers_with_other_model_sources_are_refused(monkeypatch):
    from shpbkit import executors
    from shpbkit.engines import kit_version
    from shpbkit.errors import KitError

    class Client(_StoppedClient):
        def run(self, fn, *a, **kw):
            return {"tcp://w:1": {"kit_version": kit_version(), "kit_root": "/elsewhere", "physics_sha256": "0" * 64}}
    ex = _executor(Client())
    with pytest.raises(KitError, match="physics_sha256") as e:
        ex._check_workers()
    assert "\n" not in str(e.value)
    monkeypatch.setitem(executors._KIT, "physics_sha256", "0" * 64)
    monkeypatch.setitem(executors._KIT, "kit_version", kit_version())
    out = executors.run_remote({"params": {}, "engine": "yade", "options": None, "result": "/nonexistent/x.h5",
                                "log": "/nonexistent/x.log", "description": "", "command": "", "token": "t",
                                "key": "k", "kit_version": kit_version(), "physics_sha256": "1" * 64})
    assert not out["ok"]
    import tempfile
    d = tempfile.mkdtemp()
    try:
        out = executors.run_remote({"params": {}, "engine": "yade", "options": None, "result": d + "/x.h5",
                                    "log": d + "/x.log", "description": "", "command": "", "token": "t", "key": "k",
                                    "kit_version": kit_version(), "physics_sha256": "1" * 64})
        assert not out["ok"] and "physics_sha256" in out["message"], out
    finally:
        os.rmdir(d)


def test_dask_messages_are_silenced_and_a_long_host_is_one_line(monkeypatch, capsys):
    import logging
    import distributed
    from shpbkit.executors import DaskExecutor, check_address
    from shpbkit.errors import KitError

    class Fake:
        def __init__(self, *a, **kw):
            raise OSError("no scheduler")
    monkeypatch.setattr(distributed, "Client", Fake)
    with pytest.raises(KitError):
        DaskExecutor("tcp://127.0.0.1:8786")
    assert not logging.getLogger("distributed.client").isEnabledFor(logging.ERROR)
    for host in ("a" * 300, "a" * 64 + ".b"):
        with pytest.raises(KitError, match="not allowed") as e:
            check_address(f"tcp://{host}:8786")
        assert len(str(e.value)) < 400
    r = shpb("sweep", os.path.join(os.path.dirname(SHPB), "yade_scripts", "table1.table"), "--out",
             "/nonexistent/sweep-x", "--scheduler", f"tcp://{'h' * 300}:8786")
    one_line(r, "--scheduler", "not allowed")


def shpb_in_time(*args, timeout=60, **kw):
    """./shpb that must answer within ``timeout`` s (a refusal is immediate; today's code started
    sweeps or runs first): a TimeoutExpired is a failure."""
    try:
        return subprocess.run([SHPB, *map(str, args)], capture_output=True, text=True, timeout=timeout,
                              preexec_fn=_limit, **kw)
    except subprocess.TimeoutExpired:
        pytest.fail(f"./shpb {' '.join(map(str, args))} did not refuse within {timeout} s")


# ------------------------------------------------------------------------------------------------
# items 7 and 19: what a study counts, and its arguments checked before any sweep
# ------------------------------------------------------------------------------------------------
def test_collect_counts_only_runs_a_resume_would_trust(tmp_path, chain, capsys):
    from shpbkit import reproduce, resolution
    runs = tmp_path / "study" / "runs"
    runs.mkdir(parents=True)
    from shpbkit.params import DEFAULTS
    p = copy_of(chain, runs / "0123456789abcdef.h5")             # a run of this kit whose name is not its key
    with h5py.File(p, "a") as f:
        f.attrs["engine"], f.attrs["params"] = "yade", DEFAULTS.to_json()
    copy_of(chain, runs / "cccccccccccccccc.h5")                 # another engine's file
    copy_of(chain, runs / "0123456789abcdef.rejected.h5")        # a sweep's rejected result
    syn.analytic_file(str(runs / "aaaaaaaaaaaaaaaa.h5"))         # a lab record
    p = copy_of(chain, runs / "bbbbbbbbbbbbbbbb.h5")
    with h5py.File(p, "a") as f:                                 # tampered, and without params
        del f.attrs["params"]
    for mod in (reproduce, resolution):
        assert mod.collect(str(tmp_path / "study"), 1, trust=False) == []
    err = capsys.readouterr().err
    assert err.count("not counted") == 10
    assert "not the key" in err and "rejected" in err and "'lab' record" in err and "params" in err
    assert "'numpy-chain'" in err


def test_study_arguments_are_checked_before_any_sweep(tmp_path):
    doc = tmp_path / "page.md"
    for argv, needle in [(["reproduce", "--map-seeds", "0"], "--map-seeds 0"), (["reproduce", "--seeds", "0"],
                                                                                 "--seeds 0"),
                         (["resolution", "--seeds", "0"], "--seeds 0")]:
        r = shpb_in_time(*argv, "--out", tmp_path / "r", "--doc", doc)
        one_line(r, needle, "not allowed")
    (tmp_path / "d").mkdir()
    for cmd in ("reproduce", "resolution"):
        one_line(shpb_in_time(cmd, "--out", tmp_path / "r", "--doc", str(tmp_path / "d") + "/"), "--doc", "folder")
        one_line(shpb_in_time(cmd, "--report-only", "--out", tmp_path / "missing", "--doc", doc), "--report-only",
                 "no such folder")
        (tmp_path / "empty").mkdir(exist_ok=True)
        one_line(shpb_in_time(cmd, "--report-only", "--out", tmp_path / "empty", "--doc", doc, timeout=120),
                 "--report-only", "no finished runs")
    assert not doc.exists() and not (tmp_path / "r").exists() and not (tmp_path / "missing").exists()


# ------------------------------------------------------------------------------------------------
# item 8: crosscheck --reuse checks what a file was made with
# ------------------------------------------------------------------------------------------------
def test_reuse_refuses_a_file_of_other_parameters(tmp_path, chain):
    from shpbkit.params import DEFAULTS
    from shpbkit.sweep import reusable
    said = []
    p = copy_of(chain, tmp_path / "yade.h5")
    assert reusable(p, DEFAULTS.replace(v0=9.0), "yade", None, said.append) is False
    assert said and "runs again" in said[0]
    assert reusable(str(tmp_path / "none.h5"), DEFAULTS, "yade") is False
    src = open(os.path.join(os.path.dirname(SHPB), "shpbkit", "crosscheck.py")).read()
    assert "reusable(f, p, eng" in src


# ------------------------------------------------------------------------------------------------
# item 9: packings
# ------------------------------------------------------------------------------------------------
def test_a_packing_without_calibration_is_refused_before_it_is_built(tmp_path):
    env = dict(os.environ, SHPB_PACKINGS=str(tmp_path / "pk"))
    t = time.time()
    r = shpb_in_time("run", "--set", "specimen=packing", "--set", "specimen_resolution=49", "--out",
                     tmp_path / "r.h5", env=env, timeout=40)
    one_line(r, "no stiffness calibration", "specimen=packing")
    assert time.time() - t < 40 and not (tmp_path / "pk").exists()


def _fake_pack(tmp_path, monkeypatch, calls):
    import subprocess as sp
    from shpbkit import packing
    from shpbkit.engines import packer

    def run(argv, **kw):
        calls.append(argv)
        doc = {"x": [0.001, 0.003], "y": [0.0, 0.0], "r": [0.001, 0.001], "solid_fraction": 0.5}
        with open(argv[-1], "w") as f:
            json.dump(doc, f)
        return sp.CompletedProcess(argv, 0, "", "")
    monkeypatch.setattr(packer.subprocess, "run", run)
    monkeypatch.setenv("SHPB_PACKINGS", str(tmp_path / "pk"))
    return packing, packer


def test_a_corrupt_packing_cache_is_made_again_with_ordinary_permissions(tmp_path, monkeypatch):
    from shpbkit.params import parse_assignments
    calls = []
    packing, packer = _fake_pack(tmp_path, monkeypatch, calls)
    p = parse_assignments(["specimen=packing", "specimen_resolution=49"])
    f = packing.path(p)
    os.makedirs(os.path.dirname(f))
    open(f, "w").write('{"x": [1, 2')                     # cut off while written by an old kit
    assert packer.make(p) == f and len(calls) == 1
    assert json.load(open(f))["spec"] == packing.spec(p)
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(os.stat(f).st_mode) == 0o666 & ~umask
    assert sorted(os.listdir(os.path.dirname(f))) == [os.path.basename(f)]
    assert packer.make(p) == f and len(calls) == 1        # a good cache is used as it is


def test_packer_temp_folders_of_killed_packers_are_removed_and_the_child_dies_with_its_parent(tmp_path):
    from shpbkit.engines import packer
    dead = tmp_path / "shpb-pack-999999999-abc"
    dead.mkdir()
    (dead / "spec.json").write_text("{}")
    mine = tmp_path / f"shpb-pack-{os.getpid()}-abc"
    mine.mkdir()
    assert packer.clean_stale_tmp(str(tmp_path)) == [dead.name] and mine.exists()
    sleeper = tmp_path / "sleep.py"
    sleeper.write_text("import os, sys, time\nopen(sys.argv[0] + '.pid', 'w').write(str(os.getpid()))\n"
                       "time.sleep(120)\n")
    code = ("import sys; from shpbkit import packing; packing.SCRIPT = sys.argv[1]\n"
            "from shpbkit.params import parse_assignments\nfrom shpbkit.engines import packer\n"
            "packer.make(parse_assignments(['specimen=packing', 'specimen_resolution=49']))\n")
    env = dict(os.environ, SHPB_PACKINGS=str(tmp_path / "pk"), TMPDIR=str(tmp_path),
               PYTHONPATH=os.path.dirname(SHPB))
    parent = subprocess.Popen([sys.executable, "-c", code, str(sleeper)], env=env, cwd=os.path.dirname(SHPB))
    pidfile = str(sleeper) + ".pid"
    for _ in range(300):
        if os.path.exists(pidfile) and open(pidfile).read():
            break
        time.sleep(0.1)
    child = int(open(pidfile).read())
    parent.kill()
    parent.wait()
    for _ in range(50):
        try:
            state = open(f"/proc/{child}/status").read().split("State:")[1].split()[0]
        except OSError:
            state = "gone"
        if state in ("gone", "Z"):
            break
        time.sleep(0.1)
    else:
        os.kill(child, 9)
        pytest.fail("pack.py outlived the process that started it")


# ------------------------------------------------------------------------------------------------
# item 10: work bounded before it runs
# ------------------------------------------------------------------------------------------------
def test_work_the_postprocessor_cannot_read_back_is_refused_before_running(tmp_path, monkeypatch):
    from shpbkit.model import check_work
    from shpbkit.params import parse_assignments
    one_line(shpb_in_time("run", "--set", "duration=1", "--out", tmp_path / "r.h5"), "duration", "not allowed",
             "4194304")
    table = tmp_path / "t.table"
    table.write_text("description duration\nlong 1\n")
    one_line(shpb_in_time("sweep", table, "--out", tmp_path / "sw"), "t.table:2", "duration")
    assert not (tmp_path / "sw").exists() and not (tmp_path / "r.h5").exists()
    note = check_work(parse_assignments(["bar_elements=2000"]))
    assert note and "large run" in note and "steps" in note
    assert check_work(parse_assignments([])) is None
    from postprocess.lab import tables
    from postprocess.lab.common import LabRecordError
    monkeypatch.setattr(tables, "MAX_ROWS", 100)
    with pytest.raises(LabRecordError, match="limit 'rows'"):
        tables.read_table(lab_csv(tmp_path / "lab.csv", n=500))
    monkeypatch.undo()
    monkeypatch.setenv("SHPB_MAX_SAMPLES", "400")       # rows the reader takes but summary would refuse
    with pytest.raises(LabRecordError, match="500 data rows"):
        tables.read_table(lab_csv(tmp_path / "lab2.csv", n=500))


# ------------------------------------------------------------------------------------------------
# items 11, 12, 15, 17: duplicate options, --seeds with --set seed, tracebacks, calibrate's writer
# ------------------------------------------------------------------------------------------------
def test_an_engine_option_given_twice_is_refused(tmp_path):
    r = shpb_in_time("run", "--engine-option", "mpi_ranks=1", "--engine-option", "mpi_ranks=2", "--out",
                     tmp_path / "r.h5")
    one_line(r, "mpi_ranks", "given twice", "not allowed")
    table = tmp_path / "t.table"
    table.write_text("description v0\na 5\n")
    one_line(shpb_in_time("sweep", table, "--out", tmp_path / "sw", "--engine-option", "mpi_ranks=1",
                          "--engine-option", "mpi_ranks=1"), "given twice")


def test_seeds_with_a_set_seed_is_refused(tmp_path):
    one_line(shpb_in_time("run", "--seeds", "2", "--set", "seed=5", "--out", tmp_path / "r.h5"), "seed=5",
             "--seeds 2", "not allowed")
    table = tmp_path / "t.table"
    table.write_text("description v0\na 5\n")
    one_line(shpb_in_time("sweep", table, "--out", tmp_path / "sw", "--seeds", "2", "--set", "seed=5"), "seed=5")
    assert os.listdir(tmp_path) == ["t.table"]


def test_former_tracebacks_are_one_line(tmp_path, chain):
    deep = "[" * 100000 + "]" * 100000
    sw = tmp_path / "sw"
    sw.mkdir()
    (sw / "sweep.json").write_text('{"runs": ' + deep + "}")
    one_line(shpb_in_time("report", sw, "--out", tmp_path / "rep"), "sweep.json")
    one_line(shpb_in_time("summary", "--window", "1e-300", chain), "--window 1e-300", "not allowed")
    one_line(shpb_in_time("bench", "--repeat", "0"), "--repeat 0", "not allowed")
    one_line(shpb_in_time("run", "--set", "bar_mass=1e-300", "--out", tmp_path / "r.h5"), "bar_mass")
    from shpbkit.params import DEFAULTS
    from shpbkit.sweep import reason_to_rerun
    p = copy_of(chain, tmp_path / "deep.h5")
    with h5py.File(p, "a") as f:
        f.attrs["engine_options"] = deep
    assert "not a valid result file" in reason_to_rerun(p, DEFAULTS, "yade")
    with h5py.File(p, "a") as f:
        f.attrs["params"] = '{"v0": ' + deep + "}"
    one_line(shpb_in_time("summary", p), "nested too deeply")


def test_calibrate_writes_ordinary_files_fsynced_and_leaves_no_temp_file(tmp_path, monkeypatch):
    import errno
    from shpbkit import calibrate
    f = tmp_path / "calibration.json"
    f.write_text("old\n")
    synced = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: synced.append(fd) or real(fd))
    calibrate.write_atomic(str(f), "new\n")
    umask = os.umask(0)
    os.umask(umask)
    assert f.read_text() == "new\n" and stat.S_IMODE(os.stat(f).st_mode) == 0o666 & ~umask and synced

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OSError):
        calibrate.write_atomic(str(f), "newer\n")
    assert f.read_text() == "new\n" and os.listdir(tmp_path) == ["calibration.json"]


def test_a_full_disk_while_caching_a_packing_leaves_nothing(tmp_path, monkeypatch):
    import errno
    from shpbkit.params import parse_assignments
    packing, packer = _fake_pack(tmp_path, monkeypatch, [])
    p = parse_assignments(["specimen=packing", "specimen_resolution=49"])

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OSError, match="No space left"):
        packer.make(p)
    assert os.listdir(os.path.dirname(packing.path(p))) == []
