"""Fuzzing with hypothesis: valid result files and parameter tables, mutated at random (attributes,
datasets replaced by others of random shape, type or declared size, deletions, truncation, flipped
bytes; table text, bytes and values).  For every case: status 0 or 2 (never an exception leaving
the command: that is a traceback for the user), no file written outside the output folder, and
the memory the case allocates (tracemalloc, numpy included) below ``MEMORY_BOUND``.

The counts of cases run are printed at the end of each test (``pytest -s``) and recorded in
docs/robustness.md."""
import contextlib
import io
import json
import os
import shutil
import tracemalloc

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import synthetic as syn

pytestmark = pytest.mark.heavy   # thousands of generated inputs: the full tier, not make test-fast
from postprocess import schema
from postprocess.cli import main as post_main

MEMORY_BOUND = 256 * 2 ** 20     # bytes allocated at the peak of one case
SETTINGS = dict(deadline=None, derandomize=True, suppress_health_check=list(HealthCheck), database=None)
COUNT = {"files": 0, "reports": 0, "tables": 0}


@pytest.fixture(scope="module")
def base_file(tmp_path_factory):
    p = str(tmp_path_factory.mktemp("fuzzbase") / "base.h5")
    syn.chain_file(p, duration=300e-6)
    return p


# ------------------------------------------------------------------------------------------------
# mutations of a result file
# ------------------------------------------------------------------------------------------------
NAMES = sorted(schema.SHAPES) + ["junk/x", "geometry", "snapshots", "energy", "failures", "bars"]
ATTRS = {"": list(schema.REQUIRED_ATTRS) + ["data_sha256", "junk"],
         "geometry": list(schema.ATTR_UNITS["geometry"]) + ["units"],
         "run": list(schema.ATTR_UNITS["run"])}
values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-2 ** 40, 2 ** 40), st.text(max_size=30),
    st.sampled_from(["1", "0", "lattice", "$x^$", "../../x", "null", "[]", "{}", '{"v0": "a"}', '{"v0": [1]}',
                     '{"v0": 5, "specimen": "$\\\\frac{$"}', "nan"]))
shape_dims = st.one_of(st.integers(0, 12), st.sampled_from([1, 2, 41, 84, 251, 3001, 2 ** 31, 2 ** 40]))
mutation = st.one_of(
    st.tuples(st.just("attr"), st.sampled_from(sorted(ATTRS)), st.data(), values),
    st.tuples(st.just("dataset"), st.sampled_from(NAMES), st.lists(shape_dims, min_size=0, max_size=3),
              st.sampled_from(["f8", "i4", "u1", "S4", "f4"]), st.sampled_from(["zeros", "nan", "random", "unfilled"])),
    st.tuples(st.just("delete"), st.sampled_from(NAMES)),
    st.tuples(st.just("truncate"), st.floats(0.0, 1.0)),
    st.tuples(st.just("flip"), st.floats(0.0, 1.0), st.integers(0, 255)),
)


def apply(path, muts):
    byte_ops = []
    with h5py.File(path, "a") as f:
        for m in muts:
            kind = m[0]
            if kind == "attr":
                _, group, data, v = m
                name = data.draw(st.sampled_from(ATTRS[group]))
                obj = f if group == "" else (f[group] if group in f else f.require_group(group))
                try:
                    obj.attrs[name] = v
                except KeyError:       # h5py cannot overwrite some attributes of track_order files
                    pass
            elif kind == "dataset":
                _, name, shape, dtype, fill = m
                if name in f:
                    del f[name]
                shape = tuple(shape)
                size = int(np.prod(shape, dtype=np.float64))
                if fill == "unfilled" or size > 10 ** 6:
                    if shape == () or any(d == 0 for d in shape):
                        f.create_dataset(name, shape=shape, dtype=dtype)
                    else:
                        chunks = tuple(max(1, min(d, 64)) for d in shape)
                        f.create_dataset(name, shape=shape, dtype=dtype, chunks=chunks, compression="gzip")
                else:
                    rng = np.random.default_rng(size)
                    if dtype == "S4":
                        data = np.full(shape, b"ab")
                    elif fill == "nan" and dtype.startswith("f"):
                        data = np.full(shape, np.nan, dtype)
                    elif fill == "random":
                        data = (rng.standard_normal(shape) * 1e3).astype(dtype)
                    else:
                        data = np.zeros(shape, dtype)
                    f.create_dataset(name, data=data)
            elif kind == "delete":
                if m[1] in f:
                    del f[m[1]]
            else:
                byte_ops.append(m)
    for m in byte_ops:
        data = bytearray(open(path, "rb").read())
        if m[0] == "truncate":
            data = data[:int(m[1] * len(data))]
        elif data:
            data[min(len(data) - 1, int(m[1] * len(data)))] = m[2]
        open(path, "wb").write(bytes(data))


def files_under(root):
    out = set()
    for r, _, names in os.walk(root):
        out |= {os.path.relpath(os.path.join(r, n), root) for n in names}
    return out


def run_case(root, argv):
    """One command in this process, as ./shpb would run it: (status, peak bytes allocated)."""
    cwd = os.getcwd()
    os.chdir(root)
    tracemalloc.start()
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()) as err:
            rc = post_main(argv)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
        os.chdir(cwd)
    assert rc in (0, 2), (argv, rc, err.getvalue())
    if rc == 2:
        lines = err.getvalue().strip().splitlines()
        assert len(lines) == 1 and "error" in lines[0], err.getvalue()
    return rc, peak


def check_case(tmp, base, muts, commands):
    root = os.path.join(tmp, "case")
    shutil.rmtree(root, ignore_errors=True)
    os.makedirs(root)
    path = os.path.join(root, "in.h5")
    shutil.copyfile(base, path)
    apply(path, muts)
    for argv in commands(path, os.path.join(root, "out")):
        rc, peak = run_case(root, argv)
        assert peak < MEMORY_BOUND, (argv, muts, peak)
        stray = {f for f in files_under(root) if f != "in.h5" and not f.startswith("out" + os.sep)}
        assert not stray, (argv, muts, stray)
        out = os.path.join(root, "out")
        if rc == 2 and os.path.isdir(out):
            assert files_under(out) == set(), (argv, "a failed command left files", files_under(out))
        shutil.rmtree(out, ignore_errors=True)


@settings(max_examples=300, **SETTINGS)
@given(muts=st.lists(mutation, min_size=1, max_size=3))
def test_fuzz_result_files_summary_and_export(tmp_path_factory, base_file, muts):
    COUNT["files"] += 1
    tmp = str(tmp_path_factory.getbasetemp() / "fuzz-files")
    check_case(tmp, base_file, muts, lambda p, out: [["summary", p], ["export", p, "--out", out, "--csv"]])


@settings(max_examples=15, **SETTINGS)
@given(muts=st.lists(mutation, min_size=1, max_size=2))
def test_fuzz_result_files_report(tmp_path_factory, base_file, muts):
    COUNT["reports"] += 1
    tmp = str(tmp_path_factory.getbasetemp() / "fuzz-report")
    check_case(tmp, base_file, muts, lambda p, out: [["report", p, "--out", out, "--no-animation"]])


# ------------------------------------------------------------------------------------------------
# mutations of a parameter table (validated by the sweep's planner: nothing runs)
# ------------------------------------------------------------------------------------------------
TOKENS = ["5", "10e6", "-5", "1e999", "nan", "'lattice'", "lattice", "*", "'a b'", "\"x", "0", "0.3", "8", "2",
          "7.5", "[1]", "{}", "True", "'$x$'", "=cmd", "'..'", "1e-300", "100", "24", "0.5"]
COLUMNS = ["description", "v0", "sigma_r", "mu", "n", "lam", "bar_elements", "specimen", "dt", "ks_kn", "seed",
           "!ENV", "out", "bogus", "v0"]
table_text = st.one_of(
    st.builds(lambda cols, rows: " ".join(cols) + "\n" + "\n".join(" ".join(r) for r in rows) + "\n",
              st.lists(st.sampled_from(COLUMNS), min_size=1, max_size=4),
              st.lists(st.lists(st.sampled_from(TOKENS), min_size=0, max_size=5), min_size=0, max_size=4)),
    st.text(max_size=200),
).map(lambda s: s.encode("utf-8", "surrogatepass"))
table_bytes = st.one_of(table_text, st.binary(max_size=300))


@settings(max_examples=400, **SETTINGS)
@given(data=table_bytes)
def test_fuzz_tables(tmp_path_factory, data):
    """The planner on a mutated table: a plan or a KitError (one line, exit 2 in ./shpb), nothing
    written, memory bounded."""
    from shpbkit.errors import KitError
    from shpbkit.sweep import plan
    COUNT["tables"] += 1
    root = str(tmp_path_factory.getbasetemp() / "fuzz-tables")
    shutil.rmtree(root, ignore_errors=True)
    os.makedirs(root)
    t = os.path.join(root, "t.table")
    with open(t, "wb") as fh:
        fh.write(data)
    tracemalloc.start()
    try:
        try:
            runs = plan(t, os.path.join(root, "out"))
            assert runs and all(r.key for r in runs)
        except KitError as e:
            assert "\n" not in str(e).strip(), str(e)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < MEMORY_BOUND
    assert files_under(root) == {"t.table"}


# ------------------------------------------------------------------------------------------------
# round two (issue 20): HDF5 data stored elsewhere, xlsx workbooks, engine options, special files
# ------------------------------------------------------------------------------------------------
COUNT.update({"foreign": 0, "xlsx": 0, "options": 0, "special": 0})
foreign = st.tuples(st.sampled_from(["extlink", "external", "external-fifo", "virtual", "softlink"]),
                    st.sampled_from(sorted(schema.SHAPES) + ["junk/x"]))


def apply_foreign(path, ops, root):
    secret = os.path.join(root, "secret.bin")
    with open(secret, "wb") as fh:
        fh.write(os.urandom(4096))
    pipe = os.path.join(root, "pipe")
    if not os.path.exists(pipe):
        os.mkfifo(pipe)
    other = os.path.join(root, "other.h5")
    with h5py.File(other, "w") as o:
        o["x"] = np.zeros(64)
    with h5py.File(path, "a") as f:
        for kind, name in ops:
            n = f[name].shape[0] if name in f and f[name].shape else 64
            if name in f:
                del f[name]
            if kind == "extlink":
                f[name] = h5py.ExternalLink(other, "/x")
            elif kind == "softlink":
                f[name] = h5py.SoftLink("/time")
            elif kind in ("external", "external-fifo"):
                f.create_dataset(name, shape=(n,), dtype="u1",
                                 external=[(secret if kind == "external" else pipe, 0, n)])
            else:
                lay = h5py.VirtualLayout(shape=(64,), dtype="f8")
                lay[:] = h5py.VirtualSource(other, "x", shape=(64,))
                f.create_virtual_dataset(name, lay)


@settings(max_examples=80, **SETTINGS)
@given(ops=st.lists(foreign, min_size=1, max_size=2), muts=st.lists(mutation, min_size=0, max_size=1))
def test_fuzz_foreign_storage(tmp_path_factory, base_file, ops, muts):
    """External links, external storage (a file, a FIFO), virtual datasets and soft links: refused or
    read (soft links point inside the file), never followed out of it, never a hang."""
    COUNT["foreign"] += 1
    tmp = str(tmp_path_factory.getbasetemp() / "fuzz-foreign")
    root = os.path.join(tmp, "case")
    shutil.rmtree(root, ignore_errors=True)
    os.makedirs(root)
    path = os.path.join(root, "in.h5")
    shutil.copyfile(base_file, path)
    apply(path, muts)
    try:
        apply_foreign(path, ops, root)
    except (OSError, KeyError, ValueError, TypeError):
        return                               # the mutated file cannot take these links
    for argv in (["summary", path], ["export", path, "--out", os.path.join(root, "out"), "--csv"]):
        rc, peak = run_case(root, argv)
        assert peak < MEMORY_BOUND
        final = dict((name, k) for k, name in ops)          # the last link made at a name is the one there
        if any(k != "softlink" for k in final.values()):
            assert rc == 2, (argv, ops)
        out = os.path.join(root, "out")
        if os.path.isdir(out):
            assert rc == 0 or files_under(out) == set()
            for f in files_under(out):
                assert b"secret" not in open(os.path.join(out, f), "rb").read()
        shutil.rmtree(out, ignore_errors=True)


def _workbook_bytes():
    import openpyxl
    wb = openpyxl.Workbook()
    ws = wb.active
    ws.append(["time", "incident", "transmitted"])
    for i in range(60):
        ws.append([i * 1e-7, -5e-4 if 10 < i < 30 else 0.0, -2e-4 if 15 < i < 35 else 0.0])
    ws["E1"] = "operator"
    ws["F1"] = "lab"
    buf = io.BytesIO()
    wb.save(buf)
    return buf.getvalue()


XLSX_SNIPPETS = [b'<dimension ref="A1:XFD1048576"/>', b'<row r="1048576"/>', b'<row r="99999999"/>',
                 b'<c r="XFD1"><v>1</v></c>', b'<c r="A2" t="s"><v>999999</v></c>', b"<!DOCTYPE x>",
                 b'<!ENTITY a "b">', b"&a;", b'<c r="A3" t="inlineStr"><is><t>x</t></is></c>', b"<row>",
                 b"</row>", b"<c><v>nan</v></c>", b"<c><v>1e999</v></c>", b'<row r="x"/>', b"\x00", b"\xff\xfe",
                 b'<c r="ZZZZ1"><v>1</v></c>', b"<v>", b"]]>", b"<![CDATA[1]]>"]
xlsx_mutation = st.one_of(
    st.tuples(st.just("insert"), st.sampled_from(["xl/worksheets/sheet1.xml", "xl/workbook.xml",
                                                  "xl/sharedStrings.xml", "[Content_Types].xml"]),
              st.floats(0.0, 1.0), st.sampled_from(XLSX_SNIPPETS)),
    st.tuples(st.just("truncate"), st.floats(0.0, 1.0)),
    st.tuples(st.just("flip"), st.floats(0.0, 1.0), st.integers(0, 255)),
    st.tuples(st.just("delete"), st.sampled_from(["xl/worksheets/sheet1.xml", "xl/workbook.xml",
                                                  "xl/_rels/workbook.xml.rels", "[Content_Types].xml"])))


def mutate_xlsx(data, muts):
    import zipfile
    for m in muts:
        if m[0] in ("insert", "delete"):
            try:
                src = zipfile.ZipFile(io.BytesIO(data))
                buf = io.BytesIO()
                with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
                    names = src.namelist()
                    for n in names:
                        part = src.read(n)
                        if n == m[1] and m[0] == "delete":
                            continue
                        if n == m[1]:
                            k = int(m[2] * len(part))
                            part = part[:k] + m[3] + part[k:]
                        z.writestr(n, part)
                    if m[0] == "insert" and m[1] not in names:
                        z.writestr(m[1], m[3])
                data = buf.getvalue()
            except Exception:  # noqa: BLE001 - cut or flipped before: its parts cannot be edited
                continue
        elif m[0] == "truncate":
            data = data[:int(m[1] * len(data))]
        else:
            b = bytearray(data)
            if b:
                b[min(len(b) - 1, int(m[1] * len(b)))] = m[2]
            data = bytes(b)
    return data


@settings(max_examples=150, **SETTINGS)
@given(muts=st.lists(xlsx_mutation, min_size=1, max_size=3))
def test_fuzz_xlsx(tmp_path_factory, muts):
    """A mutated workbook to the lab reader (postprocess.lab.tables.read_table): a Table or one
    LabRecordError line, memory bounded."""
    from postprocess.lab.common import LabRecordError
    from postprocess.lab.tables import read_table
    COUNT["xlsx"] += 1
    root = str(tmp_path_factory.getbasetemp() / "fuzz-xlsx")
    shutil.rmtree(root, ignore_errors=True)
    os.makedirs(root)
    p = os.path.join(root, "in.xlsx")
    with open(p, "wb") as fh:
        fh.write(mutate_xlsx(_workbook_bytes(), muts))
    tracemalloc.start()
    try:
        try:
            t = read_table(p)
            assert t.ncols >= 1
        except LabRecordError as e:
            assert "\n" not in str(e).strip(), str(e)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < MEMORY_BOUND


OPTION_KEYS = ["mpi_ranks", "drop_bond_shear", "face_radius", "bogus", "", " mpi_ranks", "mpi_ranks ", "=", "k=v"]
OPTION_VALUES = ["1", "2", "0", "-1", "64", "65", "1e999", "nan", "inf", "true", "x", "", "[1]", "{}",
                 "[" * 50, "1" * 400, "0.5", "1e-300"]


@settings(max_examples=300, **SETTINGS)
@given(items=st.lists(st.one_of(st.builds(lambda k, v: f"{k}={v}", st.sampled_from(OPTION_KEYS),
                                          st.sampled_from(OPTION_VALUES)),
                                st.text(max_size=20)), min_size=0, max_size=4),
       engine=st.sampled_from(["yade", "liggghts"]))
def test_fuzz_engine_options(items, engine):
    """--engine-option lists (duplicates included): options, or one KitError line; and what the
    engine accepts is checked by it before anything runs."""
    from shpbkit.engines import get_engine, parse_options
    from shpbkit.errors import KitError
    from shpbkit.params import DEFAULTS
    COUNT["options"] += 1
    try:
        opts = parse_options(items)
        get_engine(engine).check(DEFAULTS, opts)
    except KitError as e:
        assert "\n" not in str(e).strip() and "not allowed" in str(e), str(e)
    keys = [i.split("=", 1)[0].strip() for i in items if "=" in i]
    if len(keys) != len(set(keys)):
        with pytest.raises(KitError):
            parse_options(items)


SPECIAL = ["fifo", "node", "folder", "link-to-node", "missing"]
ROLES = ["summary", "export-in", "export-out-file", "import-table", "import-meta", "import-out", "sweep-table",
         "report-in"]


@settings(max_examples=40, **SETTINGS)
@given(kind=st.sampled_from(SPECIAL), role=st.sampled_from(ROLES))
def test_fuzz_special_files(tmp_path_factory, base_file, kind, role):
    """A FIFO, a character node (our own, in the case folder), a folder, a link to a node or a
    missing file at each input and output of the commands: one line, status 2, never a hang, the
    special file left as it was."""
    import stat as _stat
    from shpbkit.errors import KitError
    from shpbkit.sweep import plan
    COUNT["special"] += 1
    root = str(tmp_path_factory.getbasetemp() / "fuzz-special")
    shutil.rmtree(root, ignore_errors=True)
    os.makedirs(root)
    sp = os.path.join(root, "special")
    if kind == "fifo":
        os.mkfifo(sp)
    elif kind in ("node", "link-to-node"):
        os.mknod(sp if kind == "node" else sp + ".node", 0o666 | _stat.S_IFCHR, os.makedev(1, 3))
        if kind == "link-to-node":
            os.symlink(sp + ".node", sp)
    elif kind == "folder":
        os.mkdir(sp)
    before = os.lstat(sp).st_mode if os.path.lexists(sp) else None
    lab = os.path.join(root, "lab.csv")
    t = np.arange(2000) * 1e-7
    eps = np.where((t > 2e-5) & (t < 1e-4), -5e-4, 0.0)
    np.savetxt(lab, np.c_[t, eps, 0.5 * eps], delimiter=",", header="time,incident,transmitted", comments="")
    labargs = ["--bar-E", "200e9", "--bar-diameter", "0.02", "--bar-density", "7800", "--incident-gauge-to-face",
               "0.5", "--transmitted-gauge-to-face", "0.5", "--specimen-length", "0.02", "--specimen-diameter",
               "0.02", "--no-baseline"]
    out = os.path.join(root, "out")
    if role == "export-out-file":
        os.makedirs(out)
        target = os.path.join(out, "timeseries.csv")
        os.replace(sp, target) if os.path.lexists(sp) else None
        sp = target
    argv = {"summary": ["summary", sp], "export-in": ["export", sp, "--out", out, "--csv"],
            "export-out-file": ["export", base_file, "--out", out, "--csv"],
            "import-table": ["import-lab", sp, "--out", os.path.join(root, "l.h5")] + labargs,
            "import-meta": ["import-lab", lab, "--meta", sp, "--out", os.path.join(root, "l.h5")] + labargs,
            "import-out": ["import-lab", lab, "--out", sp] + labargs,
            "report-in": ["report", sp, "--out", out, "--no-animation"], "sweep-table": None}[role]
    if argv is None:
        try:
            plan(sp, out)
            assert False, "a plan from a special file"
        except KitError as e:
            assert "\n" not in str(e)
    else:
        rc, _ = run_case(root, argv)
        if not (kind == "folder" and role in ("report-in", "export-out-file")) and \
                not (kind == "missing" and role in ("import-out", "export-out-file")):
            assert rc == 2, (kind, role)
    if before is not None:
        assert os.lstat(sp).st_mode == before, (kind, role)


def test_fuzz_counts():
    """Runs last in this file: the counts of cases (recorded in docs/robustness.md)."""
    print(f"\nfuzz cases: {json.dumps(COUNT)}")
    assert COUNT["files"] >= 300 and COUNT["reports"] >= 15 and COUNT["tables"] >= 400
    assert COUNT["foreign"] >= 80 and COUNT["xlsx"] >= 150 and COUNT["options"] >= 300 and COUNT["special"] >= 40
