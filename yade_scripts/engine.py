"""YADE (main engine) as the kit sees it: this folder is the engine's whole plugin (this class, its
adapter yade_scripts/yade_adapter.py, the scripts YADE users run), registered by its last line, read when shpbkit/engines/__init__.py imports it.  The adapter runs with ``/usr/bin/python3`` and YADE imported as a
library (no network port; the ``yade`` executable opens two).  This module imports nothing of
YADE: the kit's process reads it, only the engine process imports the adapter."""
from __future__ import annotations

import glob
import os

from shpbkit.engines.base import BOND_SHEAR, DAMPING, PERSISTENT, Engine, register
from shpbkit.errors import KitError


def yade_pythonpath() -> str:
    """Folder holding YADE's python package (Debian's python3-yade symlink may dangle)."""
    cands = sorted(glob.glob("/usr/lib/*/yade-double/py")) + sorted(glob.glob("/usr/lib/*/yade*/py"))
    for c in cands:
        if os.path.isfile(os.path.join(c, "yade", "__init__.py")):
            return c
    raise KitError("YADE's python package was not found under /usr/lib/*/yade*/py: "
                   "install it with `apt-get install -y yade` (or run `make deps`)")


class YadeEngine(Engine):
    name = "yade"
    description = "YADE (library mode): cohesive-frictional law + the kit's parabolic criterion; damping"
    adapter = "yade_scripts.yade_adapter"
    capabilities = frozenset({DAMPING, BOND_SHEAR, PERSISTENT})
    option_names = ()
    quick_exit = True   # its process ends by os._exit once the result is written (YADE's teardown: ~0.1 s, writes nothing)

    def python_paths(self):
        return [yade_pythonpath()]


# the registry line (the package shpbkit.engines imports this module)
register(YadeEngine())
