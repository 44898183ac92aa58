"""./shpb sweep --scheduler: the runs of a table through a Dask distributed cluster give the local
pool's result files (provenance aside) and resume the same way; failures are reported per run with
their log; a bad scheduler address is one line, exit 2, nothing written; the default sweep opens no
listening socket and never imports Dask.

The cluster is the one docs/cluster.md tells a user to start (``dask scheduler``, ``dask worker
--nthreads 1 --nworkers 2``), every address on loopback, inside a private network namespace
(``unshare --map-root-user --net``, like the MPI path): nothing it opens is reachable from outside.
This file is also the helper that runs inside the namespace (``python3 tests/test_dask_executor.py
SPEC.json``): it starts the cluster, runs the sweep commands one after the other while watching
their listening sockets, and prints what it saw.
"""
import io
import json
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tests"))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from sockets import _listening_inodes, _sockets_of, _tree, in_private_netns, listeners_while_running  # noqa: E402

PY = "/usr/bin/python3"
SHPB = os.path.join(ROOT, "shpb")
SHORT_COLS = "bar_length bar_elements bar_mass striker_length duration"
SHORT_VALS = "0.5 50 1.2325 0.1 3e-4"         # a half-length bar set-up, 300 us of simulated time
ROWS = [("base", 5, "10e6"), ("v0=7", 7, "10e6"), ("sigma_r=2MPa", 5, "2e6")]


def short_table(path, rows):
    with open(path, "w") as f:
        f.write(f"description v0 sigma_r {SHORT_COLS}\n")
        for d, v, s in rows:
            f.write(f"{d} {v} {s} {SHORT_VALS}\n")
    return str(path)


# ------------------------------------------------------------------------------------------------
# the helper, inside the private network namespace
# ------------------------------------------------------------------------------------------------
def _listening_addresses(inodes):
    """Local address (host part, hex as in /proc/net) of each listening socket among ``inodes``."""
    out = []
    for name in ("tcp", "tcp6"):
        with open(f"/proc/net/{name}") as f:
            next(f)
            for line in f:
                parts = line.split()
                if parts[3] == "0A" and parts[9] in inodes:
                    out.append(parts[1].split(":")[0])
    return out


def _identity(path):
    try:
        st = os.stat(path)
    except OSError:
        return None
    return [st.st_ino, st.st_size, st.st_mtime_ns]


def _engines(pids):
    """The engine processes (shpbkit.engines.child) among the process trees of ``pids``."""
    found = []
    for pid in pids:
        for p in _tree(pid):
            try:
                if b"shpbkit.engines.child" in open(f"/proc/{p}/cmdline", "rb").read():
                    found.append(p)
            except OSError:
                pass
    return found


def _run_watched(argv, env, log, interrupt=None, cluster=()):
    """Run ``argv`` to its end, sampling the listening sockets of its process tree.  ``interrupt``:
    {"runs": folder, "running": n}: SIGTERM to it once n runs are under way there; then count the
    engine processes still alive under the cluster's processes ``cluster`` (waiting up to 20 s)."""
    with open(log, "w") as err:
        proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=err, env=env)
        seen, sent, engines, under_way = set(), False, None, {}
        while proc.poll() is None:
            seen |= _sockets_of(_tree(proc.pid)) & _listening_inodes()
            if interrupt and not sent and os.path.isdir(interrupt["runs"]) and \
                    sum(n.endswith(".running.log") for n in os.listdir(interrupt["runs"])) >= interrupt["running"]:
                time.sleep(0.5)
                engines = len(_engines(cluster))
                runs = interrupt["runs"]
                under_way = {n[:-12]: _identity(os.path.join(runs, n[:-12] + ".h5")) for n in os.listdir(runs)
                             if n.endswith(".running.log") and os.path.exists(os.path.join(runs, n[:-12] + ".h5"))}
                proc.terminate()
                sent = True
            time.sleep(0.02)
    out = {"rc": proc.returncode, "listening": len(seen), "stderr": open(log).read()}
    if interrupt:
        out["engines_at_signal"] = engines
        deadline = time.time() + 20
        while _engines(cluster) and time.time() < deadline:
            time.sleep(0.1)
        out["engines_left"] = len(_engines(cluster))
        out["under_way"] = sorted(under_way)
        out["replaced_after_signal"] = [k for k, v in under_way.items()
                                        if _identity(os.path.join(interrupt["runs"], k + ".h5")) != v]
    return out


def helper(spec):
    """Start a scheduler and 2 workers (1 thread each) on loopback, run spec["commands"] with
    "{scheduler}" replaced by the scheduler's address, stop the cluster.  Returns a dict."""
    work = spec["work"]
    env = dict(os.environ, PYTHONPATH=ROOT, **spec.get("worker_env", {}))
    sched_file = os.path.join(work, "scheduler.json")
    logs = [open(os.path.join(work, n), "w") for n in ("scheduler.log", "workers.log")]
    procs = [subprocess.Popen(["dask", "scheduler", "--host", "127.0.0.1", "--port", "0", "--dashboard-address",
                               "127.0.0.1:0", "--scheduler-file", sched_file], stdout=logs[0], stderr=logs[0],
                              cwd=work, env=env)]
    result = {"commands": []}
    try:
        deadline = time.time() + 60
        while not os.path.exists(sched_file) and time.time() < deadline:
            time.sleep(0.1)
        time.sleep(0.2)
        address = json.load(open(sched_file))["address"]
        procs.append(subprocess.Popen(["dask", "worker", address, "--nthreads", "1", "--nworkers", "2", "--host",
                                       "127.0.0.1", "--dashboard-address", "127.0.0.1:0"], stdout=logs[1],
                                      stderr=logs[1], cwd=work, env=env))
        from distributed import Client
        with Client(address, timeout=30) as c:
            c.wait_for_workers(2, timeout=60)
        # positive control: the detector sees the cluster's own listening sockets, all on loopback
        cluster = set()
        for p in procs:
            cluster |= _sockets_of(_tree(p.pid)) & _listening_inodes()
        result["cluster_listening"] = _listening_addresses(cluster)
        result["scheduler"] = address
        for i, cmd in enumerate(spec["commands"]):
            if isinstance(cmd, dict):
                cmd, interrupt = cmd["argv"], cmd["interrupt"]
            else:
                interrupt = None
            argv = [a.replace("{scheduler}", address) for a in cmd]
            result["commands"].append(_run_watched(argv, dict(os.environ), os.path.join(work, f"cmd{i}.log"),
                                                   interrupt, [p.pid for p in procs]))
    finally:
        for p in reversed(procs):
            p.terminate()
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for f in logs:
            f.close()
    return result


if __name__ == "__main__":
    print("RESULT " + json.dumps(helper(json.load(open(sys.argv[1])))), flush=True)
    sys.exit(0)


# ------------------------------------------------------------------------------------------------
# the tests
# ------------------------------------------------------------------------------------------------
import h5py  # noqa: E402
import pytest  # noqa: E402

from postprocess.schema import VOLATILE_ATTRS, compare_files  # noqa: E402
from shpbkit import sweep as SW  # noqa: E402
from shpbkit.table import read_table  # noqa: E402

pytestmark = pytest.mark.engine
# provenance that differs between two runs of the same row (not data); kit_version: other commits may
# land in this shared checkout between the two sweeps
IGNORE = tuple(VOLATILE_ATTRS) + ("kit_version",)
# the summary's columns that are provenance, not results
ROW_PROVENANCE = ("status", "run_wall_s", "result", "log")


def in_cluster(spec, tmp_path):
    spec_file = tmp_path / "spec.json"
    spec_file.write_text(json.dumps(spec))
    p = subprocess.run(in_private_netns([PY, os.path.abspath(__file__), str(spec_file)]), capture_output=True,
                       text=True, timeout=240)
    line = [x for x in p.stdout.splitlines() if x.startswith("RESULT ")]
    assert line, (p.stdout[-3000:], p.stderr[-3000:])
    return json.loads(line[-1][7:])


@pytest.fixture(scope="module")
def local(tmp_path_factory, yade_available):
    """The table through the default executor (the local pool), watched for listening sockets, in a
    process that says whether it imported Dask."""
    tmp = tmp_path_factory.mktemp("local")
    table = short_table(tmp / "t.table", ROWS)
    out = tmp / "local"
    code = ("import sys; sys.path.insert(0, %r)\n"
            "from shpbkit.cli import main\n"
            "rc = main(['sweep', %r, '--out', %r, '--jobs', '2', '--no-figures', '--quiet'])\n"
            "sys.exit(rc if rc else (7 if [m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')]"
            " else 0))\n") % (ROOT, table, str(out))
    seen, rc = listeners_while_running([PY, "-c", code])
    return {"table": table, "out": out, "seen": seen, "rc": rc}


def test_default_sweep_opens_no_listening_socket_and_never_imports_dask(local):
    assert local["rc"] == 0         # 7: Dask was imported; else the sweep failed
    assert local["seen"] == set()
    assert len([n for n in os.listdir(local["out"] / "runs") if n.endswith(".h5")]) == len(ROWS)


def test_a_dask_cluster_gives_the_local_pools_files_resumes_and_reports_failures(local, tmp_path):
    wrapper = tmp_path / "engine-python"
    wrapper.write_text("#!/bin/sh\n# fails the row described fail-me, runs the others\n"
                       "read -r job\n"   # the job: one JSON line on stdin (shpbkit/engines/messages.py)
                       "case \"$job\" in *fail-me*) echo 'ERROR: injected engine failure'; exit 3;; esac\n"
                       f"printf '%s\\n' \"$job\" | exec {PY} \"$@\"\n")
    wrapper.chmod(0o755)
    table = short_table(tmp_path / "t.table", ROWS + [("fail-me", 6, "10e6")])
    out = tmp_path / "dask"
    keys = {j.description: SW.run_key(j.params, "yade") for j in read_table(table)}
    gone = out / "runs" / (keys["v0=7"] + ".h5")
    sweep = [SHPB, "sweep", table, "--out", str(out), "--scheduler", "{scheduler}", "--no-figures"]
    spec = {"work": str(tmp_path), "worker_env": {"SHPB_ENGINE_PYTHON": str(wrapper)},
            "commands": [sweep, ["rm", str(gone)], sweep,
                         {"argv": sweep + ["--force"], "interrupt": {"runs": str(out / "runs"), "running": 2}}]}
    res = in_cluster(spec, tmp_path)
    first, _, again, stopped = res["commands"]

    # positive control: the detector sees the scheduler's and the workers' sockets (on loopback only)
    assert len(res["cluster_listening"]) >= 3 and set(res["cluster_listening"]) == {"0100007F"}, res
    # the sweep command itself listens on nothing
    assert first["listening"] == 0 and again["listening"] == 0

    # the failing row: reported with its log, the others ran
    assert first["rc"] == 1, first["stderr"][-3000:]
    assert "FAILED line 5 (fail-me)" in first["stderr"] and "injected engine failure" in first["stderr"]
    assert "on the Dask cluster at tcp://127.0.0.1:" in first["stderr"]
    log = out / "runs" / (keys["fail-me"] + ".failed.log")
    assert "injected engine failure" in log.read_text() and str(log) in first["stderr"]
    assert not (out / "runs" / (keys["fail-me"] + ".h5")).exists()

    # the same result files as the local pool, provenance aside
    for d, _, _ in ROWS:
        a, b = local["out"] / "runs" / (keys[d] + ".h5"), out / "runs" / (keys[d] + ".h5")
        assert compare_files(str(a), str(b), ignore_attrs=IGNORE) == [], d
        with h5py.File(b, "r") as f:
            assert f.attrs["command"].startswith("shpb sweep ")    # the sweep's command, not the worker's
    # resume through the cluster: the removed run runs again, the finished ones are skipped (unless a
    # commit landed in this checkout in between: then the sweep says so for each)
    err = again["stderr"]
    assert again["rc"] == 1, err[-3000:]
    assert "done line 3 (v0=7)" in err
    doc = json.load(open(out / "sweep.json"))
    st = {r["description"]: r["status"] for r in doc["runs"]}
    assert st["v0=7"] == "ran" and st["fail-me"] == "failed"
    for d in ("base", "sigma_r=2MPa"):
        assert st[d] == "skipped" or f"({d}) runs again" in err and "made by kit" in err, (d, err[-3000:])
    assert compare_files(str(local["out"] / "runs" / gone.name), str(gone), ignore_attrs=IGNORE) == []

    # SIGTERM to a sweep (--force) while runs are under way on the workers: it stops their engine
    # processes there (a run under way does not go on to replace its old result), and every result
    # in the folder is still a finished one
    assert stopped["rc"] == 130 and "interrupted" in stopped["stderr"], stopped["stderr"][-3000:]
    assert stopped["engines_at_signal"] >= 1 and stopped["engines_left"] == 0   # (the control: there were some)
    # the runs under way were stopped, not left to finish: their old results were not replaced
    assert stopped["under_way"] and stopped["replaced_after_signal"] == [], stopped
    params = {SW.run_key(j.params, "yade"): j.params for j in read_table(table)}
    done = [n for n in os.listdir(out / "runs") if n.endswith(".h5") and not n.startswith(".")]
    assert sorted(done) == sorted(keys[d] + ".h5" for d, _, _ in ROWS)
    for n in done:
        assert SW.reason_to_rerun(str(out / "runs" / n), params[n[:-3]], "yade") is None, n

    # the same summary rows from both folders, summarised now by the same postprocessor (other work
    # may change it in this shared checkout while the test runs); nothing runs again
    three = short_table(tmp_path / "three.table", ROWS)
    docs = [SW.sweep(three, str(d), jobs=1, quiet=True, figures=False, stream=io.StringIO())
            for d in (local["out"], out)]
    rows = {r["key"]: r for r in docs[1]["runs"]}
    assert len(rows) == len(ROWS)
    for r in docs[0]["runs"]:
        assert {k: v for k, v in rows[r["key"]].items() if k not in ROW_PROVENANCE} == \
               {k: v for k, v in r.items() if k not in ROW_PROVENANCE}, r["description"]


@pytest.mark.parametrize("address, why", [
    ("localhost:8786", "is not allowed: expected a Dask scheduler's address tcp://HOST:PORT"),
    ("tcp://127.0.0.1:99999", "is not allowed"),
    ("tcp://127.0.0.1:9", "cannot connect to a Dask scheduler there"),
])
def test_a_bad_scheduler_address_is_one_line_exit_2_and_nothing_written(tmp_path, address, why):
    table = short_table(tmp_path / "t.table", ROWS[:1])
    out = tmp_path / "sweep"
    # in a private network namespace: nothing can answer on any port there
    p = subprocess.run(in_private_netns([SHPB, "sweep", table, "--out", str(out), "--scheduler", address]),
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr[-3000:]
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and address in lines[0] and why in lines[0], p.stderr
    assert not out.exists()


def test_a_task_carries_the_complete_parameters_and_engine_options(tmp_path):
    """What the client sends is plain data from which the worker rebuilds exactly the run's
    parameters (defaults, --set, --seeds included) and engine options."""
    from shpbkit.engines import EngineOptions, parse_options
    from shpbkit.executors import task_job
    from shpbkit.params import parse_assignments, parse_params
    table = short_table(tmp_path / "t.table", ROWS[:2])
    options = parse_options(["drop_bond_shear=1"])
    runs = SW.plan(table, str(tmp_path / "out"), "liggghts", base=parse_assignments(["mu=0.5"]), seeds=2,
                   options=options)
    assert len(runs) == 4
    for r in runs:
        job = task_job(r, "liggghts", options, str(tmp_path / "x.log"), "shpb sweep t.table", "tok", "abc")
        assert json.loads(json.dumps(job)) == job
        assert parse_params(job["params"]) == r.params and r.params.mu == 0.5 and r.params.seed in (1, 2)
        assert EngineOptions.from_dict(job["options"]) == options
        assert (job["result"], job["description"], job["key"]) == (r.result, r.description, r.key)
