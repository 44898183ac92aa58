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


def test_fuzz_counts():
    """Runs last in this file: the counts of cases (recorded in docs/robustness.md)."""
    print(f"\nfuzz cases: {json.dumps(COUNT)}")
    assert COUNT["files"] >= 300 and COUNT["reports"] >= 15 and COUNT["tables"] >= 400
