"""``./shpb report``: every figure of a run plus a one-page HTML report with the summary table.

The page is self-contained (inline style, no scripts, nothing fetched) and links its images and
data by relative paths, so the whole folder can be moved or zipped.  A sweep folder's report is
made by :func:`postprocess.sweep_report.report_dir` and a lab record's by
:mod:`postprocess.lab.report`; the parts every page shares are :mod:`postprocess.pages`.  Everything is written into a staging folder first
(:func:`postprocess.schema.staging`): a report that fails midway leaves ``out`` as it was.
"""
from __future__ import annotations

import html
import json
import os
from typing import Dict, Optional

from . import figures as F
from .analysis import analyze
from .pages import ReportError, fmt, html_page, img as _img, table_html  # noqa: F401  (the page's parts)
from .summary import DOC, summarize

def write_figures(result, a: Dict, out: str, animation: bool = True) -> Dict[str, str]:
    """Every figure of one run into ``out``; returns {name: file name or a message}."""
    os.makedirs(out, exist_ok=True)
    made: Dict[str, str] = {}

    def one(name, fname, make):
        F.draw_into(out, made, name, fname, make)

    one("pulses", "fig5a_pulses.png", lambda: F.plot_pulses(a))
    one("response", "fig5b_response.png", lambda: F.plot_response(a))
    one("forces", "face_forces.png", lambda: F.plot_face_forces(a))
    one("energy", "energy.png", lambda: F.plot_energy(a, result))
    one("fracture", "fig5c_fracture.png", lambda: F.plot_fracture_sequence(result, a))
    one("displacement", "fig5d_displacements.png", lambda: F.plot_displacement_field(result, a))
    one("pattern", "fracture_pattern.png", lambda: pattern_figure(result))
    if animation:
        try:
            p = F.animate_fracture(result, os.path.join(out, "fracture.gif"), a)
            made["animation"] = os.path.basename(p) if p else F.animate_fracture.reason
        except F.FigureError as e:
            made["animation"] = f"not made: {e}"
    return made


def pattern_figure(result):
    """The fracture pattern (postprocess/fracture.py): bonds coloured by the velocity jump across them,
    failures by their time."""
    from .fracture import pattern, plot_pattern
    p = pattern(result)
    if p is None or "snapshots/grain_velocity" not in result:
        raise F.FigureError("no bonds or no grain velocities in this file")
    fig = F.new_figure(7.5, 4.6)
    ax = fig.subplots()
    lc, sc = plot_pattern(result, p, ax)
    fig.colorbar(lc, ax=ax, label="|Δv| across bond [m/s]")
    if sc is not None:
        fig.colorbar(sc, ax=ax, label="failure time [µs]")
    cc, cj = p["corr_time_centre"], p["jump_ratio"]
    fig.suptitle("fracture pattern: " + (f"Spearman(failure time, distance from centre) = {cc:.2f}; "
                                         f"jump across failing bonds / median bond = {cj:.2f}"
                                         if cc is not None and cj is not None else "no failures"), fontsize=8)
    return fig


def headline(s: Dict) -> list:
    """What a reader wants first: crushing energy, efficiency, peak stress, broken bonds, regime."""
    def g(k, scale=1.0, unit=""):
        v = s.get(k)
        return "n/a" if v is None else f"{fmt(v * scale) if isinstance(v, (int, float)) else v}{unit}"
    rows = [("crushing energy E_kr", g("E_kr", 1, " J")), ("crushing efficiency η = E_kr/E_i", g("eta", 100, " %")),
            ("peak specimen stress σ_max", g("sigma_max", 1e-6, " MPa")),
            ("incident pulse energy E_i", g("E_i", 1, " J"))]
    if s.get("bonds") is not None:
        broken = (s.get("broken_tensile") or 0) + (s.get("broken_shear") or 0)
        rows += [("broken bonds (tensile + shear)", f"{broken} of {s['bonds']} ({s.get('broken_tensile')} + "
                                                     f"{s.get('broken_shear')})"),
                 ("fracture regime", g("regime")),
                 ("failure time vs distance from centre (Spearman; < 0: edges first)", g("corr_time_centre")),
                 ("velocity jump at failing bonds / median bond (> 1: on discontinuities)", g("jump_ratio"))]
    return rows


def report(result, out: str, analysis: Optional[Dict] = None, animation: bool = True) -> str:
    """Figures, summary.json, CSV of the time series and report.html in ``out``; returns the page."""
    from .schema import staging
    a = analysis if analysis is not None else analyze(result)
    s = summarize(result, a)
    with staging(out) as tmp:
        if result["attrs"].get("source") == "lab":     # a measured test: the lab report (postprocess/lab/report.py)
            from .lab.report import lab_report
            lab_report(result, tmp, a, s)
        else:
            _report_into(result, a, s, tmp, animation)
    return os.path.join(out, "report.html")


def _report_into(result, a: Dict, s: Dict, out: str, animation: bool) -> None:
    from .export import export_csv
    made = write_figures(result, a, out, animation)
    with open(os.path.join(out, "summary.json"), "w") as fh:
        json.dump(s, fh, indent=1)
    csvs = [os.path.relpath(p, out) for p in export_csv(result, os.path.join(out, "data"), analysis=a)]

    units = s["units"]
    rows = [(k, s[k], units.get(k, ""), DOC.get(k, "")) for k in s
            if k not in ("params", "units", "notes", "file")]
    params = [(k, v) for k, v in (s["params"] or {}).items()]

    def fig_or_note(key, alt):
        v = made.get(key, "")
        return _img(v, alt) if v.endswith((".png", ".gif", ".mp4")) and not v.startswith("not") \
            else f'<p class="note">{html.escape(v)}</p>'

    comp = a["comparison"]
    comp_html = ""
    if comp:
        comp_html = table_html([(m, c["P1_rms_error"], c["P2_rms_error"], c["P1_max_error"], c["P2_max_error"])
                                for m, c in comp.items()],
                               ["carried to the faces by", "P1 rms error", "P2 rms error", "P1 max error",
                                "P2 max error"], numeric=(1, 2, 3, 4))
        comp_html = ("<p>Face forces from the waves against the recorded contact forces, over the analysis "
                     "interval, relative to the recorded peak of P1.</p>" + comp_html)
    en = a["energies"]
    inner = a["internal"]
    energy_rows = [("E_i (incident)", en["E_i"]), ("E_r (reflected)", en["E_r"]), ("E_t (transmitted)", en["E_t"]),
                   (("E_kr, the bar faces' work on the specimen" if en.get("estimator") == "interface"
                     else "E_kr = E_i - (E_r + E_t)"), en["E_kr"]),
                   ("E_i - (E_r + E_t) from the waves", en.get("waves_E_kr", en["E_kr"])),
                   ("η = E_kr / E_i", en["eta"])]
    if inner:
        energy_rows += [(f"E_kr_internal at t = {inner['t_eval'] * 1e6:.1f} µs (run's accounting)", inner["E_kr_internal"]),
                        ("E_kr - E_kr_internal", en["E_kr"] - inner["E_kr_internal"])]
        energy_rows += [(f"  {k}", v) for k, v in inner["parts"].items()]
    w = a["windows"]
    windows = table_html([(k, getattr(w, k)[0] * 1e6, getattr(w, k)[1] * 1e6) for k in
                          ("incident", "reflected", "transmitted")],
                         ["window at the gauge", "start [µs]", "end [µs]"], numeric=(1, 2))
    notes = "".join(f"<li>{html.escape(n)}</li>" for n in s["notes"])
    m = a["meta"]
    links = " · ".join(f'<a href="{html.escape(c)}">{html.escape(os.path.basename(c))}</a>' for c in csvs)
    sections = [
        ("Run", f"<p>{html.escape(F.run_title(a))}<br>file <code>{html.escape(str(m['path']))}</code>, "
                f"{html.escape(str(m['engine_version']))}, kit {html.escape(str(m['kit_version']))}</p>"
                f"<ul class=\"note\">{notes}</ul>"
                f"<p class=\"note\">Sign convention (docs/model.md): bar strains tension positive; forces, specimen "
                f"stress and strain compression positive. Summary as JSON: <a href=\"summary.json\">summary.json</a>; "
                f"a single run of a chaotic fracture process: ensemble means over seeds come from "
                f"<code>./shpb run --seeds N</code>.</p>"),
        ("Headline", table_html(headline(s), ["quantity", "value"])),
        ("Energies", table_html(energy_rows, ["quantity", "J (η: -)"], numeric=(1,))),
        ("What E_kr is made of", energy_makeup_html(s)),
        ("(a) Pulses", windows + fig_or_note("pulses", "pulses")),
        ("Face forces and equilibrium", comp_html + fig_or_note("forces", "face forces")),
        ("(b) Specimen response", fig_or_note("response", "specimen response")),
        ("Energy accounting", fig_or_note("energy", "energy accounting")),
        ("(c) Fracture sequence", fig_or_note("fracture", "fracture sequence")),
        ("(d) Displacement field", fig_or_note("displacement", "displacement field")),
        ("Fracture pattern", fig_or_note("pattern", "fracture pattern")),
        ("Fracture animation", fig_or_note("animation", "fracture animation")),
        ("Every summary key (SI units)", table_html(rows, ["key", "value", "unit", "meaning"], numeric=(1,))),
        ("Parameters", table_html(params, ["parameter", "value (SI)"], numeric=(1,))),
        ("Data", f"<p>Time series as CSV: {links}</p><p class=\"note\">Grains for ParaView: "
                 f"<code>./shpb export FILE.h5 --vtk --out DIR</code></p>"),
    ]
    with open(os.path.join(out, "report.html"), "w", encoding="utf-8") as fh:
        fh.write(html_page(f"SHPB report — {os.path.basename(str(m['path']))}", sections))


def energy_makeup_html(s: Dict) -> str:
    """The crushing energy by its estimators (the faces' work, exact flux through the gauge links,
    EF c0 int eps^2, the run's accounting) and the accounting's make-up with shares (postprocess.summary keys)."""
    from .summary import make_up_text
    rows = [("E_kr, the bar faces' work on the specimen, ∫(P1 v1 − P2 v2) dt [J]", s.get("E_kr_interface")),
            ("E_kr, exact flux through the gauge links [J]", s.get("E_kr_flux")),
            ("E_kr, EF c0 ∫ε² dt [J]", s.get("E_kr_eps2")),
            ("E_kr, the run's accounting at the windows' close [J]", s.get("E_kr_internal")),
            ("flux − ∫ε² [J]", s.get("E_kr_estimator_difference")),
            ("∫ε² − accounting [J]", s.get("E_kr_eps2_difference"))]
    txt = make_up_text(s)
    return (f"<p>E_kr and η above use the estimator <code>{html.escape(str(s.get('energy_estimator')))}</code>. "
            f"Make-up of the accounting: {html.escape(txt) if txt else 'not recorded (lab record)'}; friction is "
            f"one total (grain–grain and grain–face together).</p>"
            + table_html([(k, v) for k, v in rows], ["quantity", "value"], numeric=(1,)))
