"""YADE imported without IPython: imported just before ``import yade`` in an engine process.

Why: YADE's ``yade/runtime.py`` (run by every ``import yade``) does ``import IPython``
unconditionally, only to read ``IPython.__version__`` into ``yade.runtime.ipython_version`` (for
YADE's interactive shell).  Importing IPython (and with it jedi, prompt_toolkit, pygments, ...)
costs about 0.3-0.45 s of the ~1.5 s that ``import yade`` takes, in every engine process, though
the kit runs YADE as a library and never opens its shell.

What: importing this module, if neither IPython nor YADE is imported yet, puts a lazy stand-in
for IPython in ``sys.modules['IPython']`` for the duration of YADE's import (this module imports
``yade`` itself, so that the ``import yade`` after it is a no-op).  The stand-in's ``__version__``
is the installed IPython's own version string, read from its release file
(``IPython/core/release.py``, found by ``importlib.util.find_spec`` without importing the package;
``importlib.metadata`` would cost ~60 ms), so ``yade.runtime.ipython_version`` is what it was.
Any other attribute of the stand-in imports the real IPython (which then replaces it in
``sys.modules``) and returns the real attribute: whoever really uses IPython (YADE's
``libVersions``, a user's script through ``yade.runtime.IPython``) gets the real one.  Once YADE is
imported, a stand-in still unused is taken out of ``sys.modules`` again, so that a later
``import IPython`` or ``import IPython.core....`` is the ordinary import (a stand-in left there
would break submodule imports: their parent package would be imported twice).

Nothing happens (YADE is imported as usual) when IPython is already imported (the ``yade``
executable's shell), when YADE is already imported, or when IPython's release file is not found
or not readable (then YADE imports the real IPython, as without this module).
"""
from __future__ import annotations

import importlib
import importlib.util
import os
import sys
import types

_NAME = "IPython"


def installed_ipython_version():
    """The installed IPython's ``__version__``, read from its release file without importing
    IPython; None if IPython or the file is not found, or the file gives no version string."""
    try:
        spec = importlib.util.find_spec(_NAME)
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    for folder in spec.submodule_search_locations:
        release = os.path.join(folder, "core", "release.py")
        if not os.path.isfile(release):
            continue
        ns: dict = {"__name__": "IPython.core.release", "__file__": release}
        try:      # plain assignments of constants (IPython's own release data; imports nothing)
            with open(release, encoding="utf-8") as fh:
                exec(compile(fh.read(), release, "exec"), ns)
        except Exception:  # noqa: BLE001 - any trouble: YADE imports the real IPython
            return None
        v = ns.get("__version__", ns.get("version"))
        return v if isinstance(v, str) and v else None
    return None


class LazyIPython(types.ModuleType):
    """Stands for IPython in ``sys.modules``: ``__version__`` is the installed one's; any other
    attribute imports the real IPython (replacing this object in ``sys.modules``) and is read
    from it."""

    def __init__(self, version: str):
        super().__init__(_NAME, "stand-in for IPython while YADE is imported (yade_scripts/quick_start.py)")
        self.__version__ = version

    def __getattr__(self, name):        # only for attributes this object does not have itself
        return getattr(self._real(), name)

    def _real(self):
        if sys.modules.get(_NAME) is self:
            del sys.modules[_NAME]
        return importlib.import_module(_NAME)


def install():
    """Put a :class:`LazyIPython` in ``sys.modules`` (if IPython is not imported yet and its
    version is found); return it, or None if nothing was done."""
    if _NAME in sys.modules:
        return None
    version = installed_ipython_version()
    if version is None:
        return None
    lazy = sys.modules[_NAME] = LazyIPython(version)
    return lazy


def uninstall(lazy) -> None:
    """Take the stand-in out of ``sys.modules`` if it is still there (the real IPython was not
    needed); whoever holds it (``yade.runtime.IPython``) still reaches the real one through it."""
    if lazy is not None and sys.modules.get(_NAME) is lazy:
        del sys.modules[_NAME]


def import_yade():
    """``import yade`` with the stand-in for IPython in place during the import; returns yade."""
    if "yade" in sys.modules:
        return sys.modules["yade"]
    lazy = install()
    try:
        import yade
    finally:
        uninstall(lazy)
    return yade


import_yade()
