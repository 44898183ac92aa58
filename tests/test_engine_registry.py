"""One engine interface: the registry feeds the command line, the sweep and the cross-check; what
an engine cannot do is refused before anything is written; engine options are validated, stored
in the result and part of a sweep's run key; no environment variable changes them; the
engine-neutral package imports no engine; the shared criterion, recording and messages."""
import ast
import json
import math
import os
import pkgutil
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import shpbkit  # noqa: E402
from shpbkit import criterion as CR  # noqa: E402
from shpbkit import engines as E  # noqa: E402
from shpbkit.engines import messages as MSG  # noqa: E402
from shpbkit.errors import KitError, OptionError  # noqa: E402
from shpbkit.params import DEFAULTS, parse_params  # noqa: E402
from engine_script import engine_script

SHPB = os.path.join(ROOT, "shpb")
LIG_SHORT = ["--set", "ks_kn=0", "--set", "bar_length=0.5", "--set", "bar_elements=50", "--set", "bar_mass=1.2325",
             "--set", "striker_length=0.1", "--set", "duration=1e-4"]


def shpb(*args, env=None):
    return subprocess.run([SHPB, *args], capture_output=True, text=True, timeout=600, env=env)


def _attrs(path):
    import h5py
    with h5py.File(path, "r") as f:
        return {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}


# ------------------------------------------------------------------------------------------------
# the registry
# ------------------------------------------------------------------------------------------------
def test_command_line_and_sweep_choices_come_from_the_registry():
    from shpbkit.cli import build_parser
    _, sub = build_parser()
    for cmd in ("run", "sweep"):
        action = [a for a in sub.choices[cmd]._actions if "--engine" in a.option_strings][0]
        assert sorted(action.choices) == sorted(E.REGISTRY), cmd
    assert set(E.REGISTRY) == {"yade", "liggghts"}
    for name, eng in E.REGISTRY.items():
        assert eng.name == name and eng.adapter and eng.capabilities <= set(E.base.CAPABILITIES)


def test_unknown_engine_lists_the_known_ones():
    with pytest.raises(KitError) as e:
        E.get_engine("lammps")
    assert "'lammps'" in str(e.value) and "yade" in str(e.value) and "liggghts" in str(e.value)


# ------------------------------------------------------------------------------------------------
# refused before anything is written
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("args,words", [
    (["--engine", "liggghts", "--set", "alpha=10", "--set", "ks_kn=0"], ["'alpha'", "10.0", "damping"]),
    (["--engine", "liggghts", "--set", "beta=1e-7", "--set", "ks_kn=0"], ["'beta'", "damping"]),
    (["--engine", "liggghts", "--engine-option", "mpi_ranks=2"], ["'mpi_ranks'", "liggghts"]),
    (["--engine", "liggghts", "--engine-option", "face_radius=500"], ["'face_radius'", "drop_bond_shear"]),
    (["--set", "dt=1e-5"], ["'dt'", "1e-05", "critical time step"]),
    (["--engine-option", "mpi_ranks=0"], ["'mpi_ranks'", "[1, 64]"]),
    (["--engine-option", "mpi_ranks=2"], ["'mpi_ranks'", "yade"]),
    (["--engine-option", "drop_bond_shear=1"], ["'drop_bond_shear'", "yade"]),
    (["--engine-option", "colour=red"], ["'colour'", "mpi_ranks"]),
    (["--engine-option", "drop_bond_shear=maybe"], ["'drop_bond_shear'", "maybe"]),
])
def test_what_an_engine_cannot_do_is_refused_before_anything_is_written(tmp_path, args, words):
    out = tmp_path / "r.h5"
    p = shpb("run", *args, "--out", str(out))
    assert p.returncode == 2, p.stderr
    lines = [l for l in p.stderr.splitlines() if l.strip()]
    assert len(lines) == 1, p.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert "Traceback" not in p.stderr
    assert list(tmp_path.iterdir()) == []        # no log, no input folder, no result


@pytest.mark.parametrize("var,value,instead", [("SHPB_LIGGGHTS_FACE_RADIUS", "100", "flat"),
                                               ("SHPB_LIGGGHTS_NP", "2", "--engine-option")])
def test_no_environment_variable_changes_the_engine_unseen(tmp_path, var, value, instead):
    p = shpb("run", "--engine", "liggghts", *LIG_SHORT, "--out", str(tmp_path / "r.h5"),
             env=dict(os.environ, **{var: value}))
    assert p.returncode == 2 and var in p.stderr and instead in p.stderr, p.stderr
    assert list(tmp_path.iterdir()) == []


def test_run_keys_include_non_default_engine_options():
    from shpbkit.sweep import run_key
    p = DEFAULTS.replace(ks_kn=0.0)
    base = run_key(p, "liggghts")
    assert run_key(p, "liggghts", E.DEFAULT_OPTIONS) == base        # default options: the key it always had
    assert run_key(p, "liggghts", E.EngineOptions(drop_bond_shear=True)) != base
    assert run_key(p, "yade") != base


@pytest.mark.engine
def test_engine_options_change_the_run_and_are_stored(tmp_path):
    """drop_bond_shear (an explicit choice of another model: bonds without shear springs) changes the
    LIGGGHTS run and is stored; a sweep's resume check tells files made with other options apart."""
    from postprocess.schema import read_result
    from shpbkit.sweep import reason_to_rerun
    a, c = (str(tmp_path / n) for n in ("a.h5", "c.h5"))
    shorter = LIG_SHORT[2:]
    assert shpb("run", "--quiet", "--engine", "liggghts", *shorter, "--out", a).returncode == 0
    r = shpb("run", "--quiet", "--engine", "liggghts", *shorter, "--engine-option", "drop_bond_shear=1",
             "--out", c)
    assert r.returncode == 0, r.stderr
    ra, rc = read_result(a), read_result(c)
    assert json.loads(ra["attrs"]["engine_options"]) == {"drop_bond_shear": False}
    assert json.loads(rc["attrs"]["engine_options"])["drop_bond_shear"] is True
    assert rc["params"]["ks_kn"] == DEFAULTS.ks_kn and rc["run"]["bond_shear_stiffness_used"] == 0.0
    assert ra["run"]["bond_shear_stiffness_used"] > 0
    p = parse_params(ra["params"])
    assert reason_to_rerun(a, p, "liggghts") is None
    assert reason_to_rerun(a, p, "liggghts", options=E.EngineOptions(drop_bond_shear=True)) is not None
    assert reason_to_rerun(c, p, "liggghts", options=E.EngineOptions(drop_bond_shear=True)) is None


@pytest.mark.engine
def test_command_attribute_is_the_users_command_line(tmp_path, yade_available):
    out = str(tmp_path / "r.h5")
    args = ["run", "--quiet", "--set", "specimen=none", "--set", "duration=5e-5", "--out", out]
    assert shpb(*args).returncode == 0
    assert _attrs(out)["command"] == "shpb " + " ".join(args)


# ------------------------------------------------------------------------------------------------
# the engine-neutral package imports no engine
# ------------------------------------------------------------------------------------------------
# what only an engine process may import: the engines themselves and the adapters (an engine's
# folder holds its plugin declaration, engine.py, which imports none of them)
ENGINE_MODULES = ("yade", "yade_scripts.yade_adapter", "yade_scripts.quick_start", "yade_scripts.signal_tape",
                  "yade_scripts.shpb", "yade_scripts.pack",
                  "yade_scripts.calibrate", "yade_scripts.calibrate_lattice", "yade_scripts.bench_step",
                  "liggghts_inputs.shpb_liggghts")


def _modules():
    return sorted(m.name for m in pkgutil.walk_packages(shpbkit.__path__, "shpbkit."))


def test_no_module_of_shpbkit_imports_an_engine_statically():
    bad = []
    for name in _modules():
        spec = __import__("importlib").util.find_spec(name)
        tree = ast.parse(open(spec.origin).read())
        for node in ast.walk(tree):
            mods = []
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                mods = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Constant) and isinstance(node.value, str) and "libliggghts.so" in node.value:
                bad.append((name, node.value))
            bad += [(name, m) for m in mods if any(m == e or m.startswith(e + ".") for e in ENGINE_MODULES)]
    assert bad == []


def test_importing_every_module_of_shpbkit_loads_no_engine():
    code = ("import importlib, sys, json\n"
            f"mods = {_modules()!r}\n"
            "for m in mods: importlib.import_module(m)\n"
            f"eng = [m for m in sys.modules if any(m == e or m.startswith(e + '.') for e in {ENGINE_MODULES!r})]\n"
            "libs = [l for l in open('/proc/self/maps').read().split() if 'liggghts' in l or 'libmpi' in l]\n"
            "print(json.dumps({'n': len(mods), 'engines': eng, 'libs': sorted(set(libs))}))\n")
    env = E.engine_env("yade")           # YADE importable: had a module imported it, it would load
    p = subprocess.run(["/usr/bin/python3", "-c", code], capture_output=True, text=True, env=env, cwd=ROOT,
                       timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    r = json.loads(p.stdout.splitlines()[-1])
    assert r["n"] >= 15 and r["engines"] == [] and r["libs"] == []


# ------------------------------------------------------------------------------------------------
# what both engines share
# ------------------------------------------------------------------------------------------------
def test_parabolic_criterion_closed_form():
    """tau^2 = (m-1) S_t (S_t - N): on the parabola and N >= S_t fail, inside it holds; per bond."""
    bm = math.sqrt(1 + 8.0) - 1           # n = 8: m - 1 = 2
    St = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    N = np.array([1.0, -2.0 * 2, 0.0, 0.0, 4.0 * (1 - 1e-9), -10.0])
    tau_env = np.sqrt(bm * St * (St - N))
    tau = np.array([0.0, tau_env[1] * (1 + 1e-12), tau_env[2] * (1 - 1e-9), tau_env[3] * (1 + 1e-9), 0.0, 0.0])
    got = CR.violated(N, tau ** 2, St, CR.envelope(St, bm))
    assert got.tolist() == [True, True, False, True, False, False]
    # pure shear strength sqrt(m-1) S_t
    assert CR.violated(0.0, (math.sqrt(bm) * 2.0) ** 2, 2.0, bm * 2.0)
    assert not CR.violated(0.0, (math.sqrt(bm) * 2.0 * (1 - 1e-9)) ** 2, 2.0, bm * 2.0)


def test_failure_mode_rule_scalar_and_vectorised_agree():
    bm = 2.0
    rng = np.random.default_rng(0)
    N = rng.uniform(-3, 1.2, 500)
    St = rng.uniform(0.5, 2.0, 500)
    tau = rng.uniform(0, 3, 500)
    vec = CR.failure_mode(N, tau, St, bm)
    sca = [CR.failure_mode(float(a), float(b), float(c), bm) for a, b, c in zip(N, tau, St)]
    assert vec.tolist() == sca
    assert CR.failure_mode(1.0, 0.0, 1.0, bm) == CR.TENSILE                 # pure tension
    assert CR.failure_mode(0.0, math.sqrt(bm), 1.0, bm) == CR.SHEAR         # pure shear
    assert CR.failure_mode(-1.0, 0.0, 1.0, bm) == CR.SHEAR                  # compression: shear
    # tension, tensile utilisation 0.5 against shear utilisation 0.6: shear
    assert CR.failure_mode(0.5, 0.6 * math.sqrt(bm), 1.0, bm) == CR.SHEAR


def test_liggghts_scene_takes_each_bonds_own_strength():
    """Bonds with different S_t (seeded scatter): the LIGGGHTS layout keeps each bond's model.inter_St."""
    import dataclasses
    from liggghts_inputs import generate as G
    from shpbkit import model as M
    m = M.build_model(DEFAULTS.replace(ks_kn=0.0))
    St = m.inter_St.copy()
    bi = m.bond_index
    St[bi] = St[bi] * np.linspace(0.5, 1.5, len(bi))
    m2 = dataclasses.replace(m, inter_St=St)
    L = G.layout(m2)
    rows = [r for r in L["interactions"] if r[4] >= 0]        # (t1, t2, geom, cls, bond, kn, ks, tan, adh, St, ...)
    got = np.array([r[9] for r in rows])
    assert [r[4] for r in rows] == list(range(len(bi))) and np.array_equal(got, St[bi])


def test_recording_step_and_snapshot_arithmetic():
    from shpbkit import model as M
    from shpbkit.recording import Recording
    from postprocess.schema import ENERGY_TERMS
    p = DEFAULTS.replace(duration=1.0e-4, output_interval=2e-6)
    m = M.build_model(p)
    dt = 0.3e-6
    r = Recording(m, dt)
    assert r.n_steps == math.ceil(1.0e-4 / 0.3e-6) == 334
    assert r.every == round(2e-6 / 0.3e-6) == 7
    snaps = [it for it in range(r.n_steps) if r.snapshot(it) is not None]
    assert snaps == list(range(0, 334, 7)) and len(snaps) == r.n_snapshots
    assert [r.snapshot(it) for it in snaps] == list(range(len(snaps)))
    assert r.grain_position.shape == (r.n_snapshots, 85, 2) and r.bond_intact.shape == (r.n_snapshots, 216)
    due = [it for it in range(r.n_steps) if r.progress_due(it)]
    assert due == list(range(0, 334, 334 // 20)) + [333]     # every 16 steps and the last one
    assert r.progress_line(333) == "PROGRESS 100.0% t =    99.9 us, broken bonds 0"
    assert MSG.progress_percent(r.progress_line(166)) == 50.0
    for k, name in enumerate(ENERGY_TERMS):
        r.energy[name][:] = k + 1.0
    r.finish()
    assert np.all(r.energy["total"] == sum(range(1, len(ENERGY_TERMS) + 1)))


@pytest.mark.parametrize("text", ['x __import__("os").system("touch /tmp/p")#', "x '/tmp/elsewhere.h5'#",
                                  "a b/r#1 é ø \\ \" '\n", ""])
def test_job_line_carries_any_text_verbatim(text):
    job = MSG.Job(engine="yade", params=DEFAULTS.to_dict(), out="/tmp/" + text, options={"mpi_ranks": 1},
                  description=text, command=text)
    line = MSG.job_line(job)
    assert "\n" not in line and line.isascii()
    assert MSG.read_job(line) == job


def test_options_are_frozen_and_validated():
    import dataclasses
    o = E.EngineOptions()
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.mpi_ranks = 2
    for kw in ({"mpi_ranks": 0}, {"mpi_ranks": 1.5}, {"mpi_ranks": True}, {"mpi_ranks": float("nan")},
               {"face_radius": 300.0}, {"drop_bond_shear": 1}):
        with pytest.raises((OptionError, TypeError)):
            E.EngineOptions(**kw) if "face_radius" not in kw else E.EngineOptions.from_dict(kw)
    assert E.parse_options(["mpi_ranks=2", "drop_bond_shear=yes"]) == E.EngineOptions(mpi_ranks=2,
                                                                                      drop_bond_shear=True)


@pytest.mark.engine
@pytest.mark.parametrize("engine", ["yade", "liggghts"])
def test_the_engine_process_builds_the_model_once(tmp_path, engine):
    """One model per run in the engine process (its critical time step is cached on it): the
    LIGGGHTS driver once built it twice, solving the eigenvalue problem twice."""
    out = tmp_path / "r.h5"
    assert engine_script("build_count.py", engine, out, engine=engine, timeout=300, cwd=tmp_path)["builds"] == 1
    assert out.exists()


def res_is_toy_only_there(kit):
    """The copy differs from the kit by the toy folder and one import line, nothing else."""
    import difflib
    a = open(os.path.join(ROOT, "shpbkit", "engines", "__init__.py")).read().splitlines()
    b = (kit / "shpbkit" / "engines" / "__init__.py").read_text().splitlines()
    added = [l for l in difflib.ndiff(a, b) if l.startswith(("+ ", "- "))]
    return len(added) == 1 and all(l.startswith("+ ") for l in added)


def _kit_with_a_third_engine(dest):
    """A copy of the kit with the toy engine added the way docs/engines.md says: its folder
    (toy_inputs/: its engine.py registers it) and, in shpbkit/engines/__init__.py, its import line."""
    import shutil
    skip = shutil.ignore_patterns("__pycache__", "*.pyc")
    for d in ("shpbkit", "postprocess", "yade_scripts", "liggghts_inputs"):
        shutil.copytree(os.path.join(ROOT, d), dest / d, ignore=skip)
    shutil.copy2(os.path.join(ROOT, "shpb"), dest / "shpb")
    shutil.copytree(os.path.join(ROOT, "tests", "engine_scripts", "toy_inputs"), dest / "toy_inputs", ignore=skip)
    init = dest / "shpbkit" / "engines" / "__init__.py"
    text = init.read_text()
    anchor = "import liggghts_inputs.engine  # noqa: E402,F401\n"
    assert text.count(anchor) == 1
    init.write_text(text.replace(anchor, anchor + "import toy_inputs.engine  # noqa: E402,F401\n"))
    return dest


def test_a_third_engine_is_one_folder_and_a_registry_line(tmp_path):
    """A copy of the kit plus tests/engine_scripts/toy_inputs (engine.py + adapter.py) and its
    import line: without any other change the command line and the sweep offer it, its
    capabilities are enforced, and it writes a valid result through the launcher, the job line and
    Engine.run's template (Recording, simulate, write_run with its own name and version)."""
    from postprocess.schema import read_result, validate
    kit = _kit_with_a_third_engine(tmp_path / "kit")
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)

    def shpb(*args, env=None):  # noqa: F811  (the copy's command line)
        return subprocess.run([str(kit / "shpb"), *map(str, args)], capture_output=True, text=True,
                              env=env if env is not None else dict(os.environ), timeout=300)
    h = shpb("run", "--help", env=env)
    assert h.returncode == 0 and "toy" in h.stdout
    assert "toy" not in subprocess.run([os.path.join(ROOT, "shpb"), "run", "--help"], capture_output=True,
                                       text=True, timeout=120).stdout    # only where the line is
    assert res_is_toy_only_there(kit)
    bad = shpb("run", "--engine", "toy", "--set", "alpha=1", "--set", "ks_kn=0", "--out", str(tmp_path / "b.h5"),
               env=env)
    assert bad.returncode == 2 and "'alpha'" in bad.stderr and "toy" in bad.stderr
    out = tmp_path / "r.h5"
    r = shpb("run", "--quiet", "--engine", "toy", "--set", "ks_kn=0", "--set", "duration=2e-5", "--out", str(out),
             env=env)
    assert r.returncode == 0, r.stderr
    validate(str(out))
    res = read_result(str(out))
    assert res["attrs"]["engine"] == "toy" and json.loads(res["attrs"]["engine_options"]) == {}
    assert res["attrs"]["engine_version"] == "toy 0" and res["run"]["integrator"] == "none (nothing moves)"
    e0 = 0.5 * res["geometry"]["striker_mass"] * res["params"]["v0"] ** 2
    assert np.allclose(res["energy/total"], e0, rtol=1e-12)
    table = tmp_path / "t.table"
    table.write_text("description ks_kn duration\none 0 2e-5\n")
    s = shpb("sweep", str(table), "--engine", "toy", "--out", str(tmp_path / "sw"), "--no-figures", "--quiet", env=env)
    assert s.returncode == 0, s.stderr
    assert [f for f in os.listdir(tmp_path / "sw" / "runs") if f.endswith(".h5")]
