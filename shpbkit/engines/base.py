"""What an engine is to the kit: the :class:`Engine` base class (its docstring is the contract)
and the engine options (:class:`EngineOptions`), frozen and validated like the model parameters.
docs/engines.md shows how to add an engine."""
from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, fields
from typing import Dict, FrozenSet, Iterable, List, Tuple

from ..errors import OptionError, ParameterError
from ..params import Params

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PYTHON = os.environ.get("SHPB_ENGINE_PYTHON", "/usr/bin/python3")

# capabilities an engine may declare (Engine.capabilities)
DAMPING = "damping"          # global (alpha) and contact (beta) viscous damping
BOND_SHEAR = "bond_shear"    # shear springs in the specimen's bonds (ks_kn) and hence tau in the criterion
MPI = "mpi"                  # several processes (EngineOptions.mpi_ranks > 1)
PERSISTENT = "persistent"    # one engine process may run many jobs (sweeps reuse it)
CAPABILITIES = (DAMPING, BOND_SHEAR, MPI, PERSISTENT)


# ---------------------------------------------------------------------------------------------------
# engine options: knobs that are not model parameters but may change results
# ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EngineOptions:
    """Engine knobs that are not model parameters but do (or may) change a result's numbers.
    Frozen and validated; stored in every result file (root attribute ``engine_options``, the
    options the engine takes) and part of a sweep's run key.  No environment variable changes
    them: they come only from here (``--engine-option KEY=VALUE`` on the command line)."""
    mpi_ranks: int = 1               # processes of an MPI run [-] (engines with capability 'mpi')
    face_radius: float = 300.0       # [m] LIGGGHTS: radius of the sphere that stands for a bar face
    drop_bond_shear: bool = False    # accept that an engine without bond shear springs drops ks_kn

    _DOC = {"mpi_ranks": ("-", "processes of an MPI run (1 = serial)", "an integer in [1, 64]"),
            "face_radius": ("m", "radius of the sphere that stands for a flat bar face (LIGGGHTS; "
                                 "docs/crosscheck.md has the measured effect)", "a number in [10, 10000] m"),
            "drop_bond_shear": ("-", "run a lattice with ks_kn > 0 on an engine whose bonds have no shear "
                                     "spring, without them (recorded in the result)", "0 or 1 (false/true)")}

    def __post_init__(self):
        if isinstance(self.mpi_ranks, bool) or not isinstance(self.mpi_ranks, int) or not 1 <= self.mpi_ranks <= 64:
            raise OptionError("mpi_ranks", self.mpi_ranks, self._DOC["mpi_ranks"][2])
        if (isinstance(self.face_radius, bool) or not isinstance(self.face_radius, (int, float))
                or not math.isfinite(self.face_radius) or not 10.0 <= self.face_radius <= 1e4):
            raise OptionError("face_radius", self.face_radius, self._DOC["face_radius"][2])
        object.__setattr__(self, "face_radius", float(self.face_radius))
        if not isinstance(self.drop_bond_shear, bool):
            raise OptionError("drop_bond_shear", self.drop_bond_shear, self._DOC["drop_bond_shear"][2])

    def to_dict(self) -> Dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def replace(self, **kw) -> "EngineOptions":
        return EngineOptions(**dict(self.to_dict(), **kw))

    @classmethod
    def from_dict(cls, d: Dict) -> "EngineOptions":
        names = {f.name for f in fields(cls)}
        for k in d:
            if k not in names:
                raise OptionError(k, d[k], "an engine option: one of " + ", ".join(sorted(names)))
        return cls(**d)

    @classmethod
    def describe(cls) -> str:
        return "\n".join(f"  {f.name:<16} default {f.default!r:<8} [{cls._DOC[f.name][0]}]  {cls._DOC[f.name][1]}"
                         for f in fields(cls))


DEFAULT_OPTIONS = EngineOptions()


def _coerce_option(key: str, text: str):
    names = {f.name: f for f in fields(EngineOptions)}
    if key not in names:
        raise OptionError(key, text, "an engine option: one of " + ", ".join(sorted(names)))
    kind = type(names[key].default)
    t = text.strip()
    try:
        if kind is bool:
            low = t.lower()
            if low in ("1", "true", "yes", "on"):
                return True
            if low in ("0", "false", "no", "off"):
                return False
            raise ValueError(t)
        if kind is int:
            return int(t)
        return float(t)
    except ValueError:
        raise OptionError(key, text, EngineOptions._DOC[key][2]) from None


def parse_options(items: Iterable[str], base: EngineOptions = DEFAULT_OPTIONS) -> EngineOptions:
    """``['mpi_ranks=2', ...]`` -> EngineOptions (OptionError names the key, value and what is allowed)."""
    kw = {}
    for it in items or ():
        if "=" not in it:
            raise OptionError(it, it, "KEY=VALUE, KEY one of " + ", ".join(f.name for f in fields(EngineOptions)))
        k, v = it.split("=", 1)
        if k.strip() in kw:     # as a duplicate --set: the last must not silently win
            raise OptionError(k.strip(), v, f"each engine option once (given twice: {k.strip()}={kw[k.strip()]!r} first)")
        kw[k.strip()] = _coerce_option(k.strip(), v)
    return base.replace(**kw) if kw else base


# environment variables that used to change an engine's numbers; refused so that none does unseen
RETIRED_ENV = {"SHPB_LIGGGHTS_NP": "--engine-option mpi_ranks=N",
               "SHPB_LIGGGHTS_FACE_RADIUS": "--engine-option face_radius=R"}


def refuse_retired_env(env=os.environ):
    for k, instead in RETIRED_ENV.items():
        if env.get(k):
            raise OptionError(k, env[k], f"unset: this environment variable is no longer read (it changed results "
                                         f"unseen); use {instead}")


# ---------------------------------------------------------------------------------------------------
class Engine:
    """A DEM engine as the kit sees it.  An engine is one subclass, registered by name in
    ``shpbkit/engines/__init__.py`` (``REGISTRY``); the command line's ``--engine`` choices, the
    sweep and the cross-check all come from that registry.

    It shall define:

    ``name``          the registry name (``--engine NAME``), also the result file's ``engine`` attribute;
    ``description``   one line for ``--help``;
    ``adapter``       the module (dotted name, importable from the kit's root) that runs in the engine
                      process: ``adapter.run_job(job, emit)`` maps the model onto the engine, runs it,
                      and writes the result through :func:`shpbkit.results.write_run`;
    ``capabilities``  what it can do, from :data:`CAPABILITIES` (damping, bond shear springs, MPI,
                      persistent processes);
    ``option_names``  the :class:`EngineOptions` fields it reads (stored in its results).

    It may override:

    ``check(params, options)``  refuse, before anything is started or written, everything it cannot
                      do: raise :class:`~shpbkit.errors.ParameterError` / ``OptionError`` with one line
                      naming the field, the value and what is allowed.  The base class refuses what
                      the declared capabilities exclude; call it from an override;
    ``environment(options)``  variables added to the engine process's environment (what keeps it
                      port-free: the kit's engines open no network port);
    ``python_paths()``  folders put first on the engine process's PYTHONPATH (the engine's bindings);
    ``command(options)``  the engine process's command line (default: ``/usr/bin/python3 -m
                      shpbkit.engines.child``, which reads the job from stdin and calls ``run``).

    ``run(job, emit)`` is called in the engine process (never in the kit's own): it imports the
    adapter there, so that no module of the engine-neutral package imports an engine.  ``emit``
    writes one protocol line (shpbkit.engines.messages) to the kit.
    """
    name: str = ""
    description: str = ""
    adapter: str = ""
    capabilities: FrozenSet[str] = frozenset()
    option_names: Tuple[str, ...] = ()

    # ---- in the kit's process ----------------------------------------------------------------
    def check(self, params: Params, options: EngineOptions = DEFAULT_OPTIONS) -> None:
        others = lambda cap: ", ".join(e.name for e in _engines_with(cap)) or "none"  # noqa: E731
        if DAMPING not in self.capabilities:
            for k in ("alpha", "beta"):
                if getattr(params, k) != 0:
                    raise ParameterError(k, getattr(params, k), f"0 on engine {self.name}: it has no damping "
                                                                f"(engines with damping: {others(DAMPING)})")
        if BOND_SHEAR not in self.capabilities and params.specimen != "none" and params.ks_kn != 0 \
                and not options.drop_bond_shear:
            raise ParameterError("ks_kn", params.ks_kn, f"0 on engine {self.name}: its bonds have no shear spring "
                                 f"(engines with them: {others(BOND_SHEAR)}); or pass --engine-option "
                                 f"drop_bond_shear=1 to run without them (recorded in the result)")
        if MPI not in self.capabilities and options.mpi_ranks != 1:
            raise OptionError("mpi_ranks", options.mpi_ranks, f"1 on engine {self.name}: it runs serially "
                                                              f"(MPI engines: {others(MPI)})")
        for f in fields(EngineOptions):
            if f.name not in self.option_names and getattr(options, f.name) != f.default \
                    and f.name != "mpi_ranks":
                raise OptionError(f.name, getattr(options, f.name),
                                  f"its default {f.default!r} on engine {self.name}: the option is not one of "
                                  f"this engine's ({', '.join(self.option_names) or 'it takes none'})")

    def stored_options(self, options: EngineOptions = DEFAULT_OPTIONS) -> Dict:
        """The options this engine reads, as stored in its results and in a sweep's run key."""
        return {k: getattr(options, k) for k in self.option_names}

    def environment(self, options: EngineOptions = DEFAULT_OPTIONS) -> Dict[str, str]:
        return {}

    def python_paths(self) -> List[str]:
        """Folders put before the kit's root on the engine process's PYTHONPATH."""
        return []

    def command(self, options: EngineOptions = DEFAULT_OPTIONS, serve: bool = False) -> List[str]:
        return [PYTHON, "-m", "shpbkit.engines.child"] + (["--serve"] if serve else [])

    # ---- in the engine's process -------------------------------------------------------------
    def run(self, job, emit) -> str:
        import importlib
        return importlib.import_module(self.adapter).run_job(job, emit)

    def __repr__(self):
        return f"<engine {self.name}: {', '.join(sorted(self.capabilities))}>"


def _engines_with(cap: str):
    from . import REGISTRY
    return [e for e in REGISTRY.values() if cap in e.capabilities]


def python_env(extra_paths: Iterable[str] = ()) -> Dict[str, str]:
    """The kit's environment for an engine process: the kit's root (and ``extra_paths``) first on
    PYTHONPATH; one OpenMP thread (set, not defaulted: a thread count must not change results)."""
    env = dict(os.environ)
    paths = list(extra_paths) + [ROOT]
    env["PYTHONPATH"] = os.pathsep.join(paths + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    env["OMP_NUM_THREADS"] = "1"
    return env


def user_command(argv=None) -> str:
    """The user's command line as typed (``./shpb run ...`` shows as ``shpb run ...``)."""
    import shlex
    argv = list(sys.argv if argv is None else argv)
    if argv and argv[0].endswith(os.path.join("shpbkit", "cli.py")):
        argv[0] = "shpb"
    return shlex.join(argv)


from postprocess.provenance import kit_version  # noqa: E402,F401  (one implementation for runs and lab records)


def in_private_netns(cmd):
    """``cmd`` wrapped to run in a private network namespace that has only its own loopback
    (``unshare --map-root-user --net``): whatever it listens on is reachable from nowhere."""
    import shlex
    inner = "ip link set lo up && exec " + " ".join(shlex.quote(c) for c in cmd)
    return ["unshare", "--map-root-user", "--net", "sh", "-c", inner]


def private_netns_works() -> bool:
    """True if a private network namespace can be made here (root, or unprivileged user
    namespaces, and the `unshare` and `ip` commands)."""
    import shutil
    import subprocess
    if not (shutil.which("unshare") and shutil.which("ip")):
        return False
    try:
        return subprocess.run(in_private_netns(["true"]), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              timeout=20).returncode == 0
    except (OSError, subprocess.SubprocessError):
        return False
