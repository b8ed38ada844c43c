"""The fold refinement of the branch tracer (nanodrum.branches.refine_extrema) against an independent dense scan:
the branch sampled on a fine grid of u = ln c with f̃ solved at each u by bisection on ψ_rim (one batched shooting per
bisection step, no Newton, no continuation), the extremum of f̃ or h̃0 taken from the parabola through the best
sample and its neighbours.  sigma = 1, w = 2, R_pore = 3: the spinodal (f-fold) at f ≈ 0.856 and the h0-fold at
f ≈ 14.0; sigma = 1, w = 4: the flat spinodal at f ≈ 0.0041 (u ≈ −2.1894), where the earlier schedule's fold lay
1e-5 off in u (h0 0.0361526 against the scan's and an extended-system Newton's 0.0361532; h0 at a flat f-fold is
the ill-conditioned coordinate).  Both schedules of refine_extrema — the default (17 samples, 5 rounds, warm-started corrector, h0 from the
corrector's shooting) and the earlier one (9 samples, 7 rounds, cold starts) — must reach the fold to the stated
precision: f̃ to 1e-9 at the f-fold, h̃0 to 1e-9 at the h0-fold (the extremal value), the other coordinate to 1e-6
(relative; the earlier schedule is held to that only where it reached it, w = 2)."""
import numpy as np
import pytest

from nanodrum.batchshoot import shoot_batch, contact_curvature
from nanodrum.branches import Plane, refine_extrema, F_SCALE

PORE = 3.0


def _branch_at(u, f_lo, f_hi, n_bisect=42, SIGMA=1.0, W=2.0):
    """f̃ on the branch at each u (psi_rim changes sign once in [f_lo, f_hi]), by bisection; and h0 there."""
    u = np.asarray(u, float)
    k = contact_curvature(u, W)
    lo, hi = np.full(u.size, f_lo), np.full(u.size, f_hi)
    g_lo = shoot_batch(u, k, lo, SIGMA, PORE).psi_rim
    g_hi = shoot_batch(u, k, hi, SIGMA, PORE).psi_rim
    assert np.all(np.isfinite(g_lo) & np.isfinite(g_hi)) and np.all(g_lo * g_hi < 0)  # one bracket per u
    for _ in range(n_bisect):
        mid = 0.5 * (lo + hi)
        g = shoot_batch(u, k, mid, SIGMA, PORE).psi_rim
        assert np.all(np.isfinite(g))
        left = np.sign(g) == np.sign(g_lo)
        lo, hi = np.where(left, mid, lo), np.where(left, hi, mid)
        g_lo = np.where(left, g, g_lo)
    f = 0.5 * (lo + hi)
    return f, shoot_batch(u, k, f, SIGMA, PORE).h0


def _vertex(u, q):
    n = u.size
    sgn = 1.0 if q[n // 2] > 0.5 * (q[0] + q[-1]) else -1.0  # a maximum: the middle lies above the end chord
    j = int(np.argmax(sgn * q))
    assert 2 <= j <= n - 3  # inside the scan
    y0, y1, y2 = q[j - 1], q[j], q[j + 1]
    s = (y0 - y2) / (2.0 * (y0 - 2.0 * y1 + y2))  # vertex offset in grid steps
    return u[j] + s * (u[1] - u[0]), y1 - 0.25 * (y0 - y2) * s


def _scan_extremum(u0, half, f_lo, f_hi, kind, n=21, **sw):
    """(u, f, h0) at the extremum of `kind` along the branch near u0: a scan of 2 half / (n − 1) steps in u, then one
    20x finer around its parabola vertex (the vertex's position from the coarse scan is off by ~5e-7 in u, 2e-5 in f
    at the h0-fold, whose f changes by ~40 per unit u; its value is good to ~1e-10); the coarse scan is returned."""
    u = np.linspace(u0 - half, u0 + half, n)
    f, h0 = _branch_at(u, f_lo, f_hi, **sw)
    uv, _ = _vertex(u, f if kind == "f" else h0)
    uf = np.linspace(uv - half / 20, uv + half / 20, n)
    ff, hf = _branch_at(uf, f_lo, f_hi, **sw)
    uv, qv = _vertex(uf, ff if kind == "f" else hf)
    fv, hv = _branch_at([uv], f_lo, f_hi, **sw)
    return uv, (qv if kind == "f" else fv[0]), (qv if kind == "h0" else hv[0]), (u, f, h0)


CASES = {  # name: (sigma, w, kind, u near the fold, scan half-width, f bracket)
    "w2_f": (1.0, 2.0, "f", -0.7039, 4e-3, 0.80, 0.90),
    "w2_h0": (1.0, 2.0, "h0", 0.6387, 4e-3, 13.5, 14.5),
    "w4_flat_f": (1.0, 4.0, "f", -2.18937, 2e-2, 0.0, 0.01),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_fold_refinement_reaches_the_dense_scan(name):
    SIGMA, W, kind, u0, half, f_lo, f_hi = CASES[name]
    ue, fe, he, (us, fs, hs) = _scan_extremum(u0, half, f_lo, f_hi, kind, SIGMA=SIGMA, W=W)
    # the segment handed to refine_extrema: two scanned points of the branch on either side of the extremum, as a
    # traced branch gives them (points ~1e-3 apart in the scaled plane)
    i = int(np.argmin(np.abs(us - ue)))
    X = np.array([[us[i - 3], us[i + 2]], [fs[i - 3] / F_SCALE, fs[i + 2] / F_SCALE]])
    sign = [1.0 if (kind == "f" and fe > fs[0]) or (kind == "h0" and he > hs[0]) else -1.0]
    schedules = [{}] + ([{"warm": False, "rounds": 7, "n_pts": 9}] if W == 2.0 else [])
    for schedule in schedules:
        plane = Plane(SIGMA, W, PORE)
        fo = refine_extrema(plane, X, [0], [kind], sign, **schedule)[0]
        assert fo.converged and fo.residual < 1e-9, schedule
        if kind == "f":
            assert abs(fo.f - fe) < 1e-9, (schedule, fo.f, fe)  # the spinodal force
            assert abs(fo.h0 - he) < 1e-6 * abs(he), (schedule, fo.h0, he)
        else:
            assert abs(fo.h0 - he) < 1e-9, (schedule, fo.h0, he)  # the extremal indentation
            assert abs(fo.f - fe) < 1e-6 * abs(fe), (schedule, fo.f, fe)
        assert abs(fo.u - ue) < 1e-6, (schedule, fo.u, ue)


def test_default_schedule_uses_fewer_shooting_calls():
    """The warm-started schedule's saving is in sequential shooting calls (what the tracer's time is): count them
    for the f-fold of the test above, with the same result to the corrector's precision."""
    SIGMA, W, _, u0, half, f_lo, f_hi = CASES["w2_f"]
    us = np.linspace(u0 - half, u0 + half, 9)
    fs, _ = _branch_at(us, f_lo, f_hi)
    X = np.array([[us[2], us[6]], [fs[2] / F_SCALE, fs[6] / F_SCALE]])
    calls, folds = [], []
    for schedule in ({}, {"warm": False, "rounds": 7, "n_pts": 9}):
        plane = Plane(SIGMA, W, PORE)
        real, n = plane.G, []

        def counting(Y, real=real, n=n):
            n.append(Y.shape[1])
            return real(Y)

        plane.G = counting
        folds.append(refine_extrema(plane, X, [0], ["f"], [1.0], **schedule)[0])
        calls.append(len(n))
    assert folds[0].converged and folds[1].converged
    assert abs(folds[0].f - folds[1].f) < 1e-9
    assert calls[0] < calls[1]
