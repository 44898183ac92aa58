"""LIGGGHTS input for the kit's SHPB model, generated from the engine-neutral model.

``write_case(params, folder)`` writes, from :func:`shpbkit.model.build_model`:

  shpb.data      one atom per model body (atom tag = model body id + 1): bar elements (type 1) and
                 grains (type 2), positions, diameters and initial velocities;
  in.setup       styles, groups, the integrators and the kit's fix ``shpb/model`` (the C++ add-on,
                 liggghts_inputs/addon/shpb_addon.cpp), everything up to the run;
  layout.json    the constants the driver (shpb_liggghts.py) passes to the add-on.

Command line (cases named as in the YADE scripts; see shpbkit.cases.CASES):
  /usr/bin/python3 -m liggghts_inputs.generate CASE FOLDER [--set KEY=VALUE ...]
The scene needs the add-on, which the ``liggghts`` executable cannot load: the kit runs it through
the library (``./shpb run --engine liggghts``).

Mapping (docs/crosscheck.md has the list and the measured effect of each difference)
  * every body is a granular atom of the model's radius; its mass is set exactly (the add-on writes
    LIGGGHTS's rmass and radius from the model; the data file's density is a placeholder);
  * bar and striker elements: ``fix nve`` (no rotation), ``fix setforce NULL 0 0`` (x only);
  * grains: ``fix nve/sphere`` in ``dimension 2`` (LIGGGHTS 3.8's fix nve/sphere uses the disk
    inertia 0.5 m R^2 in 2D, the model's), ``fix enforce2d``;
  * every interaction (bar links, specimen bonds, striker contact, grain-grain and grain-face
    contacts, the bar faces as YADE's flat Box faces) is evaluated by the add-on with YADE's
    CohFrict formulas; there is no pair style and no bond style.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys

if __package__ in (None, ""):
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from shpbkit import model as M  # noqa: E402
from shpbkit.cases import CASES, case_params  # noqa: E402,F401  (the named cases live in the kit)

T_BAR, T_GRAIN = 1, 2
# adhesion [N] of links and intact bonds: the law never breaks them (the kit's criterion does), as
# yade_adapter.BIG
BIG = 1e30
# interaction geometry (shpb_addon.cpp)
SPHERE_SPHERE, BOX_SPHERE = 0, 1
# energy classes (shpb_addon.cpp Cls)
C_STRIKER, C_INCIDENT, C_TRANSMITTED, C_SPECIMEN, C_CONTACTS = range(5)


def _r(x):
    return repr(float(x))


def ip2_kn_ks(E1, R1, V1, E2, R2, V2):
    """YADE's Ip2_CohFrictMat_CohFrictMat_CohFrictPhys stiffnesses of a new contact (same operation
    order, so the same doubles): kn = 2 E1 R1 E2 R2 / (E1 R1 + E2 R2), ks likewise with E V."""
    kn = 2.0 * E1 * R1 * E2 * R2 / (E1 * R1 + E2 * R2)
    ks = 2.0 * E1 * R1 * V1 * E2 * R2 * V2 / (E1 * R1 * V1 + E2 * R2 * V2) if (V1 and V2) else 0.0
    return kn, ks


def layout(model: M.Model, drop_bond_shear: bool = False):
    """Everything the driver passes to the add-on (pure numbers, no files).  Atom tag = body + 1.
    Each specimen bond keeps its own tensile limit (``model.inter_St``)."""
    p = model.params
    a = model.element_length
    k = model.k_link
    nb = len(model.kind)
    lattice = p.specimen != "none"
    faces = {int(b) for b in model.face_body}
    Rg = model.D / 2
    role = [int(kd) for kd in model.kind]     # 0 striker 1 incident 2 transmitted 3 grain
    cls_of_part = {M.STRIKER: C_STRIKER, M.INCIDENT: C_INCIDENT, M.TRANSMITTED: C_TRANSMITTED}
    inter = []            # (t1, t2, geom, cls, bond, kn, ks, tanphi, adhesion, St, env, gauge)
    (gi1, gi2), (gt1, gt2) = model.gauge_links
    gauge = {(int(gi1), int(gi2)): 1, (int(gt1), int(gt2)): 2}
    bm = model.bm
    nbond = 0
    for n_, ((i, j), kd, kn, ks) in enumerate(zip(model.inter_pairs, model.inter_kind, model.inter_kn,
                                                  model.inter_ks)):
        i, j = int(i), int(j)
        if kd == M.LINK:
            g = SPHERE_SPHERE
            if j in faces:           # YADE's dispatcher puts the Box first (goReverse: swapOrder)
                i, j, g = j, i, BOX_SPHERE
            elif i in faces:
                g = BOX_SPHERE
            inter.append((i + 1, j + 1, g, cls_of_part[int(model.kind[i])], -1, float(kn), 0.0, 0.0, BIG,
                          0.0, 0.0, gauge.get((min(i, j), max(i, j)), 0)))
        elif kd in (M.BOND_AB, M.BOND_BD):
            St = float(model.inter_St[n_])
            inter.append((i + 1, j + 1, SPHERE_SPHERE, C_SPECIMEN, nbond, float(kn),
                          0.0 if drop_bond_shear else float(ks), float(p.mu_grain), BIG, St, bm * St, 0))
            nbond += 1
    # new contacts: the materials of yade_adapter.Scene (young chosen so that kn = E R)
    E_g = model.kn_ab / Rg
    kn_gg, ks_gg = ip2_kn_ks(E_g, Rg, p.ks_kn, E_g, Rg, p.ks_kn)
    kn_gf, ks_gf = kn_gg, ks_gg               # Ig2_Box_Sphere: radius1 = radius2 = the sphere's
    tan_gg, tan_gf = math.tan(math.atan(p.mu_grain)), math.tan(math.atan(p.mu))
    E_b = k / (a / 2)
    kn_bb, ks_bb = ip2_kn_ks(E_b, a / 2, 0.0, E_b, a / 2, 0.0)
    inc, tr, stk = model.ids_incident, model.ids_transmitted, model.ids_striker
    bar_pairs = [(int(stk[-1]) + 1, int(inc[0]) + 1, kn_bb, ks_bb, 0.0)] if len(stk) else []
    if not lattice:
        bar_pairs.append((int(inc[-1]) + 1, int(tr[0]) + 1, kn_bb, ks_bb, 0.0))
    grains = [int(g) + 1 for g in model.ids_grains]
    xs = [float(x) for x in model.pos[:, 0]]
    radii = [float(r) for r in model.radius]
    rmax = max(radii[g - 1] for g in grains) if grains else a / 2
    return dict(
        natoms=nb, role=role, mass=[float(v) for v in model.mass], radius=radii,
        inertia=[float(v) for v in model.inertia], grains=grains, interactions=inter, bar_pairs=bar_pairs,
        kn_gg=kn_gg, ks_gg=ks_gg, tan_gg=tan_gg, kn_gf=kn_gf, ks_gf=ks_gf, tan_gf=tan_gf, bm=bm,
        a=a, k=k, EF=p.bar_EF, lattice=lattice, face_half_x=a / 2, face_H=float(model.face_half_height),
        face_inc=int(inc[-1]) + 1 if lattice else 0, face_tr=int(tr[0]) + 1 if lattice else 0,
        inc_last=int(inc[-1]) + 1, tr_first=int(tr[0]) + 1,
        gauge_inc=(int(gi1) + 1, int(gi2) + 1), gauge_tr=(int(gt1) + 1, int(gt2) + 1),
        cell=2 * rmax, n_bonds=nbond,
        xlo=min(xs) - 0.1, xhi=max(xs) + 0.1, ylo=-0.1, yhi=0.1, zlo=-0.01, zhi=0.01,
        skin=min(0.2 * model.D, 0.5e-3) if grains else 0.1 * a,
    )


def data_text(model, L):
    out = ["LIGGGHTS data file: SHPB model generated by liggghts_inputs/generate.py", "",
           f"{L['natoms']} atoms", "2 atom types", "",
           f"{_r(L['xlo'])} {_r(L['xhi'])} xlo xhi", f"{_r(L['ylo'])} {_r(L['yhi'])} ylo yhi",
           f"{_r(L['zlo'])} {_r(L['zhi'])} zlo zhi", "", "Atoms", ""]
    for b in range(L["natoms"]):
        t = T_GRAIN if L["role"][b] == M.GRAIN else T_BAR
        x, y = model.pos[b]
        d = 2 * L["radius"][b]
        out.append(f"{b + 1} {t} {_r(d)} 1000.0 {_r(x)} {_r(y)} 0.0")
    out += ["", "Velocities", ""]
    for b in range(L["natoms"]):
        v = model.velocity[b]
        out.append(f"{b + 1} {_r(v[0])} {_r(v[1])} 0.0 0.0 0.0 0.0")
    return "\n".join(out) + "\n"


def setup_text(model, L, dt):
    p = model.params
    rc = max(L["cell"], 2 * L["a"]) + 2 * L["skin"]
    lines = [
        "# SHPB model (Supel & Zawada), generated by liggghts_inputs/generate.py from shpbkit.model",
        f"# params: {p.to_json()}",
        "units si", "dimension 2", "boundary m m p", "newton off",
        "atom_style sphere", "atom_modify map array sort 0 0.0",
        "communicate single vel yes cutoff " + _r(rc),
        "read_data shpb.data",
        f"group bars type {T_BAR}", f"group grains type {T_GRAIN}",
        f"neighbor {_r(L['skin'])} nsq", "neigh_modify delay 0 every 1 check yes",
        f"timestep {_r(dt)}",
        # the model's forces first (post_force), then the constraints that zero components
        "fix shpb all shpb/model",
        "fix f_bars bars nve",
    ]
    if L["grains"]:
        lines.append("fix f_grains grains nve/sphere")
    lines += ["fix f_1d bars setforce NULL 0.0 0.0", "fix f_2d all enforce2d",
              "thermo_style custom step atoms", "thermo 0"]
    return "\n".join(lines) + "\n"


def write_case(model, folder, dt=None, drop_bond_shear=False):
    """Write shpb.data, in.setup and layout.json for ``model`` (a shpbkit.model.Model, or
    parameters to build one from); return (model, layout, dt, n_steps)."""
    if not isinstance(model, M.Model):
        model = M.build_model(model)
    p = model.params
    dt = M.time_step(model) if dt is None else dt
    nsteps = int(math.ceil(p.duration / dt))
    L = layout(model, drop_bond_shear)
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, "shpb.data"), "w") as f:
        f.write(data_text(model, L))
    with open(os.path.join(folder, "in.setup"), "w") as f:
        f.write(setup_text(model, L, dt))
    meta = dict(L, dt=dt, nsteps=nsteps, params=p.to_dict())
    with open(os.path.join(folder, "layout.json"), "w") as f:
        json.dump(meta, f, indent=0, default=float)
    return model, L, dt, nsteps


def main(argv=None):
    ap = argparse.ArgumentParser(description="write the LIGGGHTS data file and setup script of one case")
    ap.add_argument("case", choices=sorted(CASES))
    ap.add_argument("folder")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args(argv)
    p = case_params(a.case, a.set)
    _, L, dt, n = write_case(p, a.folder)
    print(f"wrote {a.folder}/in.setup (+ shpb.data, layout.json): {L['natoms']} atoms, "
          f"{len(L['interactions'])} interactions, dt = {dt:.4g} s, {n} steps (needs the kit's add-on: "
          f"./shpb run --engine liggghts)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
