"""What an engine is to the kit: the :class:`Engine` base class (its docstring is the contract)
and the engine options (:class:`EngineOptions`), frozen and validated like the model parameters.
docs/engines.md shows how to add an engine."""
from __future__ import annotations

import os
import sys
from dataclasses import dataclass, fields
from typing import Dict, FrozenSet, Iterable, List, Optional, Tuple

from ..errors import OptionError, ParameterError, UnknownEngine
from ..params import Params
from ..validation import check, coerce, spec
from .messages import JOB_ENV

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
    Frozen and validated by the same framework as the model parameters (shpbkit.validation);
    stored in every result file (root attribute ``engine_options``, the options the engine takes)
    and part of a sweep's run key.  No environment variable changes them: they come only from here
    (``--engine-option KEY=VALUE`` on the command line)."""
    mpi_ranks: int = spec(1, "-", "processes of an MPI run (1 = serial; engines with capability 'mpi')",
                          1, 64, kind=int)
    drop_bond_shear: bool = spec(False, "-", "another model, chosen explicitly: the specimen's bonds without their "
                                 "shear springs (LIGGGHTS; recorded in the result, and part of a sweep's run key)",
                                 kind=bool)

    def __post_init__(self):
        for f in fields(self):
            check(f.name, f.metadata, getattr(self, f.name), OptionError)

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
        return "\n".join(f"  {f.name:<16} default {f.default!r:<8} [{f.metadata['unit']}]  {f.metadata['doc']}"
                         for f in fields(cls))


DEFAULT_OPTIONS = EngineOptions()


def _coerce_option(key: str, text: str):
    names = {f.name: f for f in fields(EngineOptions)}
    if key not in names:
        raise OptionError(key, text, "an engine option: one of " + ", ".join(sorted(names)))
    return coerce(key, names[key].metadata, text, OptionError)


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
               "SHPB_LIGGGHTS_FACE_RADIUS": "nothing: LIGGGHTS's bar faces are flat now (the kit's add-on)"}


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
                      process and maps the model onto the engine.  It provides
                      ``engine_version() -> str`` and ``simulate(model, rec, options, emit) -> dict``:
                      build the scene from ``model`` (:class:`shpbkit.model.Model`), advance it
                      ``rec.n_steps`` steps of ``rec.dt``, fill ``rec``
                      (:class:`shpbkit.recording.Recording`: signals every step, snapshots,
                      energies, ``rec.fail(...)``, ``rec.tick(it)`` for progress) and return the
                      engine's own /run attributes (None on an MPI rank that writes nothing);
                      optionally ``relaunch(job, options, emit) -> bool`` (True: it ran the job
                      itself, e.g. again under mpirun).  Everything else is :meth:`run`'s;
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
                      shpbkit.engines.child``, which imports the adapter, then reads the job from
                      stdin and calls ``run``);
    ``quick_exit``    True if the engine process may end, once its job is done and written, by
                      ``os._exit`` after the atexit handlers and a flush of stdout/stderr, without
                      the interpreter's teardown of the engine's libraries (default False: only for
                      an engine whose teardown writes nothing; YADE's costs ~0.1 s).

    ``run(job, emit)`` is called in the engine process (never in the kit's own): it imports the
    adapter there, so that no module of the engine-neutral package imports an engine.  ``emit``
    writes one protocol line (shpbkit.engines.messages) to the kit.  It is the run template, the
    same for every engine: parse the job, check it, build the model once, the time step, a
    :class:`~shpbkit.recording.Recording`, ``adapter.simulate``, the energy total, and the result
    file through :func:`shpbkit.results.write_run` with this engine's name and version.
    """
    name: str = ""
    description: str = ""
    adapter: str = ""
    capabilities: FrozenSet[str] = frozenset()
    option_names: Tuple[str, ...] = ()
    quick_exit: bool = False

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
    def load_adapter(self):
        import importlib
        return importlib.import_module(self.adapter)

    def run(self, job, emit) -> Optional[str]:
        """The run template (module docstring of :class:`Engine`); returns the result path (None on
        an MPI rank that writes nothing)."""
        import time
        from .. import model as M
        from ..params import parse_params
        t_wall = time.time()
        params = parse_params(job.params)
        options = EngineOptions.from_dict(job.options)
        self.check(params, options)          # also when a job comes from elsewhere than run_case
        relaunch = getattr(self.load_adapter(), "relaunch", None)
        if relaunch is not None and relaunch(job, options, emit):
            return job.out
        model = M.build_model(params)        # once per run
        if job.critical_dt > 0:               # solved by the kit already (the same bits: one BLAS thread)
            model._cache.setdefault("critical_dt", job.critical_dt)
        return self.run_model(model, job.out, options, emit if job.progress else None, job.description,
                              job.command, t_wall=t_wall)

    def run_model(self, model, out: str, options: "EngineOptions" = None, emit=None, description: str = "",
                  command: str = "", t_wall: Optional[float] = None) -> Optional[str]:
        """The template's second half, for a model already built (:meth:`run`, and tests that build
        a model of their own): the time step, a Recording, ``adapter.simulate``, the energy total,
        and the file through write_run with this engine's name and version.  ``emit`` receives the
        progress lines (None: none)."""
        import time
        from .. import model as M
        from ..recording import Recording
        from ..results import write_run
        t_wall = time.time() if t_wall is None else t_wall
        options = DEFAULT_OPTIONS if options is None else options
        adapter = self.load_adapter()
        dt_crit = M.critical_time_step(model)
        dt = M.time_step(model)
        rec = Recording(model, dt, emit)
        t_sim = time.time()
        own = adapter.simulate(model, rec, options, emit if emit is not None else (lambda line: None))
        t_sim = time.time() - t_sim
        if own is None:                       # an MPI rank other than 0
            return None
        rec.finish()
        run_attrs = dict(dt=dt, critical_dt=dt_crit, n_steps=rec.n_steps, snapshot_every=rec.every)
        run_attrs.update(own)
        run_attrs.update(wall_time_s=time.time() - t_wall, sim_wall_time_s=t_sim)
        return write_run(model, out, rec, run_attrs, self.name, adapter.engine_version(), description,
                         options=self.stored_options(options), command=command)

    def __repr__(self):
        return f"<engine {self.name}: {', '.join(sorted(self.capabilities))}>"


# ---------------------------------------------------------------------------------------------------
# the registry: filled by shpbkit/engines/__init__.py (one line per engine); read by everything
# else through get_engine() and names().  It lives here, beside the contract, so that neither the
# contract nor the launcher imports the package that registers the engines.
REGISTRY: Dict[str, "Engine"] = {}


def register(engine: "Engine") -> "Engine":
    """Add ``engine`` under its name (a second engine of the same name is refused)."""
    if not engine.name or engine.name in REGISTRY:
        raise ValueError(f"engine name {engine.name!r}: expected a new, non-empty name "
                         f"(registered: {', '.join(REGISTRY) or 'none'})")
    REGISTRY[engine.name] = engine
    return engine


def names() -> List[str]:
    return list(REGISTRY)


def get_engine(name: str) -> "Engine":
    """The registered engine called ``name``; UnknownEngine (a KitError) lists the known names."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise UnknownEngine(f"engine {name!r} is not known: expected one of {', '.join(REGISTRY)}") from None


def _engines_with(cap: str):
    return [e for e in REGISTRY.values() if cap in e.capabilities]


def python_env(extra_paths: Iterable[str] = ()) -> Dict[str, str]:
    """The kit's environment for an engine process: the kit's root (and ``extra_paths``) first on
    PYTHONPATH; one OpenMP thread (set, not defaulted: a thread count must not change results)."""
    env = dict(os.environ)
    paths = list(extra_paths) + [ROOT]
    env["PYTHONPATH"] = os.pathsep.join(paths + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    env["OMP_NUM_THREADS"] = "1"
    env["PYTHONSAFEPATH"] = "1"     # the engine process's folder (the result's) is not on its module path
    return env


PARENT_ENV = "SHPB_PARENT_PID"
# the engine whose adapter a process started by the kit imports before it reads its job
# (shpbkit.engines.child.preload; set by shpbkit.engines.launch.start)
PRELOAD_ENV = "SHPB_PRELOAD"


def engine_env(engine, options: EngineOptions = DEFAULT_OPTIONS) -> Dict[str, str]:
    """The environment of an engine process: the kit on PYTHONPATH, the engine's own variables."""
    eng = get_engine(engine) if isinstance(engine, str) else engine
    env = python_env(eng.python_paths())
    env.update(eng.environment(options))
    env[PARENT_ENV] = str(os.getpid())
    env.pop(JOB_ENV, None)          # an MPI rank's job never leaks into a new process
    return env


from postprocess.provenance import kit_version, user_command  # noqa: E402,F401  (one implementation for runs and lab records)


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
