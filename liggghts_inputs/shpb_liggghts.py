# -*- coding: utf-8 -*-
"""The paper's modified split Hopkinson bar on LIGGGHTS: one run, one HDF5 result file.

LIGGGHTS (its shared library /lib/x86_64-linux-gnu/libliggghts.so.3, driven through ctypes) holds
the atoms and integrates them (fix nve for the bar elements, fix nve/sphere for the grains); the
kit's C++ add-on (liggghts_inputs/addon/shpb_addon.cpp, compiled on this machine by
liggghts_inputs/addon.py) adds the fix ``shpb/model``, which evaluates every interaction of the
model with YADE's CohFrict formulas (bar links, specimen bonds with normal and shear springs, the
grain-grain and grain-face frictional contacts, the striker contact), checks the kit's parabolic
criterion on every intact bond after the force evaluation, and records the signals every step and
the snapshots (energies included) in C++ buffers.  LIGGGHTS runs natively (``run N`` in chunks of
one progress interval); the driver copies the buffers after each chunk.

Adapter contract (shpbkit.engines.base.Engine.run): :func:`engine_version`, :func:`simulate`,
:func:`relaunch`; the template (parse, check, build, record, write) is the base class's.

The scene's files go to a private temporary folder (removed at the end), so two runs with the same
``--out`` never share one.  Serial, the process sets OMPI_MCA_ess_singleton_isolated=1 and
OMPI_MCA_btl=self,vader before libmpi starts: no orted, no TCP transport, no listening socket.
"""
from __future__ import annotations

import ctypes
import math
import os
import shutil
import sys
import tempfile
import time

if __package__ in (None, ""):  # run as a script: the kit's root on the path
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from liggghts_inputs.engine import SERIAL_MPI_ENV  # noqa: E402

LIB = os.environ.get("SHPB_LIGGGHTS_LIB", "/lib/x86_64-linux-gnu/libliggghts.so.3")


def mpi_rank_size():
    r = os.environ.get("OMPI_COMM_WORLD_RANK") or os.environ.get("PMI_RANK") or "0"
    s = os.environ.get("OMPI_COMM_WORLD_SIZE") or os.environ.get("PMI_SIZE") or "1"
    return int(r), int(s)


# ---------------------------------------------------------------------------------------------------
class Liggghts:
    """Minimal ctypes binding (the functions of Debian's libliggghts-dev library.h we need)."""

    def __init__(self, args=(), session_dir=None):
        if mpi_rank_size()[1] == 1:   # serial: no orted, no TCP transport (nothing listens)
            for k, v in SERIAL_MPI_ENV.items():
                os.environ.setdefault(k, v)
            if session_dir:           # OpenMPI's session files inside the run's private folder
                os.environ["OMPI_MCA_orte_tmpdir_base"] = session_dir
        try:  # OpenMPI's plugins need libmpi's symbols global
            ctypes.CDLL("libmpi.so.40", mode=ctypes.RTLD_GLOBAL)
        except OSError:
            pass
        self.lib = ctypes.CDLL(LIB, mode=ctypes.RTLD_GLOBAL)
        L = self.lib
        L.lammps_open_no_mpi.argtypes = [ctypes.c_int, ctypes.POINTER(ctypes.c_char_p), ctypes.POINTER(ctypes.c_void_p)]
        L.lammps_command.argtypes = [ctypes.c_void_p, ctypes.c_char_p]
        L.lammps_command.restype = ctypes.c_char_p
        L.lammps_file.argtypes = [ctypes.c_void_p, ctypes.c_char_p]
        L.lammps_close.argtypes = [ctypes.c_void_p]
        argv = [b"liggghts"] + [a.encode() for a in args]
        arr = (ctypes.c_char_p * len(argv))(*argv)
        self.ptr = ctypes.c_void_p()
        L.lammps_open_no_mpi(len(argv), arr, ctypes.byref(self.ptr))

    def command(self, cmd: str):
        self.lib.lammps_command(self.ptr, cmd.encode())

    def file(self, path: str):
        self.lib.lammps_file(self.ptr, path.encode())

    def close(self):
        self.lib.lammps_close(self.ptr)


_VERSION = {}


def _liggghts_version() -> str:
    """LIGGGHTS's version: the installed Debian package's (the library the add-on links against)."""
    if "v" in _VERSION:
        return _VERSION["v"]
    try:
        import subprocess
        out = subprocess.run(["dpkg-query", "-W", "-f=${Version}", "libliggghts3"], capture_output=True, text=True,
                             timeout=30).stdout.strip()
        if out:
            _VERSION["v"] = f"LIGGGHTS-PUBLIC 3.8 (Debian libliggghts3 {out})"
            return _VERSION["v"]
    except (OSError, ValueError):
        pass
    return "LIGGGHTS-PUBLIC (unknown version)"


def engine_version() -> str:
    from liggghts_inputs import addon
    return f"{_liggghts_version()} (+ kit add-on shpb/model {addon.source_hash()})"


WORKDIR_PREFIX = "shpb-liggghts-"


def private_workdir() -> str:
    """A new private folder (mode 0700) in TMPDIR for one run's scene files and OpenMPI's session
    files, named with this process's id; folders of processes that no longer exist (killed runs)
    are removed first."""
    from postprocess.schema import clean_dead_folders
    clean_dead_folders(tempfile.gettempdir(), WORKDIR_PREFIX)
    return tempfile.mkdtemp(prefix=f"{WORKDIR_PREFIX}{os.getpid()}-")


def _arr(values, ctype):
    return (ctype * len(values))(*values) if len(values) else (ctype * 1)()


def configure(A, fix, L, dt, n_steps, every):
    """Pass the scene's constants (generate.layout) to the add-on's fix."""
    n = L["natoms"]
    A.shpb_set_atoms(fix, n, _arr(L["role"], ctypes.c_int), _arr(L["mass"], ctypes.c_double),
                     _arr(L["radius"], ctypes.c_double), _arr(L["inertia"], ctypes.c_double),
                     len(L["grains"]), _arr(L["grains"], ctypes.c_int))
    p = [dt, L["EF"], L["bm"], L["a"] / 2, L["face_half_x"], L["face_H"], L["kn_gg"], L["ks_gg"], L["tan_gg"],
         L["kn_gf"], L["ks_gf"], L["tan_gf"], L["cell"]]
    q = [n_steps, every, *L["gauge_inc"], *L["gauge_tr"], L["face_inc"], L["face_tr"], L["inc_last"],
         L["tr_first"]]
    A.shpb_set_params(fix, _arr(p, ctypes.c_double), _arr(q, ctypes.c_int))
    for row in L["interactions"]:
        if A.shpb_add_interaction(fix, *row) < 0:
            raise RuntimeError("ERROR: the add-on refused a bond out of model order")
    for t1, t2, kn, ks, tp in L["bar_pairs"]:
        A.shpb_add_bar_pair(fix, t1, t2, kn, ks, tp)
    A.shpb_configure_done(fix)


class Scene:
    """A LIGGGHTS instance with the model loaded and the add-on's fix configured (also for tests:
    ``Scene(model, dt, n_steps)``; ``step_to(it)`` advances natively until step ``it`` is done)."""

    def __init__(self, model, dt, n_steps, every=None, drop_bond_shear=False, workdir=None):
        from liggghts_inputs import addon
        from liggghts_inputs import generate as G
        self.A = addon.load()
        self.own_dir = workdir is None
        self.dir = workdir or private_workdir()
        _, self.L, _, _ = G.write_case(model, self.dir, dt=dt, drop_bond_shear=drop_bond_shear)
        self.log = os.path.join(self.dir, "log.liggghts")
        self.lmp = Liggghts(["-screen", "none", "-log", self.log, "-echo", "none"], session_dir=self.dir)
        self.A.shpb_register(self.lmp.ptr)
        cwd = os.getcwd()
        os.chdir(self.dir)
        try:
            self.lmp.file("in.setup")
        finally:
            os.chdir(cwd)
        self.fix = self.A.shpb_fix(self.lmp.ptr, b"shpb")
        if not self.fix:
            raise RuntimeError(f"ERROR: LIGGGHTS did not create the add-on's fix (log: {self._log_tail()})")
        self.n_steps, self.every = n_steps, every or n_steps
        self.G, self.B = len(self.L["grains"]), self.L["n_bonds"]
        configure(self.A, self.fix, self.L, dt, n_steps, self.every)
        self.done = -1      # last step evaluated

    def _log_tail(self):
        try:
            with open(self.log) as f:
                return " | ".join(f.read().splitlines()[-3:])
        except OSError:
            return "no log"

    def step_to(self, it):
        """Run until step ``it`` (0-based, it < n_steps) has been evaluated and recorded."""
        if it <= self.done:
            return
        if self.done < 0:
            self.lmp.command(f"run {it} pre yes post no")
        else:
            self.lmp.command(f"run {it - self.done} pre no post no")
        got = self.A.shpb_last_step(self.fix)
        if got != it:
            raise RuntimeError(f"ERROR: LIGGGHTS stopped at step {got} instead of {it} (log: {self._log_tail()})")
        self.done = it

    def signals(self, it0, n):
        out = np.zeros((n, 8))
        self.A.shpb_signals(self.fix, it0, n, out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
        return out

    def failures(self, k0=0):
        n = self.A.shpb_nfail(self.fix) - k0
        out = np.zeros((max(n, 0), 5))
        if n > 0:
            self.A.shpb_failures(self.fix, k0, n, out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
        return out

    def snapshot(self, k):
        pos = np.zeros((self.G, 2)); vel = np.zeros((self.G, 2)); rot = np.zeros(self.G)
        intact = np.zeros(self.B, dtype=np.uint8); en = np.zeros(12)
        D = ctypes.POINTER(ctypes.c_double)
        self.A.shpb_snapshot(self.fix, k, pos.ctypes.data_as(D), vel.ctypes.data_as(D), rot.ctypes.data_as(D),
                             intact.ctypes.data_as(ctypes.POINTER(ctypes.c_ubyte)), en.ctypes.data_as(D))
        return pos, vel, rot, intact, en

    def interaction_state(self, idx):
        out = np.zeros(9)
        self.A.shpb_interaction_state(self.fix, idx, out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
        return out

    def close(self):
        try:
            self.lmp.close()
        finally:
            if self.own_dir:
                shutil.rmtree(self.dir, ignore_errors=True)


# ---------------------------------------------------------------------------------------------------
def simulate(model, rec, options, emit):
    """Advance ``model`` for rec.n_steps steps of rec.dt and fill ``rec``; the engine's /run
    attributes (rank 0)."""
    from postprocess.schema import ENERGY_TERMS
    rank, size = mpi_rank_size()
    if size > 1:
        raise RuntimeError("ERROR: mpi_ranks: the kit's LIGGGHTS add-on runs on one process (docs/crosscheck.md)")
    n, every = rec.n_steps, rec.every
    sc = Scene(model, rec.dt, n, every, drop_bond_shear=bool(getattr(options, "drop_bond_shear", False)))
    try:
        sig = rec.sig
        has_v = "v_i" in sig
        done = 0            # steps copied
        nfail = 0
        nsnap = 0
        bounds = sorted({it for it in range(n) if rec.progress_due(it)} | {n - 1})
        chunk = 20          # steps per native run, adapted to ~0.05 s of wall time: a SIGTERM (the
        #                     kit gone) is handled between two runs, so the private folder goes too
        for it in bounds:
            while sc.done < it:
                t0 = time.time()
                target = it if sc.done < 0 and it == 0 else min(it, max(sc.done, 0) + chunk)
                sc.step_to(target)
                el = time.time() - t0
                chunk = max(1, min(100000, int(chunk * (0.05 / el if el > 0 else 2.0)) or 1))
            S = sc.signals(done, it + 1 - done)
            sl = slice(done, it + 1)
            sig["time"][sl] = np.arange(done, it + 1) * rec.dt
            for c, name in enumerate(("eps_i", "eps_t", "P1", "P2", "x1", "x2")):
                sig[name][sl] = S[:, c]
            if has_v:
                sig["v_i"][sl] = S[:, 6]
                sig["v_t"][sl] = S[:, 7]
            done = it + 1
            for t, b, mode, N, tau in sc.failures(nfail):
                rec.fail(float(t), int(b), int(mode), float(N), float(tau))
            nfail = len(rec.failures)
            while nsnap * every <= it:
                pos, vel, rot, intact, en = sc.snapshot(nsnap)
                rec.snap_t[nsnap] = nsnap * every * rec.dt
                rec.grain_position[nsnap] = pos
                rec.grain_velocity[nsnap] = vel
                rec.grain_rotation[nsnap] = rot
                rec.bond_intact[nsnap] = intact
                for j, name in enumerate(ENERGY_TERMS):
                    rec.energy[name][nsnap] = en[j]
                nsnap += 1
            rec.tick(it)
    finally:
        sc.close()
    return dict(mpi_processes=size,
                stepping="native run N in chunks of one progress interval (kit add-on fix shpb/model)",
                integrator="LIGGGHTS velocity Verlet (fix nve for bars, nve/sphere for grains)",
                contact_law="kit add-on shpb/model: YADE's Law2_ScGeom6D_CohFrictPhys_CohesionMoment "
                            "(Ig2_Sphere_Sphere_ScGeom6D, Ig2_Box_Sphere_ScGeom6D geometry) + kit parabolic "
                            "criterion",
                bar_face="flat face (YADE's Box geometry, computed in the add-on)",
                bond_shear_stiffness_used=0.0 if getattr(options, "drop_bond_shear", False) else model.ks_ab,
                grain_inertia_factor=0.5)


def relaunch(job, options, emit) -> bool:
    """No relaunch: the add-on runs serially (mpi_ranks > 1 is refused by the engine's check)."""
    return False


# ---------------------------------------------------------------------------------------------------
def _print(line):
    print(line, flush=True)


def main():
    """Standalone: the base case, or the row of YADE_BATCH=TABLE:LINE (read by shpbkit.table, the
    kit's one table reader; columns are model parameters and ``out``) -> one result file, through
    the engine's run template (shpbkit.engines.base.Engine.run)."""
    from shpbkit.engines import get_engine
    from shpbkit.engines import messages as MSG
    from shpbkit.params import DEFAULTS
    from postprocess.provenance import user_command
    spec = os.environ.get("YADE_BATCH", "")
    params, desc, out = DEFAULTS, "", ""
    if spec:
        from shpbkit.table import read_table
        path, line = spec.rsplit(":", 1)
        row = next(j for j in read_table(path) if j.line == int(line))
        params, desc, out = row.params, row.description, str(row.knobs.get("out", "") or "")
    out = os.path.abspath(out or (desc or "shpb_base") + ".h5")
    job = MSG.Job(engine="liggghts", params=params.to_dict(), out=out, description=desc, command=user_command())
    res = get_engine("liggghts").run(job, _print)
    if res:
        print(f"RESULT {res}", flush=True)


if __name__ == "__main__":
    main()
