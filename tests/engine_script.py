"""Running one of tests/engine_scripts/ in an engine's process environment and reading its answer:
the script prints one line ``RESULT <json>``; anything else (a failure, no RESULT line) fails the
test with the script's output tail."""
import json
import os
import subprocess

from shpbkit.engines import PYTHON, engine_env

HERE = os.path.dirname(os.path.abspath(__file__))


def engine_script(name, *args, engine="yade", timeout=600, cwd=None) -> dict:
    """The RESULT of ``tests/engine_scripts/<name> args...`` run by /usr/bin/python3 with
    ``engine``'s environment (its python path, one OpenMP thread)."""
    p = subprocess.run([PYTHON, os.path.join(HERE, "engine_scripts", name), *map(str, args)], env=engine_env(engine),
                       capture_output=True, text=True, timeout=timeout, cwd=cwd)
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")]
    assert p.returncode == 0 and line, p.stdout[-2000:] + p.stderr[-2000:]
    return json.loads(line[-1][7:])
