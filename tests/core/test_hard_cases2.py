"""Hard cases II: zero tension with large pores, and high tension near the maximal indentation.

Independent checks used here:

* f = dE/dh0 from two further solves (the force is never read off the same solution);
* at σ̃ = 0 and a contact radius c ≪ 1 the tip size drops out and the computed curve equals
  E = 8x²/(1 + x²), f = 16x / (R_pore (1 + x²)²) with x = h0/R_pore (measured here to agree
  to ≤ 2e-8 where c ≤ 2e-3; its small-x limit is the clamped-plate K = 16/R_pore²);
* tiny forces: the linear theory.
"""
import math

import numpy as np
import pytest

from nanodrum.linear import LinearProblem
from nanodrum.nonlinear import NonlinearProblem
from nanodrum.curve import force_indentation


def cap_force(h0, pore):
    x = h0 / pore
    return 16.0 * x / (pore * (1.0 + x * x) ** 2)


def energy_slope(P, s, rel):
    d = rel * s.h0
    lo = P.solve_h0(s.h0 - d, guess=s._guess, tol=s.tolerance)
    hi = P.solve_h0(s.h0 + d, guess=s._guess, tol=s.tolerance)
    assert lo.success and hi.success, (lo.message, hi.message)
    return (hi.energy - lo.energy) / (2 * d)


@pytest.fixture(scope="module")
def zero12():
    return NonlinearProblem(0.0, 0.0, 12.0)


@pytest.mark.parametrize("u", [0.05, 0.1, 0.15])
def test_zero_tension_large_pore_from_linear_guess(zero12, u):
    """u = h0/h0max = 0.05-0.15 at R_pore = 12 used to fail (the nonlinear contact radius is up to
    30x below the linear one); the log-radius collocation solves them from the linear guess."""
    h0 = u * 72.0
    s = zero12.solve_h0(h0, continuation=False)
    assert s.success, s.message
    assert s.contact_radius < 2e-3
    assert s.f == pytest.approx(cap_force(h0, 12.0), rel=1e-7)
    assert energy_slope(zero12, s, 1e-3) == pytest.approx(s.f, rel=1e-5)
    assert s.hamiltonian_residual < 1e-8


def test_zero_tension_linear_guess_can_lead_inside_the_tip(zero12):
    """At u = 0.4 the linear guess converges to a profile that passes through the tip (reported as
    a success before): now an explicit failure, status 8."""
    s = zero12.solve_h0(0.4 * 72.0, continuation=False)
    assert not s.success and s.status == 8
    assert "penetrates the tip" in s.message
    assert math.isnan(s.energy)


def test_zero_tension_tiny_force_large_pore():
    for pore in (12.0, 40.0):
        s = NonlinearProblem(0.0, 0.0, pore).solve_force(1e-6)
        assert s.success, s.message
        lin = LinearProblem(0.0, 0.0, pore).solutions_at_force(1e-6)[0]
        assert s.h0 == pytest.approx(lin.h0, rel=1e-8)


def test_high_tension_99_percent_of_maximum():
    """sigma = 1000, R_pore = 20 (R_pore/lambda = 632) at 99 % of h0max; checked against dE/dh0
    (measured agreement 2e-9)."""
    P = NonlinearProblem(1000.0, 0.0, 20.0)
    s = P.solve_h0(0.99 * 200.0)
    assert s.success, s.message
    assert s.f > 1e4
    assert energy_slope(P, s, 2e-5) == pytest.approx(s.f, rel=1e-7)


def test_curve_zero_tension_large_pore(zero12):
    """curve_h0 across the range where the contact radius first grows and then collapses
    (c = 6e-5, 3e-5, 6e-11): continuation with the log-radius form and the matched start."""
    h = np.array([0.05, 0.2, 0.3]) * 72.0
    sols = zero12.curve_h0(h)
    assert all(s.success for s in sols), [s.message for s in sols]
    for s in sols:
        assert s.f == pytest.approx(cap_force(s.h0, 12.0), rel=1e-7)
    assert sols[-1].contact_radius < 1e-9


@pytest.mark.slow
def test_curve_zero_tension_refuses_beyond_second_contact(zero12):
    """Beyond h0 ≈ 21.96 (u ≈ 0.305) the branch from the origin touches the tip at rho ≈ 5.8;
    the model has one contact region only, so the points beyond are refused (status 8)."""
    sols = zero12.curve_h0(np.array([0.3, 0.31, 0.5]) * 72.0)
    assert sols[0].success
    for s in sols[1:]:
        assert not s.success and s.status == 8, s.message
        assert "touches the tip" in s.message and math.isnan(s.f)


@pytest.mark.slow
@pytest.mark.parametrize("pore, u", [(20.0, 0.05), (20.0, 0.1), (40.0, 0.05)])
def test_zero_tension_larger_pores(pore, u):
    P = NonlinearProblem(0.0, 0.0, pore)
    h0 = u * 0.5 * pore**2
    s = P.solve_h0(h0)
    assert s.success, s.message
    assert s.f == pytest.approx(cap_force(h0, pore), rel=1e-7)
    assert energy_slope(P, s, 1e-3) == pytest.approx(s.f, rel=1e-5)


@pytest.mark.slow
def test_high_tension_curve_to_the_maximum():
    """curve_h0 beyond 80 % of h0max (used to stall there): forces checked against dE/dh0."""
    P = NonlinearProblem(1000.0, 0.0, 20.0)
    sols = P.curve_h0(np.array([0.8, 0.9, 0.95, 0.99]) * 200.0)
    assert all(s.success for s in sols), [s.message for s in sols]
    f = [s.f for s in sols]
    assert f == sorted(f)
    for s in sols:
        assert energy_slope(P, s, 2e-5) == pytest.approx(s.f, rel=1e-6)


@pytest.mark.slow
def test_fast_path_zero_tension_large_pore():
    """The fast path follows the branch from the origin (closed form) and hands points beyond the
    second contact to collocation, which refuses them."""
    h = np.array([0.1, 0.2, 0.31]) * 72.0
    r = force_indentation(0.0, 0.0, 12.0, h, method="fast")
    assert r.success.tolist() == [True, True, False]
    assert np.allclose(r.f[:2], cap_force(h[:2], 12.0), rtol=1e-7)
    assert math.isnan(r.f[2]) and "touches the tip" in r.messages[2]
