"""Fast path: vectorised Newton shooting over all points of a curve at once.

Scope: the constant-indentation problem of :mod:`nanodrum.collocation` (same
equations, same boundary conditions, same linear inner matching for tiny contact
radii), solved for many h̃0 simultaneously with numpy: one fixed-step classical
Runge–Kutta integration per Newton iteration advances every point and its three
finite-difference perturbations together.

* Independent variable: τ with dτ = ds/ρ (so that the logarithmic layer at a
  small contact radius and the λ-layer at the rim are both resolved by uniform
  steps), normalised to u = τ/T ∈ [0, 1]; unknowns per point (ln c, T, f̃) — Newton in
  ln c, because c depends exponentially on h̃0 at small forces.
* Residuals: ψ(1) = 0, ρ(1) = R̃_pore, z(1) = 0.
* Accuracy: after convergence every point is recomputed with twice the steps;
  the difference is the error estimate (RK4: the 2N result is ~16× more
  accurate), and the Richardson-extrapolated force is returned.  Points whose
  estimate exceeds ``tol`` (or that did not converge) are solved again by
  collocation; the method actually used is reported per point.
* Shooting is refused (collocation used) when R̃_pore/λ > ``MAX_GROWTH``.
"""

from __future__ import annotations

import math

import numpy as np

from .shape import rhs, contact_state, hamiltonian

__all__ = ["fast_curve", "MAX_GROWTH"]

MAX_GROWTH = 20.0


def _start_states(prob, a, F, rho_m):
    """Start state (6, P) for parameters a (α or ln c) and F, vectorised."""
    P = a.shape[0]
    y = np.empty((6, P))
    if rho_m is None:
        rho = np.exp(a)
        alpha = np.arctan(rho)
        sa, ca = np.sin(alpha), np.cos(alpha)
        psidot = ca**3 - math.sqrt(prob.w)
        ppsi = 2.0 * (rho * psidot + sa)
        rest = 0.25 * ppsi**2 / rho - ppsi * sa / rho - 2.0 * prob.sigma * rho + F * sa
        y[:] = [alpha, rho, np.zeros(P), ppsi, -rest / ca, np.zeros(P)]
        return y
    for i in range(P):
        d1, d2, dz, e_in = prob.linear.inner_state(a[i], F[i], rho_m)
        psi = math.atan(d1)
        psidot = d2 / (1.0 + d1 * d1) ** 1.5
        ppsi = 2.0 * (rho_m * psidot + math.sin(psi))
        rest = 0.25 * ppsi**2 / rho_m - ppsi * math.sin(psi) / rho_m - 2.0 * prob.sigma * rho_m + F[i] * math.sin(psi)
        y[:, i] = [psi, rho_m, dz, ppsi, -rest / math.cos(psi), e_in]
    return y


def _integrate(y0, T, F, sigma, n, h0=None):
    """RK4 in u ∈ [0, 1] for dy/du = T ρ g(y); arrays (6, P) with T, F of shape (P,).
    With ``h0`` also returns min over the steps of z_tip(ρ) − z = −h0 + ρ²/2 − z (negative
    where the profile is inside the tip; z is relative to the rim once z(1) = 0)."""
    h = 1.0 / n
    y = y0.copy()
    gmin = np.full(y0.shape[1], np.inf)
    with np.errstate(all="ignore"):
        for _ in range(n):
            k1 = T * y[1] * rhs(y, F, sigma)
            y2 = y + 0.5 * h * k1
            k2 = T * y2[1] * rhs(y2, F, sigma)
            y3 = y + 0.5 * h * k2
            k3 = T * y3[1] * rhs(y3, F, sigma)
            y4 = y + h * k3
            k4 = T * y4[1] * rhs(y4, F, sigma)
            y += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            if h0 is not None:
                gmin = np.minimum(gmin, -h0 + 0.5 * y[1] ** 2 - y[2])
    return y if h0 is None else (y, gmin)


def _residual(prob, q, h0, rho_m, n):
    a, T, F = q
    y0 = _start_states(prob, a, F, rho_m)
    c = np.exp(a)
    y0[2] += -h0 + 0.5 * c * c
    y1 = _integrate(y0, T, F, prob.sigma, n)
    R = np.array([y1[0], y1[1] - prob.pore, y1[2]])
    return R, y0, y1


def _newton(prob, q, h0, rho_m, n, tol, maxit=12, min_iter=0):
    """Newton on (ln c, T, f̃) for all points, finite-difference Jacobian, backtracking
    line search on the scaled residual norm; returns q, converged mask, iterations, y0, y1."""
    P = h0.size
    amax = math.log(prob.pore)
    rscale = np.array([np.full(P, 1.0), np.full(P, prob.pore), h0])

    def evaluate(qq, sel):
        R, y0, y1 = _residual(prob, qq[:, sel], h0[sel], rho_m, n)
        rs = rscale[:, sel].copy()
        # amplitude scale for ψ: the larger of the start angle and the mean slope 2 h0 / R_pore
        rs[0] = np.maximum(np.abs(y0[0]), 2.0 * h0[sel] / prob.pore)
        nrm = np.sqrt(np.sum((R / rs) ** 2, axis=0))
        return R, y0, y1, np.where(np.isfinite(nrm), nrm, np.inf)

    allp = np.arange(P)
    R, y0, y1, nrm = evaluate(q, allp)
    it = 0
    for it in range(1, maxit + 1):
        conv = nrm < 0.1 * tol
        if conv.all() and it > min_iter:
            break
        act = allp if it <= min_iter else np.flatnonzero(~conv)
        qa = q[:, act]
        scale = np.array([np.maximum(np.abs(qa[0]), 1.0), np.abs(qa[1]), np.maximum(np.abs(qa[2]), 1e-300)])
        J = np.empty((act.size, 3, 3))
        dq = 1e-7 * scale
        # the three perturbed problems in one vectorised integration
        qp = np.concatenate([qa + np.eye(3)[:, j:j + 1] * dq[j] for j in range(3)], axis=1)
        Rp, _, _ = _residual(prob, qp, np.tile(h0[act], 3), rho_m, n)
        for j in range(3):
            J[:, :, j] = ((Rp[:, j * act.size:(j + 1) * act.size] - R[:, act]) / dq[j]).T
        with np.errstate(all="ignore"):
            try:
                step = np.linalg.solve(J, -R[:, act].T[..., None])[..., 0].T
            except np.linalg.LinAlgError:
                step = np.zeros_like(qa)
        step[:, ~np.all(np.isfinite(step), axis=0)] = 0.0
        lam = np.ones(act.size)
        # stay in the domain: T > 0, c < R_pore
        with np.errstate(all="ignore"):
            lam = np.where(qa[1] + step[1] <= 0.2 * qa[1], 0.8 * qa[1] / np.abs(step[1]), lam)
            if rho_m is None:
                lam = np.where(qa[0] + lam * step[0] >= amax, 0.5 * (amax - qa[0]) / np.abs(step[0]), lam)
        lam = np.minimum(lam, 1.0)
        with np.errstate(all="ignore"):  # at most a factor e per step in the contact radius
            lam = np.minimum(lam, 1.0 / np.abs(step[0]))
        pending = np.ones(act.size, bool)
        for _ in range(8):  # backtracking
            sel = act[pending]
            qt = q.copy()
            qt[:, sel] = qa[:, pending] + lam[pending] * step[:, pending]
            Rt, y0t, y1t, nt = evaluate(qt, sel)
            better = nt < nrm[sel] * (1.0 - 1e-4 * lam[pending]) if it > min_iter else np.isfinite(nt)
            acc = sel[better]
            q[:, acc] = qt[:, acc]
            R[:, acc], y0[:, acc], y1[:, acc], nrm[acc] = Rt[:, better], y0t[:, better], y1t[:, better], nt[better]
            idx_p = np.flatnonzero(pending)
            pending[idx_p[better]] = False
            if not pending.any():
                break
            lam[pending] *= 0.5
    conv = nrm < 0.1 * tol
    return q, conv, it, y0, y1


def _group(prob, h0, tol, n):
    """Solve all points, grouped by start type (contact start or matched inner solution,
    decided by the linear contact radius at the target); returns per-point arrays."""
    P = h0.size
    lins = [min(prob.linear.solutions_at_h0(x), key=lambda s: s.energy) for x in h0]
    rho_ms = [prob.matching_radius(l.contact_radius) for l in lins]
    out_f = np.full(P, np.nan)
    out_err = np.full(P, np.inf)
    out_H = np.full(P, np.inf)
    iters = np.zeros(P, int)
    for matched in (False, True):
        idx = np.array([i for i in range(P) if (rho_ms[i] is not None) == matched], dtype=int)
        if idx.size == 0:
            continue
        rho_m = rho_ms[idx[0]] if matched else None
        hh = h0[idx]
        # homotopy in h0: the linear guess is good at small indentation; every point marches
        # from h_start to its target in n_stage equal steps, Newton from the previous stage.
        # Contact-start points must keep a resolvable contact radius: their h_start is at least
        # the indentation where the linear contact radius is twice the matching threshold.
        hmax = 0.5 * prob.pore**2
        if matched:  # the linear guess is excellent there: no homotopy
            h_start = hh.copy()
        else:
            thr = 2e-4 * min(1.0, prob.lam)
            h_thr = prob.linear._solve_one(math.log(thr))[0]
            h_start = np.minimum(hh, np.maximum(h_thr, 0.05 * hmax))
        n_stage = int(np.clip(np.ceil(np.max(hh - h_start) / (0.25 * hmax)), 1, 10))
        ls = [lins[i] if h_start[j] == hh[j] else min(prob.linear.solutions_at_h0(h_start[j]), key=lambda s: s.energy)
              for j, i in enumerate(idx)]
        a0 = np.array([l.log_c for l in ls])
        start = np.full(a0.shape, rho_m) if matched else np.exp(a0)
        q = np.array([a0, np.log(prob.pore / start), np.array([l.f for l in ls])])
        q, conv, it, y0, y1 = _newton(prob, q, h_start, rho_m, n, tol if n_stage == 1 else 1e-5, maxit=8)
        iters[idx] += it
        for k in range(1, n_stage + 1):
            if n_stage == 1 and np.all(h_start == hh):
                break
            ht = h_start + (hh - h_start) * (k / n_stage)
            last = k == n_stage
            q, conv, it, y0, y1 = _newton(prob, q, ht, rho_m, n, tol if last else 1e-5, maxit=12 if last else 8)
            iters[idx] += it
        # error estimate: the same problem with 2n steps, re-converged from the n-step solution
        q2, conv2, it2, y02, y12 = _newton(prob, q.copy(), hh, rho_m, 2 * n, tol, maxit=4, min_iter=1)
        iters[idx] += it2
        # a converged profile inside the tip is not a solution of the contact problem (σ̃ = 0, large
        # pores: the branch touches the tip); such points go to collocation, which reports it
        yt = _start_states(prob, q2[0], q2[2], rho_m)
        yt[2] += -hh + 0.5 * np.exp(2.0 * q2[0])
        _, gmin = _integrate(yt, q2[1], q2[2], prob.sigma, 2 * n, h0=hh)
        ok = conv & conv2 & (gmin >= -1e-6 * np.maximum(1.0, hh))
        F1, F2 = q[2], q2[2]
        err = np.abs(F2 - F1) / 15.0 / np.maximum(np.abs(F2), 1e-300)
        fx = F2 + (F2 - F1) / 15.0
        H = np.abs(hamiltonian(y12, F2, prob.sigma))
        out_f[idx] = np.where(ok, fx, np.nan)
        out_err[idx] = np.where(ok, err, np.inf)
        out_H[idx] = np.where(ok, H, np.inf)
    return out_f, out_err, out_H, iters


def fast_curve(prob, h0, tol=1e-8, n_steps=None):
    """f̃(h̃0) for all points; falls back to collocation point by point where needed."""
    from .curve import CurveResult

    h0 = np.asarray(h0, dtype=float)
    P = h0.size
    growth = prob.pore * math.sqrt(prob.sigma)
    f = np.full(P, np.nan)
    ok = np.zeros(P, bool)
    msgs = [""] * P
    used = [""] * P
    if growth <= MAX_GROWTH:
        n = n_steps or int(min(4000, max(320, 40 * (growth + 3))))
        todo = np.arange(P)
        for attempt in range(3):  # step doubling for points whose error estimate is too large
            ff, err, H, iters = _group(prob, h0[todo], tol, n)
            good = np.isfinite(ff) & (err < tol)
            for j in np.flatnonzero(good):
                i = todo[j]
                f[i], ok[i] = ff[j], True
                msgs[i] = (f"fast shooting converged ({iters[j]} Newton iterations, {n} RK4 steps, error estimate "
                           f"{err[j]:.1e}, |H| {H[j]:.1e})")
                used[i] = "fast"
            retry = np.isfinite(ff) & ~good
            if not retry.any():
                break
            todo = todo[retry]
            n *= 2
    todo = np.flatnonzero(~ok)
    if todo.size:
        reason = (f"R_pore/lambda = {growth:.3g} > {MAX_GROWTH:g}" if growth > MAX_GROWTH
                  else "fast shooting not certified")
        sols = prob.curve_h0(h0[todo], tol=tol)
        for i, s in zip(todo, sols):
            f[i] = s.f if s.success else np.nan
            ok[i] = s.success
            msgs[i] = f"{reason}; collocation: {s.message}"
            used[i] = "collocation"
    return CurveResult(prob.sigma, prob.w, prob.pore, "fast", h0, f, ok, tuple(msgs), tuple(used))
