"""Curve method "mesh" (nanodrum.meshcurve): fixed graded mesh, own Newton with a banded solve.

Checked against an independent method (scipy solve_bvp collocation at tol 1e-11, its own adaptive
mesh), against invariants (H = 0 along the profile, f = dE/dh0 along the curve), and that the
per-point error estimate bounds the true error; the fallback path is reported, bad input raises.
"""

import math

import numpy as np
import pytest

from nanodrum.curve import force_indentation
from nanodrum.errors import InputError
from nanodrum.meshcurve import KL, KU, MeshSolver, mesh_curve, mesh_nodes, shape_5, U_MAX
from nanodrum.nonlinear import NonlinearProblem
from nanodrum.shape import jac, rhs

RTOL = 1e-6


def _check_against_collocation(sigma, pore, u_all, u_ref, w=0.0, ref_tol=1e-11):
    """The curve through u_all (h0 = u h0max), reference (collocation at ref_tol) at the u_ref subset;
    returns the result."""
    hmax = 0.5 * pore * pore
    h = np.asarray(u_all) * hmax
    res = force_indentation(sigma, w, pore, h, method="mesh")
    assert res.method == "mesh"
    assert res.all_success, res.messages
    idx = [int(np.argmin(np.abs(np.asarray(u_all) - u))) for u in u_ref]
    ref = force_indentation(sigma, w, pore, h[idx], method="collocation", tol=ref_tol)
    assert ref.all_success
    for k, i in enumerate(idx):
        err = abs(res.f[i] / ref.f[k] - 1.0)
        if res.methods_used[i] == "mesh":
            est = res.error_estimate[i]
            assert est <= RTOL
            # the estimate (of the un-extrapolated fine force) bounds the error of the returned force;
            # 0.1 ref_tol: the reference's own error (measured ~1e-12 at tol 1e-11)
            assert err <= est + 0.1 * ref_tol, (sigma, pore, u_all[i], err, est)
        else:
            assert err <= 1e-7, (sigma, pore, u_all[i], err, res.messages[i])
    return res


def test_paper_case_curve_agrees_with_collocation():
    # σ̃ = 1, R̃ = 3 (the benchmark curve, 25 points over h̃0 in [0.1, 4]); paper numbers at its precision
    h = np.linspace(0.1, 4.0, 25)
    res = _check_against_collocation(1.0, 3.0, h / 4.5, [4.0 / 4.5])  # both ends: the slow test below
    assert all(m == "mesh" for m in res.methods_used), res.methods_used
    prob = force_indentation(1.0, 0.0, 3.0, [0.3, 1.0, 2.0], method="mesh")
    assert np.round(prob.f, 2).tolist() == [0.81, 2.45, 4.27]


def test_zero_tension_agrees_with_collocation():
    u = np.geomspace(0.03, 0.5, 8)
    res = _check_against_collocation(0.0, 3.0, u, [0.1])
    assert res.methods_used.count("mesh") >= 6


def test_energy_derivative_is_force_and_hamiltonian_vanishes():
    # f = dẼ/dh̃0 (5-point stencil, step 0.02: truncation ~1e-8) along the curve, and H ≈ 0 on every
    # profile (H = 0 is imposed at the contact point only; elsewhere it is the scheme's accuracy)
    prob = NonlinearProblem(1.0, 0.0, 3.0)
    d = 0.02
    for x in (0.5, 1.5, 3.0):
        h = x + d * np.array([-2.0, -1.0, 0.0, 1.0, 2.0])
        r = mesh_curve(prob, h, energy=True)
        assert r.all_success and all(m == "mesh" for m in r.methods_used)
        E = np.array(r.info["energy"])
        dE = (E[0] - 8 * E[1] + 8 * E[3] - E[4]) / (12 * d)
        assert abs(dE / r.f[2] - 1.0) < 1e-5, (x, dE, r.f[2])
        assert max(r.info["hamiltonian_residual"]) < 1e-5 * max(1.0, r.f[2])


def test_jacobian_of_the_five_state_system():
    # the shape equations without the energy row and their analytic Jacobian: against nanodrum.shape and
    # against central differences of the right-hand side
    rng = np.random.default_rng(3)
    m = 7
    Y = np.vstack([rng.uniform(-1.2, 1.2, m), rng.uniform(0.2, 3.0, m), rng.normal(size=m), rng.normal(size=m) * 3,
                   rng.normal(size=m) * 2])
    F, sigma = 1.7, 4.0
    g, J, dF = shape_5(Y, F, sigma)
    y6 = np.vstack([Y, np.zeros(m)])
    assert np.allclose(g, rhs(y6, F, sigma)[:5], rtol=1e-14, atol=1e-14)
    J6, dF6 = jac(y6, F, sigma)
    assert np.allclose(J, np.moveaxis(J6[:5, :5], 2, 0), rtol=1e-13, atol=1e-13)
    eps = 1e-6
    for k in range(5):
        e = np.zeros((5, 1))
        e[k] = eps
        fd = (shape_5(Y + e, F, sigma)[0] - shape_5(Y - e, F, sigma)[0]) / (2 * eps)
        assert np.allclose(J[:, :, k], fd.T, rtol=1e-6, atol=1e-7)
    fdF = (shape_5(Y, F + eps, sigma)[0] - shape_5(Y, F - eps, sigma)[0]) / (2 * eps)
    assert np.allclose(dF, fdF.T, atol=1e-8)


def _dense(ab, dim):
    """The dense matrix of LAPACK band storage ``ab`` (bandwidths KL/KU, with the KL extra rows of dgbtrf)."""
    A = np.zeros((dim, dim))
    for j in range(dim):
        for i in range(max(0, j - KU), min(dim, j + KL + 1)):
            A[i, j] = ab[KL + KU + i - j, j]
    return A


def test_newton_matrix_is_the_jacobian_of_the_discrete_residual():
    # the banded Newton matrix (analytic, only the non-zero pattern stored with bandwidths KL/KU) against
    # central differences of the Hermite–Simpson residual in all 8n unknowns, at a smooth non-solution
    n, c, S, pore, sigma, h0 = 21, 0.3, 3.5, 3.0, 2.0, 1.2
    t = mesh_nodes(n, c, S, 1.0 / math.sqrt(sigma), pore)
    sol = MeshSolver(sigma, 0.0, pore, t)
    Y = np.vstack([0.4 * (1 - t) ** 2, c + (pore - c) * t + 0.1 * np.sin(3 * t), -h0 * (1 - t) ** 2,
                   1.5 - t + 0.2 * np.cos(5 * t), 0.7 * t - 0.3])
    p = np.array([math.log(c), S, 1.3])
    res, ab, _ = sol.residual(Y, p, h0)
    dim = sol.dim
    A = _dense(ab, dim)
    eps = 1e-6
    fd = np.zeros((dim, dim))
    for j in range(dim):
        if j % 8 >= 5:
            continue
        Ye, Yf = Y.copy(), Y.copy()
        Ye[j % 8, j // 8] += eps
        Yf[j % 8, j // 8] -= eps
        fd[:, j] = (sol.residual(Ye, p, h0, matrix=False)[0] - sol.residual(Yf, p, h0, matrix=False)[0]) / (2 * eps)
    # the parameters are one copy per node (continuity rows); the residual sees them as one vector p:
    # the sum over the copies of each parameter column is its derivative
    for q in range(3):
        cols = 5 + q + 8 * np.arange(n)
        pe, pf = p.copy(), p.copy()
        pe[q] += eps
        pf[q] -= eps
        d = (sol.residual(Y, pe, h0, matrix=False)[0] - sol.residual(Y, pf, h0, matrix=False)[0]) / (2 * eps)
        assert np.max(np.abs(A[:, cols].sum(axis=1) - d)) < 1e-6 * max(1.0, np.max(np.abs(d)))
        fd[:, cols] = A[:, cols]  # (compared as a sum above)
        # continuity rows: p_{k+1} - p_k
        for k in range(n - 1):
            assert A[5 + 8 * k + 5 + q, cols[k]] == -1.0 and A[5 + 8 * k + 5 + q, cols[k + 1]] == 1.0
    scale = np.maximum(np.abs(A), 1.0)
    assert np.max(np.abs(A - fd) / scale) < 1e-6
    assert np.count_nonzero(np.abs(fd) > 1e-3) > 5 * dim  # not a comparison of (near-)empty matrices


def test_fallback_is_reported_with_its_reason():
    pore = 3.0
    hmax = 0.5 * pore * pore
    # f ~ 1e-6 at σ̃ = 0.1 (contact radius ~ e^-4e6, below the matched start's reach), u beyond U_MAX,
    # and ordinary points in between
    h = np.array([1e-7 * hmax, 0.2 * hmax, 0.4 * hmax, 0.985 * hmax])
    r = force_indentation(0.1, 0.0, pore, h, method="mesh")
    assert r.all_success
    assert r.methods_used[1] == r.methods_used[2] == "mesh"
    assert "fallback" in r.methods_used[0] and "contact radius" in r.messages[0]
    assert "fallback" in r.methods_used[3] and f"> {U_MAX:g}" in r.messages[3]
    assert np.isnan(r.error_estimate[0]) and np.isnan(r.error_estimate[3])
    assert r.info["fallback_points"] == 2 and r.info["mesh_points"] == 2
    ref = force_indentation(0.1, 0.0, pore, h[[0, 3]], method="collocation")
    assert np.allclose(r.f[[0, 3]], ref.f, rtol=1e-12)


def _tiny(sigma, us, k):
    h = np.asarray(us) * 4.5
    r = force_indentation(sigma, 0.0, 3.0, h, method="mesh")
    assert all(m == "mesh" for m in r.methods_used), r.messages
    assert all("matched start" in m for m in r.messages[:2])
    ref = force_indentation(sigma, 0.0, 3.0, h[k], method="collocation", tol=1e-10)
    err = np.abs(r.f[k] / ref.f - 1.0)
    assert np.all(err <= r.error_estimate[k] + 1e-11), (sigma, err, r.error_estimate)


def test_tiny_contact_radii_by_the_matched_start_zero_tension():
    # σ̃ = 0, u = 1e-3 (checked), 1e-2: ln c below -50 at u = 1e-3, where the exact per-point solver is
    # the point-force closed form (nanodrum.pointforce, an independent method); the mesh starts at ρm, matched to the
    # linear inner solution
    _tiny(0.0, [1e-3, 1e-2], [0])


@pytest.mark.slow
def test_tiny_contact_radii_by_the_matched_start_small_tension():
    # σ̃ = 0.1: ln c ~ -473 (u = 1e-3) … -47; reference collocation's matched start (~30 s)
    _tiny(0.1, [1e-3, 3e-3, 1e-2], [0, 1])


def test_adhesion_is_refused_by_the_mesh_method_and_solved_by_the_fallback():
    r = force_indentation(1.0, 0.5, 3.0, [1.0], method="mesh")
    assert "w = 0.5 > 0" in r.messages[0] and "fallback" in r.methods_used[0]
    ref = force_indentation(1.0, 0.5, 3.0, [1.0], method="collocation")
    assert r.success[0] == ref.success[0]
    if ref.success[0]:
        assert r.f[0] == pytest.approx(ref.f[0], rel=1e-12)


def test_bad_input_names_the_argument():
    prob = NonlinearProblem(1.0, 0.0, 3.0)
    with pytest.raises(InputError, match="n_nodes"):
        mesh_curve(prob, [1.0], n_nodes=80)
    with pytest.raises(InputError, match="rtol"):
        mesh_curve(prob, [1.0], rtol=-1.0)
    with pytest.raises(InputError, match="h0"):
        force_indentation(1.0, 0.0, 3.0, [1.0, 4.6], method="mesh")
    with pytest.raises(InputError, match="h0"):
        force_indentation(1.0, 0.0, 3.0, [math.nan], method="mesh")


def test_refinement_meets_a_tight_rtol():
    # rtol 1e-9 forces the doubled meshes (81 nodes give estimates ~1e-9 here): every point still meets it
    prob = NonlinearProblem(1.0, 0.0, 3.0)
    r = mesh_curve(prob, np.linspace(0.5, 3.5, 6), rtol=1e-9)
    assert r.all_success
    mesh = [i for i, m in enumerate(r.methods_used) if m == "mesh"]
    assert mesh and all(r.error_estimate[i] <= 1e-9 for i in mesh)
    assert max(r.info["nodes"]) > 81


@pytest.mark.slow
@pytest.mark.parametrize("sigma,pore", [(1000.0, 20.0), (100.0, 40.0)])
def test_high_tension_large_pores_agree_with_collocation(sigma, pore):
    # R_pore/λ = 632 and 400; reference collocation at tol 1e-11 (~30-40 s per case)
    u = np.array([0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9])
    res = _check_against_collocation(sigma, pore, u, [0.05, 0.3, 0.9])
    assert all(m == "mesh" for m in res.methods_used)


@pytest.mark.slow
def test_curve_ends_agree_with_collocation():
    _check_against_collocation(1.0, 3.0, np.linspace(0.1, 4.0, 25) / 4.5, [0.1 / 4.5, 4.0 / 4.5])
    _check_against_collocation(0.0, 3.0, np.geomspace(0.03, 0.5, 8), [0.03, 0.5])


def test_u_max_itself_is_solved_by_the_mesh():
    """h0 = U_MAX·h0max is inside the mesh's range (u / h0max rounds to 0.9700000000000001 at R̃_pore 1.5 and 3:
    it used to fall back); the point agrees with collocation within its estimate."""
    for pore in (1.5, 3.0):
        assert (U_MAX * 0.5 * pore * pore) / (0.5 * pore * pore) > U_MAX   # the rounding this test is about
        res = _check_against_collocation(1.0, pore, np.linspace(0.5, 1.0, 8) * U_MAX, [U_MAX])
        assert res.methods_used[-1] == "mesh", res.messages[-1]


@pytest.mark.slow
def test_near_maximal_indentation_agrees_with_collocation():
    u = np.linspace(0.5, 0.95, 10)
    res = _check_against_collocation(1.0, 3.0, u, [0.95])
    assert res.methods_used[-1] == "mesh"


@pytest.mark.slow
@pytest.mark.parametrize("ratio,ref_tol", [(1.0, 1e-11), (10.0, 1e-11), (100.0, 1e-11), (1000.0, 1e-10)])
def test_cost_vs_pore_over_lambda_points_agree_with_collocation(ratio, ref_tol):
    # the benchmark's cost-vs-R_pore/λ curves (R̃ = 3, u geometric in [0.01, 0.5]); at R_pore/λ = 1000 the
    # per-point collocation fails at tol 1e-11 (measured), so the reference there is tol 1e-10 as in the benchmark
    sigma = (ratio / 3.0) ** 2
    _check_against_collocation(sigma, 3.0, np.geomspace(0.01, 0.5, 10), [0.01, 0.0879, 0.5], ref_tol=ref_tol)


@pytest.mark.parametrize("sigma", [0.0, 1.0 / 9.0, 1.0, 1e4])
def test_inner_match_is_the_linear_inner_state(sigma):
    # nanodrum.linear.InnerMatch (the matched start's inner solution: basis at rho_m once, outputs affine in f)
    # against LinearProblem.inner_state, for the power-series basis (R_pore/λ ≤ 2), the log-regular K-basis
    # (x_c ≤ 2) and, at ln c = -1 with σ̃ = 1e4 (x_c = 37), the scaled K-basis that depends on c
    from nanodrum.linear import LinearProblem

    lin = LinearProblem(sigma, 0.0, 3.0)
    rho_m = 1e-3 * min(1.0, 1.0 / math.sqrt(sigma)) if sigma > 0 else 1e-3
    im = lin.inner_match(rho_m)
    for lc in (-25.0, -47.5, -480.0, -4.7e4) + ((-1.0,) if sigma == 1e4 else ()):
        for f in (0.01, 0.3, 2.0):
            a, b = np.array(lin.inner_state(lc, f, rho_m)), np.array(im(lc, f))
            # h', h'' to rounding; h(ρm) − h(c) is a difference of two ~1e7 times larger values, and E_inner
            # contains it: both codes round there at ~1e-9 relative (measured up to 1.1e-9 and 3e-11)
            assert np.allclose(b[:2], a[:2], rtol=1e-12, atol=0.0), (lc, f, a, b)
            assert np.all(np.abs(b[2:] - a[2:]) <= 1e-8 * np.abs(a[2:])), (lc, f, a, b)


def test_inner_match_cache_keeps_what_a_call_asks_for():
    # InnerMatch.affine keeps its last results in a small FIFO cache; a call that asks for the oldest cached
    # ln c together with a new one (ln c and ln c + δ of a Newton matrix) must get both, equal to fresh values
    # (the eviction once dropped the oldest, asked-for entry and raised KeyError)
    from nanodrum.linear import LinearProblem

    lin = LinearProblem(1.0 / 9.0, 0.0, 3.0)
    im = lin.inner_match(1e-3)
    lcs = [-30.0 - k for k in range(im._CACHE)]
    for lc in lcs:
        im.affine(lc)
    got = im.affine(lcs[0], (lcs[0] - 0.5,))
    fresh = lin.inner_match(1e-3)
    for lc, v in zip((lcs[0], lcs[0] - 0.5), got):
        assert np.array_equal(v, fresh.affine(lc)[0])
    assert len(im._cache) <= im._CACHE


def test_matched_start_newton_matrix_is_the_jacobian_of_the_discrete_residual():
    # the matched start's Newton matrix (its start rows carry the inner solution's derivatives: ∂/∂f̃
    # analytic, ∂/∂ln c by a forward difference) against central differences of the residual
    n, S, pore, sigma, h0, lc = 21, 3.0, 3.0, 1.0 / 9.0, 0.05, -40.0
    prob = NonlinearProblem(sigma, 0.0, pore)
    rho_m = 1e-3
    t = mesh_nodes(n, rho_m, S, 3.0, pore)
    sol = MeshSolver(sigma, 0.0, pore, t, prob.linear.inner_match(rho_m), rho_m)
    Y = np.vstack([0.02 * (1 - t) ** 2 + 1e-3, rho_m + (pore - rho_m) * t, -h0 * (1 - t) ** 2,
                   0.1 - 0.05 * t, 0.03 * t - 0.01])
    p = np.array([lc, S, 0.09])
    res, ab, _ = sol.residual(Y, p, h0)
    dim = sol.dim
    A = _dense(ab, dim)
    for q, eps, tol in ((0, 1e-4, 1e-5), (1, 1e-6, 1e-6), (2, 1e-7, 1e-7)):
        cols = 5 + q + 8 * np.arange(n)
        pe, pf = p.copy(), p.copy()
        pe[q] += eps
        pf[q] -= eps
        d = (sol.residual(Y, pe, h0, matrix=False)[0] - sol.residual(Y, pf, h0, matrix=False)[0]) / (2 * eps)
        assert np.max(np.abs(d[:5])) > 0 or q == 1  # the start rows do depend on ln c and f̃
        assert np.max(np.abs(A[:, cols].sum(axis=1) - d)) <= tol * max(1.0, np.max(np.abs(d))), q
    eps = 1e-7
    for j in range(5):  # node 0's states (the start rows)
        Ye, Yf = Y.copy(), Y.copy()
        Ye[j, 0] += eps
        Yf[j, 0] -= eps
        d = (sol.residual(Ye, p, h0, matrix=False)[0] - sol.residual(Yf, p, h0, matrix=False)[0]) / (2 * eps)
        assert np.max(np.abs(A[:, j] - d)) <= 1e-6 * max(1.0, np.max(np.abs(d))), j


def test_the_two_formulations_agree_at_the_switch(monkeypatch):
    # σ̃ = 1/9, R̃ = 3 (the benchmark's R_pore/λ = 1 curve) around its switch from the matched start to the
    # contact start (predicted c crossing C_SWITCH_FACTOR min(1, λ) = 1e-7, between u = 0.026 and 0.03; c from
    # ~1e-10 to ~1e-6 on these points): the same points solved all by the matched start (switch at 1e-5) and all
    # from the contact point (switch and floor at 1e-11) agree within the sum of their estimates, and the
    # default run, which switches between them, agrees with both: no jump at the switch
    import nanodrum.meshcurve as mc

    h = np.array([0.022, 0.026, 0.03, 0.034]) * 4.5
    runs = {}
    for name, switch, floor in (("matched", 1e-5, mc.C_MIN_FACTOR), ("contact", 1e-11, 1e-11),
                                ("default", mc.C_SWITCH_FACTOR, mc.C_MIN_FACTOR)):
        monkeypatch.setattr(mc, "C_SWITCH_FACTOR", switch)
        monkeypatch.setattr(mc, "C_MIN_FACTOR", floor)
        r = force_indentation(1.0 / 9.0, 0.0, 3.0, h, method="mesh")
        assert all(m == "mesh" for m in r.methods_used), r.messages
        runs[name] = r
    monkeypatch.undo()
    assert all("matched start" in m for m in runs["matched"].messages)
    assert not any("matched start" in m for m in runs["contact"].messages)
    matched = ["matched start" in m for m in runs["default"].messages]
    assert matched[0] and not matched[-1]  # the default run switches inside these points
    for a, b in (("matched", "contact"), ("default", "matched"), ("default", "contact")):
        ra, rb = runs[a], runs[b]
        assert np.all(np.abs(ra.f / rb.f - 1.0) <= ra.error_estimate + rb.error_estimate), (a, b, ra.f / rb.f - 1.0)


@pytest.mark.parametrize("sigma", [1.0 / 9.0, 1.0])
def test_inner_match_profile_is_the_matched_linear_solution(sigma):
    # InnerMatch.profile (the inner solution on c ≤ ρ ≤ ρm, used where matched-start points become
    # contact-start points): the contact conditions h'(c) = c, h''(c) = 1, h(c) − h(c) = 0, its values at ρm
    # equal to inner_state's, and the equation itself, (ρ h')' /ρ = h'' + h'/ρ = ∇²h, with the flux
    # ρ[(∇²h)' − σ̃ h'] = −f̃/2 constant across the inner region (5-point differences of its own ∇²h)
    from nanodrum.linear import LinearProblem

    lin = LinearProblem(sigma, 0.0, 3.0)
    rho_m, lc, f = 1e-3, -20.0, 0.2
    im = lin.inner_match(rho_m)
    c = math.exp(lc)
    d1, d2, dz = im.profile(lc, f, np.array([c, rho_m]))
    assert d1[0] == pytest.approx(c, rel=1e-12) and d2[0] == pytest.approx(1.0, rel=1e-12) and abs(dz[0]) < 1e-15
    a = lin.inner_state(lc, f, rho_m)
    assert d1[1] == pytest.approx(a[0], rel=1e-12) and d2[1] == pytest.approx(a[1], rel=1e-12)
    assert dz[1] == pytest.approx(a[2], rel=1e-8)
    for r0 in (1e-6, 1e-4, 5e-4):
        dr = 1e-3 * r0
        rho = r0 + dr * np.arange(-2.0, 3.0)
        g1, g2, _ = im.profile(lc, f, rho)
        lap = g2 + g1 / rho
        dlap = (lap[0] - 8 * lap[1] + 8 * lap[3] - lap[4]) / (12 * dr)
        flux = r0 * (dlap - sigma * g1[2])
        assert flux == pytest.approx(-0.5 * f, rel=1e-6), (r0, flux)


# ---- the error estimate bounds the true error on hard cases (issue 7). The two-level Richardson estimate
# |f_fine - f_coarse|/15 is accidentally small where the leading error coefficient changes sign against the
# next one along a curve; the estimate from three nested meshes, max(|D1|/15, |D2|/240), is not.

def _bench_curve_h(n=10):
    # the bench's cost curve (pipeline/fitting/bench.py::cost_vs_pore_over_lambda): R̃ = 3, u geometric in [0.01, 0.5]
    return np.geomspace(0.01, 0.5, n) * 4.5


def test_estimate_bounds_the_error_where_the_richardson_difference_changes_sign():
    # R_pore/λ = 30 (σ̃ = 100): f_fine − f_coarse changes sign between u = 0.136 and 0.32; at u = 0.21 the two-level
    # estimate was 2.1e-11 against a true error of 7.0e-11 (collocation at tol 1e-11).  Reference: collocation at
    # tol 1e-10 at that point (its own error: 0.1 tol allowed), and the same scheme on 8x finer cells (641 nodes,
    # its own estimate added) at every point of the curve
    h = _bench_curve_h()
    prob = NonlinearProblem(100.0, 0.0, 3.0)
    r = mesh_curve(prob, h)
    assert all(m == "mesh" for m in r.methods_used), r.messages
    fine = mesh_curve(NonlinearProblem(100.0, 0.0, 3.0), h, n_nodes=641)
    assert all(m == "mesh" for m in fine.methods_used), fine.messages
    err = np.abs(r.f / fine.f - 1.0)
    assert np.all(err <= r.error_estimate + fine.error_estimate), (err, r.error_estimate)
    assert np.all(fine.error_estimate <= 0.1 * r.error_estimate)  # the reference is the much finer one
    k = 7
    ref = force_indentation(100.0, 0.0, 3.0, h[k:k + 1], method="collocation", tol=1e-10)
    assert ref.all_success
    e = abs(r.f[k] / ref.f[0] - 1.0)
    assert e <= r.error_estimate[k] + 1e-11, (e, r.error_estimate[k])


def _estimate_bounds_the_error(sigma, pore, u_curve, u_check, ref_tol=1e-11, min_mesh=0.7):
    """The mesh curve through u_curve (h̃0 = u h̃0max): at every point its force against the same scheme on 8x
    finer cells (641 nodes, its own estimate added), and at the points nearest u_check against collocation at
    ref_tol, whose own error is taken as its difference from collocation at 10 ref_tol (at least 0.1 ref_tol)."""
    hmax = 0.5 * pore * pore
    h = np.asarray(u_curve, float) * hmax
    r = mesh_curve(NonlinearProblem(sigma, 0.0, pore), h)
    fine = mesh_curve(NonlinearProblem(sigma, 0.0, pore), h, n_nodes=641)
    both = np.array([a == "mesh" and b == "mesh" for a, b in zip(r.methods_used, fine.methods_used)])
    assert both.sum() >= min_mesh * h.size, r.messages
    err = np.abs(r.f / fine.f - 1.0)
    bad = both & ~(err <= r.error_estimate + fine.error_estimate)
    assert not bad.any(), [(u_curve[i], err[i], r.error_estimate[i]) for i in np.flatnonzero(bad)]
    idx = sorted({int(np.argmin(np.abs(np.log(np.asarray(u_curve) / u)))) for u in u_check})
    assert all(r.methods_used[i] == "mesh" for i in idx), [r.messages[i] for i in idx]
    ref = force_indentation(sigma, 0.0, pore, h[idx], method="collocation", tol=ref_tol)
    ref2 = force_indentation(sigma, 0.0, pore, h[idx], method="collocation", tol=10 * ref_tol)
    assert ref.all_success and ref2.all_success
    own = np.maximum(np.abs(ref.f / ref2.f - 1.0), 0.1 * ref_tol)
    e = np.abs(r.f[idx] / ref.f - 1.0)
    assert np.all(e <= r.error_estimate[idx] + own), (sigma, pore, np.asarray(u_curve)[idx], e, r.error_estimate[idx], own)
    return r


_U40 = np.geomspace(1e-3, U_MAX * (1 - 1e-9), 40)  # the sweep's grid (up to the largest u the mesh solves)


@pytest.mark.slow
@pytest.mark.parametrize("ratio,pore,u_check,ref_tol", [
    (30.0, 3.0, [0.237, 0.282], 1e-11),  # the two-level estimate 1.3x under the error at u = 0.282 (sign change)
    (30.0, 10.0, [0.139], 1e-11),  # 1.2x under at u = 0.139
    (100.0, 3.0, [1e-3, 0.97], 1e-11),  # R_pore/λ = 100: the ends of the curve
    (1000.0, 10.0, [1e-3, 0.166, 0.97], 1e-10),  # R_pore/λ = 1000 (collocation fails at tol 1e-11 here)
    (300.0, 40.0, [0.0484], 1e-10),  # R_pore/λ = 300, R̃ = 40: 2.4x under (collocation there: ~1 min per point)
])
def test_estimate_bounds_the_error_on_hard_cases_high_tension(ratio, pore, u_check, ref_tol):
    # σ̃ = (R_pore/λ / R̃)², the curve on 40 points u geometric in [1e-3, U_MAX]
    _estimate_bounds_the_error((ratio / pore) ** 2, pore, _U40, u_check, ref_tol)


@pytest.mark.slow
@pytest.mark.parametrize("sigma,u_check", [(100.0, [3.7e-7, 1.4e-6]), (0.0, [1e-5])])
def test_estimate_bounds_the_error_on_hard_cases_tiny_forces(sigma, u_check):
    # the smallest forces the mesh itself solves (R̃ = 3): f̃ ~ 1e-4 (σ̃ = 100 from u ~ 2e-7, σ̃ = 0 from 1e-5; below,
    # ln c < LOG_C_MIN: the fallback's linear / point-force limit, tested in test_fallback_is_reported_with_its_reason)
    u = np.geomspace(1e-7, 1e-3, 15)
    r = _estimate_bounds_the_error(sigma, 3.0, u, u_check, min_mesh=0.5)
    assert np.min(r.f[[m == "mesh" for m in r.methods_used]]) < 1.5e-4


@pytest.mark.slow
@pytest.mark.parametrize("sigma,pore", [(1.0, 3.0), (100.0, 3.0), (1e4, 10.0)])
def test_estimate_bounds_the_error_on_hard_cases_near_maximal_indentation(sigma, pore):
    # at R_pore/λ = 1000 (σ̃ = 1e4, R̃ = 10) the levels of the estimate are not asymptotic towards U_MAX (the error on
    # 81 nodes changes sign against the one on 41): with D2/D1 in [12, 20] alone the estimate was up to 1.6x under
    u = np.linspace(0.8, U_MAX * (1 - 1e-9), 15)
    _estimate_bounds_the_error(sigma, pore, u, [0.93, U_MAX], ref_tol=1e-11 if sigma * pore**2 <= 1e5 else 1e-10)
