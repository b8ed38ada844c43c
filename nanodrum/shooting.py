"""Single shooting at fixed force — the paper's own method (Appendix C).

Scope: for fixed (f̃, σ̃, w̃, R̃_pore), integrate the Hamilton equations from the
contact point (state fixed by α through the contact-curvature and H = 0
conditions) until ρ = R̃_pore and find every α in (0, arctan R̃_pore) at which
ψ(R̃_pore) = 0, by a scan for sign changes refined with Brent's method.

Limitation (why collocation exists): one solution of the linearised equations
grows like exp(s/λ), so the rim residual of a forward integration carries
relative errors of about ε·exp(R̃_pore √σ̃).  Beyond R̃_pore √σ̃ ≈ 30 no digit is
left; :func:`shoot_at_force` refuses such cases with ``status = 3`` instead of
returning numbers (override with ``max_growth``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np
from scipy import integrate, optimize

from .errors import InputError, check_finite
from .shape import rhs, contact_state, hamiltonian

__all__ = ["ShotResult", "shoot", "shoot_at_force", "ShootingResult"]


@dataclass(frozen=True)
class ShotResult:
    alpha: float
    reached_rim: bool
    psi_rim: float
    z_contact: float  # z at the contact point relative to the rim (z_rim = 0)
    energy_free: float
    arclength: float
    hamiltonian_residual: float
    nfev: int
    sol: object = field(repr=False, default=None)


def shoot(alpha, f, sigma, w, pore, rtol=1e-11, atol=1e-13, dense=False, max_arclength=None):
    """One forward integration from the contact point at angle ``alpha``."""
    y0 = contact_state(alpha, f, sigma, w)

    def fun(s, y):
        return rhs(y, f, sigma)

    def hit_rim(s, y):
        return y[1] - pore

    hit_rim.terminal = True
    hit_rim.direction = 1

    def bad(s, y):  # ρ → 0 or runaway curvature: no physical profile
        return min(y[1] - 1e-3 * y0[1], 1e6 - abs(y[3]))

    bad.terminal = True
    smax = max_arclength or 20.0 * pore
    sol = integrate.solve_ivp(fun, (0.0, smax), y0, method="DOP853", rtol=rtol, atol=atol,
                              events=(hit_rim, bad), dense_output=dense)
    if sol.t_events[0].size:
        ye = sol.y_events[0][0]
        S = sol.t_events[0][0]
        reached = True
    else:
        ye = sol.y[:, -1]
        S = sol.t[-1]
        reached = False
    H = float(hamiltonian(ye, f, sigma))
    return ShotResult(alpha=float(alpha), reached_rim=reached, psi_rim=float(ye[0]),
                      z_contact=float(-(ye[2] - y0[2])), energy_free=float(ye[5]), arclength=float(S),
                      hamiltonian_residual=H, nfev=int(sol.nfev), sol=sol if dense else None)


@dataclass(frozen=True)
class ShootingResult:
    success: bool
    status: int
    message: str
    alphas: tuple
    shots: tuple
    nfev: int


def shoot_at_force(f, sigma, w, pore, n_scan=120, rtol=1e-11, max_growth=30.0):
    """All contact angles α with ψ(R_pore) = 0 at force f by scan + Brent refinement.

    status: 0 ok (possibly zero roots), 3 refused (R_pore/λ > max_growth).
    """
    f = check_finite("f", f)
    growth = pore * math.sqrt(sigma)
    if growth > max_growth:
        return ShootingResult(False, 3, f"single shooting refused: R_pore/lambda = {growth:.3g} > {max_growth:g} "
                              "(exp(R_pore/lambda) error growth); use collocation", (), (), 0)
    amax = math.atan(pore)
    # scan dense near 0 (tiny contact radii) and uniform up to the rim
    grid = np.unique(np.concatenate([np.geomspace(1e-6, 0.05, n_scan // 3) * amax,
                                     np.linspace(0.05, 0.999, n_scan - n_scan // 3) * amax]))
    nfev = 0
    vals = []
    for a in grid:
        r = shoot(a, f, sigma, w, pore, rtol=rtol)
        nfev += r.nfev
        vals.append(r.psi_rim if r.reached_rim else np.nan)
    vals = np.array(vals)
    roots, shots = [], []
    for i in range(len(grid) - 1):
        va, vb = vals[i], vals[i + 1]
        if np.isfinite(va) and np.isfinite(vb) and va * vb < 0:
            counter = [0]

            def resid(a):
                r = shoot(a, f, sigma, w, pore, rtol=rtol)
                counter[0] += r.nfev
                return r.psi_rim if r.reached_rim else np.nan

            try:
                a0 = optimize.brentq(resid, grid[i], grid[i + 1], xtol=1e-14, rtol=1e-13)
            except ValueError:
                continue
            nfev += counter[0]
            roots.append(a0)
            shots.append(shoot(a0, f, sigma, w, pore, rtol=rtol, dense=True))
    return ShootingResult(True, 0, f"{len(roots)} root(s) of the rim condition", tuple(roots), tuple(shots), nfev)
