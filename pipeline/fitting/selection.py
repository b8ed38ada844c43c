"""Model choice: linear or nonlinear theory for a fit.

Rule (:func:`choose_model`):

1. Fit the linear theory.
2. Evaluate the nonlinear theory at the linear best-fit parameters on the data
   and compute ``delta_chi2 = sum(((F_nl - F_lin) / s_i)^2)`` with the fit's
   weights s_i.  Both model forces are the fit's own model (same abscissa — the
   piezo push by default, so the nonlinear force solves the cantilever–membrane
   balance at each push exactly as in the nonlinear fit —, same contact offset,
   force offset and baseline nuisances; only the theory differs).  If
   ``delta_chi2 < threshold`` (default 1: the nonlinear corrections are below
   the noise over the whole fit window) the linear theory is chosen without
   fitting the nonlinear one ("nonlinear corrections below noise").  Points where
   the nonlinear theory gives no force at the linear best fit (beyond its grid or
   domain) are counted, not dropped: with any such point the shortcut is not taken
   (the distance there is unknown) and the nonlinear theory is fitted too.
3. Otherwise fit the nonlinear theory too and choose the lower AIC (BIC is
   reported alongside; both models have the same number of parameters, so AIC
   and BIC order them the same way).

The returned record carries ``model_selection`` with the AIC/BIC of every
model tried, ``delta_chi2`` and the reason.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .models import NONLINEAR_THEORIES
from .strategies import fit_curves, grid_top_m

__all__ = ["choose_model", "nonlinear_delta_chi2"]


def nonlinear_delta_chi2(ctx, res, nonlinear: str = "collocation", detail: bool = False):
    """chi² distance between the nonlinear and the linear theory at the linear fit's parameters.

    ``ctx``/``res``: the linear fit's :class:`~pipeline.fitting.strategies.FitContext` and lmfit result.
    The forces are ``ctx.model`` for both theories (the fit's abscissa and nuisances), weighted with the
    fit's own per-point noise ``ctx.sigma``; the nonlinear grid has the top a nonlinear fit's would have
    (:func:`~pipeline.fitting.strategies.grid_top_m`).  The sum runs over the points where both forces
    are finite; ``detail=True`` returns ``{"delta_chi2", "n_points", "n_missing"}`` with the number of
    points where one of them is not (beyond the nonlinear grid or domain), else the sum alone."""
    if nonlinear not in NONLINEAR_THEORIES:
        raise ValueError(f"nonlinear: expected one of {NONLINEAR_THEORIES}, got {nonlinear!r}")
    v = res.params.valuesdict()
    h_max = [grid_top_m(d, ctx.push) for d in ctx.datas]
    nl = replace(ctx, theory=nonlinear, h_max_m=h_max)
    total, n, missing = 0.0, 0, 0
    for i in range(len(ctx.datas)):
        fl = ctx.model(i, v, theory="linear")
        fn = nl.model(i, v)
        ok = np.isfinite(fl) & np.isfinite(fn)
        total += float(np.sum(((fn[ok] - fl[ok]) / ctx.sigma(i, v)[ok]) ** 2))
        n += int(ok.sum())
        missing += int(ok.size - ok.sum())
    if detail:
        return {"delta_chi2": total, "n_points": n, "n_missing": missing}
    return total


def choose_model(datas, free=("tension",), nonlinear: str = "collocation", threshold: float = 1.0, **fit_kw):
    """Fit linear (and nonlinear when it matters); return the chosen record with ``model_selection``."""
    lin, ctx, res = fit_curves(datas, "linear", free, return_context=True, **fit_kw)
    sel = {"tried": {"linear": {"aic": lin.aic, "bic": lin.bic, "chisqr": lin.chisqr, "status": lin.status}},
           "threshold_delta_chi2": threshold, "nonlinear_method": nonlinear}
    if res is None:
        sel["reason"] = "linear fit failed; nonlinear not tried"
        lin.model_selection = sel
        return lin
    dd = nonlinear_delta_chi2(ctx, res, nonlinear, detail=True)
    dchi2 = dd["delta_chi2"]
    sel["delta_chi2_nonlinear_vs_linear"] = dchi2
    sel["delta_chi2_points_missing"] = dd["n_missing"]
    if dchi2 < threshold and dd["n_missing"] == 0:
        sel["chosen"] = "linear"
        sel["reason"] = (f"nonlinear corrections below noise: delta_chi2={dchi2:.3g} < {threshold:g} over the fit "
                         f"window at the linear best fit")
        lin.model_selection = sel
        return lin
    why_nl = (f"delta_chi2={dchi2:.3g}" if dd["n_missing"] == 0 else
              f"delta_chi2={dchi2:.3g} over {dd['n_points']} points; the nonlinear theory gives no force at the "
              f"linear best fit at {dd['n_missing']} point(s), so the distance there is unknown")
    nl = fit_curves(datas, nonlinear, free, **fit_kw)
    sel["tried"][nonlinear] = {"aic": nl.aic, "bic": nl.bic, "chisqr": nl.chisqr, "status": nl.status}
    # a poor fit (redchi far above 1) still competes by AIC: the chosen record keeps its poor_fit status
    ok_nl = nl.aic is not None and nl.status in ("ok", "degenerate", "poor_fit")
    if ok_nl and (lin.aic is None or nl.aic <= lin.aic):
        chosen, why = nl, f"nonlinear corrections significant ({why_nl}); lower AIC " \
                          f"({nl.aic:.4g} vs linear {lin.aic:.4g})"
    else:
        chosen, why = lin, ((f"linear has the lower AIC ({lin.aic:.4g} vs {nl.aic:.4g}; {why_nl})" if ok_nl
                             else f"nonlinear fit not usable ({nl.status}: {nl.message}; {why_nl})"))
    sel["chosen"] = chosen.model
    sel["reason"] = why
    chosen.model_selection = sel
    return chosen
