"""Baseline: known line removed, noise estimated, robust, invariant to an added line."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.baseline import correct_baseline, huber_line, robust_scale
from pipeline.calibration import calibrate
from pipeline.curve import Curve
from pipeline.errors import BaselineError
from pipeline.segments import segment, segment_mask
from synthcurves import K, SENS, make_curve


def test_known_line_and_noise_recovered(prep):
    c, truth = make_curve(offset=3e-10, tilt=-2e-4, noise=5e-12, seed=1)
    cc, rec = prep(c)
    n_region = rec.n_points
    # offset at the reference height and slope of the added line
    assert rec.slope_N_per_m == pytest.approx(-2e-4, abs=5 * 5e-12 / (0.7e-6 * np.sqrt(n_region / 12)))
    assert rec.line(0.0) == pytest.approx(3e-10, abs=1e-12)
    assert rec.noise_N == pytest.approx(5e-12, rel=0.15)
    resid = cc["force_corrected_N"] - truth["force_N"]
    assert np.max(np.abs(resid)) < 7 * 5e-12
    assert rec.rough_contact_height_m == pytest.approx(truth["h_c"], abs=20e-9)
    assert rec.region_m[0] > truth["h_c"]  # fitted only off contact


def test_robust_to_spikes_in_baseline(prep):
    c, truth = make_curve(seed=2)
    v = np.array(c.raw["deflection_V"])
    rng = np.random.default_rng(0)
    idx = rng.choice(np.arange(0, 500), 25, replace=False)
    v[idx] += 2e-10 / (K * SENS)  # 40 sigma spikes on 5 % of the far points
    c2 = Curve(raw={**c.raw, "deflection_V": v}, metadata=c.metadata)
    _, rec = prep(c2)
    _, rec0 = prep(c)
    assert rec.line(0.0) == pytest.approx(rec0.line(0.0), abs=3e-12)
    assert rec.noise_N < 1.5 * rec0.noise_N
    assert rec.n_downweighted >= 25


def test_drag_offset_of_retraction(prep):
    c, _ = make_curve(seed=3)
    v = np.array(c.raw["deflection_V"])
    v[1000:] += -4e-11 / (K * SENS)  # retraction shifted by drag
    c2 = Curve(raw={**c.raw, "deflection_V": v}, metadata=c.metadata)
    cc, rec = prep(c2, correct_drag=True)
    assert rec.drag_offset_N == pytest.approx(-4e-11, abs=3e-12)
    far_ret = cc["force_corrected_N"][1800:]
    assert abs(np.median(far_ret)) < 2e-12


def test_no_contact_uses_whole_approach(prep):
    c, _ = make_curve(contact=False, seed=4)
    _, rec = prep(c)
    assert rec.rough_contact_height_m is None
    assert rec.n_points == 1000


def test_too_few_points_raise():
    c, _ = make_curve(n=30, h_c=0.95e-6)
    c, _ = calibrate(c)
    c, _ = segment(c)
    with pytest.raises(BaselineError):
        correct_baseline(c, min_points=20)


def test_robust_scale_and_huber_line():
    rng = np.random.default_rng(5)
    x = np.linspace(0, 1, 400)
    y = 2 + 3 * x + rng.normal(0, 0.1, x.size)
    y[::20] += 50
    a, b, s, w, it, conv = huber_line(x, y)
    assert conv and a == pytest.approx(2, abs=0.05) and b == pytest.approx(3, abs=0.1)
    assert s == pytest.approx(0.1, rel=0.2)
    assert robust_scale(rng.normal(0, 2, 20000)) == pytest.approx(2, rel=0.05)


@settings(max_examples=40, deadline=None)
@given(a=st.floats(-5.0, 5.0), b=st.floats(-5e6, 5e6), seed=st.integers(0, 50))
def test_invariant_to_added_line_on_raw_deflection(a, b, seed):
    """Adding a + b*h (V) to the raw deflection leaves the corrected force and the baseline region unchanged."""
    c, _ = make_curve(n=300, seed=seed)
    v = c.raw["deflection_V"] + a + b * c.raw["height_m"]
    c2 = Curve(raw={**c.raw, "deflection_V": v}, metadata=c.metadata)
    out = []
    for cur in (c, c2):
        cc, _ = calibrate(cur)
        cc, _ = segment(cc)
        cc, rec = correct_baseline(cc)
        out.append((cc["force_corrected_N"], rec))
    scale = K * SENS * (abs(a) + abs(b) * 1e-6) + 1e-9
    np.testing.assert_allclose(out[1][0], out[0][0], rtol=0, atol=1e-9 * scale + 1e-15)
    assert out[1][1].noise_N == pytest.approx(out[0][1].noise_N, rel=1e-6, abs=1e-18)
    assert out[1][1].rough_contact_height_m == out[0][1].rough_contact_height_m
    # the data-driven region (its end, structure test, status) is a property of the curve, not of the line
    assert out[1][1].region_m == out[0][1].region_m
    assert out[1][1].status == out[0][1].status and out[1][1].n_points == out[0][1].n_points
    assert out[1][1].region_choice["shrink_steps"] == out[0][1].region_choice["shrink_steps"]


def test_corrected_approach_is_flat_before_contact(prep):
    c, truth = make_curve(seed=6)
    cc, rec = prep(c)
    app = segment_mask(cc, "approach")
    h = cc["height_m"][app]
    f = cc["force_corrected_N"][app]
    far = h > rec.region_m[0]
    slope, off = np.polyfit(h[far] - np.mean(h[far]), f[far], 1)
    n = np.count_nonzero(far)
    assert abs(off) < 4 * rec.noise_N / np.sqrt(n)
    assert abs(slope) * np.ptp(h[far]) < 4 * rec.noise_N * np.sqrt(12 / n)
