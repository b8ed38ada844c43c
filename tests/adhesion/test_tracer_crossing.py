"""Branch ends of the tracer at sigma = 4, w = 25, R_pore = 3, checked against an independent DOP853 integration.

The overhang branch that ends at u = ln c ~ 0.854, f ~ -0.30 ('rim_crossing_switch') does not end at a crossing of
two solution curves, nor at a bifurcation point (grad psi_rim is finite and nonzero there): it ends where its profile
touches the pore wall (rho = R_pore, about one unit below the rim, psi = pi/2).  The rim equation continued beyond
that point (psi = 0 at the crossing of rho = R_pore that continues the rim crossing) has solutions, but their
profiles cross rho = R_pore twice below the rim, i.e. pass through the solid pore wall: they are not solutions of the
pore-spanning membrane problem, whose residual (psi at the first crossing of rho = R_pore) is far from 0 there.
"""
import math

import numpy as np
import pytest
from scipy import integrate, optimize

from nanodrum.batchshoot import shoot_batch, contact_curvature
from nanodrum.branches import trace_branches, probe, F_SCALE
from nanodrum.shape import rhs, contact_state
from nanodrum.shooting import shoot

SIGMA, W, PORE = 4.0, 25.0, 3.0


@pytest.fixture(scope="module")
def window():
    # a force window around the end (the full domain takes ~35 s)
    return trace_branches(SIGMA, W, PORE, f_min=-2.0, f_max=3.0, refine_folds=False)


def _crossings(u, f, smax=15.0):
    """DOP853 from the contact point: every crossing of rho = R_pore (s, psi, z relative to the contact point)."""
    y0 = contact_state(math.atan(math.exp(u)), f, SIGMA, W)

    def cross(s, y):
        return y[1] - PORE

    def curl(s, y):
        return 1.5 * math.pi - abs(y[0])

    curl.terminal = True
    sol = integrate.solve_ivp(lambda s, y: rhs(y, f, SIGMA), (0.0, smax), y0, method="DOP853", rtol=1e-11,
                              atol=1e-13, events=(cross, curl), dense_output=True)
    return sol.t_events[0], sol.y_events[0], sol


def _continued_residual(u, f):
    """psi at the first crossing of rho = R_pore above the contact height: the rim crossing, continued through the
    switch line (where the profile starts to cross rho = R_pore below the rim first)."""
    _, ye, _ = _crossings(u, f)
    above = [y for y in ye if y[2] > 0.0]
    return above[0][0] if above else math.nan


def _end(window):
    ends = [(b, i) for b in window.branches for side, i in ((0, 0), (1, -1)) if b.ends[side] == "rim_crossing_switch"]
    assert len(ends) == 1
    return ends[0]


def test_end_is_where_the_profile_touches_the_pore_wall(window):
    b, i = _end(window)
    u0, f0 = b.u[i], b.f[i]
    assert abs(u0 - 0.854) < 2e-3 and abs(f0 + 0.30) < 0.02
    # not a bifurcation point: grad psi_rim finite and nonzero at the end
    p = probe(SIGMA, W, PORE, u0, contact_curvature(u0, W), f0)
    gu = p["G_u"][0] + p["G_k"][0] * (contact_curvature(u0 + 1e-6, W) - contact_curvature(u0, W)) / 1e-6
    assert np.isfinite(gu) and np.isfinite(p["G_f"][0]) and math.hypot(gu, p["G_f"][0]) > 0.1
    # independent integration: the profile reaches rho = R_pore with psi = 0 at the rim (z above the contact) and,
    # before that, has an interior maximum of rho at R_pore (psi = pi/2, about 1 below the rim): a touch of the wall
    te, ye, sol = _crossings(u0, f0)
    s_rim = te[0]
    assert abs(ye[0][0]) < 1e-6 and ye[0][2] > 0
    s = np.linspace(0.0, s_rim, 20001)[1:-200]
    y = sol.sol(s)
    j = int(np.argmax(y[1]))
    assert abs(y[1, j] - PORE) < 1e-4
    assert abs(y[0, j] - math.pi / 2) < 0.05
    assert y[2, j] - ye[0][2] < -0.5  # below the rim: the pore wall


def test_solution_set_is_complete_around_the_end(window):
    """Every zero of the first-crossing residual on a fine grid around the end (sign changes between neighbours
    where psi_rim is continuous) lies on the traced branch; the only other sign changes are across the jump of
    psi_rim (the switch line), i.e. not zeros."""
    b, i = _end(window)
    X = np.array([b.u, b.f / F_SCALE])
    dense = np.concatenate([X[:, :-1] + (X[:, 1:] - X[:, :-1]) * s for s in np.linspace(0, 1, 21)], axis=1)
    uu = np.linspace(b.u[i] - 0.04, b.u[i] + 0.04, 161)
    ff = np.linspace(b.f[i] - 1.5, b.f[i] + 1.5, 61)
    U, Fg = np.meshgrid(uu, ff, indexing="ij")
    G = shoot_batch(U.ravel(), contact_curvature(U.ravel(), W), Fg.ravel(), SIGMA, PORE).psi_rim.reshape(U.shape)
    n_zero = n_jump = 0
    for a, c, ua, fa in ((G[:-1], G[1:], U[:-1], Fg[:-1]), (G[:, :-1], G[:, 1:], U[:, :-1], Fg[:, :-1])):
        sc = np.isfinite(a) & np.isfinite(c) & (a * c < 0)
        jump = np.abs(a - c) > 0.5
        n_jump += int((sc & jump).sum())
        pts = np.array([ua[sc & ~jump], fa[sc & ~jump] / F_SCALE])
        n_zero += pts.shape[1]
        d = np.min(np.linalg.norm(pts[:, :, None] - dense[:, None, :], axis=0), axis=1)
        assert np.all(d < 2 * (uu[1] - uu[0]) + 1e-3)  # within two grid cells of the traced curve
    assert n_zero > 20 and n_jump > 5
    # the branch reaches the end of its zero set: below the end force the zero set of psi_rim near the branch is empty
    below = Fg < b.f[i] - 0.05
    near = np.abs(U - b.u[i]) < 0.02
    a, c = G[:-1], G[1:]
    sc = np.isfinite(a) & np.isfinite(c) & (a * c < 0) & (np.abs(a - c) < 0.5)
    assert not np.any(sc & below[:-1] & near[:-1])


def test_continuation_beyond_the_end_passes_through_the_pore_wall(window):
    b, i = _end(window)
    o = np.argsort(b.f)
    for df, beyond in ((0.2, False), (-0.2, True)):
        f = b.f[i] + df
        u = optimize.brentq(lambda x: _continued_residual(x, f), b.u[i] - 0.03, b.u[i] + 0.03, xtol=1e-13)
        te, ye, _ = _crossings(u, f)
        k = [j for j in range(len(te)) if ye[j][2] > 0][0]  # the rim crossing
        z_rim = ye[k][2]
        first = shoot_batch([u], contact_curvature(np.array([u]), W), [f], SIGMA, PORE)
        if not beyond:
            # before the end: the continued solution is the traced point (same curve, independent integrator),
            # with no crossing of rho = R_pore before the rim
            assert k == 0
            assert abs(first.psi_rim[0]) < 1e-5  # RK4 (dt = 0.05) against DOP853 at a near-touch of the wall
            assert u == pytest.approx(np.interp(f, b.f[o], b.u[o]), abs=2e-4)
        else:
            # beyond: two crossings below the rim (out through the wall and back in) precede it; the membrane
            # problem's residual (the first crossing) is not zero there: no solution of the pore problem
            assert k == 2
            assert all(ye[j][2] - z_rim < -0.5 for j in range(k))
            assert abs(first.psi_rim[0]) > 1.0


# ----------------------------------------------------------------------------- hairpins
# Branch 2 of the full set (ends f_max / ...) runs, at u ~ 0.42-0.5, through profiles that pass close to the axis
# (min rho ~ 0.4): the profiles that reach the rim form a ribbon ~1e-3 wide in the scaled (u, f/F_SCALE) plane, and
# the zero curve turns back inside it (an f-fold at f = -4.00444) within less than the smallest step 1e-4.  Before,
# that end was labelled 'no_rim_solution' as if the solution set ended there.
HAIRPIN_SEED = [[0.456253, -5.99387]]  # on that branch at f ~ -6


def _zeros_on_normal(x, t, s, half=1e-3, n=801):
    """Zeros (scaled-plane points) of psi_rim (first crossing, batch RK4) on the normal line through x - s t."""
    nrm = np.array([-t[1], t[0]])
    lam = np.linspace(-half, half, n)
    P = (x - s * t)[:, None] + lam[None, :] * nrm[:, None]
    g = shoot_batch(P[0], contact_curvature(P[0], W), P[1] * F_SCALE, SIGMA, PORE).psi_rim
    a, b = g[:-1], g[1:]
    z = np.flatnonzero(np.isfinite(a) & np.isfinite(b) & (a * b <= 0) & (np.abs(a - b) < 0.5))
    out = []
    for j in z:
        def gl(l):
            q = x - s * t + l * nrm
            return shoot_batch([q[0]], contact_curvature(np.array([q[0]]), W), [q[1] * F_SCALE], SIGMA,
                               PORE).psi_rim[0]
        out.append(x - s * t + optimize.brentq(gl, lam[j], lam[j + 1], xtol=1e-15) * nrm)
    return out


def test_hairpin_end_is_stated_and_the_set_marked_incomplete():
    """With the turn-following switched off (follow_turns=False) the hairpin is detected and stated; by default it
    is followed (tests/adhesion/test_hairpins.py)."""
    bs = trace_branches(SIGMA, W, PORE, seeds=HAIRPIN_SEED, f_min=-7.0, f_max=-3.0, refine_folds=False,
                        follow_turns=False)
    assert len(bs.branches) == 1
    b = bs.branches[0]
    assert b.success and set(b.ends) == {"f_min", "hairpin"}
    assert not bs.complete and "incomplete" in bs.message and bs.to_dict(points=False)["complete"] is False
    i = 0 if b.ends[0] == "hairpin" else -1
    assert abs(b.u[i] - 0.4155) < 2e-3 and abs(b.f[i] + 4.005) < 0.01
    X = np.array([b.u, b.f / F_SCALE])
    if i == 0:
        X = X[:, ::-1]
    x = X[:, -1]
    t = (X[:, -1] - X[:, -2]) / np.linalg.norm(X[:, -1] - X[:, -2])
    # behind the end, the normal line meets the zero set twice: the traced arm and the returning one, closer
    # together nearer the end (they join there); both are solutions (DOP853 residual ~ the RK4 error here)
    # with different indentations
    sep = []
    for s in (1e-3, 4e-4):
        zs = _zeros_on_normal(x, t, s)
        assert len(zs) == 2
        sep.append(np.linalg.norm(zs[0] - zs[1]))
        h0s = []
        for z in zs:
            r = shoot(math.atan(math.exp(z[0])), z[1] * F_SCALE, SIGMA, W, PORE)
            assert r.reached_rim and abs(r.psi_rim) < 1e-4
            h0s.append(0.5 * math.exp(2 * z[0]) - r.z_contact)
        assert abs(h0s[0] - h0s[1]) > 1e-4
    assert sep[1] < sep[0] < 1e-3


@pytest.mark.slow
def test_hairpin_is_followed_with_a_smaller_step():
    """h_min = 1e-7: the branch continues through the hairpin: f rises to the fold f = -4.00444 and falls again,
    h0 keeps changing continuously, every point satisfies the rim condition."""
    bs = trace_branches(SIGMA, W, PORE, seeds=HAIRPIN_SEED, f_min=-7.0, f_max=-3.0, refine_folds=False,
                        h_min=1e-7, max_points=260, follow_turns=False)
    b = bs.branches[0]
    assert b.success and "hairpin" not in b.ends
    j = int(np.argmax(b.f))
    assert b.f[j] == pytest.approx(-4.00444, abs=1e-4)
    assert 5 < j < b.f.size - 5 and b.f[-1] < b.f[j] - 1e-3 and b.f[0] < b.f[j] - 1e-3
    assert np.max(np.abs(b.psi_rim)) < 1e-7
    near = slice(j - 5, j + 6)
    assert np.max(np.abs(np.diff(b.h0[near]))) < 1e-3  # continuous in h0 through the turn
    assert b.h0[-1] < b.h0[j] - 1e-3  # the returning arm: a different solution at the same force


@pytest.mark.slow
def test_every_end_of_the_full_set_is_stated():
    """sigma = 4, w = 25, full domain: every branch end is a domain end, a touch of the pore wall, a run into the
    symmetry axis, or a growing tether ('tether', tests/adhesion/test_tether_ends.py: the two ends that were
    'no_rim_solution'); the hairpins are followed (none is left), and the set is complete."""
    bs = trace_branches(SIGMA, W, PORE, refine_folds=False)
    seen = set()
    for b in bs.branches:
        X = np.array([b.u, b.f / F_SCALE])
        for side in (0, 1):
            e = b.ends[side]
            seen.add(e)
            Y = X[:, ::-1] if side == 0 else X
            x = Y[:, -1]
            t = (Y[:, -1] - Y[:, -2]) / np.linalg.norm(Y[:, -1] - Y[:, -2])
            i = 0 if side == 0 else -1
            if e in ("origin", "pore_edge", "f_min", "f_max"):
                continue
            r, z, psi = shoot_batch(b.u[[i]], b.k[[i]], b.f[[i]], SIGMA, PORE, profiles=True).profiles[0]
            if e == "rim_crossing_switch":
                assert abs(r[:-3].max() - PORE) < 2e-3
            elif e == "axis":
                assert r[1:].min() < 3e-3 * math.exp(b.u[i])
            else:
                assert e == "tether"
                nrm = np.array([-t[1], t[0]])
                P = (x + 4e-4 * t)[:, None] + np.linspace(-0.05, 0.05, 11)[None, :] * nrm[:, None]
                reached = shoot_batch(P[0], contact_curvature(P[0], W), P[1] * F_SCALE, SIGMA, PORE).reached
                assert not reached.all()
                assert abs(abs(b.f[i]) / (2 * math.sqrt(2 * SIGMA)) - 1.0) < 0.15
    assert "rim_crossing_switch" in seen and "tether" in seen and "hairpin" not in seen
    assert bs.complete, bs.message


# ----------------------------------------------------------------------------- batched tracing
def test_batched_rounds_give_each_job_its_own_values():
    """_run_together: jobs that evaluate G a different number of times get exactly the values of their own calls
    (lanes of the batch shooter are independent), in as many shooting calls as the longest job needs."""
    from nanodrum.branches import Plane, _run_together
    plane = Plane(1.0, 2.0, 3.0)
    calls = []
    real_G = plane.G

    def counting_G(X):
        calls.append(X.shape[1])
        return real_G(X)

    plane.G = counting_G
    rng = np.random.default_rng(3)
    pts = [[np.array([rng.uniform(-1.0, 1.0, m), rng.uniform(-0.5, 0.5, m)]) for m in ms]
           for ms in ((3, 1, 4), (2,), (5, 2))]

    def job(Xs):
        return lambda pl: [pl.G(X)[0] for X in Xs]

    got = _run_together(plane, [job(Xs) for Xs in pts])
    assert len(calls) == 3 and sum(calls) == sum(X.shape[1] for Xs in pts for X in Xs)
    for Xs, gs in zip(pts, got):
        for X, g in zip(Xs, gs):
            ref = shoot_batch(X[0], contact_curvature(X[0], 2.0), X[1] * F_SCALE, 1.0, 3.0).psi_rim
            assert np.array_equal(g, ref, equal_nan=True)


def test_batched_tracing_equals_sequential():
    """sigma = 1, w = 2: both directions of every seed and speculative later seeds traced together give the same
    branches, point for point, and the same folds as the sequential tracer."""
    a = trace_branches(1.0, 2.0, 3.0, together=False)
    b = trace_branches(1.0, 2.0, 3.0)
    assert len(a.branches) == len(b.branches) == 2
    for x, y in zip(a.branches, b.branches):
        assert x.ends == y.ends
        assert np.array_equal(x.u, y.u) and np.array_equal(x.f, y.f) and np.array_equal(x.h0, y.h0)
        assert len(x.folds) == len(y.folds)
        for p, q in zip(x.folds, y.folds):
            assert p.kind == q.kind and abs(p.f - q.f) < 1e-12 and abs(p.h0 - q.h0) < 1e-12
