"""Every example of ./shpb import-lab --help and of docs/lab-format.md runs as printed.

The examples are written to be run from the kit's folder with the shared data beside it
(../shared/data/lab).  Each one runs in a scratch copy of that layout — the checkout's shpb,
examples/ and postprocess/ linked into a temporary kit folder, ../shared linked beside it — so
the files the examples write land there, not in the checkout.  A missing record is a failure.
"""
import os
import re
import subprocess

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED = os.environ.get("SHPB_SHARED_DIR") or os.path.join(os.path.dirname(ROOT), "shared")  # elsewhere (a worktree): SHPB_SHARED_DIR
DOC = os.path.join(ROOT, "docs", "lab-format.md")


def doc_blocks():
    text = open(DOC, encoding="utf-8").read()
    return re.findall(r"```sh\n(.*?)```", text, re.S)


def help_examples():
    r = subprocess.run([os.path.join(ROOT, "shpb"), "import-lab", "--help"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    m = re.search(r"\nexamples[^\n]*:\n(.*?)\n\S", r.stdout, re.S)
    assert m, r.stdout
    return "\n".join(ln[2:] if ln.startswith("  ") else ln for ln in m.group(1).splitlines())


@pytest.fixture
def kit(tmp_path):
    assert os.path.isdir(os.path.join(SHARED, "data", "lab", "hoppybar-pmma13")), \
        f"the shared lab data are missing beside the checkout: {SHARED}"
    k = tmp_path / "work" / "kit"
    k.mkdir(parents=True)
    for name in ("shpb", "examples", "postprocess", "shpbkit"):
        os.symlink(os.path.join(ROOT, name), k / name)
    os.symlink(SHARED, tmp_path / "work" / "shared")
    return k


def run_script(script, cwd, tmp_path):
    env = dict(os.environ, SHPB_CACHE_DIR=str(tmp_path / "cache"), PYTHONPATH=str(cwd))
    r = subprocess.run(["sh", "-e", "-c", script], cwd=cwd, capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, f"example failed ({r.returncode}):\n{script}\n--- stderr:\n{r.stderr[-3000:]}"
    return r


def test_docs_show_the_new_users_two_commands():
    blocks = "\n".join(doc_blocks())
    assert re.search(r"import-lab examples/lab/scope_volts\.csv[^\n]*\\\n[^\n]*--sample-interval", blocks)
    assert re.search(r"import-lab examples/lab/scope_record\.xlsx", blocks)
    assert "../shared/data/lab" in blocks and "/work/" not in open(DOC, encoding="utf-8").read()


@pytest.mark.parametrize("i", range(len(doc_blocks())))
def test_every_docs_example_runs_as_printed(kit, tmp_path, i):
    script = doc_blocks()[i]
    run_script(script, kit, tmp_path)
    for out in re.findall(r"--out (\S+\.h5)", script):
        assert (kit / out).is_file(), out
        assert not os.path.exists(os.path.join(ROOT, out)) or os.path.getmtime(os.path.join(ROOT, out)) < \
            os.path.getmtime(kit / out)


def test_every_help_example_runs_as_printed(kit, tmp_path):
    script = help_examples()
    assert script.count("./shpb import-lab") == 4
    run_script(script, kit, tmp_path)
    for out in ("scope.h5", "shot2.h5", "ex.h5", "pmma13.h5"):
        assert (kit / out).is_file(), out
