"""Shared helpers for the pipeline tests."""

import pytest

from pipeline.baseline import correct_baseline
from pipeline.calibration import calibrate
from pipeline.segments import segment


def prepare(curve, overrides=None, **baseline_kw):
    """calibrate -> segment -> baseline; returns (curve, baseline record)."""
    c, _ = calibrate(curve, overrides)
    c, _ = segment(c)
    return correct_baseline(c, **baseline_kw)


@pytest.fixture
def prep():
    return prepare
