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
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from .errors import InputError, check_finite, check_nonnegative, check_positive, check_problem
from .linear import LinearProblem, LinearSolution
from .shape import bound_energy, hamiltonian, rhs
from .collocation import solve_collocation, graded_mesh
from . import shooting as _shooting

__all__ = ["NonlinearSolution", "NonlinearProblem", "METHODS"]

METHODS = ("collocation", "shooting")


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
    tolerance: float = math.nan  # collocation tolerance reached (relative residual)
    s: np.ndarray = field(repr=False, default=None)
    psi: np.ndarray = field(repr=False, default=None)
    rho: np.ndarray = field(repr=False, default=None)
    z: np.ndarray = field(repr=False, default=None)
    _guess: tuple = field(repr=False, default=None)

    @property
    def contact_radius(self) -> float:
        return math.tan(self.alpha)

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
            "overhang": self.overhang,
        }
        if profile and self.rho is not None:
            d["profile"] = {"s": self.s.tolist(), "psi": self.psi.tolist(), "rho": self.rho.tolist(),
                            "z": self.z.tolist()}
        return d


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
        _, h, dh, d2h = lin.profile(rho, derivatives=True)
        ds = np.sqrt(1.0 + dh * dh)
        s = np.concatenate([[0.0], np.cumsum(0.5 * (ds[1:] + ds[:-1]) * np.diff(rho))])
        psi = np.arctan(dh)
        psidot = d2h / ds**3
        ppsi = 2.0 * (rho * psidot + np.sin(psi))
        F = lin.f
        prho = -(0.25 * ppsi**2 / rho - ppsi * np.sin(psi) / rho - 2 * self.sigma * rho + F * np.sin(psi)) / np.cos(psi)
        integrand = 0.25 * ppsi**2 / rho + 4 * self.sigma * rho * np.sin(0.5 * psi) ** 2
        E0 = 0.0
        if rho_m is not None:
            E0 = self.linear.inner_state(lin.log_c, F, rho_m)[3]
        E = E0 + np.concatenate([[0.0], np.cumsum(0.5 * (integrand[1:] + integrand[:-1]) * np.diff(s))])
        S = s[-1]
        y = np.vstack([psi, rho, h, ppsi, prho, E])
        # keep the graded mesh nodes only
        idx = np.searchsorted(fine, t)
        x = s[idx] / S
        x[0], x[-1] = 0.0, 1.0
        x, keep = np.unique(x, return_index=True)
        y = y[:, idx][:, keep]
        p0 = math.atan(c) if rho_m is None else lin.log_c
        return x, y, np.array([p0, S, F]), rho_m

    # ----------------------------------------------------------------- result
    def _result(self, r, rho_m=None, method="collocation") -> NonlinearSolution:
        if not r.success:
            return NonlinearSolution(self.sigma, self.w, self.pore, r.f, r.h0, r.alpha, math.nan, False, r.status,
                                     r.message, method, math.inf, r.hamiltonian_residual, r.max_residual, r.n_nodes,
                                     r.niter)
        c = math.tan(r.alpha)
        energy = r.energy_free + bound_energy(c, self.sigma, self.w) - self.sigma * c * c
        y = r.y
        rim = max(abs(y[0, -1]), abs(y[1, -1] - self.pore))
        return NonlinearSolution(
            self.sigma, self.w, self.pore, r.f, r.h0, r.alpha, float(energy), True, 0,
            f"converged: {r.message}", method, float(rim), r.hamiltonian_residual, r.max_residual, r.n_nodes,
            r.niter, r.tol, r.x * r.arclength, y[0].copy(), y[1].copy(), y[2].copy(),
            (r.x, r.y, np.array([r.p[0], r.arclength, r.f]), rho_m))

    # ----------------------------------------------------------------- solves
    def solve_h0(self, h0: float, guess=None, tol: float = 1e-8) -> NonlinearSolution:
        """Stationary profile at indentation h0 (continuation guess optional)."""
        h0 = check_finite("h0", h0)
        hmax = 0.5 * self.pore**2
        if not 0.0 < h0 < hmax:
            raise InputError(f"h0: expected 0 < h0 < R_pore^2/2 = {hmax!r}, got {h0!r}")
        if guess is None:
            guess = self._linear_guess(self.linear.solutions_at_h0(h0), lambda s: s.energy)
            if guess is None:
                return _failure(self, f"no linear solution at h0={h0!r} to start from", 6, h0=h0)
        return self._collocate("h0", guess, h0=h0, tol=tol)

    def _linear_guess(self, lins, energy):
        """Collocation guess from the linear solution of lowest ``energy`` (None if there is none)."""
        return self.guess_from_linear(min(lins, key=energy)) if lins else None

    def _collocate(self, mode, guess, h0=None, f=None, tol=1e-8):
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
                              inner=inner, rho_m=rho_m)
        return self._result(r, rho_m)

    def solve_force(self, f: float, guess=None, tol: float = 1e-8, method: str = "collocation"):
        """Stationary profile(s) at force f.

        ``collocation`` returns the solution connected to the guess (default: the
        linear solution); ``shooting`` returns a list with every root it finds.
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
                    s, sol.y[0], sol.y[1], sol.y[2] - sol.y[2][-1]))
            return out
        if method != "collocation":
            raise InputError(f"method: expected one of ('collocation', 'shooting'), got {method!r}")
        if guess is None:
            guess = self._linear_guess(self.linear.solutions_at_force(f), lambda s: s.energy_force_ensemble)
            if guess is None:
                return _failure(self, f"no linear solution at f={f!r} to start from", 6, f=f)
        return self._collocate("f", guess, f=f, tol=tol)

    # ---------------------------------------------------------------- curves
    def curve_h0(self, h0_values, tol: float = 1e-8, max_step: float | None = None):
        """Constant-indentation curve: one solution per requested h0.

        Each value is first solved from the linear solution as initial guess; where
        that fails, by continuation in h0 from the nearest solved neighbour below
        (steps halved on failure).  A value that cannot be reached is returned as
        a failed solution with its reason, never as a number.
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
        for i in order:
            target = float(h0_values[i])
            sol = self.solve_h0(target, tol=tol)
            if not sol.success:
                if prev is None:
                    start = min(0.5 * target, 1e-3 * hmax)
                    prev = self.solve_h0(start, tol=tol)
                    if not prev.success:
                        results[i] = sol
                        prev = None
                        continue
                sol = self._continue(prev, target, tol, max_step) or sol
            results[i] = sol
            if sol.success:
                prev = sol
        return results

    def _continue(self, cur, target, tol, max_step, max_fail=6):
        """Continuation in h0 from solution ``cur`` to ``target`` (None on failure)."""
        h = cur.h0
        step = min(max_step, 0.2 * h, target - h)
        fails = 0
        while target - h > 1e-14 * max(1.0, target) and fails < max_fail:
            nxt = min(h + step, target)
            trial = self.solve_h0(nxt, guess=cur._guess, tol=tol)
            if trial.success:
                cur, h = trial, nxt
                step = min(1.5 * step, max_step, 0.3 * h)
                fails = 0
            else:
                step *= 0.5
                fails += 1
        if target - h > 1e-14 * max(1.0, target):
            return _failure(self, f"continuation to h0={target!r} stalled at h0={h!r} ({fails} failed steps)", 7,
                            h0=target)
        return cur
