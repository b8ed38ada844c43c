"""Fits end to end: simulated raw text files -> pipeline -> fit.

Recovery tolerance (documented): over n seeds, bias |mean error| < 0.5 mean
stderr + 2 sd(error)/sqrt(n); coverage of the 2-stderr intervals inside the
central 99 % region of Binomial(n, 0.954) (for n = 30: >= 25 of 30 covered);
seeds are fixed, so the outcome is deterministic.
"""

import json
import math
import time

import numpy as np
import pytest
from scipy.stats import binom

from pipeline.fitting.models import (force_slope_N, force_slope_at_push_N, force_theory_N,
                                     force_theory_at_push_N)
from pipeline.fitting.records import records_to_csv
from pipeline.fitting.selection import choose_model
from pipeline.fitting.strategies import fit_both, fit_curves, fit_multi_pore, fit_processed, fit_slope, fit_tension
from pipeline.fitting.uncertainty import systematic_mc
from pipeline.simulate import SimulationParameters, process_simulated, write_simulated

from fitsim import oracle_fit_data, simulate_data

KAPPA = 1e-19
SIGMA = 1.1e-3


def _check_recovery(errors, stderrs, label):
    e, s = np.asarray(errors), np.asarray(stderrs)
    n = e.size
    cover = np.count_nonzero(np.abs(e) <= 2 * s)
    lo = binom.ppf(0.005, n, 0.954)
    bias_tol = 0.5 * s.mean() + 2 * e.std(ddof=1) / math.sqrt(n)
    print(f"\n{label}: n={n} bias={e.mean():.3g} (tol {bias_tol:.3g}, mean stderr {s.mean():.3g}) "
          f"coverage={cover}/{n}={cover / n:.3f}")
    assert abs(e.mean()) < bias_tol
    assert cover >= lo


def test_recovery_single_tension_linear(simdir):
    errs, ses, t = [], [], 0.0
    for seed in range(30):
        d, side, _ = simulate_data(simdir, f"st{seed}", seed=100 + seed)
        t0 = time.perf_counter()
        r = fit_tension(d, KAPPA, "linear")
        t += time.perf_counter() - t0
        assert r.success, r.message
        assert r.bending_rigidity_J_fixed and r.bending_rigidity_J_stderr is None
        errs.append(r.tension_N_per_m - SIGMA)
        ses.append(r.tension_N_per_m_stderr)
    print(f"time per fit {t / 30:.3f} s")
    _check_recovery(errs, ses, "single sigma (kappa fixed), linear")


def test_recovery_multi_pore_linear(simdir):
    es, ss, ek, sk, t = [], [], [], [], 0.0
    n = 20
    for seed in range(n):
        ds = [simulate_data(simdir, f"mp{seed}_{i}", seed=1000 + 10 * seed + i, pore_radius_m=R,
                            tip_radius_m=Rt)[0]
              for i, (R, Rt) in enumerate(((60e-9, 20e-9), (90e-9, 20e-9), (150e-9, 15e-9)))]
        t0 = time.perf_counter()
        r = fit_multi_pore(ds, "linear", profile="never")
        t += time.perf_counter() - t0
        assert r.success, r.message
        assert r.n_curves == 3 and len(r.nuisance) == 3
        es.append(r.tension_N_per_m - SIGMA)
        ss.append(r.tension_N_per_m_stderr)
        ek.append(r.bending_rigidity_J - KAPPA)
        sk.append(r.bending_rigidity_J_stderr)
    print(f"time per fit {t / n:.3f} s")
    _check_recovery(es, ss, "multi-pore sigma")
    _check_recovery(ek, sk, "multi-pore kappa")


def test_recovery_high_tension_linear_fit_of_nonlinear_truth(simdir):
    # sigma = 5 mN/m, kappa = 1e-19 J: lambda = 4.5 nm, R_pore/lambda = 45; small indentation (8 nm)
    kw = dict(tension_N_per_m=5e-3, pore_radius_m=200e-9, theory="mesh", max_indentation_m=8e-9,
              spring_constant_N_per_m=0.02)
    errs, ses = [], []
    for seed in range(20):
        d, side, _ = simulate_data(simdir, f"ht{seed}", seed=300 + seed, **kw)
        assert side["derived"]["pore_over_lambda"] > 30
        r = fit_tension(d, KAPPA, "linear", profile="never")
        assert r.success, r.message
        errs.append(r.tension_N_per_m - 5e-3)
        ses.append(r.tension_N_per_m_stderr)
    _check_recovery(errs, ses, "high tension sigma (nonlinear truth, linear fit)")
    sel = choose_model(d, bending_rigidity_J=KAPPA, profile="never")
    assert sel.model == "linear" and "below noise" in sel.model_selection["reason"], sel.model_selection


def test_push_model_is_the_indentation_model_on_noise_free_data():
    # F(x) at the indentation x and the force at the piezo push u = x + F/k_c are the same curve, also with a
    # contact offset and a force offset (h0 = x + delta keeps its meaning against the push)
    x = np.linspace(-60e-9, 112e-9, 400)
    geo = (SIGMA, KAPPA, 20e-9, 150e-9)
    for off, f0 in ((0.0, 0.0), (2.5e-9, -3e-12)):
        F = force_theory_N(x, *geo, off, f0)
        G, h0 = force_theory_at_push_N(x + F / 0.01, *geo, 0.01, off, f0, return_h0=True)
        assert np.max(np.abs(G - F)) < 1e-9 * np.max(F)
        assert np.allclose(h0, np.clip(x + off, 0, None), rtol=0, atol=1e-15)
        S = force_slope_N(x, 4e-3, off, f0)
        assert np.max(np.abs(force_slope_at_push_N(x + S / 0.01, 4e-3, 0.01, off, f0) - S)) < 1e-20
    Fn = force_theory_N(x, *geo, theory="collocation", h_max_m=130e-9, n_grid=12)
    Gn = force_theory_at_push_N(x + Fn / 0.01, *geo, 0.01, theory="collocation", h_max_m=130e-9, n_grid=12)
    assert np.max(np.abs(Gn - Fn)) < 1e-9 * np.max(Fn)


def test_deep_indentation_sigma_unbiased_against_the_push():
    # Errors in variables: the indentation x = h_c - h - d carries the deflection noise of F = k_c d.  150 nm
    # pore indented to 112 nm (stiffness K ~ k_c), 3x thermal noise to make the effect plain, true contact and
    # baseline (no pipeline estimates): against x (effective-variance weights) sigma comes out low by ~0.9
    # stderr; against the noise-free piezo push (the default) it is unbiased (40 seeds: -0.89 +- 0.16 and
    # -0.09 +- 0.16, reports/single_curve_bias.md, benchmarks/single_curve_bias.py).
    pulls = {"push": [], "indentation": []}
    for seed in range(12):
        d = oracle_fit_data(seed=7000 + seed, pore_radius_m=150e-9, deflection_noise_m=3 * 0.6416e-9)
        for ab in pulls:
            r = fit_tension(d, KAPPA, "linear", profile="never", abscissa=ab)
            assert r.success and r.settings["abscissa"] == ab, r.message
            pulls[ab].append((r.tension_N_per_m - SIGMA) / r.tension_N_per_m_stderr)
    push, ind = np.asarray(pulls["push"]), np.asarray(pulls["indentation"])
    print(f"\nmean pull: push {push.mean():+.2f} (sd {push.std(ddof=1):.2f}), indentation {ind.mean():+.2f}")
    assert abs(push.mean()) < 0.6 and 0.5 < push.std(ddof=1) < 1.5
    assert ind.mean() < -0.35          # the bias the push abscissa removes (if this fails, the test is moot)


def test_paper_experiment_single_curve(simdir):
    d, side, _ = simulate_data(simdir, "paper", seed=7)
    r = fit_tension(d, KAPPA)
    assert r.success and r.status == "ok", r.message
    assert abs(r.tension_N_per_m - SIGMA) < 2 * r.tension_N_per_m_stderr
    assert r.tension_N_per_m_stderr < 0.1 * SIGMA
    assert r.aic is not None and r.bic is not None and r.n_points == d.n_points
    json.dumps(r.to_dict())
    assert "tension_N_per_m_stderr" in records_to_csv([r]).splitlines()[0]


def test_near_linear_single_curve_both_free_is_degenerate(simdir):
    # small indentation: the curve is linear, only K = dF/dh0 is determined
    d, side, _ = simulate_data(simdir, "deg", seed=8, max_indentation_m=25e-9)
    r = fit_both(d, profile="never")
    # sigma runs to its bound along the valley (status at_bound) or stays inside (degenerate): never "ok"
    assert not r.success and r.status in ("degenerate", "at_bound"), (r.status, r.message)
    assert "not separately determined" in r.message
    assert r.determined == "apparent_spring_constant"
    K, Ke = r.apparent_spring_constant_N_per_m, r.apparent_spring_constant_N_per_m_stderr
    Ktrue = side["derived"]["apparent_spring_constant_N_per_m"]  # dF/dh0 at h0 -> 0
    assert Ke is not None and Ke < 0.1 * K
    # the slope over a 25 nm window exceeds the h0 -> 0 value by the linear theory's own curvature (~5-8 %)
    assert abs(K / Ktrue - 1) < 0.12


def test_curve_that_does_not_indent(simdir):
    csv, _ = write_simulated(simdir / "noind.csv", SimulationParameters(seed=9, max_indentation_m=0.05e-9))
    pc, _ = process_simulated(csv)
    r = fit_processed(pc, "tension", bending_rigidity_J=KAPPA)
    assert not r.success and r.status == "no_contact" and "does not indent" in r.message


def test_not_converged_is_reported(simdir):
    d, _, _ = simulate_data(simdir, "paper", seed=7)
    r = fit_tension(d, KAPPA, max_nfev=2, profile="never")
    assert not r.success and r.status == "not_converged" and "did not succeed" in r.message


def test_parameter_at_bound_is_reported(simdir):
    d, _, _ = simulate_data(simdir, "paper", seed=7)
    r = fit_tension(d, KAPPA, bounds={"tension": (0.0, 0.5)}, profile="never")  # mN/m; truth 1.1
    assert not r.success and r.status == "at_bound" and "tension" in r.at_bound
    assert "at a bound" in r.message and "tension" in r.message


def test_same_data_twice_same_numbers(simdir):
    d, _, _ = simulate_data(simdir, "paper", seed=7)
    a, b = fit_tension(d, KAPPA).to_dict(), fit_tension(d, KAPPA).to_dict()
    a.pop("elapsed_s"), b.pop("elapsed_s")
    assert a == b


def test_profile_interval_and_systematic_mc(simdir):
    d, _, _ = simulate_data(simdir, "paper", seed=7)
    r = fit_tension(d, KAPPA, profile="always")
    assert r.interval_method == "profile likelihood" and r.interval_level == 0.95
    assert r.tension_N_per_m_lower < r.tension_N_per_m < r.tension_N_per_m_upper
    # the 95 % profile interval is about +-1.96 stderr for this well-determined fit
    half = 0.5 * (r.tension_N_per_m_upper - r.tension_N_per_m_lower)
    assert 1.5 * r.tension_N_per_m_stderr < half < 2.5 * r.tension_N_per_m_stderr
    out = systematic_mc(lambda ds, **kw: fit_tension(ds[0], KAPPA, profile="never"), [d], n_draws=12, seed=1,
                        record=r)
    assert out["n_failed"] == 0
    assert r.tension_N_per_m_sys_stderr > 0 and r.tension_N_per_m_sys_stderr != r.tension_N_per_m_stderr
    out2 = systematic_mc(lambda ds, **kw: fit_tension(ds[0], KAPPA, profile="never"), [d], n_draws=12, seed=1)
    assert out2["tension_N_per_m"] == out["tension_N_per_m"]


@pytest.mark.parametrize("theory", ["mesh", pytest.param("collocation", marks=pytest.mark.slow)])
def test_nonlinear_single_fit(simdir, theory):
    # the nonlinear model on nonlinear data; a short window keeps the cost down (collocation: ~50 s, slow)
    d, _, _ = simulate_data(simdir, "nl", seed=11, theory="mesh", max_indentation_m=25e-9)
    r = fit_tension(d, KAPPA, theory, profile="never")
    assert r.model == theory, r.model
    assert r.success, r.message
    assert abs(r.tension_N_per_m - SIGMA) < 2.5 * r.tension_N_per_m_stderr


@pytest.mark.slow
def test_recovery_single_tension_nonlinear(simdir):
    errs, ses = [], []
    for seed in range(8):
        d, _, _ = simulate_data(simdir, f"nls{seed}", seed=500 + seed, theory="collocation")
        r = fit_tension(d, KAPPA, "collocation", profile="never")
        assert r.success, r.message
        errs.append(r.tension_N_per_m - SIGMA)
        ses.append(r.tension_N_per_m_stderr)
    _check_recovery(errs, ses, "single sigma, nonlinear (collocation)")


@pytest.mark.slow
def test_benchmark():
    from pipeline.fitting.bench import fit_benchmark
    b = fit_benchmark()
    print(b)
    assert set(b) == {"single_linear", "single_nonlinear", "multi_pore_3_linear"}
    assert all(v["status"] == "ok" for v in b.values())


def test_baseline_error_reaches_the_stderr_through_its_nuisances():
    """A baseline error common to a curve's points (offset + tilt drawn from the covariance the baseline fit
    reports) is invisible to independent weights: without the nuisances the σ pulls spread far beyond 1;
    with them (FitData.baseline_covariance, the default when the covariance is known) the spread is ~1 and
    the mean ~0 (25 seeds, oracle data, the 150 nm pore)."""
    import dataclasses
    rng = np.random.default_rng(5)
    pulls = {"with": [], "without": []}
    for seed in range(25):
        d = oracle_fit_data(seed=9000 + seed, pore_radius_m=150e-9)
        va, cab, vb = (0.3 * d.noise_N) ** 2, 0.0, (d.noise_N / 30e-9) ** 2
        a, b = rng.normal(0, math.sqrt(va)), rng.normal(0, math.sqrt(vb))
        dd = dataclasses.replace(d, force_N=d.force_N + a - b * d.piezo_push_m)
        for key, data in (("with", dataclasses.replace(dd, baseline_covariance=(va, cab, vb))), ("without", dd)):
            r = fit_tension(data, KAPPA, "linear", profile="never")
            # without the nuisances the baseline error is left in the residuals: some of those fits are flagged
            # poor_fit (redchi far above 1, strategies.redchi_check), which is the point of this test
            assert r.success if key == "with" else r.status in ("ok", "poor_fit"), r.message
            pulls[key].append((r.tension_N_per_m - SIGMA) / r.tension_N_per_m_stderr)
        if seed == 0:
            assert r.settings["baseline_error"].startswith("not carried")
            nu = fit_tension(dataclasses.replace(dd, baseline_covariance=(va, cab, vb)), KAPPA, "linear",
                             profile="never").nuisance[d.curve_id]
            assert {"baseline_tilt_N_per_m", "baseline_offset_N"} <= set(nu)
    w, wo = np.asarray(pulls["with"]), np.asarray(pulls["without"])
    print(f"\npull sd with {w.std(ddof=1):.2f} (mean {w.mean():+.2f}), without {wo.std(ddof=1):.2f}")
    assert 0.7 < w.std(ddof=1) < 1.35 and abs(w.mean()) < 0.6
    assert wo.std(ddof=1) > 2.0  # the error the nuisances carry (if this fails, the test is moot)
