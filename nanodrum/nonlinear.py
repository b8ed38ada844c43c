"""Nonlinear theory: exact axisymmetric equilibrium shapes and the force–indentation curve.

Scope (scaled units, R_tip = 1, energies in πκ): for (σ̃, w̃, R̃_pore) and a
prescribed indentation h̃0 or force f̃, the stationary shapes of the Helfrich
membrane with the paper's boundary conditions (eq. 11), their contact angle α,
contact radius c = tan α, profile (s, ψ, ρ, z), and energies in both ensembles,

    Ẽ^h = Ẽ_free + Ẽ_bound − σ̃ R̃_pore²        (relative to the flat membrane;
          computed as the excess energy of the free part + Ẽ_bound − σ̃ c²)
    Ẽ^F = Ẽ^h − f̃ h̃0.

Methods (chosen by name through :data:`METHODS`):

* ``"collocation"`` (default): :mod:`nanodrum.collocation`, works for
  R̃_pore/λ from 0 to > 10³; used with continuation in h̃0 along a curve.
* ``"shooting"``: the paper's single shooting (:mod:`nanodrum.shooting`), fixed
  force only, refused beyond R̃_pore/λ = 30.

Tiny contact radii.  At small forces the contact radius is exponentially small
(c ~ exp(−4/f̃) for σ̃ R̃_pore² ≲ 1: c = e^{−4·10⁶} at f̃ = 10⁻⁶), far below any
mesh.  When c < 10⁻⁴ min(1, λ) the collocation starts at ρm = 10⁻³ min(1, λ)
and is matched there to the exact *linear* solution on c ≤ ρ ≤ ρm
(:meth:`nanodrum.linear.LinearProblem.inner_state`), carrying ln c as the
unknown; on that inner annulus all slopes are O(f̃ ρm ln ρm), so the neglected
nonlinear terms are far below the collocation tolerance.

Point-force limit (σ̃ = w̃ = 0).  Where the contact radius is below
e^{LOG_C_CROSSOVER} = e^{−50} (tiny indentations, and large pores at large
indentations: c < e^{−450} at R̃_pore = 40, u ≈ 0.17) the free membrane is, to
relative O(c² ln² c) < 1e-39, the exact point-force shape — an inverted catenoid
with Ẽ = 8x²/(1+x²), f̃ = 16x/(R̃(1+x²)²), x = h̃0/R̃_pore
(:mod:`nanodrum.pointforce`, derivation there).  :meth:`NonlinearProblem.solve_h0`
returns it (``method="point_force"``) instead of collocating; its admissibility is
checked on the whole profile (status 8 if it enters the tip: at R̃_pore = 40 from
u = 0.17294 on, where it touches the tip at ρ ≈ 15.5).

Linear limit (w̃ = 0, tiny slopes).  At f̃ = 10⁻⁶ and σ̃ = 1000 the contact radius is
c = e^{−4·10⁶}: the matched start needs ln c as a Newton unknown whose Jacobian entries
are O(c) = 0 in double precision, and the collocation matrix is singular (range sweep:
status 10).  There the slopes are ~10⁻⁸ and the linear solution *is* the nonlinear one
to far below double precision:

1. *The contact conditions are the same.*  With ρ(0) = tan α, ψ(0) = α, ψ̇(0) = cos³α the
   nonlinear contact point in Monge form is h'(c) = c, h''(c) = ψ̇/cos³ψ = 1,
   h(c) = −h0 + c²/2 — exactly the linear conditions.  The bound cap energies differ by
   O(c⁴).  So the two theories differ only by their energy densities on the free part.
2. *The densities differ by relative O(ψ²).*  In Monge gauge (units πκ, t = h'²) the exact
   density is [h''(1+t)^{−5/4} + (h'/ρ)(1+t)^{−1/4}]² ρ + 2σ̃(√(1+t) − 1)ρ against
   (h'' + h'/ρ)²ρ + σ̃tρ: every factor is 1 − O(t), the largest coefficient 5/4 (bending,
   doubled in the square: 5/2 t) and 1/4 (tension).  The minimal energies at fixed h0 then
   agree to relative O(ψ_max²) (each minimiser is a trial function of the other functional),
   and so do f̃ = dẼ/dh̃0 and h̃0(f̃), with ψ_max = max|h'| on c ≤ ρ ≤ R̃_pore.  Near the
   contact the slope is h' ≈ ρ[1 − (f̃/4) ln(ρ/c)] ≤ ρ, so an exponentially small c costs
   nothing (no ln c amplification: c enters f̃ and h̃0 only through O(c²)).
3. *The constant, exactly at σ̃ = 0.*  The exact nonlinear point-force solution
   (:mod:`nanodrum.pointforce`) has f̃ = 16x/(R(1+x²)²), the linear clamped plate f̃ = 16x/R,
   x = h̃0/R̃: relative difference 2x² + O(x⁴); the plate's slope −(f̃/4)ρ ln(ρ/R) peaks at
   ρ = R/e with ψ_max = 4x/e.  Hence |f̃_nl/f̃_lin − 1| = (e²/8) ψ_max² = 0.924 ψ_max².
4. *Measured elsewhere* (collocation at tol 1e-10 against linear, u = h0/h0max = 3e-3 … 3e-2):
   |Δf̃/f̃|/ψ_max² = 0.70 (σ̃ = 1, R̃ = 3), 0.21–0.23 (σ̃ = 1000, R̃ = 1.2), 0.12–0.15
   (σ̃ = 100, R̃ = 10), 0.05–0.24 (R̃ = 40, σ̃ = 1 … 1000); the energy difference is about
   half of it.  Bending-dominated membranes are the worst case, and σ̃ = 0 gives 0.924.  The
   order in h0 is 2 where the contact radius is negligible (σ̃ = 0: exactly; σ̃ = 1, R̃ = 3:
   measured 2.00, tests/core/test_nonlinear.py), 1.83 at σ̃ = 1000, R̃ = 1.2, u = 3e-3 → 1.2e-2
   (c grows from e^{−6.6} to e^{−3.9} there).

The bound used is B = LINEAR_BOUND_FACTOR·ψ_max² = 3ψ_max² (5/2 + 1/4 from point 2
rounded up — a leading-order estimate, not a rigorous inequality: where h'' and h'/ρ nearly
cancel the relative density change can be larger — and ≥ 3.2× every measured coefficient).  :meth:`NonlinearProblem.solve_h0` and
:meth:`NonlinearProblem.solve_force` return the linear solution (``method="linear_limit"``,
``tolerance`` = B) where B ≤ LINEAR_LIMIT_FACTOR·tol = 10⁻² tol (10⁻¹⁰ at the default tol,
i.e. ψ_max ≲ 6·10⁻⁶: more accurate than the collocation itself); otherwise the point goes
to collocation.  At f̃ = 10⁻⁶ the bound is 1.2e-16 for every σ̃ ≥ 1000 (ψ_max = 6.3e-9, set
by the inner contact layer), and h̃0 equals the closed-form point-force plate
(A + B ln ρ + C I0 + B K0) to 2e-16 (tests/core/test_range_gaps.py).

Near the maximal indentation (f̃ = 10⁴ at R̃_pore = 20, 40).  The membrane is bound to the tip up
to c ≈ R̃_pore − δ; the free part is an annulus of width δ ≈ (h̃0max − h̃0)/R̃_pore (σ̃ = 100,
R̃ = 20: δ = 0.11, 0.055, 0.022, 0.011, 0.0054 at u = 0.99, 0.995, 0.998, 0.999, 0.9995) that turns
from the tip's slope ψ = arctan c ≈ 87° to ψ = 0 at the rim, a bending layer of curvature ~1/δ;
the force grows ever faster (4.0e3, 4.4e3, 7.2e3, 1.7e4, 5.7e4 there: local exponent
d ln f̃/d ln δ from −0.1 to −1.7).  Collocation itself
resolves it with 1600–4900 nodes; its residual reaches a round-off plateau at 1e-7 … 1e-6 (the
states p_ψ, p_ρ are O(1/δ) and O(f̃)), which the tolerance relaxation reports.  What failed
before was the solver around it: the force lay above the fallback grid's top u = 0.999 (R̃ = 40,
σ̃ = 1: f̃(0.999) = 3.5e3; the grid now continues in 1 − u halved per step), and the root search
solved each trial h0 from the neighbour's raw profile at the full node limit (12000, status 1);
it now uses the continuation guess (≤ 2000 nodes, ≤ CONTINUATION_NODES), the neighbour's
tolerance, a step-halving continuation if that fails, and Brent's method on ln f̃ against
ln(h̃0max − h̃0), nearly linear there (R̃ = 20, σ̃ = 1: 10 → 6 solves, 98 s → 57 s on the loaded
test machine).

Second contact at small tension (R̃_pore = 20, σ̃ = 1e-3: > 300 s before).  The branch touches the
tip a second time at h̃0 ≈ 47.7 (u ≈ 0.239), a refusal (status 8).  The time went into (a) a
continuation that, after the first profile in the tip, kept inching towards the touching point
with ever smaller successful steps until six steps in a row failed, and (b) after every failed
step from a matched-start guess, the full linear-guess ladder up to 12000 nodes (≈ 10 s each),
although a profile in the tip is the same from any guess.  Now the continuation stops once the
touching point is located to TOUCH_LOCATE_REL = 1e-3, and status 8 is not retried: 77 s for the
sweep's 8-point curve (loaded machine).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math

import numpy as np
from scipy import optimize

from .errors import InputError, check_finite, check_nonnegative, check_positive, check_problem
from .linear import LinearProblem, LinearSolution
from .shape import bound_energy, hamiltonian, rhs
from .collocation import solve_collocation, solve_collocation_tau, graded_mesh
from . import shooting as _shooting
from . import pointforce as _pointforce

__all__ = ["NonlinearSolution", "NonlinearProblem", "METHODS"]

METHODS = ("collocation", "shooting")

#: A converged profile whose points lie inside the tip, z > −h0 + ρ²/2 by more than
#: TIP_GAP_TOL·max(1, h0), is not a solution of the contact problem (status 8).
TIP_GAP_TOL = 1e-6
#: Continuation guesses are thinned to at most this many nodes (solve_bvp only adds nodes).
MAX_GUESS_NODES = 2000
#: Node limit of one continuation step (a step that needs more is halved instead).
CONTINUATION_NODES = 5000
#: From this R_pore/λ on, the contact-start ladder of :meth:`NonlinearProblem._solve_from_linear` tries the
#: log-radius form first (pipeline.fitting.bench.cost_vs_pore_over_lambda, R̃ = 3: at R_pore/λ = 300 and
#: 1000 the arclength form at <= 3000 nodes failed on every point of the curve, the log-radius form solved each).
TAU_FIRST_PORE_OVER_LAMBDA = 300.0
#: A continuation that met a profile in the tip (status 8) at h0 = h_touch stops once the last solved
#: h0 is within TOUCH_LOCATE_REL·max(1, h0) below it (before: until 6 steps in a row failed; at
#: R̃_pore = 20, σ̃ = 1e-3 that inched towards the touching point with ever smaller successful steps).
TOUCH_LOCATE_REL = 1e-3
#: Linear limit: bound B = LINEAR_BOUND_FACTOR·ψ_max² on the relative nonlinear correction of f and Ẽ
#: (module docstring, "Linear limit").
LINEAR_BOUND_FACTOR = 3.0
#: The linear limit replaces collocation where B ≤ LINEAR_LIMIT_FACTOR·tol.
LINEAR_LIMIT_FACTOR = 1e-2


@dataclass(frozen=True)
class NonlinearSolution:
    """One stationary nonlinear profile and what the solver achieved."""

    sigma: float
    w: float
    pore: float
    f: float
    h0: float
    alpha: float
    energy: float  # Ẽ^h, constant-indentation ensemble
    success: bool
    status: int
    message: str
    method: str
    rim_residual: float  # max(|ψ(rim)|, |ρ(rim) − R_pore|)
    hamiltonian_residual: float  # max |H̃| along the profile
    collocation_residual: float  # max rms residual of the collocation (0 for closed forms)
    n_nodes: int
    n_iterations: int  # Newton iterations (collocation) or RHS evaluations (shooting)
    tolerance: float = math.nan  # collocation tolerance reached (relative residual); closed forms: error bound
    log_contact_radius: float = math.nan  # ln c where it is known directly (point-force limit: c underflows)
    s: np.ndarray = field(repr=False, default=None)
    psi: np.ndarray = field(repr=False, default=None)
    rho: np.ndarray = field(repr=False, default=None)
    z: np.ndarray = field(repr=False, default=None)
    _guess: tuple = field(repr=False, default=None)

    @property
    def contact_radius(self) -> float:
        return math.tan(self.alpha)

    @property
    def log_c(self) -> float:
        """ln c (also where c itself underflows, e.g. in the point-force limit)."""
        if math.isfinite(self.log_contact_radius):
            return self.log_contact_radius
        c = self.contact_radius
        if math.isnan(c):
            return math.nan
        return math.log(c) if c > 0 else -math.inf

    @property
    def energy_force_ensemble(self) -> float:
        return self.energy - self.f * self.h0

    @property
    def overhang(self) -> bool:
        return bool(self.psi is not None and np.max(np.abs(self.psi)) > math.pi / 2)

    def to_dict(self, profile: bool = False) -> dict:
        d = {
            "sigma": self.sigma, "w": self.w, "pore": self.pore, "f": self.f, "h0": self.h0,
            "alpha": self.alpha, "contact_radius": self.contact_radius, "energy": self.energy,
            "energy_force_ensemble": self.energy_force_ensemble, "success": self.success,
            "status": self.status, "message": self.message, "method": self.method, "model": "nonlinear",
            "rim_residual": self.rim_residual, "hamiltonian_residual": self.hamiltonian_residual,
            "collocation_residual": self.collocation_residual, "n_nodes": self.n_nodes,
            "n_iterations": self.n_iterations, "tolerance": self.tolerance,
            "overhang": self.overhang, "log_contact_radius": self.log_c if math.isfinite(self.log_c) else None,
        }
        if profile and self.rho is not None:
            d["profile"] = {"s": self.s.tolist(), "psi": self.psi.tolist(), "rho": self.rho.tolist(),
                            "z": self.z.tolist()}
        return d


#: Errors of building a collocation guess from a linear solution (reported as status 4, never raised).
_GUESS_ERRORS = (np.linalg.LinAlgError, ValueError, FloatingPointError, OverflowError, ZeroDivisionError)


class _BracketFailure(Exception):
    """A solve inside the root search of :meth:`NonlinearProblem._force_by_h0` failed."""


class _RootFound(Exception):
    """A solve inside the root search hit the force to FORCE_ROOT_RTOL (no further Brent steps)."""


#: The root search of f(h0) = f stops at a solve with |f(h0) − f| ≤ FORCE_ROOT_RTOL·|f| (far below the
#: collocation's own accuracy; each solve near the maximal indentation costs seconds).
FORCE_ROOT_RTOL = 1e-10


def _failure(problem, message, status, h0=math.nan, f=math.nan, method="collocation"):
    return NonlinearSolution(problem.sigma, problem.w, problem.pore, f, h0, math.nan, math.nan, False, status,
                             message, method, math.inf, math.inf, math.inf, 0, 0)


class NonlinearProblem:
    """Nonlinear theory for one (σ̃, w̃, R̃_pore)."""

    def __init__(self, sigma: float, w: float, pore: float):
        self.sigma, self.w, self.pore = check_problem(sigma, w, pore)
        self.lam = math.inf if self.sigma == 0 else 1.0 / math.sqrt(self.sigma)
        self.linear = LinearProblem(self.sigma, self.w, self.pore)

    # ---------------------------------------------------------------- guesses
    def matching_radius(self, contact_radius: float):
        """ρm for the matched start, or None when the contact start is used."""
        scale = min(1.0, self.lam)
        if contact_radius < 1e-4 * scale:
            return 1e-3 * scale
        return None

    def guess_from_linear(self, lin: LinearSolution, n: int = 120):
        """Initial (x, y, p, rho_m) for collocation from a linear profile."""
        c = lin.contact_radius
        rho_m = self.matching_radius(c)
        start = c if rho_m is None else rho_m
        Rp = self.pore
        L = Rp - start
        lam = min(self.lam, Rp)
        t = graded_mesh(n, min(start, lam) / (4 * L), lam / (4 * L))
        fine = np.unique(np.concatenate([t, np.linspace(0, 1, 2001)]))
        rho = start + L * fine
        rho[-1] = Rp
        y5, ds, integrand = self._linear_state(lin, rho)
        s = np.concatenate([[0.0], np.cumsum(0.5 * (ds[1:] + ds[:-1]) * np.diff(rho))])
        F = lin.f
        E0 = 0.0
        if rho_m is not None:
            E0 = self.linear.inner_state(lin.log_c, F, rho_m)[3]
        E = E0 + np.concatenate([[0.0], np.cumsum(0.5 * (integrand[1:] + integrand[:-1]) * np.diff(s))])
        S = s[-1]
        y = np.vstack([y5, E])
        # keep the graded mesh nodes only
        idx = np.searchsorted(fine, t)
        x = s[idx] / S
        x[0], x[-1] = 0.0, 1.0
        x, keep = np.unique(x, return_index=True)
        y = y[:, idx][:, keep]
        p0 = math.atan(c) if rho_m is None else lin.log_c
        return x, y, np.array([p0, S, F]), rho_m

    def _linear_state(self, lin: LinearSolution, rho):
        """Nonlinear state (ψ, ρ, z, p_ψ, p_ρ) and the energy density per arclength of a
        linear profile on the radii ``rho`` (z = h: the rim is at z = 0)."""
        _, h, dh, d2h = lin.profile(rho, derivatives=True)
        ds = np.sqrt(1.0 + dh * dh)
        psi = np.arctan(dh)
        psidot = d2h / ds**3
        ppsi = 2.0 * (rho * psidot + np.sin(psi))
        F = lin.f
        prho = -(0.25 * ppsi**2 / rho - ppsi * np.sin(psi) / rho - 2 * self.sigma * rho + F * np.sin(psi)) / np.cos(psi)
        integrand = 0.25 * ppsi**2 / rho + 4 * self.sigma * rho * np.sin(0.5 * psi) ** 2
        return np.vstack([psi, rho, h, ppsi, prho]), ds, integrand

    def guess_tau_from_linear(self, lin: LinearSolution, n: int = 120):
        """Initial (x, y, p) in the log-radius form (:func:`nanodrum.collocation.solve_collocation_tau`,
        t = τ/T with dτ = ds/ρ, p = (ln c, T, f̃)) from a linear profile, contact start."""
        Rp = self.pore
        c = lin.contact_radius
        lam = min(self.lam, Rp)
        rho = np.unique(np.concatenate([np.geomspace(c, Rp, 3000),
                                        Rp - np.geomspace(1e-3 * lam, 0.5 * (Rp - c), 400)]))
        rho = rho[(rho >= c) & (rho <= Rp)]
        rho[0], rho[-1] = c, Rp
        y5, ds, integrand = self._linear_state(lin, rho)
        lr = np.log(rho)
        dtau = 0.5 * (ds[1:] + ds[:-1]) * np.diff(lr)
        tau = np.concatenate([[0.0], np.cumsum(dtau)])
        # E = ∫ e ds = ∫ e ρ dτ
        ed = integrand * rho
        E = np.concatenate([[0.0], np.cumsum(0.5 * (ed[1:] + ed[:-1]) * dtau)])
        T = float(tau[-1])
        x = graded_mesh(n, 0.25 * min(1.0, lam / c) / T, 0.25 * lam / (Rp * T))
        y = np.vstack([np.interp(x * T, tau, v) for v in np.vstack([y5, E])])
        y[1, 0], y[1, -1], y[0, -1], y[2, -1] = c, Rp, 0.0, 0.0
        return x, y, np.array([lin.log_c, T, lin.f])

    # ----------------------------------------------------------------- result
    def tip_gap(self, alpha, h0, rho, z):
        """min over the profile of z_tip(ρ) − z (z relative to the rim); < 0 where the
        membrane is inside the paraboloidal tip z = −h0 + ρ²/2."""
        return float(np.min((-h0 + 0.5 * rho**2) - z))

    def _result(self, r, rho_m=None, method="collocation") -> NonlinearSolution:
        if r.success:
            gap = self.tip_gap(r.alpha, r.h0, r.y[1, 1:], r.y[2, 1:] - r.y[2, -1])
            if not gap >= -TIP_GAP_TOL * max(1.0, r.h0):
                i = int(np.argmin((-r.h0 + 0.5 * r.y[1, 1:]**2) - (r.y[2, 1:] - r.y[2, -1]))) + 1
                r.success, r.status = False, 8
                r.message = (f"converged profile penetrates the tip (z_tip - z = {gap:.3g} at rho = "
                             f"{r.y[1, i]:.4g}): not a solution of the contact problem")
        if not r.success:
            return NonlinearSolution(self.sigma, self.w, self.pore, r.f, r.h0, r.alpha, math.nan, False, r.status,
                                     r.message, method, math.inf, r.hamiltonian_residual, r.max_residual, r.n_nodes,
                                     r.niter)
        c = math.tan(r.alpha)
        # ln c is the first parameter of the matched start and of the log-radius form
        logc = float(r.p[0]) if (rho_m is not None or r.guess is not None) else (math.log(c) if c > 0 else -math.inf)
        energy = r.energy_free + bound_energy(c, self.sigma, self.w) - self.sigma * c * c
        y = r.y
        rim = max(abs(y[0, -1]), abs(y[1, -1] - self.pore))
        return NonlinearSolution(
            self.sigma, self.w, self.pore, r.f, r.h0, r.alpha, float(energy), True, 0,
            f"converged: {r.message}", method, float(rim), r.hamiltonian_residual, r.max_residual, r.n_nodes,
            r.niter, r.tol, logc, r.x * r.arclength, y[0].copy(), y[1].copy(), y[2].copy(),
            (r.x, r.y, np.array([r.p[0], r.arclength, r.f]), rho_m) if r.guess is None else
            (r.guess[0], r.guess[1], np.array([r.guess[2][0], r.guess[2][1], r.f]), None, "tau"))

    # ------------------------------------------------------- point-force limit
    def point_force_applies(self, h0: float) -> bool:
        """True where :meth:`solve_h0` uses the closed point-force limit: σ̃ = w̃ = 0 and the
        matched contact radius of the limit below e^{LOG_C_CROSSOVER}."""
        return (self.sigma == 0.0 and self.w == 0.0
                and _pointforce.cap_log_contact_radius(h0, self.pore) < _pointforce.LOG_C_CROSSOVER)

    def point_force_refusal(self, h0: float):
        """Status-8 refusal from the point-force limit outside its solving range, or None.

        For σ̃ = w̃ = 0 and LOG_C_CROSSOVER ≤ ln c < LOG_C_REFUSE the closed form is not used as
        the solution (its error O(c²) may exceed the collocation tolerance), but it still
        decides admissibility where the free membrane enters the tip far from it (ρ ≥ 1) and by
        much more than that error (depth > 10³ R c² (1 + ln²c) and > the status-8 tolerance):
        then no solution of the one-contact model exists on the branch, and collocation would
        only reach the same verdict after a long continuation (R_pore = 12: u > 0.305)."""
        if self.sigma != 0.0 or self.w != 0.0:
            return None
        logc = _pointforce.cap_log_contact_radius(h0, self.pore)
        if not (logc < _pointforce.LOG_C_REFUSE):
            return None
        cap = _pointforce.point_force_cap(h0, self.pore)
        bound = 1e3 * self.pore * math.exp(2.0 * logc) * (1.0 + logc * logc)
        if cap.rho_min_gap >= 1.0 and cap.min_gap < -max(bound, TIP_GAP_TOL * max(1.0, h0)):
            return _failure(self, f"point-force limit (sigma=0, ln c = {logc:.6g}; its error O(c^2) is "
                                  f"<= {bound:.1e} here): the free membrane touches the tip away from the contact "
                                  f"point (z_tip - z = {cap.min_gap:.3g} at rho = {cap.rho_min_gap:.4g}: it "
                                  "penetrates the tip; a second contact region is not part of the model)",
                            8, h0=h0, method="point_force")
        return None

    def solve_point_force(self, h0: float) -> NonlinearSolution:
        """The σ̃ = w̃ = 0 point-force limit at h0 (:mod:`nanodrum.pointforce`), refused with
        status 8 if the closed-form membrane enters the tip and with status 9 where the limit
        is not valid (contact radius above e^{LOG_C_CROSSOVER}, or σ̃, w̃ ≠ 0)."""
        h0 = check_finite("h0", h0)
        hmax = 0.5 * self.pore**2
        if not 0.0 < h0 < hmax:
            raise InputError(f"h0: expected 0 < h0 < R_pore^2/2 = {hmax!r}, got {h0!r}")
        if self.sigma != 0.0 or self.w != 0.0:
            return _failure(self, f"point-force limit needs sigma = w = 0 (got sigma={self.sigma!r}, w={self.w!r})",
                            9, h0=h0, method="point_force")
        cap = _pointforce.point_force_cap(h0, self.pore)
        logc = cap.log_c
        if not logc < _pointforce.LOG_C_CROSSOVER:
            return _failure(self, f"point-force limit not valid at h0={h0!r}: ln c = {logc:.4g} is above the "
                                  f"crossover {_pointforce.LOG_C_CROSSOVER:g} (the tip size matters)", 9, h0=h0,
                            method="point_force")
        # the same admissibility criterion as the collocation (status 8)
        if not cap.min_gap >= -TIP_GAP_TOL * max(1.0, h0):
            return _failure(self, f"point-force limit (sigma=0, ln c = {logc:.6g}): the free membrane touches the "
                                  f"tip away from the contact point (z_tip - z = {cap.min_gap:.3g} at rho = "
                                  f"{cap.rho_min_gap:.4g}: it penetrates the tip; a second contact region is not "
                                  "part of the model)", 8, h0=h0, method="point_force")
        y = np.vstack([cap.psi, cap.rho, cap.z, cap.p_psi, cap.p_rho])
        H = hamiltonian(y, cap.f, 0.0)
        err = math.exp(2.0 * logc) * logc * logc  # neglected terms O(c^2 ln^2 c), relative (underflows to 0)
        c = math.exp(logc)
        energy = cap.energy + bound_energy(c, 0.0, 0.0)
        msg = (f"point-force limit (closed form, sigma=0: inverted catenoid; ln c = {logc:.6g} < "
               f"{_pointforce.LOG_C_CROSSOVER:g}, neglected terms O(c^2 ln^2 c) = {err:.1e} relative); "
               f"admissible: min gap to the tip {cap.min_gap:.3g} on rho >= {_pointforce.PROFILE_START:g}")
        return NonlinearSolution(
            self.sigma, self.w, self.pore, cap.f, h0, math.atan(c), float(energy), True, 0, msg, "point_force",
            cap.rim_residual, float(np.max(np.abs(H))), 0.0, int(cap.rho.size), 0, max(err, 1e-16), logc,
            cap.s, cap.psi.copy(), cap.rho.copy(), cap.z.copy(), self._point_force_guess(cap))

    def _point_force_guess(self, cap):
        """Matched-start collocation guess (x, y, p, ρm) from a closed-form profile (for a
        continuation that leaves the point-force regime, or a check by collocation)."""
        rho_m = self.matching_radius(0.0)
        i = int(np.searchsorted(cap.rho, rho_m))
        if i == 0 or i >= cap.rho.size - 10 or np.any(np.diff(cap.rho[:i + 1]) <= 0):
            return None
        w = (math.log(rho_m) - math.log(cap.rho[i - 1])) / (math.log(cap.rho[i]) - math.log(cap.rho[i - 1]))
        cols = [cap.psi, cap.rho, cap.z, cap.p_psi, cap.p_rho, cap.s]
        ym = np.array([(1 - w) * v[i - 1] + w * v[i] for v in cols])
        ym[1] = rho_m
        j = i + int(np.searchsorted(cap.rho[i:], 1.02 * rho_m))  # no sliver cell next to rho_m
        yy = np.hstack([ym[:, None], np.vstack(cols)[:, j:]])
        s = yy[5] - ym[5]
        dens = 0.25 * yy[3]**2 / yy[1]
        e_in = self.linear.inner_state(cap.log_c, cap.f, rho_m)[3]
        E = e_in + np.concatenate([[0.0], np.cumsum(0.5 * (dens[1:] + dens[:-1]) * np.diff(s))])
        L = float(s[-1])
        x, keep = np.unique(s / L, return_index=True)
        y = np.vstack([yy[:5], E])[:, keep]
        if x.size > MAX_GUESS_NODES:
            k = int(math.ceil(x.size / MAX_GUESS_NODES))
            idx = np.unique(np.r_[np.arange(0, x.size, k), x.size - 1])
            x, y = x[idx], y[:, idx]
        return x, y, np.array([cap.log_c, L, cap.f]), rho_m

    # ------------------------------------------------------------ linear limit
    def linear_limit_bound(self, lin: LinearSolution):
        """(B, ψ_max, ρ, h, h', h'') of a linear solution: ψ_max = max |h'| on c ≤ ρ ≤ R_pore and
        the bound B = LINEAR_BOUND_FACTOR·ψ_max² on the relative nonlinear correction (module
        docstring, "Linear limit").  The profile is sampled on ρ ≥ max(c, R_pore e^{-40})
        (below, |h'| ≤ ρ(1 + f̃/8) is negligible) geometrically, and densely near the rim."""
        Rp = self.pore
        lo = max(lin.log_c, math.log(Rp) - 40.0)
        rho = np.unique(np.concatenate([np.exp(np.linspace(lo, math.log(Rp), 1500)),
                                        Rp - np.geomspace(1e-6 * Rp, 0.5 * (Rp - math.exp(lo)), 300)]))
        rho = rho[(rho >= math.exp(lo)) & (rho <= Rp)]
        rho[-1] = Rp
        _, h, dh, d2h = lin.profile(rho, derivatives=True)
        psi_max = float(np.max(np.abs(dh))) if np.all(np.isfinite(dh)) else math.inf
        return LINEAR_BOUND_FACTOR * psi_max * psi_max, psi_max, rho, h, dh, d2h

    def solve_linear_limit(self, lin: LinearSolution, tol: float = 1e-8, h0=None, f=None) -> NonlinearSolution:
        """The linear solution as the nonlinear one where its bound B (module docstring, "Linear
        limit") is ≤ LINEAR_LIMIT_FACTOR·tol; status 11 otherwise (w̃ > 0, or slopes too large).

        Reported: method ``"linear_limit"``, ``tolerance`` = B (relative error bound of f̃ and Ẽ),
        the profile (s, ψ = arctan h', ρ, z = h), the rim residual of the linear profile, the
        Hamiltonian of the exact shape equations evaluated on it (an a-posteriori check, O(ψ²)
        times the size of its terms), collocation residual 0 (closed form)."""
        h0v = math.nan if h0 is None else h0  # a refusal carries only the prescribed quantity
        fv = math.nan if f is None else f
        if self.w != 0.0:
            return _failure(self, f"linear limit needs w = 0 (got w={self.w!r})", 11, h0=h0v, f=fv,
                            method="linear_limit")
        if not lin.success:
            return _failure(self, f"linear limit: the linear solution failed: {lin.message}", 11, h0=h0v, f=fv,
                            method="linear_limit")
        B, psi_max, rho, h, dh, d2h = self.linear_limit_bound(lin)
        limit = LINEAR_LIMIT_FACTOR * tol
        if not B <= limit:
            return _failure(self, f"linear limit not valid: its nonlinear correction bound {LINEAR_BOUND_FACTOR:g}"
                                  f" psi_max^2 = {B:.2e} (psi_max = {psi_max:.3g}) is above {LINEAR_LIMIT_FACTOR:g}"
                                  f" tol = {limit:.1e}", 11, h0=h0v, f=fv, method="linear_limit")
        y, ds, _ = self._linear_state(lin, rho)
        s = np.concatenate([[0.0], np.cumsum(0.5 * (ds[1:] + ds[:-1]) * np.diff(rho))])
        psi = y[0]
        F = lin.f
        H = hamiltonian(y, F, self.sigma)
        rim = max(abs(float(psi[-1])), abs(float(h[-1])))
        c = lin.contact_radius
        try:
            guess = self.guess_from_linear(lin)
        except _GUESS_ERRORS:
            guess = None
        msg = (f"linear limit (slopes <= {psi_max:.2e}: the nonlinear corrections to f and E are relative "
               f"<= {LINEAR_BOUND_FACTOR:g} psi_max^2 = {B:.1e} <= {LINEAR_LIMIT_FACTOR:g} tol; ln c = "
               f"{lin.log_c:.6g})")
        return NonlinearSolution(
            self.sigma, self.w, self.pore, float(F), float(lin.h0), math.atan(c), float(lin.energy), True, 0, msg,
            "linear_limit", rim, float(np.max(np.abs(H))), 0.0, int(rho.size), 0, max(B, 1e-16), float(lin.log_c),
            s, psi, rho.copy(), h.copy(), guess)

    def _linear_limit_or_none(self, lin, tol, linear_limit, h0=None, f=None):
        """``linear_limit`` True: the linear-limit solution (or its refusal, status 11) at the prescribed
        ``h0``/``f``; None (auto): that solution where the bound holds, else None; False: None.
        (Cheap pre-check: by the mean-value theorem ψ_max ≥ (h0 − c²/2)/(R_pore − c), so the bound
        cannot hold where LINEAR_BOUND_FACTOR (h0/R_pore)² is above the limit.)"""
        if linear_limit:
            return self.solve_linear_limit(lin, tol, h0=h0, f=f)
        if linear_limit is False or lin is None or self.w != 0.0 or not lin.success:
            return None
        c = lin.contact_radius
        if LINEAR_BOUND_FACTOR * ((lin.h0 - 0.5 * c * c) / self.pore) ** 2 > LINEAR_LIMIT_FACTOR * tol:
            return None
        sol = self.solve_linear_limit(lin, tol)
        return sol if sol.success else None

    # ----------------------------------------------------------------- solves
    def solve_h0(self, h0: float, guess=None, tol: float = 1e-8, continuation: bool = True,
                 max_nodes: int = 12000, point_force: bool | None = None,
                 linear_limit: bool | None = None) -> NonlinearSolution:
        """Stationary profile at indentation h0.

        ``point_force``: None (default) uses the closed point-force limit where it applies
        (:meth:`point_force_applies`: σ̃ = w̃ = 0, ln c < LOG_C_CROSSOVER), True uses it
        (refusing with status 9 where it is not valid), False never (collocation only).
        ``linear_limit`` likewise for the linear limit (:meth:`solve_linear_limit`: used where
        its bound on the nonlinear correction is ≤ LINEAR_LIMIT_FACTOR·tol; True refuses with
        status 11 where it is not, False never); not used with an explicit ``guess``.

        With ``guess`` (a solution's ``_guess``): one collocation from it.  Without: from
        the linear solution (:meth:`_solve_from_linear`); if that fails — or converges to a
        profile that penetrates the tip (status 8: at σ̃ = 0 and large pores the linear
        guess can lead to such a solution) — and ``continuation`` is true, by continuation
        in h0 from the largest of h0/2, h0/4, … (down to 10⁻³ h0max) that the linear guess
        solves.
        """
        h0 = check_finite("h0", h0)
        hmax = 0.5 * self.pore**2
        if not 0.0 < h0 < hmax:
            raise InputError(f"h0: expected 0 < h0 < R_pore^2/2 = {hmax!r}, got {h0!r}")
        if point_force or (point_force is None and self.point_force_applies(h0)):
            return self.solve_point_force(h0)
        if point_force is None:
            refused = self.point_force_refusal(h0)
            if refused is not None:
                return refused
        if guess is not None:
            return self._collocate("h0", guess, h0=h0, tol=tol, max_nodes=max_nodes)
        lins = self.linear.solutions_at_h0(h0)
        if not lins:
            return _failure(self, f"no linear solution at h0={h0!r} to start from", 6, h0=h0)
        lin = min(lins, key=lambda s: s.energy)
        ll = self._linear_limit_or_none(lin, tol, linear_limit, h0=h0)
        if ll is not None:
            return ll
        sol = self._solve_from_linear("h0", lin, h0=h0, tol=tol, quick=continuation)
        if sol.success or not continuation:
            return sol
        start = self._continuation_start(h0, tol)
        if start is None:
            return _failure(self, f"{sol.message}; no start for a continuation in h0 below h0={h0!r}", sol.status,
                            h0=h0)
        res = self._continue(start, h0, tol, 0.1 * hmax)
        if res.success:
            return replace(res, message=f"{res.message} (continuation in h0 from h0={start.h0:.6g}; "
                                        f"from the linear guess: {sol.message})")
        return replace(res, message=f"{res.message}; from the linear guess: {sol.message}")

    def _continuation_start(self, h0, tol):
        """A solution from the linear guess at h0/2, h0/4, … ≥ 10⁻³ h0max (None if none converges)."""
        floor = 1e-3 * 0.5 * self.pore**2
        x = 0.5 * h0
        while True:
            x = max(x, min(floor, 0.5 * h0))
            lins = self.linear.solutions_at_h0(x)
            if lins:
                s = self._solve_from_linear("h0", min(lins, key=lambda s: s.energy), h0=x, tol=tol, quick=True)
                if s.success:
                    return s
            if x <= floor:
                return None
            x *= 0.5

    def _linear_guess(self, lins, energy):
        """Collocation guess from the linear solution of lowest ``energy`` (None if there is none)."""
        return self.guess_from_linear(min(lins, key=energy)) if lins else None

    def _solve_from_linear(self, mode, lin, h0=None, f=None, tol=1e-8, quick=False):
        """Collocation from a linear solution.  Matched start (tiny c): one attempt.  Contact
        start: a cheap arclength-form attempt (≤ 3000 nodes), then the log-radius form
        (≤ 6000 nodes; robust when the nonlinear contact radius is far from the linear one),
        then — unless ``quick`` — the arclength form with up to 12000 nodes; from R_pore/λ =
        TAU_FIRST_PORE_OVER_LAMBDA on, the log-radius form comes first (cost per 10-point curve at
        R_pore/λ = 1000: 20 → 10 solve_bvp calls, 121 → 77 Newton solves, the same forces bitwise).  A profile that
        converges but penetrates the tip ends the ladder (the other forms find the same one)."""
        try:
            g = self.guess_from_linear(lin)
        except _GUESS_ERRORS as exc:
            return _failure(self, f"collocation guess from the linear solution (ln c = {lin.log_c:.6g}) failed: "
                                  f"{type(exc).__name__}: {exc}", 4, h0=h0 if h0 is not None else math.nan,
                            f=f if f is not None else math.nan)
        if g[3] is not None:
            return self._collocate(mode, g, h0=h0, f=f, tol=tol)
        ladder = [("arclength form, <= 3000 nodes", g, 3000, 0),
                  ("log-radius form, <= 6000 nodes", None, 6000, 2)]
        if self.pore / self.lam >= TAU_FIRST_PORE_OVER_LAMBDA:
            ladder.reverse()
        if not quick:
            ladder.append(("arclength form, <= 12000 nodes", g, 12000, 2))
        msgs = []
        for name, gg, mn, relax in ladder:
            if gg is None:
                try:
                    gg = self.guess_tau_from_linear(lin) + (None, "tau")
                except _GUESS_ERRORS as exc:
                    msgs.append(f"{name}: guess failed: {type(exc).__name__}: {exc}")
                    continue
            sol = self._collocate(mode, gg, h0=h0, f=f, tol=tol, max_nodes=mn, relax=relax)
            if sol.success:
                if msgs:
                    sol = replace(sol, message=f"{sol.message} [{name}; before: {'; '.join(msgs)}]")
                return sol
            msgs.append(f"{name}: {sol.message}")
            if sol.status == 8:
                break
        return replace(sol, message="; ".join(msgs))

    def _collocate(self, mode, guess, h0=None, f=None, tol=1e-8, max_nodes=12000, relax=2):
        if len(guess) == 5 and guess[4] == "tau":
            x, y, p = guess[:3]
            if mode == "f":
                y = y.copy()
                y[2] = y[2] - y[2, 0]
                p = p[:2]
            r = solve_collocation_tau(mode, x, y, p, sigma=self.sigma, w=self.w, pore=self.pore, h0=h0, f=f,
                                      tol=tol, max_nodes=max_nodes, relax=relax)
            return self._result(r, None)
        x, y, p, rho_m = guess
        if mode == "f":
            y = y.copy()
            if rho_m is None:
                y[2] = y[2] - y[2, 0]
            p = p[:2]
        inner = None
        if rho_m is not None:
            inner = lambda logc, F: self.linear.inner_state(logc, F, rho_m)
        r = solve_collocation(mode, x, y, p, sigma=self.sigma, w=self.w, pore=self.pore, h0=h0, f=f, tol=tol,
                              inner=inner, rho_m=rho_m, max_nodes=max_nodes, relax=relax)
        return self._result(r, rho_m)

    def solve_force(self, f: float, guess=None, tol: float = 1e-8, method: str = "collocation",
                    fallback: bool = True, linear_limit: bool | None = None):
        """Stationary profile(s) at force f.

        ``linear_limit`` as in :meth:`solve_h0` (collocation method, no ``guess``).

        ``collocation`` returns the solution connected to the guess (default: the
        linear solution; if that fails and ``fallback``, for w̃ = 0 the root of f(h0) on the
        branch from the origin, :meth:`_force_by_h0`); ``shooting`` returns a list with every
        root it finds.
        """
        f = check_finite("f", f)
        if method == "shooting":
            res = _shooting.shoot_at_force(f, self.sigma, self.w, self.pore)
            if not res.success:
                return [_failure(self, res.message, res.status, f=f, method="shooting")]
            out = []
            for a, shot in zip(res.alphas, res.shots):
                c = math.tan(a)
                sol = shot.sol
                h0 = 0.5 * c * c - shot.z_contact
                energy = shot.energy_free + bound_energy(c, self.sigma, self.w) - self.sigma * c * c
                s = sol.t
                out.append(NonlinearSolution(
                    self.sigma, self.w, self.pore, f, h0, a, energy, True, 0, res.message, "shooting",
                    abs(shot.psi_rim), abs(shot.hamiltonian_residual), 0.0, len(s), res.nfev, math.nan,
                    math.log(c) if c > 0 else -math.inf, s, sol.y[0], sol.y[1], sol.y[2] - sol.y[2][-1]))
            return out
        if method != "collocation":
            raise InputError(f"method: expected one of ('collocation', 'shooting'), got {method!r}")
        if guess is None:
            lins = self.linear.solutions_at_force(f)
            if not lins:
                if linear_limit:
                    return _failure(self, f"linear limit: no linear solution at f={f!r}", 11, f=f,
                                    method="linear_limit")
                first = _failure(self, f"no linear solution at f={f!r} to start from", 6, f=f)
            else:
                lin = min(lins, key=lambda s: s.energy_force_ensemble)
                ll = self._linear_limit_or_none(lin, tol, linear_limit, f=f)
                if ll is not None:
                    return ll
                # with the fallback to come, the costly last rung (12000 nodes) is skipped
                first = self._solve_from_linear("f", lin, f=f, tol=tol, quick=fallback and self.w == 0.0)
            if first.success or self.w != 0.0 or not fallback:
                return first
            return self._force_by_h0(f, tol, first)
        return self._collocate("f", guess, f=f, tol=tol)

    #: indentation grid (fractions of h0max) of the fallback of :meth:`solve_force`; above its
    #: top the fallback continues with 1 − u halved per step down to FORCE_FALLBACK_MIN_GAP
    FORCE_FALLBACK_GRID = (1e-3, 1e-2, 0.05, 0.1, 0.2, 0.35, 0.5, 0.65, 0.8, 0.9, 0.95, 0.99, 0.999)
    FORCE_FALLBACK_MIN_GAP = 1e-6

    def _branch_grid(self, grid, tol):
        """The branch from the origin on the increasing h0 values ``grid``: the first point by
        :meth:`solve_h0`, each further one from its solved predecessor (:meth:`_solve_near`: one
        collocation from its guess, else a continuation), then from the linear guess; points
        beyond a failure that both miss inherit it (like :meth:`curve_h0`, which tries the linear
        guess first: at large indentations that costs failing ladders of up to 6000 nodes)."""
        sols, prev, blocked = [], None, None
        for h in grid:
            if blocked is not None:
                r = self.solve_h0(h, tol=tol, continuation=False)
                if not r.success:
                    r = replace(blocked, h0=h, message=f"h0={h!r} beyond the failed {blocked.message}; from the "
                                                       f"linear guess: {r.message}")
            elif prev is None:
                r = self.solve_h0(h, tol=tol)
            else:
                r = self._solve_near([prev], h, tol)
                if not r.success and r.status != 8:
                    lin_try = self.solve_h0(h, tol=tol, continuation=False)
                    r = lin_try if lin_try.success else replace(r, message=f"{r.message}; from the linear guess: "
                                                                           f"{lin_try.message}")
                if not r.success:
                    blocked = r
            sols.append(r)
            if r.success:
                prev, blocked = r, None
        return sols

    def _solve_near(self, near, h, tol, carry=False):
        """Solve at h0 = h from the solved points ``near``: one collocation from the nearest one's
        continuation guess (at ``tol``, relaxed only on a round-off plateau at this point; with
        ``carry`` — inside the root search, where the neighbours are close — at the tolerance the
        nearest one reached), else a continuation from the nearest one below h."""
        ref = min(near, key=lambda s: abs(s.h0 - h))
        g = self._continuation_guess(ref)
        t = ref.tolerance if (carry and math.isfinite(ref.tolerance) and ref.tolerance > tol) else tol
        r = (self.solve_h0(h, guess=g, tol=t, max_nodes=CONTINUATION_NODES) if g is not None
             else self.solve_h0(h, tol=tol, continuation=False))
        if r.success:
            return r
        below = [s for s in near if s.h0 < h]
        if not below:
            return r
        lo = max(below, key=lambda s: s.h0)
        return self._continue(lo, h, tol, max(h - lo.h0, 1e-300))

    def _force_by_h0(self, f, tol, first):
        """Fallback of :meth:`solve_force` (w̃ = 0) when the linear guess fails: the curve f(h0)
        on FORCE_FALLBACK_GRID by :meth:`curve_h0`, the first bracket of f among consecutive solved
        grid points (the branch from the origin), and Brent's method in h0 on it (each evaluation a
        collocation from the nearer solved neighbour).  No bracket: status 10 with the force
        range that was solved (e.g. σ̃ = 0, large pores: the force has a maximum ≈ 3√3/R̃ and
        the branch ends at a second contact)."""
        hmax = 0.5 * self.pore**2
        head = f"from the linear guess: {first.message}"
        pairs = []
        lins = self.linear.solutions_at_force(f)
        if lins:  # first a bracket around the linear indentation (tiny forces: below the grid)
            hl = min(lins, key=lambda s: s.energy_force_ensemble).h0
            if 0.0 < 0.8 * hl and 1.25 * hl < hmax:
                near = self.curve_h0([0.8 * hl, 1.25 * hl], tol=tol)
                pairs.append((near[0], near[1]))
        grid = [u * hmax for u in self.FORCE_FALLBACK_GRID]
        sols = self._branch_grid(grid, tol)
        # above the grid's top force: continue geometrically in 1 − u towards the maximal indentation
        gap = 1.0 - self.FORCE_FALLBACK_GRID[-1]
        while (sols[-1].success and sols[-1].f < f and gap > 2.0 * self.FORCE_FALLBACK_MIN_GAP
               and len(sols) < len(grid) + 12):
            gap *= 0.5
            nxt = self._continue(sols[-1], (1.0 - gap) * hmax, tol, 0.5 * gap * hmax)
            sols.append(nxt)
        pairs += list(zip(sols[:-1], sols[1:]))
        for a, b in pairs:
            if not (a.success and b.success) or (a.f - f) * (b.f - f) > 0:
                continue
            near = [a, b]
            n_eval = [0]

            def g(h):
                r = self._solve_near(near, h, tol, carry=True)
                n_eval[0] += 1
                if not r.success:
                    raise _BracketFailure(r)
                near.append(r)
                if abs(r.f - f) <= FORCE_ROOT_RTOL * abs(f):
                    raise _RootFound(r)
                return r.f - f
            found = None
            # near h0max, f ~ (h0max − h0)^(−p): Brent on ln f against ln(h0max − h0) (nearly linear there)
            use_log = f > 0 and a.f > 0 and b.f > 0 and a.h0 > 0.5 * hmax
            try:
                if use_log:
                    def g_log(v):
                        d = g(hmax - math.exp(v))
                        return math.log1p(d / f)
                    v = optimize.brentq(g_log, math.log(hmax - b.h0), math.log(hmax - a.h0), xtol=1e-13,
                                        rtol=1e-15, maxiter=60)
                    h = hmax - math.exp(v)
                else:
                    h = optimize.brentq(g, a.h0, b.h0, xtol=1e-13 * hmax, rtol=1e-15, maxiter=60)
            except _BracketFailure as exc:
                r = exc.args[0]
                return _failure(self, f"f={f!r} bracketed by h0 in [{a.h0:.6g}, {b.h0:.6g}] but a solve inside "
                                      f"failed: {r.message}; {head}", r.status, f=f)
            except _RootFound as exc:
                found = exc.args[0]
                h = found.h0
            sol = found or min(near, key=lambda s: abs(s.h0 - h))
            if abs(sol.h0 - h) > 1e-12 * hmax:
                sol = self._solve_near(near, h, tol)
            if sol.success and sol.tolerance > tol and sol._guess is not None:
                # the search carried a relaxed tolerance: one polishing solve at tol (relaxed only as needed)
                pol = self.solve_h0(h, guess=self._continuation_guess(sol), tol=tol, max_nodes=CONTINUATION_NODES)
                if pol.success and pol.tolerance < sol.tolerance:
                    sol = pol
            if not sol.success:
                return _failure(self, f"f={f!r}: final solve at h0={h!r} failed: {sol.message}; {head}", sol.status, f=f)
            return replace(sol, message=f"{sol.message} (force by root search in h0 on [{a.h0:.6g}, {b.h0:.6g}], "
                                        f"{n_eval[0]} solves, f - f_target = {sol.f - f:.2e}; {head})")
        solved = [s for s in sols if s.success]
        if not solved:
            return _failure(self, f"f={f!r}: no point of the h0 grid solved either; {head}", first.status, f=f)
        fs = [s.f for s in solved]
        last = solved[-1]
        beyond = next((s for s in sols if not s.success and s.h0 > last.h0), None)
        tail = "" if beyond is None else (f"; the branch is not solved beyond h0={last.h0:.6g} "
                                          f"(status {beyond.status}: {beyond.message[:300]})")
        return _failure(self, f"f={f!r} is not reached on the solved branch from the origin: forces "
                              f"{min(fs):.6g} … {max(fs):.6g} on h0 = {solved[0].h0:.6g} … {last.h0:.6g}{tail}; "
                              f"{head}", 10, f=f)

    # ---------------------------------------------------------------- curves
    def curve_h0(self, h0_values, tol: float = 1e-8, max_step: float | None = None):
        """Constant-indentation curve: one solution per requested h0.

        Each value is first solved from the linear solution as initial guess; where
        that fails (or gives a profile penetrating the tip), by continuation in h0 from
        the nearest solved neighbour below (steps halved on failure), or, for the first
        value, from a small indentation (:meth:`solve_h0`).  A value that cannot be reached
        is returned as a failed solution with its reason, never as a number.
        """
        h0_values = np.asarray(h0_values, dtype=float)
        hmax = 0.5 * self.pore**2
        for v in h0_values:
            check_finite("h0", v)
            if not 0.0 < v < hmax:
                raise InputError(f"h0: expected 0 < h0 < R_pore^2/2 = {hmax!r}, got {v!r}")
        order = np.argsort(h0_values)
        results = [None] * len(h0_values)
        max_step = max_step or 0.1 * hmax
        prev = None
        blocked = None  # (prev, failure) of a continuation that stopped below the later targets
        for i in order:
            target = float(h0_values[i])
            sol = self.solve_h0(target, tol=tol, continuation=False)
            if not sol.success and sol.method != "point_force":
                if prev is None:
                    sol = self.solve_h0(target, tol=tol)
                elif blocked is not None and blocked[0] is prev:
                    sol = replace(blocked[1], h0=target, message=f"h0={target!r} beyond the failed {blocked[1].message}"
                                                                 f"; from the linear guess: {sol.message}")
                else:
                    res = self._continue(prev, target, tol, max_step)
                    if not res.success:
                        blocked = (prev, res)
                    sol = res if res.success else replace(res, message=f"{res.message}; from the linear guess: "
                                                                       f"{sol.message}")
            results[i] = sol
            if sol.success:
                prev = sol
        return results

    def _tau_to_matched(self, sol):
        """Matched-start guess (x, y, p, ρm) from a log-radius-form solution whose contact
        radius has become tiny (None if it is not tiny or ρ is not increasing up to ρm)."""
        c = sol.contact_radius
        rho_m = self.matching_radius(c)
        if rho_m is None or sol._guess is None or len(sol._guess) != 5:
            return None
        xt, y, pt = sol._guess[:3]
        rho = y[1]
        s = np.concatenate([[0.0], np.cumsum(0.5 * (rho[1:] + rho[:-1]) * np.diff(xt) * pt[1])])
        i = int(np.searchsorted(rho, rho_m))
        if i == 0 or i >= rho.size - 4 or np.any(np.diff(rho[:i + 1]) <= 0):
            return None
        w = (math.log(rho_m) - math.log(rho[i - 1])) / (math.log(rho[i]) - math.log(rho[i - 1]))
        ym = (1 - w) * y[:, i - 1] + w * y[:, i]
        ym[1] = rho_m
        sm = (1 - w) * s[i - 1] + w * s[i]
        L = s[-1] - sm
        x = np.concatenate([[0.0], (s[i:] - sm) / L])
        yy = np.hstack([ym[:, None], y[:, i:]])
        x, keep = np.unique(x, return_index=True)
        return x, yy[:, keep], np.array([math.log(c), L, sol.f]), rho_m

    def _s_to_tau(self, g):
        """Log-radius-form guess from an arclength-form contact-start guess (τ = ∫ ds/ρ,
        exact for ρ linear in s on each cell)."""
        x, y, p = g[:3]
        s = x * p[1]
        rho = y[1]
        ds, r1, r2 = np.diff(s), rho[:-1], rho[1:]
        with np.errstate(all="ignore"):
            lr = np.log(r2 / r1) / (r2 - r1)
        lr = np.where(np.isfinite(lr) & (np.abs(r2 - r1) > 1e-12 * r1), lr, 2.0 / (r1 + r2))
        tau = np.concatenate([[0.0], np.cumsum(ds * lr)])
        T = tau[-1]
        xt, keep = np.unique(tau / T, return_index=True)
        return xt, y[:, keep], np.array([math.log(math.tan(p[0])), T, p[2]]), None, "tau"

    def _continuation_guess(self, sol):
        """The guess carried from a solved point: thinned to MAX_GUESS_NODES nodes; for
        R_pore/λ ≤ 20 a contact start is carried in the log-radius form (it follows a
        contact radius that changes by orders of magnitude), switched to the matched start
        once the contact radius is tiny."""
        g = sol._guess
        if g is None:
            return None
        if len(g) == 4 and g[3] is None and self.pore / self.lam <= 20.0 and g[2][0] > 0:
            g = self._s_to_tau(g)
            sol = replace(sol, _guess=g)
        g = self._tau_to_matched(sol) or g
        x = g[0]
        if x.size > MAX_GUESS_NODES:
            k = int(math.ceil(x.size / MAX_GUESS_NODES))
            idx = np.unique(np.r_[np.arange(0, x.size, k), x.size - 1])
            g = (x[idx], g[1][:, idx]) + tuple(g[2:])
        return g

    def _continue(self, cur, target, tol, max_step, max_fail=6):
        """Continuation in h0 from solution ``cur`` to ``target`` (a failed solution on failure).

        The guess is carried by :meth:`_continuation_guess`; a step that fails from a
        matched-start guess is retried from the linear guess at the new h0 (the contact radius
        may have outgrown the matched start), except where it converged into the tip (status 8).  Steps are limited to CONTINUATION_NODES nodes
        and halved on failure; a step that converges to a profile inside the tip ends the
        continuation with status 8, other stalls with status 7."""
        h = h_start = cur.h0
        step = min(max_step, 0.2 * h, target - h)
        fails = 0
        touch = None  # smallest h0 at which a step gave a profile penetrating the tip
        while target - h > 1e-14 * max(1.0, target) and fails < max_fail:
            if touch is not None and touch - h < TOUCH_LOCATE_REL * max(1.0, h):
                break  # the second contact is located on the branch to TOUCH_LOCATE_REL: the target is beyond it
            nxt = min(h + step, target)
            g = self._continuation_guess(cur)
            # a round-off plateau persists along a branch: start at the tolerance reached before
            t_step = cur.tolerance if (math.isfinite(cur.tolerance) and cur.tolerance > tol) else tol
            if g is None:
                trial = self.solve_h0(nxt, tol=tol, continuation=False)
            else:
                trial = self.solve_h0(nxt, guess=g, tol=t_step, max_nodes=CONTINUATION_NODES)
            if trial.success and t_step > tol:
                trial = replace(trial, message=f"{trial.message} (tolerance {t_step:g} carried along the continuation: "
                                               f"{tol:g} hit the round-off plateau of the collocation residual before)")
            if not trial.success and trial.status != 8 and g is not None and len(g) == 4 and g[3] is not None:
                # (not after status 8: from the linear guess the ladder reaches the same profile in the tip)
                trial = self.solve_h0(nxt, tol=tol, continuation=False)
            if trial.success:
                cur, h = trial, nxt
                step = min(1.5 * step, max_step, 0.3 * h)
                fails = 0
            else:
                if trial.status == 8:
                    touch = nxt if touch is None else min(touch, nxt)
                step *= 0.5
                fails += 1
        if target - h > 1e-14 * max(1.0, target):
            if touch is not None:
                return _failure(self, f"continuation from h0={h_start!r} to h0={target!r} stopped at h0={h!r}: at "
                                      f"h0={touch!r} the "
                                      "profile on this branch touches the tip away from the contact point (it "
                                      "penetrates the tip; a second contact region is not part of the model)",
                                8, h0=target)
            return _failure(self, f"continuation from h0={h_start!r} to h0={target!r} stalled at h0={h!r} ({fails} "
                                  f"failed steps; "
                                  f"last: {trial.message})", 7, h0=target)
        return cur
