"""Linear (small-gradient, Monge-gauge) theory of the indented nanodrum.

Scope: the closed-form solution of ∇²(∇² − λ⁻²) h = 0 on c ≤ ρ ≤ R_pore with the
five boundary conditions of the paper (eq. 7),

    h(R_pore) = 0,  h'(R_pore) = 0,  h(c) = −h0 + c²/2,  h'(c) = c,
    h''(c) = 1 − √w̃                                  (scaled: R_tip = 1),

for the contact radius c, the indentation h0, the force from the rim stress
f̃ = −2 R̃_pore (∇²h)'(R̃_pore) (paper eq. 8, K = −∇²h), the energy and the profile.
All quantities are scaled as in :mod:`nanodrum.scaling`.

Method.  For a given contact radius the five conditions are *linear* in the
unknowns (h1, h2/r_c², a3, a4, h0) of h = h1 + h2 ln r + a3 B3 + a4 B4, so each
contact radius gives one 5×5 solve (vectorised over many contact radii).  The
basis (:mod:`nanodrum._bessel_basis`) is chosen so that the solve stays well
conditioned for R_pore/λ up to 10³ and beyond, for σ̃ = 0 exactly, and for
contact radii far below the smallest double: the contact radius is carried as
``log_c`` = ln c̃ throughout (at f̃ = 10⁻⁶ and σ̃ = 1, c̃ ≈ e^{−4·10⁶}).
f̃(h0) and h0(f̃) are found by bracketing root search in ``log_c``.

Energy (units of πκ, relative to the flat membrane), constant-indentation
ensemble: Ẽ = Ẽ_free + Ẽ_bound with
Ẽ_free = ∫_c^{R_pore} [(∇²h)² + σ̃ h'²] ρ dρ  and
Ẽ_bound = (4 − w̃) c²/2 + σ̃ c⁴/4  (the bound cap in the same small-gradient
approximation).  Ẽ_free is evaluated by the exact boundary identity
Ẽ_free = −c ∇²h(c) h'(c) + h(c) C,  C = ρ[(∇²h)' − σ̃ h'] = −f̃/2
(integration by parts with the shape equation); tests check it against
quadrature and check f̃ = dẼ/dh̃0.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from scipy import optimize

from .errors import InputError, check_positive, check_finite, check_problem
from ._bessel_basis import Basis

__all__ = [
    "LinearSolution",
    "LinearProblem",
    "InnerMatch",
    "linear_force",
    "linear_indentation",
    "tension_only_indentation",
    "zero_tension_spring_constant",
    "linear_spring_constant",
]


@dataclass(frozen=True)
class LinearSolution:
    """One stationary linear profile (all quantities scaled, R_tip = 1).

    ``stable`` is the local stability against contact-point variations in the
    constant-indentation ensemble (sign of dh0/dlog c; see :class:`LinearProblem`).
    """

    sigma: float
    w: float
    pore: float
    log_c: float
    h0: float
    f: float
    energy: float  # constant-indentation ensemble Ẽ^h
    coefficients: tuple  # (h1, h2/r_c², a3, a4)
    dh0_dlogc: float
    stable: bool
    condition_number: float
    success: bool = True
    status: int = 0
    message: str = "closed-form solution"

    @property
    def contact_radius(self) -> float:
        return math.exp(self.log_c)

    @property
    def energy_force_ensemble(self) -> float:
        """Ẽ^F = Ẽ^h − f̃ h̃0."""
        return self.energy - self.f * self.h0

    def profile(self, rho=None, n: int = 200, derivatives: bool = False):
        """(ρ, h) on c ≤ ρ ≤ R_pore (free membrane only); with ``derivatives``
        also h' and h'' (d/dρ)."""
        prob = LinearProblem(self.sigma, self.w, self.pore)
        if rho is None:
            lo = max(self.log_c, math.log(self.pore) - 40.0)
            rho = np.exp(np.linspace(lo, math.log(self.pore), n))
            rho[0] = max(rho[0], math.exp(self.log_c))
        rho = np.asarray(rho, dtype=float)
        basis = prob.basis(self.log_c)
        e = basis.eval(np.log(rho / self.pore))
        coef = np.array(self.coefficients)
        rc2 = math.exp(2.0 * (self.log_c - math.log(self.pore)))
        scale = np.array([1.0, rc2, 1.0, 1.0])
        h = e["v"] @ (coef * scale)
        if not derivatives:
            return rho, h
        dh = e["d1"] @ (coef * scale) / self.pore
        d2h = e["d2"] @ (coef * scale) / self.pore**2
        return rho, h, dh, d2h

    def to_dict(self) -> dict:
        return {
            "sigma": self.sigma, "w": self.w, "pore": self.pore,
            "h0": self.h0, "f": self.f, "alpha": math.atan(self.contact_radius),
            "contact_radius": self.contact_radius, "log_contact_radius": self.log_c,
            "energy": self.energy, "energy_force_ensemble": self.energy_force_ensemble,
            "stable": self.stable, "success": self.success, "status": self.status,
            "message": self.message, "model": "linear",
        }


class LinearProblem:
    """Linear theory for one (σ̃, w̃, R̃_pore)."""

    def __init__(self, sigma: float, w: float, pore: float):
        self.sigma, self.w, self.pore = check_problem(sigma, w, pore)
        self.xp = self.pore * math.sqrt(self.sigma)
        self.log_pore = math.log(self.pore)

    def basis(self, log_c: float) -> Basis:
        return Basis(self.xp, log_c - self.log_pore)

    # ------------------------------------------------------------------ core
    def _system(self, log_c: float):
        """Matrix and right-hand side of the five boundary conditions at one c."""
        Rp = self.pore
        lrc = log_c - self.log_pore
        b = self.basis(log_c)
        ec = b.eval(np.array([lrc]))
        er = b.eval(np.array([0.0]))
        rc2 = math.exp(2.0 * lrc)
        c2 = math.exp(2.0 * log_c)
        A = np.zeros((5, 5))
        y = np.zeros(5)
        # unknowns: h1, eta = h2 / rc^2, a3, a4, h0
        # (1) h(c) + h0 = c²/2
        A[0, :4] = [1.0, rc2 * lrc, ec["v"][0, 2], ec["v"][0, 3]]
        A[0, 4] = 1.0
        y[0] = 0.5 * c2
        # (2) h'(c)/c = 1  <=>  (dh/dr)/r at r_c = Rp²
        A[1, :4] = [0.0, 1.0, ec["d1r"][0, 2], ec["d1r"][0, 3]]
        y[1] = Rp**2
        # (3) h''(c) = 1 − √w  <=>  d²h/dr² = Rp² (1 − √w)
        A[2, :4] = [0.0, -1.0, ec["d2"][0, 2], ec["d2"][0, 3]]
        y[2] = Rp**2 * (1.0 - math.sqrt(self.w))
        # (4) h(Rp) = 0
        A[3, :4] = [1.0, 0.0, er["v"][0, 2], er["v"][0, 3]]
        # (5) h'(Rp) = 0
        A[4, :4] = [0.0, rc2, er["d1"][0, 2], er["d1"][0, 3]]
        return A, y, er, ec

    def _solve_one(self, log_c: float):
        A, y, er, ec = self._system(log_c)
        # column equilibration
        s = np.max(np.abs(A), axis=0)
        s[s == 0] = 1.0
        As = A / s
        try:
            x = np.linalg.solve(As, y) / s
        except np.linalg.LinAlgError:  # c -> R_pore: the boundary conditions degenerate
            return math.nan, math.nan, (math.nan,) * 4, math.inf
        cond = np.linalg.cond(As)
        h1, eta, a3, a4, h0 = x
        Rp = self.pore
        lap1_rim = a3 * er["lap1"][0, 2] + a4 * er["lap1"][0, 3]
        f = -2.0 * lap1_rim / Rp**2
        return h0, f, (h1, eta, a3, a4), cond

    def solve_contact(self, log_c: float) -> LinearSolution:
        """The stationary profile whose contact radius is exp(log_c)."""
        log_c = check_finite("log_c", log_c)
        if not log_c < self.log_pore:
            raise InputError(f"log_c: expected ln c < ln R_pore = {self.log_pore!r}, got {log_c!r}")
        h0, f, coef, cond = self._solve_one(log_c)
        d = 1e-6 * max(1.0, abs(log_c))
        up = min(log_c + d, 0.5 * (log_c + self.log_pore))
        dh0 = (self._solve_one(up)[0] - self._solve_one(log_c - d)[0]) / (up - (log_c - d))
        c = math.exp(log_c)
        c2 = c * c
        # energy: exact boundary identity
        sw = math.sqrt(self.w)
        lap_c = (1.0 - sw) + 1.0  # ∇²h(c) = h'' + h'/c
        e_free = -c2 * lap_c + (-h0 + 0.5 * c2) * (-0.5 * f)
        e_bound = (4.0 - self.w) * c2 / 2.0 + self.sigma * c2 * c2 / 4.0
        ok = bool(np.isfinite(h0) and np.isfinite(f) and cond < 1e13)
        return LinearSolution(
            sigma=self.sigma, w=self.w, pore=self.pore, log_c=log_c, h0=float(h0), f=float(f),
            energy=float(e_free + e_bound), coefficients=tuple(float(v) for v in coef),
            dh0_dlogc=float(dh0), stable=bool(dh0 > 0), condition_number=float(cond),
            success=ok, status=0 if ok else 2,
            message="closed-form solution" if ok else f"ill-conditioned boundary system (cond={cond:.3g})",
        )

    def inner_state(self, log_c: float, f: float, rho_m: float):
        """Linear solution near the contact point, matched to a nonlinear outer part.

        For contact radius c = exp(log_c) and force f, the linear profile on
        c ≤ ρ ≤ rho_m that satisfies the two contact conditions h'(c) = c,
        h''(c) = 1 − √w̃ and carries the force f (flux ρ[(∇²h)' − σ̃h'] = −f/2).
        Returns (h'(ρm), h''(ρm), h(ρm) − h(c), E_inner) where E_inner is the
        linear free energy ∫_c^{ρm} [(∇²h)² + σ̃h'²] ρ dρ from the boundary identity.
        Valid where all slopes on [c, ρm] are small (the caller keeps ρm ≪ 1, λ).
        """
        Rp = self.pore
        lrc = log_c - self.log_pore
        lrm = math.log(rho_m) - self.log_pore
        b = self.basis(log_c)
        ec = b.eval(np.array([lrc]))
        em = b.eval(np.array([lrm]))
        rc2 = math.exp(2.0 * lrc)
        rm = math.exp(lrm)
        A = np.zeros((3, 3))
        y = np.zeros(3)
        A[0] = [1.0, ec["d1r"][0, 2], ec["d1r"][0, 3]]
        y[0] = Rp**2
        A[1] = [-1.0, ec["d2"][0, 2], ec["d2"][0, 3]]
        y[1] = Rp**2 * (1.0 - math.sqrt(self.w))
        # flux at rho_m: rho [(lap h)' - sigma h'] = -f/2   (rho = rm Rp, d/drho = d/dr / Rp)
        A[2] = [-self.sigma * rc2 / rm * rm, rm * (em["lap1"][0, 2] / Rp**2 - self.sigma * em["d1"][0, 2]),
                rm * (em["lap1"][0, 3] / Rp**2 - self.sigma * em["d1"][0, 3])]
        y[2] = -0.5 * f
        sc = np.max(np.abs(A), axis=0)
        sc[sc == 0] = 1.0
        eta, a3, a4 = np.linalg.solve(A / sc, y) / sc
        coef = np.array([0.0, eta * rc2, a3, a4])
        hm = em["v"][0] @ coef
        hc = ec["v"][0] @ coef
        d1 = em["d1"][0] @ coef / Rp
        d2 = em["d2"][0] @ coef / Rp**2
        lap_m = em["lap"][0] @ coef / Rp**2
        c = math.exp(log_c)
        lap_c = 2.0 - math.sqrt(self.w)
        # E = [rho u h']_c^m - C [h]_c^m with C = -f/2
        e_in = rho_m * lap_m * d1 - c * lap_c * c + 0.5 * f * (hm - hc)
        return float(d1), float(d2), float(hm - hc), float(e_in)

    def inner_match(self, rho_m: float) -> "InnerMatch":
        """:meth:`inner_state` at the fixed matching radius ``rho_m`` for repeated calls (:class:`InnerMatch`)."""
        return InnerMatch(self, rho_m)

    def h0_f_of_logc(self, log_c):
        """(h0, f) for an array of ln c: the five boundary conditions of every c built and solved as one
        stack (the same column-equilibrated system as :meth:`solve_contact`; a singular system gives NaN)."""
        log_c = np.atleast_1d(np.asarray(log_c, dtype=float))
        N = log_c.size
        h0, f = np.full(N, np.nan), np.full(N, np.nan)
        if N == 0:
            return h0, f
        Rp = self.pore
        lrc = log_c - self.log_pore
        if self.xp <= 2.0:
            groups = [None]
        else:  # the K-basis changes at x_c = 2 (see nanodrum._bessel_basis)
            small = self.xp * np.exp(lrc) <= 2.0
            groups = [None] if small.all() or not small.any() else [small, ~small]
        ec, er = None, None
        for g in groups:
            lg = lrc if g is None else lrc[g]
            n = lg.size
            b = self.basis(log_c if g is None else log_c[g])
            if b.kind == "series" or b.k_kind == "log-regular":
                # the rim values of these bases do not depend on the contact point: the rim (ln r = 0) is
                # evaluated once, as one more point of the same call (elementwise operations on the same
                # inputs: the same numbers as a separate evaluation per contact point), and broadcast
                e = b.eval(np.concatenate([lg, [0.0]]))
                e1 = {k: v[:n] for k, v in e.items()}
                e2 = {k: np.broadcast_to(v[n], (n, 4)) for k, v in e.items()}
            else:  # B4 = K0(x)/K0(x_c) is scaled per contact point
                e1, e2 = b.eval(lg), b.eval(np.zeros(n))
            if g is None:
                ec, er = e1, e2
                break
            if ec is None:
                ec = {k: np.zeros((N, 4)) for k in e1}
                er = {k: np.zeros((N, 4)) for k in e1}
            for k in ec:
                ec[k][g], er[k][g] = e1[k], e2[k]
        rc2 = np.exp(2.0 * lrc)
        A = np.zeros((N, 5, 5))
        y = np.zeros((N, 5))
        A[:, 0, 0], A[:, 0, 1], A[:, 0, 2], A[:, 0, 3], A[:, 0, 4] = 1.0, rc2 * lrc, ec["v"][:, 2], ec["v"][:, 3], 1.0
        y[:, 0] = 0.5 * np.exp(2.0 * log_c)
        A[:, 1, 1], A[:, 1, 2], A[:, 1, 3] = 1.0, ec["d1r"][:, 2], ec["d1r"][:, 3]
        y[:, 1] = Rp**2
        A[:, 2, 1], A[:, 2, 2], A[:, 2, 3] = -1.0, ec["d2"][:, 2], ec["d2"][:, 3]
        y[:, 2] = Rp**2 * (1.0 - math.sqrt(self.w))
        A[:, 3, 0], A[:, 3, 2], A[:, 3, 3] = 1.0, er["v"][:, 2], er["v"][:, 3]
        A[:, 4, 1], A[:, 4, 2], A[:, 4, 3] = rc2, er["d1"][:, 2], er["d1"][:, 3]
        sc = np.max(np.abs(A), axis=1)
        sc[sc == 0] = 1.0
        As = A / sc[:, None, :]
        try:
            x = np.linalg.solve(As, y[..., None])[..., 0] / sc
        except np.linalg.LinAlgError:  # some c -> R_pore: solve one by one, NaN for the singular ones
            x = np.full((N, 5), np.nan)
            for i in range(N):
                try:
                    x[i] = np.linalg.solve(As[i], y[i]) / sc[i]
                except np.linalg.LinAlgError:
                    pass
        h0 = x[:, 4]
        f = -2.0 * (x[:, 2] * er["lap1"][:, 2] + x[:, 3] * er["lap1"][:, 3]) / Rp**2
        return h0, f

    # --------------------------------------------------------------- queries
    def _logc_grid(self, n: int = 200):
        top = self.log_pore - 1e-6
        # dense near the pore scale, geometric in |ln c| far below
        near = np.linspace(top - 12.0, top, n)
        far = -np.logspace(np.log10(12.0 - self.log_pore + 1e-9), 8, n // 3)[::-1]
        return np.unique(np.concatenate([far, near]))

    def _scan(self):
        """(ln c grid, h0, f) on the scan grid, computed once per problem."""
        if getattr(self, "_scan_cache", None) is None:
            grid = self._logc_grid()
            hf = np.array([self._solve_one(l)[:2] for l in grid])
            self._scan_cache = (grid, hf[:, 0], hf[:, 1])
        return self._scan_cache

    def _roots(self, target: float, which: int):
        """All ln c where h0 (which=0) or f (which=1) equals target: sign changes on the
        (cached) scan grid, refined by Brent's method."""
        grid, h0s, fs = self._scan()
        vals = (h0s if which == 0 else fs) - target
        roots = []
        for i in range(len(grid) - 1):
            a, b = vals[i], vals[i + 1]
            if not (np.isfinite(a) and np.isfinite(b)):
                continue
            if a == 0.0:
                roots.append(grid[i])
            elif a * b < 0:
                fun = lambda l: self._solve_one(l)[which] - target
                roots.append(optimize.brentq(fun, grid[i], grid[i + 1], xtol=1e-14, rtol=1e-15, maxiter=200))
        return roots

    def solutions_at_h0(self, h0: float) -> list[LinearSolution]:
        """All stationary profiles with indentation h0 (one for w̃ = 0)."""
        h0 = check_finite("h0", h0)
        if h0 == 0.0:
            return []
        return [self.solve_contact(l) for l in self._roots(h0, 0)]

    def solutions_at_force(self, f: float) -> list[LinearSolution]:
        """All stationary profiles at force f (one for w̃ = 0)."""
        f = check_finite("f", f)
        if f == 0.0:
            return []
        return [self.solve_contact(l) for l in self._roots(f, 1)]


class InnerMatch:
    """:meth:`LinearProblem.inner_state` at one fixed matching radius ρm, for the many calls of a Newton
    iteration in ln c and f̃ (the mesh solver's matched start, :mod:`nanodrum.meshcurve`).

    The same linear inner solution (the same 3×3 column-equilibrated system), organised for repeated calls:

    * the basis at ρm is evaluated once.  It does not depend on the contact point wherever the basis itself
      does not (the power series, x_p ≤ 2, and the log-regular K-basis, x_c ≤ 2 — every matched start, where
      c ≪ λ); otherwise (x_c > 2) every call evaluates it afresh, exactly as :meth:`LinearProblem.inner_state`;
    * for a fixed ln c the three conditions are linear in f̃ (only the flux condition's right-hand side
      −f̃/2 carries it), so (h'(ρm), h''(ρm), h(ρm) − h(c)) = a + f̃ b: :meth:`affine` returns (a, b) from
      one solve with two right-hand sides, and ∂/∂f̃ is b exactly;
    * :meth:`affine` evaluates the contact-point basis at several ln c in one call (ln c and ln c + δ for a
      finite difference in ln c) and keeps the last few results.

    ``__call__(log_c, f)`` returns what :meth:`LinearProblem.inner_state` returns (to rounding: the two
    right-hand sides are solved separately and summed; tests/core/test_mesh_curve.py checks ≤ 1e-12).
    """

    _CACHE = 8

    def __init__(self, lin: LinearProblem, rho_m: float):
        self.lin = lin
        self.rho_m = float(rho_m)
        Rp = lin.pore
        self._lrm = math.log(self.rho_m) - lin.log_pore
        self._rm = math.exp(self._lrm)
        self._y2 = np.array([[Rp**2, 0.0], [Rp**2 * (1.0 - math.sqrt(lin.w)), 0.0], [0.0, -0.5]])
        self._basis = None  # the contact-point-independent basis and its values at ρm (computed on first use)
        self._em = None
        self._cache = {}

    def _regular(self, lrc: float) -> bool:
        """True where the basis does not depend on the contact point (series, or log-regular K-basis)."""
        return self.lin.xp <= 2.0 or self.lin.xp * math.exp(min(lrc, 50.0)) <= 2.0

    def _solve(self, lrc, ec, em):
        """(a, b): rows (h'(ρm), h''(ρm), h(ρm) − h(c), ∇²h(ρm)) at f̃ = 0 and per unit f̃; ec, em: the
        basis at c and at ρm (dicts of shape (4,) rows)."""
        lin = self.lin
        Rp, sg, rm = lin.pore, lin.sigma, self._rm
        rc2 = math.exp(2.0 * lrc)
        A = np.array([[1.0, ec["d1r"][2], ec["d1r"][3]],
                      [-1.0, ec["d2"][2], ec["d2"][3]],
                      [-sg * rc2 / rm * rm, rm * (em["lap1"][2] / Rp**2 - sg * em["d1"][2]),
                       rm * (em["lap1"][3] / Rp**2 - sg * em["d1"][3])]])
        sc = np.max(np.abs(A), axis=0)
        sc[sc == 0] = 1.0
        x = np.linalg.solve(A / sc, self._y2) / sc[:, None]  # (eta, a3, a4) × (f^0, f^1)
        coef = np.zeros((4, 2))
        coef[1] = x[0] * rc2
        coef[2:] = x[1:]
        hm, hc = em["v"] @ coef, ec["v"] @ coef
        vals = np.array([em["d1"] @ coef / Rp, em["d2"] @ coef / Rp**2, hm - hc, em["lap"] @ coef / Rp**2])
        return vals, coef, hc

    def affine(self, log_c: float, extra=()):
        """(4, 2) arrays [a | b] for ln c and for each ln c in ``extra``: rows h'(ρm), h''(ρm), h(ρm) − h(c),
        ∇²h(ρm), each = a + f̃ b.  One basis evaluation for all of them (where the basis is regular)."""
        keys = [float(log_c)] + [float(v) for v in extra]
        todo = [k for k in dict.fromkeys(keys) if k not in self._cache]
        if todo:
            lin = self.lin
            lrcs = [k - lin.log_pore for k in todo]
            if all(self._regular(l) for l in lrcs):
                if self._basis is None:
                    self._basis = lin.basis(todo[0])
                    em = self._basis.eval(np.array([self._lrm]))
                    self._em = {k: v[0] for k, v in em.items()}
                ec = self._basis.eval(np.array(lrcs))
                for j, (k, l) in enumerate(zip(todo, lrcs)):
                    self._cache[k] = self._solve(l, {q: v[j] for q, v in ec.items()}, self._em)
            else:
                for k, l in zip(todo, lrcs):
                    b = lin.basis(k)
                    ev = b.eval(np.array([l, self._lrm]))
                    self._cache[k] = self._solve(l, {q: v[0] for q, v in ev.items()},
                                                 {q: v[1] for q, v in ev.items()})
        out = [self._cache[k][0] for k in keys]
        # FIFO eviction of the oldest entries that this call did not ask for (an asked-for ln c may be the
        # oldest entry: evicting it before the return raised KeyError — found by helper-33's three-level mesh)
        for k in [k for k in self._cache if k not in keys][:max(0, len(self._cache) - self._CACHE)]:
            del self._cache[k]
        return out

    def profile(self, log_c: float, f: float, rho):
        """(h', h'', h − h(c)) of the same inner solution at the radii ``rho`` (c ≤ ρ ≤ ρm)."""
        self.affine(log_c)
        _, coef, hc = self._cache[float(log_c)]
        lin = self.lin
        Rp = lin.pore
        lr = np.log(np.asarray(rho, dtype=float)) - lin.log_pore
        b = self._basis if self._regular(log_c - lin.log_pore) and self._basis is not None else lin.basis(log_c)
        e = b.eval(lr)
        c = coef[:, 0] + f * coef[:, 1]
        return e["d1"] @ c / Rp, e["d2"] @ c / Rp**2, e["v"] @ c - (hc[0] + f * hc[1])

    def __call__(self, log_c: float, f: float):
        """(h'(ρm), h''(ρm), h(ρm) − h(c), E_inner) as :meth:`LinearProblem.inner_state`."""
        v = self.affine(log_c)[0]
        d1, d2, dz, lap_m = v[:, 0] + f * v[:, 1]
        c = math.exp(log_c)
        lap_c = 2.0 - math.sqrt(self.lin.w)
        e_in = self.rho_m * lap_m * d1 - c * lap_c * c + 0.5 * f * dz
        return float(d1), float(d2), float(dz), float(e_in)


def linear_force(sigma: float, w: float, pore: float, h0: float) -> float:
    """f̃(h̃0) of the linear theory (w̃ = 0: unique; otherwise the stable root of lowest energy)."""
    sols = LinearProblem(sigma, w, pore).solutions_at_h0(h0)
    if not sols:
        return 0.0 if h0 == 0 else math.nan
    best = min(sols, key=lambda s: s.energy)
    return best.f


def linear_indentation(sigma: float, w: float, pore: float, f: float) -> float:
    """h̃0(f̃) of the linear theory (lowest force-ensemble energy if several)."""
    sols = LinearProblem(sigma, w, pore).solutions_at_force(f)
    if not sols:
        return 0.0 if f == 0 else math.nan
    return min(sols, key=lambda s: s.energy_force_ensemble).h0


def linear_spring_constant(sigma: float, pore: float) -> float:
    """Small-force scaled spring constant K̃ = df̃/dh̃0 at h̃0 → 0, w̃ = 0.

    At vanishing force the contact radius vanishes (exponentially for
    σ̃ R̃_pore² ≲ 1, like c ~ exp(−4/f̃)), and f̃/h̃0 converges to K̃ with
    corrections of order c²: the ratio is evaluated at ln c = −10⁴.
    """
    prob = LinearProblem(sigma, 0.0, pore)
    # the stacked solve of one contact radius: the same system, column equilibration and LAPACK solve as
    # :meth:`LinearProblem._solve_one` (the same numbers, checked bitwise over σ̃ and R̃_pore), without
    # the condition number (an SVD) that _solve_one also computes
    h0, f = prob.h0_f_of_logc(np.array([-1e4]))
    return float(f[0] / h0[0])


def tension_only_indentation(f_over_sigma, pore: float):
    """Paper eq. (17), the σ̃ → ∞ limit: h̃0 = (f̃/σ̃)/4 [1 − ln((f̃/σ̃)/(2 R̃_pore²))]."""
    g = np.asarray(f_over_sigma, dtype=float)
    return g / 4.0 * (1.0 - np.log(g / (2.0 * pore**2)))


def zero_tension_spring_constant(pore: float) -> float:
    """K̃ at σ̃ = 0 and h̃0 → 0: point force on a clamped plate of radius R̃_pore.

    w(r) = F R²/(16 π κ) [1 − r² + 2 r² ln r]  ⇒  h0 = F R_p²/(16 π κ),
    K̃ = 16 / R̃_pore².
    """
    pore = check_positive("pore", pore)
    return 16.0 / pore**2
