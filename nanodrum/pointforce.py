"""Zero tension, exponentially small contact radius: the point-force limit in closed form.

Scope: σ̃ = 0, w̃ = 0, scaled units (R_tip = 1, lengths in R_tip, f̃ = F R_tip/(πκ),
energies in πκ).  When the contact radius c is exponentially small (at σ̃ = 0 this
happens at tiny forces, c ~ e^{−4/f̃}, and again at large pores and large indentations,
where c < e^{−450} at R̃_pore = 40, u = h0/h0max ≈ 0.17) the tip size drops out: the free
membrane is, up to relative corrections O(c² ln² c), the exact nonlinear shape under a
point force.  This module gives that shape, its force, energy and contact radius in closed
form.

Derivation
----------
1. *The energy is conformally invariant.*  With σ̃ = 0 the free-membrane energy is
   (κ/2)∫K² dA = (κ/2)∫(k₁−k₂)² dA + 2κ∫K_G dA.  For the clamped membrane (ψ = 0 on
   the rim circle, which therefore has geodesic curvature 1/R_pore in the surface) and a
   C¹ apex, Gauss–Bonnet gives ∫K_G dA = 2π − ∮k_g ds = 0, so
   Ẽ = ½∫(k₁−k₂)² dA/π, and the integrand (k₁−k₂)² dA is pointwise invariant under
   Möbius transformations, which also preserve the tangency of the membrane with the flat
   outer membrane (substrate plane z = 0, ρ > R) along the rim.
2. *Invert at the apex.*  Put the point force at the apex P = (0, −h0) and use lengths
   in units of R = R̃_pore, x = h0/R.  The inversion X ↦ X/|X|² centred at P maps the
   plane z = 0 onto the sphere of radius 1/(2x) through P (centre (0, 1/(2x))), the rim
   to the circle ρ' = 1/(1+x²), z' = x/(1+x²) on it, and the apex (where a point-force
   membrane rises like ρ² ln ρ) to a logarithmic, i.e. catenoidal, end:
   z' = z/|X|² ≈ A ln ρ + B with ρ' = 1/ρ.  Minimal surfaces have k₁ = −k₂ and are
   Willmore, so the image of the membrane is the catenoid ρ' = a cosh t, z' = z_c + a t,
   t ≥ t₀, tangent to the sphere along the rim circle.  Tangency fixes
   sinh t₀ = (1/x − x)/2, i.e. t₀ = −ln x, then a = ρ'_rim/cosh t₀ = 2x/(1+x²)² and
   z_c = x/(1+x²) + a ln x; the apex is t → ∞ (for x > 1 the curve passes the neck t = 0,
   the membrane overhangs).
3. *Energy.*  On the catenoid (k₁−k₂)² = −4K_G, so Ẽ = (2/π)·(area of the Gauss image)
   = (2/π)·2π(1 − cos θ) where θ is the normal's angle to the axis on the rim circle:
   tan θ = 1/sinh t₀ = 2x/(1−x²), θ = 2 arctan x, and

        Ẽ = 8x²/(1 + x²),     f̃ = dẼ/dh̃0 = 16x / (R (1 + x²)²)

   (the previous note's f = 16x/(R(1+x²)²) is correct; the catenoid neck is a = f̃R/8).
   Small x: f̃ = 16 h0/R², the clamped plate (K̃ = 16/R̃²).  The force has its maximum
   3√3/R at x = 1/√3 and falls as 16/(R x³) beyond.  The tests check the energy by
   quadrature along the profile and the profile against the shape equations.
4. *Contact radius (matching).*  Near the apex the closed form is
   z + h0 = ρ²[a₃ + a₄ ln ρ] + O(ρ⁴ ln²ρ / R²) with a₄ = −f̃/8, a₃ = (f̃/8) ln(16/f̃) + z_c/R.
   On c ≤ ρ ≪ 1 the slopes are small and the exact linear contact solution
   h = h₁ + h₂ ln ρ + a₃ρ² + a₄ρ² ln ρ with h(c) = −h0 + c²/2, h'(c) = c, h''(c) = 1
   (exact at the paraboloid in Monge form; ψ̇(c) = cos³α is h'' = 1) gives
   h₂ = a₄c², a₃ = ½ − a₄(ln c + 1), hence

        ln c = ln(16/f̃) − 1 + (8/f̃)(z_c/R − ½).

   Between c and the outer region the gap to the tip, z_tip − h, vanishes at c with
   its derivative (f̃/8)(c²/ρ − ρ + 2ρ ln(ρ/c)), which is ≥ 0 for ρ ≥ c (zero at c,
   increasing), so the inner part is admissible; the closed form itself must not be read
   below ρ ≈ e·c (there it lies inside the tip: gap = ρ²(f̃/8)(ln(ρ/c) − 1) + O(ρ⁴)).
5. *What is neglected.*  The finite-c solution differs from the closed form by the ln ρ
   mode h₂ = −f̃c²/8 and by the nonlinear corrections to the contact conditions, both
   relative O(c²), times powers of ln c: measured against collocation at R̃ = 3 the
   relative force difference is ≈ c² (c = 1.0e-2: 1.3e-4; c = 0.12: 8.5e-3; c = 1e-7:
   2.6e-12, the collocation tolerance), and at R̃ = 40 (ln c from −50 to −471) the
   collocation equals the closed form to ≤ 7e-10 in f̃ and ≤ 3e-11 in Ẽ.  The closed form is used below
   ln c = :data:`LOG_C_CROSSOVER` = −50, where c² ln² c < 1e-39: the result is exact to
   double precision; its stated error (``tolerance``) is the round-off of the closed form.
6. *Admissibility.*  The membrane must not enter the tip anywhere: the gap
   ρ²/2 − (z + h0) is evaluated along the closed-form profile (z + h0 computed relative to
   the apex, without cancellation) from ρ = :data:`PROFILE_START` to the rim; below that
   the asymptotic gap above is positive (ln(ρ/c) > 1 there since ln c < −50).  A profile
   that enters the tip is refused with status 8, as the collocation does.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

__all__ = ["PointForceCap", "point_force_cap", "LOG_C_CROSSOVER", "LOG_C_REFUSE", "PROFILE_START",
           "cap_force", "cap_energy", "cap_log_contact_radius"]

#: The closed form replaces collocation when its contact radius is below e^{LOG_C_CROSSOVER}.
LOG_C_CROSSOVER = -50.0
#: Between LOG_C_CROSSOVER and LOG_C_REFUSE the closed form only refuses (status 8) points whose
#: membrane enters the tip far from it by much more than its O(c²) error (NonlinearProblem.point_force_refusal).
LOG_C_REFUSE = -10.0
#: Closed-form profiles start at this radius (units R_tip); below it the membrane is the
#: linear contact solution of the docstring (item 4), admissible by construction.
PROFILE_START = 1e-6


def cap_force(h0, pore):
    """f̃ = 16x/(R(1+x²)²), x = h0/R: the σ̃ = 0 point-force force."""
    x = np.asarray(h0, dtype=float) / pore
    return 16.0 * x / (pore * (1.0 + x * x) ** 2)


def cap_energy(h0, pore):
    """Ẽ = 8x²/(1+x²): the σ̃ = 0 point-force energy (units πκ, constant-indentation ensemble)."""
    x = np.asarray(h0, dtype=float) / pore
    return 8.0 * x * x / (1.0 + x * x)


def _constants(x):
    a = 2.0 * x / (1.0 + x * x) ** 2
    zc = x / (1.0 + x * x) + a * math.log(x)
    return a, zc


def cap_log_contact_radius(h0, pore):
    """ln c of the matched contact (docstring item 4) for σ̃ = w̃ = 0."""
    x = h0 / pore
    f = 16.0 * x / (pore * (1.0 + x * x) ** 2)
    _, zc = _constants(x)
    return math.log(16.0 / f) - 1.0 + (8.0 / f) * (zc / pore - 0.5)


@dataclass(frozen=True)
class PointForceCap:
    """The closed-form point-force membrane at one indentation (σ̃ = w̃ = 0)."""

    pore: float
    h0: float
    f: float
    energy: float
    log_c: float
    s: np.ndarray
    psi: np.ndarray
    rho: np.ndarray
    z: np.ndarray  # relative to the rim (z = 0 there)
    p_psi: np.ndarray
    p_rho: np.ndarray  # from H = 0 and the p_ψ equation (see eq_residual)
    eq_residual: np.ndarray  # A sin ψ + B cos ψ: H = sin ψ · this, p_ψ-equation residual = cos ψ · this
    gap: np.ndarray  # z_tip − z (≥ 0: outside the tip)
    rim_residual: float

    @property
    def min_gap(self) -> float:
        return float(np.min(self.gap))

    @property
    def rho_min_gap(self) -> float:
        return float(self.rho[int(np.argmin(self.gap))])


def _inverted_catenoid(t, x):
    """Profile (in units of R, relative to the apex) and its t-derivatives up to third order."""
    a, zc = _constants(x)
    ch, sh = np.cosh(t), np.sinh(t)
    # catenoid X'(t) and derivatives
    P = [np.array([a * ch, zc + a * t]),
         np.array([a * sh, a + 0 * t]),
         np.array([a * ch, 0 * t]),
         np.array([a * sh, 0 * t])]
    dot = lambda u, v: u[0] * v[0] + u[1] * v[1]
    q = dot(P[0], P[0])
    q1 = 2 * dot(P[0], P[1])
    q2 = 2 * (dot(P[1], P[1]) + dot(P[0], P[2]))
    q3 = 2 * (3 * dot(P[1], P[2]) + dot(P[0], P[3]))
    g0 = 1.0 / q
    g1 = -q1 / q**2
    g2 = -q2 / q**2 + 2 * q1**2 / q**3
    g3 = -q3 / q**2 + 6 * q1 * q2 / q**3 - 6 * q1**3 / q**4
    X0 = P[0] * g0
    X1 = P[1] * g0 + P[0] * g1
    X2 = P[2] * g0 + 2 * P[1] * g1 + P[0] * g2
    X3 = P[3] * g0 + 3 * P[2] * g1 + 3 * P[1] * g2 + P[0] * g3
    return X0, X1, X2, X3


def point_force_cap(h0: float, pore: float, n: int = 1500) -> PointForceCap:
    """Closed-form σ̃ = w̃ = 0 point-force membrane at indentation h0 (0 < h0 < R²/2).

    Profile on n points from ρ = PROFILE_START (apex side) to the rim, arclength s from
    there, with the full Hamiltonian state; see the module docstring."""
    R = float(pore)
    x = float(h0) / R
    a, zc = _constants(x)
    f = 16.0 * x / (R * (1.0 + x * x) ** 2)
    t0 = -math.log(x)
    # apex end: rho_hat ≈ (2/a) e^{-t}
    t1 = math.log(2.0 * R / (a * PROFILE_START))
    m = max(n - 200, 100)
    t = np.unique(np.concatenate([np.linspace(t0, t1, m),
                                  t0 + (t1 - t0) * np.geomspace(1e-8, 0.02, 200)]))[::-1]
    X0, X1, X2, X3 = _inverted_catenoid(t, x)
    # orientation: s grows from the apex to the rim, i.e. as t decreases (d/ds = −(1/v) d/dt)
    rh, zr = X0  # units of R, z relative to the apex
    v = np.hypot(X1[0], X1[1])
    psi = np.arctan2(-X1[1], -X1[0])
    N = X1[0] * X2[1] - X1[1] * X2[0]
    Nt = X1[0] * X3[1] - X1[1] * X3[0]
    vt = (X1[0] * X2[0] + X1[1] * X2[1]) / v
    psi_s = -N / v**3
    psi_ss = (Nt / v**3 - 3.0 * N * vt / v**4) / v
    # arclength (units of R): s = ∫ v |dt|, Simpson's rule on each cell (speed at the cell midpoints)
    dt = -np.diff(t)
    Xm1 = _inverted_catenoid(0.5 * (t[1:] + t[:-1]), x)[1]
    ds = dt / 6.0 * (v[1:] + 4.0 * np.hypot(Xm1[0], Xm1[1]) + v[:-1])
    s_hat = np.concatenate([[0.0], np.cumsum(ds)])
    # back to R_tip units
    rho = R * rh
    s = R * s_hat
    z = R * zr - h0
    F = f
    sp, cp = np.sin(psi), np.cos(psi)
    ps = psi_s / R
    pss = psi_ss / R**2
    p_psi = 2.0 * (rho * ps + sp)
    dp_psi = 2.0 * (2.0 * cp * ps + rho * pss)
    # H = A + p_ρ cos ψ = 0 and the p_ψ equation B = p_ρ sin ψ; consistent iff A sin ψ + B cos ψ = 0
    A = 0.25 * p_psi**2 / rho - p_psi * sp / rho + F * sp
    B = dp_psi - (p_psi / rho - F) * cp
    p_rho = B * sp - A * cp  # satisfies both where the residual vanishes (no division at cos ψ = 0)
    eq_res = A * sp + B * cp
    gap = 0.5 * rho**2 - R * zr
    rim = max(abs(float(psi[-1])), abs(float(rho[-1]) - R), abs(float(z[-1])))
    return PointForceCap(R, float(h0), float(f), float(8.0 * x * x / (1.0 + x * x)),
                         float(math.log(16.0 / f) - 1.0 + (8.0 / f) * (zc / R - 0.5)),
                         s, psi, rho, z, p_psi, p_rho, eq_res, gap, rim)
