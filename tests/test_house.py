"""The shape of the house: the postprocessor stands on its own (no import of the kit's engine side),
and installs with pip into a fresh environment without the engines."""
import ast
import os
import shutil
import subprocess
import sys

import synthetic as syn

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PKG = os.path.join(ROOT, "postprocess")


def imported_modules(path):
    """Absolute module names imported by a file (``import a.b``, ``from a.b import c``,
    ``importlib.import_module("a.b")`` and ``__import__("a.b")`` with a literal name)."""
    tree = ast.parse(open(path, encoding="utf-8").read(), filename=path)
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.append(node.module)
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str):
            f = node.func
            fname = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
            if fname in ("import_module", "__import__"):
                names.append(node.args[0].value)
    return names


def test_the_import_finder_sees_every_form(tmp_path):
    """The check below would pass vacuously if the finder missed an import form."""
    p = tmp_path / "m.py"
    p.write_text("import shpbkit.sweep\nfrom shpbkit import params\nimport importlib\n"
                 "def f():\n    from shpbkit.model import build_model\n    importlib.import_module('shpbkit.cli')\n"
                 "    __import__('shpbkit.engines')\nfrom . import local\n")
    mods = imported_modules(str(p))
    assert [m for m in mods if m.split(".")[0] == "shpbkit"] == \
        ["shpbkit.sweep", "shpbkit", "shpbkit.model", "shpbkit.cli", "shpbkit.engines"]


def test_nothing_in_postprocess_imports_shpbkit():
    files = []
    for root, _, names in os.walk(PKG):
        files += [os.path.join(root, n) for n in names if n.endswith(".py")]
    assert len(files) > 10
    bad = {os.path.relpath(f, ROOT): m for f in files for m in imported_modules(f) if m.split(".")[0] == "shpbkit"}
    assert bad == {}


def test_pip_install_of_the_postprocessor_without_the_engines(tmp_path):
    """``pip install .`` into a fresh venv (Debian's numpy, h5py, matplotlib through
    --system-site-packages; no network), then the installed ``shpb-post`` and the sweep report
    run from outside the checkout with ``shpbkit`` made unimportable."""
    src = tmp_path / "src"
    src.mkdir()
    for f in ("pyproject.toml", "README.md"):
        shutil.copy(os.path.join(ROOT, f), src / f)
    for d in ("postprocess", "shpbkit"):
        shutil.copytree(os.path.join(ROOT, d), src / d, ignore=shutil.ignore_patterns("__pycache__"))
    venv = tmp_path / "venv"
    subprocess.run(["/usr/bin/python3", "-m", "venv", "--system-site-packages", str(venv)], check=True)
    py = str(venv / "bin" / "python")
    r = subprocess.run([py, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", "--no-index", str(src)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    h5 = str(tmp_path / "chain.h5")
    syn.chain_file(h5)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    code = ("import sys; sys.modules['shpbkit'] = None\n"         # any import of shpbkit fails
            "import postprocess, postprocess.sweep_report, postprocess.findings, postprocess.lab\n"
            "assert postprocess.__file__.startswith(sys.prefix), postprocess.__file__\n"
            "from postprocess.cli import main\n"
            f"sys.exit(main(['report', {h5!r}, '--out', {str(tmp_path / 'rep')!r}, '--no-animation']))\n")
    r = subprocess.run([py, "-c", code], capture_output=True, text=True, cwd=str(tmp_path), env=env, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (tmp_path / "rep" / "report.html").is_file()
    r = subprocess.run([str(venv / "bin" / "shpb-post"), "summary", h5, "--compact"], capture_output=True, text=True,
                       cwd=str(tmp_path), env=env, timeout=300)
    assert r.returncode == 0 and '"E_kr"' in r.stdout, r.stderr


def test_engine_tests_are_marked_by_their_fixtures(tmp_path):
    """conftest's collection hook: a test that uses an engine fixture (or is marked slow) is an
    engine test even if nobody marked it, so ``-m "not engine"`` never starts an engine."""
    d = tmp_path / "tests"
    d.mkdir()
    shutil.copy(os.path.join(ROOT, "tests", "conftest.py"), d / "conftest.py")
    (d / "test_x.py").write_text("import pytest\n\ndef test_plain():\n    pass\n\n"
                                 "def test_uses_runs(runs):\n    pass\n\n"
                                 "def test_uses_yade(yade_available):\n    pass\n\n"
                                 "@pytest.mark.slow\ndef test_slow():\n    pass\n")
    (tmp_path / "pytest.ini").write_text("[pytest]\nmarkers =\n    engine: e\n    slow: s\n")
    env = dict(os.environ, PYTHONPATH=ROOT)
    r = subprocess.run(["/usr/bin/python3", "-m", "pytest", "-q", "--co", "-m", "not engine", str(d)],
                       capture_output=True, text=True, cwd=str(tmp_path), env=env, timeout=120)
    listed = [x.split("::")[-1] for x in r.stdout.splitlines() if "::" in x]
    assert listed == ["test_plain"], r.stdout + r.stderr


def test_tests_that_start_a_process_are_marked_for_the_fast_tier(tmp_path):
    """conftest's collection hook marks ``process`` every test that starts a process in its own code
    or in a module helper it calls (two levels down), so that ``make test-fast`` runs only
    in-process tests."""
    d = tmp_path / "tests"
    d.mkdir()
    shutil.copy(os.path.join(ROOT, "tests", "conftest.py"), d / "conftest.py")
    (d / "test_y.py").write_text(
        "import subprocess\n\n"
        "def cli(*a):\n    return subprocess.run(['true', *a])\n\n"
        "def via(*a):\n    return cli(*a)\n\n"
        "def arithmetic(x):\n    return x + 1\n\n"
        "def test_in_process():\n    assert arithmetic(1) == 2\n\n"
        "def test_direct():\n    subprocess.run(['true'])\n\n"
        "def test_helper():\n    cli()\n\n"
        "def test_helper_of_helper():\n    via()\n")
    (tmp_path / "pytest.ini").write_text("[pytest]\nmarkers =\n    engine: e\n    slow: s\n    process: p\n")
    env = dict(os.environ, PYTHONPATH=ROOT)
    r = subprocess.run(["/usr/bin/python3", "-m", "pytest", "-q", "--co", "-m", "not process", str(d)],
                       capture_output=True, text=True, cwd=str(tmp_path), env=env, timeout=120)
    listed = [x.split("::")[-1] for x in r.stdout.splitlines() if "::" in x]
    assert listed == ["test_in_process"], r.stdout + r.stderr


def test_the_sweep_module_only_plans_runs_and_resumes():
    """shpbkit/sweep.py hands everything made from result files to the postprocessor: of it, it
    imports only the file layer (postprocess.schema) and the sweep report's entry points
    (postprocess.sweep_report); no CSV, HTML, plotting or numeric module; and it writes no page
    itself (no HTML or markdown heading in its strings)."""
    path = os.path.join(ROOT, "shpbkit", "sweep.py")
    tree = ast.parse(open(path, encoding="utf-8").read())
    mods = imported_modules(path)
    post = {m for m in mods if m.split(".")[0] == "postprocess"}
    assert post and post <= {"postprocess.schema", "postprocess.sweep_report"}, post
    assert {m.split(".")[0] for m in mods} & {"csv", "html", "matplotlib", "numpy"} == set()
    strings = [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)]
    assert not [t for t in strings if "<html" in t.lower() or "<table" in t.lower() or t.lstrip().startswith("## ")]
