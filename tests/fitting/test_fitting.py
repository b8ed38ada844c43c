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

from pipeline.fitting.records import records_to_csv
from pipeline.fitting.selection import choose_model
from pipeline.fitting.strategies import fit_both, fit_curves, fit_multi_pore, fit_processed, fit_slope, fit_tension
from pipeline.fitting.uncertainty import systematic_mc
from pipeline.simulate import SimulationParameters, process_simulated, write_simulated

from fitsim import simulate_data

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
    kw = dict(tension_N_per_m=5e-3, pore_radius_m=200e-9, theory="collocation", max_indentation_m=8e-9,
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


def test_nonlinear_single_fit_collocation(simdir):
    # the nonlinear model on nonlinear data; a short window keeps the cost down
    d, _, _ = simulate_data(simdir, "nl", seed=11, theory="collocation", max_indentation_m=25e-9)
    r = fit_tension(d, KAPPA, "collocation", profile="never")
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
