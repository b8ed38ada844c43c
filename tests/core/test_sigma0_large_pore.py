"""σ̃ = 0, large pores: the closed point-force limit (nanodrum.pointforce) and its hand-over.

Independent checks:

* the closed-form profile is integrated with the shape equations (nanodrum.shape.rhs, solve_ivp)
  from an interior point to the rim, which it must reach with ψ = 0, ρ = R_pore, z = 0;
* the closed-form energy 8x²/(1+x²) against a quadrature of the profile's bending energy, and
  the force against the finite difference of those quadratures (f = dE/dh0);
* collocation (point_force=False) against the limit where both apply, at both ends of the
  crossover ln c = −50, and the closed-form ln c against the collocation's;
* admissibility: the closed-form tip gap against the collocation's profile, and the status-8
  refusal beyond the second contact (R_pore = 40: u = 0.17294) also found by collocation.
"""
import math

import numpy as np
import pytest
from scipy.integrate import simpson, solve_ivp
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq

from nanodrum.linear import LinearProblem
from nanodrum.nonlinear import NonlinearProblem
from nanodrum.pointforce import (LOG_C_CROSSOVER, cap_energy, cap_force, cap_log_contact_radius,
                                 point_force_cap)
from nanodrum.shape import hamiltonian, rhs


def quad_energy(cap):
    return simpson(0.25 * cap.p_psi**2 / cap.rho, x=cap.s)


@pytest.mark.parametrize("pore, u", [(12.0, 0.3), (40.0, 0.1), (40.0, 0.17), (40.0, 0.6)])
def test_closed_form_solves_the_shape_equations(pore, u):
    """u = 0.17 and 0.6 at R = 40 overhang (max ψ > 90°, through the catenoid neck for x > 1)."""
    cap = point_force_cap(u * 0.5 * pore**2, pore)
    y = np.vstack([cap.psi, cap.rho, cap.z, cap.p_psi, cap.p_rho])
    assert np.max(np.abs(hamiltonian(y, cap.f, 0.0))) < 1e-12
    assert np.max(np.abs(cap.eq_residual)) < 1e-11
    assert cap.rim_residual < 1e-12
    # integrate the Hamilton equations from an interior point: rim conditions and the profile follow
    i = int(np.argmin(np.abs(cap.rho - 0.3 * pore)))
    y0 = np.r_[y[:, i], 0.0]
    sol = solve_ivp(lambda s, yy: rhs(yy, cap.f, 0.0), (cap.s[i], cap.s[-1]), y0, method="DOP853",
                    rtol=1e-12, atol=1e-13, dense_output=True)
    assert sol.success
    end = sol.y[:, -1]
    assert abs(end[0]) < 1e-8 and abs(end[1] - pore) < 1e-8 * pore and abs(end[2]) < 1e-8 * pore
    mid = int(0.5 * (i + cap.s.size - 1))
    assert np.allclose(sol.sol(cap.s[mid])[:3], y[:3, mid], atol=1e-8 * pore)


@pytest.mark.parametrize("pore, u", [(20.0, 0.2), (40.0, 0.15), (40.0, 0.9)])
def test_energy_by_quadrature_and_force_is_energy_slope(pore, u):
    h0 = u * 0.5 * pore**2
    cap = point_force_cap(h0, pore)
    # the part below rho = 1e-6 (and the bound cap) carries < 1e-10
    assert quad_energy(cap) == pytest.approx(cap.energy, rel=1e-8)
    assert cap.energy == pytest.approx(cap_energy(h0, pore), rel=1e-15)
    d = 1e-4 * h0
    slope = (quad_energy(point_force_cap(h0 + d, pore)) - quad_energy(point_force_cap(h0 - d, pore))) / (2 * d)
    assert slope == pytest.approx(cap.f, rel=1e-5)
    # small x: the clamped plate under a point force, K = 16 / R^2
    assert cap_force(1e-6 * pore, pore) == pytest.approx(16e-6 / pore, rel=1e-11)


def test_limit_agrees_with_collocation_at_large_indentation():
    """R = 40, u = 0.15 (ln c = −321): collocation from the closed-form profile (measured: force
    5e-10, energy 1e-12, ln c 3e-7 apart at the relaxed tolerance 1e-6)."""
    P = NonlinearProblem(0.0, 0.0, 40.0)
    pf = P.solve_h0(0.15 * 800.0)
    assert pf.success and pf.method == "point_force", pf.message
    assert pf.log_c < LOG_C_CROSSOVER
    co = P.solve_h0(pf.h0, guess=pf._guess, point_force=False, tol=1e-6)
    assert co.success and co.method == "collocation", co.message
    assert co.f == pytest.approx(pf.f, rel=5e-9)
    assert co.energy == pytest.approx(pf.energy, rel=1e-10)
    assert co.log_c == pytest.approx(pf.log_c, abs=1e-5)
    assert co.hamiltonian_residual < 1e-6


def test_continuous_across_the_crossover():
    """The default path switches from collocation to the limit where ln c of the limit falls
    below −50 (R = 40: u_x ≈ 0.065): just below u_x the collocation equals the limit's formula,
    just above the limit equals the collocation from its own profile."""
    pore = 40.0
    P = NonlinearProblem(0.0, 0.0, pore)
    ux = brentq(lambda u: cap_log_contact_radius(u * 800.0, pore) - LOG_C_CROSSOVER, 0.03, 0.15)
    lo = P.solve_h0(0.995 * ux * 800.0)
    hi = P.solve_h0(1.005 * ux * 800.0)
    assert lo.success and lo.method == "collocation", lo.message
    assert hi.success and hi.method == "point_force", hi.message
    assert lo.f == pytest.approx(cap_force(lo.h0, pore), rel=1e-8)
    assert lo.energy == pytest.approx(cap_energy(lo.h0, pore), rel=1e-9)
    assert lo.log_c == pytest.approx(cap_log_contact_radius(lo.h0, pore), abs=1e-5)
    co = P.solve_h0(hi.h0, guess=hi._guess, point_force=False, tol=1e-6)
    assert co.success, co.message
    assert co.f == pytest.approx(hi.f, rel=1e-8)


def test_tiny_indentation_limit_against_linear_and_collocation():
    """Small forces: ln c ≈ −4/f (here −4000); the limit against the linear theory (with the tip,
    without the nonlinearity: its c → 0 force 16 h0/R² times the limit's (1+x²)⁻²) and against
    the matched-start collocation."""
    pore, h0 = 40.0, 0.1
    x = h0 / pore
    P = NonlinearProblem(0.0, 0.0, pore)
    s = P.solve_h0(h0)
    assert s.success and s.method == "point_force", s.message
    lin = LinearProblem(0.0, 0.0, pore).solutions_at_h0(h0)
    assert lin and s.f == pytest.approx(lin[0].f / (1 + x * x) ** 2, rel=1e-10)
    # ln c is ∝ 1/f: the nonlinear O(x²) terms move it by 0.05 from the linear theory's
    assert s.log_c == pytest.approx(lin[0].log_c, rel=1e-4)
    co = P.solve_h0(h0, point_force=False)
    assert co.success and co.method == "collocation", co.message
    assert co.f == pytest.approx(s.f, rel=1e-8)
    assert co.log_c == pytest.approx(s.log_c, abs=1e-3)


def test_tip_gap_against_collocation_profile():
    """R = 12, u = 0.30 (c = 6e-11, collocation): its gap to the tip on rho > 1 equals the
    limit's; at u = 0.31 the limit touches the tip at rho ≈ 5.80, where the collocation branch
    is refused (tests/core/test_hard_cases2.py)."""
    pore = 12.0
    P = NonlinearProblem(0.0, 0.0, pore)
    co = P.solve_h0(0.30 * 72.0, point_force=False)
    assert co.success, co.message
    cap = point_force_cap(co.h0, pore)
    # compare along the arclength (the profile overhangs: z(rho) is not single-valued); the
    # collocation's starts at its first radius, the limit's at 1e-6 (near the apex s ≈ rho)
    near = cap.rho < 0.5
    s_co = co.s - co.s[0] + np.interp(co.rho[0], cap.rho[near], cap.s[near])
    sel = co.rho > 1.0
    rho_pf = CubicSpline(cap.s, cap.rho)(s_co[sel])
    gap_pf = CubicSpline(cap.s, cap.gap)(s_co[sel])
    gap_co = (-co.h0 + 0.5 * co.rho[sel] ** 2) - co.z[sel]
    assert np.allclose(co.rho[sel], rho_pf, atol=1e-5)
    assert np.allclose(gap_co, gap_pf, atol=1e-5)
    touch = point_force_cap(0.31 * 72.0, pore)
    assert touch.min_gap < -0.1 and touch.rho_min_gap == pytest.approx(5.8, abs=0.05)
    # ln c = -25 there: not solved by the limit, but refused by it (error ~ c^2 << the depth 0.44)
    r = P.solve_h0(0.31 * 72.0)
    assert not r.success and r.status == 8 and r.method == "point_force" and "touches the tip" in r.message
    assert math.isnan(r.f)


def test_refusal_beyond_second_contact_pore40():
    """R = 40: the limit is admissible up to u = 0.17294 and touches the tip at rho ≈ 15.5 beyond
    (this is where the collocation used to stall with status 7); beyond, every point is refused
    with status 8 and no number, also from a collocation started on the last admissible profile."""
    pore = 40.0
    P = NonlinearProblem(0.0, 0.0, pore)
    g = lambda u: point_force_cap(u * 800.0, pore).min_gap
    ustar = brentq(g, 0.172, 0.174, xtol=1e-7)
    assert ustar == pytest.approx(0.17294, abs=2e-5)
    assert point_force_cap(ustar * 800.0 * 1.001, pore).rho_min_gap == pytest.approx(15.5, abs=0.2)
    ok = P.solve_h0(0.1729 * 800.0)
    assert ok.success and ok.method == "point_force"
    for u in (0.1732, 0.5, 0.99):
        s = P.solve_h0(u * 800.0)
        assert not s.success and s.status == 8 and "touches the tip" in s.message
        assert math.isnan(s.f) and math.isnan(s.energy)
    co = P.solve_h0(0.1735 * 800.0, guess=ok._guess, point_force=False, tol=1e-6)
    assert not co.success and co.status == 8, co.message


def test_curve_pore40_to_the_maximum():
    """curve_h0 over 1e-4 … 0.99 of h0max: solved (closed form or collocation) up to u = 0.17,
    refused with status 8 beyond; forces on the solved part equal the limit's to 1e-8 where the
    limit applies."""
    pore = 40.0
    P = NonlinearProblem(0.0, 0.0, pore)
    u = np.array([1e-4, 1e-3, 0.1, 0.17, 0.2, 0.6, 0.99])
    sols = P.curve_h0(u * 800.0)
    assert [s.success for s in sols] == [True] * 4 + [False] * 3, [s.message for s in sols]
    assert all(s.method == "point_force" for s in sols)
    for s in sols[:4]:
        assert s.f == pytest.approx(cap_force(s.h0, pore), rel=1e-12)
        assert s.hamiltonian_residual < 1e-12
    for s in sols[4:]:
        assert s.status == 8 and math.isnan(s.f)


def test_point_force_refuses_outside_its_domain():
    s = NonlinearProblem(0.0, 0.0, 3.0).solve_h0(1.0, point_force=True)  # ln c = -1.6: the tip matters
    assert not s.success and s.status == 9 and math.isnan(s.f)
    s = NonlinearProblem(1.0, 0.0, 40.0).solve_h0(100.0, point_force=True)
    assert not s.success and s.status == 9


@pytest.mark.slow
def test_force_above_the_branch_maximum_is_refused():
    """σ̃ = 0, R = 40: the force has its maximum ≈ 3√3/R = 0.13 on the branch from the origin, which
    ends at the second contact (u = 0.173); f = 0.2 is explicitly not reached (status 10)."""
    s = NonlinearProblem(0.0, 0.0, 40.0).solve_force(0.2)
    assert not s.success and s.status == 10 and math.isnan(s.h0)
    assert "not reached" in s.message and "touches the tip" in s.message


@pytest.mark.slow
def test_large_force_by_root_search_in_h0():
    """σ̃ = 1000, R = 20, f = 1e4: the linear guess fails (mesh-node limit); the root search in h0
    finds it, checked by an independent tighter solve at the h0 found."""
    P = NonlinearProblem(1000.0, 0.0, 20.0)
    s = P.solve_force(1e4)
    assert s.success and "root search in h0" in s.message, s.message
    assert s.f == pytest.approx(1e4, rel=1e-10)
    c = P.solve_h0(s.h0, tol=1e-9)
    assert c.success and c.f == pytest.approx(1e4, rel=1e-8)
