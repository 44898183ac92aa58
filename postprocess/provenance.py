"""The kit's own version, stored in every result file (simulations and lab records alike).

``kit_version()`` is the git commit of the checkout this package lives in, with ``-dirty`` when the
work tree has uncommitted changes to tracked files, or ``unknown`` outside a git checkout (e.g. the
postprocessor installed with pip).  One implementation: ``shpbkit`` re-exports it."""
from __future__ import annotations

import os
import subprocess

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def kit_version(root: str = ROOT) -> str:
    try:
        rev = subprocess.run(["git", "-C", root, "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=10)
        if rev.returncode != 0 or not rev.stdout.strip():
            return "unknown"
        dirty = subprocess.run(["git", "-C", root, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return rev.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def user_command(argv=None) -> str:
    """The user's command line as typed (``./shpb run ...`` shows as ``shpb run ...``), stored as
    a result's ``command`` attribute."""
    import shlex
    import sys
    argv = list(sys.argv if argv is None else argv)
    if argv and argv[0].endswith(os.path.join("shpbkit", "cli.py")):
        argv[0] = "shpb"
    return shlex.join(argv)
