"""The fit's cold branches are refined to its spline tolerance (a fraction of the data noise), so that its χ² does
not depend on where the grid it inherits was made (issue 7/5: at R_pore/λ 30 a cold grid missed the adhesive
plateau by 0.67 noise)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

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
