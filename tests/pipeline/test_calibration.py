"""Calibration V -> m -> N: values, overrides, missing metadata, round trip."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pipeline.calibration import (calibrate, meters_to_newtons, meters_to_volts, newtons_to_meters,
                                  volts_to_meters)
from pipeline.curve import Curve, CurveMetadata
from pipeline.errors import MissingMetadataError
from synthcurves import K, SENS, make_curve


def test_volts_to_newtons_known_values():
    c, truth = make_curve(n=100, noise=0.0, offset=0.0, tilt=0.0)
    cal, rec = calibrate(c)
    np.testing.assert_allclose(cal["force_N"], truth["force_N"], rtol=1e-12, atol=1e-24)
    np.testing.assert_allclose(cal["deflection_m"], truth["force_N"] / K, rtol=1e-12, atol=1e-24)
    assert rec.spring_constant_N_per_m == K and rec.sensitivity_m_per_V == SENS
    assert rec.sources == {"spring_constant_N_per_m": "file", "sensitivity_m_per_V": "file"}
    # the raw voltage is untouched
    assert cal.raw["deflection_V"] is c.raw["deflection_V"]


def test_overrides_win():
    c, _ = make_curve(n=100)
    a, _ = calibrate(c)
    b, rec = calibrate(c, {"spring_constant_N_per_m": 2 * K, "sensitivity_m_per_V": 3 * SENS})
    np.testing.assert_allclose(b["force_N"], 6 * a["force_N"], rtol=1e-12)
    assert rec.sources["spring_constant_N_per_m"] == "override"
    assert b.metadata.spring_constant_N_per_m == 2 * K


def test_force_signal_is_rescaled_by_override():
    h = np.linspace(1e-6, 0, 50)
    f = np.linspace(0, 1e-9, 50)
    c = Curve(raw={"height_m": h, "force_N": f},
              metadata=CurveMetadata("x", spring_constant_N_per_m=0.1, sensitivity_m_per_V=1e-7))
    b, rec = calibrate(c, {"spring_constant_N_per_m": 0.2})
    assert rec.force_rescale_factor == pytest.approx(2.0)
    np.testing.assert_allclose(b["force_N"], 2 * f)
    np.testing.assert_allclose(b["deflection_m"], f / 0.1)  # deflection unchanged by a new k
    np.testing.assert_allclose(b["deflection_V"], f / 0.1 / 1e-7)


@pytest.mark.parametrize("drop, key", [("spring_constant_N_per_m", "spring_constant_N_per_m"),
                                       ("sensitivity_m_per_V", "sensitivity_m_per_V")])
def test_missing_metadata_names_key_and_file(drop, key):
    c, _ = make_curve(n=50)
    c = Curve(raw=c.raw, metadata=c.metadata.replace(**{drop: None}, source_path="/data/a.csv"))
    with pytest.raises(MissingMetadataError) as ei:
        calibrate(c)
    assert ei.value.key == key and key in str(ei.value) and "/data/a.csv" in str(ei.value)
    cal, _ = calibrate(c, {drop: 1e-7 if "sens" in drop else 0.1})  # the override fixes it
    assert np.all(np.isfinite(cal["force_N"]))


finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(v=arrays(float, st.integers(1, 50), elements=finite),
       k=st.floats(1e-3, 100), s=st.floats(1e-9, 1e-6))
def test_round_trip_volts_newtons_volts(v, k, s):
    f = meters_to_newtons(volts_to_meters(v, s), k)
    back = meters_to_volts(newtons_to_meters(f, k), s)
    np.testing.assert_allclose(back, v, rtol=1e-12, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(k=st.floats(1e-3, 10), s=st.floats(1e-9, 1e-6), seed=st.integers(0, 1000))
def test_round_trip_through_the_stage(k, s, seed):
    rng = np.random.default_rng(seed)
    v = rng.normal(0, 1, 30)
    c = Curve(raw={"height_m": np.linspace(1e-6, 0, 30), "deflection_V": v},
              metadata=CurveMetadata("x", spring_constant_N_per_m=k, sensitivity_m_per_V=s))
    cal, _ = calibrate(c)
    np.testing.assert_allclose(meters_to_volts(newtons_to_meters(cal["force_N"], k), s), v, rtol=1e-12,
                               atol=1e-15)


def test_bad_overrides_are_config_errors():
    from nanodrum.errors import ConfigError, NanodrumError

    from pipeline.errors import MetadataOverrideError

    c, _ = make_curve(n=50)
    with pytest.raises(MetadataOverrideError, match="spring_constant"):
        calibrate(c, {"spring_constant": 0.1})
    with pytest.raises(MetadataOverrideError, match="> 0"):
        calibrate(c, {"spring_constant_N_per_m": -1.0})
    assert issubclass(MetadataOverrideError, ConfigError) and issubclass(MetadataOverrideError, NanodrumError)
    assert issubclass(MissingMetadataError, Exception)  # never BaseException-only
