"""The pull-off estimator (pipeline.pulloff): unbiased within a fraction of its stderr on smooth minima,
honest stderr, edge minima at jumps and at the turnaround, refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.errors import CurveDataError
from pipeline.pulloff import estimate_pull_off

H = np.linspace(0.0, 180e-9, 500)  # retraction heights (m), 0.36 nm apart
NOISE = 9e-12


def _asymmetric_minimum(h):
    """A smooth, asymmetric adhesion minimum of -40 pN at 40 nm (steep on the indented side, slow
    return), then a jump back to zero force at 130 nm — the shape of nanodrum.origin's retraction."""
    x = (h - 40e-9) / 30e-9
    F = -40e-12 + 10e-12 * x * x - 2.5e-12 * x ** 3 * (x < 0) + 0.8e-12 * x ** 3 * (x > 0)
    return np.where(h < 130e-9, F, 0.0)


def _study(F_true, truth, n_seeds=150, noise=NOISE, seed=0):
    rng = np.random.default_rng(seed)
    est = [estimate_pull_off(H, F_true + rng.normal(0, noise, H.size), noise) for _ in range(n_seeds)]
    assert all(e.success for e in est), {e.status for e in est}
    err = np.array([e.force_N - truth for e in est])
    se = np.array([e.stderr_N for e in est])
    return err.mean() / se.mean(), err.std(ddof=1) / se.mean(), est


def test_smooth_minimum_is_unbiased_and_its_stderr_honest():
    F = _asymmetric_minimum(H)
    bias, scatter, est = _study(F, float(F.min()))
    # the estimator's own error: |bias| well below one stderr, scatter/stderr near 1 (150 seeds:
    # the standard error of the scatter ratio is ~6 %)
    assert abs(bias) < 0.4, bias
    assert 0.8 < scatter < 1.2, scatter
    assert all(e.status == "ok" and abs(e.height_m - 40e-9) < 15e-9 for e in est)  # a flat minimum
    # and more precise than one 7-point mean, with a window of tens of points
    assert np.mean([e.stderr_N for e in est]) < NOISE / math.sqrt(7)
    # the lowest 7-point moving average, for contrast, is biased low by more than its own stderr
    rng = np.random.default_rng(0)
    ma = [np.min(np.convolve(F + rng.normal(0, NOISE, H.size), np.ones(7) / 7, "valid")) for _ in range(150)]
    assert (np.mean(ma) - F.min()) / (NOISE / math.sqrt(7)) < -1.0


def test_minimum_right_before_a_jump_is_an_edge_estimate():
    F = np.where(H < 60e-9, -1e-12 * (H / 1e-9), 0.0)  # a ramp down to -60 pN, then rupture
    truth = float(F[H < 60e-9][-1])
    bias, scatter, est = _study(F, truth)
    assert abs(bias) < 0.4 and 0.8 < scatter < 1.25, (bias, scatter)
    assert all(e.height_m <= 60e-9 for e in est)  # never past the jump
    assert any(e.status == "edge" and "before a jump" in e.message for e in est)


def test_minimum_at_the_turnaround():
    F = -80e-12 + 0.5e-12 * (H / 1e-9)  # strongest adhesion at the deepest point
    bias, scatter, est = _study(F, -80e-12)
    assert abs(bias) < 0.4 and 0.8 < scatter < 1.25, (bias, scatter)
    assert any(e.status == "edge" and "first point" in e.message for e in est)


def test_refusals_carry_a_status_and_no_number():
    rng = np.random.default_rng(3)
    e = estimate_pull_off(H, rng.normal(0, NOISE, H.size), NOISE)
    assert not e.success and e.status == "no_minimum" and math.isnan(e.force_N) and "noise band" in e.message
    e = estimate_pull_off(H[:5], -np.ones(5) * 1e-10, NOISE)
    assert not e.success and e.status == "too_few_points" and math.isnan(e.stderr_N)
    with pytest.raises(ValueError, match="noise_N"):
        estimate_pull_off(H, _asymmetric_minimum(H), -1.0)
    with pytest.raises(CurveDataError, match="height_m and force_N"):
        estimate_pull_off(H[:-1], _asymmetric_minimum(H), NOISE)
    with pytest.raises(CurveDataError, match="finite"):
        estimate_pull_off(np.where(H > 1e-7, np.nan, H), _asymmetric_minimum(H), NOISE)


def test_invariant_to_the_sampling_direction_in_height_units():
    """The window is in metres: the same curve sampled twice as densely gives the same minimum
    (within the stderrs) and a stderr smaller by about √2."""
    F = _asymmetric_minimum(H)
    H2 = np.linspace(H[0], H[-1], 2 * H.size - 1)
    F2 = _asymmetric_minimum(H2)
    rng = np.random.default_rng(5)
    a = [estimate_pull_off(H, F + rng.normal(0, NOISE, H.size), NOISE) for _ in range(60)]
    b = [estimate_pull_off(H2, F2 + rng.normal(0, NOISE, H2.size), NOISE) for _ in range(60)]
    ra = np.mean([e.stderr_N for e in a]) / np.mean([e.stderr_N for e in b])
    assert 1.2 < ra < 1.7, ra
    wa = np.mean([e.window_m[1] - e.window_m[0] for e in a])
    wb = np.mean([e.window_m[1] - e.window_m[0] for e in b])
    assert abs(wa / wb - 1) < 0.25, (wa, wb)


def test_baseline_line_stderr_matches_its_scatter():
    """BaselineRecord.line_stderr: the scatter of the fitted baseline, extrapolated into the contact
    region, over noise realisations (what the pull-off stderr adds for the subtracted line)."""
    from pipeline.baseline import correct_baseline
    from pipeline.calibration import calibrate
    from pipeline.curve import Curve, CurveMetadata
    from pipeline.segments import segment

    k, sens, n, noise = 0.02, 50e-9, 600, 9e-12
    ha, hr = np.linspace(1e-6, 0.0, n), np.linspace(0.0, 1e-6, n)
    h = np.concatenate([ha, hr])
    contact = np.clip(0.3e-6 - h, 0, None) * 0.01
    line = 2e-10 - 3e-4 * h
    md = CurveMetadata(source_path="synthetic", spring_constant_N_per_m=k, sensitivity_m_per_V=sens,
                       format="synthetic")
    rng = np.random.default_rng(11)
    at = np.array([0.25e-6, 0.05e-6])  # inside contact, near and far from the fitted region
    errs, ses = [], []
    for _ in range(200):
        f = contact + line + rng.normal(0, noise, h.size)
        c = Curve(raw={"height_m": h, "deflection_V": f / (k * sens), "segment_file": np.repeat([0, 1], n),
                       "time_s": np.arange(h.size) * 1e-3}, metadata=md)
        c, _ = calibrate(c)
        c, _ = segment(c)
        _, rec = correct_baseline(c)
        errs.append(rec.line(at) - (2e-10 - 3e-4 * at))
        ses.append(rec.line_stderr(at))
    ratio = np.std(errs, axis=0, ddof=1) / np.mean(ses, axis=0)
    assert np.all(np.abs(ratio - 1) < 0.15), ratio
    assert np.mean(ses, axis=0)[1] > np.mean(ses, axis=0)[0]  # extrapolating further costs more


def test_heights_falling_in_time_give_the_same_estimate():
    """The estimate is a property of the curve F(h), not of the sampling order's sign of dh/dt."""
    F = np.where(H < 60e-9, -1e-12 * (H / 1e-9), 0.0)
    y = F + np.random.default_rng(8).normal(0, NOISE, H.size)
    a = estimate_pull_off(H, y, NOISE)
    b = estimate_pull_off(H[::-1] * -1.0 + H[-1], y, NOISE)  # same order in time, heights mirrored
    assert a.success and b.success and a.status == b.status
    assert b.force_N == pytest.approx(a.force_N, rel=1e-9) and b.stderr_N == pytest.approx(a.stderr_N, rel=1e-9)
