"""postprocess.summary's energy keys and the comparison printout, on a simulated file with the gauge
velocities added (a copy in tmp_path; the flux is then the estimator) and without them."""
import numpy as np
import pytest


def test_summary_uses_the_flux_when_the_gauge_velocities_are_there(tmp_path):
    from postprocess.schema import read_result
    from postprocess.summary import summarize
    from postprocess import energy_check
    r = read_result(_file(tmp_path))
    s = summarize(r)
    # a simulation: the headline is the faces' work; the waves' E_kr (no gauge velocities: eps^2) beside it
    assert s["energy_estimator"] == "interface" and s["E_kr"] == s["E_kr_interface"] is not None
    assert s["E_kr_flux"] is None and s["E_kr_waves"] == s["E_kr_eps2"]
    parts = [s[k] for k in ("E_kr_bond_failure", "E_kr_friction", "E_kr_kinetic", "E_kr_elastic", "E_kr_damping",
                            "E_kr_contacts")]
    assert sum(parts) == pytest.approx(s["E_kr_internal"], rel=1e-12)
    # the same record with gauge velocities of a right-going wave, v = -c0 eps: the flux equals eps^2
    r2 = dict(r)
    c0 = float(r["geometry"]["c0"])
    from postprocess.analysis import analyze
    a, b = analyze(r)["windows"].slices["reflected"]
    vi = -c0 * np.asarray(r["bars/incident_gauge_strain"], float)
    vi[a:b] *= -1.0                     # the reflected wave runs towards -x: v = +c0 eps
    r2["bars/incident_gauge_velocity"] = vi
    r2["bars/transmitted_gauge_velocity"] = -c0 * np.asarray(r["bars/transmitted_gauge_strain"])
    s2 = summarize(r2)
    assert s2["energy_estimator"] == "interface" and s2["E_kr"] == s["E_kr"]   # the faces' work: no gauge data
    for k in ("E_i", "E_r", "E_t"):   # one travelling wave per window: flux and eps^2 agree exactly
        assert s2[k] == pytest.approx(s[k + "_eps2"], rel=1e-9), k
    assert s2["E_kr_flux"] == s2["E_kr_waves"] and s2["E_kr_estimator_difference"] is not None
    assert s2["units"]["E_kr_flux"] == "J"
    out = energy_check.text("x.h5", s2)
    assert "flux" in out and "mJ" in out and "accounting" in out


def _file(tmp_path):
    """A YADE-free simulated result: the kit's synthetic chain (tests/synthetic.py)."""
    import synthetic
    p = str(tmp_path / "s.h5")
    synthetic.chain_file(p)
    return p
