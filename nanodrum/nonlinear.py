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
* ``"linear-asymptotic"``: used automatically when the contact radius of the
  linear solution is below ``C_MIN`` (it is exponentially small at tiny forces,
  c ~ exp(−4/f̃) for σ̃ R̃_pore² ≲ 1, and not representable for f̃ ≲ 10⁻²).
  There all slopes are tiny and the nonlinear correction to f̃ at fixed h̃0 is
  bounded by the measured estimate stored in ``error_estimate`` (relative
  difference nonlinear/linear ≈ 0.3 h̃0² ... see the accuracy report); the
  result is labelled with this method, never silently.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from .errors import InputError, check_finite, check_nonnegative, check_positive
from .linear import LinearProblem, LinearSolution
from .shape import bound_energy, hamiltonian, rhs
from .collocation import solve_collocation, graded_mesh
from . import shooting as _shooting

__all__ = ["NonlinearSolution", "NonlinearProblem", "METHODS", "C_MIN"]

METHODS = ("collocation", "shooting", "linear-asymptotic")
#: smallest contact radius the collocation solver is asked to resolve
C_MIN = 1e-8


def _check(sigma, w, pore):
    sigma = check_nonnegative("sigma", sigma)
    w = check_nonnegative("w", w)
    pore = check_positive("pore", pore)
    if not pore > 1.0:
        raise InputError(f"pore: expected R_pore/R_tip > 1, got {pore!r}")
    return sigma, w, pore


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
    error_estimate: float = math.nan  # relative, where a model error is known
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
            "n_iterations": self.n_iterations, "error_estimate": self.error_estimate,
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
        self.sigma, self.w, self.pore = _check(sigma, w, pore)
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
            r.niter, math.nan, r.x * r.arclength, y[0].copy(), y[1].copy(), y[2].copy(),
            (r.x, r.y, np.array([r.p[0], r.arclength, r.f]), rho_m))

    def _asymptotic(self, lin: LinearSolution) -> NonlinearSolution:
        # the nonlinear correction is of relative order (max slope)^2; bound it by that
        rho, h, dh, _ = lin.profile(derivatives=True, n=400)
        slope = float(np.max(np.abs(dh)))
        est = 10.0 * slope**2
        return NonlinearSolution(
            self.sigma, self.w, self.pore, lin.f, lin.h0, math.atan(lin.contact_radius), lin.energy, True, 0,
            f"contact radius {lin.contact_radius:.3g} < C_MIN={C_MIN:g}: linear solution, nonlinear correction "
            f"<= {est:.2g} relative", "linear-asymptotic", 0.0, 0.0, 0.0, 0, 0, est,
            None, None, None, None)

    # ----------------------------------------------------------------- solves
    def solve_h0(self, h0: float, guess=None, tol: float = 1e-8) -> NonlinearSolution:
        """Stationary profile at indentation h0 (continuation guess optional)."""
        h0 = check_finite("h0", h0)
        hmax = 0.5 * self.pore**2
        if not 0.0 < h0 < hmax:
            raise InputError(f"h0: expected 0 < h0 < R_pore^2/2 = {hmax!r}, got {h0!r}")
        if guess is None:
            lins = self.linear.solutions_at_h0(h0)
            if not lins:
                return _failure(self, f"no linear solution at h0={h0!r} to start from", 6, h0=h0)
            lin = min(lins, key=lambda s: s.energy)
            guess = self.guess_from_linear(lin)
        return self._collocate("h0", guess, h0=h0, tol=tol)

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
            lins = self.linear.solutions_at_force(f)
            if not lins:
                return _failure(self, f"no linear solution at f={f!r} to start from", 6, f=f)
            lin = min(lins, key=lambda s: s.energy_force_ensemble)
            guess = self.guess_from_linear(lin)
        return self._collocate("f", guess, f=f, tol=tol)

    # ---------------------------------------------------------------- curves
    def curve_h0(self, h0_values, tol: float = 1e-8, max_step: float | None = None):
        """Constant-indentation curve: one solution per requested h0, by continuation.

        The requested values are solved in increasing order; each solve starts
        from the previous solution, with intermediate steps inserted (and the
        step halved on failure) so that continuation never jumps too far.
        """
        h0_values = np.asarray(h0_values, dtype=float)
        hmax = 0.5 * self.pore**2
        for v in h0_values:
            check_finite("h0", v)
            if not 0.0 < v < hmax:
                raise InputError(f"h0: expected 0 < h0 < R_pore^2/2 = {hmax!r}, got {v!r}")
        order = np.argsort(h0_values)
        results = [None] * len(h0_values)
        max_step = max_step or 0.05 * hmax
        prev = None
        prev_h = 0.0
        for i in order:
            target = h0_values[i]
            sol = None
            if prev is None or prev.method == "linear-asymptotic":
                sol = self.solve_h0(target, tol=tol)
                if sol.success:
                    results[i] = sol
                    prev, prev_h = sol, target
                    continue
                if prev is None:  # march up from a small linear start
                    start = min(target, 0.05)
                    prev = self.solve_h0(start, tol=tol)
                    prev_h = start
                    if not prev.success:
                        results[i] = prev
                        prev = None
                        continue
            # continuation from prev towards target
            h = prev_h
            step = min(max_step, target - h) if target > h else target - h
            fails = 0
            cur = prev
            while abs(target - h) > 1e-15 and fails < 12:
                nxt = h + step
                if (step > 0 and nxt > target) or (step < 0 and nxt < target):
                    nxt = target
                trial = self.solve_h0(nxt, guess=cur._guess, tol=tol)
                if trial.success:
                    cur, h = trial, nxt
                    step = step * 1.5 if fails == 0 else step
                    fails = 0
                else:
                    step *= 0.5
                    fails += 1
            if abs(target - h) <= 1e-15:
                results[i] = cur
                prev, prev_h = cur, h
            else:
                results[i] = _failure(self, f"continuation to h0={target!r} stalled at h0={h!r}", 7, h0=target)
        return results
