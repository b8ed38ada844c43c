"""Uncertainties beyond the fit covariance.

* :func:`profile_intervals` — profile-likelihood intervals of σ and/or κ: the
  parameter is fixed on trial values, all others refitted, and the interval
  ends are where chi² rises by ``chi2.ppf(level, 1)`` (3.84 for 95 %) above the
  minimum (Brent root search; an end that is not reached before the bound is
  reported as the bound and the record says so).
* :func:`systematic_mc` — systematic uncertainty from the calibration: seeded
  Monte Carlo over the relative (Gaussian) uncertainties of the spring constant
  (forces and noise scale with k_c; the indentation does not, the deflection in
  metres being fixed by the sensitivity), the tip radius and the pore radius;
  each draw is refitted and the standard deviation of the results is reported
  as ``<name>_sys_stderr``, separately from the statistical ``_stderr``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import optimize
from scipy.stats import chi2 as _chi2

from .models import FIT_UNITS

__all__ = ["profile_intervals", "systematic_mc"]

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


def systematic_mc(fit_function, datas, n_draws: int = 50, seed: int = 0, spring_constant_rel: float = 0.1,
                  tip_radius_rel: float = 0.1, pore_radius_rel: float = 0.05, record=None, **fit_kw) -> dict:
    """Seeded Monte Carlo of the calibration/geometry uncertainties.

    ``fit_function(datas, **fit_kw) -> FitRecord`` (e.g. ``lambda ds, **kw:
    fit_tension(ds[0], 1e-19, **kw)``); each draw scales the forces by a
    spring-constant factor and replaces tip/pore radii (per curve) by draws from
    Gaussians with the given relative standard deviations (truncated at 5 % of
    the nominal value).  Returns a dict with the draws' mean, std, 16/84 %
    percentiles per quantity and the number of failed draws; with ``record``
    its ``*_sys_stderr`` fields are filled.
    """
    rng = np.random.default_rng(seed)
    datas = list(datas)
    keys = ("tension_N_per_m", "bending_rigidity_J", "apparent_spring_constant_N_per_m")
    vals = {k: [] for k in keys}
    n_fail = 0
    for _ in range(int(n_draws)):
        kf = max(1.0 + spring_constant_rel * rng.standard_normal(), 0.05)
        drawn = []
        for d in datas:
            tf = max(1.0 + tip_radius_rel * rng.standard_normal(), 0.05)
            pf = max(1.0 + pore_radius_rel * rng.standard_normal(), 0.05)
            pore = max(d.pore_radius_m * pf, 1.01 * d.tip_radius_m * tf)
            drawn.append(d.scaled_force(kf).with_geometry(tip_radius_m=d.tip_radius_m * tf, pore_radius_m=pore))
        r = fit_function(drawn, **fit_kw)
        if r.status not in ("ok", "degenerate"):
            n_fail += 1
            continue
        for k in keys:
            v = getattr(r, k)
            if v is not None and not getattr(r, k + "_fixed", False):
                vals[k].append(v)
    out = {"n_draws": int(n_draws), "n_failed": n_fail, "seed": seed,
           "relative_uncertainties": {"spring_constant": spring_constant_rel, "tip_radius": tip_radius_rel,
                                      "pore_radius": pore_radius_rel}}
    for k in keys:
        a = np.asarray(vals[k], dtype=float)
        if a.size >= 2:
            out[k] = {"mean": float(a.mean()), "std": float(a.std(ddof=1)),
                      "p16": float(np.percentile(a, 16)), "p84": float(np.percentile(a, 84)), "n": int(a.size)}
            if record is not None:
                setattr(record, k + "_sys_stderr", float(a.std(ddof=1)))
    if record is not None:
        record.settings["systematic_mc"] = {k: v for k, v in out.items()}
    return out
