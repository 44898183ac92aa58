"""Writing a simulation's result file: the engine-neutral part shared by both adapters.

An adapter records the same arrays on either engine (signals every step, snapshots, energies,
failures); :func:`write_run` adds everything the model knows (geometry, bonds, stiffnesses,
calibration) and the provenance, and writes it through :mod:`postprocess.schema` (atomically)."""
from __future__ import annotations

import math
import time
from typing import Dict, Optional

import numpy as np

from . import model as M
from postprocess.provenance import kit_version, user_command
from .fingerprint import physics_sha256
from .recording import Recording

SIGN_CONVENTION = ("bar strains tension positive; P1, P2, specimen stress and strain compression positive; "
                   "failure N tension positive; x from striker to transmitter")


def write_run(model: M.Model, out: str, rec: Recording, run_attrs: Dict, engine: str, engine_version: str,
              description: str = "", options: Optional[Dict] = None, command: Optional[str] = None) -> str:
    """Write the result of one run: ``rec`` (finished: :meth:`Recording.finish`) and everything the
    model knows; ``run_attrs`` the engine's own /run attributes; ``options`` the engine options it
    read (root attribute ``engine_options``); ``command`` the user's command line (default: this
    process's)."""
    from postprocess import schema
    p = model.params
    sig, snap_t, energy, failures = rec.sig, rec.snap_t, rec.energy, rec.failures
    gpos, gvel, grot, intact = rec.grain_position, rec.grain_velocity, rec.grain_rotation, rec.bond_intact
    ds = {"time": sig["time"], "bars/incident_gauge_strain": sig["eps_i"],
          "bars/transmitted_gauge_strain": sig["eps_t"], "interface/P1": sig["P1"], "interface/P2": sig["P2"],
          "bars/incident_face_x": sig["x1"], "bars/transmitted_face_x": sig["x2"],
          "bars/incident_gauge_velocity": sig["v_i"], "bars/transmitted_gauge_velocity": sig["v_t"],
          "snapshots/time": snap_t, "snapshots/grain_position": gpos, "snapshots/grain_velocity": gvel,
          "snapshots/grain_rotation": grot, "snapshots/bond_intact": intact, "energy/time": snap_t}
    for k, v in energy.items():
        ds["energy/" + k] = v
    bi = model.bond_index
    nb = len(model.kind) - len(model.ids_grains)
    pairs = model.inter_pairs[bi] - nb if len(bi) else np.zeros((0, 2), dtype=int)
    f = failures
    ds["failures/time"] = np.array([x[0] for x in f], dtype=float)
    ds["failures/bond"] = np.array([x[1] for x in f], dtype=np.int32)
    ds["failures/grain1"] = np.array([pairs[x[1], 0] for x in f], dtype=np.int32)
    ds["failures/grain2"] = np.array([pairs[x[1], 1] for x in f], dtype=np.int32)
    ds["failures/mode"] = np.array([x[2] for x in f], dtype=np.int8)
    ds["failures/N"] = np.array([x[3] for x in f], dtype=float)
    ds["failures/tau"] = np.array([x[4] for x in f], dtype=float)
    g = model.ids_grains
    ds["geometry/grain_initial_position"] = model.pos[g] if len(g) else np.zeros((0, 2))
    ds["geometry/grain_radius"] = model.radius[g]
    corner = np.zeros(len(g), dtype=np.uint8)
    corner[:model.n_corner if len(g) else 0] = 1  # corner grains come first (model.lattice_positions)
    ds["geometry/grain_corner"] = corner
    ds["geometry/bond_pairs"] = pairs.astype(np.int32)
    ds["geometry/bond_type"] = (model.inter_kind[bi] == M.BOND_BD).astype(np.int8)
    ds["geometry/bond_S_t"] = model.inter_St[bi]
    gi, gt = model.gauge_to_face
    F = math.pi * p.bar_diameter ** 2 / 4
    geom = dict(c0=model.c0, c0_paper=5170.0, bar_EF=p.bar_EF, bar_area=F, bar_E=p.bar_EF / F,
                bar_density=p.bar_mass / (F * p.bar_length), bar_diameter=p.bar_diameter, bar_length=p.bar_length,
                incident_gauge_to_face=gi, transmitted_gauge_to_face=gt, specimen_length=p.specimen_length,
                specimen_area=model.F_SA, specimen_mass=p.specimen_mass, grain_spacing=model.s,
                grain_diameter=model.D, element_length=model.element_length, element_mass=model.element_mass,
                element_stiffness=model.k_link, n_elements=p.bar_elements, striker_elements=model.n_striker,
                striker_mass=model.m_striker, striker_length=p.striker_length)
    run_attrs = dict(run_attrs, kn_ab=model.kn_ab, ks_ab=model.ks_ab, kn_bd=model.kn_bd, ks_bd=model.ks_bd,
                     S_t=model.S_t, c_K=model.calibration["c_K"], c_S=model.calibration["c_S"],
                     K_target=model.K_target, F_t_target=model.F_t_target)
    # what the model does not define (a specimen's strength and calibration without a specimen) is
    # left out rather than stored as NaN
    run_attrs = {k: v for k, v in run_attrs.items()
                 if not (isinstance(v, float) and not math.isfinite(v))}
    attrs = dict(schema_version=schema.SCHEMA_VERSION, source="simulation", engine=engine,
                 engine_version=engine_version, kit_version=kit_version(), physics_sha256=physics_sha256(),
                 params=p.to_dict(),
                 description=description, created=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                 command=user_command() if command is None else command, sign_convention=SIGN_CONVENTION,
                 engine_options=dict(options or {}))
    return schema.write_result(out, ds, attrs, {"geometry": geom, "run": run_attrs})
