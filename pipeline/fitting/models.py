"""Force–indentation models in SI: pure functions, kept apart from the fit wrappers.

Scope: the membrane force ``F`` [N] against the indentation ``x`` [m] measured by
the pipeline (``indentation_m``), for a parabolic tip of radius ``R_tip`` on a
pore of radius ``R_pore``, with nuisance parameters

* ``contact_offset_m`` δ: the true indentation is ``h0 = x + δ`` (a positive δ
  means the true contact lies before the one the pipeline found);
* ``force_offset_N`` F0: a residual baseline offset added to every point.

Domain, handled explicitly: ``h0 <= 0`` (before contact) gives ``F = F0``;
``h0 >= R_pore²/(2 R_tip)`` (the tip would pass through the rim plane) is outside
the theory: the force there is ``nan`` and :func:`valid_mask` is False.

Theories (``theory=``):

``"slope"``        ``F = K h0`` (apparent spring constant K [N/m]; no σ, κ).
``"linear"``       closed-form linear theory.  Evaluated parametrically: the
                   exact (h̃0, f̃) pairs of :meth:`nanodrum.linear.LinearProblem.h0_f_of_logc`
                   on a fixed grid of ln c (≈ 25 ms per σ̃), then monotone
                   cubic (PCHIP) interpolation of ln(f̃/h̃0) against ln h̃0.
``"collocation"``, ``"fast"``, ``"branch"``, ``"mesh"``  exact nonlinear theory through
                   :func:`nanodrum.curve.force_indentation` (``method=`` the same
                   name) on a geometric grid of ``n_grid`` (16) h̃0 values up to
                   ``h_max`` (the fit sets it from the data), with the h̃0 → 0
                   limit K̃ of the linear theory as an extra node; PCHIP of
                   ln(f̃/h̃0) against ln h̃0 (log–log in f̃).  ``"mesh"``: the fixed-mesh
                   Newton continued along the grid (:mod:`nanodrum.meshcurve`, w̃ = 0;
                   per-point Richardson estimate ≤ 1e-6, else the exact per-point solver).
``"table"``        exact nonlinear theory (w̃ = 0) from the tabulated master
                   ratio f̃_nonlinear/f̃_linear (:mod:`pipeline.fitting.master_table`,
                   computed with collocation; interpolation error measured and
                   bounded there) times the linear theory: no solve per fit step.
                   Nodes outside the table (u = h̃0/h̃0,max > 0.7, or beyond its
                   σ̃ range) are solved by the ``"mesh"`` method instead (fixed
                   graded mesh, ≤ 1e-6 relative force error per point with a
                   Richardson estimate; the exact per-point solver where it
                   refuses, e.g. u > 0.97), reported in ``messages``.  Measured in
                   one run (load ~3 on 2 cores), the same nodes by "branch" and
                   "mesh": 16 nodes at R_pore/λ 45 (σ̃ 20, R̃_pore 10, up to 0.2
                   h̃0,max) 0.82 s and 0.05 s; 2 nodes at 0.72–0.95 h̃0,max
                   (σ̃ 4.4, R̃_pore 7.5) 0.68 s and 0.03 s; forces equal to 5e-10.

Every theory evaluation is cached by its exact arguments (σ̃, R̃_pore, theory,
grid), so a fit that only moves δ or F0 never re-solves the theory.

Against the piezo push (``*_at_push_N``): the indentation measured by the
pipeline, ``x = h_c - h - d``, carries the deflection noise of the force
``F = k_c d`` (errors in variables); the piezo push ``u = h_c - h = x + F/k_c``
does not.  The force at a push solves the cantilever–membrane force balance
``h0 + F(h0)/k_c = u + δ - F0/k_c`` for h0 (monotone for w = 0: tabulated start,
Newton steps on the interpolated theory), so that δ and F0 keep their meaning
above (on noise-free data ``h0 = x + δ``).

All SI <-> scaled conversion goes through :class:`nanodrum.scaling.Scales`.
"""

from __future__ import annotations

from collections import OrderedDict
import functools
import math

import numpy as np
from scipy.interpolate import PPoly, PchipInterpolator

from nanodrum.curve import force_indentation
from nanodrum.errors import InputError
from nanodrum.linear import LinearProblem, linear_spring_constant
from nanodrum.scaling import Scales

__all__ = ["THEORIES", "NONLINEAR_THEORIES", "ScaledTheory", "theory_cache", "valid_mask",
           "max_indentation_m", "force_slope_N", "force_theory_N", "stiffness_theory_N_per_m",
           "force_slope_at_push_N", "force_theory_at_push_N",
           "apparent_spring_constant_N_per_m", "make_lmfit_model", "FIT_UNITS"]

THEORIES = ("slope", "linear", "collocation", "fast", "branch", "mesh", "table")
NONLINEAR_THEORIES = ("collocation", "fast", "branch", "mesh", "table")

#: units of the lmfit parameters (SI with a prefix, so that finite differences
#: and starting values are of order one): value_SI = value_fit * unit
FIT_UNITS = {"tension": 1e-3,        # mN/m
             "kappa": 1e-21,         # zJ
             "slope": 1e-3,          # N/m -> mN/m
             "offset": 1e-9,         # nm
             "tilt": 1e-3,           # baseline-tilt nuisance: pN/nm = mN/m
             "f0": 1e-12}            # pN


@functools.lru_cache(maxsize=4096)
def _linear_spring_constant(sigma: float, pore: float) -> float:
    """:func:`nanodrum.linear.linear_spring_constant` (K̃ at h̃0 -> 0), remembered: a pure function of its
    arguments, asked for repeatedly with the same ones (a fit's start-value search evaluates its upper
    bracket end three times and the σ̃ = 0 value for every curve of a pore; a fit record the result's K
    twice)."""
    return linear_spring_constant(sigma, pore)


def _pchip(x, y):
    """``scipy.interpolate.PchipInterpolator(x, y, extrapolate=False)`` for 1-D finite ``x`` (strictly
    increasing) and ``y``: the same derivatives (Fritsch–Butland harmonic mean, one-sided three-point
    ends) and the same cubic coefficients, computed with the same operations, handed to
    :meth:`PPoly.construct_fast` without the input checks and array-API dispatch of the constructors
    (a fit builds one interpolant per tension it tries).  Any other input: scipy's constructor (with
    its errors)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if not (x.ndim == 1 and y.shape == x.shape and x.size >= 3 and np.all(np.isfinite(x))
            and np.all(np.isfinite(y)) and np.all(np.diff(x) > 0)):
        return PchipInterpolator(x, y, extrapolate=False)
    hk = x[1:] - x[:-1]
    mk = (y[1:] - y[:-1]) / hk
    smk = np.sign(mk)
    condition = (smk[1:] != smk[:-1]) | (mk[1:] == 0) | (mk[:-1] == 0)
    w1 = 2 * hk[1:] + hk[:-1]
    w2 = hk[1:] + 2 * hk[:-1]
    with np.errstate(divide="ignore", invalid="ignore"):
        whmean = (w1 / mk[:-1] + w2 / mk[1:]) / (w1 + w2)
    dk = np.zeros_like(y)
    dk[1:-1][~condition] = 1.0 / whmean[~condition]
    dk[0] = _pchip_edge(hk[0], hk[1], mk[0], mk[1])
    dk[-1] = _pchip_edge(hk[-1], hk[-2], mk[-1], mk[-2])
    dx = np.diff(x)
    slope = np.diff(y, axis=0) / dx
    t = (dk[:-1] + dk[1:] - 2 * slope) / dx
    c = np.stack((t / dx, (slope - dk[:-1]) / dx - t, dk[:-1], y[:-1]))
    return PPoly.construct_fast(c, x, extrapolate=False)


def _pchip_edge(h0, h1, m0, m1) -> float:
    """scipy's one-sided three-point end derivative of PCHIP (shape preserving)."""
    d = ((2 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
    if np.sign(d) != np.sign(m0):
        return 0.0
    if (np.sign(m0) != np.sign(m1)) and (abs(d) > 3.0 * abs(m0)):
        return 3.0 * m0
    return d


def max_indentation_m(tip_radius_m: float, pore_radius_m: float) -> float:
    """Largest indentation of the theory: R_pore² / (2 R_tip) (tip apex in the rim plane)."""
    return pore_radius_m**2 / (2.0 * tip_radius_m)


def valid_mask(h0_m, tip_radius_m: float, pore_radius_m: float) -> np.ndarray:
    """True where the indentation is inside the theory's domain (h0 < R_pore²/(2R_tip))."""
    return np.asarray(h0_m, dtype=float) < max_indentation_m(tip_radius_m, pore_radius_m)


class ScaledTheory:
    """Interpolated f̃(h̃0) for one (σ̃, R̃_pore, theory) — build with :func:`theory_cache`."""

    def __init__(self, sigma: float, pore: float, theory: str, h_max: float | None = None, n_grid: int = 16):
        if theory not in THEORIES[1:]:
            raise InputError(f"theory: expected one of {THEORIES[1:]}, got {theory!r}")
        if not pore > 1.0:
            raise InputError(f"pore: expected R_pore/R_tip > 1, got {pore!r}")
        self.sigma, self.pore, self.theory = float(sigma), float(pore), theory
        self.hmax = 0.5 * self.pore**2
        self._K0 = None
        self._push_grids: dict = {}
        self.n_failed = 0
        self.messages: tuple = ()
        self.linear = None
        if theory == "linear":
            h0, f = self._linear_nodes()
            self.h_lo, self.h_hi = float(h0[0]), float(h0[-1])
            self._g_lo = math.log(f[0] / h0[0])
            self._interp = _pchip(np.log(h0), np.log(f / h0))
        else:
            # nonlinear: interpolate r = f_nonlinear / f_linear (-> 1 as h0 -> 0) in log h0
            self.linear = theory_cache(self.sigma, self.pore, "linear")
            top = min(float(h_max) if h_max else 0.5 * self.hmax, 0.98 * self.hmax)
            grid = np.geomspace(top / 30.0, top, int(n_grid))
            if theory == "table":
                from .master_table import master_table
                ratio = master_table().ratio(self.sigma, self.pore, grid / self.hmax)
                outside = ~np.isfinite(ratio)
                if outside.any():  # outside the table: the exact solver (fixed-mesh Newton) for those nodes
                    res = force_indentation(self.sigma, 0.0, self.pore, grid[outside], method="mesh")
                    ratio[outside] = np.where(res.success, res.f / self.linear.force(grid[outside]), np.nan)
                    self.messages = tuple(f"outside the master table, {u}: {m}"
                                          for u, m in zip(res.methods_used, res.messages))
                ok = np.isfinite(ratio) & (ratio > 0)
                self.n_failed = int(np.count_nonzero(~ok))
                h0 = np.concatenate([[top * 1e-4], grid[ok]])
                r = np.concatenate([[1.0], ratio[ok]])
            else:
                res = force_indentation(self.sigma, 0.0, self.pore, grid, method=theory)
                f_lin = self.linear.force(grid)
                ok = np.asarray(res.success) & np.isfinite(res.f) & (res.f > 0)
                beyond = ok & ~(np.isfinite(f_lin) & (f_lin > 0))   # above the linear table's top
                ok &= ~beyond
                self.n_failed = int(np.count_nonzero(~ok))
                self.messages = tuple(m if not b else f"h0={g:.6g} above the linear table's top {self.linear.h_hi:.6g}"
                                      for m, o, b, g in zip(res.messages, ok, beyond, grid) if not o)
                h0 = np.concatenate([[top * 1e-4], grid[ok]])
                r = np.concatenate([[1.0], res.f[ok] / f_lin[ok]])
            self.h_lo, self.h_hi = float(h0[0]), float(h0[-1])
            self._g_lo = 0.0
            self._interp = _pchip(np.log(h0), np.log(r))

    @property
    def K0(self) -> float:
        """K̃0 = df̃/dh̃0 at h̃0 -> 0 of the linear theory (solved when first needed: a fit against the
        push rarely evaluates the stiffness before contact)."""
        if self._K0 is None:
            self._K0 = _linear_spring_constant(self.sigma, self.pore)
        return self._K0

    def _linear_nodes(self):
        prob = LinearProblem(self.sigma, 0.0, self.pore)
        h0, f = prob.h0_f_of_logc(_logc_nodes(prob.log_pore))
        # up to just above the nonlinear grids' cap 0.98 h0max (beyond, f̃ diverges: nan, outside the domain)
        ok = np.isfinite(h0) & np.isfinite(f) & (h0 > 0) & (f > 0) & (h0 < LINEAR_TABLE_TOP * self.hmax)
        h0, f = h0[ok], f[ok]
        keep = np.concatenate([[True], np.diff(h0) > 1e-12 * h0[1:]])  # strictly increasing
        return h0[keep], f[keep]

    def _log_g(self, hp):
        """ln(f̃/h̃0) (linear) or ln(f̃_nl/f̃_lin) (nonlinear) at h̃0 > 0; nan beyond the grid."""
        g = np.full(hp.shape, np.nan)
        low = hp <= self.h_lo
        g[low] = self._g_lo
        mid = ~low & (hp <= self.h_hi)
        g[mid] = self._interp(np.log(hp[mid]))
        return g

    def force(self, h0) -> np.ndarray:
        """f̃ at scaled indentations h̃0: 0 for h̃0 <= 0, nan beyond the grid / domain."""
        h0 = np.asarray(h0, dtype=float)
        if h0.ndim == 1 and h0.size and float(h0.min()) > self.h_lo and float(h0.max()) <= self.h_hi:
            # every point inside the interpolated range (the usual case in a fit): no masks, same numbers
            g = self._interp(np.log(h0))
            return h0 * np.exp(g) if self.linear is None else self.linear.force(h0) * np.exp(g)
        out = np.zeros_like(h0)
        pos = h0 > 0
        hp = h0[pos]
        if self.linear is None:
            out[pos] = hp * np.exp(self._log_g(hp))
        else:
            out[pos] = self.linear.force(hp) * np.exp(self._log_g(hp))
        return out

    def stiffness(self, h0) -> np.ndarray:
        """df̃/dh̃0 (by a central difference of :meth:`force`; K̃0 before contact)."""
        return self.force_stiffness(h0, need_force=False)[1]

    def force_stiffness(self, h0, need_force: bool = True):
        """(:meth:`force`, :meth:`stiffness`) at ``h0`` from one evaluation of the interpolant on the
        points and their central-difference neighbours (the force is elementwise, so the numbers are
        those of the separate calls); ``need_force=False``: (None, stiffness)."""
        h0 = np.asarray(h0, dtype=float)
        pos = h0 > 0
        hp = np.clip(h0[pos], None, self.h_hi / 1.002)
        d = 1e-3 * hp
        m = hp.size
        parts = ([h0.reshape(-1)] if need_force else []) + [hp + d, np.clip(hp - d, 1e-300, None)]
        f_all = self.force(np.concatenate(parts))
        off = h0.size if need_force else 0
        out = np.full(h0.shape, self.K0) if not pos.all() else np.empty(h0.shape)
        out[pos] = (f_all[off:off + m] - f_all[off + m:]) / (2 * d)
        return (f_all[:h0.size].reshape(h0.shape) if need_force else None), out

    def push_grid(self, top: float, kc: float):
        """The tabulated push of :func:`_solve_push`: (h̃0 nodes, h̃0 + f̃/k̃c), cached per (top, k̃c)."""
        key = (float(top), float(kc))
        hit = self._push_grids.get(key)
        if hit is None:
            grid = np.concatenate([[0.0], np.geomspace(top * 1e-9, top, 400)])
            hit = (grid, grid + self.force(grid) / kc)
            if len(self._push_grids) < 8:
                self._push_grids[key] = hit
        return hit


_LOGC_NODES: dict = {}
#: the linear table ends at the last node below this fraction of h0max (the nonlinear grids stop at 0.98)
LINEAR_TABLE_TOP = 0.99


def _logc_nodes(log_pore: float) -> np.ndarray:
    """The ln c nodes of the linear theory's table for ln R̃_pore (read-only; the same for every σ̃ of a
    pore, so kept per pore): 30 geometric far below the pore scale, 90 uniform over the last 12, and 12
    with 1 − c/R̃_pore geometric from 0.1 to 1e-3 (used up to LINEAR_TABLE_TOP h0max) (the uniform ones end at c/R̃_pore = 0.87, about
    0.91 of the maximal indentation; without these the table, and every nonlinear grid node above it,
    stopped there, and at σ̃ = 100 its last interval gave forces off by up to 1.8e4×).  Measured error of
    the interpolated linear force against the closed form (σ̃ 0.01–1000, R̃_pore 1.5–4.5): ≤ 1.1e-4 up to
    0.7 h0max, ≤ 5e-3 at 0.8–0.85, up to 2.3e-2 at 0.9 and ≤ 3e-3 at 0.95–0.98 (pchip on ln c nodes
    too coarse where f̃ diverges; nonlinear theories are exact at their own grid nodes, whose ratio
    to this interpolant is what they interpolate)."""
    nodes = _LOGC_NODES.get(log_pore)
    if nodes is None:
        top = log_pore - 1e-6
        far = -np.geomspace(max(12.0 - log_pore, 1.0), 1e8, 30)[::-1]
        near = np.linspace(top - 12.0, top, 90)
        edge = log_pore + np.log1p(-np.geomspace(0.1, 1e-3, 12))
        nodes = np.unique(np.concatenate([far, near, edge]))
        nodes.setflags(write=False)
        if len(_LOGC_NODES) < 256:
            _LOGC_NODES[log_pore] = nodes
    return nodes


_CACHE: "OrderedDict[tuple, ScaledTheory]" = OrderedDict()
_CACHE_SIZE = 512


def theory_cache(sigma: float, pore: float, theory: str, h_max: float | None = None,
                 n_grid: int = 16) -> ScaledTheory:
    """The cached :class:`ScaledTheory` for these exact arguments (LRU of 512)."""
    key = (float(sigma), float(pore), theory, None if theory == "linear" else float(h_max or 0.0), int(n_grid))
    hit = _CACHE.get(key)
    if hit is not None:
        _CACHE.move_to_end(key)
        return hit
    t = ScaledTheory(sigma, pore, theory, h_max=h_max, n_grid=n_grid)
    _CACHE[key] = t
    if len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return t


# ---------------------------------------------------------------- pure SI functions
def force_slope_N(indentation_m, spring_constant_N_per_m, contact_offset_m=0.0, force_offset_N=0.0):
    """Apparent spring constant model: F = K max(h0, 0) + F0 with h0 = x + δ."""
    h0 = np.asarray(indentation_m, dtype=float) + contact_offset_m
    return spring_constant_N_per_m * np.clip(h0, 0.0, None) + force_offset_N


def force_theory_N(indentation_m, tension_N_per_m, bending_rigidity_J, tip_radius_m, pore_radius_m,
                   contact_offset_m=0.0, force_offset_N=0.0, theory="linear", h_max_m=None, n_grid=16):
    """F [N] of the linear or nonlinear theory at indentations x [m] (h0 = x + δ).

    ``h_max_m`` is the top of the nonlinear grid (default: the largest h0 asked
    for, or half the domain); points at or beyond R_pore²/(2R_tip) give nan.
    """
    sc = Scales(tip_radius_m, bending_rigidity_J)
    h0_m = np.asarray(indentation_m, dtype=float) + contact_offset_m
    pore = sc.length(pore_radius_m)
    if h_max_m is None and theory in NONLINEAR_THEORIES:
        inside = h0_m[valid_mask(h0_m, tip_radius_m, pore_radius_m)]
        h_max_m = float(np.max(inside)) if inside.size and np.max(inside) > 0 else None
    h_max = None if h_max_m is None else sc.length(h_max_m)
    t = theory_cache(sc.sigma(tension_N_per_m), pore, theory, h_max, n_grid)
    f = t.force(h0_m / tip_radius_m)
    f = np.where(valid_mask(h0_m, tip_radius_m, pore_radius_m), f, np.nan)
    return f * sc.force_unit_N + force_offset_N


def stiffness_theory_N_per_m(indentation_m, tension_N_per_m, bending_rigidity_J, tip_radius_m, pore_radius_m,
                             contact_offset_m=0.0, theory="linear", h_max_m=None, n_grid=16):
    """dF/dh0 [N/m] of the theory at x + δ (used for the effective-variance weights)."""
    sc = Scales(tip_radius_m, bending_rigidity_J)
    h0_m = np.asarray(indentation_m, dtype=float) + contact_offset_m
    h_max = None if h_max_m is None else sc.length(h_max_m)
    t = theory_cache(sc.sigma(tension_N_per_m), sc.length(pore_radius_m), theory, h_max, n_grid)
    return t.stiffness(h0_m / tip_radius_m) * sc.spring_constant_unit_N_per_m


def apparent_spring_constant_N_per_m(tension_N_per_m, bending_rigidity_J, tip_radius_m, pore_radius_m) -> float:
    """K = dF/dh0 at h0 -> 0 of the linear theory [N/m] (the combination a near-linear curve determines)."""
    sc = Scales(tip_radius_m, bending_rigidity_J)
    return sc.spring_constant_N_per_m(_linear_spring_constant(sc.sigma(tension_N_per_m), sc.length(pore_radius_m)))


def make_lmfit_model(theory: str = "linear", tip_radius_m: float = 20e-9, pore_radius_m: float = 90e-9):
    """An :class:`lmfit.Model` of one curve, parameters in :data:`FIT_UNITS`
    (tension [mN/m], kappa [zJ], offset [nm], f0 [pN]; slope [mN/m] for ``"slope"``),
    independent variable ``x`` = indentation [m], output force [N]."""
    import lmfit

    if theory == "slope":
        def slope_model(x, slope=1.0, offset=0.0, f0=0.0):
            return force_slope_N(x, slope * FIT_UNITS["slope"], offset * FIT_UNITS["offset"], f0 * FIT_UNITS["f0"])
        return lmfit.Model(slope_model, independent_vars=["x"])

    def theory_model(x, tension=1.0, kappa=100.0, offset=0.0, f0=0.0):
        return force_theory_N(x, tension * FIT_UNITS["tension"], kappa * FIT_UNITS["kappa"], tip_radius_m,
                              pore_radius_m, offset * FIT_UNITS["offset"], f0 * FIT_UNITS["f0"], theory=theory)
    return lmfit.Model(theory_model, independent_vars=["x"], nan_policy="raise")


# ---------------------------------------------------------------- against the piezo push (no errors in variables)
def force_slope_at_push_N(push_m, spring_constant_N_per_m, cantilever_N_per_m, contact_offset_m=0.0,
                          force_offset_N=0.0):
    """Apparent spring constant model against the piezo push u: F = K h0 + F0 with h0 (1 + K/k_c) = U,
    U = u + δ - F0/k_c (zero before contact)."""
    K, kc = float(spring_constant_N_per_m), float(cantilever_N_per_m)
    U = np.asarray(push_m, dtype=float) + contact_offset_m - force_offset_N / kc
    return K * np.clip(U, 0.0, None) / (1.0 + K / kc) + force_offset_N


def _solve_push(t: "ScaledTheory", U, kc, top, n_newton: int = 4):
    """Scaled h0 >= 0 with h0 + f(h0)/kc = U (scaled); nan where U lies beyond the theory's grid top ``top``.

    ``n_newton`` Newton steps from the tabulated start; points whose last step still moved h0 by more than
    PUSH_STEP_TOL·max(h0, 1e-12) (near the maximal indentation, where f̃ rises steeply and the table's
    start is poor) get up to PUSH_EXTRA_STEPS more, and those that still move are nan (not a silently
    unconverged number)."""
    h0 = np.zeros_like(U)
    pos = U > 0
    if not pos.any():
        return h0
    grid, g = t.push_grid(top, kc)
    u = U[pos]
    h = np.interp(u, g, grid)
    beyond = u > g[-1]
    for _ in range(n_newton):
        f, k = t.force_stiffness(h)
        h_new = np.clip(h - (h + f / kc - u) / (1.0 + k / kc), 0.0, top)
        step, h = np.abs(h_new - h), h_new
    moving = np.flatnonzero(step > PUSH_STEP_TOL * np.maximum(h, 1e-12))
    for _ in range(PUSH_EXTRA_STEPS if moving.size else 0):
        hm, um = h[moving], u[moving]
        f, k = t.force_stiffness(hm)
        h_new = np.clip(hm - (hm + f / kc - um) / (1.0 + k / kc), 0.0, top)
        h[moving] = h_new
        moving = moving[np.abs(h_new - hm) > PUSH_STEP_TOL * np.maximum(h_new, 1e-12)]
        if not moving.size:
            break
    h[moving] = np.nan
    h[beyond] = np.nan
    h0[pos] = h
    return h0


#: Newton step below which the push solve counts as converged (relative to h0; the stiffness is a central
#: difference, clipped below the table top, so near the top convergence is only linear and the error is of
#: the order of the last step)
PUSH_STEP_TOL = 1e-12
#: extra Newton steps for the points not converged after the first ``n_newton``
PUSH_EXTRA_STEPS = 30


def force_theory_at_push_N(push_m, tension_N_per_m, bending_rigidity_J, tip_radius_m, pore_radius_m,
                           cantilever_N_per_m, contact_offset_m=0.0, force_offset_N=0.0, theory="linear",
                           h_max_m=None, n_grid=16, return_h0=False):
    """F [N] of the linear or nonlinear theory at piezo pushes u [m] for a cantilever k_c [N/m].

    Solves ``h0 + F(h0)/k_c = u + δ - F0/k_c`` (see the module docstring); ``h_max_m`` is the top of the
    nonlinear grid (required for the nonlinear theories).  Points whose h0 would lie beyond the grid or the
    domain give nan.  ``return_h0``: also return h0 [m].
    """
    sc = Scales(tip_radius_m, bending_rigidity_J)
    kc = float(cantilever_N_per_m)
    U = (np.asarray(push_m, dtype=float) + contact_offset_m - force_offset_N / kc) / tip_radius_m
    pore = sc.length(pore_radius_m)
    if h_max_m is None and theory in NONLINEAR_THEORIES:
        raise InputError("force_theory_at_push_N: the nonlinear theories need h_max_m (top of the grid)")
    h_max = None if h_max_m is None else sc.length(h_max_m)
    t = theory_cache(sc.sigma(tension_N_per_m), pore, theory, h_max, n_grid)
    top = min(t.h_hi, 0.5 * pore**2) * (1.0 - 1e-12)
    h0 = _solve_push(t, U, kc / sc.spring_constant_unit_N_per_m, top)
    f = np.where(np.isfinite(h0), t.force(np.nan_to_num(h0)), np.nan)
    h0_m = h0 * tip_radius_m
    f = np.where(valid_mask(np.nan_to_num(h0_m, nan=np.inf), tip_radius_m, pore_radius_m), f, np.nan)
    F = f * sc.force_unit_N + force_offset_N
    return (F, h0_m) if return_h0 else F
