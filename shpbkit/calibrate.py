"""``./shpb calibrate``: measure the lattice calibration on YADE and store it in the repository.

Writes shpbkit/calibration.json (read by every run) and docs/calibration.md (target against
achieved, for the docs).  Without --set it recomputes the stored grid: the Table I micro-parameter
sets (n = 3, 8, 24 at the default ks_kn, kbd_kab, bd_strength) and checks the base case and
lam = 0.05, 0.2, sigma_r = 2e6, 30e6.

``--set specimen_resolution=13`` (and/or ``--set specimen=packing --set packing_seed=S``) measures one
specimen geometry: the base micro-parameters of every reading there (or the one set given by the other
--set keys), then checks the base case of every reading on it.  Every geometry's rows are kept
(rows without geometry keys are the paper's lattice, resolution 7: shpbkit/calibration.py).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile

from . import calibration
from .engines import PYTHON, ROOT, engine_env, pump
from .errors import EngineError
from .errors import ParameterError
from .params import DEFAULTS, READINGS, parse_assignments

GRID_N = (3.0, 8.0, 24.0)
STIFFNESS_ONLY = "_stiffness_only"   # a set or check of the spec: the compression test only
KIT = {"reading": "kit"}   # the tension-test reading is the one whose strength the calibration sets
CHECKS = tuple(dict(KIT, **c) for c in ({}, {"lam": 0.05}, {"lam": 0.2}, {"sigma_r": 2e6}, {"sigma_r": 30e6}))
# the paper's reading: its S_t comes from a closed form; the same tension test measures what that gives
PAPER_CHECKS = ({"reading": "paper"},)
DOC = os.path.join(ROOT, "docs", "calibration.md")


def default_spec(extra_sets=()):
    sets = [dict(KIT, n=n) for n in GRID_N] + [{"reading": "paper"}] + list(extra_sets)
    return {"sets": sets, "checks": [dict(c) for c in CHECKS + PAPER_CHECKS]}


def measure(spec, on_line=None):
    script = os.path.join(ROOT, "yade_scripts", "calibrate.py")
    with tempfile.TemporaryDirectory(prefix="shpb-cal-") as tmp:
        sp, out = os.path.join(tmp, "spec.json"), os.path.join(tmp, "out.json")
        json.dump(spec, open(sp, "w"))
        proc = subprocess.Popen([PYTHON, script, sp, out], cwd=tmp, env=engine_env("yade"),
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        tail = []
        pump(proc.stdout, None, on_line, tail)
        if proc.wait() != 0 or not os.path.exists(out):
            raise EngineError("yade", script, tmp, proc.returncode, tail[-1] if tail else "no output")
        return json.load(open(out))


def _row_key(r, keys):
    g = calibration.row_geometry(r)
    return (g["specimen"], g["specimen_resolution"], g.get("packing_seed") or 0) + tuple(r[k] for k in keys)


def _check_key(c):
    d = dict(calibration.GEOMETRY_DEFAULTS, **c["params"])
    return json.dumps(d, sort_keys=True)


def merge(table, new):
    """Replace rows with the same keys (geometry included; a missing geometry key is its default),
    keep the others; the same for the checks (by their parameters)."""
    for name, keys in (("stiffness", calibration.K_KEYS), ("strength", calibration.S_KEYS)):
        fresh = {_row_key(n, keys) for n in new[name]}
        rows = [r for r in table.get(name, []) if _row_key(r, keys) not in fresh]
        table[name] = sorted(rows + new[name], key=lambda r: _row_key(r, keys))
    if new.get("rate_checks"):
        fresh = {_check_key(c) for c in new["rate_checks"]}
        table["rate_checks"] = [c for c in table.get("rate_checks", []) if _check_key(c) not in fresh] \
            + new["rate_checks"]
    if new.get("checks"):
        fresh = {_check_key(c) for c in new["checks"]}
        table["checks"] = [c for c in table.get("checks", []) if _check_key(c) not in fresh] + new["checks"]
    table["engine"] = new["engine"]
    table.pop("note", None)
    return table


def write_atomic(path, text):
    """The schema's atomic writer: a temporary file in the same folder, fsync, rename; ordinary
    permissions (0666 less the umask); on any error no temporary file is left, the old file stays."""
    from postprocess.schema import atomic_text
    return atomic_text(path, text)


def static_platen_stiffness(m) -> float:
    """K_SA [N/m] of the specimen between rigid frictionless platens from a sparse static solve of the
    assembled linear stiffness (shpbkit.stability.assemble): the incident bar fixed, the transmitter
    bar moved rigidly by -delta, face contacts without shear, every grain DOF free but one grain's y.
    The same linear problem the YADE compression test solves dynamically (they agree to 0.1 % at
    resolutions 7 and 13: tests/test_resolution.py); affordable at ~10^4 grains, where the YADE test
    is not (``--static``)."""
    import dataclasses

    import numpy as np
    from scipy.sparse.linalg import spsolve

    from . import model as M
    from .stability import assemble
    ks = m.inter_ks.copy()
    ks[m.inter_kind == M.FACE_CONTACT] = 0.0
    K, _ = assemble(dataclasses.replace(m, inter_ks=ks))
    K = K.tocsr()
    grain = m.kind == M.GRAIN
    ndof = np.where(grain, 3, 1)
    first = np.cumsum(ndof) - ndof
    n = int(ndof.sum())
    u, free = np.zeros(n), np.zeros(n, bool)
    delta = 1e-6
    for off in range(3):
        free[first[grain] + off] = True
    moved = np.concatenate([m.ids_transmitted, [m.face_body[1]]])
    u[first[moved]] = -delta
    free[first[m.ids_grains[0]] + 1] = False
    f, c = np.flatnonzero(free), np.flatnonzero(~free)
    Kff = K[f][:, f].tocsc()
    # a packing may hold loose or dangling grains (zero-stiffness modes that carry no load): a diagonal
    # 1e-12 of the mean stiffness removes the singularity without loading anything (relative effect ~1e-12)
    eps = 1e-12 * float(Kff.diagonal().mean())
    import scipy.sparse as sp
    u[f] = spsolve((Kff + eps * sp.identity(len(f), format="csc")).tocsc(), -(K[f][:, c] @ u[c]))
    return float(u @ (K @ u) / delta ** 2)


def static_stiffness_rows(sets):
    """Stiffness rows (c_K) from :func:`static_platen_stiffness`, marked method 'static solve'."""
    from . import model as M
    from .params import parse_params
    rows = []
    for s in sets:
        p = parse_params(dict({"strength_scatter": 0.0}, **{k: v for k, v in s.items() if k != STIFFNESS_ONLY}))
        m = M.build_model(p, calib={"c_K": 1.0, "c_S": 1.0})
        rows.append(dict(calibration.geometry(p), ks_kn=p.ks_kn, kbd_kab=p.kbd_kab,
                         c_K=static_platen_stiffness(m) / m.kn_ab, method="static solve (sparse)"))
        print(f"calibrated {calibration.geometry(p)} ks_kn={p.ks_kn}: c_K={rows[-1]['c_K']:.6f} (static solve)",
              file=sys.stderr)
    return rows


def _static_check(r) -> str:
    """The YADE test's c_K against the static solve's, for rows up to STATIC_CHECK_MAX_GRAINS grains."""
    if r.get("method"):
        return "static"
    if r["ks_kn"] == 0:
        return "- (free rotations: no static solve)"
    from . import model as M
    from .params import parse_params
    g = calibration.row_geometry(r)
    if M.grain_count(g["specimen_resolution"]) > STATIC_CHECK_MAX_GRAINS:
        return "-"
    p = parse_params({k: v for k, v in dict(g, ks_kn=r["ks_kn"], kbd_kab=r["kbd_kab"]).items() if v is not None})
    m = M.build_model(p, calib={"c_K": 1.0, "c_S": 1.0})
    return f"{100 * (r['c_K'] / (static_platen_stiffness(m) / m.kn_ab) - 1):+.3f} %"


STATIC_CHECK_MAX_GRAINS = 1201


def render_doc(table) -> str:
    lines = ["# Lattice calibration (measured on the engine; regenerate with `./shpb calibrate`)", "",
             f"Engine: {table.get('engine')}.  Quasi-static tests of the 85-grain lattice between platens "
             "(yade_scripts/calibrate_lattice.py): compression between frictionless platens gives "
             "c_K = K_SA/kn_ab; direct tension with glued, laterally free platens gives c_S = F_peak/S_t.  "
             "A run then uses kn_ab = (lam EF / l_SA)/c_K and S_t = sigma_r F_SA / c_S.", "",
             "The same compression test gives the lattice's quasi-static Poisson's ratio (lateral strain of "
             "the outer grain rows over axial strain): rock-like (0.28) at ks/kn = 0.5, the 'kit' reading's.  Every "
             "test here is of the mean bond (strength_scatter = 0).  The 'kit' reading takes S_t from c_S below; "
             "the 'paper' reading takes it from the paper's section argument (docs/model.md) and its check row "
             "shows what that gives in the same tension test: its F_t error is the reading's measured "
             "consequence, not an error of the calibration.", "",
             "Every row is of one specimen geometry: the lattice with N_side corner grains per side "
             "(specimen_resolution; rows stored before resolutions existed carry no geometry key and are the "
             "paper's lattice, 7) or a random packing of that many grains with its packing_seed.  The loading "
             "rates are the same number of specimen periods T = 2 sqrt(m_SA/K_SA) at every resolution (T does "
             "not depend on it); the platen force spread (left against right platen force, relative) shows the "
             "tests stay quasi-static.", "",
             "The last column is the quasi-static check of the stiffness test: c_K from a sparse static solve of "
             "the assembled linear stiffness (shpbkit.calibrate.static_platen_stiffness, the same platens) against "
             "the YADE test's; rows marked 'static' were measured that way (49, 71: the YADE test would cost hours).",
             "", "| specimen | N_side | ks_kn | kbd_kab | c_K [-] | Poisson's ratio [-] | platen spread [-] | "
             "YADE / static solve - 1 |", "|---|---|---|---|---|---|---|---|"]
    geo = lambda r: (lambda g: f"{g['specimen']}" + (f" (seed {g['packing_seed']})" if g.get('packing_seed')  # noqa
                                                     is not None else "") + f" | {g['specimen_resolution']}")(
        calibration.row_geometry(r))
    lines += [f"| {geo(r)} | {r['ks_kn']} | {r['kbd_kab']} | {r['c_K']:.6f} | "
              + (f"{r['poisson']:.3f}" if "poisson" in r and r.get("specimen", "lattice") == "lattice"
                 else "not measured")
              + f" | {r.get('platen_force_spread', float('nan')):.1e} | {_static_check(r)} |" for r in table["stiffness"]]
    lines += ["", "| specimen | N_side | ks_kn | kbd_kab | n | bd_strength | c_S [-] | first bond to fail |",
              "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {geo(r)} | {r['ks_kn']} | {r['kbd_kab']} | {r['n']} | {r['bd_strength']} | {r['c_S']:.5f} | "
              f"{r.get('first_failure')} |" for r in table["strength"]]
    if table.get("rate_checks"):
        lines += ["", "## Loading rate (is the tension test quasi-static?)", "",
                  "The tension test of a stored calibration again at half its loading rate (200 instead of 100 "
                  "specimen periods to the expected failure): a quasi-static test gives the same peak force.", "",
                  "| case | F_peak [N] | F_peak at half the rate [N] | change |", "|---|---|---|---|"]
        for c in table["rate_checks"]:
            name = ", ".join(f"{k}={v}" for k, v in c["params"].items())
            lines.append(f"| {name} | {c['F_peak']:.6g} | {c['F_peak_half_rate']:.6g} | {100 * c['change']:+.3f} % |")
    lines += ["", "## Target against achieved (re-run with the stored numbers)", "",
              "| case | K target [N/m] | K achieved [N/m] | error | F_t target [N] | F_t achieved [N] | error |",
              "|---|---|---|---|---|---|---|"]
    for c in table.get("checks", []):
        name = ", ".join(f"{k}={v}" for k, v in c["params"].items()) or "base case"
        lines.append(f"| {name} | {c['K_target']:.5g} | {c['K_achieved']:.5g} | {100 * c['K_error']:+.3f} % | "
                     f"{c['F_t_target']:.5g} | {c['F_t_achieved']:.5g} | {100 * c['F_t_error']:+.3f} % |")
    return "\n".join(lines) + "\n"


def cmd_calibrate(args):
    if args.set:
        p = parse_assignments(args.set)
        keys = set(calibration.S_KEYS)
        s = {k: getattr(p, k) for k in keys if getattr(p, k) != getattr(DEFAULTS, k)}
        geo = {k: getattr(p, k) for k in ("specimen", "specimen_resolution", "packing_seed")
               if getattr(p, k) != getattr(DEFAULTS, k)}
        if p.specimen == "none":
            raise ParameterError("specimen", p.specimen, "'lattice' or 'packing' (there is nothing to calibrate)")
        if geo and not s:   # one geometry: the base micro-parameters of every reading, and their checks
            # a reading whose S_t is a closed form needs c_K only (no tension test); the checks' tension tests
            # are run up to N_side 13 (above, each costs as much as the calibration: the compression test only)
            closed = {r for r, d in READINGS.items() if d["strength_rule"] != "tension_test"}
            spec = {"sets": [dict(geo, reading=r, **({STIFFNESS_ONLY: True} if r in closed else {}))
                             for r in READINGS],
                    "checks": [dict(geo, reading=r, **({STIFFNESS_ONLY: True} if p.specimen_resolution > 13 else {}))
                               for r in READINGS]}
        else:
            spec = {"sets": [dict(geo, **s)], "checks": []}
    else:
        spec = default_spec()
    if getattr(args, "rate_check", False):
        if not args.set:
            raise ParameterError("--rate-check", "", "with --set KEY=VALUE (the case whose tension test to repeat)")
        spec = {"sets": [], "checks": [], "rate_checks": [{k: v for k, v in parse_assignments(args.set).to_dict().items()
                                                           if v != DEFAULTS.to_dict()[k]}]}
    if getattr(args, "static", False):
        if not args.set:
            raise ParameterError("--static", "", "with --set specimen_resolution=N (one geometry)")
        sets = [s for s in spec["sets"] if READINGS[s.get("reading", "paper")]["strength_rule"] == "section"]
        new = {"stiffness": static_stiffness_rows(sets), "strength": [],
               "checks": [], "engine": calibration.load().get("engine")}
    else:
        new = measure(spec, on_line=lambda l: l.startswith("PROGRESS") and print(l[9:], file=sys.stderr))
    table = merge(calibration.load(), new)
    write_atomic(calibration.TABLE, json.dumps(table, indent=1, sort_keys=True) + "\n")
    os.makedirs(os.path.dirname(DOC), exist_ok=True)
    write_atomic(DOC, render_doc(table))
    print(f"wrote {calibration.TABLE} and {DOC}", file=sys.stderr)
    return 0


def register(sub):
    c = sub.add_parser("calibrate", help="measure the lattice's stiffness/strength calibration on YADE",
                       description=__doc__, formatter_class=__import__("argparse").RawDescriptionHelpFormatter)
    c.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="calibrate one micro-parameter set (ks_kn, kbd_kab, n, bd_strength) and add it, or one "
                        "specimen geometry (specimen, specimen_resolution, packing_seed): both readings' base sets")
    c.add_argument("--rate-check", action="store_true",
                   help="repeat the tension test of the --set case (stored calibration) at half its loading rate")
    c.add_argument("--static", action="store_true",
                   help="with a geometry: only c_K of the 'paper' reading (its S_t is a closed form), from a sparse "
                        "static solve instead of the YADE test (for ~10^4 grains; the row says so)")
    c.set_defaults(func=cmd_calibrate)
