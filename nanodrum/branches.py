"""Branch tracing: every stationary solution for one (σ̃, w̃, R̃_pore) by continuation.

Scope: the solution set {(u, f̃): ψ_rim(u, f̃) = 0} of the rim condition, with
u = ln c = ln tan α and the contact curvature k = cos³α − √w̃ (regular
solutions), traced by batched pseudo-arclength continuation in the scaled plane
X = (u, f̃/F_SCALE) with :func:`nanodrum.batchshoot.shoot_batch` as the
residual.  The same tracer follows the zero set of ψ_rim in the (u, k) plane at
fixed f̃ (the constrained family of :mod:`nanodrum.constrained`).

Algorithm
* Seeds: one vectorised scan of ψ_rim on an (α, f̃) grid (uniform in α plus a
  logarithmic tail in c) finds a sign change on every component of the solution
  set that crosses the grid — also the overhang branches that do not connect to
  the origin; each seed is refined by Newton along the gradient.
* Continuation: from the current point x0 with unit tangent t0, K candidates
  x0 + j h t0 (j = 1..K) are corrected *together* (one batched integration per
  Newton iteration) by Newton along the normal n0; the longest run of
  converged, evenly spaced candidates is accepted, the tangent is taken from a
  quadratic through the last three points, and h is adapted.  Tracing stops at
  the domain ends (u → u_min: c → 0, the origin; u → ln R̃_pore: contact at the
  pore edge; f̃ outside [f_min, f_max]), when the step underflows — where the
  profiles nearby stop reaching the rim ("no_rim_solution"), where ψ_rim jumps because
  the profile touches ρ = R̃_pore before its end ("rim_crossing_switch": the free membrane
  touches the pore wall below the rim; the rim equation continued beyond has solutions whose
  profiles pass through the wall, so the branch of the pore problem ends there — e.g.
  σ̃ = 4, w̃ = 25, R̃_pore = 3 at u ≈ 0.854, f̃ ≈ −0.30, tests/adhesion/test_tracer_crossing.py),
  where the profiles just ahead run into the symmetry axis ("axis": the end's own profile comes
  within 3e-3 c of ρ = 0 with ψ ≈ π — the membrane touches itself on the axis; σ̃ = 1, w̃ = 10/15/20,
  overhang branches near f̃ ≈ 0.1), where the profile reaches the shooting's length limit
  3 R̃_pore + 3 ("max_arclength": σ̃ = 1, w̃ = 10/15/20 near f̃ ≈ −2.84 ≈ −2√(2σ̃), the pulled
  membrane grows a tether of radius ≈ 1/√(2σ̃) whose length increases along the branch), where the same
  growing tether makes the shooting residual too steep to follow before that limit ("tether": σ̃ = 4,
  w̃ = 25, f̃ → ±2√(2σ̃), :func:`_tether_end`), where
  the profiles nearby stop reaching the rim for another reason ("no_rim_solution"), or else
  ("step_underflow") — when the branch closes on itself, or at ``max_points``.
* Hairpins: the zero curve can turn back within less than the smallest step h_min = 1e-4, inside
  a narrow ribbon of (u, f̃) where the shooting reaches the rim (profiles passing close to the
  axis or curling near the rim; σ̃ = 4, w̃ = 25 at u ≈ 0.4155, f̃ ≈ −4.0044: arms 6e-5 apart 1.6e-4
  behind the apex, apex radius ~3e-6).  The hairpin test (:func:`_hairpin`) finds the returning
  arm on normal lines behind the end — along the tangent, and along the chords from ~10 and ~40
  h_min back (where the step underflows inside the turn the tangent has already rotated: σ̃ = 1,
  w̃ = 10 at u ≈ 0.296, f̃ ≈ 0.113, by 15°, and the returning arm was missed) — and measures the
  parabola d² = c (s − s0) of the arms' separation.  The turn is then followed in stretched local
  coordinates (:func:`_follow_turn`): X = x + a ℓ_t t + b ℓ_n n with ℓ_t the distance to the apex
  and ℓ_n the arms' separation there, in which the turn is an ordinary one (apex radius ~½, arms
  ~1 apart) traced with the same corrector, until the trace leaves the box a ∈ [−4, a0 + 4],
  |b| ≤ 8 on the returning arm, where the ordinary continuation resumes.  Chosen by experiment
  over the alternatives: a global h_min = 1e-7 follows the same turn but takes 33 s for this one
  branch (seeded, f̃ ∈ [−7, −3]) because every step after the turn has to regrow from 1e-7; the
  stretched frame reuses the corrector unchanged and needs a few dozen points for the turn.
  Other parametrisations (continuation in (u, k) or (h̃0, f̃), a residual defined outside the
  ribbon) were not tried.  A turn that cannot be followed (the stretched trace does not leave its box)
  keeps the label "hairpin" and the BranchSet is marked ``complete = False``
  (``follow_turns=False`` restores the old behaviour: detect and stop).
* Seeds lying on an already traced branch are skipped.
* Shooting calls (each ~150–600 sequential RK4 steps whose cost is mostly per-step numpy overhead) are
  saved without changing any value (lanes are independent, so a lane's numbers do not depend on what is
  integrated beside it): traces of several seeds and both directions share one call per round
  (:func:`_run_together`), speculative traces stop once an earlier trace covers their seed, the corrector
  stops iterating candidates that can no longer change the accepted run (:func:`_prefix_drop`), fine
  differences and the retry of a failed step are integrated beside the call that may need them; the corrector's
  calls are rim-only shots (``shoot_batch(..., full=False)``: ψ_rim and h̃0 with the values of the full call,
  without the energy quadrature), the full shot is made once per branch (:func:`_make_branches`) and per fold.
* Folds: sign changes of df̃/ds and dh̃0/ds along the branch are refined to an
  extremum of f̃ (spinodal) or h̃0 by bracketing rounds of samples corrected onto the branch
  (:func:`refine_extrema`: 17 samples, 5 rounds, each warm-started from the last; precision of the value ~ solver
  precision, tests/adhesion/test_fold_refinement.py against a dense bisection scan).

Every point carries ψ_rim (its residual), h̃0, Ẽ^h, Ẽ^F, the overhang flag
(max |ψ| > π/2), admissibility (no penetration of the tip; self-intersection is
checked in :mod:`nanodrum.stability`) and the partial derivatives of ψ_rim and
h̃0 with respect to (u, k, f̃) from which :mod:`nanodrum.stability` classifies.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import time

import numpy as np

from .batchshoot import shoot_batch, contact_curvature, step_scale, DEFAULT_DT
from .errors import InputError, check_finite, check_nonnegative, check_positive, check_problem
from .shape import bound_energy

__all__ = ["BranchPoint", "Branch", "BranchSet", "Fold", "trace_branches", "Plane", "F_SCALE", "probe",
           "UNRESOLVED_ENDS", "unreached_modes", "tether_measures"]

F_SCALE = 5.0
# branch ends that are not an end of the solution set of the pore problem for a stated reason
UNRESOLVED_ENDS = ("hairpin", "no_rim_solution", "step_underflow", "max_points", "no_gradient")
_N_SPECULATIVE = 14  # later seeds traced speculatively with the next one (trace_branches, together=True)
_SPEC_SEP = 0.5  # ... each farther than this from the others in the batch (scaled plane)
# ... or, for a seed that joins a running batch (_Speculation.on_round), from the seeds of the traces that started
# fewer than this many rounds ago: by then a trace has moved on along its branch and covers the seeds within
# _SPEC_SEP on it (they are skipped); one it has not covered lies on another branch (near a branch splitting)
_SPEC_ROUNDS = 10
_DELTA = 1e-6  # finite-difference step in the scaled plane and in k
# Newton along the normal also stops when its step |G / G_n| is below _X_TOL (scaled-plane units, ~50 ulp of
# |X| ~ 1) with |G| < _X_TOL_G.  Where the zero curve runs inside a thin ribbon of reaching profiles, ψ_rim
# spans ±π/2 across ~1e-5 and |∇G| reaches 2–3e5 (σ̃ = 4, w̃ = 25 near (u, f̃) = (0.4376, −5.144) and
# (0.5970, 4.686)); the rounding noise of G there, ~|∇G| × 1e-15, is 1–2e-10 ≥ tol = 1e-10, Newton stalls
# above tol and the step underflowed ("no_rim_solution") although the curve continues.  Elsewhere
# (|∇G| ≲ 1e3) |G| < tol is reached first and this test never decides.
_X_TOL = 1e-14
# finite-difference step where the one of _DELTA leaves such a ribbon (its width falls below 1e-6 as the neck
# of those profiles narrows); the rounding noise of G, ~1e-10 there, is ≲ 1e-4 of |∇G| × _DELTA_FINE
_DELTA_FINE = 1e-9
# ... used where G changes by more than _FD_JUMP over _DELTA (|∇G| > 1e5: only in such ribbons; elsewhere
# |∇G| ≲ 3e3 and the step _DELTA is kept)
_FD_JUMP = 0.1
_X_TOL_G = 1e-8


class Plane:
    """Maps scaled plane coordinates X (2, n) to shooting lanes (u, k, f̃).

    kind "uf": X = (u, f̃/F_SCALE), k from the contact-curvature condition (regular solutions).
    kind "uk": X = (u, k) at fixed f̃ = ``f`` (constrained family, no curvature condition).
    """

    def __init__(self, sigma, w, pore, kind="uf", f=None, dt=DEFAULT_DT):
        self.sigma, self.w, self.pore, self.kind, self.f, self.dt = sigma, w, pore, kind, f, dt
        self.nfev = 0  # number of lanes integrated

    def lanes(self, X):
        if self.kind == "uf":
            return X[0], contact_curvature(X[0], self.w), X[1] * F_SCALE
        return X[0], X[1], np.full(X.shape[1], float(self.f))

    def G(self, X):
        u, k, f = self.lanes(X)
        self.nfev += u.size
        b = shoot_batch(u, k, f, self.sigma, self.pore, dt=self.dt, full=False)  # ψ_rim, h̃0 (what G's callers read)
        return b.psi_rim, b


def probe(sigma, w, pore, u, k, f, dt=DEFAULT_DT, delta=_DELTA):
    """ψ_rim, h̃0 and their partials w.r.t. (u, k, f̃) at lanes (u, k, f) by forward differences.

    Returns a dict of arrays (G, h0, E_free, G_u, G_k, G_f, h_u, h_k, h_f, max_abs_psi,
    tip_penetration, hamiltonian_residual, reached).
    """
    u, k, f = (np.asarray(a, float).ravel() for a in np.broadcast_arrays(u, k, f))
    n = u.size
    U = np.concatenate([u, u + delta, u, u])
    K = np.concatenate([k, k, k + delta, k])
    Fv = np.concatenate([f, f, f, f + delta])
    b = shoot_batch(U, K, Fv, sigma, pore, dt=dt)
    G = b.psi_rim.reshape(4, n)
    H = b.h0.reshape(4, n)
    out = {"G": G[0], "h0": H[0], "E_free": b.energy_free[:n], "max_abs_psi": b.max_abs_psi[:n],
           "tip_penetration": b.tip_penetration[:n], "hamiltonian_residual": b.hamiltonian_residual[:n],
           "reached": b.reached.reshape(4, n).all(axis=0)}
    for j, name in ((1, "u"), (2, "k"), (3, "f")):
        out["G_" + name] = (G[j] - G[0]) / delta
        out["h_" + name] = (H[j] - H[0]) / delta
    return out


@dataclass
class Fold:
    """A fold of a branch: extremum of f̃ (spinodal, kind "f") or of h̃0 (kind "h0")."""

    kind: str
    index: float  # position along the branch (fractional point index)
    u: float
    alpha: float
    f: float
    h0: float
    energy: float  # Ẽ^h
    residual: float  # |ψ_rim| at the refined point
    converged: bool

    def to_dict(self):
        return {k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in self.__dict__.items()}


@dataclass
class Branch:
    """One traced component of the solution set, points ordered along the curve."""

    u: np.ndarray
    f: np.ndarray
    k: np.ndarray
    h0: np.ndarray
    energy: np.ndarray  # Ẽ^h (units πκ, relative to the flat membrane)
    psi_rim: np.ndarray  # residual of the rim condition
    max_abs_psi: np.ndarray
    tip_penetration: np.ndarray
    hamiltonian_residual: np.ndarray
    ends: tuple  # reason the tracing stopped at the first and at the last point
    success: bool
    message: str
    folds: list = field(default_factory=list)
    labels: dict = field(default_factory=dict)  # filled by nanodrum.stability.classify

    @property
    def alpha(self):
        return np.arctan(np.exp(self.u))

    @property
    def energy_force(self):
        return self.energy - self.f * self.h0

    @property
    def overhang(self):
        return self.max_abs_psi > 0.5 * math.pi

    @property
    def connects_to_origin(self):
        return "origin" in self.ends

    def to_dict(self, points=True):
        d = {"n_points": int(self.u.size), "ends": list(self.ends), "success": self.success,
             "message": self.message, "connects_to_origin": self.connects_to_origin,
             "folds": [fo.to_dict() for fo in self.folds],
             "max_residual": float(np.nanmax(np.abs(self.psi_rim))) if self.u.size else math.nan}
        if points:
            pts = []
            for i in range(self.u.size):
                p = {"f": float(self.f[i]), "h0": float(self.h0[i]), "alpha": float(self.alpha[i]),
                     "contact_radius": float(math.exp(self.u[i])), "energy": float(self.energy[i]),
                     "energy_force_ensemble": float(self.energy_force[i]), "psi_rim": float(self.psi_rim[i]),
                     "overhang": bool(self.overhang[i])}
                for key, arr in self.labels.items():
                    v = arr[i]
                    p[key] = None if v is None else (bool(v) if isinstance(v, (bool, np.bool_)) else float(v))
                pts.append(p)
            d["points"] = pts
        return d


@dataclass
class BranchSet:
    sigma: float
    w: float
    pore: float
    branches: list
    success: bool
    status: int
    message: str
    n_lanes: int
    seconds: float
    domain: dict
    # False where some branch end has no physical reason (UNRESOLVED_ENDS: a hairpin not followed — the set
    # is then known to continue there —, "no_rim_solution", "step_underflow", "max_points"); every returned
    # point is still a solution
    complete: bool = True

    def to_dict(self, points=True):
        return {"sigma": self.sigma, "w": self.w, "pore": self.pore, "success": self.success,
                "status": self.status, "message": self.message, "n_lanes_integrated": self.n_lanes,
                "seconds": self.seconds, "domain": self.domain, "complete": self.complete,
                "branches": [b.to_dict(points) for b in self.branches]}


# ----------------------------------------------------------------------------- tracer
def _perp(t):
    return np.array([-t[1], t[0]])


def _newton_normal(plane, P, n, tol, maxit=8, lam0=None, return_slope=False, t_dir=None, prefix=False, fine=False,
                   info=None, h0_out=None, min_steps=0):
    """Correct points P (2, m) onto G = 0 along the (common or per-point) normal n.

    ``prefix``: only the converged run P[:, :i] before the first point i that fails is wanted (the continuation
    accepts the candidates in order up to the first one that is not converged): once point i has failed (its
    λ is NaN, final), the points after it are no longer iterated (their ``conv`` stays False).  The points
    before it iterate exactly as without ``prefix`` (lanes are independent), so the accepted run is the same;
    what it saves are the Newton iterations (sequential shooting calls) that only far candidates needed.

    ``prefix`` may be a function ``prefix(conv, lam, slope)`` (the current values; those of converged or failed
    points are final) returning a boolean mask of the points no longer wanted (or None) — :func:`_prefix_drop`:
    the continuation's acceptance rule (:func:`_accepted_run`) applied to the points decided so far, for one or
    more groups of candidates side by side.

    ``fine``: the points Q + _DELTA_FINE n of the fine differences (used where G jumps by _FD_JUMP over _DELTA)
    are integrated in the same shooting call as Q and Q + _DELTA n, for every point — the values of the second
    call they would otherwise need (lanes are independent: bitwise the same numbers), one sequential call per
    iteration less where the fine differences are used (inside ribbons of reaching profiles), more lanes
    elsewhere; after an iteration that needed them the later iterations do so anyway.  ``info`` (a dict):
    info["fine_used"] is set to whether any fine difference was used.

    ``return_slope``: also return dG/dn at the last iterate of every point (NaN if never evaluated).
    ``t_dir`` (a common unit 2-vector, with ``return_slope``): also evaluate G at Q + _DELTA t_dir in every
    iteration and return dG/dt there as a fourth value — with dG/dn the gradient at the last iterate, from the
    same shooting calls (the continuation's next tangent, :func:`_fused_tangent`, without a call of its own).

    ``h0_out`` (an array of m, filled in place): h̃0 of the shooting at the final point P + λ n of every converged point
    where that point was itself integrated (converged by |G| < tol or by the position test), NaN elsewhere (not
    converged, or converged by the quadratic-convergence rule after its last step, whose end point was not
    integrated) — the values :func:`_quantity` would give there (lanes are independent), without a call of its own;
    needs a plane whose G returns the BatchShot (not a batched :class:`_LanePlane`).

    ``min_steps``: every point takes at least this many Newton steps before it can converge (after them, |G| < tol
    converges without the contraction test): for starts that may already lie below tol (the warm starts of
    :func:`refine_extrema`, whose points would otherwise keep |G| up to tol instead of the ~1e-15 that one more
    quadratically convergent step gives; h̃0 at an h̃0-fold moved by up to ~1e-5 in f̃ with them)."""
    m = P.shape[1]
    nn = n.reshape(2, 1) if n.ndim == 1 else n
    lam = np.zeros(m) if lam0 is None else lam0.copy()
    conv = np.zeros(m, bool)
    Gv = np.full(m, np.nan)
    gprev = np.full(m, np.inf)
    slope = np.full(m, np.nan)
    tslope = np.full(m, np.nan)
    info_used = False
    for it in range(maxit):
        live = ~conv & np.isfinite(lam)
        if callable(prefix):
            drop = prefix(conv, lam, slope)
            if drop is not None:
                live &= ~drop
        elif prefix:
            failed = np.flatnonzero(~np.isfinite(lam))
            if failed.size:
                live[failed[0] + 1:] = False
        act = np.flatnonzero(live)
        if act.size == 0:
            break
        Q = P[:, act] + lam[act] * nn[:, act] if nn.shape[1] == m else P[:, act] + lam[act] * nn
        na_ = act.size
        nq = nn[:, act] if nn.shape[1] == m else nn
        Q2 = Q + _DELTA * nq
        parts = [Q, Q2] + ([] if t_dir is None else [Q + _DELTA * t_dir.reshape(2, 1)])
        spec = fine or bool(info_used)
        if spec:
            parts.append(Q + _DELTA_FINE * nq)
        g, b = plane.G(np.concatenate(parts, axis=1))
        if h0_out is not None:
            h0_out[act] = b.h0[:na_] if b is not None else np.nan
        if t_dir is not None:
            tslope[act] = (g[2 * na_:3 * na_] - g[:na_]) / _DELTA
        g0, g1 = g[:na_], g[na_:2 * na_]
        Gv[act] = g0
        d = (g1 - g0) / _DELTA
        redo = np.flatnonzero(np.isfinite(g0) & ~(np.abs(g1 - g0) < _FD_JUMP))
        if redo.size:  # the difference point left a ribbon of reaching profiles (or G is far from linear over _DELTA)
            info_used = True
            if info is not None:
                info["fine_used"] = True
            if spec:
                g1b = g[len(parts) * na_ - na_:][redo]
            else:
                nr = nn[:, act[redo]] if nn.shape[1] == m else nn
                g1b, _ = plane.G(Q[:, redo] + _DELTA_FINE * nr)
            d[redo] = (g1b - g0[redo]) / _DELTA_FINE
        slope[act] = d
        ok = np.isfinite(g0) & np.isfinite(d) & (np.abs(d) > 0) & (np.abs(g0) < 0.9 * gprev[act])
        # converged in position: the Newton step |G / G_n| is below _X_TOL (only where |∇G| > 1e4 at |G| > tol:
        # steep ribbons, whose rounding noise in G reaches tol, see _X_TOL)
        near = (np.isfinite(g0) & np.isfinite(d) & (np.abs(g0) < _X_TOL * np.abs(d))
                & (np.abs(g0) < _X_TOL_G))
        # the last step contracted |G| quadratically (not on the first iterate, whose history is unknown)
        quad = (np.abs(g0) < 0.01 * gprev[act]) if it > 0 else np.zeros(act.size, bool)
        gprev[act] = np.abs(g0)
        small = np.abs(g0) < tol
        if it < min_steps:  # every point takes a Newton step from here, however small |G| already is
            small = np.zeros(act.size, bool)
            near = small
        elif min_steps:  # below tol after a step: converged, whether or not |G| contracted (its rounding noise)
            ok |= np.isfinite(g0) & np.isfinite(d) & (np.abs(d) > 0) & small
        conv[act[(ok & small) | near]] = True
        ok |= near
        step = np.where(ok, -g0 / np.where(ok, d, 1.0), np.nan)
        step = np.clip(step, -0.5, 0.5)
        upd = ok & ~small & ~near
        lam[act[upd]] += step[upd]
        # quadratic convergence: a Newton step from |G| < sqrt(tol)/10 lands below tol — where the
        # previous step contracted quadratically; else (a first iterate already small, e.g. after a tiny
        # continuation step, or a steep residual whose finite-difference slope is off) one more check
        jumped = act[upd & quad & (np.abs(g0) < 0.1 * math.sqrt(tol))]
        conv[jumped] = True
        if h0_out is not None:
            h0_out[jumped] = np.nan  # converged by a step whose end point is not integrated
        lam[act[~ok]] = np.nan
    if h0_out is not None:
        h0_out[~conv] = np.nan
    if return_slope:
        return (lam, conv, slope) if t_dir is None else (lam, conv, slope, tslope)
    return lam, conv


def _in_domain(X, dom):
    u, fs = X
    return (u >= dom["u_min"]) & (u <= dom["u_max"]) & (fs * F_SCALE >= dom["f_min"]) & (fs * F_SCALE <= dom["f_max"])


def _end_reason(X, dom):
    u, fs = X
    if u < dom["u_min"]:
        return "origin"
    if u > dom["u_max"]:
        return "pore_edge"
    if fs * F_SCALE < dom["f_min"]:
        return "f_min"
    if fs * F_SCALE > dom["f_max"]:
        return "f_max"
    return "domain"


def _next_tangent(plane, pts):
    """Unit tangent at the last accepted point pts[-1], oriented along the last chord.

    Exact (up to the finite-difference step): t ⟂ ∇G at pts[-1] (3 lanes).  A tangent taken from
    a quadratic through the last three points instead is wrong by O(chord · curvature) where the
    curve bends within a few steps — near a tight f̃-fold (e.g. σ̃ = 0.97, w̃ = 3.89, R̃_pore = 3,
    curvature radius ≈ 0.07 in the scaled plane) it was off by ~20°, every corrector then moved
    by |λ| ≈ 0.35 h > 0.3 h for all h, the step underflowed and the branch was cut there
    ("no_rim_solution").  The quadratic is kept as the fallback where ∇G is not finite."""
    chord = pts[-1] - pts[-2]
    t, _, grad = _gradient_tangent(plane, pts[-1], with_gradient=True)
    if t is not None:
        return (t if np.dot(t, chord) >= 0 else -t), grad
    if len(pts) >= 3:  # derivative of the Lagrange quadratic at the last point (chord parameter)
        a, b, c = pts[-3], pts[-2], pts[-1]
        d1, d2 = np.linalg.norm(b - a), np.linalg.norm(c - b)
        tt = ((c - b) / d2) + ((c - b) / d2 - (b - a) / d1) * d2 / (d1 + d2)
        return tt / np.linalg.norm(tt), None
    return chord / np.linalg.norm(chord), None


def _fused_tangent(plane, pts, n, t, g_n, g_t):
    """The next tangent at pts[-1] from dG/dn and dG/dt evaluated by the corrector at that point (last iterate;
    forward differences of _DELTA along the corrector's normal n and the old tangent t): ∇G = g_n n + g_t t,
    the tangent ⟂ ∇G oriented along the last chord — what :func:`_next_tangent` computes with differences along
    the axes, without its own shooting call (one sequential call per accepted step less: σ̃ = 1, w̃ = 20: RK4
    steps of all calls 198 393 → 166 652 (−16 %); σ̃ = 4, w̃ = 25: CPU 0.905× the unfused trace in one run; the
    converged folds agree to ≤ 8e-11).  Where a difference is not finite or G jumps by
    _FD_JUMP over it (a ribbon of reaching profiles), :func:`_next_tangent` decides (its fine differences)."""
    if not (np.isfinite(g_n) and np.isfinite(g_t) and abs(g_n) * _DELTA < _FD_JUMP and abs(g_t) * _DELTA < _FD_JUMP
            and (g_n != 0 or g_t != 0)):
        return _next_tangent(plane, pts)
    grad = g_n * n + g_t * t
    tt = _perp(grad) / np.linalg.norm(grad)
    chord = pts[-1] - pts[-2]
    return (tt if np.dot(tt, chord) >= 0 else -tt), grad


def _hairpin(plane, x, t, h_min, n_side=150):
    """Geometry of the turn (dict, see the end) if the zero curve turns back just ahead of x: a second
    zero of G (where G is continuous)
    beside the curve on the normal lines through x − s t (s = a = 4 h_min and b = 10 h_min behind x),
    with separations d(s) that close like a parabola's arms, d² = c (s − s0), at an apex s0 at most
    20 h_min ahead of x (a curve running alongside at a near-constant distance is not a hairpin).

    Such hairpins occur where the reaching profiles form a narrow ribbon in the (u, f̃) plane (profiles
    that pass close to the axis; σ̃ = 4, w̃ = 25 at u ≈ 0.4155, f̃ ≈ −4.00: arms 1e-4 apart 4e-4
    behind the turn, an f-fold): the branch continues on the other arm (h̃0 keeps changing); the
    ordinary step would have to go down to ≲ 1e-6 there, :func:`_follow_turn` follows it instead.  The normal lines are sampled geometrically, from
    1e-3 h_min to 100 h_min on each side (arms 1e-5 .. 1e-2 apart at h_min = 1e-4).  None if no
    hairpin is found."""
    n = _perp(t)
    r = np.geomspace(1e-3 * h_min, 100.0 * h_min, n_side)
    lam = np.concatenate([-r[::-1], [0.0], r])
    m = lam.size
    sa, sb = 4.0 * h_min, 10.0 * h_min
    P = np.concatenate([(x - s * t)[:, None] + lam[None, :] * n[:, None] for s in (sa, sb)], axis=1)
    gg, _ = plane.G(P)
    sep, side = [], []
    for g in (gg[:m], gg[m:]):
        a, b = g[:-1], g[1:]
        z = np.flatnonzero(np.isfinite(a) & np.isfinite(b) & (a * b <= 0) & (np.abs(a - b) < 0.5))
        if z.size < 2:
            return None
        lz = lam[z] - a[z] / (b[z] - a[z]) * (lam[z + 1] - lam[z])
        own = int(np.argmin(np.abs(lz)))
        dl = np.delete(lz, own) - lz[own]
        j = int(np.argmin(np.abs(dl)))
        sep.append(float(abs(dl[j])))
        side.append(1.0 if dl[j] > 0 else -1.0)
    Sa, Sb = sep[0] ** 2, sep[1] ** 2
    if not Sb > Sa:
        return None
    s0 = sa - Sa * (sb - sa) / (Sb - Sa)
    if not s0 > -20.0 * h_min:
        return None
    # the parabola d² = c (s − s0) (s: distance behind x, s0 < 0: apex ahead) and the side of the normal
    # on which the returning arm lies
    return {"s0": float(s0), "c": float((Sb - Sa) / (sb - sa)), "sb": sb, "sep_b": sep[1], "side": side[1]}


def _underflow_reason(plane, x, t, h_min, pts=None):
    """Why the step underflowed at x (tangent t): (reason, list of hairpin geometries (one per axis of
    :func:`_turn_axes` on which the test finds the turn) or None).

    From G on a short normal segment a few steps ahead, and :func:`_hairpin`:
    "hairpin": the curve turns back within less than h_min (not an end of the solution set: the
    branch continues on the returning arm, traced with a smaller ``h_min``);
    "no_rim_solution": some of those profiles do not reach the rim (|ψ| ≥ 3π/2 or too long);
    "rim_crossing_switch": ψ_rim jumps along the segment (the profile touches ρ = R̃_pore before its
    end, the first crossing switches: the curve ends at a discontinuity of the shooting residual);
    "step_underflow": neither (a turn sharper than the smallest step, or a near-crossing)."""
    n = _perp(t)
    lam = np.linspace(-0.05, 0.05, 11)
    P = (x + 4 * h_min * t)[:, None] + lam[None, :] * n[:, None]
    g, _ = plane.G(P)
    finite = np.all(np.isfinite(g))
    if finite and np.max(np.abs(np.diff(g))) > 0.5:
        return "rim_crossing_switch", None
    if not finite and _touches_wall(plane, x, t, h_min):
        # the zero curve runs into the jump line of psi_rim while profiles farther out along the normal do
        # not reach the rim (σ̃ = 1, w̃ = 5 at u ≈ 0.805, f̃ ≈ 1.78; w̃ = 10 at u ≈ 0.609, f̃ ≈ 2.51)
        return "rim_crossing_switch", None
    geos = []
    for d in _turn_axes(x, t, pts, h_min):
        geo = _hairpin(plane, x, d, h_min)
        if geo is not None:
            geo["axis"] = d
            geos.append(geo)
    if geos:
        return "hairpin", geos
    if finite:
        return "step_underflow", None
    return _unreached_end(plane, x, t, h_min), None


def unreached_modes(sigma, pore, u, k, f, dt=DEFAULT_DT):
    """Why each lane (u, k, f̃) does or does not reach the rim in :func:`shoot_batch`: per lane one of
    "reached", "axis" (ρ fell below 1e-3 c: the profile runs into the symmetry axis), "curl"
    (|ψ| ≥ 3π/2), "arclength" (longer than the shooting's limit 3 R̃_pore + 3), "other" (runaway
    p_ψ, non-finite state, or the rim crossing not refined); the number of RK4 steps per lane, the step limit per
    lane and the BatchShot with the profiles (a rim-only shot, ``full=False``: no energies or per-step maxima)."""
    b = shoot_batch(u, k, f, sigma, pore, dt=dt, profiles=True, full=False)
    c = np.exp(b.u)
    t_lane = np.log(pore / np.minimum(c, pore)) / 3.0 + (3.0 * pore + 3.0) / step_scale(sigma)
    n_lane = np.ceil(t_lane / dt).astype(int)
    modes, steps = [], []
    for i, (r, _z, p) in enumerate(b.profiles):
        steps.append(r.size - 1)
        if b.reached[i]:
            modes.append("reached")
        elif not (np.isfinite(r[-1]) and np.isfinite(p[-1])):
            modes.append("other")
        elif abs(p[-1]) > 1.5 * math.pi:
            modes.append("curl")
        elif r[-1] < 1e-3 * c[i]:
            modes.append("axis")
        elif r.size - 1 >= n_lane[i]:
            modes.append("arclength")
        else:
            modes.append("other")
    return modes, np.array(steps), n_lane, b


def _unreached_end(plane, x, t, h_min):
    """Label of an end where the profiles just ahead stop reaching the rim.

    "axis": the end's own profile comes within 3e-3 c of the symmetry axis (ψ ≈ π there) and
    profiles just ahead run into it — the free membrane touches itself on the axis; beyond, it
    would pass through it (a physical end: σ̃ = 1, w̃ = 10/15/20, the overhang branches near
    f̃ ≈ 0.1).  "max_arclength": the end's profile is longer than 85 % of the shooting's limit
    3 R̃_pore + 3 and profiles just ahead exceed it (or the end's profile itself is within 3 % of the
    limit, its neighbours failing earlier by curl or axis) — a domain end in the profile length (σ̃ = 1,
    w̃ = 10/15/20 near f̃ ≈ −2.84 ≈ −2√(2σ̃): the pulled membrane grows a tether of radius
    ≈ 1/√(2σ̃) whose length increases along the branch).  "tether": the same growing tether, ended
    before the length limit by the resolution of the shooting (:func:`_tether_end`; σ̃ = 4, w̃ = 25 near
    f̃ ≈ ±5.1–5.7).  Else "no_rim_solution" (e.g. the profiles beside the end curl beyond |ψ| = 3π/2 before
    the rim: not resolved)."""
    n = _perp(t)
    lam = np.linspace(-20.0, 20.0, 17) * h_min
    P = np.concatenate([x[:, None]] + [(x + s * t)[:, None] + lam[None, :] * n[:, None]
                                       for s in (h_min, 4 * h_min, 16 * h_min)], axis=1)
    try:
        u, k, f = plane.lanes(P)
    except AttributeError:
        return "no_rim_solution"
    modes, steps, n_lane, b = unreached_modes(plane.sigma, plane.pore, u, k, f, dt=plane.dt)
    ahead = [m for m in modes[1:] if m != "reached"]
    if not ahead:
        return "no_rim_solution"
    r0 = b.profiles[0][0]
    c0 = math.exp(u[0])
    if "axis" in ahead and b.reached[0] and np.min(r0[1:]) < 3e-3 * c0:
        return "axis"
    if b.reached[0] and (steps[0] > 0.97 * n_lane[0] or ("arclength" in ahead and steps[0] > 0.85 * n_lane[0])):
        return "max_arclength"
    if b.reached[0] and _tether_end(plane, u[0], f[0]):
        return "tether"
    return "no_rim_solution"


# a "tether" end (_tether_end): tether section at least _TETHER_MIN_LEN ρ_t long with |ρ/ρ_t − 1| < 0.2 and the
# force within 15 % of the tether force
_TETHER_MIN_LEN = 2.0


def tether_measures(sigma, w, pore, u, f, dt=DEFAULT_DT, delta=_DELTA_FINE):
    """At regular solutions (u, f̃): (length of the profile section with |ρ/ρ_t − 1| < 0.2 in units of the tether
    radius ρ_t = 1/√(2σ̃), f̃ / f̃_t with the tether force f̃_t = 2√(2σ̃), |∇ψ_rim| in the scaled plane (u, f̃/F_SCALE)
    by forward differences of ``delta``).  A tether is a cylinder of radius ρ_t (the shape equations' cylinder
    solution at zero pressure); its force in the units of :mod:`nanodrum.shape` is 2√(2σ̃) (2π√(2κσ) with lengths in
    R_tip and forces in πκ/R_tip)."""
    u = np.atleast_1d(np.asarray(u, float))
    f = np.atleast_1d(np.asarray(f, float))
    n = u.size
    rt = 1.0 / math.sqrt(2.0 * sigma)
    U = np.concatenate([u, u + delta, u])
    Fv = np.concatenate([f, f, f + delta * F_SCALE])
    b = shoot_batch(U, contact_curvature(U, w), Fv, sigma, pore, dt=dt, profiles=True, full=False)
    g = b.psi_rim.reshape(3, n)
    grad = np.hypot((g[1] - g[0]) / delta, (g[2] - g[0]) / delta)
    lengths = np.full(n, np.nan)
    for i in range(n):
        if not b.reached[i]:
            continue
        r, z, _ = b.profiles[i]
        ds = np.hypot(np.diff(r), np.diff(z))
        band = np.abs(0.5 * (r[1:] + r[:-1]) / rt - 1.0) < 0.2
        lengths[i] = float(ds[band].sum()) / rt
    return lengths, f / (2.0 * math.sqrt(2.0 * sigma)), grad


def _tether_end(plane, u0, f0):
    """True if the end (u0, f̃0), whose own profile reaches the rim while profiles just ahead do not, lies on a
    growing tether: a section of the profile ≥ 2 ρ_t long within 20 % of the tether radius ρ_t = 1/√(2σ̃), at a
    force within 15 % of the tether force ±2√(2σ̃) (:func:`tether_measures`).

    Found at σ̃ = 4, w̃ = 25, R̃_pore = 3 (tests/adhesion/test_tether_ends.py).  The two branches that ended there
    with "no_rim_solution" (f̃ ≈ −5.14 and 4.69) run towards the tether force ±5.657 while a neck of radius
    ≈ 0.86 ρ_t grows into a tether (the ρ ≈ ρ_t section lengthens along the branch).  Shooting from the contact
    point through the tether amplifies perturbations with its length: |∇ψ_rim| grows from ~1e3 to ~1e6, the
    profiles that reach the rim form a ribbon ~1e-6 wide (ψ_rim spans ±π/2 across it); with the position test
    of Newton (_X_TOL) and the fine differences (_DELTA_FINE) the trace follows the ribbon to |f̃| = 1.006 f̃_t,
    a tether 4.7 ρ_t long, where the step underflows.  The σ̃ = 1 tether ends traced to the length limit
    ("max_arclength", w̃ = 10/20) stop at the same stage: |f̃| = 1.003–1.005 f̃_t, 4.6–5.0 ρ_t.  Beyond, the tether
    keeps lengthening at f̃ → ±f̃_t (the plateau of tether pulling); that continuation is not traced — the end is
    a domain end of the tracer on a physically identified asymptotic end, like "max_arclength" for the length."""
    if getattr(plane, "kind", None) != "uf" or not plane.sigma > 0:
        return False
    L, fr, _ = tether_measures(plane.sigma, plane.w, plane.pore, [u0], [f0], dt=plane.dt)
    return bool(L[0] >= _TETHER_MIN_LEN and 0.85 <= abs(fr[0]) <= 1.15)


def _touches_wall(plane, x, t, h_min):
    """A jump of psi_rim (> 0.5 between finite neighbours) on a short normal segment just ahead of x, and
    the profile at x touches ρ = R̃_pore before its end (largest ρ within 1e-2 of the pore radius)."""
    n = _perp(t)
    lam = np.linspace(-5e-3, 5e-3, 41)
    P = (x + 4 * h_min * t)[:, None] + lam[None, :] * n[:, None]
    g, _ = plane.G(P)
    a, b = g[:-1], g[1:]
    if not np.any(np.isfinite(a) & np.isfinite(b) & (np.abs(a - b) > 0.5)):
        return False
    try:
        u, k, f = plane.lanes(x[:, None])
    except AttributeError:
        return False
    r = shoot_batch(u, k, f, plane.sigma, plane.pore, dt=plane.dt, profiles=True, full=False).profiles[0][0]
    return bool(r.size > 4 and np.max(r[:-3]) > plane.pore - 1e-2)


def _turn_axes(x, t, pts, h_min):
    """Directions for the hairpin test at x: the tangent t, then the chords from the traced points
    ~10 and ~40 h_min behind x.  Where the step underflows already inside the turn, the tangent has
    rotated away from the arms (σ̃ = 1, w̃ = 10 at u ≈ 0.296, f̃ ≈ 0.113: by 15°) and the normal lines
    through it meet the returning arm no more; the chord from farther back still cuts both arms."""
    out = [t]
    if pts is None:
        return out
    for back in (10.0, 40.0):
        for p in reversed(pts[:-1]):
            d = x - p
            L = float(np.linalg.norm(d))
            if L >= back * h_min:
                d = d / L
                if all(abs(float(np.dot(d, e))) < math.cos(math.radians(2.0)) for e in out):
                    out.append(d)
                break
    return out


class _ZoomPlane:
    """G in local coordinates Y of the scaled plane: X = x + A Y (A: 2×2, columns the scaled axes)."""

    def __init__(self, plane, x, A):
        self.plane, self.x, self.A = plane, np.asarray(x, float), np.asarray(A, float)

    def to_plane(self, Y):
        Y = np.asarray(Y, float)
        return (self.x[:, None] + self.A @ Y.reshape(2, -1)).reshape(Y.shape)

    def G(self, Y):
        return self.plane.G(self.to_plane(Y))

    def lanes(self, Y):
        return self.plane.lanes(self.to_plane(Y))

    def __getattr__(self, name):  # sigma, pore, dt, ... of the underlying plane
        return getattr(self.plane, name)


_TURN_BOX = (-4.0, 4.0, 8.0)  # zoomed turn: back limit, forward margin beyond the apex, half-width (units ℓ_t, ℓ_n)


def _follow_turn(plane, x, t, geo, dom, tol, K, in_domain, end_reason, max_points, h_min=1e-4):
    """Trace a hairpin found by :func:`_hairpin` at x (tangent t) in stretched local coordinates.

    Frame: Y = (a, b) with X = x + a ℓ_t t + b ℓ_n n, n the normal towards the returning arm,
    ℓ_t = s_b − s0 (distance from the farther detector line to the apex), ℓ_n = the arms' separation
    there.  The arms d² = c (s − s0) become b² ≈ a0 − a (apex radius ~½, arms ~1 apart at a = −1):
    an ordinary turn for steps ~0.05, while in X the turn's radius is ~c/8 (3e-6 at σ̃ = 4, w̃ = 25).
    The trace leaves the box a ∈ [−4, a0 + 4], |b| ≤ 8 (normally backwards along the returning arm,
    where the arms are ≳ 2 ℓ_n apart and the ordinary tracer takes over).
    Returns (points (2, m) in X from x, reason, exit tangent in X); reason "turn_exit" when the
    box was left, else the end reason of the zoomed trace (or "hairpin" if it did not get out)."""
    t_curve = t
    t = geo.get("axis", t)
    n = _perp(t) * geo["side"]
    lt = geo["sb"] - geo["s0"]  # s0 < s_a < s_b: the apex lies at a0 = −s0/ℓ_t, the s_b line at a = −s_b/ℓ_t
    ln = geo["sep_b"]  # = √(c ℓ_t)
    A = np.column_stack([lt * t, ln * n])
    zp = _ZoomPlane(plane, x, A)
    back, fwd, half = _TURN_BOX
    a_max = -geo["s0"] / lt + fwd

    def in_box(Y, dom_):
        return bool(back <= Y[0] <= a_max and abs(Y[1]) <= half and in_domain(zp.to_plane(Y), dom_))

    def box_reason(Y, dom_):
        if back <= Y[0] <= a_max and abs(Y[1]) <= half:
            return end_reason(zp.to_plane(Y), dom_)
        return "turn_exit"

    tY = np.linalg.solve(A, t_curve)
    tY /= np.linalg.norm(tY)
    tg, _, gY = _gradient_tangent(zp, np.zeros(2), with_gradient=True)
    if tg is not None:
        tY = tg if np.dot(tg, tY) >= 0 else -tg
    Y, r = _trace_dir(zp, np.zeros(2), tY, dom, 0.05, tol, K, max_points, in_domain=in_box,
                      end_reason=box_reason, h_min=1e-3, follow_turns=False, grad0=gY)
    Xs = zp.to_plane(Y)
    if Y.shape[1] < 3:
        return Xs, ("hairpin" if r == "turn_exit" else r), None
    d = Xs[:, -1] - Xs[:, -2]
    d /= np.linalg.norm(d)
    if r in ("no_rim_solution", "step_underflow", "hairpin"):
        # the zoomed trace underflowed inside its box: the reason is judged in the plane itself (the
        # stretched frame's offsets are far below h_min there); a hairpin again stays "hairpin"
        r = _underflow_reason(plane, Xs[:, -1], d, h_min, list(Xs.T))[0]
    return Xs, r, d


def _turn_from_behind(plane, pts, h_min, dom, tol, K, in_domain, end_reason, max_points, back=15.0):
    """The hairpin followed from the last traced point at least ``back`` h_min behind pts[-1]:
    (index of that point, geometry, result of :func:`_follow_turn`) if the hairpin test finds the
    turn there and the stretched trace gets through it, else None."""
    x = pts[-1]
    for j in range(len(pts) - 2, 0, -1):
        if np.linalg.norm(x - pts[j]) >= back * h_min:
            break
    else:
        return None
    xb = pts[j]
    chord = pts[j] - pts[j - 1]
    tb, _ = _gradient_tangent(plane, xb)
    if tb is None:
        return None
    tb = tb if np.dot(tb, chord) >= 0 else -tb
    for d in _turn_axes(xb, tb, pts[:j + 1], h_min):
        geo = _hairpin(plane, xb, d, h_min)
        if geo is None:
            continue
        geo["axis"] = d
        res = _follow_turn(plane, xb, tb, geo, dom, tol, K, in_domain, end_reason, max(3, max_points - j), h_min)
        if res[1] not in ("hairpin", "step_underflow", "no_rim_solution"):
            return j, geo, res
    return None


def _trace_dir(plane, x0, t0, dom, h0, tol, K, max_points, stop_near=None, in_domain=_in_domain,
               end_reason=_end_reason, h_min=1e-4, follow_turns=True, max_turns=8, progress=None, grad0=False):
    """Continuation in one direction from x0 (tangent t0).  ``follow_turns``: a step underflow at a
    hairpin is followed through the turn in stretched coordinates (:func:`_follow_turn`, at most
    ``max_turns`` times), then the ordinary continuation resumes on the returning arm.  ``progress``: a list
    to which the (growing) list of traced points is appended, for a reader in another thread (the early
    cancellation of speculative traces in :func:`trace_branches`).  ``grad0``: the gradient of G at x0 as
    :func:`_gradient_tangent` gives it (None where it has none), where the caller has just computed it (the
    values of the call made here otherwise: one sequential shooting call less per trace); False: computed here."""
    pts = [x0]
    if progress is not None:
        progress.append(pts)
    n_turns = 0
    h = h0
    t = t0 / np.linalg.norm(t0)
    reason = "max_points"
    h_max = 0.3
    use_quad = True
    fine_next = False
    struggling, pending, retry = False, None, None
    grad = _gradient_tangent(plane, x0, with_gradient=True)[2] if grad0 is False else grad0
    while len(pts) < max_points:
        x = pts[-1]
        j = np.arange(1, K + 1)
        P = x[:, None] + h * j[None, :] * t[:, None]
        if len(pts) >= 3 and use_quad:  # quadratic predictor through the last three points (chord parameter)
            a, b = pts[-3], pts[-2]
            d2 = np.linalg.norm(x - b)
            d1 = np.linalg.norm(b - a) + d2
            sj = h * j
            la = sj * (sj + d2) / (d1 * (d1 - d2))
            lb = -sj * (sj + d1) / (d2 * (d1 - d2))
            lc = (sj + d1) * (sj + d2) / (d1 * d2)
            Pq = a[:, None] * la + b[:, None] * lb + x[:, None] * lc
            # only where it bends away from the (exact) tangent line by less than the corrector may
            # move (0.3 sj below): a quadratic through points that straddle a tight fold has the
            # wrong slope at x, its error is O(sj) and does not shrink with h
            ok = np.linalg.norm(Pq - P, axis=0) < 0.15 * sj
            P[:, ok] = Pq[:, ok]
        n = _perp(t)
        # the fine differences are integrated with the first call of every iteration where the last corrector
        # of this trace needed them (inside a ribbon; values unchanged, one call per iteration less there)
        info = {}
        # along one smooth branch dG/dn keeps the sign it has at x (∇G ⟂ t); a corrected point
        # where it has the other sign lies on a neighbouring branch (a near-crossing, e.g. close to a
        # branch splitting): rejected by _accepted_run, the step shrinks and the tracer turns with its own branch
        s_ref = np.sign(np.dot(grad, n)) if grad is not None else 0.0
        hr = h / 4.0
        if pending is not None and pending[0] == h and pending[1] is x and not use_quad:
            # the retry after a step without accepted points, corrected already beside that step
            lam, conv, slope, tslope = pending[2]
            pending, retry = None, None
        else:
            pending = None
            # where the last step did not accept all K candidates, the retry this step would need if it accepts
            # none (step h/4, tangent predictor: the candidates of the next pass through this loop) is corrected
            # in the same shooting calls; lanes are independent, so its values are those of its own corrector
            spec = struggling and hr >= h_min
            if spec:
                Pr = x[:, None] + hr * j[None, :] * t[:, None]
                PP = np.concatenate([P, Pr], axis=1)

                def decide(conv_, lam_, slope_, x=x, t=t, h=h, hr=hr, P=P, Pr=Pr, n=n, s_ref=s_ref):
                    return np.concatenate([
                        _prefix_drop(x, t, h, P, n, lam_[:K], conv_[:K], slope_[:K], s_ref, K),
                        _prefix_drop(x, t, hr, Pr, n, lam_[K:], conv_[K:], slope_[K:], s_ref, K)])
            else:
                PP = P

                def decide(conv_, lam_, slope_, x=x, t=t, h=h, P=P, n=n, s_ref=s_ref):
                    return _prefix_drop(x, t, h, P, n, lam_, conv_, slope_, s_ref, K)

            res = _newton_normal(plane, PP, n, tol, maxit=6, return_slope=True, t_dir=t, prefix=decide,
                                 fine=fine_next, info=info)
            fine_next = bool(info.get("fine_used", False))
            lam, conv, slope, tslope = (v[:K] for v in res)
            retry = tuple(v[K:] for v in res) if spec else None
        Q = P + lam * n[:, None]
        m = _accepted_run(x, t, h, P, n, lam, conv, slope, s_ref, K)[0]
        struggling = m < K
        if m == 0 and retry is not None and hr >= h_min:
            pending = (hr, x, retry)
        if m == 0:
            use_quad = False  # retry with the tangent predictor, whose error is O(h²)
            h /= 4.0
            if h < h_min:
                reason, geos = _underflow_reason(plane, x, t, h_min, pts)
                if reason == "hairpin" and follow_turns and n_turns < max_turns:
                    n_turns += 1
                    for geo in geos:  # the frames from the axes in turn, until one gets through
                        Xs, r, t_exit = _follow_turn(plane, x, t, geo, dom, tol, K, in_domain, end_reason,
                                                     max(3, max_points - len(pts) + 1), h_min)
                        if r not in ("hairpin", "step_underflow", "no_rim_solution"):
                            break
                    if r in ("hairpin", "step_underflow", "no_rim_solution"):
                        # not through: once more from a traced point ≥ 15 h_min behind the end (an end that
                        # the step reached at the very apex, e.g. σ̃ = 4, w̃ = 25 traced from f_max, gives a
                        # degenerate frame there)
                        back = _turn_from_behind(plane, pts, h_min, dom, tol, K, in_domain, end_reason, max_points)
                        if back is not None:
                            j, geo, (Xs, r, t_exit) = back
                            del pts[j + 1:]
                    if r in ("hairpin", "step_underflow", "no_rim_solution"):
                        # the turn was not followed: the end is x; a physical end there (profile at the
                        # axis or at the length limit) is stated, else the unfollowed "hairpin"
                        phys = _unreached_end(plane, x, t, h_min)
                        reason = phys if phys in ("axis", "max_arclength", "tether") else "hairpin"
                        break
                    pts.extend(list(Xs[:, 1:].T))
                    if r == "turn_exit" and len(pts) < max_points:
                        t = t_exit
                        _, _, grad = _gradient_tangent(plane, pts[-1], with_gradient=True)
                        h = max(min(0.02, 4.0 * geo["sep_b"]), h_min)
                        continue
                    reason = "max_points" if r == "turn_exit" else r
                break
            continue
        use_quad = True
        acc = Q[:, :m]
        stop = False
        for i in range(m):
            if not in_domain(acc[:, i], dom):
                reason = end_reason(acc[:, i], dom)
                stop = True
                break
            pts.append(acc[:, i])
            if (stop_near is not None and len(pts) > 8 and np.linalg.norm(acc[:, i] - stop_near) < 0.6 * h
                    and np.dot(acc[:, i] - pts[-2], t0) > 0.9 * np.linalg.norm(acc[:, i] - pts[-2])):
                reason = "closed_loop"
                stop = True
                break
        if stop:
            break
        t, grad = _fused_tangent(plane, pts, n, t, slope[m - 1], tslope[m - 1])
        if m == K:
            h = min(h * 1.6, h_max)
        elif m < K // 3:
            h = max(h * 0.6, h_min)
    return np.array(pts).T, reason


def _accepted_run(x, t, h, P, n, lam, conv, slope, s_ref, K):
    """The continuation's acceptance of corrected candidates Q = P + λ n (in order, from x with tangent t and step h):
    (m, i_stop, final) — the number m of candidates accepted, the index at which the scan stopped, and whether that
    stop is final (candidate i_stop failed or converged and was rejected, or all K were accepted): then the run
    cannot change whatever the candidates after i_stop do.  A candidate is accepted while it converged, moved by at
    most 0.3 h (i+1) along the normal, has dG/dn of the sign s_ref of the branch at x (else it lies on a
    neighbouring branch), lies 0.25 h .. 2 h beyond the previous one and turns by less than 25°."""
    Q = P + lam * n[:, None]
    m = 0
    prev = x
    prev_dir = t
    for i in range(K):
        if not conv[i]:
            return m, i, not np.isfinite(lam[i])
        if abs(lam[i]) > 0.3 * h * (i + 1):
            return m, i, True
        if s_ref != 0 and not np.sign(slope[i]) == s_ref:
            return m, i, True
        d = Q[:, i] - prev
        dist = np.linalg.norm(d)
        if not (0.25 * h < dist < 2.0 * h):
            return m, i, True
        if np.dot(d / dist, prev_dir) < math.cos(math.radians(25)):
            return m, i, True
        prev_dir = d / dist
        prev = Q[:, i]
        m += 1
    return m, K, True


def _prefix_drop(x, t, h, P, n, lam, conv, slope, s_ref, K):
    """The candidates of one corrector (columns of P, in order) that can no longer change the accepted run: all
    from the index where :func:`_accepted_run` stops finally, else all behind the first failed candidate."""
    _, i_stop, final = _accepted_run(x, t, h, P, n, lam, conv, slope, s_ref, K)
    drop = np.zeros(K, bool)
    if final:
        drop[i_stop:] = True
    else:
        failed = np.flatnonzero(~np.isfinite(lam))
        if failed.size:
            drop[failed[0] + 1:] = True
    return drop


def _gradient_tangent(plane, x, with_gradient=False):
    # the coarse (_DELTA) and the fine (_DELTA_FINE) differences from one shooting call (5 lanes; the fine ones are
    # used only where G jumps over the coarse step, as before with a second call of their own)
    d = _DELTA_FINE
    g, _ = plane.G(np.array([[x[0], x[0] + _DELTA, x[0], x[0] + d, x[0]], [x[1], x[1], x[1] + _DELTA, x[1], x[1] + d]]))
    grad = np.array([(g[1] - g[0]) / _DELTA, (g[2] - g[0]) / _DELTA])
    if np.isfinite(g[0]) and not np.all(np.abs(g[1:3] - g[0]) < _FD_JUMP):  # x in a ribbon of width ≲ 1e-5
        grad = np.array([(g[3] - g[0]) / d, (g[4] - g[0]) / d])
    if not np.all(np.isfinite(grad)) or not np.any(grad):
        return (None, g[0], None) if with_gradient else (None, g[0])
    t = _perp(grad) / np.linalg.norm(grad)
    return (t, g[0], grad) if with_gradient else (t, g[0])


class _Cancelled(Exception):
    """Raised in a cancelled lane of a :class:`_Batcher` (its result is not wanted)."""


class _Batcher:
    """Evaluates G for several tracers running in threads with one shooting call per round.

    Each tracer calls ``G`` on its own :class:`_LanePlane`; a round is run when every tracer that is
    still active has submitted its points: they are concatenated, integrated by one ``plane.G`` call
    and handed back.  Lanes of shoot_batch are independent, so every tracer gets exactly the values a
    call of its own would give — the traces are those of the sequential tracer — while the number
    of (overhead-bound) shooting calls is that of the longest tracer, not the sum."""

    def __init__(self, plane, n, on_round=None):
        import threading
        self.plane = plane
        self.cv = threading.Condition()
        self.active = n
        self.req, self.res = {}, {}
        self.cancelled = set()
        self.on_round = on_round  # on_round(cancelled, cancel, spawn) before each round, every tracer waiting
        self.spawn = None  # spawn(job) -> index: a further job in the batch (set by _run_together)

    def _run(self):  # with the lock held
        if self.on_round is not None:
            try:
                self.on_round(self.cancelled, self.cancelled.add, self.spawn)
            except BaseException as exc:
                for i in list(self.req):
                    self.res[i] = exc
                self.req.clear()
                self.cv.notify_all()
                return
        for i in [i for i in self.req if i in self.cancelled]:  # cancelled in this round: not integrated
            del self.req[i]
            self.res[i] = _Cancelled()
        ids = list(self.req)
        if not ids:
            self.cv.notify_all()
            return
        Xs = [self.req.pop(i) for i in ids]
        sizes = np.cumsum([X.shape[1] for X in Xs])[:-1]
        try:
            g, _ = self.plane.G(np.concatenate(Xs, axis=1))
            for i, gi in zip(ids, np.split(g, sizes)):
                self.res[i] = (gi, None)
        except BaseException as exc:  # hand the error to every waiting tracer
            for i in ids:
                self.res[i] = exc
        self.cv.notify_all()

    def G(self, tid, X):
        with self.cv:
            if tid in self.cancelled:
                raise _Cancelled()
            self.req[tid] = X
            if len(self.req) == self.active:
                self._run()
            while tid not in self.res:
                self.cv.wait()
            r = self.res.pop(tid)
        if isinstance(r, BaseException):
            raise r
        return r

    def done(self, tid):
        with self.cv:
            self.active -= 1
            self.req.pop(tid, None)
            if self.req and len(self.req) == self.active:
                self._run()

    def cancel(self, tid):
        with self.cv:
            self.cancelled.add(tid)


class _LanePlane:
    """The plane as seen by one tracer of a :class:`_Batcher` (G batched, everything else the plane's)."""

    def __init__(self, batcher, tid):
        self._batcher, self._tid = batcher, tid

    def G(self, X):
        return self._batcher.G(self._tid, X)

    def __getattr__(self, name):
        return getattr(self._batcher.plane, name)


def _run_together(plane, jobs, on_done=None, on_round=None):
    """Run jobs (functions of a plane) in threads with their G evaluations batched; their results in order.

    ``on_done(i, result, cancel)`` is called when job i returns; ``cancel(j)`` stops job j (its result is
    then None).  ``on_round(cancelled, cancel, spawn)`` is called before every batched round (the lock held, every
    active job waiting for its values): it may cancel jobs (``cancelled``: the set of those cancelled) and start
    further ones (``spawn(job)`` returns the new job's index; its result is appended to the returned list)."""
    import threading
    jobs = list(jobs)
    bat = _Batcher(plane, len(jobs), on_round)
    out = [None] * len(jobs)
    errors = []
    threads = []

    def runner(i):
        try:
            out[i] = jobs[i](_LanePlane(bat, i))
            if on_done is not None:
                with bat.cv:  # not beside a round's on_round
                    on_done(i, out[i], bat.cancel)
        except _Cancelled as exc:
            if i in bat.cancelled:
                out[i] = None
            else:  # cancelled from outside (an enclosing batch): pass it on
                errors.append(exc)
        except BaseException as exc:  # re-raised in the caller
            errors.append(exc)
        finally:
            bat.done(i)

    def spawn(job):  # from on_round, with the batcher's lock held
        i = len(jobs)
        jobs.append(job)
        out.append(None)
        bat.active += 1
        th = threading.Thread(target=runner, args=(i,), daemon=True)
        threads.append(th)
        th.start()
        return i

    bat.spawn = spawn
    for i in range(len(jobs)):
        threads.append(threading.Thread(target=runner, args=(i,), daemon=True))
    for th in list(threads):
        th.start()
    k = 0
    while k < len(threads):  # threads spawned meanwhile are appended
        threads[k].join()
        k += 1
    if errors:
        raise errors[0]
    return out


def trace_curve(plane, seed, dom, tol=1e-10, K=12, h0=0.02, max_points=600, in_domain=_in_domain,
                end_reason=_end_reason, h_min=1e-4, together=True, follow_turns=True, progress=None):
    """Trace the component of the zero set through ``seed`` (already on it) in both directions.

    ``together``: the two directions are traced at once with their shooting batched
    (:func:`_run_together`; identical result, about half the shooting calls); else one after the other."""
    t, _, grad = _gradient_tangent(plane, seed, with_gradient=True)
    if t is None:
        return None, ("no_gradient", "no_gradient")

    def fwd(pl):
        return _trace_dir(pl, seed, t, dom, h0, tol, K, max_points, stop_near=seed, in_domain=in_domain,
                          end_reason=end_reason, h_min=h_min, follow_turns=follow_turns, progress=progress,
                          grad0=grad)

    def bwd(pl):
        return _trace_dir(pl, seed, -t, dom, h0, tol, K, max_points, in_domain=in_domain, end_reason=end_reason,
                          h_min=h_min, follow_turns=follow_turns, progress=progress, grad0=grad)

    if together:
        def on_done(i, res, cancel):
            if i == 0 and res[1] == "closed_loop":
                cancel(1)  # the sequential tracer does not trace backwards after a closed loop

        (fw, r1), bres = _run_together(plane, [fwd, bwd], on_done)
    else:
        fw, r1 = fwd(plane)
        bres = None if r1 == "closed_loop" else bwd(plane)
    if r1 == "closed_loop":
        return fw, ("closed_loop", "closed_loop")
    bw, r2 = bres
    X = np.concatenate([bw[:, ::-1], fw[:, 1:]], axis=1)
    return X, (r2, r1)


def _refine_seeds(plane, S, tol):
    """Newton along the local gradient direction for seed points S (2, m)."""
    g, _ = plane.G(np.concatenate([S, S + np.array([[_DELTA], [0]]), S + np.array([[0], [_DELTA]])], axis=1))
    m = S.shape[1]
    grad = np.array([(g[m:2 * m] - g[:m]) / _DELTA, (g[2 * m:] - g[:m]) / _DELTA])
    nrm = np.linalg.norm(grad, axis=0)
    ok = np.isfinite(nrm) & (nrm > 0)
    n = np.where(ok, grad / np.where(ok, nrm, 1.0), 0.0)
    lam, conv = _newton_normal(plane, S, n, tol)
    X = S + np.where(np.isfinite(lam), lam, 0.0) * n
    return X[:, conv & ok]


def seed_grid(pore, dom, n_alpha=90, n_tail=12, n_f=70):
    amax = math.atan(pore)
    a = np.linspace(0.03, 0.999, n_alpha) * amax
    u = np.log(np.tan(a))
    tail = np.linspace(max(dom["u_min"] + 0.5, -25.0), u[0], n_tail + 1)[:-1]
    u = np.concatenate([tail, u])
    u = u[(u > dom["u_min"]) & (u < dom["u_max"])]
    f = np.linspace(dom["f_min"], dom["f_max"], n_f)
    return u, f


def find_seeds(plane, dom, tol=1e-10, grid=None):
    """Seeds on every component crossing the grid: sign changes of ψ_rim between grid neighbours."""
    u, f = grid if grid is not None else seed_grid(plane.pore, dom)
    U, Fg = np.meshgrid(u, f, indexing="ij")
    g, _ = plane.G(np.array([U.ravel(), Fg.ravel() / F_SCALE]))
    G = g.reshape(U.shape)
    seeds = []
    for axis in (0, 1):
        a = G[:-1, :] if axis == 0 else G[:, :-1]
        b = G[1:, :] if axis == 0 else G[:, 1:]
        ok = np.isfinite(a) & np.isfinite(b) & (a * b < 0) & (np.abs(a - b) < 2.0)
        i, j = np.nonzero(ok)
        wgt = a[i, j] / (a[i, j] - b[i, j])
        if axis == 0:
            us = u[i] + wgt * (u[i + 1] - u[i])
            fs = f[j]
        else:
            us = u[i]
            fs = f[j] + wgt * (f[j + 1] - f[j])
        seeds.append(np.array([us, fs / F_SCALE]))
    S = np.concatenate(seeds, axis=1) if seeds else np.zeros((2, 0))
    if S.shape[1] == 0:
        return S, (u, f, G)
    return _refine_seeds(plane, S, tol), (u, f, G)


class _Speculation:
    """Schedule of one batch of seed traces (:func:`_run_together` hooks): the first seed (always used) and
    speculative later ones, by seed index = the order in which trace_branches takes them up.

    Each round (every tracer waiting; the points added since the last round are read): a trace is cancelled as soon
    as the points traced from an earlier seed (not cancelled) cover its seed (within ``radius`` of their densified
    polyline, the rule by which trace_branches skips seeds), and while fewer than ``target`` traces are running, the
    next seed of ``pool`` that no trace of an earlier seed in the batch (not cancelled) comes within 2 ``radius`` of
    and that lies farther than _SPEC_SEP from the seeds of the running traces started fewer than _SPEC_ROUNDS rounds
    ago is started in the batch (e.g. a seed next to a running trace's seed but on another branch, near a branch
    splitting, once that trace has moved on without covering it: σ̃ = 1, w̃ = 15; until 2026-12 the distance was
    tested against every running trace whatever its age, and such a seed waited for the whole trace beside it:
    σ̃ = 1, w̃ = 15: 268 rounds, the sum of two traces of 143 and 124 rounds, now 136; the 17 cases of
    reports/adhesion_timing.md and σ̃ = 1/16, 1/4 at w̃ = 2, 20 gave bitwise the same branches and folds).  A trace
    depends only on its seed
    and is used only where the sequential order reaches its seed, so neither changes any result: a cancelled seed
    whose covering trace is not used comes up later and is traced again."""

    def __init__(self, seeds, cand, pool, make_job, target, radius=0.08):
        self.S, self.cand, self.pool = seeds, list(cand), list(pool)
        self.make_job, self.target, self.radius = make_job, target, radius
        self.progress = [[] for _ in self.cand]  # per trace: the point lists of its two directions
        self.finished = set()
        self.covered_by = {}  # pool seed -> the traces of the batch (of earlier seeds) whose points cover it
        self.seen = {}  # (trace, list) -> number of its points already tested
        self.round = 0  # rounds so far
        self.started = [0] * len(self.cand)  # per trace: the round in which it joined

    def jobs(self):
        return [self.make_job(self.S[:, c], self.progress[k]) for k, c in enumerate(self.cand)]

    def _cover(self, k, X, cancelled, cancel):
        """Points X (2, m) of trace k: cancel the later running traces whose seed they cover; mark the pool seeds
        they cover (not started: covered by a trace of the batch)."""
        dense = _densify(X)
        c = self.cand[k]
        later = [k2 for k2, c2 in enumerate(self.cand) if c2 > c and k2 not in cancelled and k2 not in self.finished]
        if later:
            hit = _covered(self.S[:, [self.cand[k2] for k2 in later]], dense, self.radius)
            for k2, h in zip(later, hit):
                if h:
                    cancel(k2)
        pool = np.array([j for j in self.pool if j > c], int)  # a trace matters for the seeds after its own
        if pool.size:
            for j in pool[_covered(self.S[:, pool], dense, 2.0 * self.radius)]:
                self.covered_by.setdefault(int(j), set()).add(k)

    def on_done(self, k, res, cancel):
        self.finished.add(k)
        if res is not None and res[0] is not None:
            self._cover(k, res[0], set(), cancel)

    def on_round(self, cancelled, cancel, spawn=None):
        self.round += 1
        for k in range(len(self.cand)):
            if k in cancelled:
                continue
            for d, pts in enumerate(list(self.progress[k])):
                m = len(pts)
                m0 = min(self.seen.get((k, d), 0), m)
                self.seen[(k, d)] = m
                if m - m0 < 1 or m < 2:
                    continue
                self._cover(k, np.array(pts[max(m0 - 1, 0):m]).T, cancelled, cancel)
        if spawn is None:
            return
        running = [k for k in range(len(self.cand)) if k not in cancelled and k not in self.finished]
        while len(running) < self.target and self.pool:
            pick = None
            for i, j in enumerate(self.pool):
                if any(k not in cancelled for k in self.covered_by.get(j, ())):
                    continue
                if all(np.linalg.norm(self.S[:, j] - self.S[:, self.cand[k]]) > _SPEC_SEP
                       or self.round - self.started[k] >= _SPEC_ROUNDS for k in running):
                    pick = i
                    break
            if pick is None:
                break
            j = self.pool.pop(pick)
            self.cand.append(j)
            self.progress.append([])
            self.started.append(self.round)
            running.append(spawn(self.make_job(self.S[:, j], self.progress[-1])))


def _covered(X, curve, radius):
    """Whether each point of X (2, m) lies within ``radius`` of a point of ``curve`` (2, n): the smallest distance
    sqrt(dx² + dy²), with dx, dy of X − curve (the operations of np.linalg.norm), below ``radius``.

    Only the pairs with |dx| ≤ radius and |dy| ≤ radius are formed (from the curve sorted by the coordinate along
    which it extends farther): in floating point sqrt(fl(dx²) + fl(dy²)) ≥ sqrt(fl(dx²)) = |dx| (and so for dy), so
    no pair left out is nearer than ``radius``, and the distances of the pairs kept are computed as before — the
    same booleans as the all-pairs minimum (which built (2, m, n) arrays: merging two traced branches of ~700
    points, densified ×10, cost ~0.1 s a call)."""
    m = X.shape[1]
    if curve is None or curve.shape[1] == 0 or m == 0:
        return np.zeros(m, bool)
    a = int(np.ptp(curve[1]) > np.ptp(curve[0]))  # the sorted axis; b the other
    b = 1 - a
    order = np.argsort(curve[a], kind="stable")
    ca, cb = curve[a, order], curve[b, order]
    r = 1.01 * radius  # a superset of the pairs with |d| ≤ radius on the sorted axis (rounding of the window ends)
    lo = np.searchsorted(ca, X[a] - r, side="left")
    hi = np.searchsorted(ca, X[a] + r, side="right")
    cnt = hi - lo
    total = int(cnt.sum())
    out = np.zeros(m, bool)
    if total == 0:
        return out
    qi = np.repeat(np.arange(m), cnt)
    pj = np.arange(total) - np.repeat(np.cumsum(cnt) - cnt, cnt) + np.repeat(lo, cnt)
    db = X[b, qi] - cb[pj]
    near = np.abs(db) <= r
    qi, pj, db = qi[near], pj[near], db[near]
    if qi.size == 0:
        return out
    da = X[a, qi] - ca[pj]
    dx, dy = (da, db) if a == 0 else (db, da)
    d2 = dx * dx + dy * dy
    starts = np.flatnonzero(np.r_[True, qi[1:] != qi[:-1]])  # qi is grouped by query
    dmin = np.sqrt(np.minimum.reduceat(d2, starts))
    out[qi[starts]] = dmin < radius
    return out


def _densify(curve):
    if curve.shape[1] < 2:
        return curve
    mids = [curve[:, :-1] + (curve[:, 1:] - curve[:, :-1]) * s for s in np.linspace(0.1, 0.9, 9)]
    return np.concatenate([curve] + mids, axis=1)


def _merge_curve(raw, Y, endsY, radius=0.08):
    """Add the traced curve Y to the list ``raw`` of (X, ends), merging it with curves it overlaps.

    Two traces of one component (a trace cut short by ``max_points`` or by a step underflow, and a
    later seed beyond its end) must give one branch, not two overlapping ones.  A point of Y is
    *covered* by X when it lies within ``radius`` of X's densified polyline (the seed-skip rule).
    Y entirely covered: dropped.  X entirely covered by Y: X is replaced by Y.  Otherwise, when the
    uncovered points of Y form one run at an end of Y that leaves X at one of X's ends, that run is
    appended there (ends updated).  Overlaps of other shapes keep both curves.
    Returns (raw, 1 if Y was merged or dropped else 0)."""
    for k, (X, ends) in enumerate(raw):
        cY = _covered(Y, _densify(X), radius)
        if not cY.any():
            continue
        if cY.all():
            return raw, 1
        cX = _covered(X, _densify(Y), radius)
        if cX.all():
            out = raw[:k] + raw[k + 1:]
            return _merge_curve(out, Y, endsY, radius)[0], 1
        unc = np.flatnonzero(~cY)
        if not np.all(np.diff(unc) == 1) or not (unc[0] == 0 or unc[-1] == Y.shape[1] - 1):
            continue
        if unc[0] == 0:  # uncovered prefix: reverse so that it becomes a suffix
            Y, endsY, unc = Y[:, ::-1], (endsY[1], endsY[0]), Y.shape[1] - 1 - unc[::-1]
        tail, tail_end = Y[:, unc[0]:], endsY[1]
        d_first = np.linalg.norm(tail[:, 0] - X[:, 0])
        d_last = np.linalg.norm(tail[:, 0] - X[:, -1])
        if min(d_first, d_last) > 3 * radius + 0.6:  # the new part does not leave X at an end
            continue
        if d_last <= d_first:
            new = (np.concatenate([X, tail], axis=1), (ends[0], tail_end))
        else:
            new = (np.concatenate([tail[:, ::-1], X], axis=1), (tail_end, ends[1]))
        out = raw[:k] + raw[k + 1:]
        return _merge_curve(out, new[0], new[1], radius)[0], 1
    return raw + [(Y, endsY)], 0


# ----------------------------------------------------------------------------- folds
def _curve_points(plane, base, tvec, taus, tol, lam0=None, fine=False, info=None, h0_out=None, min_steps=0):
    """Points on the curve at tangent-line coordinates τ from base (2, m) along tvec (2, m) (``fine``, ``info``,
    ``h0_out``, ``min_steps``: of :func:`_newton_normal`)."""
    n = np.array([-tvec[1], tvec[0]])
    P = base + taus * tvec
    lam, conv = _newton_normal(plane, P, n, tol, lam0=lam0, fine=fine, info=info, h0_out=h0_out, min_steps=min_steps)
    return P + np.where(np.isfinite(lam), lam, 0.0) * n, conv, lam


def _warm_offsets(taus_old, lam_old, taus):
    """Start offsets λ along the normal for new samples τ (n_new, m) of :func:`refine_extrema` from the converged
    offsets of the previous round (n_old, m; NaN where not converged): per fold the quadratic through the three old
    samples nearest to each new τ (the new window lies between three old samples), linear or constant with fewer;
    0 where no old sample converged.  A start, not a value: Newton corrects it onto the curve as from 0."""
    out = np.zeros(taus.shape)
    for i in range(taus.shape[1]):
        good = np.isfinite(lam_old[:, i])
        tp, lp = taus_old[good, i], lam_old[good, i]
        if tp.size == 0:
            continue
        for j, t in enumerate(taus[:, i]):
            near = np.argsort(np.abs(tp - t), kind="stable")[:3]
            a, b = tp[near], lp[near]
            if a.size == 3:
                out[j, i] = (b[0] * (t - a[1]) * (t - a[2]) / ((a[0] - a[1]) * (a[0] - a[2]))
                             + b[1] * (t - a[0]) * (t - a[2]) / ((a[1] - a[0]) * (a[1] - a[2]))
                             + b[2] * (t - a[0]) * (t - a[1]) / ((a[2] - a[0]) * (a[2] - a[1])))
            elif a.size == 2:
                out[j, i] = b[0] + (b[1] - b[0]) * (t - a[0]) / (a[1] - a[0])
            else:
                out[j, i] = b[0]
    return out


def _quantity(plane, X, kind):
    u, k, f = plane.lanes(X)
    b = shoot_batch(u, k, f, plane.sigma, plane.pore, dt=plane.dt, full=False)  # h̃0 (and ψ_rim) only
    plane.nfev += u.size
    if kind == "f":
        return f, b
    return b.h0, b


def refine_extrema(plane, X, idx, kinds, signs=None, tol=1e-11, rounds=5, n_pts=17, report_idx=None, warm=True,
                   extra_rounds=2):
    """Refine extrema of f̃ or h̃0 along the curve X near segments idx (between points i, i+1).

    ``signs[i]`` = +1 for a maximum, −1 for a minimum (default: from the samples of the first round).
    Points on the curve are addressed by the coordinate τ along the chord of segment i (corrected
    onto the curve along the chord's normal).  Each round samples n_pts values of τ and keeps the
    two sample intervals around the best sample (a bracket of the extremum for a unimodal quantity;
    when the best sample is an end point the window is moved, not shrunk); the value is the vertex of
    the parabola through the best sample and its neighbours.  (The earlier rule — shrink around the
    vertex of a parabola fitted over the whole window — lost the extremum where the quantity is not
    parabolic over the window, i.e. at tight folds: for σ̃ = 0.97, w̃ = 3.89 it returned a point
    0.008 in u = ln c away from the fold.)

    Cost (sequential shooting calls): each round corrects its samples by Newton; with ``warm`` the offsets along
    the normal start from the previous round's converged offsets (:func:`_warm_offsets`; the new samples lie between
    old ones, so the start is off by ~the curve's third derivative × step³ and Newton needs 1–2 iterations instead
    of 3–6 from the chord; each takes at least one Newton step, ``min_steps``), and h̃0 is taken from the corrector's own shooting at the converged points
    (``h0_out`` of :func:`_newton_normal`) instead of a call of its own.  With the default 17 samples a round keeps
    2 of 16 intervals (8× narrower per round, 5 rounds: 8⁵ = 32768, the old 9 samples × 7 rounds gave 4⁷ = 16384):
    σ̃ = 1, w̃ = 15: 33 calls → ~12 (``warm=False, rounds=7, n_pts=9``: the earlier schedule).  The samples differ
    from the earlier schedule's, so the refined folds agree with it to the corrector's precision, not bitwise
    (tests/adhesion/test_fold_refinement.py checks them against a dense independent scan).  With ``warm``, folds
    whose last round still had its best sample at an end of the window (``converged`` False) get up to
    ``extra_rounds`` more rounds (the others stay as they are): where the quantity's rounding noise is reached
    before the window is that narrow the best sample can land at an end of it (σ̃ = 4, w̃ = 25, the h̃0-fold at
    f̃ ≈ 8.3725, whose f̃ moves by ~2e-5 from round to round in either schedule while h̃0 stays within 5e-11).
    """
    if len(idx) == 0:
        return []
    idx = np.asarray(idx)
    ridx = idx if report_idx is None else np.asarray(report_idx)  # segment index stored in Fold.index
    m = idx.size
    a = X[:, idx]
    b = X[:, idx + 1]
    L = np.linalg.norm(b - a, axis=0)
    tvec = (b - a) / L
    lo, hi = -0.5 * L, 1.5 * L
    sg = None if signs is None else np.asarray(signs, float)
    conv_all = np.zeros(m, bool)
    t_best = 0.5 * (lo + hi)
    grid = np.linspace(0, 1, n_pts)
    info = {}  # the fine differences with the first call of each Newton iteration once a round has needed them
    prev = None  # (taus, converged offsets) of the last round: the warm start
    frozen = np.zeros(m, bool)  # folds converged after the nominal rounds (unchanged in the extra rounds)
    r = 0
    while r < rounds or (warm and r < rounds + extra_rounds and not conv_all.all()):
        if r >= rounds:
            frozen = frozen | conv_all
        r += 1
        taus = lo[None, :] + (hi - lo)[None, :] * grid[:, None]  # (n_pts, m)
        lam0 = None if prev is None else _warm_offsets(prev[0], prev[1], taus).reshape(-1)
        h0v = np.full(n_pts * m, np.nan) if warm else None
        P, conv, lam = _curve_points(plane, np.tile(a, n_pts), np.tile(tvec, n_pts), taus.reshape(-1), tol,
                                     lam0=lam0, fine=bool(info.get("fine_used")), info=info, h0_out=h0v,
                                     min_steps=int(lam0 is not None))
        if warm:
            tau_r, lam_r = taus.copy(), np.where(conv, lam, np.nan).reshape(n_pts, m)
            if frozen.any():  # a frozen fold keeps the samples it froze with (its final point as without the extra rounds)
                tau_r[:, frozen], lam_r[:, frozen] = prev[0][:, frozen], prev[1][:, frozen]
            prev = (tau_r, lam_r)
        qs = np.empty(P.shape[1])
        for kind in set(kinds):
            sel = np.array([kinds[i % m] == kind for i in range(P.shape[1])])
            if kind == "f":  # f̃ is a coordinate of the plane: no shooting (the values _quantity returns)
                qs[sel] = plane.lanes(P[:, sel])[2]
            elif warm:  # h̃0 from the corrector's shooting; a call only for points it did not integrate
                qs[sel] = h0v[sel]
                miss = np.flatnonzero(sel & conv & ~np.isfinite(h0v))
                if miss.size:
                    qs[miss] = _quantity(plane, P[:, miss], kind)[0]
            else:
                q, _ = _quantity(plane, P[:, sel], kind)
                qs[sel] = q
        qs = np.where(conv & np.isfinite(qs), qs, np.nan).reshape(n_pts, m)
        if sg is None:  # a maximum if the middle samples lie above the chord of the end samples
            sg = np.ones(m)
            for i in range(m):
                qi = qs[:, i]
                good = np.isfinite(qi)
                if good.sum() >= 3:
                    lin = np.interp(taus[:, i], taus[good, i][[0, -1]], qi[good][[0, -1]])
                    sg[i] = 1.0 if np.nanmean(qi[good] - lin[good]) >= 0 else -1.0
        for i in range(m):
            if frozen[i]:
                continue
            qi = sg[i] * qs[:, i]
            if np.isfinite(qi).sum() < 3:
                conv_all[i] = False
                continue
            j = int(np.nanargmax(qi))
            step = (hi[i] - lo[i]) / (n_pts - 1)
            if j == 0 or j == n_pts - 1:  # best at an end: move the window there, same width
                shift = (j - (n_pts - 1) / 2) * step
                lo[i], hi[i] = lo[i] + shift, hi[i] + shift
                t_best[i] = taus[j, i]
                conv_all[i] = False
                continue
            y0, y1, y2 = qi[j - 1], qi[j], qi[j + 1]
            if not (np.isfinite(y0) and np.isfinite(y2)):
                lo[i], hi[i] = taus[j - 1, i], taus[j + 1, i]
                t_best[i] = taus[j, i]
                conv_all[i] = False
                continue
            den = y0 - 2 * y1 + y2
            v = taus[j, i] + (0.5 * step * (y0 - y2) / den if den < 0 else 0.0)
            t_best[i] = float(np.clip(v, taus[j - 1, i], taus[j + 1, i]))
            lo[i], hi[i] = taus[j - 1, i], taus[j + 1, i]
            conv_all[i] = True
    taus = t_best
    lam0 = None if prev is None else _warm_offsets(prev[0], prev[1], taus[None, :])[0]
    P, conv, _ = _curve_points(plane, a, tvec, taus, tol, lam0=lam0, fine=bool(info.get("fine_used")),
                               min_steps=int(lam0 is not None))
    u, k, f = plane.lanes(P)
    bsh = shoot_batch(u, k, f, plane.sigma, plane.pore, dt=plane.dt)
    folds = []
    for i in range(m):
        c = math.exp(u[i])
        E = bsh.energy_free[i] + bound_energy(c, plane.sigma, plane.w) - plane.sigma * c * c
        frac = float(ridx[i] + np.clip(taus[i] / L[i], -0.5, 1.5))
        folds.append(Fold(kinds[i], frac, float(u[i]), math.atan(c), float(f[i]), float(bsh.h0[i]), float(E),
                          float(abs(bsh.psi_rim[i])), bool(conv[i] and conv_all[i])))
    return folds


# ----------------------------------------------------------------------------- driver
def default_domain(sigma, w, pore, f_min=None, f_max=None, u_min=-30.0):
    if f_min is None:
        f_min = -(3.0 * w + 10.0)
    if f_max is None:
        f_max = 12.0 + 2.0 * sigma * pore
    return {"u_min": float(u_min), "u_max": math.log(pore) - 1e-4, "f_min": float(f_min), "f_max": float(f_max)}


def _make_branches(plane, raw, tol):
    """The Branch of every traced curve (X, ends) of ``raw``, all integrated in one shooting call (lanes are
    independent: the values of one call per branch, one sequential call instead of one per branch)."""
    if not raw:
        return []
    sizes = [X.shape[1] for X, _ in raw]
    u, k, f = plane.lanes(np.concatenate([X for X, _ in raw], axis=1))
    b = shoot_batch(u, k, f, plane.sigma, plane.pore, dt=plane.dt)
    plane.nfev += u.size
    out, i0 = [], 0
    for (X, ends), n in zip(raw, sizes):
        sl = slice(i0, i0 + n)
        i0 += n
        bb = _ShotSlice(b, sl)
        out.append(_make_branch(plane, X, ends, tol, shot=bb))
    return out


class _ShotSlice:
    """The lanes ``sl`` of a BatchShot (the arrays _make_branch reads)."""

    def __init__(self, b, sl):
        for name in ("psi_rim", "h0", "energy_free", "max_abs_psi", "tip_penetration", "hamiltonian_residual"):
            setattr(self, name, getattr(b, name)[sl].copy())


def _make_branch(plane, X, ends, tol, shot=None):
    u, k, f = plane.lanes(X)
    if shot is None:
        b = shoot_batch(u, k, f, plane.sigma, plane.pore, dt=plane.dt)
        plane.nfev += u.size
    else:
        b = shot
    c = np.exp(u)
    E = b.energy_free + np.array([bound_energy(ci, plane.sigma, plane.w) for ci in c]) - plane.sigma * c * c
    res = np.abs(b.psi_rim)
    ok = bool(np.all(np.isfinite(res)) and np.all(res < 1e3 * tol))
    msg = f"{u.size} points, ends {ends[0]} / {ends[1]}, max |psi_rim| {np.nanmax(res):.1e}"
    return Branch(u.copy(), f.copy(), k.copy(), b.h0, E, b.psi_rim, b.max_abs_psi, b.tip_penetration,
                  b.hamiltonian_residual, ends, ok, msg)


def trace_branches(sigma, w, pore, f_min=None, f_max=None, u_min=-30.0, tol=1e-10, dt=DEFAULT_DT,
                   max_points=600, refine_folds=True, seeds=None, batch_folds=True, h_min=1e-4, together=True,
                   follow_turns=True):
    """All branches of regular stationary solutions for (σ̃, w̃, R̃_pore) in the domain.

    Returns a :class:`BranchSet`; each branch has its f̃- and h̃0-folds refined
    (``refine_folds``).  Stability labels are added by
    :func:`nanodrum.stability.classify`.  ``batch_folds``: the folds of all branches are refined in
    one call of :func:`refine_extrema` (its lanes are independent per fold, so the result is that of
    one call per branch, ``batch_folds=False``, up to rounding; fewer sequential integrations).
    ``h_min``: smallest continuation step in the scaled plane before a branch is ended; where the
    curve turns back within less than h_min (end reason "hairpin") the set is not complete
    (``complete`` False, said in the message): h_min = 1e-7 follows those turns (σ̃ = 4, w̃ = 25:
    ~5x slower, the turning branches run into max_points).  ``together``: both directions from a seed
    are traced at once, together with up to 14 later seeds far from it (speculatively: a trace is used
    only where the sequential order reaches its seed; a speculative trace is stopped as soon as an earlier
    trace of the batch covers its seed, :class:`_Speculation`; while fewer are running, further seeds join the batch), with one shooting call per round for all of
    them: identical branches and folds, fewer shooting calls (σ̃ = 1, w̃ = 2/10/20: 198/613/863 →
    92/277/291 with 6 speculative seeds; CPU time 1.20/1.37/1.61x less in one run); the count of integrated
    lanes then includes discarded speculative traces and varies by a few lanes with thread timing.  False:
    one seed and one direction after the other.
    """
    sigma, w, pore = check_problem(sigma, w, pore)
    for name, v in (("f_min", f_min), ("f_max", f_max), ("u_min", u_min)):
        if v is not None:
            check_finite(name, v)
    t0 = time.perf_counter()
    dom = default_domain(sigma, w, pore, f_min, f_max, u_min)
    if not dom["f_min"] < dom["f_max"]:
        raise InputError(f"f_min: expected f_min < f_max, got {dom['f_min']!r} >= {dom['f_max']!r}")
    if not dom["u_min"] < dom["u_max"]:
        raise InputError(f"u_min: expected u_min < ln(pore), got {u_min!r}")
    plane = Plane(sigma, w, pore, "uf", dt=dt)
    if seeds is None:
        S, _ = find_seeds(plane, dom, tol)
    else:
        S = np.asarray(seeds, float).reshape(2, -1).copy()
        S[1] /= F_SCALE
        S = _refine_seeds(plane, S, tol)
    branches, curves = [], []
    status, message = 0, ""
    # seeds too close to the force limits would restart a branch that was cut there
    margin = 0.6 * F_SCALE * 0.3
    fS = S[1] * F_SCALE
    remaining = S[:, (fS > dom["f_min"] + margin) & (fS < dom["f_max"] - margin)]
    raw = []  # traced curves (X, ends), merged where they overlap
    n_merged = 0
    # seeds are traced in order, each unless an earlier trace covers it.  With ``together``, the next
    # seed is traced in one batched round with up to ``n_spec`` later seeds that are far from it and
    # from each other (likely on other components); a speculative trace is used only when its seed
    # comes up in that order, so the result is the sequential one (a trace depends only on its seed)
    rem = np.arange(remaining.shape[1])
    cache = {}
    n_spec = _N_SPECULATIVE if together else 0

    def job(sd, progress=None):
        return lambda pl: trace_curve(pl, sd, dom, tol=tol, max_points=max_points, h_min=h_min, together=together,
                                      follow_turns=follow_turns, progress=progress)

    while rem.size:
        i0 = int(rem[0])
        if i0 not in cache:
            cand = [i0]
            for j in rem[1:]:
                if len(cand) > n_spec:
                    break
                if int(j) not in cache and all(np.linalg.norm(remaining[:, j] - remaining[:, c]) > _SPEC_SEP
                                               for c in cand):
                    cand.append(int(j))
            if len(cand) == 1 and not together:
                cache[i0] = job(remaining[:, i0])(plane)
            else:
                pool = [int(j) for j in rem[1:] if int(j) not in cache and int(j) not in cand]
                spec = _Speculation(remaining, cand, pool, lambda sd, pr: job(sd, pr), n_spec + 1)
                out = _run_together(plane, spec.jobs(), spec.on_done, spec.on_round)
                for c, res in zip(spec.cand, out):
                    if res is not None:
                        cache[c] = res
        X, ends = cache.pop(i0)
        rem = rem[1:]
        if X is None:
            continue
        dense = _densify(X)
        curves.append(dense)
        rem = rem[~_covered(remaining[:, rem], dense, 0.08)]
        if X.shape[1] < 3:
            continue
        raw, merged = _merge_curve(raw, X, ends)
        n_merged += merged
    branches = _make_branches(plane, raw, tol)
    if refine_folds:
        jobs = []  # per branch: (X, idx, kinds, signs)
        for br in branches:
            X = np.array([br.u, br.f / F_SCALE])
            df = np.diff(br.f)
            dh = np.diff(br.h0)
            idx, kinds, signs = [], [], []
            for q, kind in ((df, "f"), (dh, "h0")):
                s = np.sign(q)
                # sign changes at the noise level of the points (|df|, |dh0| < 10 tol on both sides,
                # e.g. f ~ 1e-16 near the origin at sigma = 4, w = 4) are not folds
                noise = 10.0 * tol
                for i in range(len(s) - 1):
                    if max(abs(q[i]), abs(q[i + 1])) < noise:
                        continue
                    if s[i] != 0 and s[i + 1] != 0 and s[i] != s[i + 1]:
                        # extremum between points i and i+2: refine around segment (i, i+1)
                        idx.append(i)
                        kinds.append(kind)
                        signs.append(1.0 if s[i] > 0 else -1.0)  # rising then falling: a maximum
            jobs.append((X, idx, kinds, signs))
        if batch_folds:
            # every fold's segment (points i, i+1) side by side in one array: pair j at columns 2j, 2j+1
            cols, owner, kinds_all, signs_all, ridx = [], [], [], [], []
            for ib, (X, idx, kinds, signs) in enumerate(jobs):
                for i, kd, sg in zip(idx, kinds, signs):
                    cols += [X[:, i], X[:, i + 1]]
                    owner.append(ib)
                    kinds_all.append(kd)
                    signs_all.append(sg)
                    ridx.append(i)
            folds = []
            if cols:
                XP = np.array(cols).T
                folds = refine_extrema(plane, XP, 2 * np.arange(len(owner)), kinds_all, signs_all, report_idx=ridx)
            for ib, br in enumerate(branches):
                br.folds = sorted([fo for fo, o in zip(folds, owner) if o == ib], key=lambda fo: fo.index)
        else:
            for br, (X, idx, kinds, signs) in zip(branches, jobs):
                br.folds = sorted(refine_extrema(plane, X, idx, kinds, signs), key=lambda fo: fo.index)
    if any(not b.success for b in branches):
        status, message = 1, "some branch points did not converge to the tolerance"
    message = message or (f"{len(branches)} branch(es) from {S.shape[1]} seed(s)"
                          + (f", {n_merged} overlapping trace(s) merged" if n_merged else ""))
    open_ends = [e for b in branches for e in b.ends if e in UNRESOLVED_ENDS]
    if open_ends:
        counts = ", ".join(f"{e}: {open_ends.count(e)}" for e in sorted(set(open_ends)))
        message += f"; incomplete: {len(open_ends)} branch end(s) without a physical reason ({counts})"
        if "hairpin" in open_ends:
            message += (f"; a hairpin turns back within less than h_min={h_min:g} and was not followed "
                        f"(follow_turns={follow_turns}); a smaller h_min follows it")
    return BranchSet(sigma, w, pore, branches, status == 0, status, message, plane.nfev,
                     time.perf_counter() - t0, dom, not open_ends)
