"""A fit whose reduced chi-square is far above 1 is reported as "poor_fit" (success False), never as "ok".

The weights are 1/noise, so χ² scales as 1/noise² while the minimum does not move: the same data fitted with a
noise estimate 7× too small has redchi × 49 exactly and must be flagged (issue 5: the large-pore adhesive case,
a wrong minimum with redchi 78 reported as "ok")."""

import dataclasses
import math
import sys
from pathlib import Path

import lmfit
import numpy as np
import pytest

from fitsim import oracle_fit_data
from nanodrum.scaling import kappa_from_kT
from pipeline.fitting.adhesive import AdhesiveData, _fill_record
from pipeline.fitting.records import FitRecord
from pipeline.fitting.strategies import POOR_FIT_REDCHI_MIN, POOR_FIT_SD, fit_tension, redchi_check


def test_redchi_limit_is_ten_chi2_sd_and_at_least_three():
    # chi-square/dof has sd sqrt(2/dof): the limit is 1 + 10 sd, never below 3 (the noise estimate's margin)
    for dof in (8, 50, 200, 2000, 10**6):
        lim = max(1.0 + POOR_FIT_SD * math.sqrt(2.0 / dof), POOR_FIT_REDCHI_MIN)
        assert not redchi_check(lim * (1 - 1e-9), dof)[2]
        scale, msg, poor = redchi_check(lim * (1 + 1e-9), dof)
        assert poor and "poor fit" in msg and scale == pytest.approx(math.sqrt(lim), rel=1e-8)
    assert redchi_check(1.0, 100) == (1.0, None, False)
    # redchi 2 at 2000 dof: significant (stderr scaled) but within the noise-estimate margin, not poor
    scale, msg, poor = redchi_check(2.0, 2000)
    assert not poor and scale == pytest.approx(math.sqrt(2.0)) and "significantly above 1" in msg


def test_single_curve_fit_with_a_too_small_noise_is_poor_fit():
    d = oracle_fit_data(seed=11)
    good = fit_tension(d, 1e-19, "linear", profile="never")
    assert good.status == "ok" and good.success, good.message
    assert good.redchi < 1.5
    bad = fit_tension(dataclasses.replace(d, noise_N=d.noise_N / 7.0), 1e-19, "linear", profile="never")
    # uniform weights: the same minimum, χ² × 49
    assert bad.redchi == pytest.approx(49.0 * good.redchi, rel=1e-6)
    assert bad.tension_N_per_m == pytest.approx(good.tension_N_per_m, rel=1e-6)
    assert bad.status == "poor_fit" and not bad.success
    assert f"redchi={bad.redchi:.3g}" in bad.message and "wrong (local) minimum" in bad.message
    assert "tried:" in bad.message


def _adhesive_data(n=200, noise=1e-11, seed=0):
    rng = np.random.default_rng(seed)
    h = np.linspace(1.1e-6, 0.95e-6, n)
    return AdhesiveData("synthetic", h, rng.normal(0, noise, n), h[::-1].copy(), rng.normal(0, noise, n), noise,
                        0.02, 20e-9, 60e-9, 1.0e-6)


def _synthetic_result(redchi_target, n=400, seed=1):
    """An lmfit least-squares result with the adhesive fit's parameter names: a cubic in x fitted to data of
    unit weight whose scatter is sqrt(redchi_target) (so redchi ≈ redchi_target)."""
    rng = np.random.default_rng(seed)
    x = np.linspace(-1, 1, n)
    y = 2.0 + 0.5 * x - 0.3 * x**2 + 0.1 * x**3 + rng.normal(0, math.sqrt(redchi_target), n)
    p = lmfit.Parameters()
    p.add("tension", 1.0, min=-100, max=100)
    p.add("kappa", 82.0, vary=False)
    p.add("adhesion", 0.1, min=-100, max=100)
    p.add("contact", 0.0, min=-100, max=100)
    p.add("f0", 0.0)
    p.add("tilt", 0.0, vary=False)

    def resid(pp):
        v = pp.valuesdict()
        return y - (v["tension"] + v["adhesion"] * x + v["contact"] * x**2 + v["f0"] * x**3)
    return lmfit.minimize(resid, p, method="least_squares")


@pytest.mark.parametrize("target, status", [(1.0, "ok"), (50.0, "poor_fit")])
def test_adhesive_record_of_a_synthetic_result(target, status):
    res = _synthetic_result(target)
    assert res.redchi == pytest.approx(target, rel=0.2)
    rec = FitRecord(strategy="adhesive", model="nonlinear-origin-branch")
    _fill_record(rec, res, _adhesive_data(), [])
    assert rec.status == status and rec.success == (status == "ok"), rec.message
    if status == "poor_fit":
        assert f"redchi={res.redchi:.3g}" in rec.message and "not a result" in rec.message
        # stderrs scaled by sqrt(redchi), not hidden
        e = res.params["tension"].stderr
        assert rec.tension_N_per_m_stderr == pytest.approx(e * math.sqrt(res.redchi) * 1e-3, rel=1e-9)


@pytest.mark.slow
def test_large_pore_adhesive_search_reaches_the_truth_and_a_wrong_minimum_is_not_ok(tmp_path):
    """The large-pore case of benchmarks/adhesive_fit_speed.py (σ 1.8 mN/m, w 2 mJ/m², R_pore 200 nm, R_pore/λ 30;
    issue 5).  With the start search the fit reaches the truth's valley (σ, w within 3 stderr, redchi < 3, ok:
    the fit from the best grid point is poor, another local minimum of the grid leads there); from the
    benchmark's start values (1.3 σ, 0.7 w) it ends in a wrong minimum and must not say ok (several minutes)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import pipeline.fitting.adhesive as A
    from adhesive_fit_speed import BASE, CASES, KT20
    from nanodrum.origin import MAX_PORE_OVER_LAMBDA
    from pipeline.simulate import SimulationParameters, process_simulated, write_simulated
    truth = list(CASES.values())[2]
    csv, _ = write_simulated(tmp_path / "large.csv", SimulationParameters(**{**BASE, **truth}))
    pc, _ = process_simulated(csv)
    data = A.adhesive_data_from_processed(pc)
    old = A.MAX_FIT_PORE_OVER_LAMBDA
    A.MAX_FIT_PORE_OVER_LAMBDA = MAX_PORE_OVER_LAMBDA
    try:
        rec = A.fit_adhesive(data, bending_rigidity_J=KT20)
        given = A.fit_adhesive(data, bending_rigidity_J=KT20, tension_N_per_m=1.3 * truth["tension_N_per_m"],
                               adhesion_J_per_m2=0.7 * truth["adhesion_J_per_m2"])
    finally:
        A.MAX_FIT_PORE_OVER_LAMBDA = old
    assert rec.status == "ok" and rec.success, rec.message
    assert rec.redchi < 3
    for name in ("tension_N_per_m", "adhesion_J_per_m2"):
        assert abs(getattr(rec, name) - truth[name]) < 3 * getattr(rec, name + "_stderr"), name
    assert given.chisqr > rec.chisqr
    if given.redchi > 3:
        assert not given.success and given.status in ("poor_fit", "at_bound", "not_converged"), given.message
