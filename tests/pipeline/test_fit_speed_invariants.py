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


def _fit_data(seed=0, sigma=1.1e-3, kc=0.05):
    from pipeline.fitting.data import FitData

    rng = np.random.default_rng(seed)
    u = np.linspace(-20e-9, 40e-9, 240)
    F = models.force_theory_at_push_N(u, sigma, 1e-19, 20e-9, 90e-9, kc) + rng.normal(0.0, 5e-12, u.size)
    return FitData(curve_id=f"sim{seed}", indentation_m=u - F / kc, force_N=F, noise_N=5e-12,
                   spring_constant_N_per_m=kc, tip_radius_m=20e-9, pore_radius_m=90e-9,
                   contact_uncertainty_m=1e-9, push_m=u, baseline_covariance=(1e-24, 1e-18, 1e-10))


def test_model_is_additive_in_the_baseline_nuisances_and_follows_every_other_parameter():
    """model(boff, tilt) = model(0, 0) + boff − tilt·u exactly as computed by tilt_force (the theory force
    does not depend on them); a change of σ, of the contact offset or of the curve's data changes it,
    as a fresh context computes it."""
    from pipeline.fitting import strategies as S

    d = _fit_data()
    ctx = S._build([d], "linear", ("tension",), None, 1e-19, False, None, 12, None)
    v0 = ctx.params.valuesdict()
    base = ctx.model(0, v0)
    v1 = dict(v0, tilt_0=0.3, boff_0=-2.0)
    np.testing.assert_array_equal(ctx.model(0, v1), (base - ctx.tilt_force(0, v0)) + ctx.tilt_force(0, v1))
    np.testing.assert_allclose(ctx.model(0, v1) - base, -2.0e-12 - 0.3e-3 * d.push_m, rtol=1e-9, atol=1e-20)
    for change in ({"tension": v0["tension"] * 1.5}, {"offset_0": 0.8}):
        v2 = dict(v1, **change)
        fresh = S._build([d], "linear", ("tension",), None, 1e-19, False, None, 12, None)
        np.testing.assert_array_equal(ctx.model(0, v2), fresh.model(0, v2))
        assert not np.array_equal(ctx.model(0, v2), ctx.model(0, v1))
    other = _fit_data(seed=1, sigma=3e-3)
    ctx.datas[0] = other  # resampled data (as a Monte Carlo does)
    fresh = S._build([other], "linear", ("tension",), None, 1e-19, False, None, 12, None)
    np.testing.assert_array_equal(ctx.model(0, v1), fresh.model(0, v1))


def test_single_curve_fit_recovers_the_simulated_tension():
    """The σ fit (κ fixed) of a simulated curve lands within 3 standard errors of the truth and reports
    its status; the same data fitted twice give the same record (nothing carried over between fits)."""
    from pipeline.fitting.strategies import fit_tension

    d = _fit_data(seed=3, sigma=2e-3)
    r1 = fit_tension(d, 1e-19, "linear", profile="never")
    r2 = fit_tension(d, 1e-19, "linear", profile="never")
    assert r1.status == "ok", r1.message
    assert abs(r1.tension_N_per_m - 2e-3) <= 3 * r1.tension_N_per_m_stderr
    a, b = r1.to_dict(), r2.to_dict()
    a.pop("elapsed_s"), b.pop("elapsed_s")
    assert a == b


def test_branch_theory_is_the_collocation_theory():
    """The fitter's "branch" theory (origin branch, polished nodes) interpolates the same exact nodes as
    "collocation", to the branch method's stated bound (1e-6 relative per node), at R_pore/lambda ~ 9."""
    sigma, pore = 4.4, 4.5  # the paper's experiment: sigma 1.1 mN/m, kappa 1e-19 J, R_tip 20 nm, R_pore 90 nm
    h = np.geomspace(0.05, 0.5 * 0.5 * pore**2, 7)
    b = models.ScaledTheory(sigma, pore, "branch", h_max=h[-1])
    c = models.ScaledTheory(sigma, pore, "collocation", h_max=h[-1])
    assert b.n_failed == c.n_failed == 0
    np.testing.assert_allclose(b.force(h), c.force(h), rtol=1e-6)


@pytest.mark.parametrize("sigma,pore", [(0.0, 4.5), (0.05, 3.0), (4.4, 4.5), (100.0, 9.0), (1e5, 3.0)])
def test_linear_nodes_are_pointwise_and_the_spring_constant_is_the_single_solve(sigma, pore):
    """The stacked linear solve (rim values evaluated once where they do not depend on the contact point)
    gives every ln c node the numbers of its own one-point solve, on both sides of x_c = 2; the small-force
    spring constant is that of the one-contact solve of LinearProblem._solve_one, bitwise."""
    from nanodrum.linear import LinearProblem

    prob = LinearProblem(sigma, 0.0, pore)
    nodes = models._logc_nodes(prob.log_pore)
    h0, f = prob.h0_f_of_logc(nodes)
    single = np.array([np.concatenate(prob.h0_f_of_logc(np.array([x]))) for x in nodes])
    np.testing.assert_array_equal(h0, single[:, 0])
    np.testing.assert_array_equal(f, single[:, 1])
    h_ref, f_ref = prob._solve_one(-1e4)[:2]
    assert linear_spring_constant(sigma, pore) == f_ref / h_ref


@pytest.mark.parametrize("kc", [0.01, 1.0])
def test_force_at_push_is_the_root_of_the_force_balance(kc):
    """The push solve (four Newton steps on the interpolated theory from the tabulated start) agrees with an
    independent bracketing root search of h0 + f(h0)/k_c = U on the same theory."""
    from scipy.optimize import brentq

    t = models.ScaledTheory(4.4, 4.5, "linear")
    top = min(t.h_hi, 0.5 * 4.5**2) * (1.0 - 1e-12)
    U = np.linspace(1e-3, 0.9 * (top + t.force(np.array([top]))[0] / kc), 40)
    h = models._solve_push(t, U, kc, top)
    ref = np.array([brentq(lambda x: x + t.force(np.array([x]))[0] / kc - Ui, 0.0, top, xtol=1e-15, rtol=1e-15)
                    for Ui in U])
    np.testing.assert_allclose(h, ref, rtol=1e-12, atol=0)
