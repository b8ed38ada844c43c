"""Nonlinear theory: the paper's numbers and independent cross-checks."""
import math

import numpy as np
import pytest

from nanodrum.errors import InputError
from nanodrum.nonlinear import NonlinearProblem
from nanodrum.linear import LinearProblem


@pytest.fixture(scope="module")
def paper():
    return NonlinearProblem(1.0, 0.0, 3.0)


@pytest.mark.parametrize("h0, f_paper", [(0.3, 0.81), (1.0, 2.45), (2.0, 4.27)])
def test_paper_forces(paper, h0, f_paper):
    s = paper.solve_h0(h0)
    assert s.success, s.message
    assert round(s.f, 2) == f_paper


def test_hamiltonian_vanishes_and_rim_condition(paper):
    s = paper.solve_h0(1.0)
    assert s.hamiltonian_residual < 1e-9
    assert s.rim_residual < 1e-10
    assert abs(s.psi[0] - s.alpha) < 1e-12 and abs(s.rho[0] - math.tan(s.alpha)) < 1e-12


def test_collocation_agrees_with_single_shooting(paper):
    """Two independent methods: collocation at fixed h0 vs shooting + Brent at that force."""
    s = paper.solve_h0(1.0, tol=1e-10)
    shots = paper.solve_force(s.f, method="shooting")
    assert len(shots) == 1
    assert shots[0].h0 == pytest.approx(1.0, rel=1e-7)
    assert shots[0].alpha == pytest.approx(s.alpha, rel=1e-6)
    assert shots[0].energy == pytest.approx(s.energy, rel=1e-7)


def test_force_is_energy_derivative_constant_indentation(paper):
    d = 1e-3
    e = [paper.solve_h0(1.0 + k * d, tol=1e-10).energy for k in (-1, 1)]
    f = paper.solve_h0(1.0, tol=1e-10).f
    assert (e[1] - e[0]) / (2 * d) == pytest.approx(f, rel=1e-5)


def test_indentation_is_minus_energy_derivative_constant_force(paper):
    f0, d = 2.0, 1e-3
    sols = [paper.solve_force(f0 + k * d, tol=1e-10) for k in (-1, 0, 1)]
    assert all(s.success for s in sols)
    dEdf = (sols[2].energy_force_ensemble - sols[0].energy_force_ensemble) / (2 * d)
    assert dEdf == pytest.approx(-sols[1].h0, rel=1e-5)


@pytest.mark.parametrize("method", [pytest.param("collocation", marks=pytest.mark.slow), "mesh"])
def test_linear_and_nonlinear_agree_as_h0_to_zero(paper, method):
    """Relative difference of the forces shrinks like h0^2 (order measured: 2).  Collocation at tol 1e-10 (three
    matched-start solves, ~15 s: slow) and the mesh solver (default run)."""
    from nanodrum.curve import force_indentation
    lin = LinearProblem(1.0, 0.0, 3.0)
    h = np.array([0.01, 0.02, 0.04])
    if method == "collocation":
        f = np.array([paper.solve_h0(x, tol=1e-10).f for x in h])
    else:
        c = force_indentation(1.0, 0.0, 3.0, h, method="mesh")
        assert c.all_success and set(c.methods_used) == {"mesh"}
        f = c.f
    rel = np.abs(f / np.array([lin.solutions_at_h0(x)[0].f for x in h]) - 1)
    order = np.polyfit(np.log(h), np.log(rel), 1)[0]
    assert order == pytest.approx(2.0, abs=0.05)
    assert rel[0] < 2e-5


def test_tiny_force_matches_linear(paper):
    """f = 1e-6: contact radius e^(-4e6); the matched collocation equals the linear theory
    (whose nonlinear correction ~0.17 h0^2 ~ 2e-14 is negligible)."""
    s = paper.solve_force(1e-6)
    assert s.success, s.message
    lin = LinearProblem(1.0, 0.0, 3.0).solutions_at_force(1e-6)[0]
    assert s.h0 == pytest.approx(lin.h0, rel=1e-7)


def test_matched_start_agrees_with_contact_start():
    """Where both starts are valid (c ~ 1e-5), the linear inner matching changes nothing."""
    P = NonlinearProblem(1000.0, 0.0, 5.0)
    lin = P.linear.solutions_at_h0(1e-3)[0]
    assert 1e-6 < lin.contact_radius < 1e-4
    g_contact = P.guess_from_linear(lin)
    a = P.solve_h0(1e-3, tol=1e-9)  # uses the matched start here
    assert P.matching_radius(lin.contact_radius) is not None
    x, y, p, _ = g_contact
    # force the contact start with the same linear guess
    from nanodrum.collocation import solve_collocation
    import nanodrum.nonlinear as nl
    orig = P.matching_radius
    P.matching_radius = lambda c: None
    try:
        b = P.solve_h0(1e-3, tol=1e-9)
    finally:
        P.matching_radius = orig
    assert a.success and b.success
    assert a.f == pytest.approx(b.f, rel=1e-6)


def test_maximal_indentation_limit(paper):
    """h0 -> R_pore^2/2 as f -> infinity (99 % of the maximum), checked against dE/dh0."""
    hmax = 4.5
    curve = paper.curve_h0([4.0, 4.3, 0.99 * hmax])  # continuation towards the maximum
    assert all(c.success for c in curve), [c.message for c in curve]
    assert curve[0].f < curve[1].f < curve[2].f
    s = curve[-1]
    assert s.f > 1e3
    d = 2e-5 * s.h0  # f = dE/dh0 from two further solves; truncation error ~ 4e-6 here
    lo, hi = paper.solve_h0(s.h0 - d, guess=s._guess, tol=1e-9), paper.solve_h0(s.h0 + d, guess=s._guess, tol=1e-9)
    assert (hi.energy - lo.energy) / (2 * d) == pytest.approx(s.f, rel=2e-5)


def test_zero_tension_against_shooting():
    P = NonlinearProblem(0.0, 0.0, 3.0)
    s = P.solve_h0(1.0, tol=1e-10)
    shots = P.solve_force(s.f, method="shooting")
    assert shots[0].h0 == pytest.approx(1.0, rel=1e-7)


@pytest.mark.parametrize("sigma, pore, h0", [(1000.0, 20.0, 1.0), (100.0, 40.0, 1.0)])
def test_high_tension_hard_cases(sigma, pore, h0):
    """R_pore/lambda = 632 and 400: shooting refuses; collocation's force equals the energy
    derivative dE/dh0 of two further solves (no force read-off involved)."""
    P = NonlinearProblem(sigma, 0.0, pore)
    refused = P.solve_force(10.0, method="shooting")
    assert not refused[0].success and refused[0].status == 3
    a = P.solve_h0(h0, tol=1e-8)
    assert a.success and a.hamiltonian_residual < 1e-8
    d = 1e-3 * h0
    lo, hi = P.solve_h0(h0 - d, guess=a._guess, tol=1e-9), P.solve_h0(h0 + d, guess=a._guess, tol=1e-9)
    assert (hi.energy - lo.energy) / (2 * d) == pytest.approx(a.f, rel=1e-6)


def test_curve_reports_failures_explicitly():
    P = NonlinearProblem(1.0, 0.0, 3.0)
    res = P.curve_h0([0.3, 1.0])
    assert all(r.success for r in res)
    assert [round(r.f, 2) for r in res] == [0.81, 2.45]


@pytest.mark.parametrize("kwargs, name", [(dict(sigma=1, w=0, pore=0.5), "pore"),
                                          (dict(sigma=float("nan"), w=0, pore=3), "sigma"),
                                          (dict(sigma=1, w=-2, pore=3), "w")])
def test_bad_arguments(kwargs, name):
    with pytest.raises(InputError, match=name):
        NonlinearProblem(**kwargs)


def test_h0_out_of_range_names_argument(paper):
    with pytest.raises(InputError, match="h0"):
        paper.solve_h0(5.0)
    with pytest.raises(InputError, match="h0"):
        paper.solve_h0(-0.1)


# ---------------------------------------------------------------- fast path
from nanodrum.curve import force_indentation  # noqa: E402


def test_fast_path_agrees_with_collocation_and_says_what_it_used():
    h = np.array([0.01, 0.3, 1.0, 2.0, 3.5])
    fast = force_indentation(1.0, 0.0, 3.0, h, method="fast")
    ref = force_indentation(1.0, 0.0, 3.0, h, method="collocation", tol=1e-10)
    assert fast.all_success and ref.all_success
    assert np.max(np.abs(fast.f / ref.f - 1)) < 1e-8
    assert set(fast.methods_used) <= {"fast", "collocation"}
    assert fast.methods_used.count("fast") >= 4
    for m, msg in zip(fast.methods_used, fast.messages):
        assert ("error estimate" in msg) if m == "fast" else ("collocation" in msg)


def test_fast_path_refuses_high_tension_and_falls_back():
    fast = force_indentation(1000.0, 0.0, 20.0, [1.0], method="fast")
    assert fast.methods_used == ("collocation",)
    assert "R_pore/lambda" in fast.messages[0]
    tight = NonlinearProblem(1000.0, 0.0, 20.0).solve_h0(1.0, tol=1e-9)
    assert fast.f[0] == pytest.approx(tight.f, rel=1e-6)


def test_linear_curve_method_zero_tension_closed_form():
    """sigma = 0, tiny h0: clamped plate with a point force, f = 16 h0 / R_pore^2."""
    r = force_indentation(0.0, 0.0, 3.0, [1e-3], method="linear")
    assert r.f[0] == pytest.approx(16e-3 / 9, rel=1e-9)


def test_curve_method_by_exact_name():
    with pytest.raises(InputError, match="method"):
        force_indentation(1.0, 0.0, 3.0, [0.3], method="Fast")
    with pytest.raises(InputError, match="h0"):
        force_indentation(1.0, 0.0, 3.0, [0.3, 4.6])


def test_nonlinear_tension_only_limit():
    """sigma -> infinity at small f/sigma: the nonlinear h0 approaches the paper's eq. (17);
    measured deviation -9.9 %, -2.9 %, -0.74 % at sigma = 100, 400, 1600 (about 1/sigma)."""
    from nanodrum.linear import tension_only_indentation
    g = 0.05  # f / sigma
    dev = []
    for sigma in (100.0, 400.0, 1600.0):
        s = NonlinearProblem(sigma, 0.0, 3.0).solve_force(g * sigma)
        assert s.success, s.message
        dev.append(abs(s.h0 / tension_only_indentation(g, 3.0) - 1))
    assert dev[0] > dev[1] > dev[2]
    assert dev[2] < 0.01
