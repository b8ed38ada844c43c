"""Events: snap-off peaks (tethers), snap-on, pull-off force, adhesion work."""

import numpy as np
import pytest

from pipeline.events import detect_jumps, find_events, step_scores
from pipeline.separation import add_separation, tip_position
from synthcurves import make_curve

STEP = 1e-6 / 999  # height step of the synthetic curves (n = 1000)


def _events(prep, **kw):
    c, truth = make_curve(**kw)
    cc, rec = prep(c)
    out, ev = find_events(cc, rec.noise_N)
    return out, ev, truth


@pytest.mark.parametrize("seed", range(4))
def test_two_snap_off_events(prep, seed):
    _, ev, t = _events(prep, seed=seed)
    assert ev.n_events == 2
    e1, e2 = ev.snap_off
    # adhesion peak just before the first rupture, at h1, force -peak1 (within a step)
    assert e1["height_m"] == pytest.approx(t["h1"], abs=1.5 * STEP)
    assert e1["force_N"] == pytest.approx(-t["peak1_N"], abs=0.02 * 1.5 * STEP / 1e-9 * 1e-9 + 5 * 5e-12)
    assert e1["step_N"] == pytest.approx(t["peak1_N"] - t["tether_N"], rel=0.15)
    # tether rupture at h2, plateau force -tether
    assert e2["height_m"] == pytest.approx(t["h2"], abs=6 * STEP)
    assert e2["force_N"] == pytest.approx(-t["tether_N"], abs=5 * 5e-12)
    assert e2["step_N"] == pytest.approx(t["tether_N"], rel=0.15)
    assert ev.pull_off_force_N == pytest.approx(e1["force_N"])
    assert ev.pull_off_force_N < 0  # attractive = negative


def test_adhesion_work_is_the_area_of_the_dip(prep):
    _, ev, t = _events(prep, seed=11)
    assert ev.distance_column == "height_m"
    slope = 0.02
    triangle = 0.5 * t["peak1_N"] ** 2 / slope
    plateau = t["tether_N"] * (t["h2"] - t["h1"])
    assert ev.adhesion_work_J == pytest.approx(triangle + plateau, rel=0.05)


def test_clean_curve_has_no_event(prep):
    for seed in range(5):
        _, ev, _ = _events(prep, seed=seed, peak1_N=0.0, tether_N=0.0)
        assert ev.n_events == 0 and ev.snap_on == []
        assert ev.pull_off_force_N is None and ev.adhesion_work_J == 0.0


def test_single_peak_without_tether(prep):
    _, ev, t = _events(prep, seed=12, tether_N=0.0)
    assert ev.n_events == 1
    assert ev.snap_off[0]["height_m"] == pytest.approx(t["h1"], abs=1.5 * STEP)


def test_snap_on_detected(prep):
    _, ev, t = _events(prep, seed=13, snap_on_N=2e-10)
    assert len(ev.snap_on) == 1
    e = ev.snap_on[0]
    assert e["force_N"] == pytest.approx(-2e-10, abs=5 * 5e-12)
    assert t["h_c"] <= e["height_m"] <= t["h_c"] + 10e-9


def test_separation_used_when_available(prep):
    c, t = make_curve(seed=14)
    cc, rec = prep(c)
    cs, srec = add_separation(cc, t["h_c"])
    np.testing.assert_allclose(cs["separation_m"], tip_position(cs["height_m"], cs["deflection_corrected_m"]) - t["h_c"])
    np.testing.assert_allclose(cs["indentation_m"], -cs["separation_m"])
    _, ev = find_events(cs, rec.noise_N)
    assert ev.distance_column == "separation_m"
    assert ev.snap_off[0]["separation_m"] is not None
    # in contact the tip is below the contact height: indentation > 0 at the deepest point
    assert cs["indentation_m"][999] > 0


def test_step_scores_and_jumps():
    rng = np.random.default_rng(0)
    y = rng.normal(0, 1, 400)
    y[200:] += 10
    z = step_scores(y, 1.0, 5)
    assert np.isnan(z[0]) and np.nanargmax(z) in (199, 200, 201)
    jumps = detect_jumps(y, 1.0, 5, 5.0, +1)
    assert len(jumps) == 1 and abs(jumps[0][0] - 200) <= 1
    assert detect_jumps(y, 1.0, 5, 5.0, -1) == []


def test_step_score_scale_is_calibrated_on_the_baseline(prep):
    """White noise: scale ~ 1 and the true events are still found; correlated
    (AR(1)) noise: scale > 1 (fewer false events from correlated noise)."""
    from scipy.signal import lfilter

    from pipeline.curve import Curve
    from pipeline.events import null_scale
    from synthcurves import K, SENS

    c, t = make_curve(seed=21)
    cc, rec = prep(c)
    _, ev = find_events(cc, rec.noise_N, baseline_region_m=rec.region_m)
    assert 1.0 <= ev.step_score_scale < 1.2 and ev.n_events == 2

    c, _ = make_curve(seed=22, noise=1e-13, peak1_N=0.0, tether_N=0.0)
    phi = 0.8
    e = np.random.default_rng(22).normal(0, 5e-12 * np.sqrt(1 - phi**2), c.n_points)
    ar = lfilter([1.0], [1.0, -phi], e)
    c = Curve(raw={**c.raw, "deflection_V": c.raw["deflection_V"] + ar / (K * SENS)}, metadata=c.metadata)
    cc, rec = prep(c)
    assert null_scale(cc, rec.noise_N, 5, rec.region_m) > 1.3
