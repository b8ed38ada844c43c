"""Constrained family at fixed force (no contact-curvature condition) and the cusp branch.

Scope: at fixed f̃, the profiles that satisfy every boundary condition except
ψ̇(0) = cos³α − √w̃: the contact curvature k is a free unknown fixed by the rim
condition ψ_rim(u, k; f̃) = 0.  Their energy Ẽ^F(α) = Ẽ_free + Ẽ_bound − σ̃c² − f̃h̃0
(w̃ enters only Ẽ_bound) is the paper's "energy against detachment angle"; its
stationary points are the regular solutions.  The family is multivalued in α and
ends at a smallest α where two k-roots merge (∂ψ_rim/∂k = 0): the boundary cusp.
The set of those end points over f̃ is the *cusp branch*; it does not depend on w̃.

* :func:`constrained_family` — trace the zero set in the (u, k) plane at fixed f̃
  (same batched continuation as :mod:`nanodrum.branches`), with Ẽ^F for a given w̃.
* :func:`cusp_point` / :func:`cusp_branch` — Newton on (ψ_rim, ∂_kψ_rim) = 0 in (u, k)
  at fixed f̃, continued in f̃.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from .batchshoot import shoot_batch, DEFAULT_DT
from .branches import Plane, trace_curve, _refine_seeds
from .errors import InputError, check_finite, check_nonnegative, check_positive
from .shape import bound_energy

__all__ = ["Family", "constrained_family", "cusp_point", "cusp_branch", "family_energy"]


@dataclass
class Family:
    f: float
    w: float
    u: np.ndarray
    k: np.ndarray
    h0: np.ndarray
    energy_force: np.ndarray
    ends: tuple
    success: bool
    message: str

    @property
    def alpha(self):
        return np.arctan(np.exp(self.u))

    def to_dict(self):
        return {"f": self.f, "w": self.w, "alpha": self.alpha.tolist(), "k": self.k.tolist(),
                "h0": self.h0.tolist(), "energy_force": self.energy_force.tolist(), "ends": list(self.ends),
                "success": self.success, "message": self.message}


def family_energy(sigma, w, pore, u, k, f, dt=DEFAULT_DT):
    """(Ẽ^F, h̃0, ψ_rim) of constrained profiles (u, k) at force f for adhesion w."""
    b = shoot_batch(u, k, f, sigma, pore, dt=dt)
    c = np.exp(np.asarray(u, float))
    Eb = np.array([bound_energy(ci, sigma, w) for ci in np.atleast_1d(c)])
    E = b.energy_free + Eb - sigma * c * c
    return E - f * b.h0, b.h0, b.psi_rim


def constrained_family(sigma, w, pore, f, k_range=None, u_min=-12.0, n_u=60, n_k=60, max_points=800):
    """All components of the constrained family at force f (list of :class:`Family`)."""
    sigma = check_nonnegative("sigma", sigma)
    w = check_nonnegative("w", w)
    pore = check_positive("pore", pore)
    f = check_finite("f", f)
    if k_range is None:
        k_range = (-math.sqrt(w) - 4.0, 2.0)
    plane = Plane(sigma, w, pore, "uk", f=f)
    u_max = math.log(pore) - 1e-4
    dom = {"u_min": u_min, "u_max": u_max, "k_min": k_range[0], "k_max": k_range[1]}

    def in_dom(X, d):
        return d["u_min"] <= X[0] <= d["u_max"] and d["k_min"] <= X[1] <= d["k_max"]

    def reason(X, d):
        return "origin" if X[0] < d["u_min"] else ("pore_edge" if X[0] > d["u_max"] else "k_limit")

    a = np.linspace(0.03, 0.999, n_u) * math.atan(pore)
    ug = np.log(np.tan(a))
    kg = np.linspace(k_range[0], k_range[1], n_k)
    U, Kg = np.meshgrid(ug, kg, indexing="ij")
    g, _ = plane.G(np.array([U.ravel(), Kg.ravel()]))
    G = g.reshape(U.shape)
    seeds = []
    for axis in (0, 1):
        A = G[:-1, :] if axis == 0 else G[:, :-1]
        B = G[1:, :] if axis == 0 else G[:, 1:]
        ok = np.isfinite(A) & np.isfinite(B) & (A * B < 0) & (np.abs(A - B) < 2.0)
        i, j = np.nonzero(ok)
        t = A[i, j] / (A[i, j] - B[i, j])
        if axis == 0:
            seeds.append(np.array([ug[i] + t * (ug[i + 1] - ug[i]), kg[j]]))
        else:
            seeds.append(np.array([ug[i], kg[j] + t * (kg[j + 1] - kg[j])]))
    S = np.concatenate(seeds, axis=1)
    S = _refine_seeds(plane, S, 1e-10) if S.shape[1] else S
    fams = []
    curves = []
    while S.shape[1]:
        X, ends = trace_curve(plane, S[:, 0], dom, max_points=max_points, in_domain=in_dom, end_reason=reason)
        S = S[:, 1:]
        if X is None or X.shape[1] < 3:
            continue
        dense = np.concatenate([X[:, :-1] + (X[:, 1:] - X[:, :-1]) * s for s in np.linspace(0, 1, 8)], axis=1)
        d = np.min(np.linalg.norm(S[:, :, None] - dense[:, None, :], axis=0), axis=1) if S.shape[1] else []
        S = S[:, np.asarray(d) > 0.08] if S.shape[1] else S
        EF, h0, res = family_energy(sigma, w, pore, X[0], X[1], f)
        fams.append(Family(f, w, X[0], X[1], h0, EF, ends, bool(np.nanmax(np.abs(res)) < 1e-7),
                           f"{X.shape[1]} points, ends {ends}"))
    return fams


def _cusp_residual(sigma, pore, u, k, f, d=1e-4):
    U = np.array([u, u + d, u, u, u + d, u])
    K = np.array([k, k, k + d, k - d, k + d, k + 2 * d])
    g = shoot_batch(U, K, f, sigma, pore).psi_rim
    Gk = (g[2] - g[3]) / (2 * d)
    Gu = (g[1] - g[0]) / d
    Gkk = (g[2] - 2 * g[0] + g[3]) / d**2
    Guk = ((g[4] - g[2]) - (g[1] - g[0])) / d**2
    return g[0], Gk, np.array([[Gu, Gk], [Guk, Gkk]])


def cusp_point(sigma, pore, f, u0, k0, tol=1e-9, maxit=15):
    """(u, k, h̃0, converged) of the cusp (∂ψ_rim/∂k = 0 on ψ_rim = 0) at force f near (u0, k0)."""
    u, k = float(u0), float(k0)
    for _ in range(maxit):
        g, gk, J = _cusp_residual(sigma, pore, u, k, f)
        if not np.all(np.isfinite(J)) or not math.isfinite(g):
            return u, k, math.nan, False
        try:
            step = np.linalg.solve(J, -np.array([g, gk]))
        except np.linalg.LinAlgError:
            return u, k, math.nan, False
        step = np.clip(step, -0.1, 0.1)
        u, k = u + step[0], k + step[1]
        if np.max(np.abs(step)) < tol:
            break
    b = shoot_batch(np.array([u]), np.array([k]), f, sigma, pore)
    ok = bool(abs(b.psi_rim[0]) < 1e-8 and np.max(np.abs(step)) < 1e-6)
    return u, k, float(b.h0[0]), ok


def cusp_branch(sigma, pore, f_values, u0, k0):
    """The cusp branch continued through f_values (ordered) from a cusp near (u0, k0) at f_values[0]."""
    out = []
    u, k = u0, k0
    hist = []
    for f in f_values:
        if len(hist) >= 2:
            (f1, u1, k1), (f2, u2, k2) = hist[-2], hist[-1]
            t = (f - f2) / (f2 - f1)
            u, k = u2 + t * (u2 - u1), k2 + t * (k2 - k1)
        uu, kk, h0, ok = cusp_point(sigma, pore, f, u, k)
        if not ok or uu > math.log(pore):
            break
        out.append({"f": float(f), "u": float(uu), "alpha": math.atan(math.exp(uu)), "k": float(kk), "h0": h0})
        hist.append((f, uu, kk))
        u, k = uu, kk
    return out
