"""Adhesion observables: hysteresis, barrier, detachment, threshold adhesion, instrument jumps.

Scope (scaled units of the paper; energies in πκ unless stated):

* :func:`solve_at_force` — regular solutions at one f̃ near given contact radii (Newton in u = ln c).
* :func:`hysteresis` — on the branch connected to the origin: the two f̃-folds (spinodals), the
  equal-energy transition force (Ẽ^F equal on the two stable pieces) and the barrier
  Ẽ^F(unstable) − Ẽ^F(stable) at any force between the spinodals, in πκ, κ and k_BT.
* :func:`detachment` — f̃_det by the quasi-static push-and-pull protocol (force ensemble): the tip
  approaches from the origin, jumps at spinodals to the lowest-Ẽ^F stable state on the jump side,
  is pushed to the top of the traced force range and pulled back along the stable piece it is on;
  it leaves the membrane where no stable contact state is left (with the indentation there).  The
  first jump on retraction is reported too (the back-bend fold, the paper's "leftmost point of the
  back-bend").
* :func:`fold_continuation` — an f̃-fold followed in w̃ (Newton on ψ_rim = 0, dψ_rim/du = 0 along the
  curvature condition).  :func:`detachment_curve` — f̃_det(w̃) by the protocol: the back-bend fold
  and, above :func:`w_third_quadrant` (w̃ = 4, where the origin branch starts into f̃ < 0), the
  near-origin fold of the origin branch; the tip leaves at the lower of the two, the exchange
  w̃_x (σ̃ = 4: 5.4287) is located by brentq to 1e-9 in w̃.
* :func:`threshold_adhesion` — w̃_thr: the smallest w̃ at which the origin branch has a vertical
  tangent, df̃/dh̃0 = 0 (two f̃-folds born in a cusp); computed as the root in w̃ of
  min_u df̃/du along the origin branch (u = ln c is monotone along it there).
* :func:`w_zero` — w̃_0: the adhesion at which the back-bend touches f̃ = 0 (f̃_det(w̃_0) = 0).
* :func:`instrument_jumps` — a cantilever of stiffness k̃_c drives its base Z̃ = h̃0 + f̃/k̃_c;
  the tip jumps where dZ̃/ds = 0 along the branch, i.e. where df̃/dh̃0 = −k̃_c.  k̃_c → 0 gives the
  force-ensemble spinodals, k̃_c → ∞ the indentation-ensemble folds.  k̃_c = k_c R_tip²/(πκ).
"""

from __future__ import annotations

from dataclasses import dataclass, field, asdict
import math

import numpy as np
from scipy import optimize

from .batchshoot import shoot_batch, contact_curvature, DEFAULT_DT
from .branches import trace_branches, F_SCALE
from .errors import InputError, check_finite, check_nonnegative, check_positive
from .shape import bound_energy
from .stability import classify, stability_indices

__all__ = ["ForceSolution", "solve_at_force", "Hysteresis", "hysteresis", "Detachment", "detachment",
           "fold_continuation", "Threshold", "threshold_adhesion", "w_zero", "InstrumentJump",
           "instrument_jumps", "KAPPA_KT_DEFAULT", "Splitting", "splitting_point", "DetachmentCurve", "detachment_curve",
           "w_third_quadrant", "near_origin_fold_seed", "detachment_at"]

KAPPA_KT_DEFAULT = 20.0  # κ in k_BT for the k_BT column ("typical bilayer", paper Sec. IV.B)


def _record_dict(obj):
    d = asdict(obj)
    for k, v in d.items():
        if isinstance(v, (np.floating,)):
            d[k] = float(v)
        elif isinstance(v, np.bool_):
            d[k] = bool(v)
    return d


@dataclass
class ForceSolution:
    f: float
    u: float
    alpha: float
    h0: float
    energy: float  # Ẽ^h
    energy_force: float  # Ẽ^F
    residual: float
    converged: bool

    def to_dict(self):
        return _record_dict(self)


def solve_at_force(sigma, w, pore, f, u_guess, tol=1e-12, maxit=20, dt=DEFAULT_DT):
    """Regular solutions at force f̃ by Newton in u from each guess (vectorised)."""
    u = np.atleast_1d(np.asarray(u_guess, float)).copy()
    f = float(f)
    conv = np.zeros(u.size, bool)
    d = 1e-7
    for _ in range(maxit):
        uu = np.concatenate([u, u + d])
        b = shoot_batch(uu, contact_curvature(uu, w), f, sigma, pore, dt=dt)
        g0, g1 = b.psi_rim[:u.size], b.psi_rim[u.size:]
        conv = np.abs(g0) < tol
        if conv.all() or not np.isfinite(g0).any():
            break
        der = (g1 - g0) / d
        step = np.where(np.isfinite(der) & (der != 0) & ~conv, -g0 / np.where(der != 0, der, 1.0), 0.0)
        u = u + np.clip(np.nan_to_num(step), -0.3, 0.3)
    b = shoot_batch(u, contact_curvature(u, w), f, sigma, pore, dt=dt)
    out = []
    for i in range(u.size):
        c = math.exp(u[i])
        E = b.energy_free[i] + bound_energy(c, sigma, w) - sigma * c * c
        out.append(ForceSolution(f, float(u[i]), math.atan(c), float(b.h0[i]), float(E), float(E - f * b.h0[i]),
                                 float(abs(b.psi_rim[i])), bool(abs(b.psi_rim[i]) < 1e3 * tol)))
    return out


# ----------------------------------------------------------------------------- hysteresis
@dataclass
class Hysteresis:
    sigma: float
    w: float
    pore: float
    present: bool
    f_spinodal_low: float
    h0_spinodal_low: float
    f_spinodal_high: float
    h0_spinodal_high: float
    f_transition: float
    h0_transition_small: float
    h0_transition_large: float
    barrier_transition: float  # πκ units
    barrier_transition_kappa: float
    barrier_transition_kT: float
    kappa_kT: float
    success: bool
    message: str

    def to_dict(self):
        return _record_dict(self)


def _origin_branch(bset):
    cands = [b for b in bset.branches if b.connects_to_origin]
    return max(cands, key=lambda b: b.u.size) if cands else None


def _pieces_at(br, f):
    """Interpolated u of every crossing of the branch with force f (ordered along the branch)."""
    out = []
    for i in range(br.f.size - 1):
        a, b = br.f[i] - f, br.f[i + 1] - f
        if a == 0:
            out.append((i, br.u[i]))
        elif a * b < 0:
            t = a / (a - b)
            out.append((i, br.u[i] + t * (br.u[i + 1] - br.u[i])))
    return out


def barrier_at(sigma, w, pore, br, f):
    """Three solutions on the origin branch at f (stable, unstable, stable); barriers from each minimum."""
    pcs = _pieces_at(br, f)
    if len(pcs) < 3:
        return None
    sols = solve_at_force(sigma, w, pore, f, [p[1] for p in pcs])
    sols = sorted([s for s in sols if s.converged], key=lambda s: s.h0)
    # distinct solutions only
    uniq = []
    for s in sols:
        if not uniq or abs(s.u - uniq[-1].u) > 1e-6:
            uniq.append(s)
    if len(uniq) != 3:
        return None
    sols = uniq
    e = [s.energy_force for s in sols]
    return {"f": f, "solutions": [s.to_dict() for s in sols],
            "barrier_from_small_h0": e[1] - e[0], "barrier_from_large_h0": e[1] - e[2],
            "converged": all(s.converged for s in sols)}


def hysteresis(sigma, w, pore, bset=None, kappa_kT=KAPPA_KT_DEFAULT):
    """Spinodals, equal-energy transition and barrier on the origin branch (see module doc)."""
    if bset is None:
        bset = trace_branches(sigma, w, pore)
    br = _origin_branch(bset)
    nan = math.nan
    if br is None:
        return Hysteresis(sigma, w, pore, False, *([nan] * 10), kappa_kT, False, "no branch connected to the origin")
    ff = sorted([fo for fo in br.folds if fo.kind == "f"], key=lambda fo: fo.index)
    if len(ff) < 2:
        return Hysteresis(sigma, w, pore, False, *([nan] * 10), kappa_kT, True,
                          f"no hysteresis: {len(ff)} f-fold(s) on the origin branch")
    hi, lo = ff[0], ff[1]  # along the branch from the origin: upper spinodal first
    if hi.f < lo.f:
        hi, lo = lo, hi

    def dE(f):
        r = barrier_at(sigma, w, pore, br, f)
        return r["barrier_from_small_h0"] - r["barrier_from_large_h0"]

    eps = 0.1 * (hi.f - lo.f)
    try:
        ft = optimize.brentq(dE, lo.f + eps, hi.f - eps, xtol=1e-10)
    except ValueError as exc:
        return Hysteresis(sigma, w, pore, True, lo.f, lo.h0, hi.f, hi.h0, nan, nan, nan, nan, nan, nan, kappa_kT,
                          False, f"equal-energy transition not bracketed: {exc}")
    r = barrier_at(sigma, w, pore, br, ft)
    bar = 0.5 * (r["barrier_from_small_h0"] + r["barrier_from_large_h0"])
    s = r["solutions"]
    return Hysteresis(sigma, w, pore, True, lo.f, lo.h0, hi.f, hi.h0, ft, s[0]["h0"], s[2]["h0"], bar,
                      math.pi * bar, math.pi * bar * kappa_kT, kappa_kT, bool(r["converged"]),
                      "spinodals from refined f-folds; transition where the two minima have equal E^F")


# ----------------------------------------------------------------------------- detachment
@dataclass
class Detachment:
    """Result of the quasi-static push-and-pull protocol of :func:`detachment` (force ensemble).

    ``f_det``/``h0_det``/``alpha_det``: where the pulled tip leaves the membrane (no stable contact
    state left at that force); ``kind``: "fold" (a spinodal), "boundary" (end of a stable piece
    without a fold: a cusp-branch exchange or an admissibility limit, located to the branch point
    spacing) or "origin" (the tip is released continuously at f̃ = 0: no pull-off force).
    ``f_backbend``/``h0_backbend``: the first jump on retraction, the leftmost point of the
    back-bend of the pushed-in state (the paper's f̃_det of Fig. 9; equal to ``f_det`` when that
    jump already detaches the tip).  ``jumps``: every jump of the protocol (direction, from, to).
    """

    sigma: float
    w: float
    pore: float
    found: bool  # the tip leaves at a fold or boundary (False: released at the origin, or failure)
    f_det: float
    h0_det: float
    alpha_det: float
    kind: str
    branch_index: int
    success: bool
    message: str
    f_backbend: float = math.nan
    h0_backbend: float = math.nan
    alpha_backbend: float = math.nan
    kind_backbend: str = ""
    jumps: list = field(default_factory=list)

    def to_dict(self):
        return _record_dict(self)


def _stable_pieces(bset):
    """Maximal runs of force-stable, admissible points: list of (branch index, i0, i1)."""
    out = []
    for ib, br in enumerate(bset.branches):
        st = np.asarray(br.labels["stable_force"] & br.labels["admissible"], bool)
        i = 0
        while i < st.size:
            if st[i]:
                j = i
                while j + 1 < st.size and st[j + 1]:
                    j += 1
                if j > i:
                    out.append((ib, i, j))
                i = j + 1
            else:
                i += 1
    return out


def _piece_end(bset, piece, direction):
    """End of a stable piece in the direction of f̃ (+1 up, −1 down): dict(f, h0, alpha, kind, index)."""
    ib, i0, i1 = piece
    br = bset.branches[ib]
    e = i1 if direction * (br.f[i1] - br.f[i0]) >= 0 else i0
    for fo in br.folds:
        if fo.kind == "f" and abs(fo.index - (e - 0.5 if e == i0 else e + 0.5)) < 1.0:
            return {"f": fo.f, "h0": fo.h0, "alpha": fo.alpha, "kind": "fold", "index": fo.index}
    if e in (0, br.u.size - 1):
        reason = br.ends[0] if e == 0 else br.ends[1]
        kind = "origin" if reason == "origin" else "branch_end:" + reason
    else:
        kind = "boundary"
    return {"f": float(br.f[e]), "h0": float(br.h0[e]), "alpha": float(br.alpha[e]), "kind": kind, "index": e}


def _landing(sigma, w, pore, bset, pieces, current, f, alpha, direction):
    """The stable state at force f with the lowest Ẽ^F among those on the jump side (−1: smaller α)."""
    best = None
    for pc in pieces:
        if pc == current:
            continue
        ib, i0, i1 = pc
        br = bset.branches[ib]
        fs = br.f[i0:i1 + 1]
        for j in np.flatnonzero((fs[:-1] - f) * (fs[1:] - f) <= 0):
            if fs[j] == fs[j + 1]:
                continue
            t = (f - fs[j]) / (fs[j + 1] - fs[j])
            uj = br.u[i0 + j] + t * (br.u[i0 + j + 1] - br.u[i0 + j])
            sol = solve_at_force(sigma, w, pore, f, [uj])[0]
            if not sol.converged:
                continue
            if direction * (sol.alpha - alpha) <= 1e-9:
                continue
            if best is None or sol.energy_force < best[1].energy_force:
                best = (pc, sol)
    return best


def detachment(sigma, w, pore, bset=None, max_jumps=20):
    """f̃_det by the quasi-static protocol of an experiment in the force ensemble (see :class:`Detachment`).

    Definition.  Approach: the tip touches at the origin and follows the origin branch while it is
    force-stable, to increasing f̃; where its stable piece ends (a spinodal, or at once if the
    origin branch starts as a maximum) it jumps, at that force, to the stable admissible solution
    with a larger contact angle α (the side to which it slides) that has the lowest Ẽ^F (the jump
    relaxes the energy; statics cannot say which minimum a jump reaches, the lowest one is the
    convention), and so on up to the upper force limit of the traced domain (the pushed-in state).
    Retraction: from there along the same stable piece to decreasing f̃; at the end of a piece the
    tip jumps, by the same rule, to a stable solution with a smaller α at that force, if there is
    one; where there is none the tip leaves the membrane: that force and indentation are f̃_det,
    h̃0_det.  (The earlier rule "lowest f-fold bounding any stable piece" could pick a fold of a
    branch the pulled tip never reaches.  The rule "nearest α" for the landing instead of "lowest
    Ẽ^F" lands at σ̃ = 1, w̃ = 10 on the metastable overhang branch at f̃ = 0 (α = 1.143, an
    overhang profile), whose fold at f̃ = −3.85, h̃0 = −1.17 is not the back-bend of the paper.)

    At σ̃ = 1 the retraction ends at the back-bend fold of the pushed-in branch (w̃ > w̃_0) or, for
    w̃ < w̃_0, jumps there (f̃ > 0) onto the origin branch and is released at f̃ = 0.  At σ̃ = 4 and
    w̃ ≈ 5.3 the back-bend jump (f̃ ≈ −0.18) lands on a stable piece near the origin that ends at a
    second fold (f̃ ≈ −0.29, h̃0 ≈ 0): the tip leaves there (tests/adhesion/test_detachment.py).
    """
    if bset is None:
        bset = trace_branches(sigma, w, pore)
    if not all("stable_force" in b.labels for b in bset.branches):
        classify(bset)
    nan = math.nan
    pieces = _stable_pieces(bset)
    ob = _origin_branch(bset)

    def fail(msg, jumps=()):
        return Detachment(sigma, w, pore, False, nan, nan, nan, "", -1, False, msg, jumps=list(jumps))

    if ob is None:
        return fail("no branch connected to the origin")
    iob = bset.branches.index(ob)
    io = 0 if ob.ends[0] == "origin" else ob.u.size - 1
    cur = next((pc for pc in pieces if pc[0] == iob and pc[1] <= io <= pc[2]), None)
    jumps = []
    f_at, a_at = 0.0, 0.0  # the contact point: f = 0, alpha = 0
    # approach
    for _ in range(max_jumps):
        if cur is not None:
            end = _piece_end(bset, cur, +1)
            if end["kind"] == "branch_end:f_max":
                break
            if end["kind"] == "origin":  # a stable piece leaving the origin to negative f: touch at f = 0
                f_at, a_at = 0.0, 0.0
            else:
                f_at, a_at = end["f"], end["alpha"]
        land = _landing(sigma, w, pore, bset, pieces, cur, f_at, a_at, +1)
        if land is None:
            return fail(f"approach: no stable contact state to land on at f={f_at:.6g}", jumps)
        jumps.append({"direction": "snap_on", "f": float(f_at), "alpha_from": float(a_at),
                      "alpha_to": float(land[1].alpha), "h0_to": float(land[1].h0)})
        cur = land[0]
    else:
        return fail("approach: too many jumps", jumps)
    # retraction
    first = None
    for _ in range(max_jumps):
        end = _piece_end(bset, cur, -1)
        if first is None:
            first = end
        if end["kind"] == "origin":
            return Detachment(sigma, w, pore, False, 0.0, 0.0, 0.0, "origin", cur[0], True,
                              "released at the origin (f = 0): no pull-off force; back-bend jump at "
                              f"f={first['f']:.6g}" if first["kind"] != "origin" else
                              "released at the origin (f = 0): no pull-off force, no back-bend",
                              first["f"] if first["kind"] != "origin" else nan,
                              first["h0"] if first["kind"] != "origin" else nan,
                              first["alpha"] if first["kind"] != "origin" else nan, first["kind"], jumps)
        if end["kind"].startswith("branch_end"):
            return fail(f"retraction reached the end of a traced branch ({end['kind']}) at f={end['f']:.6g}: "
                        "enlarge the domain", jumps)
        land = _landing(sigma, w, pore, bset, pieces, cur, end["f"], end["alpha"], -1)
        if land is None:
            return Detachment(sigma, w, pore, True, end["f"], end["h0"], end["alpha"], end["kind"], cur[0], True,
                              f"tip leaves at a {end['kind']} after {len(jumps)} jump(s) (push-and-pull protocol)",
                              first["f"], first["h0"], first["alpha"], first["kind"], jumps)
        jumps.append({"direction": "snap_off", "f": float(end["f"]), "alpha_from": float(end["alpha"]),
                      "h0_from": float(end["h0"]), "alpha_to": float(land[1].alpha), "h0_to": float(land[1].h0)})
        cur = land[0]
    return fail("retraction: too many jumps", jumps)


def _fold_newton(sigma, w, pore, u, f, tol=1e-10, maxit=20, d=1e-4):
    """Newton on (G, ∂_u G) = 0 in (u, f) with k = k*(u; w) (an f-fold of a regular branch)."""
    for it in range(maxit):
        U = np.array([u, u + d, u - d, u, u + d])
        Fv = np.array([f, f, f, f + d, f + d])
        g = shoot_batch(U, contact_curvature(U, w), Fv, sigma, pore).psi_rim
        if not np.all(np.isfinite(g)):
            return u, f, False
        Gu = (g[1] - g[2]) / (2 * d)
        Guu = (g[1] - 2 * g[0] + g[2]) / d**2
        Gf = (g[3] - g[0]) / d
        Guf = ((g[4] - g[3]) - (g[1] - g[0])) / d**2
        J = np.array([[Gu, Gf], [Guu, Guf]])
        r = np.array([g[0], Gu])
        try:
            step = np.linalg.solve(J, -r)
        except np.linalg.LinAlgError:
            return u, f, False
        # per component: |du| <= 0.2, |df| <= 0.2 max(1, |f|) (one scalar clip had limited df to -0.2
        # per iteration, so a first continuation step of -2.6 in f at sigma = 4 did not converge)
        lim = np.array([0.2, 0.2 * max(1.0, abs(f))])
        step = np.clip(step, -lim, lim)
        u, f = u + step[0], f + step[1]
        if abs(step[0]) < 1e-9 and abs(step[1]) < 1e-9 * max(1.0, abs(f)):
            return u, f, True
    return u, f, False


def fold_continuation(sigma, pore, w_values, u0, f0):
    """Follow one f̃-fold from (u0, f0) (a fold at w_values[0]) through w_values; stops at failure.

    Returns a list of dicts (w, f, h0, u, alpha, converged)."""
    out = []
    u, f = float(u0), float(f0)
    prev = None
    for w in w_values:
        if prev is not None and len(out) >= 2:  # linear extrapolation in w
            (w1, u1, f1), (w2, u2, f2) = prev[-2], prev[-1]
            t = (w - w2) / (w2 - w1)
            u, f = u2 + t * (u2 - u1), f2 + t * (f2 - f1)
        u, f, ok = _fold_newton(sigma, w, pore, u, f)
        if not ok or u > math.log(pore):
            break
        b = shoot_batch(np.array([u]), contact_curvature(np.array([u]), w), f, sigma, pore)
        out.append({"w": float(w), "f": float(f), "h0": float(b.h0[0]), "u": float(u),
                    "alpha": math.atan(math.exp(u)), "residual": float(abs(b.psi_rim[0])), "converged": True})
        prev = (prev or []) + [(w, u, f)]
    return out


@dataclass
class DetachmentCurve:
    """f̃_det(w̃) for one σ̃ by the push-and-pull protocol, assembled from the folds where the tip leaves.

    Per point (ascending w̃, arrays of equal length): ``fold`` names the fold where the tip leaves
    ("back_bend" or "near_origin"); ``leaves`` is False for back-bend points with f̃ > 0 below w̃_0 (the
    back-bend jump lands on the origin branch and the tip is released at f̃ = 0: no pull-off force;
    the point is kept as the paper's f̃_det curve).  Scalars: ``w_low_end`` is the lowest w̃ of the
    back-bend (it dies in the threshold cusp below); ``w_zero`` is where the back-bend crosses
    f̃ = 0, with ``w_zero_status`` ("found", "does_not_exist", "not_bracketed") and the reason in
    ``w_zero_message``; ``w_third_quadrant`` is the w̃ above which the origin branch starts into
    f̃ < 0 (a near-origin fold exists); ``w_exchange``/``f_exchange`` the adhesion and force where
    the leaving point switches between the near-origin fold and the back-bend (f̃_det continuous
    there, h̃0_det jumps from ``h0_exchange_near_origin`` to ``h0_exchange_back_bend``),
    ``exchange_bracket`` the final bracket width in w̃ and ``exchange_mismatch`` |f̃_bb − f̃_no| at
    the root.
    """

    sigma: float
    pore: float
    w: np.ndarray  # adhesion values (ascending)
    f_det: np.ndarray
    h0_det: np.ndarray
    alpha_det: np.ndarray
    w_start: float  # where the back-bend was taken from a traced branch set (detachment())
    w_low_end: float  # lowest w of the back-bend reached going down (it dies in the threshold cusp below)
    w_zero: float  # back-bend f_det(w_0) = 0 (NaN unless w_zero_status == "found")
    large_w_ratio: float  # f_det/w at the largest w followed
    limit_geometric: float  # −√(1 + R̃_pore²), the w → ∞ limit of f_det/w (see detachment_curve)
    success: bool
    message: str
    fold: list = field(default_factory=list)
    leaves: np.ndarray = field(default_factory=lambda: np.array([], bool))
    w_zero_status: str = ""
    w_zero_message: str = ""
    w_third_quadrant: float = math.nan
    w_exchange: float = math.nan
    f_exchange: float = math.nan
    h0_exchange_near_origin: float = math.nan
    h0_exchange_back_bend: float = math.nan
    exchange_bracket: float = math.nan
    exchange_mismatch: float = math.nan
    near_origin: list = field(default_factory=list)  # the near-origin fold followed in w (all points)
    back_bend: list = field(default_factory=list)  # the back-bend fold followed in w (all points)

    def to_dict(self):
        d = _record_dict(self)
        for k in ("w", "f_det", "h0_det", "alpha_det"):
            d[k] = [float(v) for v in d[k]]
        d["leaves"] = [bool(v) for v in d["leaves"]]
        return d


def w_third_quadrant(sigma, pore, u=-8.0, w_scan=(0.5, 12.0, 0.5), xtol=1e-9):
    """w̃ above which the origin branch starts into the third quadrant: root in w̃ of f̃ at c = e^u.

    Near the origin (c = e^-8) the regular solution at fixed contact radius has f̃ < 0 exactly when
    w̃ is above this root (4 for every σ̃ to 5e-5; the linear theory gives 4).  The root of the
    linear theory (scan ``w_scan``, then brentq) brackets the nonlinear one (±0.1, widened once
    to ±0.5), whose Newton in f̃ starts from the linear f̃.  Returns (w, message); NaN if no sign
    change."""
    from .linear import LinearProblem
    sigma = check_nonnegative("sigma", sigma)
    pore = check_positive("pore", pore)
    uu = np.array([float(u)])

    def g_lin(w):
        return float(np.asarray(LinearProblem(sigma, w, pore).h0_f_of_logc(uu)[1])[0])

    def g(w):
        return float(_f_of_u(sigma, w, pore, uu, np.array([g_lin(w)]))[0][0])

    ws = np.arange(w_scan[0], w_scan[1] + 1e-12, w_scan[2])
    gl = [g_lin(w) for w in ws]
    i = next((i for i in range(ws.size - 1) if gl[i] > 0 > gl[i + 1]), None)
    if i is None:
        return math.nan, f"linear f at c=e^{u:g} has no + to - sign change for w in [{ws[0]:g}, {ws[-1]:g}]"
    wl = optimize.brentq(g_lin, ws[i], ws[i + 1], xtol=xtol)
    for half in (0.1, 0.5):
        a, b = wl - half, wl + half
        ga, gb = g(a), g(b)
        if ga > 0 > gb:
            wt = optimize.brentq(g, a, b, xtol=xtol)
            return float(wt), (f"nonlinear f at c=e^{u:g} changes sign at w={wt:.8g} (linear theory: "
                               f"{wl:.8g})")
    return math.nan, f"nonlinear f at c=e^{u:g} not bracketed near the linear root w={wl:.8g}: f={ga:.3g}, {gb:.3g}"


def near_origin_fold_seed(sigma, pore, w, f_window=1.0):
    """The first f̃-fold of the origin branch counted from the origin, at w̃ (traced in |f̃| < f_window).

    For w̃ above :func:`w_third_quadrant` the origin branch starts into f̃ < 0 as a maximum and turns
    at this fold into a stable piece; returns the Fold or None (no f-fold in the window)."""
    bs = trace_branches(sigma, w, pore, f_min=-f_window, f_max=f_window)
    ob = _origin_branch(bs)
    if ob is None:
        return None
    ff = [fo for fo in ob.folds if fo.kind == "f" and fo.converged]
    if not ff:
        return None
    return min(ff, key=lambda fo: fo.index) if ob.ends[0] == "origin" else max(ff, key=lambda fo: fo.index)


def _fold_at(sigma, pore, w, curve):
    """Refine the fold of a followed curve at w (guess interpolated in w); (u, f, h0, ok)."""
    ws = np.array([p["w"] for p in curve])
    o = np.argsort(ws)
    u0 = float(np.interp(w, ws[o], np.array([p["u"] for p in curve])[o]))
    f0 = float(np.interp(w, ws[o], np.array([p["f"] for p in curve])[o]))
    u, f, ok = _fold_newton(sigma, w, pore, u0, f0)
    b = shoot_batch(np.array([u]), contact_curvature(np.array([u]), w), f, sigma, pore)
    return u, f, float(b.h0[0]), ok


def _fold_sense(sigma, w, pore, u, f, d=1e-4):
    """+1 if f̃ has a local minimum in u at the fold (−ψ_uu/ψ_f > 0), −1 for a maximum."""
    U = np.array([u, u + d, u - d, u])
    g = shoot_batch(U, contact_curvature(U, w), np.array([f, f, f, f + d]), sigma, pore).psi_rim
    return float(np.sign(-((g[1] - 2 * g[0] + g[2]) / d**2) / ((g[3] - g[0]) / d)))


def _extend(sigma, pore, curve, step, direction=-1, min_step=1e-3):
    """Continue a fold (list ordered along ``direction`` in w, −1 descending) beyond its last point
    with halving steps until the step is below ``min_step`` (the fold ends in a cusp there); a
    point whose fold sense (minimum or maximum of f̃ in u) differs from the last one is rejected
    (no jump onto the partner fold)."""
    pts = list(curve)
    if not pts:
        return pts
    sense = _fold_sense(sigma, pts[-1]["w"], pore, pts[-1]["u"], pts[-1]["f"])
    while step >= min_step:
        p = pts[-1]
        wn = p["w"] + direction * step
        if wn <= 0:
            step /= 2
            continue
        if len(pts) >= 2:  # linear extrapolation in w from the last two points
            q = pts[-2]
            t = (wn - p["w"]) / (p["w"] - q["w"])
            ug, fg = p["u"] + t * (p["u"] - q["u"]), p["f"] + t * (p["f"] - q["f"])
        else:
            ug, fg = p["u"], p["f"]
        u, f, ok = _fold_newton(sigma, wn, pore, ug, fg)
        if ok and u <= math.log(pore) and _fold_sense(sigma, wn, pore, u, f) == sense:
            b = shoot_batch(np.array([u]), contact_curvature(np.array([u]), wn), f, sigma, pore)
            pts.append({"w": float(wn), "f": float(f), "h0": float(b.h0[0]), "u": float(u),
                        "alpha": math.atan(math.exp(u)), "residual": float(abs(b.psi_rim[0])), "converged": True})
        else:
            step /= 2
    return pts


def _exchanges(sigma, pore, no, bb, xtol=1e-9):
    """Adhesions where the near-origin fold and the back-bend have the same force (brentq in w)."""
    if len(no) < 2 or len(bb) < 2:
        return []
    lo = max(min(p["w"] for p in no), min(p["w"] for p in bb))
    hi = min(max(p["w"] for p in no), max(p["w"] for p in bb))
    if not lo < hi:
        return []
    grid = sorted({p["w"] for p in no + bb if lo <= p["w"] <= hi} | {lo, hi})

    def D(w):
        _, fb, _, okb = _fold_at(sigma, pore, w, bb)
        _, fn, _, okn = _fold_at(sigma, pore, w, no)
        if not (okb and okn):
            raise RuntimeError(f"fold Newton failed at w={w:.10g} (back-bend {okb}, near-origin {okn})")
        return fb - fn

    out = []
    dv = [D(w) for w in grid]
    for i in range(len(grid) - 1):
        if dv[i] * dv[i + 1] < 0:
            wx, r = optimize.brentq(D, grid[i], grid[i + 1], xtol=xtol, full_output=True)
            ub, fb, hb, _ = _fold_at(sigma, pore, wx, bb)
            un, fn, hn, _ = _fold_at(sigma, pore, wx, no)
            out.append({"w": float(wx), "f": 0.5 * (fb + fn), "mismatch": abs(fb - fn), "bracket": xtol,
                        "h0_back_bend": hb, "h0_near_origin": hn, "u_back_bend": ub, "u_near_origin": un,
                        "iterations": r.iterations})
    return out


def detachment_curve(sigma, pore, w_start, w_max=400.0, n_up=50, n_down=40, bset=None, near_origin=True,
                     near_origin_step=0.05):
    """f̃_det(w̃) for one σ̃ following the detachment of the push-and-pull protocol (:func:`detachment`).

    Two folds can be where the pulled tip leaves:

    * the back-bend fold (the first jump when the pushed-in tip is pulled back; the paper's f̃_det
      of Fig. 9), taken from :func:`detachment` at ``w_start`` and followed up to ``w_max`` on a
      geometric grid and down towards the threshold on a uniform grid, then with halving steps
      (:func:`_extend`, down to 1e-3) to where it dies in the cusp with the upper spinodal; the lowest
      w̃ reached is ``w_low_end`` (σ̃ = 4: 5.237-5.238 from different grids, i.e. the end to ~2e-3:
      Newton convergence near the cusp limits it);
    * the near-origin fold: above :func:`w_third_quadrant` (w̃ = 4) the origin branch starts into
      f̃ < 0 and has an f̃-fold near h̃0 = 0 (seeded by :func:`near_origin_fold_seed` at
      w_third_quadrant + 1 rounded to ``near_origin_step``, followed in steps ``near_origin_step`` down to w_third_quadrant and up
      until the fold dies).

    The protocol's leaving point: where only the near-origin fold exists (σ̃ = 4 below the birth of
    the back-bend) the pulled tip runs down the origin branch's stable piece to it; where both exist
    the back-bend jump at f̃_bb lands on that stable piece if f̃_bb > f̃_no (it exists from f̃_no up)
    and the tip leaves at f̃_no; if f̃_bb < f̃_no no stable state is left and it leaves at the back-bend.
    So f̃_det = min(f̃_bb, f̃_no) where both exist: continuous at the exchange w̃_x (f̃_bb = f̃_no,
    located by brentq in w̃ to 2e-9 with both folds refined by Newton at every evaluation), with a
    jump of h̃0_det there.  This assumes the landing is the origin-branch piece (the lowest-Ẽ^F
    stable state of smaller α); tests/adhesion/test_detachment.py checks it against
    :func:`detachment` on traced branch sets on both sides of w̃_x.  Below w̃_0 (back-bend at
    f̃ > 0, σ̃ ≤ 1) the tip is released at f̃ = 0: those back-bend points carry ``leaves`` False.

    Large w̃: the deformation energy is O(κ, σ) while adhesion is O(w̃), so with the bound energy
    −w̃ ∫ρ√(1+ρ²)dρ of the paraboloid and h̃0 ≈ c²/2 (contact pulled to the pore level),
    f̃ = dẼ/dh̃0 → −w̃ √(1+c²), minimal for c → R̃_pore: f̃_det/w̃ → −√(1 + R̃_pore²), independent
    of σ̃ (−√10 = −3.162 for R̃_pore = 3).  The approach is slow (the contact-curvature boundary
    layer has width w̃^{-1/2}); ``large_w_ratio`` is the value at w_max.
    """
    sigma = check_nonnegative("sigma", sigma)
    pore = check_positive("pore", pore)
    w_start = check_positive("w_start", w_start)
    if bset is None:
        bset = trace_branches(sigma, w_start, pore, f_min=-(3 * w_start + 10), f_max=6 + 2 * sigma * pore)
    d = detachment(sigma, w_start, pore, bset)
    lim = -math.sqrt(1.0 + pore * pore)
    nan = math.nan
    if d.kind_backbend != "fold":
        e = np.array([])
        return DetachmentCurve(sigma, pore, e, e, e, e, w_start, nan, nan, nan, lim, False,
                               f"no back-bend fold at w_start={w_start:g}: {d.message}",
                               w_zero_status="not_bracketed", w_zero_message="no back-bend")
    u0 = math.log(math.tan(d.alpha_backbend))
    up = fold_continuation(sigma, pore, np.geomspace(w_start, w_max, n_up), u0, d.f_backbend)
    down = fold_continuation(sigma, pore, np.linspace(w_start, 0.0, n_down + 1)[:-1], u0, d.f_backbend)
    ended = len(down) < n_down
    if ended:  # the back-bend ended between two grid points: locate its end to 1e-3 in w
        down = _extend(sigma, pore, down, w_start / n_down)
    ok = len(up) == n_up and len(down) >= 2
    bb = sorted({p["w"]: p for p in up + down}.values(), key=lambda p: p["w"])
    msgs = [f"back-bend followed from w={w_start:g} up to {bb[-1]['w']:g} and down to {bb[0]['w']:g}" if ok else
            f"back-bend continuation stopped early (up {len(up)}/{n_up} steps, down {len(down)})"]
    # near-origin fold
    w_tq, tq_msg = (w_third_quadrant(sigma, pore) if near_origin else (nan, "not computed"))
    no = []
    ws0 = round((w_tq + 1.0) / near_origin_step) * near_origin_step if math.isfinite(w_tq) else nan
    if math.isfinite(w_tq) and ws0 < w_max:
        seed = near_origin_fold_seed(sigma, pore, ws0)
        same = False
        if seed is not None:
            if bb[0]["w"] <= ws0 <= bb[-1]["w"]:
                ub, fb, _, okb = _fold_at(sigma, pore, ws0, bb)
                same = okb and abs(ub - seed.u) < 1e-5 and abs(fb - seed.f) < 1e-7
        if seed is None or same:
            msgs.append(f"no separate near-origin fold at w={ws0:g} (|f| < 1)")
        else:
            nd = max(2, int(round((ws0 - w_tq) / near_origin_step)))
            dn = fold_continuation(sigma, pore, np.linspace(ws0, w_tq, nd + 1)[:-1], seed.u, seed.f)
            upn = fold_continuation(sigma, pore, np.arange(ws0, w_max, near_origin_step), seed.u, seed.f)
            dn = _extend(sigma, pore, dn, near_origin_step, min_step=0.01)  # towards its birth (w_tq), to 0.01
            upn = _extend(sigma, pore, upn, near_origin_step, direction=+1)  # its upper end to 1e-3 in w
            no = sorted({p["w"]: p for p in dn + upn}.values(), key=lambda p: p["w"])
            msgs.append(f"near-origin fold followed from w={ws0:g} down to {no[0]['w']:.4g} and up to "
                        f"{no[-1]['w']:.4g} (where it ends)")
    try:
        ex = _exchanges(sigma, pore, no, bb)
    except RuntimeError as exc:
        ex = []
        ok = False
        msgs.append(f"exchange search failed: {exc}")

    # assemble: at each w the fold with the lower force where both exist
    def other_f(w, curve):
        ws = [p["w"] for p in curve]
        if not curve or not (ws[0] <= w <= ws[-1]):
            return math.inf
        return float(np.interp(w, ws, [p["f"] for p in curve]))

    rows = []
    for name, cur, oth in (("back_bend", bb, no), ("near_origin", no, bb)):
        for p in cur:
            if p["f"] <= other_f(p["w"], oth):
                rows.append((p["w"], p["f"], p["h0"], p["alpha"], name))
    rows.sort()
    w = np.array([r[0] for r in rows])
    fd = np.array([r[1] for r in rows])
    # back-bend above f = 0 where no near-origin fold exists: released at the origin (no pull-off force)
    leaves = np.array([not (r[4] == "back_bend" and r[1] > 0) for r in rows], bool)
    # w_0 of the back-bend
    w0 = w_zero(sigma, pore, bb)
    fbb = np.array([p["f"] for p in bb])
    if math.isfinite(w0):
        z_status, z_msg = "found", f"back-bend crosses f=0 at w={w0:.6g}"
    elif np.all(fbb < 0) and ended:
        z_status = "does_not_exist"
        z_msg = (f"the back-bend fold is born at w~{bb[0]['w']:.4g} (cusp with the upper spinodal, "
                 f"continuation ends there) already at f={bb[0]['f']:.4g} < 0 and f_det decreases with w: "
                 "it never touches f=0")
    else:
        z_status, z_msg = "not_bracketed", (f"back-bend f in [{fbb.min():.4g}, {fbb.max():.4g}] on "
                                            f"w in [{bb[0]['w']:.4g}, {bb[-1]['w']:.4g}]: no sign change")
    x = ex[0] if ex else {}
    if len(ex) > 1:
        msgs.append(f"{len(ex)} exchanges between near-origin fold and back-bend; the first is reported")
    return DetachmentCurve(sigma, pore, w, fd, np.array([r[2] for r in rows]), np.array([r[3] for r in rows]),
                           w_start, float(bb[0]["w"]), w0, float(fd[-1] / w[-1]), lim, bool(ok), "; ".join(msgs),
                           fold=[r[4] for r in rows], leaves=leaves, w_zero_status=z_status, w_zero_message=z_msg,
                           w_third_quadrant=w_tq, w_exchange=x.get("w", nan), f_exchange=x.get("f", nan),
                           h0_exchange_near_origin=x.get("h0_near_origin", nan),
                           h0_exchange_back_bend=x.get("h0_back_bend", nan), exchange_bracket=x.get("bracket", nan),
                           exchange_mismatch=x.get("mismatch", nan), near_origin=no, back_bend=bb)


def detachment_at(dc, w):
    """f̃_det at one w̃ from a :class:`DetachmentCurve`: the followed folds refined by Newton at w̃ (guess
    interpolated), the lower force kept where both exist (the protocol rule of :func:`detachment_curve`).

    Returns dict(w, f, h0, alpha, fold, converged) or None where no fold of the curve covers w̃."""
    best = None
    for name, curve in (("back_bend", dc.back_bend), ("near_origin", dc.near_origin)):
        if len(curve) < 2 or not (curve[0]["w"] <= w <= curve[-1]["w"]):
            continue
        u, f, h0, ok = _fold_at(dc.sigma, dc.pore, w, curve)
        if best is None or f < best["f"]:
            best = {"w": float(w), "f": float(f), "h0": float(h0), "alpha": math.atan(math.exp(u)), "fold": name,
                    "converged": bool(ok)}
    return best


# ----------------------------------------------------------------------------- threshold
@dataclass
class Threshold:
    sigma: float
    pore: float
    w_thr: float
    f_at_cusp: float
    h0_at_cusp: float
    u_at_cusp: float
    min_slope_residual: float
    success: bool
    message: str

    def to_dict(self):
        return _record_dict(self)


def _f_of_u(sigma, w, pore, u, f_guess, tol=1e-12, maxit=40):
    """f(u), h0(u) on the regular solution set at fixed contact radius, Newton in f (vectorised)."""
    f = np.asarray(f_guess, float).copy()
    d = 1e-7
    k = contact_curvature(u, w)
    for _ in range(maxit):
        b = shoot_batch(np.concatenate([u, u]), np.concatenate([k, k]), np.concatenate([f, f + d]), sigma, pore)
        g = b.psi_rim
        g0, g1 = g[:u.size], g[u.size:]
        if np.all(np.abs(g0) < tol):
            break
        der = (g1 - g0) / d
        step = np.where(np.isfinite(der) & (der != 0), -g0 / np.where(der != 0, der, 1.0), 0.0)
        f = f + np.clip(np.nan_to_num(step), -0.05, 0.05)
    return f, b.h0[:u.size], np.abs(g0)


def _K_on_grid(sigma, w, pore, uu, fg):
    ff, hh, res = _f_of_u(sigma, w, pore, uu, fg)
    with np.errstate(all="ignore"):
        K = np.gradient(ff, uu) / np.gradient(hh, uu)
    return ff, hh, K


def _min_slope(sigma, w, pore, u_grid, f_guess):
    """min over u of K = df̃/dh̃0 on the origin branch (interior minimum, parabolic refinement)."""
    f, h, K = _K_on_grid(sigma, w, pore, u_grid, f_guess)
    i = int(np.nanargmin(K[1:-1])) + 1
    lo, hi = u_grid[i - 1], u_grid[i + 1]
    for _ in range(3):
        uu = np.linspace(lo, hi, 7)
        ff, hh, KK = _K_on_grid(sigma, w, pore, uu, np.interp(uu, u_grid, f))
        c2 = np.polyfit(uu - uu.mean(), KK, 2)
        v = -c2[1] / (2 * c2[0]) + uu.mean() if c2[0] > 0 else uu[int(np.nanargmin(KK))]
        v = float(np.clip(v, lo, hi))
        width = 0.3 * (hi - lo)
        lo, hi = v - width, v + width
    uu = np.linspace(lo, hi, 7)
    ff, hh, KK = _K_on_grid(sigma, w, pore, uu, np.interp(uu, u_grid, f))
    c2 = np.polyfit(uu - uu.mean(), KK, 2)
    mn = float(np.polyval(c2, 0.5 * (lo + hi) - uu.mean()))
    return mn, 0.5 * (lo + hi), float(np.interp(0.5 * (lo + hi), uu, ff)), f


def threshold_adhesion(sigma, pore, w_bracket=None, u_range=(-8.0, None), n_u=60):
    """w̃_thr(σ̃, R̃_pore): root in w̃ of min_u df̃/du on the origin branch (vertical tangent)."""
    sigma = check_nonnegative("sigma", sigma)
    pore = check_positive("pore", pore)
    if not pore > 1.0:
        raise InputError(f"pore: expected R_pore/R_tip > 1, got {pore!r}")
    u_hi = u_range[1] if u_range[1] is not None else math.log(pore) - 0.05
    u_grid = np.linspace(u_range[0], u_hi, n_u)
    # start: the origin branch at w = 0 traced once, f(u) interpolated
    bs = trace_branches(sigma, 0.0, pore, f_min=-1.0, f_max=8.0 + 2 * sigma * pore, refine_folds=False)
    br = _origin_branch(bs)
    if br is None:
        return Threshold(sigma, pore, math.nan, math.nan, math.nan, math.nan, math.nan, False,
                         "origin branch at w=0 not traced")
    order = np.argsort(br.u)
    state = {"f": np.interp(u_grid, br.u[order], br.f[order])}

    def m(w):
        mn, uc, fc, f = _min_slope(sigma, w, pore, u_grid, state["f"])
        if np.all(np.isfinite(f)):
            state["f"] = f
        state["last"] = (uc, fc)
        return mn

    if w_bracket is None:
        # march in w from 0 in small steps (f(u) continued), until the minimum of K turns negative
        wa, wb = 0.0, 0.1
        ma = m(wa)
        mb = m(wb)
        n = 0
        while mb > 0 and n < 60:
            wa, ma = wb, mb
            wb += 0.1 * (1.0 + wb)
            mb = m(wb)
            n += 1
        if mb > 0:
            return Threshold(sigma, pore, math.nan, math.nan, math.nan, math.nan, math.nan, False,
                             f"no vertical tangent found up to w={wb:g}")
    else:
        wa, wb = w_bracket
        state_f = state["f"]
        m(wa)
    try:
        wt = optimize.brentq(m, wa, wb, xtol=1e-6)
    except ValueError as exc:
        return Threshold(sigma, pore, math.nan, math.nan, math.nan, math.nan, math.nan, False, str(exc))
    res = m(wt)
    uc, fc = state["last"]
    b = shoot_batch(np.array([uc]), contact_curvature(np.array([uc]), wt), fc, sigma, pore)
    return Threshold(sigma, pore, float(wt), float(fc), float(b.h0[0]), float(uc), float(res), True,
                     "w_thr: smallest w with df/dh0 = 0 on the origin branch (min_u df/du = 0)")


def w_zero(sigma, pore, fold_curve):
    """w̃_0 from an f̃_det(w̃) fold curve (list of dicts): linear interpolation of f̃_det = 0."""
    ws = np.array([p["w"] for p in fold_curve])
    fs = np.array([p["f"] for p in fold_curve])
    o = np.argsort(ws)
    ws, fs = ws[o], fs[o]
    for i in range(ws.size - 1):
        if fs[i] * fs[i + 1] <= 0 and fs[i] != fs[i + 1]:
            return float(ws[i] + fs[i] / (fs[i] - fs[i + 1]) * (ws[i + 1] - ws[i]))
    return math.nan


# ----------------------------------------------------------------------------- branch splitting
@dataclass
class Splitting:
    sigma: float
    pore: float
    w_split: float
    u: float
    alpha: float
    f: float
    h0: float
    energy: float  # Ẽ^h of the (single) profile at the saddle
    hessian_det: float  # G_uu G_ff − G_uf² at the saddle (< 0: two branches cross, reconnection)
    G_w: float  # ∂ψ_rim/∂w̃ there (sign tells which way the branches reopen)
    residual: float  # max |(G, D_uG, G_f)| at the solution
    n_iterations: int
    success: bool
    message: str

    def to_dict(self):
        return _record_dict(self)


def _split_residual(sigma, pore, X, d=1e-4, dt=DEFAULT_DT):
    """(G, D_uG, G_f) for every column (u, f, w) of X (3, m), centred differences, one batch."""
    m = X.shape[1]
    u, f, w = X
    U = np.concatenate([u, u + d, u - d, u, u])
    Fv = np.concatenate([f, f, f, f + d, f - d])
    W = np.concatenate([w] * 5)
    k = (1.0 + np.exp(2 * U)) ** -1.5 - np.sqrt(W)
    g = shoot_batch(U, k, Fv, sigma, pore, dt=dt).psi_rim.reshape(5, m)
    return np.array([g[0], (g[1] - g[2]) / (2 * d), (g[3] - g[4]) / (2 * d)]), g


def splitting_point(sigma, pore, u0, f0, w0, tol=1e-10, maxit=25, dt=DEFAULT_DT):
    """The adhesion w̃_s at which two branches reconnect ("branch splitting", paper Sec. IV.B).

    Definition: the regular solution set {ψ_rim(u, f̃; w̃) = 0} (u = ln c, k = cos³α − √w̃) is a
    smooth curve except where ψ_rim, ∂_uψ_rim and ∂_fψ_rim vanish together.  Generically that
    happens at isolated w̃ and is a saddle of ψ_rim in the (u, f̃) plane: two branches touch in one
    profile, so at that w̃ the two solutions at the (f̃, h̃0) intersection coincide (same α, same
    energy: the paper's "energy difference at the intersection vanishes"); on either side the
    branches reopen with exchanged connectivity.  Solved by Newton in (u, f̃, w̃) on
    (ψ_rim, ∂_uψ_rim, ∂_fψ_rim) = 0 from a guess (u0, f0, w0), Jacobian by forward differences;
    the saddle is confirmed by ψ_uu ψ_ff − ψ_uf² < 0.
    """
    sigma = check_nonnegative("sigma", sigma)
    pore = check_positive("pore", pore)
    x = np.array([check_finite("u0", u0), check_finite("f0", f0), check_nonnegative("w0", w0)], float)
    h = 1e-5
    it = 0
    ok = False
    for it in range(1, maxit + 1):
        X = np.column_stack([x, x + [h, 0, 0], x + [0, h, 0], x + [0, 0, h]])
        R, _ = _split_residual(sigma, pore, X, dt=dt)
        if not np.all(np.isfinite(R)):
            break
        J = (R[:, 1:] - R[:, :1]) / h
        try:
            step = np.linalg.solve(J, -R[:, 0])
        except np.linalg.LinAlgError:
            break
        x = x + np.clip(step, -0.1, 0.1)
        if x[2] < 0:
            break
        if np.max(np.abs(step)) < tol:
            ok = True
            break
    u, f, w = (float(v) for v in x)
    c = math.exp(u)
    d = 1e-3
    X = np.array([[u, u + d, u - d, u, u, u + d], [f, f, f, f + d, f - d, f + d], [w] * 6])
    k = contact_curvature(X[0], w)
    g = shoot_batch(X[0], k, X[1], sigma, pore, dt=dt)
    G = g.psi_rim
    Guu = (G[1] - 2 * G[0] + G[2]) / d**2
    Gff = (G[3] - 2 * G[0] + G[4]) / d**2
    Guf = (G[5] - G[1] - G[3] + G[0]) / d**2
    kk = (1.0 + c * c) ** -1.5 - np.sqrt(np.array([w, w + 1e-5]))
    gw = shoot_batch(np.array([u, u]), kk, f, sigma, pore, dt=dt).psi_rim
    Rf, _ = _split_residual(sigma, pore, np.array([[u], [f], [w]]), dt=dt)
    res = float(np.max(np.abs(Rf)))
    det = float(Guu * Gff - Guf**2)
    E = float(g.energy_free[0] + bound_energy(c, sigma, w) - sigma * c * c)
    success = bool(ok and res < 1e-7 and det < 0)
    msg = ("saddle of psi_rim in (u, f): branches reconnect at w_split" if success else
           f"not converged to a saddle (converged={ok}, residual={res:.1e}, hessian det={det:.3g})")
    return Splitting(sigma, pore, w, u, math.atan(c), f, float(g.h0[0]), E, det, float((gw[1] - gw[0]) / 1e-5),
                     res, it, success, msg)


# ----------------------------------------------------------------------------- instrument
@dataclass
class InstrumentJump:
    direction: str  # "snap_on" (approach, Z increasing) or "snap_off" (retraction, Z decreasing)
    Z: float  # base position where the jump happens, Z = h0 + f/k_c
    h0_from: float
    f_from: float
    h0_to: float
    f_to: float

    def to_dict(self):
        return _record_dict(self)


def instrument_jumps(h0, f, k_c, stable=None):
    """Jumps of a cantilever-driven tip along one branch given as arrays (h̃0, f̃) in branch order.

    Base position Z = h̃0 + f̃/k̃_c.  Along the branch, the extrema of Z (where df̃/dh̃0 = −k̃_c) are the
    jump points: at a local maximum of Z the approaching tip (Z increasing) jumps forward to the
    next branch point with the same Z beyond it (snap-on), at a local minimum the retracting tip
    jumps back (snap-off).  Extrema are refined by parabolic interpolation of Z; the landing
    point by linear interpolation.  ``stable`` (optional mask) restricts the landing to stable
    points.
    """
    k_c = check_positive("k_c", k_c)
    h0 = np.asarray(h0, float)
    f = np.asarray(f, float)
    Z = h0 + f / k_c
    dZ = np.diff(Z)
    out = []
    for i in range(1, dZ.size):
        if dZ[i - 1] * dZ[i] < 0:
            # parabola through points i-1, i, i+1 (parameter: index)
            z0, z1, z2 = Z[i - 1], Z[i], Z[i + 1]
            den = z0 - 2 * z1 + z2
            t = 0.5 * (z0 - z2) / den if den != 0 else 0.0
            t = float(np.clip(t, -1, 1))
            Zc = z1 - 0.25 * (z0 - z2) * t
            j = i + t
            hf = float(np.interp(j, np.arange(h0.size), h0))
            ffrom = float(np.interp(j, np.arange(f.size), f))
            is_max = dZ[i - 1] > 0
            # landing: the other crossing of Z = Zc, forward along the branch for a maximum
            rng = range(i + 1, Z.size - 1) if is_max else range(i - 2, -1, -1)
            land = None
            for m in rng:
                a, b = Z[m] - Zc, Z[m + 1] - Zc
                if a * b <= 0 and a != b:
                    s = a / (a - b)
                    if stable is not None and not (stable[m] or stable[m + 1]):
                        continue
                    land = (h0[m] + s * (h0[m + 1] - h0[m]), f[m] + s * (f[m + 1] - f[m]))
                    break
            if land is None:
                land = (math.nan, math.nan)
            out.append(InstrumentJump("snap_on" if is_max else "snap_off", float(Zc), hf, ffrom,
                                      float(land[0]), float(land[1])))
    return out
