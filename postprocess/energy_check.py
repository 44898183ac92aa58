"""``python3 -m postprocess.energy_check FILE.h5 ...``: the crushing energy by its estimators, side by side.

For each result file: E_kr from the bar faces' work on the specimen (simulations: the recorded
face forces and positions; the kit's headline), from the exact energy flux through the gauge links (when the file
records ``bars/incident_gauge_velocity`` and ``bars/transmitted_gauge_velocity``), from
EF c0 int eps^2 dt, and the run's own accounting E_kr_internal (postprocess.specimen), with each
wave estimate's difference from the accounting [mJ and %], and the make-up of the accounting.
The goal of issue 17: within 10 % (or 0.2 mJ) on an intact specimen, within 1 % on the base case:
the faces' work meets it (within the accounting's own energy drift); the waves' estimators cannot,
because the bars' ripple between gauge and face is still there when the windows close.
"""
from __future__ import annotations

import sys


def rows(paths):
    from .schema import read_result
    from .summary import summarize
    for p in paths:
        yield p, summarize(read_result(p))


def text(path: str, s) -> str:
    from .summary import make_up_text
    ref = s.get("E_kr_internal")

    def cmp(v):
        if v is None:
            return "n/a (not recorded)"
        if ref is None:
            return f"{v * 1e3:.4g} mJ"
        d = v - ref
        pct = f", {100 * d / ref:+.3g} %" if ref else ""
        return f"{v * 1e3:.4g} mJ (− accounting: {d * 1e3:+.4g} mJ{pct})"
    return "\n".join([
        f"{path}  [estimator used for E_kr: {s.get('energy_estimator')}]",
        f"  E_kr faces' work {cmp(s.get('E_kr_interface'))}",
        f"  E_kr flux        {cmp(s.get('E_kr_flux'))}",
        f"  E_kr EF c0 ∫ε²   {cmp(s.get('E_kr_eps2'))}",
        f"  E_kr accounting  {'n/a' if ref is None else f'{ref * 1e3:.4g} mJ'} at t = "
        f"{(s.get('t_energy_eval') or 0) * 1e6:.1f} µs: {make_up_text(s) or 'n/a'}",
        f"  E_i flux / ε²    " + (f"{s['E_i']:.5g} J" if s.get("E_kr_flux") is not None else "n/a") +
        f" / {s.get('E_i_eps2'):.5g} J"])


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv:
        sys.stderr.write(__doc__)
        return 2
    for p, s in rows(argv):
        print(text(p, s))
    return 0


if __name__ == "__main__":
    sys.exit(main())
