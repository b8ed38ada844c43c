"""The fit's cold branches are refined to its spline tolerance (a fraction of the data noise), so that its χ² does
not depend on where the grid it inherits was made (issue 7/5: at R_pore/λ 30 a cold grid missed the adhesive
plateau by 0.67 noise)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import pipeline.fitting.adhesive as A
from nanodrum.origin import origin_branch
from nanodrum.scaling import Scales

KT20 = 20 * 1.380649e-23 * 298.15


def test_fit_model_cold_branch_meets_the_spline_tolerance():
    """AdhesiveModel.branch (the moderate-adhesion case's σ̃ 0.97, w̃ 3.4, R̃_pore 3) with a noise whose tolerance
    (SPLINE_TOL_NOISE of it) is 0.3 of the plain cold grid's measured mid-point error: the model's cold branch
    reports a measured error below its tolerance, with nodes added to the plain grid's."""
    sc = Scales(20e-9, KT20)
    data = SimpleNamespace(tip_radius_m=20e-9, pore_radius_m=60e-9, spring_constant_N_per_m=0.02,
                           force_approach_N=np.array([0.0, 150e-12]), noise_N=1.0)
    model = A.AdhesiveModel(data)
    sigma, w, pore = sc.sigma(0.2e-3), sc.w(0.35e-3), sc.length(60e-9)
    kc = 0.02 / sc.spring_constant_unit_N_per_m
    depth = 80e-9
    f_max = (1.3 * 150e-12 / sc.force_unit_N + 0.1 * kc * depth / 20e-9 + 2.0) * A.BRANCH_HEADROOM
    plain = origin_branch(sigma, w, pore, f_max, refine=False, dt=A.FIT_DT)
    data.noise_N = 0.3 * plain.interpolation_error * sc.force_unit_N / A.SPLINE_TOL_NOISE
    tol = model.interp_tol(KT20)
    assert tol == A.spline_tolerance(data.noise_N, 20e-9, KT20) < plain.interpolation_error
    br = model.branch(0.2e-3, KT20, 0.35e-3, depth)
    assert br.start == "cold" and br.success
    assert br.interpolation_error <= tol
    assert br.u.size > plain.u.size and np.isin(plain.u, br.u).all()


@pytest.mark.slow
def test_large_pore_fit_does_not_depend_on_the_grid_history(tmp_path, monkeypatch):
    """benchmarks/adhesive_fit_speed's large-pore case (R_pore/λ 30, seed 1), fitted with the start search twice:
    with the fit's homotopies and with warm starts that skip the 16-step homotopy (cold instead: another chain of
    grids).  Before the spline tolerance the two ended at χ² 2835.09 and 2866.14 (σ 0.25 stderr apart); now both
    results agree to 0.02 stderr and 0.5 in χ², and each reports a spline effect on its path forces below 0.05
    noise.  ~70 s."""
    import importlib.util
    from pathlib import Path
    from nanodrum.origin import MAX_PORE_OVER_LAMBDA
    from pipeline.simulate import SimulationParameters, process_simulated, write_simulated

    spec = importlib.util.spec_from_file_location(
        "adhesive_fit_speed", Path(__file__).resolve().parents[2] / "benchmarks" / "adhesive_fit_speed.py")
    S = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(S)
    case = next(c for c in S.CASES if "large pore" in c)
    csv, _ = write_simulated(tmp_path / "large.csv", SimulationParameters(**{**S.BASE, **S.CASES[case]}))
    pc, _ = process_simulated(csv)
    data = A.adhesive_data_from_processed(pc)
    monkeypatch.setattr(A, "MAX_FIT_PORE_OVER_LAMBDA", MAX_PORE_OVER_LAMBDA)
    recs = []
    for homotopy in ((1, 4, 16), (1, 4)):
        monkeypatch.setattr(A, "FIT_HOMOTOPY", homotopy)
        recs.append(A.fit_adhesive(data, bending_rigidity_J=S.KT20))
    a, b = recs
    assert a.status == "ok" and b.status == "ok", (a.message, b.message)
    assert abs(a.tension_N_per_m - b.tension_N_per_m) < 0.02 * a.tension_N_per_m_stderr
    assert abs(a.adhesion_J_per_m2 - b.adhesion_J_per_m2) < 0.02 * a.adhesion_J_per_m2_stderr
    assert abs(a.chisqr - b.chisqr) < 0.5
    for r in recs:
        assert r.settings["solver"]["spline_path_error_over_noise"] < 0.05
