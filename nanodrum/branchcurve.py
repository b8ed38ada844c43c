"""Curve method "branch": f̃(h̃0) on the origin branch, traced by contact radius and polished per point.

Scope: for (σ̃, w̃, R̃_pore) and an array of indentations h̃0 (scaled units), the force of the exact
nonlinear theory on the branch connected to the flat membrane (the only branch for w̃ = 0), with a
per-point error estimate, status and method.  Used through
``nanodrum.curve.force_indentation(..., method="branch")``.

Method.

1. **Trace** — :func:`nanodrum.origin.origin_branch` (batched multiple shooting, natural continuation
   in u = ln c) from u_start up to a force beyond the largest requested indentation, at the coarse step
   ``4·dt`` (its points are only the predictor: the spline of its (u, h̃0, f̃) points and of the
   multiple-shooting unknowns gives u, f̃ and the node states at each requested h̃0).  u_start is the
   linear theory's ln c at 0.8 of the smallest requested h̃0, kept in [−30, −5] (the linear theory is
   the seed of the trace; below −30 the march in u would take many rounds).  When the traced branch
   ends below the largest h̃0, the trace is repeated with a 4x larger force limit (up to 3 times).
2. **Direct points** — indentations below the traced branch (contact radii below e^u_start, tiny
   forces): the linear theory is the predictor there (exact as c → 0), solved by a separate batched
   multiple-shooting solver whose segments reach the smallest contact radius.  Contact radii below
   e^:data:`U_DIRECT_MIN` are not shot (the segment count grows like |ln c|): collocation.
3. **Polish** — per requested h̃0 a batched secant iteration in u: the point solve of the branch's own
   solver (Newton on the rim and continuity conditions at fixed u, step ``dt``) gives the exact h̃0(u)
   and f̃(u); u moves by −(h̃0(u) − h̃0_target)/(dh̃0/du) (derivative from the spline) until the
   first-order force correction s·(h̃0_target − h̃0(u)), s = df̃/dh̃0, is below 1e-10 relative; the
   returned force includes that correction.
4. **Error estimate per point** — the polished points are solved once more at step 2·dt (Newton from
   the converged unknowns); the estimate is |f̃(dt) − f̃(2dt)| (RK4 asymptotics would give 1/15 of it;
   at tiny contact radii the measured error was 1/3 of it, so no factor is applied) plus the size of
   the last first-order correction, relative to f̃.  A point whose estimate
   exceeds ``rtol`` (default 1e-6), that did not converge, or that lies beyond the traced branch, is
   solved by collocation (``methods_used`` says "collocation (fallback: …)").

Beyond R_pore/λ = :data:`nanodrum.origin.MAX_PORE_OVER_LAMBDA` (origin_branch status 3) and wherever
the trace is refused (e.g. a branch turning back in c under strong adhesion, status 2) every point is
solved by collocation, with the reason in its message.  For w̃ > 0 the curve is the origin branch's
as long as h̃0 increases along it; a non-monotonic h̃0(u) is handed to collocation (reason stated).
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.interpolate import CubicSpline

from .batchshoot import DEFAULT_DT
from .linear import LinearProblem
from .origin import MAX_PORE_OVER_LAMBDA, _Multi, origin_branch

__all__ = ["branch_curve", "U_DIRECT_MIN", "U_START_RANGE"]

U_DIRECT_MIN = -250.0  # direct multiple shooting down to c = e^-250 (segments ∝ |ln c|); below: collocation
U_START_RANGE = (-30.0, -5.0)  # where the trace starts (clipped linear-theory ln c at 0.8 h0_min)
CORR_RTOL = 1e-10  # polish until the first-order force correction is below this (relative)
MAX_SECANT = 8
TRACE_DT_FACTOR = 4  # the trace (a predictor only) integrates with 4 dt: RK4 error 256x that at dt, ~1e-7
POLISH_TOL = 1e-12  # Newton tolerance of the point solves (scaled residual; near h0max, where f is steep in
# the rim angle, 1e-10 left force errors ~1e-9 that the step-doubling estimate does not see)
TRACE_TOL = 1e-8  # Newton tolerance of the trace (its points are a predictor; the polish solves to 1e-10)


def _linear_logc(lin: LinearProblem, h0: np.ndarray) -> np.ndarray:
    """ln c of the linear theory at each h̃0 (w̃ = 0 style monotone inversion on a grid, then secant
    refinement); NaN where the linear h̃0(ln c) does not cover h̃0."""
    top = lin.log_pore - 1e-6
    grid = np.unique(np.concatenate([-np.logspace(np.log10(-(top - 8.0)) if top - 8.0 < 0 else 0.0, 5, 60)[::-1],
                                     np.linspace(top - 8.0, top, 60)]))
    hg, _ = lin.h0_f_of_logc(grid)
    ok = np.isfinite(hg)
    grid, hg = grid[ok], hg[ok]
    # monotone prefix (w̃ = 0: h̃0 increases with c)
    keep = np.concatenate([[True], np.diff(hg) > 0])
    keep = np.logical_and.accumulate(keep)
    grid, hg = grid[keep], hg[keep]
    lh = np.log(np.maximum(hg, 1e-300))
    x = np.log(h0)
    u = np.interp(x, lh, grid, left=np.nan, right=np.nan)
    for _ in range(4):  # secant refinement in ln h0
        fin = np.isfinite(u)
        if not fin.any():
            break
        d = 1e-6 * np.maximum(1.0, np.abs(u[fin]))
        h1, _ = lin.h0_f_of_logc(u[fin])
        h2, _ = lin.h0_f_of_logc(u[fin] + d)
        slope = (np.log(h2) - np.log(h1)) / d
        step = (x[fin] - np.log(h1)) / slope
        u[fin] = np.minimum(u[fin] + np.clip(step, -2.0, 2.0) * np.where(np.isfinite(step), 1.0, np.nan), top)
    return u


def _polish(sol_fine, sol_coarse, u, f, aux, target, slope_h, slope_f, ntol, jac=None):
    """Secant iteration in u at fixed targets h̃0 (batched).  ``slope_h(u)``, ``slope_f(u)``: dh̃0/du and
    df̃/du of the predictor.  Returns dict of arrays (f, error estimate, converged, iterations) and the
    lanes integrated."""
    n = u.size
    u = u.copy()
    nfev = 0
    conv = np.zeros(n, bool)
    f_out = np.full(n, np.nan)
    corr = np.full(n, np.nan)
    iters = np.zeros(n, int)
    active = np.ones(n, bool)
    hh = np.full(n, np.nan)
    u_prev, h_prev = np.full(n, np.nan), np.full(n, np.nan)
    b = None
    if jac is None:  # NaN: a fresh finite-difference Jacobian; later iterations start from the last one
        m = 4 * (sol_fine.M - 1) + 2
        jac = np.full((n, m, m), np.nan)
    for it in range(MAX_SECANT):
        idx = np.flatnonzero(active)
        if not idx.size:
            break
        fj, b, cj, nj, aj = sol_fine.newton(u[idx], f[idx], aux[idx], ntol, jac=jac[idx])
        nfev += nj
        iters[idx] += 1
        f[idx], aux[idx] = np.where(cj, fj, f[idx]), np.where(cj[:, None], aj, aux[idx])
        jac[idx] = np.where(cj[:, None, None], b.jac, jac[idx])
        hj = b.h0
        dh_du = slope_h(u[idx])
        s = slope_f(u[idx]) / dh_du  # df/dh0 (predictor's; only multiplies the final, tiny correction)
        # secant slope from the last two exact solves where there are two (superlinear; the predictor's
        # slope alone converges linearly at the rate of its error)
        sec = (hj - h_prev[idx]) / (u[idx] - u_prev[idx])
        use = np.isfinite(sec) & (sec > 0) & (u[idx] != u_prev[idx])
        dh_du = np.where(use, sec, dh_du)
        u_prev[idx], h_prev[idx] = u[idx], np.where(cj, hj, np.nan)
        dh = target[idx] - hj
        cr = s * dh
        good = cj & np.isfinite(hj) & np.isfinite(cr) & (dh_du > 0) & (slope_h(u[idx]) > 0)
        done = good & (np.abs(cr) <= CORR_RTOL * np.maximum(np.abs(fj), 1e-300))
        f_out[idx[done]] = fj[done] + cr[done]
        corr[idx[done]] = np.abs(cr[done])
        hh[idx[done]] = hj[done]
        conv[idx[done]] = True
        active[idx[~good | done]] = False
        mv = good & ~done
        u[idx[mv]] = u[idx[mv]] + np.clip(dh[mv] / dh_du[mv], -0.5, 0.5)
    # step-error estimate: the same points at the coarse step, from the converged unknowns
    err = np.full(n, np.nan)
    ic = np.flatnonzero(conv)
    if ic.size:
        fc, bc, cc, nc, _ = sol_coarse.newton(u[ic], f_out[ic], aux[ic], ntol, jac=jac[ic])
        nfev += nc
        s = slope_f(u[ic]) / slope_h(u[ic])
        f_coarse = fc + s * (target[ic] - bc.h0)
        # RK4 asymptotics would make the error of the dt result 1/15 of this difference; at tiny contact
        # radii (direct points, u ~ -36) the measured ratio (against dt/2) was only 1/3, so none is applied
        step_err = np.abs(f_out[ic] - f_coarse)
        err[ic] = np.where(cc & np.isfinite(f_coarse), (step_err + corr[ic]) / np.abs(f_out[ic]), np.inf)
    return {"f": f_out, "error": err, "converged": conv, "iterations": iters, "u": u}, nfev


def branch_curve(prob, h0, tol: float = 1e-8, rtol: float = 1e-6, dt: float = DEFAULT_DT):
    """f̃(h̃0) on the origin branch for every h̃0 (see module doc); ``prob`` a
    :class:`nanodrum.nonlinear.NonlinearProblem` (its collocation is the fallback, at ``tol``).
    Returns a :class:`nanodrum.curve.CurveResult` with per-point ``error_estimate`` (relative force
    error), ``status`` (0 ok, 1 failed), messages, methods and the integrated lanes (``evaluations``)."""
    from .curve import CurveResult

    t0 = time.perf_counter()
    sigma, w, pore = prob.sigma, prob.w, prob.pore
    h0 = np.asarray(h0, dtype=float)
    P = h0.size
    f = np.full(P, np.nan)
    err = np.full(P, np.nan)
    ok = np.zeros(P, bool)
    msgs = [""] * P
    used = [""] * P
    nfev = 0
    ntol = min(POLISH_TOL, float(tol))
    info = {"trace": None, "direct_points": 0, "branch_points": 0, "fallback_points": 0}
    fallback = {}  # index -> reason

    ratio = pore * math.sqrt(sigma)
    lin = LinearProblem(sigma, w, pore)
    if ratio > MAX_PORE_OVER_LAMBDA:
        for i in range(P):
            fallback[i] = f"R_pore/lambda = {ratio:.4g} > {MAX_PORE_OVER_LAMBDA:g} (origin branch refuses, status 3)"
    else:
        ul = _linear_logc(lin, h0)
        fin = np.isfinite(ul)
        u_start = float(np.clip(np.nanmin(_linear_logc(lin, np.array([0.8 * h0.min()])))
                                if fin.any() else U_START_RANGE[0], *U_START_RANGE))
        if not np.isfinite(u_start):
            u_start = U_START_RANGE[0]
        # force limit: the linear theory is stiffer than the nonlinear one at w = 0; 1.1 x its force at the
        # largest h0 (the march overshoots to 1.3 f_max + 1), raised 4x while the branch ends short
        hi = float(h0.max())
        fl = lin.h0_f_of_logc(_linear_logc(lin, np.array([hi])))[1]
        f_max = float(fl[0]) * 1.1 if np.isfinite(fl).all() and fl[0] > 0 else 10.0 * (1.0 + sigma)
        br = None
        h_start = lin.h0_f_of_logc(np.array([u_start]))[0][0]
        if np.isfinite(h_start) and hi < 0.5 * h_start and u_start == U_START_RANGE[0]:
            # every point lies well below the trace's start: all are direct points, no trace needed
            f_max = math.nan
        for attempt in range(4 if np.isfinite(f_max) else 0):
            b_ = origin_branch(sigma, w, pore, f_max=f_max, u_min=u_start, tol=TRACE_TOL, dt=TRACE_DT_FACTOR * dt,
                               refine=False)
            nfev += b_.nfev
            if not b_.success and br is not None:
                break  # a retry with a larger force limit failed: keep the shorter branch that was traced
            br = b_
            if not br.success or np.max(br.h0) >= hi:
                break
            f_max *= 4.0
        if br is None:
            br = _NoTrace(u_start)
        info["trace"] = {"status": br.status, "message": br.message, "points": int(br.u.size),
                         "u_start": u_start, "f_max": f_max, "lanes": int(br.nfev), "time_s": br.time_s,
                         "segments": br.n_segments, "steps_per_segment": br.n_steps_segment,
                         "interpolation_error": br.interpolation_error}
        if not br.success:
            for i in range(P):
                fallback[i] = f"origin branch: status {br.status}: {br.message}"
        else:
            mono = bool(np.all(np.diff(br.h0) > 0))
            top = float(br.h0[-1]) if mono else float(br.h0[0])
            if not mono:  # only the rising prefix of h0(u) is used (w > 0 can fold in h0)
                k = int(np.argmin(np.concatenate([np.diff(br.h0) > 0, [False]])))
                top = float(br.h0[k])
            in_branch = (h0 >= br.h0[0]) & (h0 <= top)
            below = h0 < br.h0[0]
            for i in np.flatnonzero(~in_branch & ~below):
                fallback[i] = (f"h0 beyond the traced origin branch (h0 <= {top:.6g} traced"
                               + ("" if mono else ", h0 not increasing along the branch beyond") + ")")
            # ---- points on the traced branch
            ib = np.flatnonzero(in_branch)
            if ib.size:
                m = int(np.searchsorted(br.h0, top, side="right"))
                uu, hh, ff = br.u[:m], br.h0[:m], br.f[:m]
                sh, sf = CubicSpline(uu, hh), CubicSpline(uu, ff)
                dsh, dsf = sh.derivative(), sf.derivative()
                tracer = br.solver()
                # the error check at exactly twice the polish step (same segments, half the steps)
                coarse = _Multi(sigma, w, pore, None, 2.0 * dt, M=br.n_segments, N=2 * br.n_steps_segment)
                ua = np.interp(h0[ib], hh, uu)
                for _ in range(6):  # invert the h0 spline (Newton, bracketed by the nodes)
                    ua = np.clip(ua - (sh(ua) - h0[ib]) / dsh(ua), uu[0], uu[-1])
                aux_s = CubicSpline(uu, tracer.encode(uu, br._aux[:m]), axis=0)
                aux0 = tracer.decode(ua, aux_s(ua))
                fine = _Multi(sigma, w, pore, None, dt, M=br.n_segments, N=TRACE_DT_FACTOR * br.n_steps_segment)
                res, n_ = _polish(fine, coarse, ua, sf(ua), aux0, h0[ib], dsh, dsf, ntol)
                nfev += n_
                info["branch_points"] = int(ib.size)
                for j, i in enumerate(ib):
                    _take(i, j, res, f, err, ok, msgs, used, rtol, fallback, "branch (traced, polished)")
            # ---- points below the trace: direct, linear theory as predictor
            idr = np.flatnonzero(below)
            if idr.size:
                ud = ul[idr]
                deep = ~np.isfinite(ud) | (ud < U_DIRECT_MIN)
                for i in idr[deep]:
                    fallback[i] = (f"contact radius below e^{U_DIRECT_MIN:g} (linear ln c = {ul[i]:.4g}): "
                                   "not shot")
                idr, ud = idr[~deep], ud[~deep]
            if idr.size:
                hd, fd = lin.h0_f_of_logc(ud)
                du = 1e-5
                # slopes at the moving u: from the linear theory at that u (exact as c -> 0)
                def slope_h(x):
                    a, _ = lin.h0_f_of_logc(x)
                    b_, _ = lin.h0_f_of_logc(x + du)
                    return (b_ - a) / du

                def slope_f(x):
                    _, a = lin.h0_f_of_logc(x)
                    _, b_ = lin.h0_f_of_logc(x + du)
                    return (b_ - a) / du
                fine = _Multi(sigma, w, pore, float(ud.min()), dt)
                fine = _Multi(sigma, w, pore, None, dt, M=fine.M, N=2 * ((fine.N + 1) // 2))  # even N
                coarse = _Multi(sigma, w, pore, None, 2.0 * dt, M=fine.M, N=fine.N // 2)
                res, n_ = _polish(fine, coarse, ud.copy(), fd.copy(), fine.seed_aux(ud), h0[idr], slope_h, slope_f,
                                  ntol)
                nfev += n_
                info["direct_points"] = int(idr.size)
                info["direct_solver"] = {"segments": fine.M, "steps_per_segment": fine.N}
                for j, i in enumerate(idr):
                    _take(i, j, res, f, err, ok, msgs, used, rtol, fallback, "branch (direct, below the trace)")
    # ---- fallback: collocation per point
    if fallback:
        idx = np.array(sorted(fallback))
        sols = prob.curve_h0(h0[idx], tol=tol)
        for i, s in zip(idx, sols):
            f[i] = s.f if s.success else math.nan
            ok[i] = bool(s.success)
            err[i] = math.nan
            msgs[i] = f"{fallback[i]}; collocation: {s.message}"
            used[i] = f"collocation (fallback: {fallback[i]})"
            nfev += int(getattr(s, "n_iterations", 0) or 0)
        info["fallback_points"] = int(idx.size)
    info["time_s"] = time.perf_counter() - t0
    return CurveResult(sigma, w, pore, "branch", h0, f, ok, tuple(msgs), tuple(used), error_estimate=err,
                       evaluations=int(nfev), info=info)


class _NoTrace:
    """Stands for the trace when every point lies below its start (all direct points)."""

    def __init__(self, u_start):
        self.status, self.message, self.success = 0, "not traced: every point below the trace start", True
        self.u, self.h0, self.f = np.array([u_start]), np.array([np.inf]), np.array([np.nan])
        self.nfev, self.time_s, self.n_segments, self.n_steps_segment = 0, 0.0, 0, 0
        self.interpolation_error = math.nan


def _take(i, j, res, f, err, ok, msgs, used, rtol, fallback, label):
    e = res["error"][j]
    if res["converged"][j] and np.isfinite(e) and e <= rtol:
        f[i], err[i], ok[i] = res["f"][j], e, True
        msgs[i] = (f"{label}: converged in {res['iterations'][j]} secant step(s), estimated relative force "
                   f"error {e:.1e}")
        used[i] = "branch"
    elif res["converged"][j]:
        fallback[i] = f"{label}: error estimate {e:.2e} above {rtol:g}"
    else:
        fallback[i] = f"{label}: point solve did not converge"
