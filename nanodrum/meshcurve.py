"""Curve method "mesh": f̃(h̃0) by our own Newton on a fixed graded mesh, continued along the curve.

Scope: for (σ̃, w̃ = 0, R̃_pore) and an array of indentations h̃0 (scaled units), the force of the
exact nonlinear theory with a per-point error estimate, status and method.  Used through
``nanodrum.curve.force_indentation(..., method="mesh")``.  numpy/scipy only.

The boundary value problem is that of :func:`nanodrum.collocation.solve_collocation`, mode "h0":
t = s/S ∈ [0, 1], unknown parameters p = (ln c, S, f̃) (c = tan α; ln c keeps c > 0 during Newton),
the five states y = (ψ, ρ, z, p_ψ, p_ρ) of :mod:`nanodrum.shape` (the energy E is not an unknown: it
is integrated after convergence by the scheme's own Simpson rule), conditions at the contact point
ψ = α, ρ = tan α, p_ψ = 2(ρ cos³α + sin α), H = 0, z = −h̃0 + tan²α/2 and at the rim ψ = 0,
ρ = R̃_pore, z = 0.

Discretisation.  A FIXED mesh (no adaptive refinement) of :data:`N_NODES` nodes in t, equidistributing
a node density that is the sum of four parts, weights 1 : L : 1 : 1: uniform; ∝ 1/(c + s) (the
logarithmic behaviour of the free membrane near a contact point of radius c; L = max(1, log10(S/c)/3)
gives it more nodes when c is many decades below S); ∝ exp(−s/(5ℓ)) at the contact point and
∝ exp(−(S−s)/(5ℓ)) at the rim (the exponential tension layers, ℓ = min(λ, R̃_pore, S), λ = 1/√σ̃;
exponent 1/5: the density that equidistributes the error of a 4th-order scheme in a layer
e^{−s/ℓ}).  The scheme is Hermite–Simpson (3-stage Lobatto IIIA, 4th order, A-stable and symmetric,
so the growing and decaying tension modes keep their dichotomy on cells much wider than λ — the
R_pore/λ = 1000 curve needs no more nodes than R_pore/λ = 10) — the scheme of scipy's ``solve_bvp``
— with its analytic Jacobian (:func:`shape_5`, the rows of :func:`nanodrum.shape.jac` without E;
checked against it and against finite differences in tests/core/test_mesh_curve.py).

Linear algebra.  The parameters are carried as constant states (p_{i+1} − p_i = 0), so the Newton
matrix is square and banded with 8 unknowns per node (lower/upper bandwidth 9/7:
collocation row a of interval k against y_k … y_{k+1}, only the non-zero pattern is stored), factorised by
LAPACK dgbtrf (partial pivoting) and solved by dgbtrs: O(N) per iteration.  Per mesh, the constant
entries of the band (continuity and rim rows), its Fortran-order buffer (factorised in place) with
strided views onto the interval and contact blocks, and the Jacobian buffers are built once (no
per-iteration allocation or fancy-index scatter of the band or the Jacobians).  Newton stops when the
remaining error estimated from quadratic convergence, δ_k³/δ_{k−1}² (δ the scaled step), is below
:data:`NEWTON_TOL` = 1e-11; steps above 0.3 (cold starts) are damped by the natural monotonicity
test.  After a full step below 1e-2 the iteration continues with chord steps (the same factorisation,
residual only) while they contract 100x per step, down to an estimated remaining error 1e-13 (on the
100-point benchmark curve 1 full step + 1–3 chord steps (2 on 44 points) in place of 2 full steps; the forces are closer
to the fully iterated discrete solution than with the 2 full steps: 4e-14 against 5e-12 at R_pore/λ 1).

Curve.  The requested h̃0 are marched in increasing order; each point's Newton starts from the
Lagrange extrapolation of the last three converged solutions (quadratic) in h̃0^(1/2)
(:data:`PREDICTOR_POWER`; states, S, f̃ grow like h̃0 at small u, so the former extrapolation in ln h̃0
was ~7 % off in f̃ and the states), except ln c: the extrapolated offset ln c − ln c_lin(h̃0) from the
linear theory's contact radius (a table per curve, :meth:`_Solvers.linear_logc`), plus ln c_lin(h̃0) —
where c ~ e^{−4/f̃} the plain extrapolation of ln c was off by 0.2–2 in ln c.  Newton iterations (fine +
coarse) measured against the ln h̃0 predictor: 117 → 61 on the bench's R_pore/λ = 1 curve (σ̃ = 1/9,
R̃ = 3, 10 points u 0.01–0.5), 75 → 55, 52 → 43, 44 → 39, 44 → 38 at R_pore/λ 10, 30, 100, 1000,
430 → 405 on the 100-point benchmark curve.  The march starts from the linear theory's profile at
the first h̃0 (:func:`_linear_start`), or — where that Newton fails (at large u the linear force is
several times off) — from the linear theory at h̃0/2, h̃0/4, … and an internal march up to h̃0
(:func:`_cold_start`).  The mesh is re-graded when the predicted ln c or ln S moved by more than
:data:`REMESH_LOG` (the solutions are carried over by their cubic Hermite interpolants), and once
more after convergence when the converged c, S are far from those the mesh was graded for.

Tiny contact radii (matched start). Where the contact radius is below :data:`C_SWITCH_FACTOR`·min(1, λ) =
1e-7 min(1, λ) (c ~ e^{−4/f̃} at small tension) the mesh starts at ρm = 10⁻³ min(1, λ) instead of the
contact point, matched there — as in :func:`nanodrum.collocation.solve_collocation` with ``inner`` — to the
exact linear solution on c ≤ ρ ≤ ρm (:meth:`nanodrum.linear.LinearProblem.inner_state`: ψ, p_ψ, z at ρm from
(ln c, f̃); evaluated through :class:`nanodrum.linear.InnerMatch`, whose outputs are affine in f̃ at fixed
ln c: ∂/∂f̃ analytic, ∂/∂ln c by a forward difference, one basis evaluation per Newton matrix where there
were four inner solutions), with ln c still the unknown; its energy is added to Ẽ. The march switches
formulation when the predicted c crosses the threshold: from the matched start to the contact start by
converting the last matched solution (:func:`_contact_points`: the inner linear solution prepended, the
predictor of the first contact-start point; before, a cold start: a linear start and a secant point), the
other way (not met on an increasing march) by a cold start. The threshold was C_MIN_FACTOR = 1e-10, the
floor below which a contact-start solution is not accepted: a point predicted just above it and converged
just below fell back to the per-point collocation (σ̃ = 1/9, R̃ = 3, u = 0.02: c = 9.2e-11), and the contact
start's Newton fails towards it (cold start at c ~ 5e-12, coarse solve at ~3e-11); the matched start is
valid up to c = 0.1 ρm, so the switch is 1000× above the floor. In the overlap the two formulations agree to
3e-12 (σ̃ = 1/9, u 0.022–0.034: c ~ 1e-10 … 1e-6, estimates 2e-10 … 2e-9; tests/core/test_mesh_curve.py).
Measured: at ln c = −47 … −4.7·10⁴ (σ̃ = 0.1, 0 and 1000, R̃ = 3) the forces agree with collocation / the
point-force closed form to 1e-13 … 1e-8.

Error estimate per point.  The same problem is solved on the coarse meshes made of every other node
(f̃₂) and of every 4th node (f̃₃; one Newton step from the fine solution f̃₁, repeated while the step is
above :data:`COARSE_STEP_TOL`); D₁ = f̃₁ − f̃₂, D₂ = f̃₂ − f̃₃, q = D₂/D₁ (16 asymptotically).  The
returned force is the Richardson-extrapolated f̃₁ + D₁/15; the reported estimate is
max(|D₁|/15, |D₂|/240) relative, times :data:`NONASYMPTOTIC_SAFETY` = 4 where q is outside
[:data:`RATIO_LOW`, :data:`RATIO_HIGH`] = [12, 20], and not below :data:`ERROR_FLOOR` = 1e-14 (rounding: at
σ̃ = 0, u = 1e-5 the levels agreed to a few ulps, estimate 5e-17, against an error of 1e-16).

Why the second term: with f̃_h = f̃ + A h⁴ + B h⁶ the returned force's error is 3.2 |B h⁶|, while
|D₁|/15 = |A h⁴ + 4.2 B h⁶| vanishes where A h⁴ ≈ −4.2 B h⁶ — along a curve, where the leading error
coefficient changes sign against the next one.  |D₂|/240 = |A h⁴ + 16.8 B h⁶| does not vanish there, and
max(|A h⁴ + 4.2 B h⁶|, |A h⁴ + 16.8 B h⁶|) ≥ 6.3 |B h⁶| for every A: in this model the estimate bounds
the returned force's error with a margin ≥ 2 (5 and 17 for a pure h⁶, h⁸ error).  Why the factor: where
the coarse levels are not asymptotic the model does not hold — towards U_MAX at R_pore/λ = 1000 the error
on 81 nodes changes sign against the one on 41 (per-level ratios −2.6 … −17) and the extrapolation goes
the wrong way; there q drifts away from 16 (21–51), and the estimate without the factor was up to 1.6×
under the error.  q in [12, 20] is |B h⁶| ≤ 0.02 |A h⁴| in the model.

Measured, against this scheme on 641 nodes (itself within 1e-14 of collocation at tol 1e-10, 1e-11 where
checked): 2057 points of 54 curves — R̃_pore 1.5, 3, 10, 40, R_pore/λ 0–1000 (σ̃ to 4.4e4), u 1e-3–U_MAX on
40 or 60 points, tiny forces u 1e-7–1e-3 (f̃ down to 1e-4), u 0.7–U_MAX at R_pore/λ 100–1000.  The
previous two-level estimate |D₁|/15 was below the returned force's error on 20 of them (by up to 6.6×:
near U_MAX at R_pore/λ = 1000; 3.3× at R_pore/λ = 30, u = 0.21 on the bench's cost curve); this estimate
on none: at most 0.44 of it (R̃ 10, R_pore/λ 1000, u 0.73, q = 16.3; 0.40 on the 162 points outside
[12, 20]; 0.25 away from u > 0.7 at R_pore/λ ≥ 1000; median 0.005).  In the asymptotic regime the
estimate is the two-level one within 2× (|D₂|/240 ≈ |D₁|/15: the error of the *un*extrapolated fine value,
conservative for the returned one).  Tried and not kept: bisecting the cells where q is far from
16 (the finer levels of such a point were not asymptotic either — per-level error ratios 8, 12, 5.9 at
R̃ 1.5, R_pore/λ 10, u 0.02 — and their estimate was 2× under the error).  Cost: one Newton step on n/4
nodes per point (+6–9 % shape-equation evaluations, +14–26 % CPU time on the bench's cost curves); the
returned forces are unchanged where the estimate stays below ``rtol`` (bitwise, on the sweep's
high-tension curves).  Where the third level is missing (no nested mesh of every 4th node, or its Newton
failed) or the estimate is above ``rtol``, the cells are doubled (a mesh of 2n − 1 nodes graded for the
converged solution, its three levels solved anew; up to :data:`N_NODES_MAX` nodes; nested bisection of
the old mesh instead made the refined forces at R_pore/λ = 1000, u ≤ 0.006 up to 6.8× worse).

Fallback (never a silent number).  A point goes to the exact per-point solver
(:meth:`nanodrum.nonlinear.NonlinearProblem.solve_h0`: collocation, its linear and point-force
limits, the matched start) — with the reason in ``messages`` and ``methods_used`` — when

* w̃ > 0 (not supported by this method: every point, reason stated);
* u = h̃0/h̃0max > :data:`U_MAX` (the annulus layer of width ≈ (h̃0max − h̃0)/R̃_pore near the maximal
  indentation is not what the mesh is graded for);
* the linear contact radius is below e^:data:`LOG_C_MIN` (f̃ ~ 1e-6: there the exact solver's linear
  limit applies), or a contact-start solution converged to c below :data:`C_MIN_FACTOR`·min(1, λ);
* Newton (from the predictor, and once more from a cold start) does not converge, the profile is
  unphysical (c ≥ R̃_pore, S ≤ 0, ρ ≤ 0, a profile inside the tip), or the error estimate exceeds
  ``rtol`` on N_NODES_MAX nodes.

After a fallback the march restarts cold at the next point.
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.interpolate import CubicHermiteSpline
from scipy.linalg import lapack

from .shape import bound_energy, hamiltonian

_dgbtrf, _dgbtrs = lapack.dgbtrf, lapack.dgbtrs

__all__ = ["mesh_curve", "MeshSolver", "mesh_nodes", "N_NODES", "U_MAX", "C_MIN_FACTOR", "C_SWITCH_FACTOR",
           "MAX_NEWTON"]

N_NODES = 81  # nodes of the fine mesh (odd: the coarse mesh is every other node)
N_NODES_MAX = 641  # the refinement doubles the cells up to this many nodes
U_MAX = 0.97  # beyond u = h0/h0max: fallback (annulus layer near the maximal indentation)
C_MIN_FACTOR = 1e-10  # a contact-start solution with c below C_MIN_FACTOR min(1, λ) is not accepted, and ...
C_SWITCH_FACTOR = 1e-7  # ... below C_SWITCH_FACTOR min(1, λ) (predicted) the march uses the matched start (from
# ρm = 1e-3 min(1, λ), valid while c ≤ 0.1 ρm): the contact start's Newton is fragile towards 1e-10 (measured at
# σ̃ = 1/9, R̃ = 3: its cold start stalls at c ~ 5e-12, its coarse solve at c ~ 3e-11), the matched start is not
LOG_C_MIN = -5e4  # ln c below this: fallback (tested down to ln c = -4.7e4 against collocation, point-force limit)
MAX_NEWTON = 12
NEWTON_TOL = 1e-11  # converged when the estimated remaining scaled error δ_k³/δ_{k−1}² is below this
NEWTON_STEP_MAX = 1e-5  # ... and the last scaled step is below this
COARSE_STEP_TOL = 1e-4  # the coarse solve (one Newton step from the fine solution) repeats above this
COARSE2_MIN_NODES = 9  # the third level of the estimate (every 4th node) needs at least this many nodes
RATIO_LOW, RATIO_HIGH = 12.0, 20.0  # D2/D1 (3 nested meshes) in this band: the asymptotic regime, else ...
NONASYMPTOTIC_SAFETY = 4.0  # ... the estimate times this (module docstring: measured margins)
ERROR_FLOOR = 1e-14  # no estimate below this: differences of a few ulps (σ̃ = 0, u = 1e-5: estimate 5e-17, error 1e-16)
DAMP_ABOVE = 0.3  # Newton steps above this scaled size are damped
CHORD_BELOW = 1e-2  # after a full step below this, chord steps (the same factorisation) ...
CHORD_THETA = 1e-2  # ... while they contract by at least this factor ...
CHORD_TOL = 1e-2 * NEWTON_TOL  # ... until the estimated remaining error θδ/(1 − θ) is below this
REMESH_LOG = 0.25
INNER_POINTS = 60  # radii of the inner solution when a matched-start point becomes a contact-start point
COLD_HALVINGS = 6  # a cold start tries the linear theory at h0, h0/2, ..., h0/2^6
COLD_U_MIN = 0.01  # ... not below u = 0.01
COLD_STEP = 0.15  # internal march of a cold start: steps of at most 0.15 in ln h0
COLD_SECANT = 0.02  # ... and a point at (1 − 0.02) h0 for the secant of the next point
PREDICTOR_POINTS = 3  # the predictor extrapolates the last 3 converged points (quadratic) ...
PREDICTOR_POWER = 0.5  # ... in h0^(1/2) (ln c: its offset from the linear theory's, in ln h0)
NS = 5  # states (ψ, ρ, z, p_ψ, p_ρ)
NP = 3  # parameters (α, S, f̃)
NB = NS + NP
KL, KU = 9, 7  # bandwidths of the Newton matrix (collocation row 0 vs y_{k+1}: +7; row 4 vs y_k: -9)


def mesh_nodes(n: int, c: float, S: float, lam: float, pore: float) -> np.ndarray:
    """Fixed mesh on t ∈ [0, 1] with n nodes (module docstring): the inverse of the cumulative node
    density uniform + 1/(c+s) + exp(−s/5ℓ) + exp(−(S−s)/5ℓ), weights 1 : L : 1 : 1 with
    L = max(1, log10(S/c)/3) (more nodes for the logarithmic part when c is many decades below S)."""
    ell = min(lam, pore, S)
    q = np.linspace(0.0, 1.0, 1201)
    s = np.unique(np.concatenate([S * q**3, S - S * q**2]))
    a = 5.0 * ell
    c0 = max(c, 1e-300)
    L = max(1.0, math.log10(1.0 + S / c0) / 3.0)
    ea = -math.expm1(-S / a)
    cum = (s / S + L * np.log1p(s / c0) / math.log1p(S / c0) - np.expm1(-s / a) / ea
           + (np.exp(-(S - s) / a) - math.exp(-S / a)) / ea) / (3.0 + L)
    cum[0], cum[-1] = 0.0, 1.0
    t = np.interp(np.linspace(0.0, 1.0, n), cum, s) / S
    t[0], t[-1] = 0.0, 1.0
    return t


def shape_5(Y, F, sigma):
    """The shape equations of :func:`nanodrum.shape.rhs` without the energy row, and their Jacobian
    (:func:`nanodrum.shape.jac`) in the layout of the Newton assembly: g (5, m), ∂g/∂y (m, 5, 5),
    ∂g/∂F (m, 5)."""
    psi, rho, _z, pp, pr = Y
    s, c = np.sin(psi), np.cos(psi)
    ir = 1.0 / rho
    q = pp * ir
    sr = s * ir
    m = psi.size
    g = np.empty((NS, m))
    g[0] = 0.5 * q - sr
    g[1] = c
    g[2] = s
    g[3] = (q - F) * c + pr * s
    g[4] = q * (0.25 * q - sr) + 2.0 * sigma
    J = np.zeros((m, NS, NS))
    J[:, 0, 0] = -c * ir
    J[:, 0, 1] = (-0.5 * q + sr) * ir
    J[:, 0, 3] = 0.5 * ir
    J[:, 1, 0] = -s
    J[:, 2, 0] = c
    J[:, 3, 0] = -(q - F) * s + pr * c
    J[:, 3, 1] = -q * c * ir
    J[:, 3, 3] = c * ir
    J[:, 3, 4] = s
    J[:, 4, 0] = -q * c * ir
    J[:, 4, 1] = (-0.5 * q * q + 2.0 * q * sr) * ir
    J[:, 4, 3] = (0.5 * q - sr) * ir
    dF = np.zeros((m, NS))
    dF[:, 3] = -c
    return g, J, dF


class MeshSolver:
    """Hermite–Simpson discretisation of the mode-"h0" BVP on a fixed mesh ``t`` and its Newton."""

    def __init__(self, sigma: float, w: float, pore: float, t: np.ndarray, inner=None, rho_m=None):
        self.sigma, self.w, self.pore = float(sigma), float(w), float(pore)
        # matched start (tiny contact radius): the mesh starts at rho_m, where the linear inner solution
        # on c <= rho <= rho_m, inner(ln c, f) -> (h', h'', h(rho_m) - h(c), E_in), gives the state
        self.inner, self.rho_m = inner, rho_m
        self.sw = math.sqrt(self.w)
        self.t = np.asarray(t, float)
        n = self.n = self.t.size
        self.h = np.diff(self.t)
        self.dim = NB * n
        # LAPACK gbsv storage a[i, j] at ab[KL + KU + i - j, j], held in Fortran order (dgbtrf factorises it
        # in place, no copy): a[i, j] at flat position KL + KU + i - j + NR j, NR = 2 KL + KU + 1 rows
        off, NR = KL + KU, 2 * KL + KU + 1
        dim = self.dim
        self._nr = NR
        ab0 = np.zeros((NR, dim), order="F")
        fl = ab0.T.reshape(-1)  # (a view: the Fortran-order buffer)
        flat = lambda i, j: off + i - j + NR * j
        # constant entries: parameter continuity p_{k+1} - p_k = 0, rim rows ψ, ρ, z of the last node
        kk = NB * np.arange(n - 1)[:, None] + NS + np.arange(NP)[None, :]
        fl[flat(kk + NS, kk).ravel()] = -1.0
        fl[flat(kk + NS, kk + NB).ravel()] = 1.0
        c0 = NB * (n - 1)
        fl[flat(dim - 3 + np.arange(3), c0 + np.arange(3))] = 1.0
        self._ab0 = ab0
        # the non-constant entries as strided views: collocation row a of interval k (row NS + 8k + a)
        # against column 8k + b (y_k, p_k, y_{k+1}: b < NB + NS) at off + NS + a + (NR - 1) b + NR NB k;
        # contact rows r < NS against node 0's states and parameters (c < NB) at off + r + (NR - 1) c
        # the buffer the Newton matrix is assembled (and LU-factorised in place) in: re-used by every call
        self._ab = ab0.copy(order="F")
        fb = self._ab.T.reshape(-1)
        it = fb.itemsize
        ast = np.lib.stride_tricks.as_strided
        self._M_view = ast(fb[off + NS:], shape=(n - 1, NS, NB + NS), strides=(NR * NB * it, it, (NR - 1) * it))
        self._D_view = ast(fb[off:], shape=(NS, NB), strides=(it, (NR - 1) * it))
        self._I = np.eye(NS)
        self._hh = self.h[None, :]
        self._mh6 = -self.h[:, None, None] / 6.0
        self._Jn = np.zeros((n, NS, NS))  # Jacobian buffers (nodes, midpoints): structural zeros stay zero
        self._Jm = np.zeros((n - 1, NS, NS))
        self._G = np.zeros((n - 1, NS, NB + NS))
        self._h2 = 0.5 * self.h[:, None, None]
        self._I2 = 2.0 * np.eye(NS)
        self._I6h = (6.0 / self.h)[:, None, None] * np.eye(NS)
        self.nfev = 0  # points at which the shape equations were evaluated

    def _f(self, y, S, F, J=None):
        """f = dy/dt = S g(y; F) and g, y of shape (5, m); with a buffer ``J`` (m, 5, 5) whose
        structural zeros are zero, also ∂f/∂y = S ∂g/∂y written into it (the rows of :func:`shape_5`,
        fused: no per-call allocation of the Jacobian)."""
        psi, rho, pp, pr = y[0], y[1], y[3], y[4]
        g = np.empty((NS, psi.size))
        c, s = np.cos(psi, out=g[1]), np.sin(psi, out=g[2])
        ir = 1.0 / rho
        q = pp * ir
        sr = s * ir
        g0 = np.subtract(0.5 * q, sr, out=g[0])
        qF = q - F
        np.add(qF * c, pr * s, out=g[3])
        np.add(q * (0.25 * q - sr), 2.0 * self.sigma, out=g[4])
        self.nfev += psi.size
        if J is not None:
            Sir = S * ir
            Sc, Ss = S * c, S * s
            qcir = q * c * Sir
            J[:, 0, 0] = -c * Sir
            J[:, 0, 1] = -g0 * Sir
            J[:, 0, 3] = 0.5 * Sir
            J[:, 1, 0] = -Ss
            J[:, 2, 0] = Sc
            J[:, 3, 0] = pr * Sc - qF * Ss
            J[:, 3, 1] = -qcir
            J[:, 3, 3] = c * Sir
            J[:, 3, 4] = Ss
            J[:, 4, 0] = -qcir
            J[:, 4, 1] = (2.0 * sr - 0.5 * q) * q * Sir
            J[:, 4, 3] = g0 * Sir
        return S * g, g

    def residual(self, Y, p, h0, matrix=True):
        """Residual vector (8n) and, with ``matrix``, the Newton matrix in LAPACK gbsv band storage
        (Fortran order; a per-solver buffer, overwritten by the next call with ``matrix`` — and by
        the in-place factorisation in :meth:`newton`), at states Y (5, n) and parameters p; also
        (f at the nodes, midpoint states)."""
        n = self.n
        lc, S, F = p
        Jn, Jm = (self._Jn, self._Jm) if matrix else (None, None)
        fn, gn = self._f(Y, S, F, Jn)
        hh = self._hh
        ym = 0.5 * (Y[:, :-1] + Y[:, 1:]) - 0.125 * hh * (fn[:, 1:] - fn[:, :-1])
        fm, gm = self._f(ym, S, F, Jm)
        r_col = Y[:, 1:] - Y[:, :-1] - hh / 6.0 * (fn[:, :-1] + 4.0 * fm + fn[:, 1:])
        ta = math.exp(min(lc, 50.0))  # c = tan α (a diverging step must not overflow)
        a = math.atan(ta)
        sa, ca = math.sin(a), math.cos(a)
        y0, yb = Y[:, 0], Y[:, -1]
        res = np.empty(self.dim)
        if self.inner is None:
            res[:NS] = (y0[0] - a, y0[1] - ta, y0[3] - 2.0 * (ta * (ca**3 - self.sw) + sa),
                        float(hamiltonian(y0, F, self.sigma)), y0[2] - (-h0 + 0.5 * ta * ta))
        else:
            tg, d_lc, d_F = self._match(lc, F, h0, matrix)
            res[:NS] = (y0[0] - tg[0], y0[1] - self.rho_m, y0[3] - tg[1], float(hamiltonian(y0, F, self.sigma)),
                        y0[2] - tg[2])
        rr = res[NS:NS + NB * (n - 1)].reshape(n - 1, NB)
        rr[:, :NS] = r_col.T
        rr[:, NS:] = 0.0
        res[-3:] = (yb[0], yb[1] - self.pore, yb[2])
        if not matrix:
            return res, None, (fn, ym)
        # ∂y_m/∂(y_i, p, y_{i+1}) side by side (times 4), one batched product with J_m; ∂f/∂p: column ln c
        # zero, column S = g, column F = −S cos ψ in row 3
        G = self._G  # 4 ∂y_m/∂(...) (buffer: the ln c column and the F column outside row 3 stay zero)
        h2 = self._h2
        np.add(self._I2, h2 * Jn[:-1], out=G[:, :, :NS])
        G[:, :, NS + 1] = (-0.5 * hh * (gn[:, 1:] - gn[:, :-1])).T
        G[:, 3, NS + 2] = 0.5 * S * self.h * (gn[1, 1:] - gn[1, :-1])
        np.subtract(self._I2, h2 * Jn[1:], out=G[:, :, NB:])
        JG = Jm @ G
        # M = −h/6 JG ∓ I on the y_k / y_{k+1} blocks: ±6I/h folded into JG before the one strided write
        JG[:, :, :NS] += Jn[:-1] + self._I6h
        JG[:, :, NS + 1] += (gn[:, :-1] + 4.0 * gm + gn[:, 1:]).T
        JG[:, 3, NS + 2] -= S * (gn[1, :-1] + 4.0 * gm[1] + gn[1, 1:])
        JG[:, :, NB:] += Jn[1:] - self._I6h
        ab = self._ab
        np.copyto(ab, self._ab0)
        np.multiply(self._mh6, JG, out=self._M_view)
        # contact rows (rows 0..4, columns 0..7 = node 0's states and parameters); p[0] = ln c,
        # dα/d ln c = sin α cos α, dc/d ln c = c
        D = np.zeros((NS, NB))
        da = sa * ca
        D[0, 0], D[0, NS] = 1.0, -da
        sec2 = 1.0 / ca**2
        D[1, 1], D[1, NS] = 1.0, -ta
        D[2, 3] = 1.0
        D[2, NS] = -2.0 * (sec2 * (ca**3 - self.sw) + ta * (-3.0 * ca**2 * sa) + ca) * da
        psi, rho, _z, pp, pr = y0
        cp, sp = math.cos(psi), math.sin(psi)
        D[3, 0] = -pp * cp / rho - pr * sp + F * cp
        D[3, 1] = -0.25 * pp * pp / rho**2 + pp * sp / rho**2 - 2.0 * self.sigma
        D[3, 3] = 0.5 * pp / rho - sp / rho
        D[3, 4] = cp
        D[3, NS + 2] = sp
        D[4, 2] = 1.0
        D[4, NS] = -ta * ta
        if self.inner is not None:  # start rows of the matched start: their (ln c, f) columns (_match)
            D[0, NS] = D[1, NS] = D[2, NS] = D[4, NS] = 0.0
            D[[0, 2, 4], NS] = -d_lc
            D[[0, 2, 4], NS + 2] = -d_F
        self._D_view[...] = D
        return res, ab, (fn, ym)

    def _targets(self, lc, F, h0):
        """Matched start: (ψ, p_ψ, z) at ρm from the linear inner solution at (ln c, f̃)."""
        d1, d2, dz, _ = self.inner(lc, F)
        psi_m = math.atan(d1)
        psidot = d2 / (1.0 + d1 * d1) ** 1.5
        c = math.exp(lc)
        return np.array([psi_m, 2.0 * (self.rho_m * psidot + math.sin(psi_m)), -h0 + 0.5 * c * c + dz])

    def _match(self, lc, F, h0, matrix):
        """Matched start: the targets (ψ, p_ψ, z) at ρm (:meth:`_targets`) and, with ``matrix``, their
        derivatives in ln c and f̃ (else None, None).  With an ``inner`` that has ``affine``
        (:class:`nanodrum.linear.InnerMatch`: h'(ρm), h''(ρm), h(ρm) − h(c) affine in f̃ at fixed ln c)
        ∂/∂f̃ is analytic and the values at ln c and ln c + δ come from one basis evaluation; with a plain
        callable ``inner(ln c, f̃)`` both derivatives are forward differences (steps 1e-6 relative)."""
        dl = 1e-6 * max(1.0, abs(lc))
        affine = getattr(self.inner, "affine", None)
        if affine is None:
            tg = self._targets(lc, F, h0)
            if not matrix:
                return tg, None, None
            dF = 1e-6 * max(abs(F), 1e-300)
            return (tg, (self._targets(lc + dl, F, h0) - tg) / dl, (self._targets(lc, F + dF, h0) - tg) / dF)
        vals = affine(lc, (lc + dl,) if matrix else ())
        rm = self.rho_m

        def targets(v, lcv, deriv):
            d1, d2, dz = v[:3, 0] + F * v[:3, 1]
            q = 1.0 + d1 * d1
            psi_m = math.atan(d1)
            psidot = d2 / q**1.5
            c = math.exp(lcv)
            tg = np.array([psi_m, 2.0 * (rm * psidot + math.sin(psi_m)), -h0 + 0.5 * c * c + dz])
            if not deriv:
                return tg, None
            b1, b2, b3 = v[:3, 1]
            dpsi = b1 / q
            dpsidot = b2 / q**1.5 - 3.0 * d2 * d1 * b1 / q**2.5
            return tg, np.array([dpsi, 2.0 * (rm * dpsidot + math.cos(psi_m) * dpsi), b3])

        tg, d_F = targets(vals[0], lc, matrix)
        if not matrix:
            return tg, None, None
        return tg, (targets(vals[1], lc + dl, False)[0] - tg) / dl, d_F

    def _scaled(self, dX, Y, p):
        """max scaled size of a correction dX (n, 8): states by their max over the profile (ρ by at
        least 1), S and f̃ relative, ln c absolute."""
        scale = np.maximum(np.max(np.abs(Y), axis=1), 1e-300)
        scale[1] = max(scale[1], 1.0)
        pscale = np.array([1.0, abs(p[1]), max(abs(p[2]), 1e-300)])
        return max(float(np.max(np.abs(dX[:, :NS]) / scale)), float(np.max(np.abs(dX[0, NS:]) / pscale)))

    def _correction(self, lu, piv, res):
        dx, info = _dgbtrs(lu, KL, KU, -res, piv)
        return dx.reshape(self.n, NB) if info == 0 else None

    def newton(self, Y, p, h0, max_iter=MAX_NEWTON, single=False, final=True):
        """Newton from (Y, p).  Converged when the estimated remaining error δ_k³/δ_{k−1}² (quadratic
        convergence: error after step k ≈ K δ_k², K ≈ δ_k/δ_{k−1}²) is below NEWTON_TOL and
        δ_k ≤ NEWTON_STEP_MAX (scaled steps, :meth:`_scaled`).  Steps larger than DAMP_ABOVE are
        damped by the natural monotonicity test (Deuflhard: the simplified correction at the trial
        point must shrink, λ halved down to 1/64).  ``single``: converged after a step ≤
        COARSE_STEP_TOL; ``final=False``: no residual/interpolant data after convergence.
        After a full undamped step below CHORD_BELOW (not ``single``), chord steps re-use its LU
        factorisation (residual only, no matrix, no dgbtrf) while each contracts by θ = δ_k/δ_{k−1}
        ≤ CHORD_THETA; they stop when the remaining error of the linear convergence, θδ_k/(1 − θ), is
        below CHORD_TOL = NEWTON_TOL/100 (a slower contraction returns to full steps).
        Returns dict(converged, Y, p, iterations, steps, message, aux)."""
        Y = np.array(Y, float)
        p = np.array(p, float)
        steps = []
        fail = lambda it, msg: {"converged": False, "Y": Y, "p": p, "iterations": it, "steps": steps, "message": msg}
        chord = None  # (lu, piv) of the last full step while the chord iteration contracts fast
        n_chord = 0
        for it in range(1, max_iter + 1):
            if chord is not None:  # chord step: the last factorisation, the residual only
                with np.errstate(all="ignore"):
                    res, _, _ = self.residual(Y, p, h0, matrix=False)
                dX = self._correction(*chord, res) if np.all(np.isfinite(res)) else None
                step = self._scaled(dX, Y, p) if dX is not None else math.inf
                theta = step / max(steps[-1], 1e-300)
                if theta <= CHORD_THETA:
                    Y += dX[:, :NS].T
                    p += dX[0, NS:]
                    steps.append(step)
                    n_chord += 1
                    # linear convergence at rate θ: remaining error ≈ θ δ_k / (1 − θ)
                    if step <= NEWTON_STEP_MAX and theta * step / (1.0 - theta) <= CHORD_TOL:
                        break
                    if step < 1e-15:
                        break
                    continue
                chord = None  # not contracting fast enough: a full Newton step from the same point
            with np.errstate(all="ignore"):
                res, ab, _ = self.residual(Y, p, h0)
            if not np.all(np.isfinite(res)):  # (a non-finite Jacobian gives a non-finite step below)
                return fail(it, "non-finite residual")
            lu, piv, info = _dgbtrf(ab, KL, KU, overwrite_ab=1)
            if info != 0:
                return fail(it, f"singular Newton matrix (LAPACK dgbtrf info {info})")
            dX = self._correction(lu, piv, res)
            step = self._scaled(dX, Y, p)
            if not math.isfinite(step):
                return fail(it, "non-finite Newton step")
            lam = 1.0
            if step > DAMP_ABOVE:
                while True:
                    Yt, pt = Y + lam * dX[:, :NS].T, p + lam * dX[0, NS:]
                    with np.errstate(all="ignore"):
                        rt, _, _ = self.residual(Yt, pt, h0, matrix=False)
                    dXt = self._correction(lu, piv, rt) if np.all(np.isfinite(rt)) else None
                    st = self._scaled(dXt, Yt, pt) if dXt is not None else math.inf
                    if st <= (1.0 - 0.25 * lam) * step:
                        break
                    lam *= 0.5
                    if lam < 1.0 / 64.0:
                        return fail(it, f"damped Newton stalled (scaled step {step:.3g}, no decrease down to "
                                        "lambda = 1/64)")
            Y += lam * dX[:, :NS].T
            p += lam * dX[0, NS:]
            steps.append(lam * step)
            if lam < 1.0:
                continue
            if single and step <= COARSE_STEP_TOL:
                break
            if step <= NEWTON_STEP_MAX and len(steps) >= 2 and \
                    step**3 <= NEWTON_TOL * max(steps[-2], 1e-300) ** 2:
                break
            if step < 1e-15:
                break
            if not single and step <= CHORD_BELOW:
                chord = (lu, piv)
        else:
            return fail(max_iter, f"no convergence in {max_iter} Newton iterations (last scaled step {steps[-1]:.3g})")
        if not final:  # (the coarse solve of the estimate needs only the force)
            return {"converged": True, "Y": Y, "p": p, "iterations": it, "steps": steps, "residual": math.nan,
                    "aux": None, "message": f"converged in {it} Newton iteration(s)"}
        with np.errstate(all="ignore"):
            res, _, aux = self.residual(Y, p, h0, matrix=False)
        return {"converged": True, "Y": Y, "p": p, "iterations": it, "steps": steps,
                "residual": float(np.max(np.abs(res))), "aux": aux,
                "message": f"converged in {it} Newton iteration(s) ({n_chord} of them chord steps), scaled steps "
                           + ", ".join(f"{v:.1e}" for v in steps)}

    # -- after convergence
    def energy(self, Y, p, aux):
        """Ẽ^h (relative to the flat membrane): excess free energy by the scheme's Simpson rule
        + bound cap − σ̃c²."""
        _, ym = aux
        S = p[1]
        e = lambda y: 0.25 * y[3] ** 2 / y[1] + 4.0 * self.sigma * y[1] * np.sin(0.5 * y[0]) ** 2
        en, em = e(Y), e(ym)
        efree = S * float(np.sum(self.h / 6.0 * (en[:-1] + 4.0 * em + en[1:])))
        c = math.exp(p[0])
        if self.inner is not None:
            efree += self.inner(p[0], p[2])[3]
        return efree + bound_energy(c, self.sigma, self.w) - self.sigma * c * c


def _unphysical(sol, pore, h0, rho_m=None):
    Y, p = sol["Y"], sol["p"]
    if rho_m is not None and not math.exp(min(p[0], 50.0)) <= 0.1 * rho_m:
        return f"matched start invalid: contact radius exp({p[0]:.6g}) not << rho_m = {rho_m:.3g}"
    if not p[0] < math.log(pore):
        return f"contact radius c = exp({p[0]:.6g}) not below R_pore"
    if not p[1] > 0:
        return f"arclength S={p[1]:.6g} <= 0"
    if np.any(Y[1] <= 0):
        return "profile reaches rho <= 0"
    gap = (-h0 + 0.5 * Y[1, 1:] ** 2) - (Y[2, 1:] - Y[2, -1])
    if not float(np.min(gap)) >= -1e-6 * max(1.0, h0):
        return f"profile penetrates the tip (z_tip - z = {float(np.min(gap)):.3g})"
    return None


class _Point:
    """A converged mesh solution at one h̃0 (on its mesh t), with its C¹ interpolant in t."""

    def __init__(self, h0, t, Y, p, fn, rho_m=None):
        self.h0, self.t, self.Y, self.p, self.fn, self.rho_m = h0, t, Y, p, fn, rho_m
        self._sp = None

    def on(self, t):
        if t is self.t:
            return self.Y
        if self._sp is None:
            self._sp = CubicHermiteSpline(self.t, self.Y, self.fn, axis=1)
        return self._sp(t)


class _Solvers:
    """The fine and coarse :class:`MeshSolver` of the current mesh (re-built when the mesh changes)."""

    def __init__(self, prob):
        self.sigma, self.w, self.pore = prob.sigma, prob.w, prob.pore
        self.linear = prob.linear
        self.rho_m_value = 1e-3 * min(1.0, prob.lam)  # the collocation's matching radius
        self.rho_m = None  # current formulation: None contact start, else the matched start at rho_m
        self._inner = None  # the matched start's linear inner solution at rho_m_value (InnerMatch)
        self._lin_table = None  # (lowest ln c, spline ln h0 -> ln c of the linear theory): linear_logc
        self.t = None
        self._coarse2 = None
        self.nfev = 0

    def linear_logc(self, h0s, lc_low):
        """ln c of the linear theory at each h̃0 in ``h0s`` (NaN outside its table): a cubic spline of ln c
        against ln h̃0 (w̃ = 0: monotone) through 120 contact radii from lc_low − 10 to R̃_pore, built on
        first use (rebuilt once lower contact radii are asked for); a predictor's shape function only."""
        if self._lin_table is None or lc_low < self._lin_table[0]:
            from scipy.interpolate import CubicSpline

            top = self.linear.log_pore - 1e-6
            lo = min(lc_low, top - 1.0) - 10.0
            grid = top - np.geomspace(top - lo, 1e-4, 120)
            hg, _ = self.linear.h0_f_of_logc(grid)
            ok = np.isfinite(hg) & (hg > 0)
            grid, lh = grid[ok], np.log(hg[ok])
            keep = np.logical_and.accumulate(np.concatenate([[True], np.diff(lh) > 0]))
            grid, lh = grid[keep], lh[keep]
            self._lin_table = (lo, CubicSpline(lh, grid, extrapolate=False) if grid.size >= 4 else None)
        sp = self._lin_table[1]
        if sp is None:
            return np.full(len(h0s), np.nan)
        return sp(np.log(np.asarray(h0s, float)))

    def form(self, matched: bool):
        """Select the formulation (contact start or matched start)."""
        rho_m = self.rho_m_value if matched else None
        if rho_m != self.rho_m:
            self._count()
            self.t = None
            self.rho_m = rho_m

    def start(self, p):
        """Radius where the mesh starts: c = e^{p[0]} (contact start) or ρm (matched start)."""
        return self.rho_m if self.rho_m is not None else math.exp(p[0])

    def get(self, t):
        if t is not self.t:
            self._count()
            self.t = t
            inner = None
            if self.rho_m is not None:  # one InnerMatch per problem: its cache serves fine and coarse solvers
                if self._inner is None:
                    self._inner = self.linear.inner_match(self.rho_m)
                inner = self._inner
            self.fine = MeshSolver(self.sigma, self.w, self.pore, t, inner, self.rho_m)
            self.coarse = MeshSolver(self.sigma, self.w, self.pore, t[::2], inner, self.rho_m)
            self._coarse2 = None
        return self.fine, self.coarse

    def coarse2(self):
        """The third level of the current mesh (every 4th node; built on first use), or None where the
        fine mesh has no such nested sub-mesh ((n − 1) not a multiple of 4, or fewer than
        :data:`COARSE2_MIN_NODES` nodes)."""
        n = self.t.size
        if (n - 1) % 4 or (n - 1) // 4 + 1 < COARSE2_MIN_NODES:
            return None
        if self._coarse2 is None:
            self._coarse2 = MeshSolver(self.sigma, self.w, self.pore, self.t[::4], self.fine.inner, self.rho_m)
        return self._coarse2

    def _count(self):
        if self.t is not None:
            self.nfev += self.fine.nfev + self.coarse.nfev
            self.fine.nfev = self.coarse.nfev = 0
            if self._coarse2 is not None:
                self.nfev += self._coarse2.nfev
                self._coarse2.nfev = 0

    def total(self):
        self._count()
        return self.nfev


def _solve_point(solvers, pore, h0, t, Y0, p0):
    """Fine solve on mesh t (odd number of nodes) from (Y0, p0), then the coarse solves (every other node
    and every 4th node, each one Newton step from the fine solution, repeated while the step is above
    COARSE_STEP_TOL) and the estimate (:func:`_richardson`).  Returns (result dict or None, reason, fine
    Newton iterations, coarse Newton iterations)."""
    fine, coarse = solvers.get(t)
    r = fine.newton(Y0, p0, h0)
    if not r["converged"]:
        return None, f"Newton on {t.size} nodes: {r['message']}", r["iterations"], 0
    bad = _unphysical(r, pore, h0, solvers.rho_m)
    if bad:
        return None, f"Newton on {t.size} nodes converged to an unphysical profile: {bad}", r["iterations"], 0
    rc = coarse.newton(r["Y"][:, ::2], r["p"], h0, max_iter=4, single=True, final=False)
    it_c = rc["iterations"]
    if not rc["converged"]:
        return (None, f"coarse-mesh Newton ({coarse.n} nodes) for the error estimate: {rc['message']}",
                r["iterations"], it_c)
    fcc = math.nan
    c2 = solvers.coarse2()
    if c2 is not None:  # (a failure here leaves the third level NaN: _solve_refined doubles the cells)
        try:
            rcc = c2.newton(r["Y"][:, ::4], r["p"], h0, max_iter=4, single=True, final=False)
            it_c += rcc["iterations"]
            if rcc["converged"]:
                fcc = float(rcc["p"][2])
        except _NUM_ERRORS:
            pass
    r["levels"] = [fcc, float(rc["p"][2]), float(r["p"][2])]
    _richardson(r)
    r["coarse_iterations"] = it_c
    r["solver"] = fine
    return r, "", r["iterations"], it_c


def _richardson(r):
    """The returned force and its estimate from the forces f₃ (n/4 … nodes), f₂, f₁ (n nodes) of the last
    three nested meshes (``r["levels"]``; f₃ NaN where unknown): D₁ = f₁ − f₂, D₂ = f₂ − f₃; returned
    f₁ + D₁/15 (Richardson), estimate max(|D₁|/15, |D₂|/240) relative, times :data:`NONASYMPTOTIC_SAFETY`
    where q = D₂/D₁ is outside [RATIO_LOW, RATIO_HIGH] (16 asymptotically; module docstring).
    ``r["three_level"]``: whether D₂ is known (else :func:`_solve_refined` doubles the cells),
    ``r["difference_ratio"]`` = q."""
    f3, f2, f1 = r["levels"][-3:]
    d1, d2 = f1 - f2, f2 - f3
    scale = max(abs(f1), 1e-300)
    r["f"] = f1 + d1 / 15.0
    r["three_level"] = math.isfinite(d2)
    q = d2 / d1 if d1 != 0.0 else (math.copysign(math.inf, d2) if d2 != 0.0 else 16.0)
    r["difference_ratio"] = q
    if not r["three_level"]:
        r["error"] = max(abs(d1) / 15.0 / scale, ERROR_FLOOR)
        return
    est = max(abs(d1) / 15.0, abs(d2) / 240.0) / scale
    r["error"] = max(est if RATIO_LOW <= q <= RATIO_HIGH else NONASYMPTOTIC_SAFETY * est, ERROR_FLOOR)


def _lagrange(xs, x):
    """Weights of the Lagrange polynomial through the nodes xs evaluated at x."""
    w = []
    for k, xk in enumerate(xs):
        v = 1.0
        for j, xj in enumerate(xs):
            if j != k:
                v *= (x - xj) / (xk - xj)
        w.append(v)
    return w


def _linear_start(prob, lin, n, lam, rho_m=None):
    """(p, t, Y) on an n-node mesh from the linear solution ``lin``: its profile in the nonlinear
    state variables (:meth:`nanodrum.nonlinear.NonlinearProblem._linear_state`) from the contact
    point c (or from ``rho_m``: matched start) to the rim, arclength by the trapezoidal rule."""
    c, R = (lin.contact_radius if rho_m is None else rho_m), prob.pore
    rho = np.unique(np.concatenate([c * (R / c) ** np.linspace(0.0, 1.0, 1500),
                                    R - np.geomspace(1e-6 * R, 0.5 * (R - c), 300)]))
    rho = rho[(rho >= c) & (rho <= R)]
    rho[0], rho[-1] = c, R
    y5, ds, _ = prob._linear_state(lin, rho)
    s = np.concatenate([[0.0], np.cumsum(0.5 * (ds[1:] + ds[:-1]) * np.diff(rho))])
    S = float(s[-1])
    t = mesh_nodes(n, c, S, lam, R)
    Y = np.vstack([np.interp(t * S, s, v) for v in y5])
    Y[0, -1], Y[1, -1], Y[2, -1] = 0.0, R, 0.0
    return np.array([lin.log_c, S, lin.f], float), t, Y


_NUM_ERRORS = (np.linalg.LinAlgError, ValueError, FloatingPointError, OverflowError, ZeroDivisionError)


def _solve_refined(solvers, pore, x, tm, Y0, p0, rtol, lam):
    """:func:`_solve_point`, then with the cells doubled (a mesh of 2n − 1 nodes graded for the converged
    contact radius and arclength; up to N_NODES_MAX nodes) while the estimate is above rtol or its third
    level is unknown (:func:`_richardson`).  Returns (result or None, reason, Newton iterations)."""
    r, why, it_f, it_c = _solve_point(solvers, pore, x, tm, Y0, p0)
    it_total = it_f + it_c
    for _ in range(2):
        # a predictor far from the solution graded the mesh for another contact radius / arclength:
        # re-grade for the converged ones (the estimate assumes the mesh fits the solution)
        if r is None or r["steps"][0] <= 1e-2:
            break
        t2 = mesh_nodes(tm.size, solvers.start(r["p"]), r["p"][1], lam, pore)
        if max(abs(math.log(t2[1] / tm[1])), abs(math.log((1 - t2[-2]) / (1 - tm[-2])))) <= REMESH_LOG:
            break
        pt = _Point(x, tm, r["Y"], r["p"], r["aux"][0], solvers.rho_m)
        tm = t2
        r, why, it_f, it_c = _solve_point(solvers, pore, x, tm, pt.on(tm), r["p"])
        it_total += it_f + it_c
    while r is not None and not (r["error"] <= rtol and r["three_level"]):
        n2 = 2 * r["solver"].n - 1
        why = (f"error estimate {r['error']:.2e} above {rtol:g} on {r['solver'].n} nodes" if r["three_level"]
               else f"no third mesh level for the error estimate on {r['solver'].n} nodes (the coarse Newton on "
                    "every 4th node failed, or there is no such nested mesh)")
        if n2 > N_NODES_MAX:
            return None, why, it_total
        pt = _Point(x, r["solver"].t, r["Y"], r["p"], r["aux"][0])
        t2 = mesh_nodes(n2, solvers.start(r["p"]), r["p"][1], lam, pore)
        r, why2, it_f, it_c = _solve_point(solvers, pore, x, t2, pt.on(t2), r["p"])
        it_total += it_f + it_c
        if r is None:
            return None, f"{why}; on {n2} nodes: {why2}", it_total
    return r, why, it_total


def _predict_logc(hist, x, solvers, wts=None):
    """ln c predicted at h̃0 = x from the converged points ``hist``: the Lagrange extrapolation (weights
    ``wts``, default in h̃0^PREDICTOR_POWER as :func:`_predict`) of the offset ln c − ln c_lin(h̃0) from the
    linear theory's contact radius (:meth:`_Solvers.linear_logc`), plus ln c_lin(x); the plain
    extrapolation of ln c where the linear table does not cover them."""
    if wts is None:
        wts = _lagrange([q.h0**PREDICTOR_POWER for q in hist], x**PREDICTOR_POWER)
    plain = sum(wk * q.p[0] for wk, q in zip(wts, hist))
    L = solvers.linear_logc([q.h0 for q in hist] + [x], min(q.p[0] for q in hist))
    if not np.all(np.isfinite(L)):
        return plain
    return float(sum(wk * (q.p[0] - lk) for wk, q, lk in zip(wts, hist, L[:-1])) + L[-1])


def _predict(hist, x, n_nodes, lam, pore, solvers):
    """(p, t, Y) at h̃0 = x from the converged points ``hist``: S, f̃ and the states by Lagrange
    extrapolation in h̃0^PREDICTOR_POWER, ln c by :func:`_predict_logc` (the constant predictor where the
    extrapolated arclength is not positive), on the last point's mesh unless the predicted ln c or ln S
    moved by more than REMESH_LOG (then a new mesh for them)."""
    b = hist[-1]
    g = PREDICTOR_POWER
    wts = _lagrange([q.h0**g for q in hist], x**g)
    p0 = sum(wk * q.p for wk, q in zip(wts, hist))
    p0[0] = _predict_logc(hist, x, solvers, wts)
    if not p0[1] > 0:
        wts = [0.0] * (len(hist) - 1) + [1.0]
        p0 = b.p.copy()
    tm = b.t
    if abs(p0[0] - b.p[0]) > REMESH_LOG or abs(math.log(p0[1] / b.p[1])) > REMESH_LOG or tm.size != n_nodes:
        tm = mesh_nodes(n_nodes, solvers.start(p0), p0[1], lam, pore)
    return p0, tm, sum(wk * q.on(tm) for wk, q in zip(wts, hist))


def _linear_at(prob, x):
    """The linear solution at h̃0 = x (w̃ = 0: h̃0 increases with ln c, one solution): ln c by the
    monotone inversion of :func:`nanodrum.branchcurve._linear_logc` (vectorised, ~15x cheaper than the
    root scan of :meth:`nanodrum.linear.LinearProblem.solutions_at_h0`, which is the fallback), checked
    to reproduce h̃0 to 1e-9.  None where there is none."""
    from .branchcurve import _linear_logc

    lin = prob.linear
    try:
        u = float(_linear_logc(lin, np.array([x]))[0])
        if math.isfinite(u):
            sol = lin.solve_contact(u)
            if sol.success and abs(sol.h0 / x - 1.0) <= 1e-9:
                return sol
    except _NUM_ERRORS:
        pass
    lins = [s for s in lin.solutions_at_h0(x) if s.success]
    return min(lins, key=lambda s: s.energy) if lins else None


def _contact_points(hist, solvers):
    """The matched-start points ``hist`` as contact-start points, for the predictor of the first point
    after the switch of formulation (in place of a cold start: no linear start, no secant point): each
    profile extended from ρm down to its contact point by the linear inner solution it is matched to
    (:meth:`nanodrum.linear.InnerMatch.profile` on :data:`INNER_POINTS` radii geometric in [c, ρm]:
    ψ = atan h', p_ψ = 2(ρψ̇ + sin ψ), z = −h̃0 + c²/2 + h − h(c), p_ρ from H = 0, arclength by the
    trapezoidal rule); parameters (ln c, S + inner arclength, f̃)."""
    inner, sigma = solvers._inner, solvers.sigma
    out = []
    for q in hist:
        lc, S_out, F = (float(v) for v in q.p)
        c = math.exp(lc)
        rho = np.geomspace(c, q.rho_m, INNER_POINTS)
        d1, d2, dz = inner.profile(lc, F, rho)
        ds = np.sqrt(1.0 + d1 * d1)
        psi = np.arctan(d1)
        sp = np.sin(psi)
        pp = 2.0 * (rho * d2 / ds**3 + sp)
        pr = -(0.25 * pp * pp / rho - pp * sp / rho - 2.0 * sigma * rho + F * sp) / np.cos(psi)
        s_in = np.concatenate([[0.0], np.cumsum(0.5 * (ds[1:] + ds[:-1]) * np.diff(rho))])
        S = s_in[-1] + S_out
        t = np.concatenate([s_in[:-1], s_in[-1] + S_out * q.t]) / S
        t[-1] = 1.0
        Y = np.hstack([np.vstack([psi, rho, -q.h0 + 0.5 * c * c + dz, pp, pr])[:, :-1], q.Y])
        out.append(_Point(q.h0, t, Y, np.array([lc, S, F]), S * shape_5(Y, F, sigma)[0], None))
    return out


def _cold_start(prob, x, n_nodes, lam, solvers, c_switch):
    """Converged points (fine mesh only) to start the march at h̃0 = x: from the linear theory at x, or,
    where that Newton fails (the linear force is far off at large u), from the linear theory at
    x/2, x/4, … (u ≥ COLD_U_MIN) and an internal march in steps of ln h̃0 ≤ COLD_STEP up to x.
    Returns (points or None, reason)."""
    pore = prob.pore
    hmax = 0.5 * pore * pore
    why = ""
    xs = x
    for k in range(COLD_HALVINGS + 1):
        xs = x * 0.5**k
        if k and xs < COLD_U_MIN * hmax:
            break
        lin = _linear_at(prob, xs)
        if lin is None:
            why = f"no linear solution at h0={xs:.6g} to start the march from"
            continue
        solvers.form(not lin.contact_radius >= c_switch)  # matched start below c_switch
        if solvers.rho_m is not None and not lin.log_c >= LOG_C_MIN:
            why = (f"linear contact radius e^{lin.log_c:.4g} at h0={xs:.6g} below e^{LOG_C_MIN:g} (the "
                   "matched start's Newton in ln c loses its Jacobian: collocation, linear or point-force limit)")
            break
        try:
            p0, tm, Y0 = _linear_start(prob, lin, n_nodes, lam, solvers.rho_m)
            r = solvers.get(tm)[0].newton(Y0, p0, xs)
        except _NUM_ERRORS as exc:
            why = f"start from the linear theory at h0={xs:.6g}: {type(exc).__name__}: {exc}"
            continue
        bad = _unphysical(r, pore, xs, solvers.rho_m) if r["converged"] else r["message"]
        if bad:
            why = f"Newton from the linear theory at h0={xs:.6g} ({n_nodes} nodes): {bad}"
            continue
        pts = [_Point(xs, tm, r["Y"], r["p"], r["aux"][0], solvers.rho_m)]
        n_steps = int(math.ceil(math.log(x / xs) / COLD_STEP))
        for xj in xs * (x / xs) ** (np.arange(1, n_steps + 1) / max(n_steps, 1)):
            try:
                p0, tm, Y0 = _predict(pts, float(xj), n_nodes, lam, pore, solvers)
                r = solvers.get(tm)[0].newton(Y0, p0, float(xj))
            except _NUM_ERRORS as exc:
                r = {"converged": False, "message": f"{type(exc).__name__}: {exc}"}
            bad = _unphysical(r, pore, float(xj), solvers.rho_m) if r["converged"] else r["message"]
            if bad:
                return None, (f"internal march from h0={xs:.6g} (linear start) stalled at h0={float(xj):.6g}: "
                              f"{bad}")
            pts = (pts + [_Point(float(xj), tm, r["Y"], r["p"], r["aux"][0], solvers.rho_m)])[-PREDICTOR_POINTS:]
        if len(pts) == 1:  # a second point just below x: the next point's predictor is a secant
            xb = x * (1.0 - COLD_SECANT)
            try:
                r = solvers.get(pts[0].t)[0].newton(pts[0].Y, pts[0].p, xb)
            except _NUM_ERRORS:
                r = {"converged": False}
            if r["converged"] and not _unphysical(r, pore, xb, solvers.rho_m):
                pts.insert(0, _Point(xb, pts[0].t, r["Y"], r["p"], r["aux"][0], solvers.rho_m))
        return pts, ""
    return None, f"no start for the march: {why}"


def mesh_curve(prob, h0, tol: float = 1e-8, rtol: float = 1e-6, n_nodes: int = N_NODES, energy: bool = False):
    """f̃(h̃0) by the fixed-mesh Newton (module doc); ``prob`` a :class:`nanodrum.nonlinear.NonlinearProblem`
    (its :meth:`solve_h0` at ``tol`` is the fallback).  Returns a :class:`nanodrum.curve.CurveResult` with
    per-point ``error_estimate`` (relative force error), messages, methods, ``evaluations`` (points at
    which the shape equations were evaluated by the mesh solver, cold starts included, fallback solves not)
    and ``info`` (per point: Newton
    iterations fine + coarse, nodes, max residual; fallback count, time; with ``energy=True`` also the
    per-point energy Ẽ^h and the max |H̃| along each profile, NaN for fallback points).
    """
    from .curve import CurveResult
    from .errors import InputError

    t_start = time.perf_counter()
    sigma, w, pore = prob.sigma, prob.w, prob.pore
    h0 = np.asarray(h0, dtype=float)
    if isinstance(n_nodes, bool) or not (isinstance(n_nodes, (int, np.integer)) and 9 <= n_nodes <= N_NODES_MAX
                                         and n_nodes % 2 == 1):
        raise InputError(f"n_nodes: expected an odd integer in [9, {N_NODES_MAX}], got {n_nodes!r}")
    if isinstance(rtol, bool) or not (isinstance(rtol, (int, float)) and math.isfinite(rtol) and rtol > 0):
        raise InputError(f"rtol: expected a positive finite number, got {rtol!r}")
    P = h0.size
    hmax = 0.5 * pore * pore
    lam = math.inf if sigma == 0 else 1.0 / math.sqrt(sigma)
    lam_eff = min(lam, pore)
    f = np.full(P, np.nan)
    err = np.full(P, np.nan)
    ok = np.zeros(P, bool)
    msgs = [""] * P
    used = [""] * P
    iters = np.zeros(P, int)
    nodes = np.zeros(P, int)
    resid = np.full(P, np.nan)
    ener = np.full(P, np.nan)
    hres = np.full(P, np.nan)
    fallback = {}
    solvers = _Solvers(prob)
    hist = []  # the last (up to two) converged points of the march: the predictor
    c_min = C_MIN_FACTOR * min(1.0, lam)
    c_switch = C_SWITCH_FACTOR * min(1.0, lam)
    for i in np.argsort(h0, kind="stable"):
        x = float(h0[i])
        if w != 0.0:
            fallback[i] = f"w = {w!r} > 0: the mesh method supports w = 0 only"
            continue
        if x > U_MAX * hmax:   # not x / hmax > U_MAX: u = U_MAX given as U_MAX * hmax must not round beyond it
            fallback[i] = f"u = h0/h0max = {x / hmax:.4g} > {U_MAX:g} (annulus layer near the maximal indentation)"
            continue
        if hist:  # the formulation (contact / matched start) for the predicted contact radius
            lc_pred = _predict_logc(hist, x, solvers)
            if (lc_pred < math.log(c_switch)) != (hist[-1].rho_m is not None):
                if hist[-1].rho_m is not None:  # matched -> contact start: the last point converted (the
                    # whole history extrapolates states of different contact radii near the contact: Newton stalled)
                    try:
                        hist = _contact_points(hist[-1:], solvers)
                        solvers.form(False)
                    except _NUM_ERRORS:
                        hist = []
                else:
                    hist = []
            else:
                solvers.form(hist[-1].rho_m is not None)
        if not hist:
            hist, why = _cold_start(prob, x, n_nodes, lam_eff, solvers, c_switch)
            if not hist:
                fallback[i] = why
                continue
        # ---- predictor, fine + coarse solve; the cells doubled while the estimate is above rtol
        def attempt(points, xq):
            """(result or None, reason, Newton iterations) of the solve at xq from the predictor of points."""
            try:
                p0, tm, Y0 = _predict(points, xq, n_nodes, lam_eff, pore, solvers)
                return _solve_refined(solvers, pore, xq, tm, Y0, p0, rtol, lam_eff)
            except _NUM_ERRORS as exc:
                return None, f"{type(exc).__name__}: {exc}", 0

        r, why, it_total = attempt(hist, x)
        if r is None and hist[-1].h0 != x:  # from the predictor: one continuation substep (the geometric
            # midpoint from the same history, then this h0 from it) before a cold start.  Measured (σ̃ = 1/9,
            # R̃_pore = 3, u 0.01–0.5 in steps of ×1.54): the quadratic predictor's start stalled twice, each
            # time costing a cold start's march
            xm = math.sqrt(hist[-1].h0 * x)
            rm, _, itm = attempt(hist, xm)
            it_total += itm
            if rm is not None:
                hist_m = ([q for q in hist if q.h0 != xm]
                          + [_Point(xm, rm["solver"].t, rm["Y"], rm["p"], rm["aux"][0], solvers.rho_m)])
                hist_m = hist_m[-PREDICTOR_POINTS:]
                r, why_m, it2 = attempt(hist_m, x)
                it_total += it2
                if r is None:
                    why = f"{why}; after a substep at h0 = {xm:.6g}: {why_m}"
                else:
                    hist = hist_m
        if r is None and hist[-1].h0 != x:  # once more from a cold start at this h0
            hist2, why2 = _cold_start(prob, x, n_nodes, lam_eff, solvers, c_switch)
            if hist2:
                r, why2, it2 = attempt(hist2, x)
                it_total += it2
            if r is None:
                why = f"from the predictor: {why}; from a cold start: {why2}"
        iters[i] = it_total
        if r is not None and solvers.rho_m is None:
            c_got = math.exp(r["p"][0])
            if not c_got >= c_min:
                why = (f"contact radius {c_got:.3g} below {C_MIN_FACTOR:g} min(1, lambda) (exponentially small "
                       "contact radius: the collocation's matched start)")
                r = None
        if r is None:
            fallback[i] = f"mesh: {why}"
            hist = []
            continue
        tm = r["solver"].t
        f[i], err[i], ok[i] = r["f"], r["error"], True
        nodes[i] = tm.size
        resid[i] = r["residual"]
        used[i] = "mesh"
        msgs[i] = (f"mesh{'' if solvers.rho_m is None else f' (matched start at rho_m = {solvers.rho_m:.3g})'}: "
                   f"{r['message']} on {tm.size} nodes (+{r['coarse_iterations']} on the coarse mesh), "
                   f"estimated relative force error {r['error']:.1e} (Richardson-extrapolated force)")
        if energy:
            ener[i] = r["solver"].energy(r["Y"], r["p"], r["aux"])
            hres[i] = float(np.max(np.abs(hamiltonian(r["Y"], r["p"][2], sigma))))
        new = _Point(x, tm, r["Y"], r["p"], r["aux"][0], solvers.rho_m)
        hist = ([q for q in hist if q.h0 != x] + [new])[-PREDICTOR_POINTS:]
    nfev = solvers.total()
    # ---- fallback: the exact per-point solver
    for i in sorted(fallback):
        s = prob.solve_h0(float(h0[i]), tol=tol)
        f[i] = s.f if s.success else math.nan
        ok[i] = bool(s.success)
        msgs[i] = f"{fallback[i]}; {s.method}: {s.message}"
        used[i] = f"{s.method} (fallback: {fallback[i]})"
    info = {"iterations": iters.tolist(), "nodes": nodes.tolist(), "max_residual": resid.tolist(),
            "fallback_points": len(fallback), "mesh_points": int(sum(u == "mesh" for u in used)),
            "n_nodes": int(n_nodes), "time_s": time.perf_counter() - t_start}
    if energy:
        info["energy"] = ener.tolist()
        info["hamiltonian_residual"] = hres.tolist()
    return CurveResult(sigma, w, pore, "mesh", h0, f, ok, tuple(msgs), tuple(used), error_estimate=err,
                       evaluations=int(nfev), info=info)
