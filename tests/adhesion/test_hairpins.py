"""Hairpins of the branch tracer: turns of the zero curve tighter than the smallest step, followed in stretched local
coordinates (nanodrum.branches._follow_turn), and the ends that remain, each with its reason.

Independent check: points of the new arms are solutions of the rim condition by scipy's DOP853 at rtol 1e-12 (the
tracer's residual is the batch RK4 shooter at dt = 0.05).
"""
import math

import numpy as np
import pytest

from nanodrum.branches import trace_branches, unreached_modes, F_SCALE
from nanodrum.batchshoot import contact_curvature, shoot_batch
from rimshot import PHYSICAL_ENDS, dop853_shot



def dop853_rim(u, f, sigma, w, pore):
    """psi at the first crossing of rho = R_pore, by DOP853 from the contact point (None if not reached)."""
    return dop853_shot(u, f, sigma, w, pore)[0]


def _arm_check(b, idx, sigma, w, pore, tol, tol_u=1e-7):
    """DOP853 at points idx of branch b: |psi_rim| < tol and the DOP853 zero curve within tol_u of the traced
    point in the scaled plane (u, f/F_SCALE) (distance |psi| / |grad psi|, gradient by 1e-7 differences).  Where
    psi_rim is very sensitive (thin ribbons of reaching profiles, profiles close to the axis) the residual of the RK4 zeros is
    the RK4 error times that sensitivity; the location is the meaningful check."""
    worst = 0.0
    for i in idx:
        r = dop853_rim(b.u[i], b.f[i], sigma, w, pore)
        r2 = dop853_rim(b.u[i] + 1e-7, b.f[i], sigma, w, pore)
        r3 = dop853_rim(b.u[i], b.f[i] + 1e-7 * F_SCALE, sigma, w, pore)
        assert None not in (r, r2, r3), f"point {i} (u={b.u[i]}, f={b.f[i]}) does not reach the rim"
        assert abs(r) < tol
        assert abs(r) / math.hypot((r2 - r) / 1e-7, (r3 - r) / 1e-7) < tol_u
        worst = max(worst, abs(r))
    return worst


# ----------------------------------------------------------------------------- the sigma = 4, w = 25 hairpin
S4 = (4.0, 25.0, 3.0)
SEED_A = [[0.417381, -4.083734]]  # on the arm that runs into the hairpin at f = -4.00444 (test_tracer_crossing.py)


@pytest.fixture(scope="module")
def hairpin_branch():
    bs = trace_branches(*S4, seeds=SEED_A, f_min=-5.0, f_max=-3.0)
    assert len(bs.branches) == 1
    return bs, bs.branches[0]


def test_hairpin_is_followed_by_default(hairpin_branch):
    bs, b = hairpin_branch
    assert b.success and bs.complete and "hairpin" not in b.ends
    # both arms leave the window at f_min: the curve turned back at the f-fold
    assert b.ends == ("f_min", "f_min")
    j = int(np.argmax(b.f))
    assert b.f[j] == pytest.approx(-4.00444, abs=1e-4)
    folds_f = [fo for fo in b.folds if fo.kind == "f"]
    assert len(folds_f) == 1 and folds_f[0].f == pytest.approx(-4.004443, abs=2e-6) and folds_f[0].residual < 1e-9
    # continuous in h0 through the turn, and the returning arm is another solution at the same force
    assert np.max(np.abs(np.diff(b.h0))) < 0.05
    fa, fb = b.f[:j], b.f[j:]
    f_test = -4.6
    ia = int(np.argmin(np.abs(fa - f_test)))
    ib = j + int(np.argmin(np.abs(fb - f_test)))
    assert abs(b.f[ia] - f_test) < 0.05 and abs(b.f[ib] - f_test) < 0.05
    assert abs(b.h0[ia] - b.h0[ib]) > 0.05
    assert np.max(np.abs(b.psi_rim)) < 1e-8


def test_returning_arm_points_are_solutions_by_dop853(hairpin_branch):
    _, b = hairpin_branch
    j = int(np.argmax(b.f))
    idx = np.unique(np.linspace(j, b.f.size - 1, 6).astype(int))
    # DOP853 at the RK4 zeros: residuals up to ~6e-6 with |grad psi_rim| ~ 50, i.e. the exact zero curve lies
    # ~1.3e-7 from the traced points in the scaled plane (the RK4 error at dt = 0.05, ~1e-9 on ordinary profiles,
    # is amplified on these profiles that pass close to the axis; the arms are >= 6e-5 apart)
    _arm_check(b, idx, *S4, tol=1e-4, tol_u=1e-6)


@pytest.mark.slow
def test_followed_turn_agrees_with_the_slow_small_step_trace(hairpin_branch):
    """h_min = 1e-7 without turn-following (the earlier way through, ~30 s): the same curve."""
    _, b = hairpin_branch
    slow = trace_branches(*S4, seeds=SEED_A, f_min=-5.0, f_max=-3.0, refine_folds=False, h_min=1e-7,
                          max_points=600, follow_turns=False).branches[0]
    assert "hairpin" not in slow.ends
    Xs = np.array([slow.u, slow.f / F_SCALE])
    Xb = np.array([b.u, b.f / F_SCALE])
    d = np.min(np.linalg.norm(Xb[:, :, None] - Xs[:, None, :], axis=0), axis=1)
    assert np.max(d) < 0.02  # every followed point lies on the slow trace (up to its point spacing)
    jb, js = int(np.argmax(b.f)), int(np.argmax(slow.f))
    assert b.f[jb] == pytest.approx(slow.f[js], abs=1e-6)
    for f_test in (-4.3, -4.6):
        hb = b.h0[jb:][np.argmin(np.abs(b.f[jb:] - f_test))]
        hs = slow.h0[js:][np.argmin(np.abs(slow.f[js:] - f_test))]
        assert hb == pytest.approx(hs, abs=0.02)


# ----------------------------------------------------------------------------- the missed turn at sigma = 1, w = 10
S1W10 = (1.0, 10.0, 3.0)


def test_turn_missed_by_the_tangent_test_is_followed_to_the_axis():
    """sigma = 1, w = 10: the overhang branch that came down from f_max ended at u ~ 0.2963, f ~ 0.1135
    ('no_rim_solution') — the step underflowed inside the turn, where the tangent had rotated by 15 degrees and
    the hairpin test on its normal lines missed the returning arm.  With the chord axes the turn is followed;
    the returning arm ends where its profile runs into the symmetry axis."""
    bs = trace_branches(*S1W10, seeds=[[0.304411, 0.676708]], f_min=-0.5, f_max=2.0)
    assert len(bs.branches) == 1
    b = bs.branches[0]
    assert bs.complete and "axis" in b.ends
    i = 0 if b.ends[0] == "axis" else -1
    assert b.f[i] < 0.1135 - 0.01  # beyond the former end
    # the end's profile comes within 3e-3 c of the axis, and the profiles along the arm approach it
    k = b.k[[i]]
    r = shoot_batch(b.u[[i]], k, b.f[[i]], 1.0, 3.0, profiles=True).profiles[0][0]
    assert r[1:].min() < 3e-3 * math.exp(b.u[i])
    # a profile just beyond it (outward along the last chord) reaches the rim or runs into the axis
    u_b = b.u[i] + 2e-4 * np.sign(b.u[i] - b.u[i + 3 if i == 0 else i - 3])
    f_b = b.f[i] + 2e-4 * F_SCALE * np.sign(b.f[i] - b.f[i + 3 if i == 0 else i - 3])
    modes, _, _, _ = unreached_modes(1.0, 3.0, [u_b], contact_curvature(np.array([u_b]), 10.0), [f_b])
    assert modes[0] in ("axis", "reached")
    # the points of the returning arm are solutions by DOP853
    arm = np.flatnonzero(b.f < 0.1135)
    assert arm.size >= 3
    _arm_check(b, arm[:: max(1, arm.size // 4)], *S1W10, tol=1e-4)


# ----------------------------------------------------------------------------- complete sets
def _assert_complete(bs):
    assert bs.success, bs.message
    assert bs.complete, bs.message
    ends = {e for b in bs.branches for e in b.ends}
    assert ends <= PHYSICAL_ENDS, ends


@pytest.mark.parametrize("w", [2.0, 5.0])
def test_complete_small_w(w):
    _assert_complete(trace_branches(1.0, w, 3.0))


@pytest.mark.slow
@pytest.mark.parametrize("case", [(1.0, 10.0, 3.0), (1.0, 15.0, 3.0), (1.0, 20.0, 3.0), (4.0, 25.0, 3.0)])
def test_complete_large_w(case):
    """sigma = 4, w = 25 was a strict xfail (two 'no_rim_solution' ends): they are growing tethers, followed to
    |f| = 1.006 f_t and labelled 'tether' (tests/adhesion/test_tether_ends.py)."""
    _assert_complete(trace_branches(*case))
