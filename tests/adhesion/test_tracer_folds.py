"""Branch tracer through tight f-folds, against the independent natural continuation of nanodrum.origin."""
import math

import numpy as np
import pytest

from nanodrum.adhesion import _fold_newton
from nanodrum.branches import trace_branches, F_SCALE
from nanodrum.origin import origin_branch

CASE = (0.97, 3.89, 3.0)  # sigma, w, R_pore: a tight f-fold near f = -4.31 (curvature radius ~0.07, scaled plane)


@pytest.fixture(scope="module")
def traced():
    # this domain cut the origin branch at the fold ("no_rim_solution") before the tangent/predictor fix,
    # and a second seed then re-traced it (two origin branches)
    return trace_branches(*CASE, f_min=-5.0, f_max=5.0)


@pytest.fixture(scope="module")
def reference():
    ob = origin_branch(*CASE, f_max=5.0)
    assert ob.success, ob.message
    return ob


def test_origin_branch_continuous_through_fold(traced):
    o = [b for b in traced.branches if b.connects_to_origin]
    assert len(o) == 1
    br = o[0]
    assert br.ends == ("origin", "f_max") and br.success
    # continuous: consecutive points closer than the largest step, through the fold region
    X = np.array([br.u, br.f / F_SCALE])
    assert np.max(np.linalg.norm(np.diff(X, axis=1), axis=0)) <= 0.3 + 1e-6
    near = (br.f < -4.0) & (br.u > 0.6)
    assert near.sum() >= 3 and br.u[near].min() < 0.7599 < br.u[near].max()


def test_traced_origin_branch_agrees_with_natural_continuation(traced, reference):
    br = [b for b in traced.branches if b.connects_to_origin][0]
    sh, sf = reference.splines()
    m = (br.u > reference.u[0]) & (br.u < reference.u[-1])
    assert m.sum() > 50
    # same curve: f and h0 at matched contact radius, within the reference's spline error
    assert np.max(np.abs(br.f[m] - sf(br.u[m]))) < max(reference.interpolation_error, 1e-6)
    assert np.max(np.abs(br.h0[m] - sh(br.u[m]))) < max(reference.interpolation_error, 1e-6)
    # h0 at matched force: every traced point near the fold (both sides) against the reference's
    # dense curve at the same f (its crossing nearest in h0; away from the fold force itself,
    # where dh0/df diverges)
    uu, hh, ff = reference.dense(24)
    sel = np.flatnonzero((br.f < -3.0) & (br.u > 0.3) & (br.f > -4.30))
    assert sel.size >= 6
    sides = set()
    for i in sel:
        fs = br.f[i]
        j = np.flatnonzero((ff[:-1] - fs) * (ff[1:] - fs) <= 0)
        t = (fs - ff[j]) / (ff[j + 1] - ff[j])
        hr = hh[j] + t * (hh[j + 1] - hh[j])
        assert np.min(np.abs(hr - br.h0[i])) < 1e-3
        sides.add(bool(br.h0[i] > 2.6917))
    assert sides == {True, False}


def test_fold_location_matches_reference_and_newton(traced, reference):
    br = [b for b in traced.branches if b.connects_to_origin][0]
    ft = sorted([fo for fo in br.folds if fo.kind == "f"], key=lambda fo: fo.u)
    fr = [fo for fo in reference.folds() if fo["kind"] == "f"]
    assert len(ft) == len(fr) == 2
    lo_t, lo_r = ft[1], fr[1]
    assert lo_t.converged and lo_t.residual < 1e-9
    assert lo_t.f == pytest.approx(lo_r["f"], abs=1e-6)  # -4.305721 (both)
    assert lo_t.u == pytest.approx(lo_r["u"], abs=5e-5)  # the reference's parabola in u: 8e-6 off
    assert lo_t.h0 == pytest.approx(lo_r["h0"], abs=2e-4)
    # the fold as a solution of (psi_rim, d psi_rim/du) = 0 by Newton: solver precision
    u, f, ok = _fold_newton(*CASE, 0.76, -4.3)
    assert ok
    assert lo_t.f == pytest.approx(f, abs=1e-9) and lo_t.u == pytest.approx(u, abs=1e-6)
    assert lo_t.f == pytest.approx(-4.305721, abs=1e-6)


def test_overlapping_traces_of_one_branch_are_merged():
    """Two seeds on the origin branch of sigma = 1, w = 2; with max_points = 30 per direction the first trace
    stops short of the second seed, which is traced again over the same stretch.  The result must be one
    branch (before: two overlapping ones), continuous (no reversal), with the folds of the full trace."""
    seeds = np.array([[-0.9291578014830808, 0.8143303622889962], [0.8353100884846859, 1.3241092399570964]])
    bs = trace_branches(1.0, 2.0, 3.0, f_min=-3.0, f_max=8.0, seeds=seeds, max_points=30)
    assert len(bs.branches) == 1 and "merged" in bs.message
    b = bs.branches[0]
    X = np.array([b.u, b.f / F_SCALE])
    d = np.diff(X, axis=1)
    ch = np.linalg.norm(d, axis=0)
    assert ch.min() > 1e-3 and ch.max() <= 0.3 + 1e-6
    turn = np.sum(d[:, 1:] * d[:, :-1], axis=0) / (ch[1:] * ch[:-1])
    assert turn.min() > 0.5  # consecutive chords never reverse
    assert b.u.min() < seeds[0, 0] and b.u.max() > seeds[0, 1]
    full = trace_branches(1.0, 2.0, 3.0, f_min=-3.0, f_max=8.0)
    ff = sorted(fo.f for fo in full.branches[0].folds if fo.kind == "f")
    fm = sorted(fo.f for fo in b.folds if fo.kind == "f")
    assert fm == pytest.approx(ff, abs=1e-8)  # 0.116241, 0.856154: the spinodals


def test_batched_fold_refinement_equals_per_branch():
    """sigma = 1, w = 2 (2 branches, folds on both): refining the folds of all branches in one refine_extrema
    call gives the same folds as one call per branch (lanes are independent per fold), each on its own branch at the
    same fractional index, and every refined f-fold is an extremum of f along its branch's points."""
    from nanodrum.branches import trace_branches
    a = trace_branches(1.0, 2.0, 3.0, batch_folds=False)
    b = trace_branches(1.0, 2.0, 3.0)
    assert sum(1 for br in b.branches if br.folds) >= 2  # batching across branches is exercised
    for x, y in zip(a.branches, b.branches):
        assert len(x.folds) == len(y.folds)
        for p, q in zip(x.folds, y.folds):
            assert p.kind == q.kind and p.converged == q.converged
            assert abs(p.f - q.f) < 1e-12 and abs(p.h0 - q.h0) < 1e-12 and abs(p.index - q.index) < 1e-12
        for fo in y.folds:
            if fo.kind == "f":
                i = int(round(fo.index))
                lo, hi = max(i - 3, 0), min(i + 4, y.f.size)
                near = y.f[lo:hi]
                assert fo.f >= near.max() - 1e-9 or fo.f <= near.min() + 1e-9
