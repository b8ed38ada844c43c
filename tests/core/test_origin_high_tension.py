"""The origin branch at high tension (R_pore/λ > 8): multiple shooting against independent methods.

Single shooting from the contact point to the rim loses digits as exp(R_pore/λ) (refused beyond
R_pore/λ = 25, unusable beyond ≈ 8); nanodrum.origin switches to multiple shooting there.  Checks:
collocation (scipy solve_bvp in nanodrum.nonlinear: another discretisation and formulation) at the
indentation of branch nodes gives the same force and contact radius; at moderate tension, where
single shooting is exact to its step error, both shooting methods give the same branch; warm starts
equal cold starts; beyond the supported range the result is an explicit refusal."""

import math

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from nanodrum.nonlinear import NonlinearProblem
from nanodrum.origin import MAX_PORE_OVER_LAMBDA, origin_branch


def _compare_with_collocation(br, targets, rtol):
    """Collocation at h̃0 of the branch nodes nearest to ``targets`` (nodes whose h̃0 is taken by another
    point of the branch are skipped: the collocation could land on the other solution)."""
    prob = NonlinearProblem(br.sigma, br.w, br.pore)
    picked, worst = 0, 0.0
    for target in targets:
        i = int(np.argmin(np.abs(br.h0 - target)))
        t = br.h0[i]
        if not t > 0 or np.any((br.h0[:-1] - t) * (br.h0[1:] - t) < 0):  # tented, or another point at this h0
            continue
        s = prob.solve_h0(float(t))  # tol 1e-8: f within 1e-11 of tol 1e-10 here, 15x cheaper
        assert s.success, s.message
        df = abs(s.f - br.f[i]) / (1 + abs(br.f[i]))
        dc = abs(s.contact_radius - math.exp(br.u[i])) / math.exp(br.u[i])
        assert df < rtol and dc < 10 * rtol, (t, s.f, br.f[i], s.contact_radius, math.exp(br.u[i]))
        worst = max(worst, df)
        picked += 1
    return picked, worst


@pytest.mark.parametrize("sigma, w, pore, f_max, dt, rtol", [
    (100.0 / 9.0, 15.0, 3.0, 30.0, 0.1, 1e-6),     # R_pore/λ = 10
    (100.0, 130.0, 3.0, 100.0, 0.1, 1e-6),         # R_pore/λ = 30
    (10000.0 / 9.0, 40.0, 3.0, 500.0, 0.2, 1e-5),  # R_pore/λ = 100 (at the fit's step)
])
def test_high_tension_branch_matches_collocation(sigma, w, pore, f_max, dt, rtol):
    br = origin_branch(sigma, w, pore, f_max, dt=dt, refine=False)
    assert br.success and br.status == 0, br.message
    assert br.method == "multiple shooting" and br.n_segments > 1
    assert br.f.min() < -1.0  # adhesion: the branch pulls (negative forces) before it pushes
    assert br.f[-1] >= f_max and br.max_residual < 1e-9
    # linear theory (exact as c -> 0) at u_min = -30 (f ≈ 0.01 there); measured 2e-5 to 1.1e-4 at dt = 0.1:
    # the step error of the logarithmic start (single shooting has the same, ∝ dt⁴)
    assert br.joint_error < 1e-3
    picked, worst = _compare_with_collocation(br, (0.02, 0.1, 0.4, 1.0, 2.0), rtol)
    assert picked >= 3, picked


@pytest.mark.parametrize("sigma, w, pore, f_max", [
    (1.0, 3.4, 30.0, 10.0),    # R_pore/λ = 30 by a large pore
    (6.25, 10.0, 40.0, 40.0),  # R_pore/λ = 100 by a large pore
])
def test_large_pore_branch_matches_collocation(sigma, w, pore, f_max):
    br = origin_branch(sigma, w, pore, f_max, dt=0.1, refine=False)
    assert br.success and br.method == "multiple shooting", br.message
    assert br.f.min() < -1.0
    picked, _ = _compare_with_collocation(br, (0.3, 1.0, 3.0), 1e-6)
    assert picked >= 2


def test_multiple_and_single_shooting_agree_at_moderate_tension():
    """R_pore/λ = 3, where single shooting keeps its digits: the two shooting methods (different
    discretisations of t, different unknowns) give the same branch to their step error.  Single shooting
    at dt = 0.025 at the nodes (c > 1e-3) of the multiple-shooting branch at dt = 0.1: measured 2e-8
    relative in f̃ (single shooting at dt = 0.1 is 5e-6 off near the pore edge, where multiple shooting,
    whose steps shrink with the profile, is not).  At tiny c, f̃ at fixed u is ill-conditioned (h̃0 and f̃
    barely change with u) and the step error of either method shows there: excluded."""
    a = origin_branch(1.0, 3.4, 3.0, 3.0, dt=0.025, refine=False, method="single")
    b = origin_branch(1.0, 3.4, 3.0, 3.0, dt=0.1, refine=False, method="multiple")
    assert a.success and b.success and a.method == "single shooting" and b.method == "multiple shooting"
    m = b.u > math.log(1e-3)
    f, shot, conv, _, _ = a.solver().newton(b.u[m], b.f[m], None, 1e-11)
    assert conv.all() and m.sum() >= 10
    assert np.max(np.abs(f - b.f[m]) / (1 + np.abs(b.f[m]))) < 1e-6
    assert np.max(np.abs(shot.h0 - b.h0[m])) < 1e-6
    assert b.f.min() < -2.0  # through the adhesive part


def test_high_tension_warm_start_equals_cold_start():
    cold0 = origin_branch(100.0, 130.0, 3.0, 100.0, refine=False, dt=0.2)
    warm = origin_branch(103.0, 127.0, 3.0, 100.0, guess=cold0, dt=0.2)
    cold = origin_branch(103.0, 127.0, 3.0, 100.0, dt=0.2)
    assert warm.success and cold.success and warm.start == "warm" and cold.start == "cold"
    assert warm.method == "multiple shooting" and warm.nfev < cold.nfev / 2  # measured 1/3
    sh, sf = cold.splines()
    m = (warm.u > cold.u[0]) & (warm.u < cold.u[-1])
    tol = max(1e-3, 2.0 * cold.interpolation_error)
    assert np.max(np.abs(sf(warm.u[m]) - warm.f[m]) / (1 + np.abs(warm.f[m]))) < tol
    # at the warm start's nodes, a solve from the cold branch's values lands on the same points
    sol = cold.solver()
    aux = sol.decode(warm.u[m], CubicSpline(cold.u, sol.encode(cold.u, cold._aux), axis=0)(warm.u[m]))
    f, shot, conv, _, _ = sol.newton(warm.u[m], sf(warm.u[m]), aux, 1e-10)
    assert conv.all() and np.max(np.abs(f - warm.f[m]) / (1 + np.abs(f))) < 1e-7


def test_refusals_beyond_the_supported_range():
    ratio = 1.2 * MAX_PORE_OVER_LAMBDA
    far = origin_branch((ratio / 3.0) ** 2, 5.0, 3.0, 100.0)
    assert not far.success and far.status == 3 and "R_pore/lambda" in far.message
    single = origin_branch(20.0, 5.0, 4.5, 40.0, method="single")  # R_pore/λ = 20
    assert not single.success and single.status == 3 and "single shooting" in single.message
    assert origin_branch(20.0, 5.0, 4.5, 40.0, dt=0.2, refine=False).success  # auto: multiple shooting
