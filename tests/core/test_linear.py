import math

import numpy as np
import pytest
from scipy import integrate

from nanodrum.errors import InputError
from nanodrum.linear import (LinearProblem, linear_spring_constant, tension_only_indentation,
                             zero_tension_spring_constant)


@pytest.mark.parametrize("sigma, w, pore, log_c", [(1.0, 0.0, 3.0, -1.0), (0.0, 0.0, 3.0, -2.0),
                                                  (1000.0, 0.0, 20.0, 0.0), (1.0, 0.5, 3.0, -0.5),
                                                  (1e-3, 0.0, 2.0, -3.0)])
def test_all_five_boundary_conditions(sigma, w, pore, log_c):
    sol = LinearProblem(sigma, w, pore).solve_contact(log_c)
    c = sol.contact_radius
    rho, h, dh, d2h = sol.profile(np.array([c, pore]), derivatives=True)
    assert h[0] == pytest.approx(-sol.h0 + c * c / 2, abs=1e-12)
    assert dh[0] == pytest.approx(c, abs=1e-12)
    assert d2h[0] == pytest.approx(1 - math.sqrt(w), abs=1e-10)
    assert h[1] == pytest.approx(0, abs=1e-12)
    assert dh[1] == pytest.approx(0, abs=1e-12)


def _quad_energy(sol):
    """Free energy by quadrature in ln(rho), independent of the boundary identity."""
    sig = sol.sigma

    def integrand(u):
        rho = math.exp(u)
        _, _, d1, d2 = sol.profile(np.array([rho]), derivatives=True)
        lap = d2[0] + d1[0] / rho
        return (lap**2 + sig * d1[0] ** 2) * rho * rho

    lo, hi = sol.log_c, math.log(sol.pore)
    pts = np.linspace(lo, hi, 9)[1:-1]
    return integrate.quad(integrand, lo, hi, points=pts, limit=400, epsabs=0, epsrel=1e-12)[0]


@pytest.mark.parametrize("sigma, pore", [(1.0, 3.0), (0.0, 3.0), (30.0, 5.0)])
def test_energy_identity_against_quadrature(sigma, pore):
    sol = LinearProblem(sigma, 0.0, pore).solve_contact(-1.0)
    c = sol.contact_radius
    e_bound = 4.0 * c * c / 2 + sigma * c**4 / 4
    assert sol.energy - e_bound == pytest.approx(_quad_energy(sol), rel=1e-8)


@pytest.mark.parametrize("sigma, w", [(1.0, 0.0), (4.0, 0.0), (1.0, 0.3)])
def test_force_is_energy_derivative(sigma, w):
    p = LinearProblem(sigma, w, 3.0)
    h0 = 0.8
    d = 1e-4
    e = [min(p.solutions_at_h0(h0 + k * d), key=lambda s: s.energy).energy for k in (-1, 1)]
    f = min(p.solutions_at_h0(h0), key=lambda s: s.energy).f
    assert (e[1] - e[0]) / (2 * d) == pytest.approx(f, rel=1e-7)


def test_h0_of_f_inverts_f_of_h0():
    p = LinearProblem(1.0, 0.0, 3.0)
    s = p.solutions_at_h0(1.3)[0]
    s2 = p.solutions_at_force(s.f)[0]
    assert s2.h0 == pytest.approx(1.3, rel=1e-12)


def test_zero_tension_limit():
    assert linear_spring_constant(0.0, 3.0) == pytest.approx(zero_tension_spring_constant(3.0), rel=1e-10)
    # continuity of the series basis towards sigma = 0
    assert linear_spring_constant(1e-9, 3.0) == pytest.approx(linear_spring_constant(0.0, 3.0), rel=1e-7)
    # and across the series/Bessel switch at R_pore/lambda = 2
    k_lo = linear_spring_constant((2 - 1e-9) ** 2 / 9, 3.0)
    k_hi = linear_spring_constant((2 + 1e-9) ** 2 / 9, 3.0)
    assert k_lo == pytest.approx(k_hi, rel=1e-7)


def test_tension_only_limit_is_approached():
    """sigma -> infinity at fixed f/sigma: h0 tends to the paper's eq. (17); the error shrinks like lambda."""
    pore, g = 3.0, 0.5  # g = f/sigma
    errs = []
    for sigma in (1e2, 1e4, 1e6):
        h0 = LinearProblem(sigma, 0.0, pore).solutions_at_force(g * sigma)[0].h0
        errs.append(abs(h0 / tension_only_indentation(g, pore) - 1))
    assert errs[2] < 0.02
    assert errs[0] > errs[1] > errs[2]
    assert errs[1] / errs[2] == pytest.approx(10, rel=0.3)  # O(lambda) = O(sigma^-1/2)


def test_exponentially_small_contact_radius():
    p = LinearProblem(1.0, 0.0, 3.0)
    sol = p.solutions_at_force(1e-6)[0]
    assert sol.success
    assert sol.log_c < -1e6  # c ~ exp(-4/f): not representable as a double
    assert sol.f / sol.h0 == pytest.approx(linear_spring_constant(1.0, 3.0), rel=1e-12)


def test_well_conditioned_at_large_pore_over_lambda():
    # R_pore / lambda = 1000
    p = LinearProblem(1e4 / 9 * 100, 0.0, 3.0)
    assert p.xp == pytest.approx(1000)
    sol = p.solutions_at_h0(0.5)[0]
    assert sol.success and sol.condition_number < 1e6
    # tension-only limit with the same f/sigma
    g = sol.f / p.sigma
    assert sol.h0 == pytest.approx(tension_only_indentation(g, 3.0), rel=0.02)


def test_empirical_spring_constant_law():
    """Paper: K ~ 1.76 + sigma^0.89 at R_pore = 3; measured worst deviation 3.4 % (sigma = 16)."""
    sig = np.array([1 / 16, 1 / 4, 1, 4, 16, 64])
    K = np.array([linear_spring_constant(s, 3.0) for s in sig])
    dev = np.abs(K / (1.76 + sig**0.89) - 1)
    assert dev.max() < 0.05
    assert np.all(np.diff(K) > 0)


@pytest.mark.parametrize("kwargs, name", [(dict(sigma=-1, w=0, pore=3), "sigma"), (dict(sigma=1, w=-1, pore=3), "w"),
                                          (dict(sigma=1, w=0, pore=1.0), "pore"),
                                          (dict(sigma=float("inf"), w=0, pore=3), "sigma")])
def test_bad_arguments(kwargs, name):
    with pytest.raises(InputError, match=name):
        LinearProblem(**kwargs)


@pytest.mark.parametrize("w", [0.0, 2.0])
@pytest.mark.parametrize("sigma, pore", [(0.0, 3.0), (0.05, 1.2), (1.0, 3.0), (30.0, 4.5), (1e3, 30.0)])
def test_stacked_h0_f_equals_the_one_by_one_solve(sigma, w, pore):
    """h0_f_of_logc solves all contact radii as one stack (both K-bases at x_c = 2 in one call): the same
    numbers as solve_contact per c, from ln c = -1e8 to just below ln R_pore."""
    from nanodrum.linear import LinearProblem
    prob = LinearProblem(sigma, w, pore)
    top = prob.log_pore - 1e-6
    L = np.unique(np.concatenate([-np.geomspace(1.0, 1e8, 12)[::-1], np.linspace(top - 12.0, top, 40)]))
    h, f = prob.h0_f_of_logc(L)
    for l, hi, fi in zip(L, h, f):
        s = prob.solve_contact(float(l))
        assert hi == pytest.approx(s.h0, rel=1e-12, abs=1e-300) and fi == pytest.approx(s.f, rel=1e-12, abs=1e-300)


def test_basis_refuses_contact_points_on_both_sides_of_the_k_switch():
    from nanodrum._bessel_basis import Basis
    with pytest.raises(ValueError, match="both sides"):
        Basis(10.0, np.log(np.array([0.05, 0.5])))  # x_c = 0.5 and 5
