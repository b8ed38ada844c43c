"""Classification of stationary solutions: local and global stability, overhang, admissibility.

Scope: labels for every point of the branches of :mod:`nanodrum.branches`.

Local stability against contact-point variations.  Along the family of profiles
that satisfy every boundary condition *except* the contact-curvature condition
(ψ̇(0) = k free, fixed by the rim condition ψ_rim(u, k, f̃) = 0), the energy
changes as

    dẼ/du = c² √(1+c²) (Δk² − w̃),      Δk = cos³α − k,        (u = ln c)

in both ensembles (adhesion balance; checked numerically in
tests/adhesion/test_stability.py).  A stationary solution has Δk = √w̃, so it is
a local minimum iff dΔk/du > 0 along the family at fixed f̃ (force ensemble) or
at fixed h̃0 (indentation ensemble).  With partial derivatives of ψ_rim = G and
h̃0 = h with respect to (u, k, f̃) and k*(u) = cos³α − √w̃, D_u = ∂_u + k*'∂_k:

    force ensemble:        S_F = D_uG / G_k                          > 0 ⇔ minimum
    indentation ensemble:  S_h = (h_f D_uG − G_f D_uh) / (G_k h_f − G_f h_k) > 0 ⇔ minimum

S_F's numerator vanishes at the f̃-folds (spinodals), its denominator where the
branch crosses the cusp branch (boundary of the constrained family) — the
max/min exchanges without a fold that the paper describes for w̃ = 20.  Where a
fold and a cusp crossing lie close together, S_F changes sign twice within a
short stretch: at σ̃ = 1, w̃ = 20 the fold at f̃ = −2.5125183 and the crossing at
f̃ = −2.5125512 are 1.8·10⁻⁴ apart in ln c and the solutions between them are
force-stable (a sliver, not a labelling error; tests/adhesion/test_adhesion.py).  For
w̃ = 0 the family is restricted to Δk ≥ 0 (no tip penetration) and the same sign
test decides whether the boundary point is a minimum.

Global: a locally stable solution is the global minimum at its force (or
indentation) when no other regular solution at the same f̃ (h̃0) has a lower
Ẽ^F (Ẽ^h) — compared by interpolation along the monotone pieces of all branches.

Overhang: max |ψ| > π/2.  Admissible: the free membrane neither enters the tip
(z ≤ z_tip(ρ) up to 1e-8) nor intersects itself (polyline test on overhang
profiles).
"""

from __future__ import annotations

import math

import numpy as np

from .batchshoot import shoot_batch
from .branches import probe

__all__ = ["classify", "stability_indices", "self_intersects", "PENETRATION_TOL"]

PENETRATION_TOL = 1e-8


def stability_indices(sigma, w, pore, u, f, dt=None):
    """(S_F, S_h, K = df̃/dh̃0 along the branch, probe dict) at regular solutions (u, f̃)."""
    u = np.asarray(u, float)
    f = np.asarray(f, float)
    c = np.exp(u)
    k = (1.0 + c * c) ** -1.5 - math.sqrt(w)
    kw = {} if dt is None else {"dt": dt}
    p = probe(sigma, w, pore, u, k, f, **kw)
    kprime = -3.0 * c * c * (1.0 + c * c) ** -2.5
    DuG = p["G_u"] + kprime * p["G_k"]
    Duh = p["h_u"] + kprime * p["h_k"]
    with np.errstate(all="ignore"):
        SF = DuG / p["G_k"]
        Sh = (p["h_f"] * DuG - p["G_f"] * Duh) / (p["G_k"] * p["h_f"] - p["G_f"] * p["h_k"])
        # tangent of the branch in (u, f): (G_f, −D_uG);  dh0 = D_uh du + h_f df
        K = -DuG / (Duh * p["G_f"] - p["h_f"] * DuG)
    return SF, Sh, K, p


def self_intersects(rho, z):
    """True if the polyline (ρ, z) crosses itself (non-adjacent segments)."""
    x, y = np.asarray(rho), np.asarray(z)
    n = x.size - 1
    if n < 3:
        return False
    ax, ay, bx, by = x[:-1], y[:-1], x[1:], y[1:]
    dx, dy = bx - ax, by - ay
    # segments i, j: solve a_i + s d_i = a_j + t d_j
    den = dx[:, None] * dy[None, :] - dy[:, None] * dx[None, :]
    ex, ey = ax[None, :] - ax[:, None], ay[None, :] - ay[:, None]
    with np.errstate(all="ignore"):
        s = (ex * dy[None, :] - ey * dx[None, :]) / den
        t = (ex * dy[:, None] - ey * dx[:, None]) / den
    hit = (s > 0) & (s < 1) & (t > 0) & (t < 1) & (den != 0)
    i, j = np.nonzero(hit)
    return bool(np.any(np.abs(i - j) > 1))


def _monotone_pieces(f):
    d = np.sign(np.diff(f))
    cuts = [0]
    for i in range(1, d.size):
        if d[i] != 0 and d[i - 1] != 0 and d[i] != d[i - 1]:
            cuts.append(i)
    cuts.append(f.size - 1)
    return [(cuts[i], cuts[i + 1]) for i in range(len(cuts) - 1)]


def _global_flags(values_x, values_e, branches_x, branches_e, tol=1e-9):
    """For every point: is its energy the lowest among all branch pieces at the same x?"""
    pieces = []
    for X, E in zip(branches_x, branches_e):
        for a, b in _monotone_pieces(X):
            xs, es = X[a:b + 1], E[a:b + 1]
            if xs.size < 2:
                continue
            if xs[-1] < xs[0]:
                xs, es = xs[::-1], es[::-1]
            pieces.append((xs, es))
    out = np.ones(values_x.size, bool)
    for xs, es in pieces:
        inside = (values_x >= xs[0]) & (values_x <= xs[-1])
        e_other = np.interp(values_x, xs, es)
        out &= ~(inside & (e_other < values_e - tol * np.maximum(1.0, np.abs(values_e))))
    return out


def classify(bset, check_self_intersection=True):
    """Add labels to every branch of a :class:`nanodrum.branches.BranchSet` (in place; returns it).

    Per point: ``stable_force``, ``stable_indentation`` (local minima against contact-point
    variations), ``global_force``, ``global_indentation``, ``overhang``, ``admissible``, the
    indices ``S_F``, ``S_h`` and the apparent spring constant ``K`` = df̃/dh̃0 along the branch.
    """
    sig, w, pore = bset.sigma, bset.w, bset.pore
    for br in bset.branches:
        SF, Sh, K, p = stability_indices(sig, w, pore, br.u, br.f)
        overhang = br.max_abs_psi > 0.5 * math.pi
        admissible = br.tip_penetration <= PENETRATION_TOL
        if check_self_intersection and overhang.any():
            idx = np.flatnonzero(overhang)
            b = shoot_batch(br.u[idx], br.k[idx], br.f[idx], sig, pore, profiles=True)
            for j, i in enumerate(idx):
                r, z, _ = b.profiles[j]
                if self_intersects(r, z):
                    admissible[i] = False
        br.labels = {"stable_force": SF > 0, "stable_indentation": Sh > 0, "S_F": SF, "S_h": Sh, "K": K,
                     "overhang": overhang, "admissible": admissible}
    fx = [b.f for b in bset.branches]
    ef = [b.energy_force for b in bset.branches]
    hx = [b.h0 for b in bset.branches]
    eh = [b.energy for b in bset.branches]
    for br in bset.branches:
        gF = _global_flags(br.f, br.energy_force, fx, ef) & br.labels["stable_force"]
        gH = _global_flags(br.h0, br.energy, hx, eh) & br.labels["stable_indentation"]
        br.labels["global_force"] = gF
        br.labels["global_indentation"] = gH
    return bset
