"""Adhesion physics: the paper's numbers (Sec. IV.B) and consistency checks of the branch tracer."""
import math

import numpy as np
import pytest

from nanodrum.batchshoot import shoot_batch, contact_curvature
from nanodrum.branches import trace_branches
from nanodrum.constrained import cusp_point, family_energy
from nanodrum.errors import InputError
from nanodrum.shooting import shoot
from nanodrum.stability import classify, stability_indices
from nanodrum import adhesion as A


@pytest.fixture(scope="module")
def w2():
    return classify(trace_branches(1.0, 2.0, 3.0))


@pytest.fixture(scope="module")
def w20():
    return classify(trace_branches(1.0, 20.0, 3.0))


def test_batch_shooting_matches_dop853():
    for alpha, f, w in [(0.3, 0.5, 2.0), (0.9, 0.2, 2.0)]:
        r = shoot(alpha, f, 1.0, w, 3.0)
        u = math.log(math.tan(alpha))
        b = shoot_batch(np.array([u]), contact_curvature(np.array([u]), w), f, 1.0, 3.0)
        if r.reached_rim:
            assert b.reached[0]
            assert abs(b.psi_rim[0] - r.psi_rim) < 1e-7
            assert abs(b.h0[0] - (0.5 * math.tan(alpha) ** 2 - r.z_contact)) < 1e-7


def test_hysteresis_w2(w2):
    h = A.hysteresis(1.0, 2.0, 3.0, w2)
    assert h.present and h.success
    assert round(h.f_transition, 3) == 0.414  # paper: 0.414
    # paper: "approx. 1 kappa"; ours 0.867 kappa (0.276 pi kappa)
    assert h.barrier_transition_kappa == pytest.approx(0.867, abs=0.01)
    assert h.f_spinodal_low < h.f_transition < h.f_spinodal_high
    br = A._origin_branch(w2)
    r = A.barrier_at(1.0, 2.0, 3.0, br, 0.5)
    drop = 1 - r["barrier_from_small_h0"] / h.barrier_transition
    # paper: "decreased by about 20 %"; ours: 30 % from the metastable (small h0) minimum
    assert drop == pytest.approx(0.30, abs=0.02)


def test_stability_agrees_with_spring_constant_sign_w2(w2):
    br = A._origin_branch(w2)
    st, K = br.labels["stable_force"], br.labels["K"]
    folds = [fo.index for fo in br.folds if fo.kind == "f"]
    far = np.ones(br.u.size, bool)
    for x in folds:
        far &= np.abs(np.arange(br.u.size) - x) > 1.5
    assert np.all(st[far] == (K[far] > 0))
    # every force-stable solution of every branch has K > 0 (stable => stiff)
    for b in w2.branches:
        s = b.labels["stable_force"]
        assert np.all(b.labels["K"][s] > 0)


def test_force_is_energy_derivative_along_branch(w2):
    br = A._origin_branch(w2)
    i = int(np.argmin(np.abs(br.h0 - 0.3)))
    dEdh = np.gradient(br.energy, br.h0)
    assert dEdh[i] == pytest.approx(br.f[i], rel=2e-3)  # FD along the sampled branch
    # 5 digits: centred difference with solutions at f +- d
    sa = A.solve_at_force(1.0, 2.0, 3.0, br.f[i] - 1e-3, [br.u[i]])[0]
    sb = A.solve_at_force(1.0, 2.0, 3.0, br.f[i] + 1e-3, [br.u[i]])[0]
    assert (sb.energy - sa.energy) / (sb.h0 - sa.h0) == pytest.approx(br.f[i], rel=1e-5)


def test_contact_curvature_and_stationarity(w2):
    """At a regular solution the curvature condition holds and dE^F/du of the constrained family vanishes;
    away from it dE^F/du = c^2 sqrt(1+c^2) (dk^2 - w)."""
    br = A._origin_branch(w2)
    i = int(np.argmin(np.abs(br.h0 - 1.0)))
    u0, f0 = br.u[i], br.f[i]
    c = math.exp(u0)
    assert br.k[i] == pytest.approx((1 + c * c) ** -1.5 - math.sqrt(2.0), abs=1e-14)
    SF, Sh, K, p = stability_indices(1.0, 2.0, 3.0, [u0], [f0])
    for du in (0.0, 0.05):
        # constrained family at fixed f: k(u) from psi_rim = 0 by Newton in k
        uu = np.array([u0 - 1e-4 + du, u0 + 1e-4 + du])
        k = np.full(2, br.k[i])
        for _ in range(30):
            g = shoot_batch(np.r_[uu, uu], np.r_[k, k + 1e-7], f0, 1.0, 3.0).psi_rim
            k -= g[:2] / ((g[2:] - g[:2]) / 1e-7)
        E, _, res = family_energy(1.0, 2.0, 3.0, uu, k, f0)
        dE = (E[1] - E[0]) / 2e-4
        cc = math.exp(u0 + du)
        dk = (1 + cc * cc) ** -1.5 - k.mean()
        pred = cc * cc * math.sqrt(1 + cc * cc) * (dk * dk - 2.0)
        assert dE == pytest.approx(pred, abs=1e-4 * max(1.0, abs(pred)))
        if du == 0.0:
            assert abs(dE) < 1e-4


def test_w20_detachment_and_cusp_exchanges(w20):
    d = A.detachment(1.0, 20.0, 3.0, w20)
    assert d.found and d.kind == "fold"
    assert round(d.f_det) == -49 and round(d.h0_det, 1) == 3.6  # paper: -49, 3.6
    # max/min exchanges with the cusp branch: sign changes of d psi_rim/dk along the branches
    ex = []
    for b in w20.branches:
        SF, Sh, K, p = stability_indices(1.0, 20.0, 3.0, b.u, b.f)
        Gk = p["G_k"]
        for j in np.flatnonzero(Gk[:-1] * Gk[1:] < 0):
            ex.append((b.f[j], b.h0[j], b.u[j], b.k[j]))
    fs = [e[0] for e in ex]
    # paper: exchanges near f = -4.8 and (-26.4, 1.6); ours -4.7 and (-26.2, 1.58) (nearest branch points)
    assert any(abs(x + 4.7) < 0.15 for x in fs)
    e26 = [e for e in ex if abs(e[0] + 26.3) < 0.4]
    assert e26 and abs(e26[0][1] - 1.6) < 0.05
    # the cusp branch does not depend on w: the w=20 crossing lies on the cusp computed without w
    f, h, u, k = e26[0]
    uu, kk, hh, ok = cusp_point(1.0, 3.0, f, u, k)
    assert ok and abs(uu - u) < 0.02 and abs(hh - h) < 0.02


def _w20_point(u):
    """Regular solution of sigma = 1, w = 20 at contact radius e^u near the f-fold at f = -2.5125:
    (f, h0, S_F, D_uG, G_k, G_u, K)."""
    u = np.atleast_1d(np.asarray(u, float))
    f, h, res = A._f_of_u(1.0, 20.0, 3.0, u, np.full(u.size, -2.5126))
    assert np.all(res < 1e-11)
    SF, Sh, K, p = stability_indices(1.0, 20.0, 3.0, u, f)
    c = np.exp(u)
    DuG = p["G_u"] - 3 * c * c * (1 + c * c) ** -2.5 * p["G_k"]
    return f, h, SF, DuG, p["G_k"], p["G_u"], K


def _root(fun, a, b, n=26):
    fa = fun(a)
    for _ in range(n):
        m = 0.5 * (a + b)
        fm = fun(m)
        if fa * fm <= 0:
            b = m
        else:
            a, fa = m, fm
    return 0.5 * (a + b)


def _w20_sliver():
    """(u_fold, u_cusp): the f-fold (D_uG = 0) and the crossing with the cusp branch (G_k = 0) near f = -2.5125."""
    u_fold = _root(lambda x: _w20_point(x)[3][0], -0.2610, -0.2617)
    u_cusp = _root(lambda x: _w20_point(x)[4][0], -0.2610, -0.2620)
    return u_fold, u_cusp


def test_w20_fold_and_cusp_crossing_bound_a_stable_sliver():
    """sigma = 1, w = 20, origin branch: the f-fold at f = -2.512519 (a maximum of f along the branch) and the
    crossing with the cusp branch (d psi_rim/dk = 0) are distinct points, 1.8e-4 apart in u = ln c
    (h0 -4.30848 vs -4.31535, f -2.5125183 vs -2.5125512).  S_F = D_uG/G_k changes sign through 0 at the
    fold and through infinity at the crossing, so between them (and only there, locally) the solutions are force-stable minima: a sliver of
    width 3.3e-5 in f.  This is the 'label kink' seen on sampled branches: a branch point may fall into it.
    Outside it both sides are maxima (the paper's max-max back-bend near the end of the branch)."""
    u_fold, u_cusp = _w20_sliver()
    assert u_fold == pytest.approx(-0.2613387, abs=2e-6) and u_cusp == pytest.approx(-0.2615204, abs=2e-6)
    assert u_fold - u_cusp > 1.5e-4
    f, h, SF, DuG, Gk, Gu, K = _w20_point([u_fold + 5e-5, 0.5 * (u_fold + u_cusp), u_cusp - 5e-5])
    assert SF[0] < 0 and SF[1] > 0 and SF[2] < 0
    assert K[1] > 0  # stable => df/dh0 > 0 along the branch
    ff, hf = _w20_point(u_fold)[:2]
    fc, hc = _w20_point(u_cusp)[:2]
    assert ff[0] == pytest.approx(-2.5125183, abs=1e-6) and hf[0] == pytest.approx(-4.30848, abs=1e-4)
    assert hc[0] == pytest.approx(-4.31535, abs=1e-4) and 0 < ff[0] - fc[0] < 1e-4  # 3.3e-5
    # the crossing lies on the cusp branch, which is computed without w
    k_c = (1 + math.exp(2 * u_cusp)) ** -1.5 - math.sqrt(20.0)
    uu, kk, hh, ok = cusp_point(1.0, 3.0, float(fc[0]), u_cusp + 1e-3, k_c + 1e-3)
    assert ok and abs(uu - u_cusp) < 1e-5 and abs(hh - hc[0]) < 1e-4


def test_w20_pulled_up_stable_window(w20):
    """The locally stable pulled-up (h0 < 0) solutions of the origin branch: the window near f = -5 and the
    sliver between the fold at f = -2.5125 and the cusp crossing (test above); nothing else."""
    br = A._origin_branch(w20)
    st = br.labels["stable_force"] & (br.h0 < 0)
    assert st.any()
    u_fold, u_cusp = _w20_sliver()
    in_sliver = (br.u <= u_fold) & (br.u >= u_cusp) & (np.abs(br.f + 2.5125) < 1e-3)
    window = (br.f < -4.6) & (br.f > -5.1)
    assert np.all(window[st] | in_sliver[st])
    assert np.any(st & window)


@pytest.mark.slow
def test_threshold_sigma_1_16():
    """Independent check (collocation, NonlinearProblem.curve_h0 on h0 = 1.2..1.8 step 0.01, K = df/dh0 by
    centred differences): min K = +0.00753 at w = 0.145, -0.00211 at w = 0.150 -> w_thr = 0.1489."""
    t = A.threshold_adhesion(1.0 / 16, 3.0)
    # paper: 0.22; ours 0.149 with the same definition as for sigma = 1
    assert t.success and t.w_thr == pytest.approx(0.149, abs=0.005)


def test_threshold_sigma1():
    """w_thr = smallest w with df/dh0 = 0 somewhere on the origin branch (vertical tangent; beyond it the
    S-shaped loop).  Independent check with the collocation solver (NonlinearProblem(1, w, 3).curve_h0 on
    h0 = 1.0..1.3 step 0.01, K by centred differences): min K = +0.00929 (w = 1.185), +0.00358 (1.190),
    -0.00214 (1.195) -> w_thr = 1.1931, vs 1.19326 here.  The paper's 1.25 is not reproduced; its text
    ("shortly beyond w = 1") agrees with ours.  The fold followed down in w (detachment_curve) also
    dies between w = 1.169 and 1.220."""
    t = A.threshold_adhesion(1.0, 3.0)
    assert t.success
    # paper: 1.25 and "shortly beyond w = 1"; ours 1.193 (vertical tangent, df/dh0 = 0)
    assert t.w_thr == pytest.approx(1.193, abs=0.005)


def test_instrument_limits():
    # constructed S-curve f = h^3 - h: K = 3h^2 - 1 = -k_c at h = +-sqrt((1 - k_c)/3)
    h = np.linspace(-1.5, 1.5, 3001)
    f = h**3 - h
    for kc in (0.1, 0.5):
        jumps = A.instrument_jumps(h, f, kc)
        hs = sorted(j.h0_from for j in jumps)
        x = math.sqrt((1 - kc) / 3)
        assert hs == pytest.approx([-x, x], abs=1e-4)
    # k_c -> 0: the force-ensemble spinodals (f-extrema at h = +-1/sqrt3)
    jumps = A.instrument_jumps(h, f, 1e-6)
    assert sorted(j.h0_from for j in jumps) == pytest.approx([-1 / math.sqrt(3), 1 / math.sqrt(3)], abs=1e-3)
    # stiff cantilever on a monotone curve: no jump
    assert A.instrument_jumps(h, f, 5.0) == []
    with pytest.raises(InputError, match="k_c"):
        A.instrument_jumps(h, f, -1.0)


def test_bad_input():
    with pytest.raises(InputError, match="pore"):
        trace_branches(1.0, 2.0, 0.5)
    with pytest.raises(InputError, match="w"):
        trace_branches(1.0, -2.0, 3.0)


# ----------------------------------------------------------------------------- branch splitting
def test_branch_splitting_point():
    """Branch splitting (paper: "around w = 15.3"): ours w_s = 15.28137 (sigma = 1, R_pore = 3).

    Definition: the saddle of psi_rim(u, f; w) in the (u, f) plane (psi_rim = d_u psi_rim = d_f psi_rim = 0),
    where two branches touch in one profile.  Precision: Newton to 1e-10; dt = 0.025 instead of 0.05
    moves w_s by 2.6e-7.  Evidence that it is the paper's point: the energy difference of the two
    solutions at the (f, h0) intersection of the hysteresis branch and the overhang branch,
    from traced branches, is -0.0964 (w = 15.0), -0.0452 (15.1), -0.0231 (15.2) pi kappa -> 0 at w_s.
    """
    s = A.splitting_point(1.0, 3.0, 0.24, -8.4, 15.3)
    assert s.success, s.message
    assert s.w_split == pytest.approx(15.28137, abs=2e-5)
    assert s.hessian_det < 0  # a saddle: two crossing branches
    assert s.f == pytest.approx(-8.9278, abs=1e-3) and s.h0 == pytest.approx(-0.2099, abs=1e-3)


def _branch_features(bs):
    out = []
    for b in bs.branches:
        ov = b.max_abs_psi > 0.5 * math.pi
        ffolds = [fo.f for fo in b.folds if fo.kind == "f"]
        out.append({"origin": b.connects_to_origin, "wide_loop": bool(ffolds) and min(ffolds) < -30,
                    "q1_overhang": bool(np.any(ov & (b.f > 1) & (b.h0 > 1))),
                    "q3_overhang": bool(np.any(ov & (b.f < 0) & (b.h0 < -3))), "f_min": float(b.f.min())})
    return out


def test_branch_connectivity_across_splitting():
    """w = 15.0: the hysteresis loop (f-fold near -34.6) belongs to the origin branch, and the first- and
    third-quadrant overhang branches are one branch.  w = 15.5: the origin branch ends in the
    third-quadrant overhang branch (never below f = -10), the wide loop (fold near -36) joins the
    first-quadrant overhang branch."""
    below = _branch_features(trace_branches(1.0, 15.0, 3.0, f_min=-40.0, f_max=12.0))
    o = [b for b in below if b["origin"]]
    assert len(o) == 1 and o[0]["wide_loop"] and not o[0]["q3_overhang"]
    assert any(b["q1_overhang"] and b["q3_overhang"] and not b["origin"] for b in below)
    above = _branch_features(trace_branches(1.0, 15.5, 3.0, f_min=-40.0, f_max=12.0))
    o = [b for b in above if b["origin"]]
    assert len(o) == 1 and not o[0]["wide_loop"] and o[0]["q3_overhang"] and o[0]["f_min"] > -10
    assert any(b["wide_loop"] and b["q1_overhang"] and not b["origin"] for b in above)


# ----------------------------------------------------------------------------- detachment force against w
def test_detachment_fold_followed_in_w_matches_trace(w20):
    """The detachment fold of w = 3 (seed from a trace: alpha = 1.10511, f = -2.07689) followed in w reaches
    the w = 20 detachment of the full trace; f_det decreases with w; f_det/w tends to -sqrt(1 + R_pore^2)."""
    ws = np.geomspace(3.0, 20.0, 12)
    c = A.fold_continuation(1.0, 3.0, ws, math.log(math.tan(1.10511)), -2.07689)
    assert len(c) == ws.size
    assert c[0]["f"] == pytest.approx(-2.076894, abs=1e-5)
    d = A.detachment(1.0, 20.0, 3.0, w20)
    assert c[-1]["f"] == pytest.approx(d.f_det, abs=1e-6) and c[-1]["h0"] == pytest.approx(d.h0_det, abs=1e-6)
    f = np.array([p["f"] for p in c])
    assert np.all(np.diff(f) < 0)
    r = f / ws
    assert np.all(np.diff(r) < 0) and r[-1] > -math.sqrt(10.0)


@pytest.mark.slow
def test_detachment_curves_four_sigma():
    """f_det(w) for sigma in {1/16, 1/4, 1, 4} (R_pore = 3): the back-bend fold followed up to w = 400.

    Decreasing beyond the threshold; f_det/w at w = 400 is -3.04 (sigma <= 1) and -3.005 (sigma = 4); a fit
    L + a w^-1/2 + b/w over w > 50 gives L = -3.1616 (sigma = 1/16) and -3.1632 (sigma = 1), i.e. the
    geometric limit -sqrt(1 + R_pore^2) = -3.1623 independent of sigma; the approach is slower at larger
    sigma.  w_0 (f_det = 0) grows with sigma.  sigma = 4: the back-bend fold is born (w ~ 5.3) already
    at f < 0, so it never crosses f = 0 (w_0 of the back-bend does not exist there; below ~5.4 the tip
    leaves at a second fold near the origin instead, see tests/adhesion/test_detachment.py).
    """
    starts = {1 / 16: 0.6, 0.25: 1.2, 1.0: 3.0, 4.0: 10.0}
    w0s, ratios, dcs = {}, {}, {}
    for s, ws in starts.items():
        dcs[s] = dc = A.detachment_curve(s, 3.0, ws, w_max=400.0, n_up=40, n_down=30)
        assert dc.success, dc.message
        assert np.all(np.diff(dc.f_det) < 0)
        assert -3.06 < dc.large_w_ratio < -2.99
        w0s[s] = dc.w_zero
        ratios[s] = dc.large_w_ratio
    assert w0s[1 / 16] < w0s[0.25] < w0s[1.0]
    assert math.isnan(w0s[4.0])
    assert ratios[1 / 16] < ratios[1.0] < ratios[4.0]  # slower approach to the limit at larger sigma
    dc4 = dcs[4.0]
    assert dc4.f_det[0] < 0 and 5.2 < dc4.w_low_end < 5.5
    # sigma = 4: near-origin fold from w = 4 to the exchange with the back-bend (w_x = 5.4287), then back-bend
    assert dc4.fold[0] == "near_origin" and dc4.fold[-1] == "back_bend" and dc4.w[0] < 4.1
    assert dc4.w_exchange == pytest.approx(5.428742, abs=2e-6) and dc4.w_zero_status == "does_not_exist"
    for s in (1 / 16, 0.25, 1.0):
        assert set(dcs[s].fold) == {"back_bend"} and dcs[s].w_zero_status == "found"


# ----------------------------------------------------------------------------- labels with known answers
def test_self_intersection_known_answers():
    from nanodrum.stability import self_intersects
    # a loop: the last segment crosses the first
    assert self_intersects([0, 2, 2, 1, 1], [0, 0, 1, 1, -1])
    # an overhang (rho goes back) without crossing, and a straight line
    assert not self_intersects([1, 2, 2.2, 2.0, 1.5, 1.6, 3.0], [0, 0.2, 0.5, 0.8, 1.0, 1.3, 1.4])
    assert not self_intersects(np.linspace(0, 1, 50), np.linspace(0, 2, 50))
    # a closed-ish spiral that touches only adjacent segments
    t = np.linspace(0, 1.8 * math.pi, 200)
    assert not self_intersects((1 + t) * np.cos(t), (1 + t) * np.sin(t))
    t = np.linspace(0, 4 * math.pi, 400)
    assert self_intersects(np.cos(t) + 0.1 * t, np.sin(2 * t))  # figure-eight-like curve


def test_indentation_labels_w2(w2):
    """w = 2: the origin branch is single-valued in h0, so in the indentation ensemble every solution is a
    minimum, while in the force ensemble the piece between the spinodals is not; on every branch S_h
    changes sign only at h0-folds (and there on an overhang branch)."""
    br = A._origin_branch(w2)
    assert br.labels["stable_indentation"].all()
    assert not br.labels["stable_force"].all()
    assert not any(fo.kind == "h0" for fo in br.folds)
    n_changes = 0
    for b in w2.branches:
        Sh = b.labels["S_h"]
        ch = np.flatnonzero(np.sign(Sh[:-1]) != np.sign(Sh[1:]))
        hf = np.array([fo.index for fo in b.folds if fo.kind == "h0"])
        for j in ch:
            assert hf.size and np.min(np.abs(hf - (j + 0.5))) < 1.5
        n_changes += ch.size
    assert n_changes >= 1


def test_admissibility_flags_w2(w2):
    """Every point flagged inadmissible either enters the tip or has a self-intersecting profile."""
    from nanodrum.stability import self_intersects, PENETRATION_TOL
    for b in w2.branches:
        bad = np.flatnonzero(~b.labels["admissible"])
        if bad.size == 0:
            continue
        pen = b.tip_penetration[bad] > PENETRATION_TOL
        sh = shoot_batch(b.u[bad], b.k[bad], b.f[bad], 1.0, 3.0, profiles=True)
        for j in range(bad.size):
            r, z, _ = sh.profiles[j]
            assert pen[j] or self_intersects(r, z)
    assert all(b.labels["admissible"].all() for b in w2.branches if b.connects_to_origin)


def test_rim_crossing_switch_end_is_a_tangential_touch_of_the_pore_radius(w2):
    """A branch end labelled 'rim_crossing_switch' is where the overhanging profile touches rho = R_pore
    tangentially before its end (beyond it the first crossing of the pore radius switches and psi_rim jumps):
    the profile there has an interior maximum of rho at R_pore with psi = -pi/2.  (sigma = 1, w = 2: the
    overhang branch ends there at f = 9.88; rho_max = 2.99992, psi = -1.5741.)"""
    ends = [(b, i) for b in w2.branches for side, i in ((0, 0), (1, -1)) if b.ends[side] == "rim_crossing_switch"]
    assert ends
    for b, i in ends:
        sb = shoot_batch(b.u[[i]], b.k[[i]], b.f[[i]], 1.0, 3.0, profiles=True)
        r, z, psi = sb.profiles[0]
        inner = np.arange(1, r.size - 3)
        lm = inner[(r[inner] >= r[inner - 1]) & (r[inner] >= r[inner + 1])]
        assert lm.size >= 1
        j = lm[np.argmax(r[lm])]
        assert abs(r[j] - 3.0) < 2e-3 and abs(abs(psi[j]) - math.pi / 2) < 0.02
