"""Uncertainties beyond the fit covariance.

* :func:`profile_intervals` — profile-likelihood intervals of σ and/or κ: the
  parameter is fixed on trial values, all others refitted, and the interval
  ends are where chi² rises by ``chi2.ppf(level, 1)`` (3.84 for 95 %) above the
  minimum (Brent root search; an end that is not reached before the bound is
  reported as the bound and the record says so).
* :func:`systematic_mc` — systematic uncertainty from the calibration: seeded
  Monte Carlo over the relative (Gaussian) uncertainties of the spring constant,
  the tip radius and the pore radius; each draw is refitted and the standard
  deviation of the results is reported as ``<name>_sys_stderr``, separately from
  the statistical ``_stderr``.  Works on :class:`pipeline.fitting.data.FitData`
  (indentation fits) and on :class:`pipeline.fitting.adhesive.AdhesiveData`
  (adhesive tip, approach and retraction against piezo height).

  What a spring-constant error does: the instrument measures the piezo height h
  and the deflection d = V·s (the sensitivity s is calibrated separately); the
  force is F = k_c·d.  A spring constant k_c·f instead of k_c therefore leaves h,
  d and the indentation h_c − h − d unchanged and multiplies every force, the
  baseline noise, the force offsets and the baseline line's error by f (its
  covariance by f²; the reference height stays).  The draw is the same data set
  with forces, noise, k_c and the baseline covariance scaled, the heights kept
  (FitData: indentation and push kept).  Consequence, exact: the model's energy
  is κ·g(σR²/κ, wR²/κ, lengths/R, k_cR²/κ), so forces ×f with every length fixed
  is the same curve with (σ, κ, w) → f·(σ, κ, w); with κ free the draw gives
  f times the nominal σ, κ, w (to the optimizer's tolerance).  With κ fixed at κ₀ the draw's result is
  f times the fit of the nominal data with κ fixed at κ₀/f — at moderate
  tension and adhesion not simply f·σ (a smaller κ̃ is a larger w̃ = wR²/κ, i.e. a
  larger adhesive contact, which stiffens the curve by itself; measured on the
  test curve σ̃ ≈ 1, w̃ ≈ 3.4: k_c +10 % gives σ −19 %, w −4 %, see
  tests/fitting/test_systematic_adhesive.py).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy import optimize
from scipy.stats import chi2 as _chi2

from .models import FIT_UNITS

__all__ = ["profile_intervals", "systematic_mc", "scaled_spring_constant", "MC_QUANTITIES"]

_SI = {"tension": "tension_N_per_m", "kappa": "bending_rigidity_J"}


def _chisqr_fixed(ctx, res, name, value):
    p = res.params.copy()
    p[name].set(value=value, vary=False)
    r = ctx.minimize(p)
    return float(r.chisqr)


def profile_intervals(ctx, res, rec, names, level: float = 0.95, max_steps: int = 12):
    """Fill ``<name>_lower/_upper`` of ``rec`` for the fit parameters ``names`` ('tension', 'kappa')."""
    delta = float(_chi2.ppf(level, 1))
    c_min = float(res.chisqr)
    notes = []
    for n in names:
        par = res.params[n]
        v0 = par.value
        e = par.stderr if par.stderr and np.isfinite(par.stderr) else 0.3 * max(abs(v0), 1e-3)
        g = lambda v: _chisqr_fixed(ctx, res, n, v) - c_min - delta
        ends = []
        for sgn, bound in ((-1, par.min), (1, par.max)):
            a, step, b = v0, max(e, 1e-3 * max(abs(v0), 1.0)), None
            for _ in range(max_steps):
                t = v0 + sgn * step
                if (sgn < 0 and t <= bound) or (sgn > 0 and t >= bound):
                    t = bound
                if g(t) > 0:
                    b = t
                    break
                a = t
                if t == bound:
                    break
                step *= 2.0
            if b is None:
                ends.append(bound if np.isfinite(bound) else None)
                notes.append(f"{n}: profile does not reach delta-chi2={delta:.3g} on the "
                             f"{'lower' if sgn < 0 else 'upper'} side before {a:.6g} (fit units)")
            else:
                try:
                    ends.append(optimize.brentq(g, min(a, b), max(a, b), xtol=1e-4 * max(e, 1e-12)))
                except ValueError:
                    ends.append(b)
        u = FIT_UNITS[n]
        setattr(rec, _SI[n] + "_lower", None if ends[0] is None else ends[0] * u)
        setattr(rec, _SI[n] + "_upper", None if ends[1] is None else ends[1] * u)
    rec.interval_level = level
    rec.interval_method = "profile likelihood"
    if notes:
        rec.message = (rec.message + "; " if rec.message and rec.message != "ok" else "") + "; ".join(notes)
    return rec


def scaled_spring_constant(d, factor: float):
    """The data set ``d`` (FitData or AdhesiveData) as it would have been calibrated with the spring constant
    ``factor``·k_c: forces, noise, k_c ×factor, the baseline covariance's force terms ×factor², heights,
    indentation and push unchanged (see the module doc)."""
    if hasattr(d, "scaled_force"):      # FitData
        return d.scaled_force(factor)
    if not hasattr(d, "force_approach_N"):
        raise TypeError(f"systematic_mc: expected FitData or AdhesiveData, got {type(d).__name__}")
    b = d.baseline_covariance
    if b is not None:   # (reference height m, var offset N², cov N²/m, var slope N²/m²)
        b = (b[0], b[1] * factor ** 2, b[2] * factor ** 2, b[3] * factor ** 2)
    return dataclasses.replace(d, force_approach_N=d.force_approach_N * factor,
                               force_retract_N=d.force_retract_N * factor, noise_N=d.noise_N * factor,
                               spring_constant_N_per_m=d.spring_constant_N_per_m * factor, baseline_covariance=b)


def with_geometry(d, tip_radius_m: float, pore_radius_m: float):
    """``d`` with other tip and pore radii (all measured quantities unchanged)."""
    return dataclasses.replace(d, tip_radius_m=tip_radius_m, pore_radius_m=pore_radius_m)


#: the quantities of a draw whose spread is reported (when the fit varied them)
MC_QUANTITIES = ("tension_N_per_m", "bending_rigidity_J", "adhesion_J_per_m2", "apparent_spring_constant_N_per_m")
#: draw statuses whose numbers enter the spread (the others count as failed draws)
MC_OK_STATUSES = ("ok", "degenerate")


def systematic_mc(fit_function, datas, n_draws: int = 50, seed: int = 0, spring_constant_rel: float = 0.1,
                  tip_radius_rel: float = 0.1, pore_radius_rel: float = 0.05, record=None, **fit_kw) -> dict:
    """Seeded Monte Carlo of the calibration/geometry uncertainties.

    ``fit_function(datas, **fit_kw) -> FitRecord`` (e.g. ``lambda ds, **kw:
    fit_tension(ds[0], 1e-19, **kw)``); ``datas``: FitData or AdhesiveData.  Each
    draw scales the forces by one spring-constant factor for all curves
    (:func:`scaled_spring_constant`) and multiplies the tip and pore radii by
    factors drawn from Gaussians with the given relative standard deviations —
    one factor per distinct nominal tip radius and one per distinct nominal pore
    radius, shared by the curves stated with that radius (one tip, one pore: its
    calibration error is common to all its curves, it does not average out in a
    joint fit) — truncated at 0.05, the pore at least 1.01 tip radii.  A draw whose fit raises
    or ends with a status outside MC_OK_STATUSES is a failed draw: counted
    (``n_failed``, statuses in ``failed_statuses``), its message kept in
    ``draws``, its numbers left out.  Returns a dict with the draws' mean, std,
    16/84 % percentiles per quantity of MC_QUANTITIES that the fits varied, the
    number of failed draws and every draw's factors, status and values; with
    ``record`` its ``*_sys_stderr`` fields are filled (a quantity with fewer than
    two good draws gets none, and the message says so) and the dict is stored in
    ``record.settings["systematic_mc"]``.
    """
    rng = np.random.default_rng(seed)
    datas = list(datas)
    vals = {k: [] for k in MC_QUANTITIES}
    n_fail, failed_statuses, draws = 0, {}, []
    # one draw per distinct nominal tip radius and per distinct nominal pore radius: curves stated with the same
    # radius share its calibration error (one tip, one pore or one batch of pores measured once)
    tips = list(dict.fromkeys(float(d.tip_radius_m) for d in datas))
    pores = list(dict.fromkeys(float(d.pore_radius_m) for d in datas))
    for i in range(int(n_draws)):
        kf = max(1.0 + spring_constant_rel * rng.standard_normal(), 0.05)
        tfs = {t: max(1.0 + tip_radius_rel * rng.standard_normal(), 0.05) for t in tips}
        pfs = {q: max(1.0 + pore_radius_rel * rng.standard_normal(), 0.05) for q in pores}
        drawn, factors = [], []
        for d in datas:
            tf, pf = tfs[float(d.tip_radius_m)], pfs[float(d.pore_radius_m)]
            pore = max(d.pore_radius_m * pf, 1.01 * d.tip_radius_m * tf)
            drawn.append(with_geometry(scaled_spring_constant(d, kf), d.tip_radius_m * tf, pore))
            factors.append({"tip_radius": tf, "pore_radius": pore / d.pore_radius_m})
        row = {"draw": i, "spring_constant_factor": kf, "geometry_factors": factors}
        try:
            r = fit_function(drawn, **fit_kw)
        except Exception as exc:  # a failed draw: counted, with its reason
            row.update(status="failed", message=f"fit raised {type(exc).__name__}: {' '.join(str(exc).split())}")
        else:
            row.update(status=r.status, message=r.message, chisqr=getattr(r, "chisqr", None))
            if r.status in MC_OK_STATUSES:
                for k in MC_QUANTITIES:
                    v = getattr(r, k, None)
                    if v is not None and not getattr(r, k + "_fixed", False):
                        vals[k].append(v)
                        row[k] = float(v)
        if row["status"] not in MC_OK_STATUSES:
            n_fail += 1
            failed_statuses[row["status"]] = failed_statuses.get(row["status"], 0) + 1
        draws.append(row)
    out = {"n_draws": int(n_draws), "n_failed": n_fail, "failed_statuses": failed_statuses, "seed": seed,
           "relative_uncertainties": {"spring_constant": spring_constant_rel, "tip_radius": tip_radius_rel,
                                      "pore_radius": pore_radius_rel}}
    missing = []
    for k in MC_QUANTITIES:
        a = np.asarray(vals[k], dtype=float)
        if a.size >= 2:
            out[k] = {"mean": float(a.mean()), "std": float(a.std(ddof=1)),
                      "p16": float(np.percentile(a, 16)), "p84": float(np.percentile(a, 84)), "n": int(a.size)}
            if record is not None and hasattr(record, k + "_sys_stderr"):
                setattr(record, k + "_sys_stderr", float(a.std(ddof=1)))
        elif record is not None and getattr(record, k, None) is not None and not getattr(record, k + "_fixed", False):
            missing.append(k)
    out["draws"] = draws
    if record is not None:
        record.settings["systematic_mc"] = dict(out)
        notes = []
        if n_fail:
            notes.append(f"systematic Monte Carlo: {n_fail} of {int(n_draws)} draw(s) failed ("
                         + ", ".join(f"{s}: {c}" for s, c in sorted(failed_statuses.items()))
                         + "); the systematic stderr is from the others")
        if missing:
            notes.append("systematic Monte Carlo: fewer than 2 usable draws, no systematic stderr for "
                         + ", ".join(missing))
        if notes:
            record.message = (record.message + "; " if record.message and record.message != "ok" else "") \
                + "; ".join(notes)
    return out
