"""Collocation solver for the nonlinear nanodrum (the workhorse).

Scope: the Hamilton equations (:mod:`nanodrum.shape`) as a two-point boundary
value problem on a fixed parameter interval t ∈ [0, 1], s = S t, solved with
scipy's ``solve_bvp`` (4th-order collocation with residual control and mesh
refinement) and analytic Jacobians.  Unknown parameters:

* mode ``"h0"`` (constant indentation): p = (α, S, f̃); conditions ψ(0) = α,
  ρ(0) = tan α, contact curvature, H(0) = 0, z(0) = −h0 + tan²α/2, E(0) = 0,
  ψ(1) = 0, ρ(1) = R_pore, z(1) = 0;
* mode ``"f"`` (constant force): p = (α, S); z(0) = 0 replaces the z
  conditions and h0 = tan²α/2 + z(1).

Collocation does not integrate across the domain, so the exp(R_pore/λ)
instability of shooting does not arise; thin boundary layers (width λ at the
contact point and at the rim) are resolved by the initial mesh, which is graded
geometrically towards both ends, and by solve_bvp's refinement.

Every call returns a :class:`BVPResult` with success/status/message, the
maximal collocation residual, the Hamiltonian residual along the profile and
the number of nodes and Newton iterations (solve_bvp counts no RHS calls; the
number of mesh nodes is reported instead).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np
from scipy.integrate import solve_bvp

from .shape import rhs, jac, hamiltonian, N_STATE

__all__ = ["BVPResult", "solve_collocation", "solve_collocation_tau", "graded_mesh"]


@dataclass
class BVPResult:
    success: bool
    status: int
    message: str
    mode: str
    alpha: float
    arclength: float
    f: float
    h0: float
    energy_free: float
    max_residual: float
    hamiltonian_residual: float
    n_nodes: int
    niter: int
    x: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    sol: object = field(repr=False, default=None)
    p: np.ndarray = field(repr=False, default=None)  # raw parameters (α or ln c, S[, f])
    tol: float = math.nan  # collocation tolerance finally used
    guess: tuple = field(repr=False, default=None)  # log-radius form (x, y, p) of the solution, if solved so


def graded_mesh(n: int, first: float, last: float):
    """Mesh on [0, 1] geometrically graded towards t = 0 (first cell ≈ ``first``)
    and t = 1 (last cell ≈ ``last``), uniform in between."""
    first = min(max(first, 1e-14), 0.05)
    last = min(max(last, 1e-14), 0.05)
    n1 = max(int(8 * math.log10(0.1 / first)) + 4, 4)
    n2 = max(int(8 * math.log10(0.1 / last)) + 4, 4)
    left = np.geomspace(first, 0.3, n1)
    right = 1.0 - np.geomspace(last, 0.3, n2)
    mid = np.linspace(0.3, 0.7, max(n - n1 - n2, 8))
    return np.unique(np.concatenate([[0.0], left, mid, right, [1.0]]))


def _ode(mode, sigma, F=None):
    """(fun, fun_jac) of dy/dt = S g(y) for solve_bvp: in mode "h0" the force is the
    unknown p[2]; in mode "f" it is the given F.  p[1] is the arclength S."""
    if mode == "h0":
        def fun(t, y, p):
            return p[1] * rhs(y, p[2], sigma)

        def fun_jac(t, y, p):
            J, dF = jac(y, p[2], sigma)
            dfdp = np.zeros((N_STATE, 3, t.size))
            dfdp[:, 1, :] = rhs(y, p[2], sigma)
            dfdp[:, 2, :] = p[1] * dF
            return p[1] * J, dfdp
    else:
        def fun(t, y, p):
            return p[1] * rhs(y, F, sigma)

        def fun_jac(t, y, p):
            J, _ = jac(y, F, sigma)
            dfdp = np.zeros((N_STATE, 2, t.size))
            dfdp[:, 1, :] = rhs(y, F, sigma)
            return p[1] * J, dfdp
    return fun, fun_jac

def _contact_rows(ya, a, F, sigma, sw):
    """Boundary rows at the contact point: ψ = α, ρ = tan α, the contact-curvature condition
    (p_ψ = 2(ρ ψ̇ + sin α) with ψ̇ = cos³α − √w̃) and H = 0."""
    ta = math.tan(a)
    sa, ca = math.sin(a), math.cos(a)
    return [ya[0] - a, ya[1] - ta, ya[3] - 2.0 * (ta * (ca**3 - sw) + sa), hamiltonian(ya, F, sigma)]


def solve_collocation(mode, guess_x, guess_y, guess_p, *, sigma, w, pore, h0=None, f=None,
                      tol=1e-8, max_nodes=12000, inner=None, rho_m=None, relax=2):
    """Solve the nonlinear BVP from an initial guess (x on [0, 1], y (6, m), p).

    With ``inner`` (a callable (log_c, f) -> (h'(ρm), h''(ρm), Δz, E_in), see
    :meth:`nanodrum.linear.LinearProblem.inner_state`) the collocation starts at
    ρ = ``rho_m`` instead of the contact point, matched to the linear solution
    on c ≤ ρ ≤ ρm, and p[0] is ln c instead of α (for exponentially small c).
    """
    sw = math.sqrt(w)
    if inner is not None:
        return _solve_matched(mode, guess_x, guess_y, guess_p, sigma=sigma, w=w, pore=pore, h0=h0, f=f,
                              tol=tol, max_nodes=max_nodes, inner=inner, rho_m=rho_m, relax=relax)
    if mode == "h0":
        if h0 is None:
            raise ValueError("mode 'h0' needs h0")

        fun, fun_jac = _ode("h0", sigma)

        def bc(ya, yb, p):
            a, S, F = p
            ta = math.tan(a)
            return np.array(_contact_rows(ya, a, F, sigma, sw) + [
                ya[2] - (-h0 + 0.5 * ta * ta),
                ya[5],
                yb[0],
                yb[1] - pore,
                yb[2],
            ])

        def bc_jac(ya, yb, p):
            a, S, F = p
            sa, ca = math.sin(a), math.cos(a)
            sec2 = 1.0 / ca**2
            ta = sa / ca
            dbc_dya = np.zeros((9, N_STATE))
            dbc_dyb = np.zeros((9, N_STATE))
            dbc_dp = np.zeros((9, 3))
            dbc_dya[0, 0] = 1.0
            dbc_dp[0, 0] = -1.0
            dbc_dya[1, 1] = 1.0
            dbc_dp[1, 0] = -sec2
            dbc_dya[2, 3] = 1.0
            # d/da of 2 (tan a (cos^3 a - sw) + sin a)
            dbc_dp[2, 0] = -2.0 * (sec2 * (ca**3 - sw) + ta * (-3.0 * ca**2 * sa) + ca)
            psi, rho, _z, pp, pr = ya[:5]
            dbc_dya[3, 0] = -pp * math.cos(psi) / rho - pr * math.sin(psi) + F * math.cos(psi)
            dbc_dya[3, 1] = -0.25 * pp * pp / rho**2 + pp * math.sin(psi) / rho**2 - 2.0 * sigma
            dbc_dya[3, 3] = 0.5 * pp / rho - math.sin(psi) / rho
            dbc_dya[3, 4] = math.cos(psi)
            dbc_dp[3, 2] = math.sin(psi)
            dbc_dya[4, 2] = 1.0
            dbc_dp[4, 0] = -ta * sec2
            dbc_dya[5, 5] = 1.0
            dbc_dyb[6, 0] = 1.0
            dbc_dyb[7, 1] = 1.0
            dbc_dyb[8, 2] = 1.0
            return dbc_dya, dbc_dyb, dbc_dp
        F_of = lambda p: p[2]
    elif mode == "f":
        if f is None:
            raise ValueError("mode 'f' needs f")
        F = float(f)

        fun, fun_jac = _ode("f", sigma, F)

        def bc(ya, yb, p):
            return np.array(_contact_rows(ya, p[0], F, sigma, sw) + [ya[2], ya[5], yb[0], yb[1] - pore])

        bc_jac = None
        F_of = lambda p: F
    else:
        raise ValueError(f"mode: expected 'h0' or 'f', got {mode!r}")

    return _run(mode, fun, bc, fun_jac, bc_jac, guess_x, guess_y, guess_p, tol, max_nodes, F_of,
                lambda p: float(p[0]), sigma, pore, h0, relax=relax)


def _scaled(fun, bc, fun_jac, bc_jac, eps, n_p, mode):
    """The same BVP in amplitude-scaled variables ŷ = y / D, so that solve_bvp's
    tolerances (relative to 1 + |y|) become relative for tiny deformations:
    D = (ε, 1, ε, ε, 1, ε²) for (ψ, ρ, z, p_ψ, p_ρ, E) and F scaled by ε."""
    D = np.array([eps, 1.0, eps, eps, 1.0, eps * eps])
    Dp = np.ones(n_p)
    if mode == "h0":
        Dp[2] = eps
    # boundary rows: (ψ/α, ρ, p_ψ, H, z, E, ψ, ρ, [z])
    Dbc = np.array([eps, 1.0, eps, eps, eps, eps * eps, eps, 1.0] + ([eps] if mode == "h0" else []))

    def fun_h(t, y, p):
        return fun(t, y * D[:, None], p * Dp) / D[:, None]

    def jac_h(t, y, p):
        J, dfdp = fun_jac(t, y * D[:, None], p * Dp)
        J = J / D[:, None, None] * D[None, :, None]
        dfdp = dfdp / D[:, None, None] * Dp[None, :, None]
        return J, dfdp

    def bc_h(ya, yb, p):
        return bc(ya * D, yb * D, p * Dp) / Dbc

    if bc_jac is None:
        bcj = None
    else:
        def bcj(ya, yb, p):
            a, b, c = bc_jac(ya * D, yb * D, p * Dp)
            return a / Dbc[:, None] * D, b / Dbc[:, None] * D, c / Dbc[:, None] * Dp
    return fun_h, bc_h, jac_h, bcj, D, Dp


def _run(mode, fun, bc, fun_jac, bc_jac, guess_x, guess_y, guess_p, tol, max_nodes, F_of, alpha_of,
         sigma, pore, h0, relax=2):
    """solve_bvp, and on a residual plateau (mesh-node limit) up to ``relax``
    retries with a 10× looser tolerance; the tolerance reached is reported."""
    res = _run_once(mode, fun, bc, fun_jac, bc_jac, guess_x, guess_y, guess_p, tol, max_nodes, F_of, alpha_of,
                    sigma, pore, h0)
    t = tol
    while not res.success and res.status == 1 and relax > 0 and t < 1e-6:
        t *= 10.0
        relax -= 1
        res = _run_once(mode, fun, bc, fun_jac, bc_jac, guess_x, guess_y, guess_p, t, max_nodes, F_of,
                        alpha_of, sigma, pore, h0)
        if res.success:
            res.message = (f"{res.message} (tolerance relaxed from {tol:g} to {t:g}: round-off plateau of "
                           "the collocation residual)")
    res.tol = t
    return res


def _run_once(mode, fun, bc, fun_jac, bc_jac, guess_x, guess_y, guess_p, tol, max_nodes, F_of, alpha_of,
              sigma, pore, h0):
    eps = float(min(1.0, max(np.max(np.abs(guess_y[0])), 1e-200)))
    fun_h, bc_h, jac_h, bcj, D, Dp = _scaled(fun, bc, fun_jac, bc_jac, eps, len(guess_p), mode)
    with np.errstate(all="ignore"):
        try:
            res = solve_bvp(fun_h, bc_h, guess_x, guess_y / D[:, None], np.asarray(guess_p) / Dp, fun_jac=jac_h,
                            bc_jac=bcj, tol=tol, max_nodes=max_nodes, bc_tol=tol * 1e-2)
            res.y = res.y * D[:, None]
            res.p = res.p * Dp
            _sol = res.sol
            res.sol = (lambda t, _s=_sol: _s(t) * D[:, None])
        except (ValueError, np.linalg.LinAlgError, FloatingPointError, OverflowError) as exc:
            return BVPResult(False, 4, f"collocation raised {type(exc).__name__}: {exc}", mode,
                             math.nan, math.nan, math.nan, math.nan, math.nan, math.inf, math.inf, 0, 0,
                             guess_x, guess_y)
    p = res.p
    y = res.y
    Fv = F_of(p)
    alpha = alpha_of(p)
    ok = bool(res.success)
    msg = res.message
    status = int(res.status)
    # physical sanity: contact angle in range, rho positive, rim reached monotonically
    if ok and not (0.0 <= alpha < math.atan(pore)):
        ok, status, msg = False, 5, f"contact angle alpha={alpha:.6g} outside (0, atan(R_pore))"
    if ok and np.any(y[1] <= 0):
        ok, status, msg = False, 5, "profile reaches rho <= 0"
    H = hamiltonian(y, Fv, sigma)
    Hres = float(np.max(np.abs(H)))
    ta = math.tan(alpha) if np.isfinite(alpha) else math.nan
    h0v = float(h0) if mode == "h0" else float(0.5 * ta * ta + y[2, -1])
    if ok and not np.isfinite(h0v):
        ok, status, msg = False, 5, "non-finite indentation"
    return BVPResult(ok, status, msg, mode, alpha, float(p[1]), float(Fv), h0v, float(y[5, -1]),
                     float(np.max(res.rms_residuals)) if res.rms_residuals.size else math.inf,
                     Hres, int(res.x.size), int(res.niter), res.x, y, res.sol, np.array(p))


def _solve_matched(mode, guess_x, guess_y, guess_p, *, sigma, w, pore, h0, f, tol, max_nodes, inner, rho_m, relax=2):
    """Collocation from ρm outward, matched to the linear inner solution (p[0] = ln c)."""

    def start_rows(ya, p, F, z_c):
        logc = p[0]
        d1, d2, dz, e_in = inner(logc, F)
        c = math.exp(logc)
        psi_m = math.atan(d1)
        psidot = d2 / (1.0 + d1 * d1) ** 1.5
        return [
            ya[0] - psi_m,
            ya[1] - rho_m,
            ya[3] - 2.0 * (rho_m * psidot + math.sin(psi_m)),
            hamiltonian(ya, F, sigma),
            ya[2] - (z_c + dz),
            ya[5] - e_in,
        ]

    if mode == "h0":
        fun, fun_jac = _ode("h0", sigma)

        def bc(ya, yb, p):
            c = math.exp(p[0])
            return np.array(start_rows(ya, p, p[2], -h0 + 0.5 * c * c) + [yb[0], yb[1] - pore, yb[2]])

        F_of = lambda p: p[2]
    else:
        F = float(f)

        fun, fun_jac = _ode("f", sigma, F)

        def bc(ya, yb, p):
            return np.array(start_rows(ya, p, F, 0.0) + [yb[0], yb[1] - pore])

        F_of = lambda p: F

    res = _run(mode, fun, bc, fun_jac, None, guess_x, guess_y, guess_p, tol, max_nodes, F_of,
               lambda p: math.atan(math.exp(p[0])), sigma, pore, h0, relax=relax)
    if res.success and math.tan(res.alpha) > 0.1 * rho_m:
        res.success, res.status = False, 5
        res.message = (f"matched start invalid: contact radius {math.tan(res.alpha):.3g} not << rho_m={rho_m:.3g}; "
                       "use the contact start")
    return res


# ------------------------------------------------------------------ log-radius form
def _ode_tau(mode, sigma, F=None):
    """(fun, fun_jac) of dy/dt = T ρ g(y) (independent variable τ = T t with dτ = ds/ρ):
    p = (ln c, T, f̃) in mode "h0", (ln c, T) in mode "f"."""
    n_p = 3 if mode == "h0" else 2

    def force(p):
        return p[2] if mode == "h0" else F

    def fun(t, y, p):
        return p[1] * y[1] * rhs(y, force(p), sigma)

    def fun_jac(t, y, p):
        Fv = force(p)
        g = rhs(y, Fv, sigma)
        J, dF = jac(y, Fv, sigma)
        Jt = p[1] * y[1] * J
        Jt[:, 1, :] += p[1] * g
        dfdp = np.zeros((N_STATE, n_p, t.size))
        dfdp[:, 1, :] = y[1] * g
        if mode == "h0":
            dfdp[:, 2, :] = p[1] * y[1] * dF
        return Jt, dfdp
    return fun, fun_jac


def solve_collocation_tau(mode, guess_x, guess_y, guess_p, *, sigma, w, pore, h0=None, f=None, tol=1e-8,
                          max_nodes=12000, relax=2):
    """The contact-start BVP in the log-radius variable: t ∈ [0, 1], τ = T t, dτ = ds/ρ,
    unknowns p = (ln c, T[, f̃]).

    Near a small contact radius every state varies on the scale ρ, i.e. uniformly in
    ln ρ ≈ τ, so a mesh in t resolves the contact layer for *any* c without knowing c in
    advance — unlike the arclength form, whose mesh is graded for the contact radius of the
    initial guess (the nonlinear c can be 30× smaller than the linear one at σ̃ = 0,
    because c ~ exp(−4/f̃)).  Carrying ln c keeps c > 0 during Newton.  The contact rows
    are normalised by their natural size (c for ρ, α for ψ, …) so that bc_tol is relative.

    The result is returned in the arclength form (x = s/S, p[1] = S from ∫ρ dτ) like
    :func:`solve_collocation`; ``result.guess`` holds the log-radius solution
    (x, y, p) for continuation.
    """
    sw = math.sqrt(w)
    n_p = 3 if mode == "h0" else 2
    if mode == "h0":
        if h0 is None:
            raise ValueError("mode 'h0' needs h0")
        fun, fun_jac = _ode_tau("h0", sigma)
        F_of = lambda p: p[2]
    elif mode == "f":
        if f is None:
            raise ValueError("mode 'f' needs f")
        F = float(f)
        fun, fun_jac = _ode_tau("f", sigma, F)
        F_of = lambda p: F
    else:
        raise ValueError(f"mode: expected 'h0' or 'f', got {mode!r}")

    def bc(ya, yb, p):
        c = math.exp(min(p[0], 50.0))  # (a diverging Newton step must not overflow)
        a = math.atan(c)
        Fv = F_of(p)
        sa, ca = math.sin(a), math.cos(a)
        ppsi_c = 2.0 * (c * (ca**3 - sw) + sa)
        hs = c * (1.0 + abs(Fv) + 2.0 * sigma * c)  # size of the terms of H at the contact point
        rows = [(ya[0] - a) / a, ya[1] / c - 1.0, (ya[3] - ppsi_c) / max(abs(ppsi_c), c),
                hamiltonian(ya, Fv, sigma) / hs]
        if mode == "h0":
            rows += [ya[2] - (-h0 + 0.5 * c * c), ya[5], yb[0], yb[1] - pore, yb[2]]
        else:
            rows += [ya[2], ya[5], yb[0], yb[1] - pore]
        return np.array(rows)

    t = tol
    res = None
    while True:
        res = _run_once_tau(mode, fun, bc, fun_jac, guess_x, guess_y, guess_p, t, max_nodes, F_of, n_p,
                            sigma, pore, h0)
        if res.success or res.status != 1 or relax <= 0 or t >= 1e-6:
            break
        t *= 10.0
        relax -= 1
    if res.success and t != tol:
        res.message = (f"{res.message} (tolerance relaxed from {tol:g} to {t:g}: round-off plateau of "
                       "the collocation residual)")
    res.tol = t
    return res


def _run_once_tau(mode, fun, bc, fun_jac, guess_x, guess_y, guess_p, tol, max_nodes, F_of, n_p, sigma, pore, h0):
    eps = float(min(1.0, max(np.max(np.abs(guess_y[0])), 1e-200)))
    D = np.array([eps, 1.0, eps, eps, 1.0, eps * eps])
    Dp = np.ones(n_p)
    if mode == "h0":
        Dp[2] = eps
    Dbc = np.array([1.0, 1.0, 1.0, 1.0, eps, eps * eps, eps, 1.0] + ([eps] if mode == "h0" else []))

    def fun_h(t, y, p):
        return fun(t, y * D[:, None], p * Dp) / D[:, None]

    def jac_h(t, y, p):
        J, dfdp = fun_jac(t, y * D[:, None], p * Dp)
        return J / D[:, None, None] * D[None, :, None], dfdp / D[:, None, None] * Dp[None, :, None]

    def bc_h(ya, yb, p):
        return bc(ya * D, yb * D, p * Dp) / Dbc

    fail = lambda msg: BVPResult(False, 4, msg, mode, math.nan, math.nan, math.nan, math.nan, math.nan, math.inf,
                                 math.inf, 0, 0, guess_x, guess_y)
    with np.errstate(all="ignore"):
        try:
            res = solve_bvp(fun_h, bc_h, guess_x, guess_y / D[:, None], np.asarray(guess_p) / Dp, fun_jac=jac_h,
                            tol=tol, max_nodes=max_nodes, bc_tol=tol * 1e-2)
        except (ValueError, np.linalg.LinAlgError, FloatingPointError, OverflowError) as exc:
            return fail(f"collocation raised {type(exc).__name__}: {exc}")
    p = res.p * Dp
    y = res.y * D[:, None]
    x = res.x
    Fv = float(F_of(p))
    ok = bool(res.success)
    msg = res.message
    status = int(res.status)
    alpha = math.atan(math.exp(p[0])) if p[0] < 700 else math.pi / 2
    if ok and not (0.0 < alpha < math.atan(pore)):
        ok, status, msg = False, 5, f"contact angle alpha={alpha:.6g} outside (0, atan(R_pore))"
    if ok and (p[1] <= 0 or np.any(y[1] <= 0)):
        ok, status, msg = False, 5, "profile reaches rho <= 0"
    # arclength s = ∫ ρ dτ by Simpson's rule on each cell (midpoints from the cubic interpolant)
    xm = 0.5 * (x[1:] + x[:-1])
    rho_mid = res.sol(xm)[1] * D[1]
    ds = p[1] * np.diff(x) / 6.0 * (y[1, :-1] + 4.0 * rho_mid + y[1, 1:])
    s = np.concatenate([[0.0], np.cumsum(ds)])
    S = float(s[-1])
    H = hamiltonian(y, Fv, sigma)
    Hres = float(np.max(np.abs(H)))
    ta = math.tan(alpha)
    h0v = float(h0) if mode == "h0" else float(0.5 * ta * ta + y[2, -1])
    if ok and not (np.isfinite(h0v) and np.isfinite(S) and S > 0):
        ok, status, msg = False, 5, "non-finite indentation or arclength"
    xs = s / S if S > 0 and np.isfinite(S) else x
    out = BVPResult(ok, status, msg, mode, alpha, S, Fv, h0v, float(y[5, -1]),
                    float(np.max(res.rms_residuals)) if res.rms_residuals.size else math.inf,
                    Hres, int(x.size), int(res.niter), xs, y, None, np.array([p[0], S] + list(p[2:])))
    out.guess = (x.copy(), y.copy(), np.array(p, dtype=float))
    return out
