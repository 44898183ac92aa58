"""``./shpb report`` of a lab record (``source = "lab"``): the page an experimentalist reads.

:func:`postprocess.report.report` hands lab records here.  What it shows, every number from the
one analysis (:func:`postprocess.analysis.analyze`) and the summary (:mod:`.response`), each with
its unit:

* headline: the peak stress of each face — back face P2/A_s ("1-wave"), front face P1/A_s
  ("2-wave"), their mean ("3-wave") — the strain at the three-wave peak, the strain rate over the
  stated span, the equilibrium of the faces, the window and what set it;
* the record: bars, specimen, gauge distances (given or from the pulse timing), calibration,
  sign, dispersion correction, and every NOTE/WARNING of the import and the analysis;
* figures: the pulses at the gauges, the 1-, 2- and 3-wave stress-strain curves, the strain
  rate against the strain (the span shaded), the face forces and their ratio;
* the energy absorbed by the specimen, W = E_i - (E_r + E_t), named as such (and per volume);
* every summary key with its unit, the parameters, the CSV data.

No DEM sections (fracture sequence, displacement field, bonds, animation) and none of the
simulation's wording: a lab record is one measured test, not a run of a model.
"""
from __future__ import annotations

import html
import json
import math
import os
from typing import Dict, List, Optional, Tuple

import numpy as np

from .. import figures as F
from .. import specimen as S

US, MPA = 1e6, 1e-6

# the summary keys a lab report names differently from a simulation's (no "crushing")
LAB_DOC = {
    "E_kr": "energy absorbed by the specimen, W = E_i - (E_r + E_t), over the analysis windows",
    "eta": "absorbed share of the incident pulse's energy, W / E_i",
    "sigma_back_face_max": "peak back-face stress P2/A_s: the transmitted wave alone (\"1-wave\")",
    "sigma_front_face_max": "peak front-face stress P1/A_s = -EF (eps_i + eps_r)/A_s (\"2-wave\")",
    "sigma_mean_faces_max": "peak of (P1 + P2)/(2 A_s), all three waves (\"3-wave\"); = sigma_max",
    "strain_rate_true_reflected_mean": "true strain rate of the reflected wave, mean over rate_span",
    "strain_rate_true_3wave_mean": "true strain rate from all three waves, mean over rate_span",
    "strain_rate_true_reflected_max": "largest true strain rate of the reflected wave in the analysis interval",
}
# keys that need a simulation (null for lab records): not listed
SIM_ONLY = ("eps_i_expected", "t_i_expected", "E_striker", "bonds", "broken_tensile", "broken_shear",
            "bond_utilisation_max", "t_bond_utilisation_max", "sigma_max_direct", "equilibrium_error_direct",
            "E_kr_internal", "E_kr_difference", "E_dissipated", "t_energy_eval", "energy_drift", "P1_error_shift",
            "P1_error_corrected")
def _sim_energy_keys():
    """The summary's keys of a run's own energy accounting (its make-up, the chain's flux): none
    of a lab record's."""
    from ..summary import MAKE_UP
    return tuple(MAKE_UP) + ("E_kr_flux", "E_kr_estimator_difference", "E_kr_eps2_difference", "E_kr_contacts",
                             "E_kr_interface", "E_kr_waves")


STYLE = {"back_face": dict(color="tab:green", label="1-wave: back face σ = P2/A_s"),
         "front_face": dict(color="tab:blue", label="2-wave: front face σ = P1/A_s"),
         "mean_faces": dict(color="tab:red", lw=1.8, label="3-wave: σ = (P1 + P2)/(2 A_s)")}
FACES = {"back_face": S.STRESS_BACK, "front_face": S.STRESS_FRONT, "mean_faces": S.STRESS_MEAN}


def _true(e):
    e = np.asarray(e, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(e < 1, -np.log1p(-np.minimum(e, 1 - 1e-12)), np.nan)


def plot_stress_strain(a: Dict, s: Dict):
    """The 1-, 2- and 3-wave stress against the specimen strain (u1 - u2)/l_s, engineering
    values, over the analysis interval, each peak marked."""
    fig = F.new_figure(8, 5)
    ax = fig.add_subplot()
    r = a["response"]
    m = r["mask"]
    eps = r["eps"][m]
    for name, formula in FACES.items():
        sig = r["stresses"][formula][m] * MPA
        ax.plot(eps, sig, lw=STYLE[name].get("lw", 1.1), color=STYLE[name]["color"], label=STYLE[name]["label"])
        pk = s.get(f"sigma_{name}_max")
        if pk is not None and sig.size:
            k = int(np.argmax(sig))
            ax.plot([eps[k]], [sig[k]], "o", color=STYLE[name]["color"], ms=5)
    ax.axhline(0, color="k", lw=0.4)
    ax.set_xlabel("specimen strain ε = (u1 − u2)/l_s [-] (engineering, compression +)")
    ax.set_ylabel("specimen stress σ [MPa] (engineering, compression +)")
    ax.set_title(f"stress–strain: 1-, 2- and 3-wave — {F.run_title(a)}", fontsize=9)
    ax.legend(fontsize=8)
    return fig


def plot_rate_strain(a: Dict, s: Dict):
    """The true strain rate against the true strain (reflected wave alone, all three waves) over
    the analysis interval, the span of the averaged rates shaded."""
    fig = F.new_figure(8, 4.5)
    ax = fig.add_subplot()
    r = a["response"]
    m = r["mask"]
    e_r = r["strains"][S.RATE_R]
    e_3 = r["eps"]
    with np.errstate(divide="ignore", invalid="ignore"):
        rate_r = r["rates"][S.RATE_R] / (1.0 - e_r)
        rate_3 = r["rates"][S.RATE_3] / (1.0 - e_3)
    ax.plot(_true(e_r[m]), rate_r[m], color="tab:orange", lw=1.2, label="reflected wave: ε̇ = 2 c0 ε_r / l_s, true")
    ax.plot(_true(e_3[m]), rate_3[m], color="tab:red", lw=1.0, label="three waves: ε̇ = (v1 − v2)/l_s, true")
    span, kind = s.get("rate_span"), s.get("rate_span_kind", "")
    if span and all(isinstance(v, (int, float)) and math.isfinite(v) for v in span) and s.get("rate_span_units") == "1":
        mean = s.get("strain_rate_true_reflected_mean")
        ax.axvspan(span[0], span[1], color="0.85", alpha=0.6,
                   label=f"span {span[0]:.3g}–{span[1]:.3g} ({kind}): mean "
                         + (f"{mean:.4g} /s" if mean is not None else "not reached"))
    ax.axhline(0, color="k", lw=0.4)
    ax.set_xlabel("true strain [-] (compression +)")
    ax.set_ylabel("true strain rate [1/s]")
    ax.set_title(f"strain rate against strain — {F.run_title(a)}", fontsize=9)
    ax.legend(fontsize=8)
    return fig


def _num(v, scale=1.0, unit="", fmt="{:.4g}") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return fmt.format(v * scale) + (f" {unit}" if unit else "")


def headline(s: Dict, a: Dict) -> List[Tuple[str, str]]:
    """The rows an experimentalist reads first, each with its unit."""
    span = s.get("rate_span") or [None, None]
    span_txt = (f"{span[0]:.3g}–{span[1]:.3g} ({s.get('rate_span_kind')})" if None not in span and
                all(math.isfinite(x) for x in span) else "no span")
    if s.get("rate_span_units") == "s":
        span_txt = f"{span[0] * US:.4g}–{span[1] * US:.4g} µs ({s.get('rate_span_kind')})"
    eq = s.get("equilibrium_error")
    rows = [
        ("peak stress, 1-wave (back face P2/A_s)", _num(s.get("sigma_back_face_max"), MPA, "MPa")
         + f" at {_num(s.get('t_sigma_back_face_max'), US, 'µs')}"),
        ("peak stress, 2-wave (front face P1/A_s)", _num(s.get("sigma_front_face_max"), MPA, "MPa")
         + f" at {_num(s.get('t_sigma_front_face_max'), US, 'µs')}"),
        ("peak stress, 3-wave ((P1 + P2)/2A_s)", _num(s.get("sigma_mean_faces_max"), MPA, "MPa")
         + f" at {_num(s.get('t_sigma_mean_faces_max'), US, 'µs')}"),
        ("strain at the 3-wave peak (engineering)", _num(s.get("strain_at_sigma_max"), 1.0, "", "{:.4g}")),
        (f"true strain rate, reflected wave, mean over {span_txt}",
         _num(s.get("strain_rate_true_reflected_mean"), 1.0, "1/s")),
        (f"true strain rate, three waves, mean over {span_txt}", _num(s.get("strain_rate_true_3wave_mean"), 1.0, "1/s")),
        ("largest true strain rate, reflected wave", _num(s.get("strain_rate_true_reflected_max"), 1.0, "1/s")),
        ("equilibrium: mean |P1 − P2| / mean (P1 + P2)/2 (where the load exceeds 20 % of its peak)",
         _num(eq, 100.0, "%", "{:.3g}")),
        ("energy absorbed by the specimen W = E_i − (E_r + E_t)", _num(s.get("E_kr"), 1.0, "J")),
        ("analysis window", _num(s.get("window_length"), US, "µs", "{:.2f}") + ", "
         + (s.get("window_limit") or "").split(" us ", 1)[-1].replace("us", "µs")),
    ]
    for name in ("back_face", "front_face", "mean_faces"):
        sm = s.get(f"sigma_{name}_max_smoothed")
        if sm is not None:
            rows.insert(3, (f"peak stress {name.replace('_', ' ')}, smoothed over {_num(s.get('peak_smoothing'), US, 'µs')}",
                            _num(sm, MPA, "MPa")))
    return rows


def _record_rows(result, s: Dict, prov: Dict) -> List[Tuple[str, str]]:
    g = result["geometry"]
    p = s.get("params") or {}
    meta = prov.get("meta") or {}
    rows = []
    for k in ("Sample Description", "Sample Material", "Test Date", "Test Loading", "System ID"):
        if meta.get(k):
            rows.append((k, str(meta[k])))
    rows += [
        ("specimen length l_s", _num(g.get("specimen_length"), 1e3, "mm")),
        ("specimen area A_s", _num(g.get("specimen_area"), 1e6, "mm²")
         + (f" (diameter {_num(g.get('specimen_diameter'), 1e3, 'mm')})" if g.get("specimen_diameter") else "")),
        ("bars: E, ρ, c0", f"{_num(g.get('bar_E'), 1e-9, 'GPa')}, {_num(g.get('bar_density'), 1.0, 'kg/m³')}, "
                           f"{_num(g.get('c0'), 1.0, 'm/s')}"),
        ("bar diameter, area", f"{_num(g.get('bar_diameter'), 1e3, 'mm')}, {_num(g.get('bar_area'), 1e6, 'mm²')}"),
    ]
    for bar in ("incident", "transmitted"):
        src = g.get(f"{bar}_gauge_to_face_source", "given")
        rows.append((f"{bar} gauge to the specimen face", _num(g.get(f"{bar}_gauge_to_face"), 1e3, "mm", "{:.5g}")
                     + (" — FROM THE PULSE TIMING (not given)" if src == "pulse timing" else " (given)")))
        if g.get(f"{bar}_bar_length") is not None:
            rows.append((f"{bar} bar length", _num(g.get(f"{bar}_bar_length"), 1e3, "mm")))
    for bar, c in (prov.get("calibration") or {}).items():
        if c.get("signal_units") in ("V", "mV"):
            how = (f"{c['strain_per_volt']:.4g} strain/V" if c.get("strain_per_volt") is not None else
                   f"{c.get('bridge')} bridge, {c.get('active_arms'):g} active arms, GF {c.get('gauge_factor'):g}, "
                   f"gain {c.get('gain'):g}, excitation {c.get('excitation'):g} V")
            rows.append((f"{bar} bar calibration", f"{how}: {c['strain_per_unit']:.4g} strain per {c['signal_units']}"))
    sign = prov.get("sign") or {}
    rows.append(("sign (kit: bar strains tension +, specimen stress and strain compression +)",
                 "; ".join(f"{b}: {v}" for b, v in sign.items()) + ("; --invert given" if p.get("invert") else "")))
    rows.append(("dispersion", str(s.get("dispersion"))))
    return rows


def lab_report(result, out: str, a: Dict, s: Dict) -> None:
    """Write the lab report into the (staging) folder ``out``: figures, summary.json, CSV,
    report.html."""
    from ..export import export_csv
    from ..pages import html_page, img as _img, table_html
    from ..summary import DOC
    os.makedirs(out, exist_ok=True)
    made: Dict[str, str] = {}

    def one(name, fname, make):
        F.draw_into(out, made, name, fname, make)

    one("pulses", "pulses.png", lambda: F.plot_pulses(a))
    one("stress_strain", "stress_strain.png", lambda: plot_stress_strain(a, s))
    one("rate_strain", "strain_rate_strain.png", lambda: plot_rate_strain(a, s))
    one("forces", "face_forces.png", lambda: F.plot_face_forces(a))
    with open(os.path.join(out, "summary.json"), "w") as fh:
        json.dump(s, fh, indent=1)
    csvs = [os.path.relpath(p, out) for p in export_csv(result, os.path.join(out, "data"), analysis=a)]
    try:
        prov = json.loads(result["attrs"].get("lab") or "{}")
    except (TypeError, ValueError):
        prov = {}

    def fig(key, alt):
        v = made.get(key, "")
        return _img(v, alt) if v.endswith(".png") else f'<p class="note">{html.escape(v)}</p>'

    notes = list(dict.fromkeys(n[len("NOTE: "):] if n.startswith("NOTE: ") else n for n in
                               list(prov.get("notes") or []) + list(s.get("notes") or [])
                               + [x for x in s.get("lab_notes") or [] if not x.startswith("import: ")]))
    warn = [n for n in notes if n.startswith("WARNING")]
    warn_cls = ' class="warn"'
    note_html = "".join(f"<li{warn_cls if n.startswith('WARNING') else ''}>{html.escape(n)}</li>" for n in notes)
    en = a["energies"]
    V = float(result["geometry"]["specimen_length"]) * float(result["geometry"]["specimen_area"])
    energy_rows = [("E_i, incident pulse", en["E_i"], "J"), ("E_r, reflected pulse", en["E_r"], "J"),
                   ("E_t, transmitted pulse", en["E_t"], "J"),
                   ("W = E_i − (E_r + E_t), absorbed by the specimen", en["E_kr"], "J"),
                   ("W / V, per specimen volume", en["E_kr"] / V if V > 0 else None, "J/m³"),
                   ("W / E_i, absorbed share of the incident energy", en["eta"], "1")]
    w = a["windows"]
    windows = table_html([(k, getattr(w, k)[0] * US, getattr(w, k)[1] * US) for k in
                          ("incident", "reflected", "transmitted")],
                         ["window at the gauge", "start [µs]", "end [µs]"], numeric=(1, 2))
    units = s["units"]
    keys = [(k, s[k], units.get(k, ""), LAB_DOC.get(k, DOC.get(k, ""))) for k in s
            if k not in ("params", "units", "notes", "lab_notes", "file") + SIM_ONLY + _sim_energy_keys()]
    params = [(k, v) for k, v in (s.get("params") or {}).items()]
    m = a["meta"]
    links = " · ".join(f'<a href="{html.escape(c)}">{html.escape(os.path.basename(c))}</a>' for c in csvs)
    head = table_html(headline(s, a), ["quantity", "value"])
    sections = [
        ("Headline", head + ("<p class=\"warn\">" + html.escape(f"{len(warn)} WARNING(s) below: read them before "
                                                                 "the numbers.") + "</p>" if warn else "")),
        ("Record", f"<p>file <code>{html.escape(str(m['path']))}</code>, {html.escape(str(m['engine_version']))}, "
                   f"kit {html.escape(str(m['kit_version']))}; imported with <code>"
                   f"{html.escape(str(result['attrs'].get('command', '')))}</code></p>"
                   + table_html(_record_rows(result, s, prov), ["", "value"])
                   + f"<h3>Notes of the import and the analysis</h3><ul class=\"note\">{note_html}</ul>"),
        ("Pulses at the gauges", windows + fig("pulses", "pulses at the gauges")),
        ("Stress–strain (1-, 2- and 3-wave)", fig("stress_strain", "stress-strain curves")),
        ("Strain rate against strain", fig("rate_strain", "strain rate against strain")),
        ("Face forces and equilibrium", fig("forces", "face forces")),
        ("Energy absorbed by the specimen", table_html([(q, v, u) for q, v, u in energy_rows],
                                                       ["quantity", "value", "unit"], numeric=(1,))
         + "<p class=\"note\">From the bar waves over the analysis windows: the net energy that crossed the two "
           "bar faces into the specimen.</p>"),
        ("Every summary key (SI units)", table_html(keys, ["key", "value", "unit", "meaning"], numeric=(1,))),
        ("Parameters", table_html(params, ["parameter", "value (SI)"], numeric=(1,))),
        ("Data", f"<p>Time series as CSV: {links}; the summary as JSON: <a href=\"summary.json\">summary.json</a>. "
                 "Sign convention (docs/lab-format.md): bar strains tension positive; face forces, specimen stress "
                 "and strain compression positive.</p>"),
    ]
    page = html_page(f"Lab record — {os.path.basename(str(m['path']))}", sections)
    page = page.replace("</style>", "li.warn,p.warn{color:#a00;font-weight:bold}h3{font-size:1em}</style>", 1)
    with open(os.path.join(out, "report.html"), "w", encoding="utf-8") as fh:
        fh.write(page)
