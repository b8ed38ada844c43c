"""Detachment by the push-and-pull protocol (nanodrum.adhesion.detachment), sigma = 4 and sigma = 1."""
import math

import numpy as np
import pytest

from nanodrum import adhesion as A
from nanodrum.branches import trace_branches
from nanodrum.stability import classify, stability_indices


def _stable_points(bs):
    f, h = [], []
    for b in bs.branches:
        st = b.labels["stable_force"] & b.labels["admissible"]
        f.append(b.f[st])
        h.append(b.h0[st])
    return np.concatenate(f), np.concatenate(h)


def _is_fold(sigma, w, alpha, f):
    """Newton on (psi_rim, d psi_rim/du) = 0 from the reported point returns the same point."""
    u0 = math.log(math.tan(alpha))
    u, ff, ok = A._fold_newton(sigma, w, 3.0, u0, f)
    return ok and abs(ff - f) < 1e-7 and abs(u - u0) < 1e-4


@pytest.fixture(scope="module")
def s4w53():
    return classify(trace_branches(4.0, 5.3, 3.0))


def test_sigma4_w53_tip_leaves_at_second_fold_near_origin(s4w53):
    """sigma = 4, w = 5.3: the pushed-in state's back-bend fold (f = -0.1804, h0 = 0.721) is not where the
    tip leaves: at that force a stable state with smaller contact angle exists (a piece near the origin),
    the tip lands there and leaves at that piece's fold, f = -0.2866, h0 = 0.0036."""
    d = A.detachment(4.0, 5.3, 3.0, s4w53)
    assert d.success and d.found and d.kind == "fold"
    assert d.f_det == pytest.approx(-0.28665, abs=2e-4) and d.h0_det == pytest.approx(0.00359, abs=2e-4)
    assert d.kind_backbend == "fold"
    assert d.f_backbend == pytest.approx(-0.18036, abs=2e-4) and d.h0_backbend == pytest.approx(0.7208, abs=1e-3)
    assert d.f_det < d.f_backbend
    # both are f-folds of the regular solution set (psi_rim = d_u psi_rim = 0)
    assert _is_fold(4.0, 5.3, d.alpha_det, d.f_det)
    assert _is_fold(4.0, 5.3, d.alpha_backbend, d.f_backbend)
    # the landing after the back-bend jump is a regular, force-stable solution with smaller alpha
    off = [j for j in d.jumps if j["direction"] == "snap_off"]
    assert len(off) == 1
    sol = A.solve_at_force(4.0, 5.3, 3.0, off[0]["f"], [math.log(math.tan(off[0]["alpha_to"]))])[0]
    assert sol.converged and sol.alpha < d.alpha_backbend
    SF, Sh, K, p = stability_indices(4.0, 5.3, 3.0, [sol.u], [sol.f])
    assert SF[0] > 0
    # and f_det is the lowest force of any stable admissible state: nothing is left below it
    fs, hs = _stable_points(s4w53)
    assert fs.min() >= d.f_det - 1e-9


@pytest.fixture(scope="module")
def s4w10():
    return classify(trace_branches(4.0, 10.0, 3.0))


def test_sigma4_w10_backbend_is_detachment_and_continues_in_w(s4w10):
    """sigma = 4, w = 10: the tip leaves at the back-bend fold (f = -10.2150, h0 = 2.9883); that fold is the
    one followed in w from w = 6 (back-bend f = -1.12469 at alpha = 0.96813), and it keeps going up in w
    (the fold-Newton step limit no longer stops it: before, df was clipped to -0.2 per iteration)."""
    d = A.detachment(4.0, 10.0, 3.0, s4w10)
    assert d.found and d.kind == "fold" and d.f_det == d.f_backbend
    assert d.f_det == pytest.approx(-10.21496, abs=1e-4) and d.h0_det == pytest.approx(2.98831, abs=1e-3)
    ws = np.linspace(6.0, 10.0, 9)
    c = A.fold_continuation(4.0, 3.0, ws, math.log(math.tan(0.968134)), -1.124688)
    assert len(c) == ws.size
    assert c[-1]["f"] == pytest.approx(d.f_det, abs=1e-6) and c[-1]["h0"] == pytest.approx(d.h0_det, abs=1e-5)
    assert np.all(np.diff([p["f"] for p in c]) < 0)
    up = A.fold_continuation(4.0, 3.0, [10.0, 11.0, 12.5], math.log(math.tan(d.alpha_det)), d.f_det)
    assert len(up) == 3 and up[-1]["f"] < up[0]["f"]
    # the deepest stable states are at h0 > 0 (detachment below the pore rim level, as in the paper)
    assert d.h0_det > 0


def test_sigma1_below_w0_released_at_origin(w2_set):
    """sigma = 1, w = 2 < w_0 = 2.057: the back-bend jump at f = 0.1162 lands on the origin branch and the tip
    is released at f = 0 (no pull-off force)."""
    d = A.detachment(1.0, 2.0, 3.0, w2_set)
    assert d.success and not d.found and d.kind == "origin" and d.f_det == 0.0
    assert d.kind_backbend == "fold" and d.f_backbend == pytest.approx(0.11624, abs=1e-4)
    assert [j["direction"] for j in d.jumps] == ["snap_on", "snap_off"]
    h = A.hysteresis(1.0, 2.0, 3.0, w2_set)
    assert d.f_backbend == pytest.approx(h.f_spinodal_low, abs=1e-9)  # the lower spinodal
    assert d.jumps[0]["f"] == pytest.approx(h.f_spinodal_high, abs=1e-9)  # snap-on at the upper one


@pytest.fixture(scope="module")
def w2_set():
    return classify(trace_branches(1.0, 2.0, 3.0))


def test_origin_branch_enters_third_quadrant_above_w4():
    """Near the origin (c = e^-8) the origin branch has f < 0 exactly when w > 4, for every sigma (the linear
    theory gives the same root): above w = 4 it starts into the third quadrant as a maximum.  At sigma = 4
    this is where a pull-off force first appears (traced: f_det = -0.0275 at w = 4.2, -0.1048 at 4.6,
    -0.2015 at 5.0, all at the fold near the origin; released at f = 0 at w = 4), before the back-bend of the
    pushed-in state is born (w ~ 5.25, already at f < 0): at sigma = 4 the pull-off force is nonzero
    from w = 4 on."""
    from scipy.optimize import brentq
    from nanodrum.linear import LinearProblem
    for s in (1.0, 4.0):
        g = lambda w: float(A._f_of_u(s, w, 3.0, np.array([-8.0]), np.array([0.0]))[0][0])
        assert g(3.9) > 0 > g(4.1)
        assert brentq(g, 3.9, 4.1, xtol=1e-10) == pytest.approx(4.0, abs=5e-5)
        gl = lambda w: float(np.asarray(LinearProblem(s, w, 3.0).h0_f_of_logc(np.array([-12.0]))[1])[0])
        assert brentq(gl, 3.9, 4.1, xtol=1e-10) == pytest.approx(4.0, abs=1e-6)


@pytest.fixture(scope="module")
def dc4(s4w53):
    """sigma = 4 detachment curve from w = 5.3 (back-bend from the traced set) up to w = 6."""
    return A.detachment_curve(4.0, 3.0, 5.3, w_max=6.0, n_up=8, n_down=10, bset=s4w53, near_origin_step=0.1)


@pytest.mark.slow
def test_sigma4_detachment_curve_near_origin_fold_and_exchange(dc4, s4w53):
    """sigma = 4: f_det(w) follows the near-origin fold from w = 4 (where the origin branch enters the third
    quadrant) to the exchange w_x with the back-bend, then the back-bend.  At w_x both are f-folds with the
    same force (f_det continuous, located by brentq to 1e-9 in w); h0_det jumps there (near 0 -> ~0.87)."""
    dc = dc4
    assert dc.success, dc.message
    assert dc.w_third_quadrant == pytest.approx(4.0, abs=5e-5)
    assert dc.w[0] < 4.1 and -0.01 < dc.f_det[0] < 0  # the near-origin fold is born at f = 0 at w = 4
    assert 5.3 < dc.w_exchange < 6.0 and dc.exchange_mismatch < 1e-9
    assert dc.h0_exchange_back_bend - dc.h0_exchange_near_origin > 0.5
    w = np.asarray(dc.w)
    fold = np.array(dc.fold)
    assert np.all(fold[w < dc.w_exchange] == "near_origin") and np.all(fold[w > dc.w_exchange] == "back_bend")
    assert np.any(fold == "back_bend") and np.all(dc.leaves)
    assert np.all(np.diff(dc.f_det) < 0)
    # at w_x both folds solve psi_rim = d_u psi_rim = 0 at the same force
    for curve in (dc.near_origin, dc.back_bend):
        u, f, h0, ok = A._fold_at(4.0, 3.0, dc.w_exchange, curve)
        assert ok and f == pytest.approx(dc.f_exchange, abs=1e-8)
        assert _is_fold(4.0, dc.w_exchange, math.atan(math.exp(u)), f)
    # on either side the lower fold is the one kept: just below w_x the back-bend lies above the near-origin fold
    for dw, lower in ((-0.02, "near_origin"), (0.02, "back_bend")):
        fn = A._fold_at(4.0, 3.0, dc.w_exchange + dw, dc.near_origin)[1]
        fb = A._fold_at(4.0, 3.0, dc.w_exchange + dw, dc.back_bend)[1]
        assert (fn < fb) == (lower == "near_origin")
    # the protocol on the traced set at w = 5.3 (< w_x) leaves at the near-origin fold of the curve
    d = A.detachment(4.0, 5.3, 3.0, s4w53)
    assert A._fold_at(4.0, 3.0, 5.3, dc.near_origin)[1] == pytest.approx(d.f_det, abs=1e-7)
    # values found earlier by tracing and the protocol at w = 4.2, 4.6, 5.0
    for wv, fv in ((4.2, -0.0275), (4.6, -0.1048), (5.0, -0.2015)):
        assert A._fold_at(4.0, 3.0, wv, dc.near_origin)[1] == pytest.approx(fv, abs=1e-4)
    # the back-bend is born in a cusp at w ~ 5.24 already at f < 0: w_0 does not exist
    assert 5.2 < dc.w_low_end < 5.3 and dc.w_zero_status == "does_not_exist" and math.isnan(dc.w_zero)
    assert all(p["f"] < 0 for p in dc.back_bend)


@pytest.mark.slow
def test_sigma4_protocol_above_exchange_leaves_at_back_bend(dc4):
    """Above w_x (w = 5.5) the traced protocol leaves at the back-bend fold of the curve, not near the origin."""
    d = A.detachment(4.0, 5.5, 3.0, classify(trace_branches(4.0, 5.5, 3.0)))
    assert d.found and d.kind == "fold" and d.f_det == d.f_backbend
    assert A._fold_at(4.0, 3.0, 5.5, dc4.back_bend)[1] == pytest.approx(d.f_det, abs=1e-7)
    assert d.h0_det > 0.5


def test_sigma4_exchange_of_near_origin_fold_and_back_bend():
    """Cheap version of the exchange: both folds followed over w in [5.4, 5.5] from rough guesses (near-origin
    fold u = -1.71, f = -0.318; back-bend u = 0.039, f = -0.293 at w = 5.4); they cross once (f_bb - f_no
    changes sign from + to -), at w_x = 5.42874 with f = -0.32716, where both solve the fold equations."""
    ws = [5.4, 5.45, 5.5]
    no = A.fold_continuation(4.0, 3.0, ws, -1.71, -0.318)
    bb = A.fold_continuation(4.0, 3.0, ws, 0.039, -0.293)
    assert len(no) == len(bb) == 3
    d = [b["f"] - n["f"] for b, n in zip(bb, no)]
    assert d[0] > 0 > d[-1]  # below w_x the back-bend jump lands above the near-origin fold; above, not
    ex = A._exchanges(4.0, 3.0, no, bb)
    assert len(ex) == 1
    x = ex[0]
    assert x["w"] == pytest.approx(5.428742, abs=2e-6) and x["f"] == pytest.approx(-0.327162, abs=2e-6)
    assert x["mismatch"] < 1e-9
    assert _is_fold(4.0, x["w"], math.atan(math.exp(x["u_near_origin"])), x["f"])
    assert _is_fold(4.0, x["w"], math.atan(math.exp(x["u_back_bend"])), x["f"])
    assert x["h0_near_origin"] < 0.05 < 0.5 < x["h0_back_bend"]  # h0_det jumps at the exchange
