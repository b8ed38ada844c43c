"""The nonlinear shape equations (angle–arclength Hamiltonian form) and the bound cap.

Scope: the pieces shared by every nonlinear solver — the six Hamilton equations
of the paper (eq. 10) with p_z = 0, their Jacobian, the Hamiltonian (eq. 9), the
state at the contact point from the boundary conditions (eq. 11) and the
closed-form energy of the membrane bound to the parabolic tip.  All scaled with
R_tip = 1 and energies in units of πκ.

State vector ``y = (ψ, ρ, z, p_ψ, p_ρ, E)`` where E accumulates the *excess*
free-membrane energy ∫ [p_ψ²/(4ρ) + 4σ̃ρ sin²(ψ/2)] ds, i.e. ∫ (κ/2 K² + σ) dA / πκ
minus the tension energy of the flat annulus, σ̃(ρ_end² − ρ_start²) (since
∫ 2σ̃ρ cos ψ ds = σ̃ Δρ²); written without cancellation for tiny slopes.

Sign conventions: ψ is the angle to the horizontal, ψ = α > 0 at the contact
point c = tan α (the tip surface z = −h0 + ρ²/2), z = 0 at the rim; f̃ > 0
pushes the tip into the pore.  The contact-curvature condition reads
ψ̇(0) = cos³α − √w̃.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["rhs", "jac", "hamiltonian", "contact_state", "bound_energy", "N_STATE"]

N_STATE = 6


def rhs(y, F, sigma):
    """dy/ds for state array y of shape (6, ...)."""
    psi, rho, _z, ppsi, prho, _e = y
    s, c = np.sin(psi), np.cos(psi)
    ir = 1.0 / rho
    return np.array([
        0.5 * ppsi * ir - s * ir,
        c,
        s,
        (ppsi * ir - F) * c + prho * s,
        ppsi * ir * (0.25 * ppsi * ir - s * ir) + 2.0 * sigma,
        0.25 * ppsi * ppsi * ir + 4.0 * sigma * rho * np.sin(0.5 * psi) ** 2,
    ])


def jac(y, F, sigma):
    """∂(dy/ds)/∂y with shape (6, 6, ...) and ∂(dy/ds)/∂F with shape (6, ...)."""
    psi, rho, _z, ppsi, prho, _e = y
    s, c = np.sin(psi), np.cos(psi)
    ir = 1.0 / rho
    ir2 = ir * ir
    J = np.zeros((6, 6) + np.shape(psi))
    J[0, 0] = -c * ir
    J[0, 1] = -0.5 * ppsi * ir2 + s * ir2
    J[0, 3] = 0.5 * ir
    J[1, 0] = -s
    J[2, 0] = c
    J[3, 0] = -(ppsi * ir - F) * s + prho * c
    J[3, 1] = -ppsi * c * ir2
    J[3, 3] = c * ir
    J[3, 4] = s
    J[4, 0] = -ppsi * c * ir2
    J[4, 1] = -0.5 * ppsi * ppsi * ir2 * ir + 2.0 * ppsi * s * ir2 * ir
    J[4, 3] = 0.5 * ppsi * ir2 - s * ir2
    J[5, 0] = 2.0 * sigma * rho * s
    J[5, 1] = -0.25 * ppsi * ppsi * ir2 + 4.0 * sigma * np.sin(0.5 * psi) ** 2
    J[5, 3] = 0.5 * ppsi * ir
    dF = np.zeros((6,) + np.shape(psi))
    dF[3] = -c
    return J, dF


def hamiltonian(y, F, sigma):
    """Scaled Hamiltonian H̃ (eq. 9 with p_z = 0); zero on every physical profile."""
    psi, rho, _z, ppsi, prho = y[:5]
    return (0.25 * ppsi * ppsi / rho - ppsi * np.sin(psi) / rho - 2.0 * sigma * rho
            + prho * np.cos(psi) + F * np.sin(psi))


def contact_state(alpha, F, sigma, w, z0=0.0):
    """State at the contact point from ψ = α, ρ = tan α, the curvature condition and H = 0."""
    sa, ca = math.sin(alpha), math.cos(alpha)
    rho = math.tan(alpha)
    psidot = ca**3 - math.sqrt(w)
    ppsi = 2.0 * (rho * psidot + sa)
    rest = 0.25 * ppsi * ppsi / rho - ppsi * sa / rho - 2.0 * sigma * rho + F * sa
    prho = -rest / ca
    return np.array([alpha, rho, z0, ppsi, prho, 0.0])


def _pow_m1(u2, a):
    """(1 + u2)**a − 1 without cancellation."""
    return math.expm1(a * math.log1p(u2))


def bound_energy(c, sigma, w):
    """Energy of the membrane bound to the tip, 0 ≤ ρ ≤ c, units of πκ.

    Ẽ_bound = ∫_0^c ρ √(1+ρ²) [2σ̃ − w̃ + K²] dρ with the paraboloid's total
    curvature K = (1+ρ²)^{-3/2} + (1+ρ²)^{-1/2}; in closed form with u = 1 + ρ²:
    ∫ = (2σ̃ − w̃)(u^{3/2} − 1)/3 + ½[−⅔(u^{-3/2} − 1) − 4(u^{-1/2} − 1) + 2(u^{1/2} − 1)].
    """
    u2 = c * c
    area_part = _pow_m1(u2, 1.5) / 3.0
    bend = 0.5 * (-(2.0 / 3.0) * _pow_m1(u2, -1.5) - 4.0 * _pow_m1(u2, -0.5) + 2.0 * _pow_m1(u2, 0.5))
    return (2.0 * sigma - w) * area_part + bend
