"""Issue 2, the remaining gaps of the exact w = 0 solver's range (reports/range_sweep.md).

1. Tiny forces at high tension: the linear limit (nanodrum.nonlinear, "Linear limit").
"""
import math

import numpy as np
import pytest
from scipy.special import i0e, i1e, k0e, k1e

from nanodrum.nonlinear import NonlinearProblem, LINEAR_BOUND_FACTOR, LINEAR_LIMIT_FACTOR

EULER_GAMMA = 0.5772156649015329


def point_force_plate_indentation(f, sigma, pore):
    """Independent closed form: linear clamped plate under tension with a point force at the
    centre, h = A + B ln ρ + C1 I0(ρ/λ) + B K0(ρ/λ) (regular at 0), flux −σ̃B = −f̃/2,
    h(R) = h'(R) = 0; returns h(R) − h(0).  (The tip drops out when c is exponentially small.)"""
    lam = 1.0 / math.sqrt(sigma)
    X = pore / lam
    B = f / (2.0 * sigma)
    c1_i0m1 = B * (k1e(X) * math.exp(-X) - lam / pore) * (i0e(X) - math.exp(-X)) / i1e(X)
    return B * (math.log(pore / (2.0 * lam)) + EULER_GAMMA + k0e(X) * math.exp(-X)) + c1_i0m1


@pytest.mark.parametrize("pore", [1.2, 40.0])
def test_tiny_force_at_high_tension_is_solved(pore):
    """f̃ = 1e-6 at σ̃ = 1000 (status 10 before: ln c = −4e6, the collocation matrix is singular)."""
    P = NonlinearProblem(1000.0, 0.0, pore)
    s = P.solve_force(1e-6)
    assert s.success and s.status == 0, s.message
    assert s.method == "linear_limit"
    assert s.f == 1e-6
    assert s.tolerance <= LINEAR_LIMIT_FACTOR * 1e-8
    assert s.log_c < -3e6
    # the point-force plate in closed form (exact up to O(c^2), c = e^-4e6)
    assert s.h0 == pytest.approx(point_force_plate_indentation(1e-6, 1000.0, pore), rel=1e-10)
    # linear elasticity: E^h = f h0 / 2; the profile closes at the rim
    assert s.energy == pytest.approx(0.5 * s.f * s.h0, rel=1e-8)
    assert s.rim_residual < 1e-20 and abs(s.z[0] + s.h0) < 1e-12 * s.h0
    # the same point in the constant-indentation ensemble
    t = P.solve_h0(s.h0)
    assert t.success and t.method == "linear_limit" and t.f == pytest.approx(1e-6, rel=1e-10)


def test_bound_holds_against_the_exact_point_force_solution():
    """σ̃ = 0: the exact nonlinear point-force shape (closed form, nanodrum.pointforce) against the
    linear limit: relative force difference 2x² + O(x⁴) (x = h0/R) below the bound 3 ψ_max²,
    with ψ_max = 4x/e (ratio e²/8 = 0.92), shrinking with order 2."""
    P = NonlinearProblem(0.0, 0.0, 3.0)
    xs = np.array([1e-4, 1e-3, 1e-2])
    d, B, psi = [], [], []
    for x in xs:
        exact = P.solve_h0(x * 3.0)
        assert exact.success and exact.method == "point_force", exact.message
        lin = P.linear.solutions_at_h0(x * 3.0)[0]
        b, pm, *_ = P.linear_limit_bound(lin)
        d.append(abs(exact.f / lin.f - 1.0))
        B.append(b)
        psi.append(pm)
    d, B, psi = map(np.array, (d, B, psi))
    assert np.all(d <= B)
    assert np.allclose(psi, 4 * xs / math.e, rtol=1e-3)
    assert np.allclose(d / psi**2, math.e**2 / 8, rtol=2e-2)
    order = np.polyfit(np.log(xs), np.log(d), 1)[0]
    assert order == pytest.approx(2.0, abs=0.01)


def test_bound_holds_against_collocation_at_high_tension():
    """σ̃ = 1000, R̃ = 1.2 where collocation works: the measured linear–nonlinear difference of f
    is below the bound and O(ψ_max²) (ratio ≈ 0.2: the membrane limit is the mildest)."""
    P = NonlinearProblem(1000.0, 0.0, 1.2)
    hs = np.array([0.003, 0.012]) * 0.72
    d, B, psi = [], [], []
    for h in hs:
        s = P.solve_h0(h, tol=1e-10, linear_limit=False)
        assert s.success and s.method == "collocation", s.message
        lin = P.linear.solutions_at_h0(h)[0]
        b, pm, *_ = P.linear_limit_bound(lin)
        d.append(abs(s.f / lin.f - 1.0))
        B.append(b)
        psi.append(pm)
        # where the bound is not below the tolerance, the automatic choice is collocation
        assert b > LINEAR_LIMIT_FACTOR * 1e-8
    d, B, psi = map(np.array, (d, B, psi))
    assert np.all(d <= B) and np.all(d >= 1e-6)
    # O(ψ_max²) with a coefficient far below the bound's 3 (measured 0.23 and 0.21; in h0 the
    # order is 1.83 here, not 2, because the contact radius grows from e^-6.6 to e^-3.9)
    assert np.all((d / psi**2 > 0.1) & (d / psi**2 < 0.5))


def test_linear_limit_agrees_with_collocation_where_both_apply():
    """σ̃ = 1, R̃ = 3, f̃ = 1e-6 (c = e^-4e6): the matched collocation and the linear limit
    agree to the collocation's accuracy; forced on a point with large slopes it refuses."""
    P = NonlinearProblem(1.0, 0.0, 3.0)
    a = P.solve_force(1e-6)
    b = P.solve_force(1e-6, linear_limit=False)
    assert a.success and b.success, (a.message, b.message)
    assert a.method == "linear_limit" and b.method == "collocation"
    assert a.h0 == pytest.approx(b.h0, rel=1e-8)
    assert a.energy == pytest.approx(b.energy, rel=1e-7)
    r = P.solve_h0(0.3, linear_limit=True)
    assert not r.success and r.status == 11 and "not valid" in r.message
    assert r.h0 == 0.3 and math.isnan(r.f) and not math.isfinite(r.energy)  # a refusal carries no numbers


# 2. f̃ = 1e4 near the maximal indentation (status 1 / 10 before)

def _energy_slope(P, s, d):
    lo = P.solve_h0(s.h0 - d, guess=s._guess, tol=s.tolerance)
    hi = P.solve_h0(s.h0 + d, guess=s._guess, tol=s.tolerance)
    assert lo.success and hi.success, (lo.message, hi.message)
    return (hi.energy - lo.energy) / (2 * d)


@pytest.mark.slow
@pytest.mark.parametrize("sigma, pore", [(100.0, 20.0), (1.0, 40.0)])
def test_large_force_near_the_maximal_indentation(sigma, pore):
    """f̃ = 1e4: R̃ = 20, σ̃ = 100 (the root search in h0 used to fail inside its bracket with the
    mesh-node limit) and R̃ = 40, σ̃ = 1 (the force lies above u = 0.999, the old grid's top:
    status 10).  Checked by an independent quantity: f = dẼ/dh̃0 by central differences of
    the energies of two further solves (step 1e-3 of the gap to h0max)."""
    P = NonlinearProblem(sigma, 0.0, pore)
    hmax = 0.5 * pore**2
    s = P.solve_force(1e4)
    assert s.success, s.message
    assert abs(s.f - 1e4) < 1e-6 * 1e4
    assert 0.99 * hmax < s.h0 < hmax
    assert s.rim_residual < 1e-8 and s.hamiltonian_residual < 1e-5
    d = 1e-3 * (hmax - s.h0)
    assert _energy_slope(P, s, d) == pytest.approx(s.f, rel=1e-5)
