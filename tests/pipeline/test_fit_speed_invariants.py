"""Invariants of the fast paths of the per-curve fit (pipeline.fitting.models): the interpolated theory is
evaluated pointwise, the fused force/stiffness evaluation is the separate one, the stiffness is the
derivative of the force and tends to the linear spring constant, and the force at a piezo push solves the
cantilever-membrane force balance."""

import numpy as np
import pytest

from nanodrum.linear import linear_spring_constant
from pipeline.fitting import models


@pytest.fixture(params=[(0.0, 4.5), (30.0, 4.5), (400.0, 9.0)], ids=["tensionless", "sigma30", "sigma400"])
def theory(request):
    sigma, pore = request.param
    return models.ScaledTheory(sigma, pore, "linear")


def _points(t, n=200, seed=0):
    rng = np.random.default_rng(seed)
    inside = np.exp(rng.uniform(np.log(t.h_lo), np.log(t.h_hi), n))
    edges = np.array([-1.0, 0.0, 0.5 * t.h_lo, t.h_lo, t.h_hi, 1.5 * t.h_hi, np.nan])
    return inside, np.concatenate([inside, edges])


def test_force_is_pointwise(theory):
    """The force of an array is the force of each point alone (inside the interpolated range, at its
    edges, before contact, beyond the grid and nan)."""
    inside, mixed = _points(theory)
    for h in (inside, mixed):
        whole = theory.force(h)
        single = np.array([theory.force(np.array([x]))[0] for x in h])
        np.testing.assert_array_equal(whole, single)
    assert theory.force(np.array([0.0, -1.0]))[0] == 0.0 and np.isnan(theory.force(np.array([1.5 * theory.h_hi])))[0]


def test_fused_force_and_stiffness_are_the_separate_ones(theory):
    _, mixed = _points(theory, seed=1)
    h = mixed[np.isfinite(mixed)]
    f, k = theory.force_stiffness(h)
    np.testing.assert_array_equal(f, theory.force(h))
    np.testing.assert_array_equal(k, theory.stiffness(h))


def test_stiffness_is_the_derivative_and_tends_to_the_linear_spring_constant(theory):
    h = np.geomspace(10 * theory.h_lo, 0.5 * theory.h_hi, 25)
    eps = 1e-5 * h
    fine = (theory.force(h + eps) - theory.force(h - eps)) / (2 * eps)
    np.testing.assert_allclose(theory.stiffness(h), fine, rtol=2e-4)
    K0 = linear_spring_constant(theory.sigma, theory.pore)
    assert theory.stiffness(np.array([0.0]))[0] == K0 == theory.K0
    assert abs(theory.stiffness(np.array([theory.h_lo]))[0] / K0 - 1.0) < 1e-3


@pytest.mark.parametrize("kc", [0.01, 0.05, 1.0])
def test_force_at_push_solves_the_force_balance(kc):
    """h0 + F(h0)/k_c = u + δ − F0/k_c at every push (and F = F0 before contact), from a cold and a warm
    theory cache alike."""
    R_tip, R_pore, kappa, sigma = 20e-9, 90e-9, 1e-19, 1.1e-3
    u = np.concatenate([np.linspace(-5e-9, 0.0, 5), np.linspace(1e-10, 20e-9, 60)])
    delta, F0 = 0.7e-9, 3e-12
    models._CACHE.clear()
    F, h0 = models.force_theory_at_push_N(u, sigma, kappa, R_tip, R_pore, kc, delta, F0, return_h0=True)
    F2, h02 = models.force_theory_at_push_N(u, sigma, kappa, R_tip, R_pore, kc, delta, F0, return_h0=True)
    np.testing.assert_array_equal(F, F2)
    np.testing.assert_array_equal(h0, h02)
    U = u + delta - F0 / kc
    contact = h0 > 0
    assert np.all(contact == (U > 0))
    np.testing.assert_allclose(h0[contact] + (F[contact] - F0) / kc, U[contact], rtol=1e-9, atol=0)
    np.testing.assert_array_equal(F[~contact], np.full(np.count_nonzero(~contact), F0))
    assert np.all(np.diff(F[contact]) > 0)


def test_pchip_is_scipys():
    """The interpolant a theory is built with is scipy's PCHIP: the same coefficients and values, on the
    theory's own nodes and on data with flat parts, sign changes and steep ends (the shape-preserving
    branches of the derivative estimate)."""
    from scipy.interpolate import PchipInterpolator

    t = models.ScaledTheory(30.0, 4.5, "linear")
    rng = np.random.default_rng(6)
    cases = [(t._interp.x, t._interp(t._interp.x))]
    for n in (3, 4, 10, 120):
        x = np.cumsum(rng.uniform(0.01, 1.0, n))
        cases += [(x, rng.normal(size=n)), (x, np.cumsum(rng.uniform(0, 1, n))),
                  (x, np.where(rng.uniform(size=n) < 0.3, 0.0, rng.normal(size=n))), (x, x ** 3)]
    x = np.array([0.0, 1.0, 1.1, 5.0])
    cases += [(x, np.array([0.0, 1.0, 0.0, 5.0])), (x, np.array([0.0, 10.0, 10.5, 10.6]))]
    for x, y in cases:
        ref = PchipInterpolator(x, y, extrapolate=False)
        fast = models._pchip(x, y)
        np.testing.assert_array_equal(fast.c, ref.c)
        np.testing.assert_array_equal(fast.x, ref.x)
        xi = np.concatenate([np.linspace(x[0] - 0.1, x[-1] + 0.1, 97), x])
        np.testing.assert_array_equal(fast(xi), ref(xi))
    with pytest.raises(ValueError):
        models._pchip(np.array([0.0, 1.0, 1.0]), np.array([0.0, 1.0, 2.0]))
