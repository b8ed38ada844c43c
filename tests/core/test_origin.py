"""The branch connected to the origin (nanodrum.origin) against independent computations."""

import math

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from nanodrum.errors import InputError
from nanodrum.nonlinear import NonlinearProblem
from nanodrum.origin import instrument_path, origin_branch


@pytest.fixture(scope="module")
def w0_branch():
    return origin_branch(1.0, 0.0, 3.0, 6.0)


@pytest.fixture(scope="module")
def w10_branch():
    return origin_branch(1.0, 10.0, 3.0, 10.0)


def _f_at_h0(br, h0):
    """f̃ on the branch where h̃0 first reaches h0 (w = 0: h0 increases along the branch)."""
    _, hh, ff = br.dense(24)
    return float(np.interp(h0, hh, ff))


def test_w0_branch_matches_collocation_and_paper(w0_branch):
    br = w0_branch
    assert br.success and br.status == 0 and br.max_residual < 1e-9
    assert br.interpolation_error < 1e-3
    assert br.joint_error < 1e-6  # linear theory and the nonlinear branch agree at c = e^-30
    prob = NonlinearProblem(1.0, 0.0, 3.0)
    for h0, paper in ((0.3, 0.81), (1.0, 2.45), (2.0, 4.27)):
        ref = prob.solve_h0(h0).f
        assert abs(_f_at_h0(br, h0) - ref) < 2e-3 * ref
        assert round(ref, 2) == paper


def test_adhesive_fold_matches_branch_tracer(w10_branch):
    """The f-fold (detachment in the force ensemble) is the minimum of f along u here; the
    pseudo-arclength tracer of nanodrum.branches with its own fold refinement gives the same point."""
    from nanodrum.adhesion import detachment
    br = w10_branch
    assert br.success and not br.overhang
    fold = min((fo for fo in br.folds() if fo["kind"] == "f"), key=lambda fo: fo["f"])
    det = detachment(1.0, 10.0, 3.0)
    assert det.found and fold["refined"]
    assert fold["f"] == pytest.approx(det.f_det, abs=1e-4)
    assert fold["h0"] == pytest.approx(det.h0_det, abs=1e-3)
    kinds = [fo["kind"] for fo in br.folds()]
    assert kinds == ["h0", "f"]  # tent (h0 < 0) turns, then the force minimum


def test_warm_start_equals_cold_start(w10_branch):
    warm = origin_branch(1.05, 10.3, 3.0, 10.0, guess=w10_branch)
    cold = origin_branch(1.05, 10.3, 3.0, 10.0)
    assert warm.start == "warm" and cold.start == "cold" and warm.success and cold.success
    sh, sf = cold.splines()
    m = (warm.u > cold.u[0]) & (warm.u < cold.u[-1])
    tol = max(1e-3, 2.0 * cold.interpolation_error)  # the cold grid's spline error (measured, reported)
    assert np.max(np.abs(sf(warm.u[m]) - warm.f[m])) < tol
    assert np.max(np.abs(sh(warm.u[m]) - warm.h0[m])) < tol
    # at the warm start's own nodes, a solve from the cold branch's values lands on the same points
    sol = cold.solver()
    aux = None if cold._aux is None else sol.decode(
        warm.u[m], CubicSpline(cold.u, sol.encode(cold.u, cold._aux), axis=0)(warm.u[m]))
    f, shot, conv, _, _ = sol.newton(warm.u[m], sf(warm.u[m]), aux, 1e-10)
    assert conv.all() and np.max(np.abs(f - warm.f[m]) / (1 + np.abs(f))) < 1e-7


def test_refusals_have_status_and_message():
    hi = origin_branch(20.0, 5.0, 4.5, 40.0, method="single")  # R_pore/λ = 20: single shooting refuses
    assert not hi.success and hi.status == 3 and "R_pore/lambda" in hi.message
    far = origin_branch(2000.0, 5.0, 4.5, 40.0)  # R_pore/λ = 201: beyond multiple shooting's range
    assert not far.success and far.status == 3 and "R_pore/lambda" in far.message
    strong = origin_branch(1.0, 20.0, 3.0, 10.0)  # beyond the branch splitting (w̃ ≈ 15.3)
    assert not strong.success and strong.status == 2 and "turns back" in strong.message
    with pytest.raises(InputError, match="f_max"):
        origin_branch(1.0, 1.0, 3.0, -1.0)
    with pytest.raises(InputError, match="pore"):
        origin_branch(1.0, 1.0, 0.5, 5.0)


def test_instrument_path_no_adhesion_is_reversible(w0_branch):
    Z = np.linspace(-1.0, 3.0, 400)
    p = instrument_path(w0_branch, 5.0, Z)
    assert not p.snap_on and not p.snap_off
    assert np.allclose(p.f_approach, p.f_retract, atol=1e-9)
    on = p.contact_approach
    assert np.allclose(p.h0_approach[on] + p.f_approach[on] / 5.0, Z[on], atol=1e-6)
    assert np.all(p.f_approach[Z < 0] == 0.0)


def test_instrument_path_force_and_indentation_control_limits(w10_branch):
    """Soft cantilever: the tip leaves at the force minimum (the f-fold); stiff cantilever: the
    retraction passes that minimum and snaps off near the h0-fold close to the origin."""
    br = w10_branch
    fmin = min(fo["f"] for fo in br.folds() if fo["kind"] == "f")
    soft = instrument_path(br, 0.05, np.linspace(-600, 4.5, 4000))
    assert soft.snap_off and soft.snap_off[-1][2] == pytest.approx(fmin, abs=5e-3)
    stiff = instrument_path(br, 100.0, np.linspace(-1.0, 3.6, 4000))
    assert stiff.pull_off_force == pytest.approx(fmin, abs=5e-3)
    assert stiff.snap_off[-1][1] < 0  # detaches from a tented state (h0 < 0)
    # every contact state on the path satisfies the base-position relation
    for Z, h, f, c in ((stiff.Z_retract, stiff.h0_retract, stiff.f_retract, stiff.contact_retract),):
        assert np.allclose(h[c] + f[c] / 100.0, Z[c], atol=1e-6)


# --- the instrument's jump bookkeeping and the step size of a branch -------------------------------------
from hypothesis import given, settings, strategies as st  # noqa: E402

from nanodrum.origin import _gaps  # noqa: E402


@settings(max_examples=300, deadline=None)
@given(st.lists(st.booleans(), min_size=1, max_size=40))
def test_gaps_are_exactly_the_runs_of_non_records_after_a_record(rec):
    rec = np.array(rec, bool)
    gaps = _gaps(rec)
    for i, j in gaps:
        assert rec[i] and not rec[i + 1:j].any() and j > i + 1
        assert j == rec.size or rec[j]
    # every False that follows some True lies in exactly one gap
    covered = np.zeros(rec.size, int)
    for i, j in gaps:
        covered[i + 1:j] += 1
    after_true = np.maximum.accumulate(rec) & ~rec
    assert np.array_equal(covered, after_true.astype(int))


def test_branch_step_size_is_used_by_every_solve_and_is_recorded():
    """dt reaches the final solves (not only the march): the RK4 error ∝ dt⁴ shows between dt = 0.1 and
    0.3, and a warm start reuses the guess's dt-dependent values consistently."""
    a = origin_branch(1.0, 2.0, 3.0, 3.0, dt=0.1, refine=False)
    b = origin_branch(1.0, 2.0, 3.0, 3.0, dt=0.3, refine=False)
    assert a.success and b.success and a.dt == 0.1 and b.dt == 0.3
    n = min(a.u.size, b.u.size)
    assert np.array_equal(a.u[:n], b.u[:n])  # same march grid
    diff = np.max(np.abs(a.f[:n] - b.f[:n]))
    assert 1e-9 < diff < 1e-3, diff
    c = origin_branch(1.0, 2.0, 3.0, 3.0, dt=0.3, guess=a)
    assert c.start == "warm" and c.dt == 0.3
    m = min(c.u.size, b.u.size)
    assert np.max(np.abs(c.f[:m] - b.f[:m]) / (1 + np.abs(b.f[:m]))) < 1e-8  # both converged to tol 1e-10


def test_adhesive_branch_matches_collocation_at_its_nodes():
    """Independent check with adhesion (w̃ = 3.4, past the threshold, through the adhesion minimum):
    the boundary-value solver (scipy solve_bvp in nanodrum.nonlinear, another discretisation and
    another formulation) at the indentation of branch nodes returns the same force and contact radius
    as the shooting branch (fixed-step RK4, Newton in f̃ at fixed contact radius)."""
    br = origin_branch(0.97, 3.4, 3.0, 3.0, refine=False)
    assert br.success
    prob = NonlinearProblem(0.97, 3.4, 3.0)
    picked = 0
    for target in (0.3, 1.0, 2.0, 2.8):
        i = int(np.argmin(np.abs(br.h0 - target)))
        t = br.h0[i]
        if np.any((br.h0[:-1] - t) * (br.h0[1:] - t) < 0):  # another branch point at this h0: skip
            continue
        s = prob.solve_h0(float(br.h0[i]))
        assert s.success, s.message
        assert abs(s.f - br.f[i]) < 1e-6 * (1 + abs(br.f[i])), (br.h0[i], s.f, br.f[i])  # measured 2e-8
        assert abs(s.contact_radius - math.exp(br.u[i])) < 1e-6 * math.exp(br.u[i])
        picked += 1
    assert picked >= 3
    assert br.f.min() < -2.0  # the comparison covered pulling (negative) forces
