"""Shared fixtures.  Engine runs go through the kit's own port-free path (shpbkit.engines.run_case)
and are cached per test session, so a case used by several tests runs once.

An engine that is missing is a failure, never a skip: the kit's install script
(tools/install-deps.sh, run by `make test`) must have installed it.
"""
import os
import shutil
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)                                      # the kit: shpbkit, postprocess
sys.path.insert(0, os.path.join(ROOT, "tests"))               # helpers: synthetic, sockets, oracle_chain

from shpbkit.engines import run_case  # noqa: E402
from shpbkit.params import parse_params  # noqa: E402


@pytest.fixture(scope="session")
def yade_available():
    from shpbkit.engines import yade_pythonpath
    yade_pythonpath()  # raises (test error) if YADE's python package is missing
    assert shutil.which("yade"), "the yade executable is missing: run tools/install-deps.sh"
    return True


class Runs:
    """Runs cases on demand, once per session (keyed by engine and parameters)."""

    def __init__(self, folder):
        self.folder = folder
        self.cache = {}

    def __call__(self, engine="yade", **values):
        p = parse_params(values)
        key = (engine, p.to_json())
        if key not in self.cache:
            name = f"{engine}-{len(self.cache):03d}.h5"
            out = os.path.join(self.folder, name)
            run_case(p, out, engine=engine)
            self.cache[key] = out
        return self.cache[key]


@pytest.fixture(scope="session")
def runs(tmp_path_factory, yade_available):
    return Runs(str(tmp_path_factory.mktemp("runs")))


# fixtures that start an engine: a test using one is an engine test, marked or not
ENGINE_FIXTURES = {"runs", "yade_available"}


# what starts a process in a test's own code or in the module helpers it calls
PROCESS_WORDS = ("subprocess.", "Popen(", "shpb(", "os.system(", "pip(", "venv", "engine_script(")


def _starts_processes(func, seen=None) -> bool:
    """True if ``func``'s source, or that of a module-level helper of its module that it names
    (followed to depth 3), starts a process."""
    import inspect
    seen = set() if seen is None else seen
    if func in seen or len(seen) > 3:
        return False
    seen.add(func)
    try:
        src = inspect.getsource(func)
    except (OSError, TypeError):
        return True          # cannot tell: not fast
    if any(w in src for w in PROCESS_WORDS):
        return True
    mod = inspect.getmodule(func)
    for name, obj in vars(mod).items() if mod else ():
        if inspect.isfunction(obj) and obj.__module__ == mod.__name__ and obj is not func \
                and (name + "(") in src and _starts_processes(obj, seen):
            return True
    return False


def pytest_collection_modifyitems(config, items):
    """Mark every test that runs an engine (it uses an engine fixture, or it is marked slow) with
    ``engine``, so that ``-m "not engine"`` selects exactly the tests that need no engine; and
    every test that starts a process (the kit's command line, pip, an engine script) with
    ``process``: ``make test-fast`` runs the rest, the in-process tests, in well under a minute."""
    for it in items:
        uses = ENGINE_FIXTURES & set(getattr(it, "fixturenames", ()))
        if (uses or "slow" in it.keywords) and "engine" not in it.keywords:
            it.add_marker(pytest.mark.engine)
        fn = getattr(it, "function", None)
        if "engine" in it.keywords or fn is None or _starts_processes(fn):
            it.add_marker(pytest.mark.process)
