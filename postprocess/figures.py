"""Figures: the paper's Fig. 5 for one run, the fracture animation, and the sweep figures 6 and 7.

Every function takes an analysis (:func:`postprocess.analysis.analyze`) and, for the grain
pictures, the loaded result; it draws into a given ``ax`` (or ``fig``) or makes a new
:class:`matplotlib.figure.Figure` (Agg canvas, no pyplot, no global state) and returns the
figure.  Nothing is shown; save with ``fig.savefig(path)``.  Units on every axis; the run's
parameters in the title.

Sign convention in the plots: bar strains tension positive (as recorded); forces, stresses and
specimen strains compression positive.
"""
from __future__ import annotations

import os
from typing import Dict, Iterable, List, Optional, Sequence

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from . import specimen as S
from .schema import MODE_NAMES, PostprocessError

US, MPA, KN, MM = 1e6, 1e-6, 1e-3, 1e3
MODE_STYLE = {0: dict(color="tab:red", marker="o", label="tensile failure"),
              1: dict(color="tab:blue", marker="^", label="shear failure"),
              -1: dict(color="0.3", marker="s", label="broken (mode not recorded)")}
# how each parameter appears in titles and on sweep axes: (symbol, scale, unit)
PARAM_LABELS = {"v0": ("v0", 1.0, "m/s"), "sigma_r": ("σ_r", 1e-6, "MPa"), "mu": ("μ", 1.0, ""),
                "n": ("n", 1.0, ""), "lam": ("λ", 1.0, ""), "striker_length": ("l0", 1.0, "m"),
                "mu_grain": ("μ_grain", 1.0, ""), "ks_kn": ("ks/kn", 1.0, ""), "alpha": ("α", 1.0, "1/s"),
                "beta": ("β", 1.0, "s")}
TITLE_KEYS = ("v0", "sigma_r", "mu", "n", "lam")


class FigureError(PostprocessError):
    """A figure cannot be drawn from this file (e.g. a lab record has no grains)."""


def new_figure(w=8.0, h=5.0) -> Figure:
    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _fig_ax(ax, w=8.0, h=5.0):
    if ax is None:
        fig = new_figure(w, h)
        return fig, fig.add_subplot()
    return ax.figure, ax


def plain(text) -> str:
    """Text from a file shown as it is: matplotlib's mathtext would parse ``$...$`` (and fail on a
    lone or malformed one), so every ``$`` is escaped."""
    return str(text).replace("$", r"\$")


def param_text(params: Dict, keys: Sequence[str] = TITLE_KEYS) -> str:
    """'v0 = 5 m/s, σ_r = 10 MPa, μ = 0.3, n = 8, λ = 0.1' (the keys present)."""
    out = []
    for k in keys:
        if k in params and params[k] is not None:
            sym, sc, unit = PARAM_LABELS.get(k, (k, 1.0, ""))
            v = params[k] * sc if isinstance(params[k], (int, float)) else params[k]
            out.append(f"{sym} = {v:g}{(' ' + unit) if unit else ''}" if isinstance(v, (int, float))
                       else f"{sym} = {plain(v)}")
    return ", ".join(out)


def run_title(a: Dict) -> str:
    """Engine and parameters (simulation) or file name (lab record)."""
    m = a["meta"]
    if m["source"] == "lab":
        return plain(f"lab record {os.path.basename(m['path'] or '')}")
    extra = [f"{k} = {plain(v)}" for k, v in m["params"].items() if k == "specimen" and v != "lattice"]
    pm = m["params"]
    if pm.get("specimen", "lattice") == "lattice" and "reading" in pm:   # the reading and the scatter's seed
        sc = pm.get("strength_scatter")
        extra.append(f"reading '{plain(pm['reading'])}'" + (f", scatter {100 * sc:g} % seed {pm.get('seed')}"
                                                           if isinstance(sc, (int, float)) and sc else ""))
    return f"{plain(m['engine'])}: " + ", ".join([param_text(m["params"])] + extra)


def _interval(a, margin=0.05):
    """Mask of the analysis interval widened by ``margin`` of its length on both sides."""
    t0, t1 = a["response"]["interval"]
    d = margin * (t1 - t0)
    return (a["t"] >= t0 - d) & (a["t"] < t1 + d)


# ------------------------------------------------------------------------------------------------
# Fig. 5a: pulses
# ------------------------------------------------------------------------------------------------
def plot_pulses(a: Dict, ax=None) -> Figure:
    """Fig. 5(a): the gauge records, with the incident, reflected and transmitted windows
    shaded and the separated pulses drawn over them."""
    fig, ax = _fig_ax(ax)
    t = a["t"] * US
    ax.plot(t, a["gauge"]["incident"], color="0.75", lw=0.8, label="incident-bar gauge (record)")
    ax.plot(t, a["gauge"]["transmitted"], color="0.55", lw=0.8, ls=":", label="transmitted-bar gauge (record)")
    colors = {"incident": "tab:blue", "reflected": "tab:orange", "transmitted": "tab:green"}
    sym = {"incident": "ε_i", "reflected": "ε_r", "transmitted": "ε_t"}
    w = a["windows"]
    for k, c in colors.items():
        lo, hi = getattr(w, k)
        m = w.mask(a["t"], k)
        ax.plot(t[m], a["pulses"][k][m], color=c, lw=1.4, label=f"{sym[k]} ({k}), window {lo * US:.0f}–{hi * US:.0f} µs")
        ax.axvspan(lo * US, hi * US, color=c, alpha=0.06)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("time t [µs]")
    ax.set_ylabel("bar strain ε [-] (tension +)")
    en = a["energies"]
    ax.set_title(f"(a) bar pulses at the gauges — E_i = {en['E_i']:.3g} J, E_r = {en['E_r']:.3g} J, "
                 f"E_t = {en['E_t']:.3g} J\n{run_title(a)}", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    return fig


def plot_face_forces(a: Dict, fig=None) -> Figure:
    """P1, P2 at the faces from the waves (non-dispersive shift and the dispersion correction)
    against the directly recorded contact forces, and the equilibrium ratio P2/P1."""
    fig = fig or new_figure(8, 6.5)
    ax, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=[3, 1])
    m = _interval(a)
    t = a["t"][m] * US
    meth = a["dispersion"]["method"]
    names = {"shift": "waves, non-dispersive shift", "chain": "waves, chain dispersion",
             "pochhammer": "waves, Pochhammer–Chree"}
    styles = {"shift": dict(lw=0.9, alpha=0.7), meth: dict(lw=1.5)}
    for key, f in a["faces"].items():
        err = a["comparison"].get(key, {})
        e = f" (rms error {100 * err['P1_rms_error']:.1f} %, {100 * err['P2_rms_error']:.1f} %)" if err else ""
        ax.plot(t, f["P1"][m] * KN, color="tab:blue", ls="-" if key == meth else "--", **styles[key],
                label=f"P1 {names[key]}{e}")
        ax.plot(t, f["P2"][m] * KN, color="tab:green", ls="-" if key == meth else "--", **styles[key],
                label=f"P2 {names[key]}")
    if a["direct"]:
        ax.plot(t, a["direct"]["P1"][m] * KN, color="k", lw=1.0, ls=":", label="P1 recorded contact force")
        ax.plot(t, a["direct"]["P2"][m] * KN, color="0.4", lw=1.0, ls="-.", label="P2 recorded contact force")
    ax.set_ylabel("face force [kN] (compression +)")
    ax.legend(fontsize=7)
    ax.set_title(f"bar-face forces P1 = -EF(ε_i+ε_r), P2 = -EF ε_t\n{run_title(a)}", fontsize=9)
    main = a["faces"][meth]
    ax2.plot(t, S.equilibrium_ratio(main["P1"], main["P2"])[m], color="tab:purple", label="P2/P1 waves")
    if a["direct"]:
        ax2.plot(t, S.equilibrium_ratio(a["direct"]["P1"], a["direct"]["P2"])[m], color="k", ls=":",
                 label="P2/P1 recorded")
    ax2.axhline(1, color="k", lw=0.5)
    ax2.set_ylim(-0.5, 2.0)
    ax2.set_ylabel("P2/P1 [-]")
    ax2.set_xlabel("time at the faces t [µs]")
    ax2.legend(fontsize=7)
    return fig


# ------------------------------------------------------------------------------------------------
# Fig. 5b: specimen response
# ------------------------------------------------------------------------------------------------
def plot_response(a: Dict, fig=None) -> Figure:
    """Fig. 5(b): σ(t), ε(t), ε̇(t) and σ(ε) of the specimen, every formula labelled."""
    fig = fig or new_figure(11, 8)
    (a1, a2), (a3, a4) = fig.subplots(2, 2)
    r = a["response"]
    m = _interval(a, 0.0)
    t = a["t"][m] * US
    for lab, s in r["stresses"].items():
        a1.plot(t, s[m] * MPA, lw=1.4 if lab == S.STRESS_MEAN else 0.9, label=lab)
    d = a["direct"]
    if d:
        a1.plot(t, d["stress_mean"][m] * MPA, "k:", lw=1.0, label="σ = (P1+P2)/(2 A_SA), recorded forces")
    a1.set(xlabel="time at the faces t [µs]", ylabel="stress σ [MPa] (compression +)", title="σ(t)")
    labels = {S.RATE_3: "ε = (u1 - u2)/l_SA, u = -c0∫…", S.RATE_R: "ε = ∫ 2 c0 ε_r / l_SA dt",
              S.RATE_IT: "ε = ∫ -2 c0 (ε_i - ε_t) / l_SA dt"}
    for lab, e in r["strains"].items():
        a2.plot(t, e[m], lw=1.4 if lab == S.RATE_3 else 0.9, label=labels[lab])
    if d and "eps" in d:
        a2.plot(t, d["eps"][m], "k:", lw=1.0, label="ε from the recorded face positions")
    a2.set(xlabel="time at the faces t [µs]", ylabel="specimen strain ε [-] (compression +)", title="ε(t)")
    for lab, e in r["rates"].items():
        a3.plot(t, e[m], lw=1.4 if lab == S.RATE_3 else 0.9, label=lab)
    a3.set(xlabel="time at the faces t [µs]", ylabel="strain rate ε̇ [1/s]", title="ε̇(t)")
    a4.plot(r["eps"][m], r["stresses"][S.STRESS_MEAN][m] * MPA, color="tab:red", lw=1.4,
            label="waves: σ = (P1+P2)/(2 A_SA) vs ε = (u1-u2)/l_SA")
    if d and "eps" in d:
        a4.plot(d["eps"][m], d["stress_mean"][m] * MPA, "k:", lw=1.0, label="recorded forces and face positions")
    a4.plot([r["strain_at_sigma_max"]], [r["sigma_max"] * MPA], "k*", ms=9,
            label=f"σ_max = {r['sigma_max'] * MPA:.3g} MPa at ε = {r['strain_at_sigma_max']:.3g}")
    a4.set(xlabel="specimen strain ε [-] (compression +)", ylabel="stress σ [MPa] (compression +)", title="σ(ε)")
    for ax in (a1, a2, a3, a4):
        ax.legend(fontsize=7)
        ax.axhline(0, color="k", lw=0.4)
    fig.suptitle(f"(b) specimen response — {run_title(a)}", fontsize=10)
    return fig


def plot_energy(a: Dict, result: Dict, fig=None) -> Figure:
    """The run's own energy accounting over time (top: every term; bottom: the specimen's share,
    term by term, zoomed), with E_kr from the waves beside E_kr_internal."""
    terms = [k for k in result if isinstance(k, str) and k.startswith("energy/") and k != "energy/time"]
    if "energy/time" not in result or not terms:
        raise FigureError("this file has no /energy accounting (lab record?)")
    fig = fig or new_figure(8, 7.5)
    ax, ax2 = fig.subplots(2, 1, sharex=True)
    te = result["energy/time"] * US
    for k in terms:
        y = result[k]
        if k == "energy/total":
            ax.plot(te, y, "k-", lw=1.5, label="total")
        elif np.max(np.abs(y)) > 0:
            ax.plot(te, y, lw=0.9, label=k.split("/", 1)[1])
    ax.set(ylabel="energy [J]")
    ax.set_title(f"energy accounting — {run_title(a)}", fontsize=9)
    ax.legend(fontsize=7, ncol=3)
    zero = np.zeros_like(result["energy/time"])
    parts = {k: result.get("energy/" + k, zero) for k in S.SPECIMEN_ENERGY_TERMS}
    for k, y in parts.items():
        if np.max(np.abs(y)) > 0:
            ax2.plot(te, y, lw=0.9, label=k)
    ax2.plot(te, np.sum(list(parts.values()), axis=0), color="tab:red", lw=2.0, ls="--",
             label="sum = specimen share (E_kr_internal)")
    inner = a["internal"]
    E_kr = a["energies"]["E_kr"]
    if inner:
        ax2.axvline(inner["t_eval"] * US, color="tab:red", lw=0.6)
        ax2.plot([inner["t_eval"] * US], [E_kr], "r*", ms=11,
                 label=f"E_kr from the waves = {E_kr:.3g} J; E_kr_internal = {inner['E_kr_internal']:.3g} J "
                       f"at t = {inner['t_eval'] * US:.0f} µs (windows closed)")
    ax2.set(xlabel="time t [µs]", ylabel="energy [J]",
            title="specimen share: kinetic + elastic + dissipated in the specimen + contacts "
                  "(striker–bar, bar–face)")
    ax2.title.set_fontsize(8)
    ax2.legend(fontsize=7)
    return fig


# ------------------------------------------------------------------------------------------------
# Fig. 5c, 5d: grains
# ------------------------------------------------------------------------------------------------
def _need_grains(result):
    need = ("snapshots/time", "snapshots/grain_position", "geometry/grain_radius")
    miss = [k for k in need if k not in result]
    if miss:
        raise FigureError(f"no grains to draw: missing {', '.join('/' + k for k in miss)}")


def bond_modes(result: Dict) -> np.ndarray:
    """Failure mode per bond: 0 tensile, 1 shear, -1 not failed (or not recorded)."""
    nb = len(result.get("geometry/bond_pairs", ()))
    mode = np.full(nb, -1, int)
    if "failures/bond" in result and nb:
        b = np.asarray(result["failures/bond"], int)
        mode[b] = np.asarray(result["failures/mode"], int)
    return mode


def fracture_times(result: Dict, a: Optional[Dict] = None, n: int = 4) -> List[int]:
    """Snapshot indices for an n-picture fracture sequence: when the count of failed bonds first
    reaches 1/n, 2/n, ... of its final value; evenly spaced over the analysis interval if
    nothing fails."""
    ts = np.asarray(result["snapshots/time"])
    if "snapshots/bond_intact" in result and np.size(result["snapshots/bond_intact"]):
        broken = np.sum(np.asarray(result["snapshots/bond_intact"]) == 0, axis=1)
        total = broken[-1]
        if total > 0:
            return [int(np.argmax(broken >= max(1, np.ceil(total * (i + 1) / n)))) for i in range(n)]
    t0, t1 = (a["response"]["interval"] if a else (ts[0], ts[-1]))
    return [int(np.clip(np.searchsorted(ts, t0 + (t1 - t0) * (i + 1) / n), 0, ts.size - 1)) for i in range(n)]


def draw_grains(ax, result: Dict, k: int, magnify: float = 1.0, legend: bool = True):
    """Grains of snapshot ``k`` as circles, intact bonds as thin lines, failed bonds marked at their
    midpoints by mode.  ``magnify`` > 1 exaggerates displacements from the initial positions
    (after removing the mean translation)."""
    pos = _positions(result, k, magnify) * MM
    rad = np.asarray(result["geometry/grain_radius"]) * MM
    ax.add_collection(PatchCollection([Circle(p, r) for p, r in zip(pos, rad)], facecolor="0.88",
                                      edgecolor="0.35", lw=0.5))
    handles = []
    if "geometry/bond_pairs" in result and "snapshots/bond_intact" in result:
        pairs = np.asarray(result["geometry/bond_pairs"], int)
        intact = np.asarray(result["snapshots/bond_intact"][k]).astype(bool)
        seg = pos[pairs]
        ax.add_collection(LineCollection(seg[intact], colors="0.6", linewidths=0.5))
        modes = bond_modes(result)
        mid = seg.mean(axis=1)
        for mo, st in MODE_STYLE.items():
            sel = (~intact) & (modes == mo)
            if np.any(sel):
                handles.append(ax.scatter(mid[sel, 0], mid[sel, 1], s=14, zorder=3,
                                          **{**st, "label": f"{st['label']} ({int(sel.sum())})"}))
    lo = (pos - rad[:, None]).min(axis=0)
    hi = (pos + rad[:, None]).max(axis=0)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set(aspect="equal", xlabel="x [mm]", ylabel="y [mm]")
    if legend and handles:
        ax.legend(handles=handles, fontsize=6, loc="upper right")
    return handles


def _positions(result, k, magnify):
    pos = np.asarray(result["snapshots/grain_position"][k], dtype=float)
    if magnify == 1.0:
        return pos
    p0 = np.asarray(result["geometry/grain_initial_position"], dtype=float)
    d = pos - p0
    d -= d.mean(axis=0)
    return p0 + pos.mean(axis=0) - p0.mean(axis=0) + magnify * d


def plot_fracture_sequence(result: Dict, a: Optional[Dict] = None, fig=None, n: int = 4,
                           magnify: float = 1.0) -> Figure:
    """Fig. 5(c): n pictures of the specimen with the failed bonds marked (tensile and shear
    told apart), at the times the failure count reaches 1/n, 2/n, ... of its final value."""
    _need_grains(result)
    fig = fig or new_figure(3.2 * n, 4.3)
    axes = fig.subplots(1, n, sharey=True)
    ts = np.asarray(result["snapshots/time"])
    for i, (ax, k) in enumerate(zip(np.atleast_1d(axes), fracture_times(result, a, n))):
        hs = draw_grains(ax, result, k, magnify=magnify, legend=False)
        ax.set_title(f"t = {ts[k] * US:.0f} µs: " + ", ".join(h.get_label().replace(" failure", "") for h in hs),
                     fontsize=8)
        if i:
            ax.set_ylabel("")
    f = (a or {}).get("failures") or {}
    what = (f"{f.get('broken_tensile', 0)} tensile + {f.get('broken_shear', 0)} shear of {f.get('bonds')} bonds"
            if f else "")
    mg = f", displacements ×{magnify:g}" if magnify != 1 else ""
    fig.suptitle(f"(c) fracture sequence ({what}{mg}); failed bonds: red ● tensile, blue ▲ shear, "
                 f"grey ■ mode not recorded\n{run_title(a) if a else ''}", fontsize=9)
    return fig


def default_field_snapshot(result: Dict, a: Optional[Dict] = None) -> int:
    """The snapshot for Fig. 5(d): with failed bonds, the last one of the analysis interval (the
    broken pattern); without, the one nearest the specimen's peak strain (an elastic specimen
    springs back afterwards)."""
    ts = np.asarray(result["snapshots/time"])
    broken = ("snapshots/bond_intact" in result and np.size(result["snapshots/bond_intact"])
              and np.any(np.asarray(result["snapshots/bond_intact"][-1]) == 0))
    if a is None:
        return ts.size - 1
    if broken:
        return int(max(0, np.searchsorted(ts, a["response"]["interval"][1], side="right") - 1))
    m = a["response"]["mask"]
    t_peak = a["t"][m][int(np.argmax(a["response"]["eps"][m]))]
    return int(np.argmin(np.abs(ts - t_peak)))


def plot_displacement_field(result: Dict, a: Optional[Dict] = None, k: Optional[int] = None,
                            relative: bool = True, ax=None) -> Figure:
    """Fig. 5(d): grain displacement vectors at snapshot ``k`` (default:
    :func:`default_field_snapshot`).  ``relative``: minus the grains' mean displacement (the specimen's rigid
    translation), which shows the lines of velocity discontinuity."""
    _need_grains(result)
    fig, ax = _fig_ax(ax, 7, 6)
    ts = np.asarray(result["snapshots/time"])
    if k is None:
        k = default_field_snapshot(result, a)
    p0 = np.asarray(result["geometry/grain_initial_position"], dtype=float)
    d = np.asarray(result["snapshots/grain_position"][k], dtype=float) - p0
    mean = d.mean(axis=0)
    if relative:
        d = d - mean
    p0 = p0 * MM
    d = d * MM
    rad = np.asarray(result["geometry/grain_radius"]) * MM
    ax.add_collection(PatchCollection([Circle(p, r) for p, r in zip(p0, rad)], facecolor="0.93",
                                      edgecolor="0.6", lw=0.4))
    mag = np.hypot(d[:, 0], d[:, 1])
    q = ax.quiver(p0[:, 0], p0[:, 1], d[:, 0], d[:, 1], mag * 1e3, cmap="viridis", angles="xy", pivot="tail",
                  scale_units="xy", scale=(mag.max() / (1.5 * rad.mean())) if mag.max() > 0 else 1.0)
    fig.colorbar(q, ax=ax, label="|displacement| [µm]")
    lo = (p0 - 2 * rad[:, None]).min(axis=0)
    hi = (p0 + 2 * rad[:, None]).max(axis=0)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set(aspect="equal", xlabel="x [mm]", ylabel="y [mm]")
    rel = (f"minus the mean displacement ({mean[0] * 1e6:.1f}, {mean[1] * 1e6:.1f}) µm" if relative
           else "absolute")
    ax.set_title(f"(d) grain displacements at t = {ts[k] * US:.0f} µs, {rel}\n"
                 f"longest arrow = 1.5 grain radii — {run_title(a) if a else ''}", fontsize=8)
    return fig


def animate_fracture(result: Dict, path: str, a: Optional[Dict] = None, max_frames: int = 100,
                     fps: int = 10, magnify: float = 1.0) -> Optional[str]:
    """Animation of the fracture: GIF (pillow) if ``path`` ends in .gif and pillow is there, else
    MP4 (ffmpeg).  Returns the path written, or None with the reason in ``animate_fracture.reason``
    when neither writer is available."""
    from matplotlib import animation
    _need_grains(result)
    ts = np.asarray(result["snapshots/time"])
    frames = np.unique(np.linspace(0, ts.size - 1, min(max_frames, ts.size)).round().astype(int))
    writer, out = None, path
    if animation.PillowWriter.isAvailable():
        writer = animation.PillowWriter(fps=fps)
        out = os.path.splitext(path)[0] + ".gif"
    elif animation.FFMpegWriter.isAvailable():
        writer = animation.FFMpegWriter(fps=fps)
        out = os.path.splitext(path)[0] + ".mp4"
    else:
        animate_fracture.reason = "no animation written: neither pillow (GIF) nor ffmpeg (MP4) is available"
        return None
    fig = new_figure(6, 5.5)
    ax = fig.add_subplot()
    title = run_title(a) if a else ""
    with writer.saving(fig, out, dpi=80):
        for k in frames:
            ax.clear()
            draw_grains(ax, result, int(k), magnify=magnify, legend=True)
            nb = int(np.sum(np.asarray(result["snapshots/bond_intact"][k]) == 0)) \
                if "snapshots/bond_intact" in result else 0
            ax.set_title(f"t = {ts[k] * US:6.1f} µs, {nb} bonds failed\n{title}", fontsize=8)
            writer.grab_frame()
    return out


animate_fracture.reason = ""


# ------------------------------------------------------------------------------------------------
# sweep figures (Figs. 6 and 7)
# ------------------------------------------------------------------------------------------------
def _param_axis(key):
    sym, sc, unit = PARAM_LABELS.get(key, (key, 1.0, ""))
    return sym, sc, f"{sym} [{unit or '-'}]"


def fig6_energy(summaries: Iterable[Dict], key: str, ax=None, fixed: Optional[Dict] = None) -> Figure:
    """Fig. 6: E_kr (left axis) and η (right axis) against the swept parameter ``key``, one point
    per run (``summaries`` from :func:`postprocess.summary.summarize`).  ``fixed``: the other
    parameters, for the title (default: those that all runs share)."""
    rows = sorted((s for s in summaries if s.get("params", {}).get(key) is not None),
                  key=lambda s: s["params"][key])
    if not rows:
        raise FigureError(f"no run has parameter {key!r}")
    sym, sc, xlabel = _param_axis(key)
    x = np.array([s["params"][key] for s in rows], float) * sc
    E = np.array([np.nan if s["E_kr"] is None else s["E_kr"] for s in rows], float)
    eta = np.array([np.nan if s["eta"] is None else s["eta"] for s in rows], float)
    fig, ax = _fig_ax(ax, 7, 4.5)
    Ese = np.array([s.get("E_kr_se") or 0.0 for s in rows], float)
    etase = np.array([s.get("eta_se") or 0.0 for s in rows], float)
    ens = bool(Ese.any() or etase.any())   # ensemble means: error bars of one standard error
    if ens:
        l1 = [ax.errorbar(x, E, yerr=Ese, fmt="o-", color="tab:red", capsize=3,
                          label=f"{_ekr_label(rows)}, mean ± SE")]
    else:
        l1 = ax.plot(x, E, "o-", color="tab:red", label=_ekr_label(rows))
    Ei = [s.get("E_kr_internal") for s in rows]
    lines = l1
    if any(v is not None for v in Ei):
        lines += ax.plot(x, [np.nan if v is None else v for v in Ei], "x:", color="tab:red", alpha=0.6,
                         label="E_kr_internal (run's energy accounting)")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("crushing energy E_kr [J]", color="tab:red")
    ax2 = ax.twinx()
    if ens:
        lines += [ax2.errorbar(x, 100 * eta, yerr=100 * etase, fmt="s--", color="tab:blue", capsize=3,
                               label="η = E_kr / E_i, mean ± SE")]
    else:
        lines += ax2.plot(x, 100 * eta, "s--", color="tab:blue", label="η = E_kr / E_i")
    ax2.set_ylabel("crushing efficiency η [%]", color="tab:blue")
    ax.legend(lines, [ln.get_label() for ln in lines], fontsize=8, loc="best")
    fixed = fixed if fixed is not None else _shared_params(rows, exclude=key)
    ax.set_title(f"E_kr and η against {sym} — {param_text(fixed)}", fontsize=9)
    return fig


def fig7_forces(runs: Iterable, key: str = "v0", ax=None, fixed: Optional[Dict] = None) -> Figure:
    """Fig. 7: P1 (solid) and P2 (dashed) from the waves against the specimen deformation
    u1 - u2, one colour per run, labelled by ``key``.  ``runs``: analyses, loaded results or
    file paths."""
    from .analysis import analyze
    from .schema import read_result
    ans = []
    for r in runs:
        if isinstance(r, str):
            r = read_result(r)
        ans.append(r if "response" in r else analyze(r))
    ans.sort(key=lambda a: (a["meta"]["params"].get(key) is None, a["meta"]["params"].get(key, 0)))
    if not ans:
        raise FigureError("no runs to plot")
    sym, sc, _ = _param_axis(key)
    unit = PARAM_LABELS.get(key, (key, 1.0, ""))[2]
    fig, ax = _fig_ax(ax, 7, 5)
    cmap = matplotlib.colormaps["viridis"]
    for i, a in enumerate(ans):
        c = cmap(i / max(1, len(ans) - 1) * 0.9)
        m = a["response"]["mask"]
        f = a["faces"][a["dispersion"]["method"]]
        dfm = a["response"]["deformation"][m] * MM
        v = a["meta"]["params"].get(key)
        lab = f"{sym} = {v * sc:g} {unit}".strip() if isinstance(v, (int, float)) else plain(os.path.basename(a["meta"]["path"] or ""))
        ax.plot(dfm, f["P1"][m] * KN, "-", color=c, label=f"P1, {lab}")
        ax.plot(dfm, f["P2"][m] * KN, "--", color=c, label=f"P2, {lab}")
    ax.set_xlabel("specimen deformation u1 - u2 [mm] (shortening +)")
    ax.set_ylabel("face force [kN] (compression +)")
    ax.axhline(0, color="k", lw=0.4)
    ax.legend(fontsize=7, ncol=2)
    shared = fixed if fixed is not None else _shared_params([{"params": a["meta"]["params"]} for a in ans], key)
    ax.set_title(f"P1 (solid), P2 (dashed) against deformation, by {sym} — {param_text(shared)}", fontsize=9)
    return fig


def _shared_params(rows, exclude):
    if not rows:
        return {}
    first = rows[0]["params"]
    return {k: v for k, v in first.items() if k != exclude and all(r["params"].get(k) == v for r in rows)}


def draw_into(out: str, made: Dict[str, str], name: str, fname: str, make) -> None:
    """Draw one figure of a report: ``make()`` saved as ``out/fname`` and ``made[name] = fname``, or,
    when it cannot be drawn (FigureError), ``made[name]`` says why."""
    try:
        fig = make()
    except FigureError as e:
        made[name] = f"not drawn: {e}"
        return
    save(fig, os.path.join(out, fname))
    made[name] = fname


def save(fig: Figure, path: str, dpi: int = 110) -> str:
    """Draw ``fig`` into ``path`` atomically (the format from its extension; postprocess.schema.
    atomic_bytes: a figure being drawn, or one that fails, never leaves a half-written file)."""
    import io
    from .schema import atomic_bytes
    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format=os.path.splitext(path)[1][1:].lower() or "png")
    return atomic_bytes(path, buf.getvalue())


__all__ = ["plot_pulses", "plot_face_forces", "plot_response", "plot_energy", "plot_fracture_sequence",
           "plot_displacement_field", "animate_fracture", "fig6_energy", "fig7_forces", "draw_grains",
           "run_title", "param_text", "save", "FigureError", "MODE_NAMES"]


def _ekr_label(rows) -> str:
    """What E_kr is in these rows: the bar faces' work (simulations) or the waves' E_i - (E_r + E_t)."""
    kinds = {s.get("energy_estimator") for s in rows}
    if kinds == {"interface"}:
        return "E_kr (the faces' work on the specimen)"
    if kinds and kinds <= {"eps2", "flux"}:
        return "E_kr = E_i - (E_r + E_t)"
    return "E_kr (crushing energy)"
