"""Fit strategies: single curve (σ with κ fixed, κ with σ fixed, both, slope only)
and the multi-pore-radius global fit (σ, κ shared; one contact offset per curve).

Scope: least squares with lmfit (``leastsq``) of the models of
:mod:`pipeline.fitting.models` to :class:`pipeline.fitting.data.FitData`.

Abscissa and weights.  The pipeline's indentation x = h_c - h - d carries the
deflection noise δd of the force F = k_c d (errors in variables: a point moves
along the slope -k_c), so a fit of F against x is biased low in σ even with
effective-variance weights (curves of the multi-pore example, κ fixed, 40 seeds:
mean pull -1.0, -0.6, -0.3 for the 60, 90, 150 nm pores at the thermal noise,
-0.95 for 150 nm at 3x the noise; against the push -0.2, -0.1, 0.0 and -0.2,
each ± 0.15: ``benchmarks/single_curve_bias.py``, ``reports/single_curve_bias.md``).  The default abscissa is
therefore the noise-free piezo push u = h_c - h = x + F/k_c
(``abscissa="push"``): the model force at u solves the cantilever–membrane
force balance (:func:`pipeline.fitting.models.force_theory_at_push_N`), the
residual of point i is ``(F_i - M(u_i)) / noise_N`` with the baseline noise, and
the contact offset δ keeps its meaning (h0 = x + δ on noise-free data).
``abscissa="indentation"`` (and data without a spring constant) fits F against
x instead, with the "effective variance" ``s_i = noise_N (1 + K_i/k_c)`` in
contact (K_i = dF/dh0 of the model, held fixed during a minimisation: pass 1
from the data's slope, pass 2 from the pass-1 model) — kept for comparison: its
weights are right to first order, but the noise in the regressor x, correlated with
the force residual, still biases σ (by an amount that grows with the noise).

Baseline error.  The subtracted baseline line was fitted on the far approach and is extrapolated
into the contact region; its error (offset at h_c and tilt, covariance from the baseline fit,
:class:`pipeline.baseline.BaselineRecord`) is common to all points of a curve, which independent
weights cannot express.  Each curve therefore carries nuisance parameters ``boff_i`` (pN) and
``tilt_i`` (pN/nm; the model force gains boff − tilt·u) with that covariance as a Gaussian prior (two
whitened prior residuals) — with a free force offset only the tilt, the offset being the same
constant.  So σ and κ carry the baseline's uncertainty (measured without it on the multi-pore
example's 150 nm curves: pull spread 0.93 with the pipeline's baseline against 0.84 with the true one,
``reports/single_curve_bias.md``).

Covariance.  The noise is measured, so the covariance is *not* scaled by the
reduced chi-square (``scale_covar=False``) unless ``redchi`` is significantly
above one (more than 3 standard deviations of a chi-square/dof), in which case
the standard errors are multiplied by sqrt(redchi) and the message says so.
A fit whose ``redchi`` is far above one (:func:`redchi_check`: above 1 + 10·sqrt(2/dof) and above 3) is not
reported as a result: status ``"poor_fit"`` (success False) with the likely causes in the message.

Parameters are fitted in the prefixed SI units of
:data:`pipeline.fitting.models.FIT_UNITS` (mN/m, zJ, nm, pN) and reported in
base SI.  Everything that went wrong is in ``status``/``message`` of the record
(see :mod:`pipeline.fitting.records`): lmfit not successful, a parameter at its
bound (named), uncertainties that could not be estimated (and why), σ and κ not
separately determined (the determined apparent spring constant is reported).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import time
import warnings

import numpy as np
import lmfit
from scipy import optimize

from nanodrum.linear import linear_spring_constant
from nanodrum.scaling import Scales

from .data import FitData
from .models import _linear_spring_constant  # remembered: the start-value search repeats its bracket ends
from .models import (FIT_UNITS, NONLINEAR_THEORIES, THEORIES, apparent_spring_constant_N_per_m,
                     force_slope_at_push_N, force_slope_N, force_theory_at_push_N, force_theory_N,
                     stiffness_theory_N_per_m)
from .records import FitRecord, correlation_matrix, correlations

__all__ = ["fit_curves", "fit_processed", "fit_tension", "fit_kappa", "fit_both", "fit_slope", "fit_multi_pore",
           "FitContext", "grid_top_m", "initial_tension", "DEFAULT_BOUNDS", "DEGENERACY_CORRELATION", "ABSCISSAE",
           "redchi_check", "poor_fit_redchi", "POOR_FIT_SD", "POOR_FIT_REDCHI_MIN", "REDCHI_SCALE_SD"]

#: bounds in fit units (mN/m, zJ): σ in [0, 1000] mN/m, κ in [1, 1e5] zJ
DEFAULT_BOUNDS = {"tension": (0.0, 1000.0), "kappa": (1.0, 1e5)}
#: |corr(σ, κ)| above which σ and κ count as not separately determined
DEGENERACY_CORRELATION = 0.98
_PENALTY = 1e3  # residual of a point outside the theory's domain
_SI_NAME = {"tension": "tension_N_per_m", "kappa": "bending_rigidity_J"}
#: the standard errors are scaled by sqrt(redchi) above 1 + REDCHI_SCALE_SD·sqrt(2/dof)
REDCHI_SCALE_SD = 3.0
#: a fit is "poor_fit" when redchi > 1 + POOR_FIT_SD·sqrt(2/dof) and redchi > POOR_FIT_REDCHI_MIN (see redchi_check)
POOR_FIT_SD = 10.0
POOR_FIT_REDCHI_MIN = 3.0
#: what the model force is a function of: the piezo push (default) or the measured indentation
ABSCISSAE = ("push", "indentation")


def poor_fit_redchi(dof: int) -> float:
    """The redchi above which a fit is "poor_fit" (:func:`redchi_check`): max(1 + POOR_FIT_SD·sqrt(2/dof),
    POOR_FIT_REDCHI_MIN)."""
    return max(1.0 + POOR_FIT_SD * math.sqrt(2.0 / max(int(dof), 1)), POOR_FIT_REDCHI_MIN)


def redchi_check(redchi: float, dof: int) -> tuple:
    """The reduced chi-square's verdict, shared by every fit's record: (stderr scale, message or None, poor).

    The weights are 1/noise with the noise measured on the baseline, so redchi ≈ 1 for an adequate model at
    its minimum; its spread is sqrt(2/dof) from the data's noise, plus the noise estimate's own error.
    * scale: sqrt(redchi) when redchi > 1 + REDCHI_SCALE_SD·sqrt(2/dof) (the stderrs are scaled), else 1.
    * poor: redchi > 1 + POOR_FIT_SD·sqrt(2/dof) AND redchi > POOR_FIT_REDCHI_MIN.  The first part is 10
      standard deviations of the chi-square law (never reached by noise at the right minimum of an adequate
      model); the second is the margin for the noise estimate's error, which no dof shrinks: the baseline's
      noise comes from a few hundred points (relative sd of noise² ~ sqrt(2/n_baseline) ≈ 0.1) and from a
      region that can be coloured or slightly inside the contact (measured: 7.7 pN against the true 9.1 pN
      on the large-pore adhesive case, redchi × 1.4), so a redchi up to ~2 can be the noise estimate, not the
      fit; above 3 the noise would have to be underestimated by more than sqrt(3) = 1.73×, which is itself a
      failure to report.  Such a fit's numbers are not a result: a wrong local minimum, or the model or the
      noise inadequate — the record's status says "poor_fit" and its success is False.
    """
    dof = max(int(dof), 1)
    sd = math.sqrt(2.0 / dof)
    redchi = float(redchi)
    if not math.isfinite(redchi):  # no degrees of freedom left: nothing to judge
        return 1.0, f"redchi={redchi} is not finite (dof={dof})", False
    if not redchi > 1.0 + REDCHI_SCALE_SD * sd:
        return 1.0, None, False
    limit = poor_fit_redchi(dof)
    poor = redchi > limit
    if poor:
        msg = (f"poor fit: redchi={redchi:.3g} is far above 1 (limit max(1 + {POOR_FIT_SD:g}·sqrt(2/dof), "
               f"{POOR_FIT_REDCHI_MIN:g}) = {limit:.3g}, dof={dof}): the "
               f"fit ended in a wrong (local) minimum, or the model or the noise estimate is inadequate; its "
               f"numbers are not a result (stderr scaled by sqrt(redchi))")
    else:
        msg = (f"redchi={redchi:.3g} is significantly above 1 (model or noise inadequate); "
               f"stderr scaled by sqrt(redchi)")
    return math.sqrt(redchi), msg, poor


@dataclass
class FitContext:
    """Everything needed to re-run the residual (for profiles and Monte Carlo)."""

    datas: list
    theory: str
    params: lmfit.Parameters
    fit_force_offset: bool
    n_grid: int
    h_max_m: list
    max_nfev: int | None = None
    stiffness: list | None = None   # per-curve local dF/dh0 used in the weights (fixed during a pass)
    abscissa: str = "push"          # "push" (piezo push u = x + F/k_c) or "indentation" (x, effective variance)
    # the last theory force of each curve and the arguments it was computed for: a finite-difference
    # step in a parameter the theory force does not depend on (the baseline nuisances) reuses it
    _last_force: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    # per curve: the Cholesky factor of the baseline covariance (constant during a fit)
    _prior_factor: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def push(self) -> bool:
        return self.abscissa == "push"

    def model(self, i: int, v: dict, theory: str | None = None) -> np.ndarray:
        """Model force [N] on the points of curve ``i`` for parameter values ``v`` (fit units)."""
        d = self.datas[i]
        theory = theory or self.theory
        off = v[f"offset_{i}"] * FIT_UNITS["offset"]
        f0 = v.get(f"f0_{i}", 0.0) * FIT_UNITS["f0"]
        kc = d.spring_constant_N_per_m
        if theory == "slope":
            K = v["slope"] * FIT_UNITS["slope"]
            if self.push:
                return force_slope_at_push_N(d.piezo_push_m, K, kc, off, f0) + self.tilt_force(i, v)
            return force_slope_N(d.indentation_m, K, off, f0) + self.tilt_force(i, v)
        s, k = v["tension"] * FIT_UNITS["tension"], v["kappa"] * FIT_UNITS["kappa"]
        x = d.piezo_push_m if self.push else d.indentation_m
        args = (s, k, d.tip_radius_m, d.pore_radius_m, kc, off, f0, theory, self.h_max_m[i], self.n_grid, self.push)
        last = self._last_force.get(i)
        if last is not None and last[0] is d and last[1] is x and last[2] == args:
            return last[3] + self.tilt_force(i, v)
        if self.push:
            F = force_theory_at_push_N(x, s, k, d.tip_radius_m, d.pore_radius_m, kc, off, f0,
                                       theory=theory, h_max_m=self.h_max_m[i], n_grid=self.n_grid)
        else:
            F = force_theory_N(x, s, k, d.tip_radius_m, d.pore_radius_m, off, f0,
                               theory=theory, h_max_m=self.h_max_m[i], n_grid=self.n_grid)
        F.setflags(write=False)
        self._last_force[i] = (d, x, args, F)
        return F + self.tilt_force(i, v)

    def tilt_force(self, i: int, v: dict) -> np.ndarray | float:
        """The baseline-error nuisances' force on curve ``i``: b₀ − t·u [N] (u the push, or the indentation
        without a spring constant; b₀ only without a free force offset, which is the same constant)."""
        t = v.get(f"tilt_{i}")
        if t is None:
            return 0.0
        d = self.datas[i]
        lever = d.piezo_push_m if d.spring_constant_N_per_m else d.indentation_m
        return v.get(f"boff_{i}", 0.0) * FIT_UNITS["f0"] - t * FIT_UNITS["tilt"] * lever

    def baseline_priors(self, v: dict) -> list:
        """Whitened prior residuals of the baseline-error nuisances (their covariance is the baseline
        fit's: see FitData.baseline_covariance)."""
        out = []
        for i, d in enumerate(self.datas):
            if f"tilt_{i}" not in v:
                continue
            va, cab, vb = d.baseline_covariance
            t = v[f"tilt_{i}"] * FIT_UNITS["tilt"]
            if f"boff_{i}" not in v:
                out.append(np.array([t / math.sqrt(vb)]))
                continue
            cached = self._prior_factor.get(i)
            if cached is None or cached[0] != (va, cab, vb):
                cached = ((va, cab, vb), np.linalg.cholesky(np.array([[va, cab], [cab, vb]])))
                self._prior_factor[i] = cached
            out.append(np.linalg.solve(cached[1], np.array([v[f"boff_{i}"] * FIT_UNITS["f0"], t])))
        return out

    def sigma(self, i: int, v: dict) -> np.ndarray:
        """Per-point noise [N] of curve ``i`` (the effective variance only for ``abscissa="indentation"``)."""
        d = self.datas[i]
        if self.push:
            return np.full(d.n_points, d.noise_N)
        if self.stiffness is None:
            self.set_weights()
        h0 = d.indentation_m + v[f"offset_{i}"] * FIT_UNITS["offset"]
        Kloc = np.where(h0 > 0, self.stiffness[i], 0.0)
        kc = d.spring_constant_N_per_m
        return d.noise_N * (1.0 + (np.nan_to_num(Kloc) / kc if kc else 0.0))

    def set_weights(self, p=None):
        """Fix the effective-variance stiffness: from ``p`` (a previous pass) or the data's slope."""
        self.stiffness = []
        for i, d in enumerate(self.datas):
            if p is None:
                self.stiffness.append(np.full(d.n_points, _slope_guess(d)))
                continue
            v = p.valuesdict()
            off = v[f"offset_{i}"] * FIT_UNITS["offset"]
            if self.theory == "slope":
                self.stiffness.append(np.full(d.n_points, v["slope"] * FIT_UNITS["slope"]))
            else:
                self.stiffness.append(np.nan_to_num(stiffness_theory_N_per_m(
                    d.indentation_m, v["tension"] * FIT_UNITS["tension"], v["kappa"] * FIT_UNITS["kappa"],
                    d.tip_radius_m, d.pore_radius_m, off, theory=self.theory, h_max_m=self.h_max_m[i],
                    n_grid=self.n_grid)))

    def residual(self, p) -> np.ndarray:
        out = []
        self.n_outside = 0
        v = p.valuesdict()
        for i, d in enumerate(self.datas):
            r = (d.force_N - self.model(i, v)) / self.sigma(i, v)
            bad = ~np.isfinite(r)
            self.n_outside += int(np.count_nonzero(bad))
            out.append(np.where(bad, _PENALTY, r))
        out.extend(self.baseline_priors(v))
        return np.concatenate(out)

    def minimize(self, params=None, max_nfev=None):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return lmfit.minimize(self.residual, params or self.params, method="leastsq", scale_covar=False,
                                  max_nfev=max_nfev if max_nfev is not None else self.max_nfev)


def initial_tension(K_N_per_m: float, kappa_J: float, tip_radius_m: float, pore_radius_m: float) -> float:
    """σ [N/m] whose small-indentation linear spring constant equals K (0 if K is below the σ = 0 value)."""
    sc = Scales(tip_radius_m, kappa_J)
    target = sc.spring_constant(K_N_per_m)
    pore = sc.length(pore_radius_m)
    k_zero = _linear_spring_constant(0.0, pore)
    if not target > k_zero:
        return 0.0
    fun = lambda ls: _linear_spring_constant(math.exp(ls), pore) - target
    lo, hi = -12.0, 2.0
    while fun(hi) < 0 and hi < 40:
        hi += 4.0
    if fun(hi) < 0:
        return sc.tension_N_per_m(math.exp(hi))
    return sc.tension_N_per_m(math.exp(optimize.brentq(fun, lo, hi, xtol=1e-6)))


def initial_kappa(K_N_per_m: float, tension_N_per_m: float, tip_radius_m: float, pore_radius_m: float) -> float:
    """κ [J] whose small-indentation spring constant equals K at the given σ (bisection in ln κ)."""
    f = lambda lk: apparent_spring_constant_N_per_m(tension_N_per_m, math.exp(lk), tip_radius_m,
                                                    pore_radius_m) - K_N_per_m
    lo, hi = math.log(1e-21), math.log(1e-16)
    if f(lo) > 0:
        return math.exp(lo)
    if f(hi) < 0:
        return math.exp(hi)
    return math.exp(optimize.brentq(f, lo, hi, xtol=1e-6))


def _slope_guess(d: FitData) -> float:
    """Least-squares slope through the origin of the contact points (N/m), robust lower limit."""
    x, f = d.indentation_m, d.force_N
    c = x > 0
    if np.count_nonzero(c) < 2:
        return 1e-3
    k = float(np.sum(x[c] * f[c]) / np.sum(x[c] ** 2))
    return k if k > 0 else 1e-3


def _offset_bound_nm(d: FitData) -> float:
    x_top = float(np.max(d.indentation_m)) if d.n_points else 0.0
    pre = float(d.info.get("pre_contact_m", 0.0))
    return max(5.0 * d.contact_uncertainty_m, 0.2 * max(x_top, 0.0), pre, 2e-9) / FIT_UNITS["offset"]


def _grid_margin_m(d: FitData) -> float:
    """Room [m] above the largest indentation that the tight grid keeps for the contact offset (the offset
    bound without the pre-contact window): 5 contact uncertainties, 20 % of the indentation, at least 2 nm."""
    x_top = float(np.max(d.indentation_m)) if d.n_points else 0.0
    return max(5.0 * d.contact_uncertainty_m, 0.2 * max(x_top, 0.0), 2e-9)


def grid_top_m(d: FitData, push: bool, loose: bool = False) -> float:
    """Top [m] of the nonlinear theory's h0 grid for curve ``d``.

    Against the indentation: the largest indentation plus the contact-offset bound.  Against the push the
    model's h0 at push u solves h0 = u + δ − F(h0)/k_c, so h0 ≤ u + δ: ``loose`` is that bound (largest push
    plus the offset bound, which includes the pre-contact window), which lets a trial model lose all of its
    force and the offset go anywhere it may.  The default (tight) top is the largest indentation plus twice
    :func:`_grid_margin_m`.  On a deep curve with a soft cantilever the push exceeds the indentation by F/k_c
    (up to ~0.6 of the maximal indentation on the multi-pore recovery curves), far beyond where the solution
    lies, and the loose top puts grid nodes next to the maximal indentation (slow exact solves; outside the
    master table).  Trial models beyond the top get the out-of-domain penalty, so a fit with the tight top is
    accepted only when its solution stays well inside it (fitted offset below one margin, no point outside);
    otherwise it is refitted with the loose top (:func:`fit_curves`)."""
    ob = _offset_bound_nm(d) * FIT_UNITS["offset"]
    x_top = float(np.max(d.indentation_m))
    if not push:
        return x_top + ob
    u_top = float(np.max(d.piezo_push_m))
    if loose:
        return u_top + ob
    return min(u_top + ob, x_top + 2.0 * _grid_margin_m(d))


def _inside_tight_grid(ctx, res) -> bool:
    """The solution of a fit with the tight grid stays well inside it (see :func:`grid_top_m`)."""
    if ctx.n_outside:
        return False
    v = res.params.valuesdict()
    return all(v[f"offset_{i}"] * FIT_UNITS["offset"] < _grid_margin_m(d) for i, d in enumerate(ctx.datas))


def _build(datas, theory, free, tension, kappa, fit_force_offset, bounds, n_grid, max_nfev, abscissa="push",
           baseline_tilt=True, loose_grid=False):
    if theory not in THEORIES:
        raise ValueError(f"theory: expected one of {THEORIES}, got {theory!r}")
    if abscissa not in ABSCISSAE:
        raise ValueError(f"abscissa: expected one of {ABSCISSAE}, got {abscissa!r}")
    if abscissa == "push" and any(not d.spring_constant_N_per_m for d in datas):
        abscissa = "indentation"      # no spring constant: the push is unknown
    bounds = {**DEFAULT_BOUNDS, **(bounds or {})}
    p = lmfit.Parameters()
    h_max = []
    for i, d in enumerate(datas):
        ob = _offset_bound_nm(d)
        p.add(f"offset_{i}", value=0.0, min=-ob, max=ob)
        if fit_force_offset:
            p.add(f"f0_{i}", value=0.0)
        if baseline_tilt and d.baseline_covariance is not None:
            # the subtracted line's error (offset at h_c and tilt) with the baseline fit's covariance as a
            # Gaussian prior, so that the baseline's uncertainty reaches σ and κ; with a free force offset
            # only the tilt (the offset is the same constant)
            p.add(f"tilt_{i}", value=0.0)
            if not fit_force_offset:
                p.add(f"boff_{i}", value=0.0)
        h_max.append(grid_top_m(d, abscissa == "push", loose_grid) if theory in NONLINEAR_THEORIES else None)
    if theory == "slope":
        if len(datas) != 1:
            raise ValueError("the slope model is for one curve")
        p.add("slope", value=_slope_guess(datas[0]) / FIT_UNITS["slope"], min=0.0)
    else:
        ref = max(datas, key=lambda d: d.pore_radius_m / d.tip_radius_m)  # the most tension-dominated
        K = _slope_guess(ref)
        k0 = kappa if kappa is not None else 1e-19
        s0 = tension if tension is not None else initial_tension(K, k0, ref.tip_radius_m, ref.pore_radius_m)
        if "kappa" in free and "tension" not in free:
            k0 = initial_kappa(K, s0, ref.tip_radius_m, ref.pore_radius_m)
        lo, hi = bounds["tension"]
        s_init = min(max(s0 / FIT_UNITS["tension"], lo + 1e-3 * (1.0 + abs(lo))), 0.5 * hi)
        p.add("tension", value=s_init if "tension" in free else s0 / FIT_UNITS["tension"], min=lo, max=hi,
              vary="tension" in free)
        lo, hi = bounds["kappa"]
        k_init = min(max(k0 / FIT_UNITS["kappa"], lo * 1.01), 0.99 * hi)
        p.add("kappa", value=k_init if "kappa" in free else k0 / FIT_UNITS["kappa"], min=lo, max=hi,
              vary="kappa" in free)
    return FitContext(list(datas), theory, p, fit_force_offset, n_grid, h_max, max_nfev, abscissa=abscissa)


def _at_bound(par) -> bool:
    if not par.vary:
        return False
    span = max(abs(par.value), 1.0)
    return any(np.isfinite(b) and abs(par.value - b) <= 1e-6 * span for b in (par.min, par.max))


def _record_from_result(ctx: FitContext, res, strategy: str, t0: float) -> FitRecord:
    datas = ctx.datas
    rec = FitRecord(strategy=strategy, model=ctx.theory, n_curves=len(datas),
                    curve_ids=[d.curve_id for d in datas], n_points=sum(d.n_points for d in datas),
                    n_free=int(res.nvarys),
                    nfev=int(res.nfev), settings={"fit_force_offset": ctx.fit_force_offset, "n_grid": ctx.n_grid,
                                                  "max_nfev": ctx.max_nfev, "abscissa": ctx.abscissa,
                                                  "baseline_error": "nuisance with the baseline fit's covariance"
                                                  if any(n.startswith("tilt_") for n in ctx.params)
                                                  else "not carried (no baseline covariance)",
                                                  "n_prior_residuals": int(res.ndata) - sum(d.n_points for d in datas)})
    p = res.params
    problems, status = [], "ok"
    rec.chisqr, rec.redchi = float(res.chisqr), float(res.redchi)
    rec.aic, rec.bic = float(res.aic), float(res.bic)
    # covariance quality / redchi scaling
    scale, redchi_msg, poor = redchi_check(res.redchi, res.nfree)
    if redchi_msg:
        problems.append(redchi_msg)

    def err(name):
        e = p[name].stderr
        return None if e is None or not np.isfinite(e) else float(e) * scale

    if ctx.theory == "slope":
        rec.apparent_spring_constant_N_per_m = p["slope"].value * FIT_UNITS["slope"]
        e = err("slope")
        rec.apparent_spring_constant_N_per_m_stderr = None if e is None else e * FIT_UNITS["slope"]
        rec.tension_N_per_m = rec.bending_rigidity_J = None
        rec.determined = "apparent_spring_constant"
    else:
        for short in ("tension", "kappa"):
            name = _SI_NAME[short]
            setattr(rec, name, p[short].value * FIT_UNITS[short])
            fixed = not p[short].vary
            setattr(rec, name + "_fixed", fixed)
            e = err(short)
            setattr(rec, name + "_stderr", None if (fixed or e is None) else e * FIT_UNITS[short])
        rec.determined = ", ".join(_SI_NAME[n] for n in ("tension", "kappa") if p[n].vary)
    # nuisance parameters
    for i, d in enumerate(datas):
        nu = {"contact_offset_m": p[f"offset_{i}"].value * FIT_UNITS["offset"],
              "contact_offset_m_stderr": None if err(f"offset_{i}") is None else err(f"offset_{i}") * FIT_UNITS["offset"]}
        if ctx.fit_force_offset:
            nu["force_offset_N"] = p[f"f0_{i}"].value * FIT_UNITS["f0"]
            nu["force_offset_N_stderr"] = None if err(f"f0_{i}") is None else err(f"f0_{i}") * FIT_UNITS["f0"]
        for name, unit, key in ((f"tilt_{i}", "tilt", "baseline_tilt_N_per_m"), (f"boff_{i}", "f0", "baseline_offset_N")):
            if name in p:
                nu[key] = p[name].value * FIT_UNITS[unit]
                nu[key + "_stderr"] = None if err(name) is None else err(name) * FIT_UNITS[unit]
        if ctx.theory != "slope":
            nu["apparent_spring_constant_N_per_m"] = apparent_spring_constant_N_per_m(
                rec.tension_N_per_m, rec.bending_rigidity_J, d.tip_radius_m, d.pore_radius_m)
        rec.nuisance[d.curve_id] = nu
    # correlations (fit-parameter names)
    if res.covar is not None:
        rec.correlations = correlations(res)
        corr = correlation_matrix(res)[1]
        with np.errstate(divide="ignore", invalid="ignore"):
            try:
                rec.covariance_condition = float(np.linalg.cond(corr))
            except np.linalg.LinAlgError:
                rec.covariance_condition = math.inf
    # failures, in order of severity
    if not res.success:
        status = "not_converged"
        problems.insert(0, f"lmfit did not succeed: {res.message} (nfev={res.nfev})")
    if getattr(ctx, "n_outside", 0):
        status = "failed" if status == "ok" else status
        problems.append(f"{ctx.n_outside} points outside the theory's domain at the solution")
    rec.at_bound = [n for n in p if _at_bound(p[n])]
    if rec.at_bound:
        status = "at_bound" if status == "ok" else status
        problems.append("parameter(s) at a bound: " + ", ".join(
            f"{n}={p[n].value:.6g} (bounds [{p[n].min:.6g}, {p[n].max:.6g}], fit units)" for n in rec.at_bound))
    if not res.errorbars:
        why = []
        if rec.at_bound:
            why.append("at bound")
        at_init = [n for n in p if p[n].vary and p[n].init_value is not None and p[n].value == p[n].init_value]
        if at_init:
            why.append("at initial value: " + ", ".join(at_init))
        if res.covar is None and not why:
            why.append("singular covariance")
        status = "no_uncertainty" if status == "ok" else status
        problems.append("uncertainties could not be estimated (" + "; ".join(why or ["unknown"]) + ")")
    # degeneracy of sigma and kappa
    if ctx.theory != "slope" and p["tension"].vary and p["kappa"].vary:
        rho = rec.correlations.get("tension:kappa") or rec.correlations.get("kappa:tension")
        rel = [getattr(rec, n + "_stderr") / abs(getattr(rec, n)) if getattr(rec, n + "_stderr") and getattr(rec, n)
               else math.inf for n in ("tension_N_per_m", "bending_rigidity_J")]
        if res.covar is None or rho is None or abs(rho) > DEGENERACY_CORRELATION or max(rel) > 1.0:
            if status in ("ok", "no_uncertainty"):
                status = "degenerate"
            rtxt = "n/a" if rho is None else f"{rho:.4f}"
            problems.append(f"tension and bending rigidity are not separately determined (corr={rtxt}, relative "
                            f"stderr {rel[0]:.3g} and {rel[1]:.3g}); only the apparent spring constant is")
            rec.determined = "apparent_spring_constant"
    if ctx.theory != "slope" and len(datas) == 1:
        _apparent_K(ctx, res, rec, scale)
        if rec.determined == "apparent_spring_constant":
            # along the degenerate valley the propagated K is not reliable: fit the slope model
            sl = fit_curves([datas[0]], "slope", (), strategy="single:slope", max_nfev=ctx.max_nfev,
                            abscissa=ctx.abscissa)
            rec.apparent_spring_constant_N_per_m = sl.apparent_spring_constant_N_per_m
            rec.apparent_spring_constant_N_per_m_stderr = sl.apparent_spring_constant_N_per_m_stderr
            problems.append(f"apparent spring constant K = {sl.apparent_spring_constant_N_per_m:.6g} N/m from the "
                            f"slope model (status {sl.status})")
    if poor and status in ("ok", "no_uncertainty", "degenerate"):
        status = "poor_fit"
        problems.append("tried: one least-squares run (two with refitted weights, a third with the loose grid top "
                        "when needed) from the start values of the data's slope; no restarts")
    rec.status = status
    rec.success = status == "ok"
    rec.message = "; ".join(problems) if problems else "ok"
    rec.elapsed_s = time.perf_counter() - t0
    return rec


def _apparent_K(ctx, res, rec, scale):
    """K = dF/dh0 (h0 -> 0) with its stderr propagated through the covariance of (σ, κ)."""
    d = ctx.datas[0]
    p = res.params
    s, k = p["tension"].value, p["kappa"].value
    Kf = lambda s_, k_: apparent_spring_constant_N_per_m(max(s_, 0.0) * FIT_UNITS["tension"],
                                                         k_ * FIT_UNITS["kappa"], d.tip_radius_m, d.pore_radius_m)
    K = Kf(s, k)
    rec.apparent_spring_constant_N_per_m = K
    names = [n for n in ("tension", "kappa") if p[n].vary]
    if res.covar is None or not names:
        return
    g = []
    for n in names:
        h = 1e-5 * max(abs(p[n].value), 1e-3)
        up = {"tension": s, "kappa": k}
        dn = dict(up)
        up[n] += h
        dn[n] = max(dn[n] - h, 0.0)
        g.append((Kf(up["tension"], up["kappa"]) - Kf(dn["tension"], dn["kappa"])) / (up[n] - dn[n]))
    idx = [res.var_names.index(n) for n in names]
    C = np.asarray(res.covar)[np.ix_(idx, idx)]
    var = float(np.array(g) @ C @ np.array(g))
    rec.apparent_spring_constant_N_per_m_stderr = math.sqrt(max(var, 0.0)) * scale


def _failed_record(strategy: str, theory: str, datas, what: str, exc: Exception) -> FitRecord:
    """The record of a fit whose theory raised inside the minimiser (reported, not hidden)."""
    return FitRecord(strategy=strategy, model=theory, status="failed", n_curves=len(datas),
                     curve_ids=[d.curve_id for d in datas], message=f"{what} raised {type(exc).__name__}: {exc}")


def fit_curves(datas, theory: str = "linear", free=("tension",), tension_N_per_m: float | None = None,
               bending_rigidity_J: float | None = None, fit_force_offset: bool = False, strategy: str | None = None,
               max_nfev: int | None = None, n_grid: int = 12, bounds: dict | None = None, profile: str = "auto",
               return_context: bool = False, abscissa: str = "push"):
    """The general fit: one or several curves sharing σ and κ (those in ``free`` vary).

    Returns a :class:`FitRecord` (and the :class:`FitContext` and lmfit result
    with ``return_context``).  ``abscissa``: ``"push"`` (default; the model against the
    noise-free piezo push) or ``"indentation"`` (against the noisy indentation with
    effective-variance weights; see the module docstring).  ``profile``: ``"auto"`` computes profile-likelihood
    intervals of the free σ/κ when the covariance is not trustworthy (missing,
    relative stderr > 30 %, or at a bound), ``"always"`` or ``"never"``.
    """
    t0 = time.perf_counter()
    datas = [datas] if isinstance(datas, FitData) else list(datas)
    strategy = strategy or ("multi_pore" if len(datas) > 1 else "single:" + "+".join(free))
    bad = [d for d in datas if d.n_points < 5 or np.count_nonzero(d.indentation_m > 0) < 3]
    if bad:
        rec = FitRecord(strategy=strategy, model=theory, status="no_contact", n_curves=len(datas),
                        curve_ids=[d.curve_id for d in datas],
                        message="curve(s) without enough contact points to fit: " + ", ".join(
                            f"{d.curve_id} ({np.count_nonzero(d.indentation_m > 0)} contact points)" for d in bad))
        return (rec, None, None) if return_context else rec
    ctx = _build(datas, theory, free, tension_N_per_m, bending_rigidity_J, fit_force_offset, bounds, n_grid, max_nfev,
                 abscissa)
    try:
        if not ctx.push:
            ctx.set_weights()             # pass 1: weights from the data's slope
        res = ctx.minimize()
        if res.success and not ctx.push:  # pass 2: weights from the pass-1 model, refit from there
            ctx.set_weights(res.params)
            res2 = ctx.minimize(res.params)
            res2.nfev += res.nfev
            res = res2
    except Exception as exc:  # the theory failed inside the fit: report, do not hide
        rec = _failed_record(strategy, theory, datas, "fit", exc)
        return (rec, ctx, None) if return_context else rec
    ctx.residual(res.params)  # domain count at the solution
    grid = "tight"
    if ctx.push and theory in NONLINEAR_THEORIES and not _inside_tight_grid(ctx, res):
        # the solution is near or beyond the tight grid top: refit with the loose top (h0 <= push + offset)
        try:
            ctx2 = _build(datas, theory, free, tension_N_per_m, bending_rigidity_J, fit_force_offset, bounds,
                          n_grid, max_nfev, abscissa, loose_grid=True)
            res2 = ctx2.minimize(res.params)
        except Exception as exc:
            rec = _failed_record(strategy, theory, datas, "refit with the loose grid top", exc)
            return (rec, ctx, None) if return_context else rec
        res2.nfev += res.nfev
        ctx, res, grid = ctx2, res2, "loose (refit: the solution reached the tight top)"
        ctx.residual(res.params)
    rec = _record_from_result(ctx, res, strategy, t0)
    if ctx.push and theory in NONLINEAR_THEORIES:
        rec.settings["grid_top"] = grid
    if theory != "slope" and profile != "never":
        from .uncertainty import profile_intervals
        need = []
        for short in ("tension", "kappa"):
            if not res.params[short].vary:
                continue
            name = _SI_NAME[short]
            e, v = getattr(rec, name + "_stderr"), getattr(rec, name)
            if profile == "always" or e is None or (v and e / abs(v) > 0.3) or short in rec.at_bound:
                need.append(short)
        if need and rec.status not in ("not_converged", "failed"):
            profile_intervals(ctx, res, rec, need)
        rec.elapsed_s = time.perf_counter() - t0
    return (rec, ctx, res) if return_context else rec


def fit_tension(data: FitData, bending_rigidity_J: float, theory: str = "linear", **kw) -> FitRecord:
    """σ of one curve with κ fixed (the paper's experiment)."""
    return fit_curves([data], theory, ("tension",), bending_rigidity_J=bending_rigidity_J,
                      strategy="single:tension", **kw)


def fit_kappa(data: FitData, tension_N_per_m: float, theory: str = "linear", **kw) -> FitRecord:
    """κ of one curve with σ fixed."""
    return fit_curves([data], theory, ("kappa",), tension_N_per_m=tension_N_per_m, strategy="single:kappa", **kw)


def fit_both(data: FitData, theory: str = "linear", **kw) -> FitRecord:
    """σ and κ of one curve (usually degenerate for a near-linear curve: see the record's status)."""
    return fit_curves([data], theory, ("tension", "kappa"), strategy="single:tension+kappa", **kw)


def fit_slope(data: FitData, **kw) -> FitRecord:
    """Apparent spring constant K = dF/dh0 of one curve (F = K h0 + nuisance)."""
    return fit_curves([data], "slope", (), strategy="single:slope", **kw)


def fit_multi_pore(datas, theory: str = "linear", **kw) -> FitRecord:
    """One global fit of curves from pores of different radii (tips may differ): σ and κ shared."""
    return fit_curves(list(datas), theory, ("tension", "kappa"), strategy="multi_pore", **kw)


def fit_processed(processed, strategy: str = "tension", theory: str = "linear", data_kw: dict | None = None,
                  **kw) -> FitRecord:
    """Fit processed curve(s) directly; a curve without contact gives a record with ``status="no_contact"``.

    ``strategy``: ``"tension"`` (needs ``bending_rigidity_J``), ``"kappa"`` (needs
    ``tension_N_per_m``), ``"both"``, ``"slope"``, ``"multi_pore"``.
    """
    from .data import NoContactError, fit_data_from_processed

    pcs = processed if isinstance(processed, (list, tuple)) else [processed]
    datas, missing = [], []
    for pc in pcs:
        try:
            datas.append(fit_data_from_processed(pc, **(data_kw or {})))
        except NoContactError as exc:
            missing.append((pc.curve.label, str(exc)))
    if missing:
        return FitRecord(strategy=strategy if strategy == "multi_pore" else "single:" + strategy, model=theory,
                         status="no_contact", n_curves=len(pcs), curve_ids=[pc.curve.label for pc in pcs],
                         message="; ".join(m for _, m in missing) + " — the curve does not indent the membrane")
    if strategy == "tension":
        return fit_tension(datas[0], kw.pop("bending_rigidity_J"), theory, **kw)
    if strategy == "kappa":
        return fit_kappa(datas[0], kw.pop("tension_N_per_m"), theory, **kw)
    if strategy == "both":
        return fit_both(datas[0], theory, **kw)
    if strategy == "slope":
        return fit_slope(datas[0], **kw)
    if strategy == "multi_pore":
        return fit_multi_pore(datas, theory, **kw)
    raise ValueError(f"unknown strategy {strategy!r}")
