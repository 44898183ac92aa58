"""Making a random packing (specimen = 'packing'): YADE's yade_scripts/pack.py run as a child
process, its output stored as data where :mod:`shpbkit.packing` (which never runs an engine)
reads it.  ``ensure(p)`` is what the launcher and the sweep call before they build a model of a
packing; ``./shpb pack`` calls it too."""
from __future__ import annotations

import json
import os
import subprocess
import tempfile

from postprocess.schema import atomic_text, clean_dead_folders

from .. import packing as P
from ..errors import EngineError, KitError
from .base import PYTHON, engine_env


def ensure(p) -> str:
    """The packing file of ``p``, made now if it is missing (a no-op for every other specimen)."""
    return make(p) if p.specimen == "packing" else ""


TMP_PREFIX = "shpb-pack-"


def _die_with_parent() -> None:
    """In the pack.py child: SIGKILL when the process that started it dies (also by SIGKILL), so
    that no pack.py is orphaned."""
    import ctypes
    import signal
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))   # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def clean_stale_tmp(base: str = None) -> list:
    """Remove the shpb-pack-PID-* folders of packers that were killed (PID no longer running)."""
    return clean_dead_folders(base or tempfile.gettempdir(), TMP_PREFIX)


def make(p, quiet: bool = True) -> str:
    """Run yade_scripts/pack.py for ``p`` (if its file is not there yet, or the cached one is not a
    readable packing: it is made again); returns the file's path.  The file is written atomically
    (postprocess.schema.atomic_text: fsync, ordinary permissions, nothing left on a full disk); the
    child dies with this process; the temporary folders of killed packers are removed."""
    out = P.path(p)
    if os.path.exists(out):
        why = P._unreadable(out)
        if why is None:
            return out
        if os.path.dirname(out) == P.FOLDER:      # a shipped packing is never replaced silently
            raise KitError(f"{out}: the shipped packing is not readable ({why}), not allowed: expected the file "
                           f"as shipped (git checkout {os.path.relpath(out, P.ROOT)})")
    os.makedirs(os.path.dirname(out), exist_ok=True)
    clean_stale_tmp()
    with tempfile.TemporaryDirectory(prefix=f"{TMP_PREFIX}{os.getpid()}-") as tmp:
        sp_file, res = os.path.join(tmp, "spec.json"), os.path.join(tmp, "packing.json")
        with open(sp_file, "w") as f:
            json.dump(P.spec(p), f)
        proc = subprocess.run([PYTHON, P.SCRIPT, sp_file, res], cwd=tmp, env=engine_env("yade"),
                              capture_output=True, text=True, preexec_fn=_die_with_parent)
        if proc.returncode != 0 or not os.path.exists(res):
            tail = [l for l in (proc.stdout + proc.stderr).splitlines() if l.strip()]
            raise EngineError("yade", P.SCRIPT, tmp, proc.returncode, tail[-1] if tail else "no output")
        doc = json.load(open(res))
    doc["spec"] = P.spec(p)
    atomic_text(out, json.dumps(doc, sort_keys=True))
    return out


