"""The branch connected to the flat membrane, by contact radius, and the cantilever-driven path along it.

Scope (scaled units of the paper; R_tip = 1, f̃ = F R_tip/(πκ)):

* :func:`origin_branch` — the regular solutions (contact-curvature condition k = cos³α − √w̃,
  rim condition ψ(R̃_pore) = 0) connected to the origin (c → 0), from u = ln c = ``u_min`` up to the
  force ``f_max``, as arrays over u.  It is the branch an adhesive tip follows in an experiment: the
  snap-on on approach lands on it and the retraction runs along it to the snap-off.
  - Cold start: a seed at ``u_min`` (Newton in f̃ from the linear theory, which is exact as c → 0) and
    pseudo-arclength continuation with :func:`nanodrum.branches._trace_dir` towards larger c.
  - Warm start (``guess``, a previous :class:`OriginBranch` on the same R̃_pore): Newton in f̃ at the
    guess's u grid, all points in one batched integration per iteration — the path used inside fits,
    where parameters move a little between evaluations.  Points that do not converge, or a grid that no
    longer reaches ``f_max``, fall back to the cold start, and so does an answer with points of another branch
    (Newton at a fixed u converges to the nearest solution, which near a fold can lie on a branch the cold
    start's continuation never reaches: every point the continuation would not have accepted as the next step
    is checked by that continuation, :func:`_off_branch`).
  - The parameterisation by u needs u to increase along the branch.  Below the branch splitting it
    does (checked: dU/ds > 0 at every traced point); beyond it (strong adhesion, e.g. w̃ ≳ 15 at
    σ̃ = 1, R̃_pore = 3) the branch turns back in c and the result is refused (status 2), as are
    branches that end before reaching ``f_max`` (status 4).
  - Point solver (``method``): multiple shooting (:class:`_Multi`, the default) — the profile cut into
    segments in t (≤ 4λ of arclength each, so the growth per segment is ≤ e⁴ instead of exp(R_pore/λ)
    over the profile), every segment of every point integrated as one fixed-step RK4 batch, Newton on
    the continuity and rim conditions; refused beyond R_pore/λ = :data:`MAX_PORE_OVER_LAMBDA` (status 3).
    Single shooting (Newton in f̃ alone, :func:`_newton_f`) loses digits as exp(R_pore/λ): refused beyond
    R_pore/λ = 25, usable up to ≈ :data:`SINGLE_SHOOTING_MAX_PORE_OVER_LAMBDA`.  Multiple shooting is
    also the faster one at moderate tension (many short segments: few sequential RK4 steps, and the
    numpy overhead per step, not the lane count, is what costs).
* :func:`instrument_path` — where a tip driven through its cantilever base Z̃ = h̃0 + f̃/k̃_c sits on
  approach (Z̃ increasing) and on retraction (Z̃ decreasing), jumps included:
  - approach: out of contact for Z̃ < 0 (f̃ = 0); in contact, the first branch point (from the origin)
    with Z̃(s) ≥ Z̃ — the tip follows the branch while Z̃ grows along it and jumps forward at a local
    maximum of Z̃(s) (snap-on; also right at contact when Z̃ first decreases along the branch);
  - retraction from the deepest point s_top: the last branch point s ≤ s_top with Z̃(s) ≤ Z̃ — the tip
    runs back while Z̃ falls and jumps back at a local minimum (snap-off); when no point is left
    (Z̃ below every Z̃(s) before it) the tip is free: f̃ = 0, h̃0 = Z̃.
  Along the path dZ̃/ds > 0, i.e. df̃/dh̃0 > −k̃_c where dh̃0/ds > 0: the states the instrument can hold.
  The branch is evaluated between its points by cubic splines in u (error reported).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
import math
import time
from types import SimpleNamespace

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.linalg import lu_factor, lu_solve

from .batchshoot import shoot_batch, shoot_segments, start_state, step_scale, contact_curvature, DEFAULT_DT
from .errors import InputError, check_finite, check_positive, check_problem
from .linear import LinearProblem

__all__ = ["OriginBranch", "origin_branch", "refine_grid", "InstrumentPath", "instrument_path", "MAX_PORE_OVER_LAMBDA",
           "SINGLE_SHOOTING_MAX_PORE_OVER_LAMBDA", "STATUS_MESSAGES"]

SINGLE_SHOOTING_MAX_PORE_OVER_LAMBDA = 8.0  # single shooting keeps its digits up to here
MAX_SINGLE_PORE_OVER_LAMBDA = 25.0  # method "single" refuses beyond (the rim condition has lost its digits)
MAX_PORE_OVER_LAMBDA = 150.0  # multiple shooting refuses beyond (checked against collocation up to 100)
STATUS_MESSAGES = {
    0: "converged",
    1: "some branch points did not converge to the tolerance",
    2: "the branch turns back in contact radius (strong adhesion beyond the branch splitting): not handled",
    3: "R_pore/lambda too large for the shooting method",
    4: "the branch ends before reaching f_max",
}
METHODS = ("auto", "single", "multiple")


@dataclass
class OriginBranch:
    sigma: float
    w: float
    pore: float
    u: np.ndarray  # ln c, increasing
    f: np.ndarray
    h0: np.ndarray
    psi_rim: np.ndarray  # residual of the rim condition at each point
    max_abs_psi: np.ndarray  # > π/2: overhang
    success: bool
    status: int
    message: str
    nfev: int  # integrated lanes
    start: str  # "cold" or "warm"
    time_s: float
    interpolation_error: float = math.nan  # spline error bound in f̃ (cold start: measured at mid-points
    # of the traced grid before they were added, divided by 4 for the halved spacing: the asymptotic 1/16
    # of a cubic spline with a margin of 4 — measured true/estimate before division 1/9 at σ̃ 0.97, w̃ 3.89;
    # with interp_tol: the largest measured mid-point miss of the final grid, refine_grid; a warm start carries
    # its guess's value, measured where the grid was made — not at its own σ̃, w̃)
    joint_error: float = math.nan  # |f̃_linear − f̃| at u_min, where the linear-theory piece takes over
    u_lin: np.ndarray = field(default_factory=lambda: np.empty(0))  # linear theory below u_min (c → 0)
    h0_lin: np.ndarray = field(default_factory=lambda: np.empty(0))
    f_lin: np.ndarray = field(default_factory=lambda: np.empty(0))
    dt: float = DEFAULT_DT  # integration step of every solve of this branch (nanodrum.batchshoot)
    method: str = "single shooting"  # or "multiple shooting"
    n_segments: int = 1  # shooting segments per profile (multiple shooting)
    n_steps_segment: int = 0  # fixed RK4 steps per segment (multiple shooting; 0: single shooting)
    _aux: np.ndarray = field(default=None, repr=False)  # multiple shooting: per point [T, node states]
    _jac: np.ndarray = field(default=None, repr=False)  # multiple shooting: per point Newton Jacobian
    _splines: tuple = field(default=None, repr=False)
    _lin_pred: tuple = field(default=None, repr=False)  # (u, linear-theory f̃ on u) for warm starts

    @property
    def max_residual(self) -> float:
        return float(np.nanmax(np.abs(self.psi_rim))) if self.psi_rim.size else math.nan

    @property
    def overhang(self) -> bool:
        return bool(np.any(self.max_abs_psi > 0.5 * math.pi))

    def splines(self):
        """Cubic splines u ↦ (h̃0, f̃) through the branch points."""
        if self._splines is None:
            self._splines = (CubicSpline(self.u, self.h0), CubicSpline(self.u, self.f))
        return self._splines

    def dense(self, n_per_interval: int = 12):
        """(u, h̃0, f̃) on a grid ``n_per_interval`` times finer, led by the origin (0, 0) and the
        linear-theory piece below u_min."""
        sh, sf = self.splines()
        t = np.linspace(0.0, 1.0, n_per_interval + 1)[:-1]
        uu = np.concatenate([(self.u[:-1, None] + np.diff(self.u)[:, None] * t[None, :]).ravel(), self.u[-1:]])
        return (np.concatenate([[-np.inf], self.u_lin, uu]), np.concatenate([[0.0], self.h0_lin, sh(uu)]),
                np.concatenate([[0.0], self.f_lin, sf(uu)]))

    def folds(self, refine: bool = True):
        """Extrema of f̃ (kind "f": spinodals, the lowest is the force-ensemble detachment) and of h̃0
        (kind "h0") along the branch: roots of the spline derivative, refined (``refine``) by a
        parabola through five solves at u* ± 2·10⁻³.  List of dicts (kind, u, f, h0)."""
        sh, sf = self.splines()
        out = []
        for kind, sp in (("f", sf), ("h0", sh)):
            for r in sp.derivative().roots(extrapolate=False):
                if not (self.u[0] < r < self.u[-1]):
                    continue
                u_star = float(r)
                if refine:
                    uu = u_star + np.linspace(-2e-3, 2e-3, 5)
                    sol = self.solver()
                    aux = None if self._aux is None else sol.decode(
                        uu, CubicSpline(self.u, sol.encode(self.u, self._aux), axis=0)(uu))
                    f, b, conv, n, _ = sol.newton(uu, sf(uu), aux, 1e-11)
                    self.nfev += n
                    if conv.all():
                        q = b.h0 if kind == "h0" else f
                        c2 = np.polyfit(uu - u_star, q, 2)
                        if c2[0] != 0:
                            u_star = float(np.clip(u_star - c2[1] / (2 * c2[0]), uu[0], uu[-1]))
                        cf = np.polyfit(uu - uu[2], f, 2)
                        ch = np.polyfit(uu - uu[2], b.h0, 2)
                        out.append({"kind": kind, "u": u_star, "f": float(np.polyval(cf, u_star - uu[2])),
                                    "h0": float(np.polyval(ch, u_star - uu[2])), "refined": True})
                        continue
                out.append({"kind": kind, "u": u_star, "f": float(sf(u_star)), "h0": float(sh(u_star)),
                            "refined": False})
        return sorted(out, key=lambda d: d["u"])

    def solver(self):
        """The point solver that produced this branch (same method, step, segments)."""
        if self.method == _Multi.method:
            return _Multi(self.sigma, self.w, self.pore, None, self.dt, M=self.n_segments, N=self.n_steps_segment)
        return _Single(self.sigma, self.w, self.pore, self.dt)

    def to_dict(self, points: bool = True) -> dict:
        d = {"sigma": self.sigma, "w": self.w, "pore": self.pore, "success": self.success, "status": self.status,
             "message": self.message, "nfev": self.nfev, "start": self.start, "time_s": self.time_s,
             "method": self.method, "n_segments": self.n_segments, "dt": self.dt,
             "max_residual": self.max_residual, "overhang": self.overhang,
             "interpolation_error": self.interpolation_error, "joint_error": self.joint_error,
             "n_points": int(self.u.size)}
        if points:
            d.update(u=self.u.tolist(), f=self.f.tolist(), h0=self.h0.tolist())
        return d


def _newton_f(sigma, w, pore, u, f, tol, maxit=12, dt=DEFAULT_DT):
    """Newton in f̃ at fixed u for every lane at once; returns (f, shot, converged, lanes integrated).

    The derivative dψ_rim/df̃ (a forward difference, one extra lane per lane) is recomputed only where
    the residual fell by less than a factor 4 in the last step (chord steps otherwise: one lane per
    lane).  The returned shot is the one at the returned f̃."""
    f = np.asarray(f, float).copy()
    n = u.size
    k = contact_curvature(u, w)
    d = 1e-7 * (1.0 + np.abs(f))
    nfev = 0
    der = np.full(n, np.nan)
    g_prev = np.full(n, np.inf)
    b0, stale = None, True
    for _ in range(maxit):
        need = ~np.isfinite(der)
        if need.any():
            j = np.flatnonzero(need)
            b = shoot_batch(np.concatenate([u, u[j]]), np.concatenate([k, k[j]]), np.concatenate([f, f[j] + d[j]]),
                            sigma, pore, dt=dt)
            nfev += n + j.size
            g0 = b.psi_rim[:n]
            der[j] = (b.psi_rim[n:] - g0[j]) / d[j]
        else:
            b = shoot_batch(u, k, f, sigma, pore, dt=dt)
            nfev += n
            g0 = b.psi_rim
        b0, stale = b, False
        if np.all(np.abs(g0) < tol):
            break
        if not np.all(np.isfinite(g0) & np.isfinite(der) & (der != 0)):
            break
        f = f + np.clip(-g0 / der, -0.25 * (1.0 + np.abs(f)), 0.25 * (1.0 + np.abs(f)))
        stale = True
        # lanes whose residual fell by less than a factor 4 get a fresh derivative at the next iterate
        der = np.where(np.abs(g0) > 0.25 * g_prev, np.nan, der)
        g_prev = np.abs(g0)
    if stale:  # the last update moved f̃ after the last shot: one shot at the returned f̃
        b0 = shoot_batch(u, k, f, sigma, pore, dt=dt)
        nfev += n
    return f, _take(b0, n), np.abs(b0.psi_rim[:n]) < tol, nfev


def _result(sigma, w, pore, u, f, b, status, start, t0, nfev, extra="", solver=None):
    msg = STATUS_MESSAGES[status] + (f" ({extra})" if extra else "")
    res = OriginBranch(sigma, w, pore, u, f, b.h0 if b is not None else np.full(u.size, np.nan),
                       b.psi_rim if b is not None else np.full(u.size, np.nan),
                       b.max_abs_psi if b is not None else np.full(u.size, np.nan),
                       status == 0, status, msg, nfev, start, time.perf_counter() - t0)
    if solver is not None:
        res.method, res.n_segments, res.n_steps_segment = solver.method, solver.M, getattr(solver, "N", 0)
        res.dt = solver.dt
    if b is not None and getattr(b, "aux", None) is not None:
        res._aux = b.aux
        res._jac = getattr(b, "jac", None)
    return res


class _Single:
    """Single shooting (:func:`_newton_f`) behind the interface of :class:`_Multi` (no auxiliary unknowns)."""

    method = "single shooting"
    M = 1
    pred_tol = None  # the march's spacing is set by where Newton in f̃ converges

    def __init__(self, sigma, w, pore, dt):
        self.sigma, self.w, self.pore, self.dt = sigma, w, pore, dt

    def seed_aux(self, u):
        return None

    def for_sigma(self, aux, sigma_from):
        return None

    def encode(self, u, aux):
        return aux

    decode = encode

    def newton(self, u, f, aux, tol, maxit=12, jac=None):
        f, b, conv, n = _newton_f(self.sigma, self.w, self.pore, u, f, tol, maxit=maxit, dt=self.dt)
        return f, b, conv, n, None


def _predict(us, vs, cand):
    """Quadratic (two points: linear; one: constant) extrapolation of the rows ``vs`` (values at ``us``,
    scalars or vectors) to ``cand``."""
    n = len(us)
    if n >= 3:
        V = np.asarray(vs[-3:], float)
        return np.polyval(np.polyfit(np.array(us[-3:]) - us[-1], V, 2), cand - us[-1]) if V.ndim == 1 else \
            np.stack([np.polyval(c, cand - us[-1]) for c in np.polyfit(np.array(us[-3:]) - us[-1], V, 2).T], axis=1)
    if n == 2:
        v1, v0 = np.asarray(vs[-1], float), np.asarray(vs[-2], float)
        d = (v1 - v0) / (us[-1] - us[-2])
        return v1 + np.multiply.outer(cand - us[-1], d)
    return np.repeat(np.asarray(vs[-1], float)[None, ...], cand.size, axis=0)


def _march_u(solver, u0, f0, aux0, f_stop, u_top, tol, K=8):
    """Natural continuation in u: K candidates ahead (quadratic extrapolation of f, and of the auxiliary
    unknowns of multiple shooting) corrected together by Newton; the converged, smooth prefix is
    accepted; the step adapts.  Returns (u, f, aux, reason, lanes) with reason "f_max", "pore_edge" or
    "turns" (steps underflow).  ``u0``, ``f0``, ``aux0`` may be arrays of the last accepted points of a
    branch (oldest first; the predictor starts from them); the returned arrays then begin at the last one."""
    if np.ndim(u0):  # a history of accepted points (the last ones of a branch): the predictor starts from them
        us, fs = [float(x) for x in u0], [float(x) for x in f0]
        auxs = [None] * len(us) if aux0 is None else list(np.asarray(aux0, float))
        aux0 = None if aux0 is None else auxs[0]
    else:
        us, fs, auxs = [u0], [f0], [aux0]
    n_hist = len(us)
    du, du_min, du_max = 0.5, 1e-6, 1.0
    nfev = 0
    out = lambda reason: (np.array(us[n_hist - 1:]), np.array(fs[n_hist - 1:]),
                          None if aux0 is None else np.array(auxs[n_hist - 1:]), reason, nfev)
    while True:
        if fs[-1] >= f_stop:
            return out("f_max")
        if us[-1] >= u_top - 1e-9:
            return out("pore_edge")
        cand = np.minimum(us[-1] + du * np.arange(1, K + 1), u_top)
        cand = np.unique(cand)
        n = len(us)
        if n >= 3:
            pred = np.polyval(np.polyfit(np.array(us[-3:]) - us[-1], fs[-3:], 2), cand - us[-1])
        elif n == 2:
            pred = fs[-1] + (fs[-1] - fs[-2]) / (us[-1] - us[-2]) * (cand - us[-1])
        else:
            pred = np.full(cand.size, fs[-1])
        apred = None if aux0 is None else solver.decode(cand, _predict(us, solver.encode(np.array(us), np.array(auxs)),
                                                                       cand))
        fc, b, conv, n_, ac = solver.newton(cand, pred, apred, tol, maxit=8)
        nfev += n_
        scale = 1.0 + np.abs(np.array(fs[-1]))
        good = conv & np.isfinite(fc) & (np.abs(fc - pred) < 0.05 * scale + 0.2 * np.abs(pred - fs[-1]))
        if solver.pred_tol is not None:  # spacing by the predictor's error, not by Newton's reach
            good &= np.abs(fc - pred) < solver.pred_tol * (1.0 + np.abs(fc))
        m = int(np.argmin(np.concatenate([good, [False]])))
        if m == 0:
            du /= 4.0
            if du < du_min:
                return out("turns")
            continue
        us.extend(cand[:m].tolist())
        fs.extend(fc[:m].tolist())
        if aux0 is not None:
            auxs.extend(list(ac[:m]))
        du = min(du * 1.5, du_max) if m == cand.size else max(du * 0.7, du_min)


#: rounds of :func:`refine_grid` (each halves the intervals still above the tolerance: the cubic spline's error
#: falls ~16x per halving, so one or two rounds suffice where the march's spacing was too coarse)
INTERP_MAX_ROUNDS = 6


def _mid_solve(br, solver, um, tol):
    """Exact points at ``um`` (inside br's grid) from br's splines as predictor: (f̃, shot, converged, lanes, aux)."""
    sf = br.splines()[1]
    am = None if br._aux is None else solver.decode(um, CubicSpline(br.u, solver.encode(br.u, br._aux), axis=0)(um))
    return solver.newton(um, sf(um), am, tol)


def refine_grid(br: OriginBranch, interp_tol: float, tol: float = 1e-10,
                max_rounds: int = INTERP_MAX_ROUNDS) -> OriginBranch:
    """``br`` with exact points added where its cubic splines miss the branch by more than ``interp_tol`` in f̃.

    Why: the march spaces the nodes by its predictor's error relative to 1 + |f̃| (``pred_tol``), not by the
    spline's absolute error; at a flat force minimum (the adhesive plateau, f̃ ≈ −35 at R_pore/λ 30) the spline
    between those nodes was 0.4 in f̃ off (0.67 of the data noise), and a fit's χ² then depended on where the grid
    it inherited came from (measured: χ² 2835.05 on a fine grid, 2883.45 on the cold grid at the same parameters).
    Every interval's mid-point is solved (Newton at fixed u from the splines); where the spline misses it by more
    than ``interp_tol`` the solved mid-point joins the grid and the two halves are measured in the next round
    (up to ``max_rounds``).  ``interpolation_error`` of the result is the largest measured mid-point error of its
    final intervals (a measurement, not an asymptotic estimate; NaN when a mid-point did not converge or the
    rounds ran out above the tolerance — then the grid is returned as refined so far).  Lanes are added to
    ``nfev``; a warm start from the result keeps its grid (and reports this error, measured where it was made)."""
    if not br.success or br.u.size < 2:
        return br
    sol = br.solver()
    u, f, h0, psi, mx = br.u.copy(), br.f.copy(), br.h0.copy(), br.psi_rim.copy(), br.max_abs_psi.copy()
    aux = None if br._aux is None else br._aux.copy()
    jac = br._jac  # per-point Newton Jacobians (a warm start's chord steps begin with them)
    nfev = br.nfev
    cur = dataclasses.replace(br, _splines=None, _lin_pred=None)
    left = u[:-1].copy()  # the intervals to measure, by their left node
    worst = 0.0
    for _ in range(max_rounds):
        right = u[np.searchsorted(u, left, side="right")]
        um = 0.5 * (left + right)
        fm, bm, cm, n, am = _mid_solve(cur, sol, um, tol)
        nfev += n
        if not cm.all():
            worst = math.nan
            break
        e = np.abs(fm - cur.splines()[1](um))
        bad = e > interp_tol
        worst = max(worst, float(np.max(e[~bad], initial=0.0)))
        if not bad.any():
            left = left[:0]
            break
        order = np.argsort(np.concatenate([u, um[bad]]))
        cat = lambda a, b: np.concatenate([a, b])[order]
        u, f, h0, psi, mx = cat(u, um[bad]), cat(f, fm[bad]), cat(h0, bm.h0[bad]), cat(psi, bm.psi_rim[bad]), \
            cat(mx, bm.max_abs_psi[bad])
        aux = None if aux is None else cat(aux, am[bad])
        jm = getattr(bm, "jac", None)
        jac = None if jac is None or jm is None else cat(jac, jm[bad])
        cur = dataclasses.replace(cur, u=u, f=f, h0=h0, psi_rim=psi, max_abs_psi=mx, _aux=aux, _jac=jac, _splines=None)
        left = np.sort(np.concatenate([left[bad], um[bad]]))
    if left.size:  # rounds ran out with intervals above the tolerance
        worst = math.nan
    cur.interpolation_error = worst
    cur.nfev = nfev
    if cur.u.size != br.u.size:
        cur.message = br.message + f" (grid refined by {cur.u.size - br.u.size} point(s) to spline error {interp_tol:.3g})"
    return cur


def _cold(sigma, w, pore, f_max, u_min, tol, dt, t0, refine=True, solver=None, interp_tol=None):
    solver = _Single(sigma, w, pore, dt) if solver is None else solver
    u_top = math.log(pore) - 1e-4
    lin = LinearProblem(sigma, w, pore)
    _, f_lin = lin.h0_f_of_logc(np.array([u_min]))
    u0 = np.array([u_min])
    f_seed, b, conv, nfev, a_seed = solver.newton(u0, np.asarray(f_lin, float), solver.seed_aux(u0), tol)
    R = lambda *a, **k: _result(*a, solver=solver, **k)
    if not conv[0]:
        ratio = pore * math.sqrt(sigma)
        if ratio > 8.0 and solver.M == 1:
            return R(sigma, w, pore, u0, f_seed, b, 3, "cold", t0, nfev,
                     f"R_pore/lambda = {ratio:.3g}: single shooting does not reach the rim from the seed")
        return R(sigma, w, pore, u0, f_seed, b, 1, "cold", t0, nfev, f"no solution at the seed u = {u_min}")
    u, f, aux, reason, n2 = _march_u(solver, u_min, float(f_seed[0]), None if a_seed is None else a_seed[0],
                                     1.3 * float(f_max) + 1.0, u_top, tol)
    nfev += n2
    if reason == "turns":
        return R(sigma, w, pore, u, f, None, 2, "cold", t0, nfev,
                 f"no continuation in c beyond u = {u[-1]:.4f}, f = {f[-1]:.4f} (df/du diverges)")
    if not f[-1] >= f_max:
        return R(sigma, w, pore, u, f, None, 4, "cold", t0, nfev, f"continuation ended: {reason} at "
                 f"u = {u[-1]:.4f}, f = {f[-1]:.4f}")
    # a final solve of every point
    f, b, conv, n2, aux = solver.newton(u, f, aux, tol)
    nfev += n2
    status = 0 if conv.all() else 1
    res = R(sigma, w, pore, u, f, b, status, "cold", t0, nfev)
    if interp_tol is not None and status == 0:  # nodes added where the spline misses the branch (measured)
        res = refine_grid(res, interp_tol, tol)
        res.time_s = time.perf_counter() - t0
        return res
    # spline error at the mid-points, then the mid-points join the grid (error of the final spline
    # ~ 1/16 of the measured one asymptotically for cubic splines at halved spacing; reported as 1/4)
    um = 0.5 * (u[1:] + u[:-1])
    sh, sf = res.splines()
    am = None if aux is None else solver.decode(um, CubicSpline(u, solver.encode(u, aux), axis=0)(um))
    fm, bm, cm, n3, am = solver.newton(um, sf(um), am, tol)
    res.nfev += n3
    if not cm.all():
        res.interpolation_error = math.nan
        res.time_s = time.perf_counter() - t0
        return res
    err = float(np.max(np.abs(fm - sf(um))))
    if not refine:
        res.interpolation_error = err
        res.time_s = time.perf_counter() - t0
        return res
    order = np.argsort(np.concatenate([u, um]))
    cat = lambda a, b_: np.concatenate([a, b_])[order]
    res = OriginBranch(sigma, w, pore, cat(u, um), cat(f, fm), cat(b.h0, bm.h0), cat(b.psi_rim, bm.psi_rim),
                       cat(b.max_abs_psi, bm.max_abs_psi), res.success, res.status, res.message, res.nfev, "cold",
                       time.perf_counter() - t0, interpolation_error=err / 4.0, dt=res.dt, method=res.method,
                       n_segments=res.n_segments, n_steps_segment=res.n_steps_segment,
                       _aux=None if aux is None else cat(aux, am))
    return res


def _warm(sigma, w, pore, f_max, tol, guess, dt, t0, homotopy=(1, 4, 16)):
    """Newton in f̃ at the guess's grid, by homotopy from the guess's (σ̃, w̃) in 1, 4 or 16 steps (``homotopy``)
    (secant predictor between steps; multiple shooting: the guess's segments and steps, its node states
    moved by :meth:`_Multi.for_sigma`); None when it fails, the reason (str) when its answer has points of another
    branch (:func:`_off_branch`; the caller starts cold either way and says the reason in its message).
    An attempt resumes from the furthest homotopy node an earlier, coarser attempt converged at when that node
    lies on its own lattice (t = j/n: the 4-step node 1/4 is the 16-step node 4/16): the nodes before it are the
    same problems already solved (Newton converged to ``tol``), so the attempt's answer is the same; only the
    solves are saved (measured at R_pore/λ 30: a 16-step attempt after a 4-step one that reached t = 1/2)."""
    u = guess.u
    nfev = 0
    multi = guess.method == _Multi.method
    N = _Multi.steps_for(guess, sigma, guess.u[0], dt) if multi else 0
    make = (lambda s_, w_: _Multi(s_, w_, pore, None, dt, M=guess.n_segments, N=N)) if multi \
        else (lambda s_, w_: _Single(s_, w_, pore, dt))

    def lin_f(s_, w_):
        return np.asarray(LinearProblem(s_, w_, pore).h0_f_of_logc(u)[1], float)

    cached = getattr(guess, "_lin_pred", None)
    fl_guess = cached[1] if cached is not None and np.array_equal(cached[0], u) else lin_f(guess.sigma, guess.w)
    # the state at the guess (homotopy node t = 0), then at the furthest node an attempt converged at:
    # (t as (j, n), f, aux, σ̃ there, Jacobians, linear-theory f̃ there, solver, shot, converged lanes)
    start = ((0, 1), guess.f.copy(), guess._aux.copy() if multi else None, guess.sigma,
             guess._jac if multi else None, fl_guess, None, None, None)
    reached = start
    for n_steps in homotopy:
        (j_r, n_r) = reached[0]
        from_ = reached if (j_r * n_steps) % n_r == 0 else start
        j0 = from_[0][0] * n_steps // from_[0][1]
        _, f_cur, a_cur, s_prev, j_cur, fl_prev, sol, b, conv = from_
        f_cur = f_cur.copy()
        a_cur = None if a_cur is None else a_cur.copy()
        ok = True
        for j in range(j0 + 1, n_steps + 1):
            t = j / n_steps
            s_j, w_j = guess.sigma + t * (sigma - guess.sigma), guess.w + t * (w - guess.w)
            # predictor: the previous branch moved by the change of the linear theory at the same c
            # (exact as c -> 0, where the sensitivity of the rim condition is largest)
            fl_j = lin_f(s_j, w_j)
            dlin = fl_j - fl_prev
            pred = f_cur + np.where(np.isfinite(dlin), dlin, 0.0)
            fl_prev = fl_j
            sol = make(s_j, w_j)
            f_new, b, conv, n, a_new = sol.newton(u, pred, sol.for_sigma(a_cur, s_prev), tol, jac=j_cur)
            nfev += n
            above = np.flatnonzero(np.isfinite(f_new) & (f_new >= f_max))
            lim = int(above[0]) + 1 if above.size else u.size
            if not (conv[:lim].all() and np.all(np.isfinite(b.h0[:lim]))):
                ok = False
                break
            # lanes beyond the needed range may fail: carry the last good values forward
            f_cur = np.where(conv, f_new, f_cur)
            if multi:
                a_cur = np.where(conv[:, None], a_new, sol.for_sigma(a_cur, s_prev))
                s_prev, j_cur = s_j, b.jac
            if j < n_steps and j * reached[0][1] > reached[0][0] * n_steps:  # further than any attempt before
                reached = ((j, n_steps), f_cur.copy(), None if a_cur is None else a_cur.copy(), s_prev, j_cur,
                           fl_prev, sol, b, conv)
        if not ok:
            continue
        above = np.flatnonzero(np.isfinite(f_cur) & (f_cur >= f_max) & conv)
        if not above.size:
            # the guess's grid ends below f_max (a deeper path is asked for): continue the branch from its last
            # points, as the cold start's march would (None: it cannot, the caller starts cold)
            return _warm_extended(sol, sigma, w, pore, f_max, tol, u, f_cur, a_cur, b, conv, n_steps, guess, t0,
                                  nfev)
        m = int(above[0]) + 1
        m = m + int(np.argmin(np.concatenate([conv[m:], [False]])))
        # an answer within SAME_BRANCH_TOL of the guess at every point (a Jacobian column's step) is the guess's
        # branch by the check's own measure: not checked again (the other branches lie 10⁴× farther, see there)
        moved = np.abs(f_cur[:m] - guess.f[:m]) > SAME_BRANCH_TOL * (1.0 + np.abs(guess.f[:m]))
        off, n_ = (_off_branch(sol, u[:m], f_cur[:m], None if a_cur is None else a_cur[:m], tol) if moved.any()
                   else ("", 0))
        nfev += n_
        if off:  # a solution of another branch at some u: not the one the cold start traces (it decides)
            return f"warm start ({n_steps} homotopy step(s)) dropped: {off}"
        res = _result(sigma, w, pore, u[:m].copy(), f_cur[:m], _take(b, m), 0, "warm", t0, nfev,
                      f"warm start, {n_steps} homotopy step(s)", solver=sol)
        res.interpolation_error = guess.interpolation_error
        if m == u.size:  # the next warm start from this branch reuses its predictor values
            res._lin_pred = (u, fl_prev)
        return res
    return None


#: a warm start's point whose f̃ is farther than this (relative, 1 + |f̃|) from the point the cold start's continuation
#: reaches from the three before it is a solution of another branch (measured: the same branch agrees to 3e-7 at
#: f̃ ~ 280; the other branch at σ̃ 0.05, w̃ 1.0, R̃_pore 10 was 0.33 away)
SAME_BRANCH_TOL = 1e-5


def _off_branch(sol, u, f, aux, tol):
    """Does a warm start's answer (points u, f̃, aux on the guess's grid, all converged) leave the branch the cold
    start traces?  Newton at a fixed u converges to whichever solution its predictor is nearest; near a fold (close
    to the branch splitting, or beyond it) that can be a solution of another branch, which the cold start's
    continuation would never reach (measured at σ̃ 0.05, R̃_pore 10: warm from w̃ 0.5 to 1.0, f̃ off by 0.33 to 2.9
    from u = 1.52 on, where the cold start's branch runs on; to 1.0043 beyond the splitting, where the cold start
    refuses).  Every point the cold start's march would not have accepted as the next step after the three before
    it (its predictor test: quadratic extrapolation within ``sol.pred_tol``, else 3e-2, relative) is checked by that
    march itself from those three points to its u (:func:`_march_u`, adaptive steps): when it turns back, or reaches
    u at a f̃ farther than SAME_BRANCH_TOL, the answer is not the cold start's.  Points that pass the test (the
    march would have accepted them) are not re-solved.  Returns (message or "", lanes integrated)."""
    pt = sol.pred_tol if sol.pred_tol is not None else 3e-2
    nfev = 0
    if u.size < 4:
        return "", nfev
    # the march's predictor for every point at once: the parabola through the three points before it (Lagrange form)
    x0, x1, x2, x = u[:-3], u[1:-2], u[2:-1], u[3:]
    pred = (f[:-3] * (x - x1) * (x - x2) / ((x0 - x1) * (x0 - x2)) + f[1:-2] * (x - x0) * (x - x2) / ((x1 - x0) * (x1 - x2))
            + f[2:-1] * (x - x0) * (x - x1) / ((x2 - x0) * (x2 - x1)))
    for i in 3 + np.flatnonzero(~(np.abs(f[3:] - pred) <= pt * (1.0 + np.abs(f[3:])))):
        ue, fe, _, reason, n = _march_u(sol, u[i - 3:i], f[i - 3:i], None if aux is None else aux[i - 3:i],
                                        math.inf, float(u[i]), tol)
        nfev += n
        if reason == "turns":
            return f"the cold start's continuation turns back before u = {u[i]:.4f}", nfev
        if not (abs(ue[-1] - u[i]) < 1e-9 and abs(fe[-1] - f[i]) <= SAME_BRANCH_TOL * (1.0 + abs(f[i]))):
            return (f"at u = {u[i]:.4f} the warm start's f = {f[i]:.6g} is another branch's (the cold start's "
                    f"continuation reaches f = {fe[-1]:.6g})"), nfev
    return "", nfev


def _warm_extended(sol, sigma, w, pore, f_max, tol, u, f, aux, b, conv, n_steps, guess, t0, nfev):
    """A converged warm start whose grid ends below ``f_max``, continued by :func:`_march_u` from its last three
    points to 1.3·f_max + 1 (the cold start's end), the new points solved once more together (their shots); the
    reason (str) when the guess's grid holds points of another branch (:func:`_off_branch`);
    None when a point of the guess's grid did not converge or the march does not reach f_max (the caller starts
    cold and says why)."""
    if not (conv.all() and u.size >= 3 and np.all(np.isfinite(b.h0))):
        return None
    off, nfev_off = _off_branch(sol, u, f, aux, tol)
    nfev += nfev_off
    if off:
        return f"warm start ({n_steps} homotopy step(s)) dropped: {off}"
    u_top = math.log(pore) - 1e-4
    tail = slice(u.size - 3, u.size)
    ue, fe, ae, reason, n2 = _march_u(sol, u[tail], f[tail], None if aux is None else aux[tail],
                                      1.3 * float(f_max) + 1.0, u_top, tol)
    nfev += n2
    if reason != "f_max" or ue.size < 2 or not fe[-1] >= f_max:
        return None
    un, fn, an = ue[1:], fe[1:], None if ae is None else ae[1:]
    fn, bn, cn, n3, an = sol.newton(un, fn, an, tol)
    nfev += n3
    if not (cn.all() and np.all(np.isfinite(bn.h0))):
        return None
    cat = lambda a_, b_: None if a_ is None or b_ is None else np.concatenate([a_, b_])
    shot = SimpleNamespace(h0=cat(b.h0, bn.h0), psi_rim=cat(b.psi_rim, bn.psi_rim),
                           max_abs_psi=cat(b.max_abs_psi, bn.max_abs_psi), aux=cat(getattr(b, "aux", None), an),
                           jac=cat(getattr(b, "jac", None), getattr(bn, "jac", None)))
    res = _result(sigma, w, pore, np.concatenate([u, un]), np.concatenate([f, fn]), shot, 0, "warm", t0, nfev,
                  f"warm start, {n_steps} homotopy step(s), grid continued by {un.size} point(s) to f_max",
                  solver=sol)
    res.interpolation_error = guess.interpolation_error
    return res


def _with_linear_piece(res: OriginBranch, n: int = 40) -> OriginBranch:
    """Add the linear-theory piece for u < u_min (exact as c → 0) and its mismatch at u_min."""
    if not res.success:
        return res
    lin = LinearProblem(res.sigma, res.w, res.pore)
    u0 = float(res.u[0])
    ul = -np.geomspace(1e7, -u0, n + 1)
    h, f = lin.h0_f_of_logc(ul)
    h, f = np.asarray(h, float), np.asarray(f, float)
    res.u_lin, res.h0_lin, res.f_lin = ul[:-1], h[:-1], f[:-1]
    res.joint_error = float(abs(f[-1] - res.f[0]))
    return res


def origin_branch(sigma: float, w: float, pore: float, f_max: float, u_min: float = -30.0, tol: float = 1e-10,
                  guess: OriginBranch | None = None, dt: float = DEFAULT_DT, refine: bool = True,
                  method: str = "auto", homotopy: tuple = (1, 4, 16), interp_tol: float | None = None) -> OriginBranch:
    """The branch connected to the origin from c = e^u_min up to f̃ = ``f_max`` (see module doc).

    ``refine``: on a cold start, add the mid-points (where the spline error was measured) to the grid —
    four times the accuracy for twice the points (and twice the cost of later warm starts).
    ``method``: "single" (single shooting, refused beyond R_pore/λ = 25; its digits are gone beyond
    ≈ :data:`SINGLE_SHOOTING_MAX_PORE_OVER_LAMBDA`), "multiple" (multiple shooting, refused beyond
    :data:`MAX_PORE_OVER_LAMBDA`) or "auto" = "multiple" (also 2–3x faster than single shooting at
    moderate tension, where many short segments mean few sequential RK4 steps; single shooting is kept
    for comparison and for the callers that pass it).
    ``homotopy``: the numbers of homotopy steps a warm start tries, in turn, before it falls back to the cold start
    (a failed attempt costs about its steps' Newton solves: at R_pore/λ 30 a 16-step homotopy took 4× a cold start,
    and the three failed attempts before a refusal 2× the cold start that then refuses; the adhesive fit passes
    (1, 4)).
    ``interp_tol`` (f̃; None: off): a cold start's grid gets exact points where its splines miss the branch by more
    than this (:func:`refine_grid`, instead of ``refine``'s doubling); its ``interpolation_error`` is then the
    largest measured mid-point error.  A warm start keeps its guess's grid."""
    homotopy = tuple(int(n) for n in homotopy)
    if not homotopy or min(homotopy) < 1:
        raise InputError(f"homotopy: expected positive step counts, got {homotopy!r}")
    if interp_tol is not None and not interp_tol > 0:
        raise InputError(f"interp_tol: expected a positive spline tolerance or None, got {interp_tol!r}")
    res = _origin_branch(sigma, w, pore, f_max, u_min, tol, guess, dt, refine, method, homotopy, interp_tol)
    res.dt = float(dt)
    return _with_linear_piece(res)


def _origin_branch(sigma, w, pore, f_max, u_min, tol, guess, dt, refine=True, method="auto", homotopy=(1, 4, 16),
                   interp_tol=None):
    sigma, w, pore = check_problem(sigma, w, pore)
    f_max = check_positive("f_max", f_max)
    u_min = check_finite("u_min", u_min)
    if method not in METHODS:
        raise InputError(f"method: expected one of {METHODS}, got {method!r}")
    if not u_min < math.log(pore) - 1.0:
        raise InputError(f"u_min: expected u_min < ln(pore) - 1 = {math.log(pore) - 1:.4g}, got {u_min!r}")
    t0 = time.perf_counter()
    ratio = pore * math.sqrt(sigma)
    usable = (guess is not None and guess.success and guess.pore == pore and guess.u.size >= 4
              and guess.u[0] == u_min)
    if method == "auto":
        multi = True
    else:
        multi = method == "multiple"
    limit = MAX_PORE_OVER_LAMBDA if multi else MAX_SINGLE_PORE_OVER_LAMBDA
    if ratio > limit:
        return _result(sigma, w, pore, np.empty(0), np.empty(0), None, 3, "none", t0, 0,
                       f"R_pore/lambda = {ratio:.3g} > {limit:g} ({'multiple' if multi else 'single'} shooting)")
    solver = _Multi(sigma, w, pore, u_min, dt) if multi else _Single(sigma, w, pore, dt)
    if usable and (guess.method == solver.method) and (not multi or _Multi.fits(guess, sigma, u_min, dt)):
        res = _warm(sigma, w, pore, f_max, tol, guess, dt, t0, homotopy)
        if isinstance(res, OriginBranch):
            return res
        if isinstance(res, str):  # the warm answer was another branch's: the cold start decides, and says so
            cold = _cold(sigma, w, pore, f_max, u_min, tol, dt, t0, refine, solver, interp_tol)
            cold.message += f" ({res})"
            return cold
    return _cold(sigma, w, pore, f_max, u_min, tol, dt, t0, refine, solver, interp_tol)


def _take(b, n):
    """The first n lanes of a shot (the fields _result reads)."""
    aux, jac = getattr(b, "aux", None), getattr(b, "jac", None)
    return SimpleNamespace(h0=b.h0[:n], psi_rim=b.psi_rim[:n], max_abs_psi=b.max_abs_psi[:n],
                           aux=None if aux is None else aux[:n], jac=None if jac is None else jac[:n])


# ----------------------------------------------------------------------------- multiple shooting
SEGMENT_T = 8.0  # longest segment in t at the seed: arclength ≤ ℓ·8 ≤ 4λ, growth ≤ e⁴ per segment
SEGMENT_T_SHORT = 2.0  # segments this short while there are at most MAX_SHORT_SEGMENTS of them: fewer
MAX_SHORT_SEGMENTS = 12  # sequential steps per Newton iteration (the numpy overhead per step dominates)
CHORD_RATE = 0.1  # a point keeps its Jacobian while each chord step cuts its residual by this factor
_CORE = (0, 1, 3, 4)  # (ψ, ρ, p_ψ, p_ρ): the state components that feed back; z and the energy are quadratures


def _t_flat(rho, c, sigma, beta=3.0):
    """t(ρ) of the flat membrane from the contact radius c: dt = dρ (1/(βρ) + 1/ℓ)."""
    return np.log(rho / c) / beta + (rho - c) / step_scale(sigma)


def _rho_flat(t, c, sigma, beta=3.0):
    """Inverse of :func:`_t_flat` for t ≥ 0 (vectorised): Newton in x = ln ρ.  t(x) = (x − ln c)/β + (eˣ − c)/ℓ is
    increasing and convex, so Newton from a point right of the root decreases monotonically onto it; the start is
    the smaller of the two upper bounds each term alone gives, x ≤ ln c + βt and x ≤ ln(c + ℓt).  To the last digits
    (steps below 4 ulp of x) in ≤ 10 iterations over c = e⁻³⁰…10, t = 0…10³, σ̃ = 0…10⁴ (the bisection before it
    took 80); relative differences to that bisection ≤ 1e-14 there (tests/core/test_rho_flat.py)."""
    ell = step_scale(sigma)
    lc = np.log(c) + 0.0 * np.asarray(t, float)
    tt = np.maximum(np.asarray(t, float) + 0.0 * lc, 0.0)
    cc = np.exp(lc)
    x = np.minimum(lc + beta * tt, np.log(cc + ell * tt))
    for _ in range(60):
        ex = np.exp(x)
        step = ((x - lc) / beta + (ex - cc) / ell - tt) / (1.0 / beta + ex / ell)
        x = np.maximum(x - np.maximum(step, 0.0), lc)
        if not np.any(step > 4.0 * np.spacing(np.maximum(np.abs(x), 1.0))):
            break
    return np.exp(x)


def _lu_solve(A, b):
    """Solution of A x = b by LU with partial pivoting (scipy; NaN when A is singular or not finite).
    One small system at a time: numpy's batched solve runs multi-threaded BLAS that was 20x slower on
    this loaded 2-core machine than scipy's LU on (106 x 106) systems."""
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        return np.full(b.shape, np.nan)
    lu, piv = lu_factor(A, check_finite=False)
    if not np.all(np.abs(np.diag(lu)) > 1e-300):
        return np.full(b.shape, np.nan)
    return lu_solve((lu, piv), b, check_finite=False)


def _node_scale(X):
    """Scale of the node states (…, 4): (1 + |x|)·min(1, ρ).  Near a tiny contact radius every core
    component is O(ρ) (ψ ≈ α + O(f̃ ρ ln ρ), p_ψ, p_ρ alike), so tolerances and finite-difference steps
    there must be relative to ρ — with absolute ones, the solution at u = −30 passed for the one at
    u = −29.5 (the residual differences are O(c))."""
    rho = np.clip(np.abs(X[..., 1:2]), 1e-300, 1.0)
    return (1.0 + np.abs(X)) * rho


def _solve_many(A, b):
    """x with A[i] x[i] = b[i] for a stack of systems (NaN rows where singular).  Small systems: numpy's
    batched solve; large ones (m > 64) one scipy LU at a time (the batched solve runs multi-threaded BLAS
    that was 20x slower on this loaded 2-core machine at m = 106)."""
    if A.shape[0] == 0:
        return np.zeros(b.shape)
    if A.shape[1] <= 64 and np.all(np.isfinite(A)) and np.all(np.isfinite(b)):
        try:
            return np.linalg.solve(A, b[..., None])[..., 0]
        except np.linalg.LinAlgError:
            pass
    return np.array([_lu_solve(a, v) for a, v in zip(A, b)])


class _Multi:
    """Multiple shooting in t (the variable of :mod:`nanodrum.batchshoot`) for points of the origin branch.

    Per point (u = ln c, contact curvature k = cos³α − √w̃): unknowns f̃, the total length T in t and the
    core states X_j = (ψ, ρ, p_ψ, p_ρ) at the interior nodes t_j = j T/M (j = 1 … M−1); conditions: the
    state after segment j−1 equals X_j (4 each), and at t = T ρ = R̃_pore and ψ = 0 (the rim).  Every
    segment starts with its own z = E = 0 (quadratures, summed afterwards).  Each segment spans at most
    :data:`SEGMENT_T` in t (≤ 4λ of arclength: growth e⁴ instead of exp(R_pore/λ) over the whole
    profile), with N fixed RK4 steps of length T/(M N) ≤ dt; all segments of all points, and their
    finite-difference perturbations, are integrated as one batch.  Newton on the (4M−2)-square system
    per point (row and column equilibrated dense LU, batched over points); the Jacobian is refreshed only
    where the residual fell by less than a factor 1/CHORD_RATE (chord steps otherwise)."""

    method = "multiple shooting"
    # Newton converges from much farther here than in single shooting, and the march would space the
    # points by that alone: a candidate is also accepted only where the quadratic predictor was within
    # this relative error (the branch points are spline nodes: their spacing is the interpolation error)
    pred_tol = 3e-2

    def __init__(self, sigma, w, pore, u_min, dt, segment_t=None, M=None, N=None):
        self.sigma, self.w, self.pore, self.dt = sigma, w, pore, dt
        if M is None:
            T_max = float(_t_flat(pore, math.exp(u_min), sigma))
            if segment_t is None:
                M = max(int(math.ceil(T_max / SEGMENT_T)), min(int(math.ceil(T_max / SEGMENT_T_SHORT)),
                                                              MAX_SHORT_SEGMENTS), 1)
            else:
                M = max(1, int(math.ceil(T_max / segment_t)))
            N = max(2, int(math.ceil(T_max / M / dt)))
        self.M, self.N = int(M), int(N)

    @staticmethod
    def steps_for(guess, sigma, u_min, dt):
        """Steps per segment for a warm start at (σ̃, dt) from ``guess``: the guess's own at the same dt
        (the discretisation stays put inside a fit), else as many as a cold start would take."""
        if guess.dt == dt:
            return guess.n_steps_segment
        T_max = float(_t_flat(guess.pore, math.exp(u_min), sigma))
        return max(2, int(math.ceil(T_max / guess.n_segments / dt)))

    @staticmethod
    def fits(guess, sigma, u_min, dt):
        """Can a warm start at σ̃ keep the guess's segments?  Only when the new profile needs no more
        segments and its steps stay within 1.25 dt (else a cold start sets them anew)."""
        fresh = _Multi(sigma, guess.w, guess.pore, u_min, dt)
        T_max = float(_t_flat(guess.pore, math.exp(u_min), sigma))
        N = _Multi.steps_for(guess, sigma, u_min, dt)
        return (guess._aux is not None and fresh.M <= guess.n_segments
                and T_max / (guess.n_segments * N) <= 1.25 * dt)

    # aux per point: [T, X_1 (4), …, X_{M−1} (4)]
    def seed_aux(self, u):
        c = np.exp(u)
        T = _t_flat(self.pore, c, self.sigma)
        j = np.arange(1, self.M)
        rho = _rho_flat(T[:, None] * j[None, :] / self.M, c[:, None], self.sigma)
        X = np.stack([np.zeros_like(rho), rho, np.zeros_like(rho), 2.0 * self.sigma * rho], axis=-1)
        return np.concatenate([T[:, None], X.reshape(u.size, -1)], axis=1)

    def _flat_scale(self, u):
        """min(1, ρ) of the flat membrane at the nodes (n, M−1, 1) for contact radii e^u."""
        rho = self.seed_aux(np.asarray(u, float))[:, 1:].reshape(-1, self.M - 1, 4)[..., 1:2]
        return np.minimum(rho, 1.0)

    def encode(self, u, aux):
        """aux with the node states divided by min(1, ρ_flat) (smooth in u: near a tiny contact the
        states scale with ρ ∝ c, exponentially in u) — the form the continuation extrapolates."""
        aux = np.array(aux, float, copy=True)
        n = aux.shape[0]
        aux[:, 1:] = (aux[:, 1:].reshape(n, -1, 4) / self._flat_scale(u)).reshape(n, -1)
        return aux

    def decode(self, u, aux):
        aux = np.array(aux, float, copy=True)
        n = aux.shape[0]
        aux[:, 1:] = (aux[:, 1:].reshape(n, -1, 4) * self._flat_scale(u)).reshape(n, -1)
        return aux

    def for_sigma(self, aux, sigma_from):
        """Predictor of aux for this σ̃ from a solution at ``sigma_from`` (same w̃, pore, u): p_ρ of the
        tension term moved by 2 Δσ ρ; T scaled with 1/ℓ (nodes at the same fractions of the profile)."""
        aux = np.array(aux, float, copy=True)
        X = aux[:, 1:].reshape(aux.shape[0], -1, 4)
        X[..., 3] += 2.0 * (self.sigma - sigma_from) * X[..., 1]
        aux[:, 1:] = X.reshape(aux.shape[0], -1)
        aux[:, 0] *= step_scale(sigma_from) / step_scale(self.sigma)
        return aux

    def _shoot(self, u, f, T, X, pert):
        """Integrate every segment of the points; pert (bool per point): also the 6 perturbed copies
        (f̃, T, 4 core states).  Returns (end states (6, n, M), perturbed ends (6, n_p, M, 6), steps)."""
        n, M, N = u.size, self.M, self.N
        c = np.exp(u)
        k = contact_curvature(u, self.w)
        ip = np.flatnonzero(pert)
        df = 1e-7 * (1.0 + np.abs(f[ip]))
        dT = 1e-7 * T[ip]
        dX = 1e-7 * _node_scale(X[ip])  # (n_p, M-1, 4)
        # lane blocks: (n, M) base, then (n_p, M, 6) perturbed
        fb = np.repeat(f[:, None], M, axis=1)
        Tb = np.repeat(T[:, None], M, axis=1)
        y = np.zeros((6, n, M))
        y[:, :, 0] = start_state(u, k, f, self.sigma)
        for a, comp in enumerate(_CORE):
            y[comp, :, 1:] = X[:, :, a]
        npn = ip.size
        fp = np.repeat(fb[ip][:, :, None], 6, axis=2)
        Tp = np.repeat(Tb[ip][:, :, None], 6, axis=2)
        fp[:, :, 0] += df[:, None]
        Tp[:, :, 1] += dT[:, None]
        yp = np.repeat(y[:, ip][..., None], 6, axis=3)  # (6, n_p, M, 6)
        yp[:, :, 0, 0] = start_state(u[ip], k[ip], f[ip] + df, self.sigma)
        for a, comp in enumerate(_CORE):
            yp[comp, :, 1:, 2 + a] += dX[:, :, a]
        c2b = np.repeat((c * c)[:, None], M, axis=1)
        c2p = np.repeat(c2b[ip][:, :, None], 6, axis=2)
        skip_b = np.zeros((n, M), int)
        skip_b[:, 0] = 2
        skip_p = np.repeat(skip_b[ip][:, :, None], 6, axis=2)
        Y = np.concatenate([y.reshape(6, -1), yp.reshape(6, -1)], axis=1)
        F = np.concatenate([fb.ravel(), fp.ravel()])
        h = np.concatenate([Tb.ravel(), Tp.ravel()]) / (M * N)
        sh = shoot_segments(Y, F, h, N, self.sigma, c2=np.concatenate([c2b.ravel(), c2p.ravel()]),
                            skip=np.concatenate([skip_b.ravel(), skip_p.ravel()]))
        nb = n * M
        base = SimpleNamespace(y=sh.y[:, :nb].reshape(6, n, M), maxpsi=sh.max_abs_psi[:nb].reshape(n, M),
                               maxrho=sh.max_rho[:nb].reshape(n, M), pen=sh.tip_penetration[:nb].reshape(n, M),
                               finite=sh.finite[:nb].reshape(n, M))
        Yp = sh.y[:, nb:].reshape(6, npn, M, 6)
        return base, Yp, (df, dT, dX), n * M + npn * M * 6

    def _residual(self, base, X):
        n, M = X.shape[0], self.M
        E = base.y
        r = np.empty((n, 4 * (M - 1) + 2))
        for j in range(M - 1):
            r[:, 4 * j:4 * j + 4] = np.stack([E[comp, :, j] for comp in _CORE], axis=1) - X[:, j, :]
        r[:, -2] = E[1, :, M - 1] - self.pore
        r[:, -1] = E[0, :, M - 1]
        return r

    def _scales(self, f, T, X):
        n, M = X.shape[0], self.M
        row = np.empty((n, 4 * (M - 1) + 2))
        row[:, :-2] = _node_scale(X).reshape(n, -1)
        row[:, -2] = max(1.0, self.pore)
        row[:, -1] = 1.0
        col = np.empty_like(row)
        col[:, 0] = 1.0 + np.abs(f)
        col[:, 1] = T
        col[:, 2:] = row[:, :-2]
        return row, col

    def _jacobian(self, base, Yp, deltas, ip):
        M = self.M
        df, dT, dX = deltas
        E = base.y[:, ip]  # (6, n_p, M)
        D = (Yp - E[..., None])  # (6, n_p, M, 6)
        m = 4 * (M - 1) + 2
        J = np.zeros((ip.size, m, m))
        for j in range(M):
            rows = [1, 0] if j == M - 1 else list(_CORE)
            r0 = m - 2 if j == M - 1 else 4 * j
            for a, comp in enumerate(rows):
                J[:, r0 + a, 0] = D[comp, :, j, 0] / df
                J[:, r0 + a, 1] = D[comp, :, j, 1] / dT
                if j >= 1:
                    for b in range(4):
                        J[:, r0 + a, 2 + 4 * (j - 1) + b] = D[comp, :, j, 2 + b] / dX[:, j - 1, b]
            if j >= 1:
                for b in range(4):
                    J[:, 4 * (j - 1) + b, 2 + 4 * (j - 1) + b] -= 1.0
        return J

    def newton(self, u, f, aux, tol, maxit=12, jac=None):
        """Newton for every point at once; returns (f, shot, converged, lanes integrated, aux).

        ``jac`` (optional, per point): Jacobians from a nearby solve (``shot.jac`` of an earlier call) to
        start with chord steps; a chord step that does not lower the residual is taken back and the
        point gets a fresh finite-difference Jacobian."""
        n, M = u.size, self.M
        m = 4 * (M - 1) + 2
        f = np.asarray(f, float).copy()
        aux = np.array(aux, float, copy=True)
        T, X = aux[:, 0].copy(), aux[:, 1:].reshape(n, M - 1, 4).copy()
        nfev = 0
        Jac = np.full((n, m, m), np.nan) if jac is None else np.array(jac, float, copy=True)
        need = ~np.isfinite(Jac).all(axis=(1, 2))
        used_old = np.zeros(n, bool)  # the last step used a Jacobian from an earlier iterate
        g_prev = np.full(n, np.inf)
        fP, TP, XP = f.copy(), T.copy(), X.copy()
        base, stale = None, True
        ok = np.ones(n, bool)
        for _ in range(maxit):
            base, Yp, deltas, lanes = self._shoot(u, f, T, X, need)
            nfev += lanes
            stale = False
            ip = np.flatnonzero(need)
            if ip.size:
                Jac[ip] = self._jacobian(base, Yp, deltas, ip)
            r = self._residual(base, X)
            row, col = self._scales(f, T, X)
            g = np.max(np.abs(r / row), axis=1)
            fin = np.isfinite(g) & base.finite.all(axis=1)
            revert = ok & used_old & (~fin | ~(g < g_prev))  # a chord step that did not help: back, fresh J
            ok &= fin | revert
            go = ok & ~(g < tol) & ~revert  # points still to be corrected (failed points stay where they are)
            if revert.any():
                f[revert], T[revert], X[revert] = fP[revert], TP[revert], XP[revert]
                stale = True
            if not go.any():
                if revert.any():
                    need, used_old = revert, np.zeros(n, bool)
                    continue
                break
            rhs_ = -(r / row)
            step = np.zeros((n, m))
            gi = np.flatnonzero(go)
            # the equilibrated systems of the points still to be corrected only (the same elementwise operations)
            A = Jac[gi] / row[gi, :, None] * col[gi, None, :]
            step[gi] = _solve_many(A, rhs_[gi]) * col[gi]
            bad = ~np.isfinite(step).all(axis=1)
            ok &= ~bad
            step[bad | ~go] = 0.0
            go &= ~bad
            lim = np.maximum(np.abs(step[:, 0]) / (0.5 * (1.0 + np.abs(f))), np.abs(step[:, 1]) / (0.5 * T))
            step *= np.minimum(1.0, 1.0 / np.maximum(lim, 1e-300))[:, None]
            fP[go], TP[go], XP[go] = f[go], T[go], X[go]
            f = f + step[:, 0]
            T = T + step[:, 1]
            X = X + step[:, 2:].reshape(n, M - 1, 4)
            stale = True
            used_old = go & ~need
            need = (go & ~(g <= CHORD_RATE * g_prev)) | revert
            g_prev = np.where(go, g, g_prev)
        if stale:
            base, _, _, lanes = self._shoot(u, f, T, X, np.zeros(n, bool))
            nfev += lanes
            r = self._residual(base, X)
            row, _ = self._scales(f, T, X)
            g = np.max(np.abs(r / row), axis=1)
            ok &= np.isfinite(g) & base.finite.all(axis=1)
        # the first crossing of the rim is the end: no earlier step at ρ ≥ R̃_pore
        inside = np.all(base.maxrho < self.pore * (1.0 + 1e-12), axis=1) & np.all(
            base.y[1, :, :-1] < self.pore, axis=1)
        conv = ok & (g < tol) & inside
        z = base.y[2]  # (n, M)
        off = np.concatenate([np.zeros((n, 1)), np.cumsum(z, axis=1)[:, :-1]], axis=1)
        c = np.exp(u)
        shot = SimpleNamespace(h0=np.where(conv, 0.5 * c * c + z.sum(axis=1), np.nan),
                               psi_rim=np.where(ok, base.y[0, :, -1], np.nan),
                               max_abs_psi=np.max(base.maxpsi, axis=1),
                               tip_penetration=np.max(off + base.pen, axis=1),
                               energy_free=base.y[5].sum(axis=1), residual=g, aux=None, jac=Jac)
        aux_out = np.concatenate([T[:, None], X.reshape(n, -1)], axis=1)
        shot.aux = aux_out
        return f, shot, conv, nfev, aux_out


# ----------------------------------------------------------------------------- instrument
@dataclass
class InstrumentPath:
    """Tip states at base positions Z̃ on approach and retraction (scaled)."""

    k_c: float
    Z_approach: np.ndarray
    h0_approach: np.ndarray
    f_approach: np.ndarray
    contact_approach: np.ndarray  # bool: on the branch (False: free, f̃ = 0)
    Z_retract: np.ndarray
    h0_retract: np.ndarray
    f_retract: np.ndarray
    contact_retract: np.ndarray
    snap_on: list  # (Z, h0_from, f_from, h0_to, f_to) per jump on approach
    snap_off: list  # same on retraction; the last one with h0_to = Z, f_to = 0 is the detachment
    covered: bool  # the branch reaches the largest requested Z
    Z_top: float

    @property
    def pull_off_force(self) -> float:
        """Lowest force on retraction (scaled): the adhesion peak the instrument records; 0 when the
        membrane never pulls (the free cantilever reads zero)."""
        f = self.f_retract[self.contact_retract]
        return float(min(f.min(), 0.0)) if f.size else 0.0


def instrument_path(branch: OriginBranch, k_c: float, Z_approach, Z_retract=None, n_per_interval: int = 12):
    """Approach/retraction states for base positions Z̃ (arrays, any order); retraction starts where the
    approach ended (the largest approach Z̃).  ``k_c`` is the scaled cantilever stiffness k_c R_tip²/(πκ)."""
    k_c = check_positive("k_c", k_c)
    Za = np.asarray(Z_approach, float)
    Zr = Za.copy() if Z_retract is None else np.asarray(Z_retract, float)
    if not (np.all(np.isfinite(Za)) and np.all(np.isfinite(Zr))):
        raise InputError("Z_approach/Z_retract: expected finite base positions")
    _, hh, ff = branch.dense(n_per_interval)
    Zb = hh + ff / k_c
    top = float(max(Za.max(initial=0.0), Zr.max(initial=0.0)))
    # approach: first branch point with Z(s) >= Z; running maximum makes the search a sorted lookup
    run = np.maximum.accumulate(Zb)
    covered = bool(run[-1] >= top)

    def on_branch_first(Zq):
        j = np.searchsorted(run, Zq, side="left")  # first index with run >= Zq
        j = np.clip(j, 1, Zb.size - 1)
        # the crossing lies between j-1 and j on the rising piece Zb[j-1] < Zq <= Zb[j]
        z0, z1 = Zb[j - 1], Zb[j]
        s = np.where(z1 != z0, (Zq - z0) / np.where(z1 != z0, z1 - z0, 1.0), 1.0)
        s = np.clip(s, 0.0, 1.0)
        return hh[j - 1] + s * (hh[j] - hh[j - 1]), ff[j - 1] + s * (ff[j] - ff[j - 1]), j

    ha = np.where(Za < 0, Za, 0.0)
    fa = np.zeros_like(Za)
    ca = Za >= 0
    if ca.any():
        h_, f_, _ = on_branch_first(Za[ca])
        ha[ca], fa[ca] = h_, f_
    # the deepest state reached: index on the branch for the top approach position
    _, _, jt = on_branch_first(np.array([min(top, run[-1])]))
    jt = int(jt[0])
    # retraction: last index s <= jt with Z(s) <= Z, i.e. a running minimum from jt backwards
    back = Zb[:jt + 1][::-1]
    runmin = np.minimum.accumulate(back)  # non-increasing
    # first position (from the top, going back) where back <= Zq: m = 0 holds at the top, m = back.size
    # means nothing is left (detached, free cantilever at Zq)
    m = np.searchsorted(-runmin, -Zr, side="left")
    free_ = m >= back.size
    top_ = m == 0
    j1 = np.clip(jt - m, 0, max(jt - 1, 0))  # branch index with Z <= Zq; j1 + 1 has Z > Zq
    z0, z1 = Zb[j1], Zb[np.minimum(j1 + 1, Zb.size - 1)]
    s_ = np.where(z1 != z0, (Zr - z0) / np.where(z1 != z0, z1 - z0, 1.0), 0.0)
    j2 = np.minimum(j1 + 1, Zb.size - 1)
    hr = np.where(free_, Zr, np.where(top_, hh[jt], hh[j1] + s_ * (hh[j2] - hh[j1])))
    fr = np.where(free_, 0.0, np.where(top_, ff[jt], ff[j1] + s_ * (ff[j2] - ff[j1])))
    cr = ~free_ & (top_ | (j1 > 0) | (Zr >= 0))
    scale = 1e-9 * (1.0 + float(np.max(np.abs(hh))) + float(np.max(np.abs(ff))))
    real = lambda js: [j for j in js if abs(j[3] - j[1]) + abs(j[4] - j[2]) > scale]  # drop round-off "jumps"
    snap_on = real(_jumps(Zb, hh, ff, run, forward=True, upto=jt))
    snap_off = real(_jumps(Zb[:jt + 1], hh[:jt + 1], ff[:jt + 1], None, forward=False))
    return InstrumentPath(k_c, Za, ha, fa, ca, Zr, hr, fr, cr, snap_on, snap_off, covered, float(run[-1]))


def _gaps(rec):
    """(i, j) for every run of False in ``rec`` preceded by a True at i; j is the next True (or
    rec.size when the run reaches the end)."""
    r = np.concatenate([np.asarray(rec, bool), [True]])
    starts = np.flatnonzero(r[:-1] & ~r[1:])  # last record before a gap
    ends = np.flatnonzero(~r[:-1] & r[1:]) + 1  # next record after a gap (rec.size: none)
    return list(zip(starts.tolist(), ends[np.searchsorted(ends, starts, side="right")].tolist()))


def _jumps(Zb, hh, ff, run, forward, upto=None):
    """Jumps along the path: forward at new maxima of Z (approach), backward at new minima (retraction).
    A jump joins the last record point before a gap of non-records to the first record after it; going
    back with no record left, the tip detaches to the free state at that Z."""
    out = []
    if forward:
        n = (upto if upto is not None else Zb.size - 1) + 1
        for i, j in _gaps(Zb[:n] >= run[:n]):
            if j < n:
                out.append((float(Zb[i]), float(hh[i]), float(ff[i]), float(hh[j]), float(ff[j])))
        return out
    back = Zb[::-1]
    n = back.size
    for i, j in _gaps(back <= np.minimum.accumulate(back)):
        a = n - 1 - i
        if j < n:
            b = n - 1 - j
            out.append((float(Zb[a]), float(hh[a]), float(ff[a]), float(hh[b]), float(ff[b])))
        else:
            out.append((float(Zb[a]), float(hh[a]), float(ff[a]), float(Zb[a]), 0.0))
    return out
