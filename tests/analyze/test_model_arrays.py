"""The report's model curves are the fit's own model: same theory, grid top, abscissa and nuisances.

A figure that draws a model other than the one fitted shows residuals the fit never had.  The model
arrays (pipeline.analyze.run._model_arrays) are compared with the fit context's model at the solution.
"""

import numpy as np

from pipeline.analyze.run import _model_arrays
from pipeline.fitting.data import FitData
from pipeline.fitting.models import force_theory_N
from pipeline.fitting.strategies import fit_curves, grid_top_m

SIGMA, KAPPA, TIP, PORE = 1.1e-3, 1e-19, 20e-9, 90e-9


def _deep_soft_curve(seed=5):
    """A soft cantilever on a deep indentation: the push exceeds the indentation by F/k_c, so the fit's
    tight grid top lies well below the loose one (h0 <= push + offset)."""
    kc = 0.01
    x = np.linspace(-10e-9, 60e-9, 100)
    F = force_theory_N(x, SIGMA, KAPPA, TIP, PORE, theory="collocation", h_max_m=70e-9, n_grid=16)
    F = F + np.random.default_rng(seed).normal(0.0, 4e-12, x.size)
    return FitData("deep", x, F, 4e-12, kc, TIP, PORE, info={"pre_contact_m": 10e-9}, push_m=x + F / kc)


def test_nonlinear_model_arrays_equal_the_fit_model():
    d = _deep_soft_curve()
    assert grid_top_m(d, True) < grid_top_m(d, True, loose=True) - 5e-9
    rec, ctx, res = fit_curves([d], "table", ("tension",), bending_rigidity_J=KAPPA, return_context=True,
                               profile="never")
    assert rec.success and rec.settings["grid_top"] == "tight"
    arrays = _model_arrays(rec, [d])
    assert arrays is not None and len(arrays) == 1
    want = ctx.model(0, res.params.valuesdict())
    got = arrays[0]["model_N"]
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * float(np.max(np.abs(want))))
    # the residuals the figure draws are the fit's data residuals (plain noise against the push)
    chi2_data = float(np.sum(arrays[0]["residual_sigma"] ** 2))
    n_prior = rec.settings["n_prior_residuals"]
    assert chi2_data <= rec.chisqr * (1 + 1e-9)
    assert n_prior > 0 or abs(chi2_data - rec.chisqr) < 1e-9 * rec.chisqr
