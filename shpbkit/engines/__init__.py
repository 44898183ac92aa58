"""The engines the kit can run, and how it runs them.

``REGISTRY`` maps each engine's name to its :class:`~shpbkit.engines.base.Engine` (the base
class's docstring is the contract); ``get_engine(name)`` finds one.  The command line's
``--engine`` choices, the sweep and the cross-check come from here.  An engine is one folder
(its ``engine.py`` declares the Engine class and registers it: yade_scripts/engine.py) and one import
line below
(docs/engines.md shows a skeleton).

  base.py      Engine (the contract), EngineOptions (frozen, validated engine knobs), capabilities
  launch.py    run_case: checks, then the engine process with its job as one JSON line, tied to
               the kit's process (no port, no eval, nothing left behind when killed)
  child.py     the engine process's entry (``python3 -m shpbkit.engines.child``)
  messages.py  the job and the lines an engine process answers with (PROGRESS, WARNING, RESULT, DONE)
  (the engines' classes: yade_scripts/engine.py, liggghts_inputs/engine.py)
"""
from __future__ import annotations

from .base import (DEFAULT_OPTIONS, PYTHON, REGISTRY, ROOT, Engine, EngineOptions, get_engine,  # noqa: F401
                   in_private_netns, kit_version, names, parse_options, private_netns_works, register)
# the engines: one import line each; each engine's module registers itself with its last line
# (``register(...)``), so that it may also be imported first without an import circle
import yade_scripts.engine  # noqa: E402,F401
import liggghts_inputs.engine  # noqa: E402,F401


def yade_pythonpath() -> str:
    """Where YADE's python package is (yade_scripts/engine.py)."""
    from yade_scripts.engine import yade_pythonpath as where
    return where()


from .launch import changed, engine_env, prepare, pump, run_case  # noqa: E402,F401
