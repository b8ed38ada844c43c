"""Segmentation: partition and order, file segments, turning point, errors."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.calibration import calibrate
from pipeline.curve import Curve, CurveMetadata
from pipeline.errors import SegmentError
from pipeline.segments import (APPROACH, DWELL, RETRACT, labels_from_file_segments, labels_from_turning_point,
                               segment, segment_mask)
from synthcurves import make_curve


def _check_partition(labels, n):
    labels = np.asarray(labels)
    assert labels.shape == (n,)
    assert set(np.unique(labels)) <= {APPROACH, DWELL, RETRACT}
    assert np.all(np.diff(labels) >= 0)  # order preserved: approach, dwell, retract
    masks = [labels == v for v in (APPROACH, DWELL, RETRACT)]
    assert np.all(sum(m.astype(int) for m in masks) == 1)  # every point in exactly one segment


@settings(max_examples=80, deadline=None)
@given(n_app=st.integers(1, 60), n_dwell=st.integers(0, 10), n_ret=st.integers(1, 60),
       tol=st.sampled_from([0.0, 1e-9]), seed=st.integers(0, 10**6))
def test_turning_point_partitions(n_app, n_dwell, n_ret, tol, seed):
    rng = np.random.default_rng(seed)
    h = np.concatenate([np.linspace(1e-6, 1e-8, n_app), np.zeros(n_dwell), np.linspace(1e-8, 1e-6, n_ret)])
    h = h + rng.normal(0, 1e-12, h.size)
    labels = labels_from_turning_point(h, tol)
    _check_partition(labels, h.size)
    i_min = int(np.argmin(h))
    assert labels[0] == APPROACH and labels[i_min] in (APPROACH, DWELL)


@settings(max_examples=80, deadline=None)
@given(sizes=st.lists(st.integers(1, 30), min_size=1, max_size=4))
def test_file_segments_partition(sizes):
    seg = np.concatenate([np.full(s, i) for i, s in enumerate(sizes)])
    labels = labels_from_file_segments(seg)
    if len(sizes) == 1:
        assert labels is None
        return
    _check_partition(labels, seg.size)
    assert np.count_nonzero(labels == APPROACH) == sizes[0]
    assert np.count_nonzero(labels == RETRACT) == sizes[-1]
    assert np.count_nonzero(labels == DWELL) == sum(sizes[1:-1])


def test_stage_file_and_turning_point_agree():
    c, _ = make_curve(n=200)
    c1, rec1 = segment(c)
    c2, rec2 = segment(make_curve(n=200, single_segment=True)[0])
    assert rec1.method == "file" and rec2.method == "turning_point"
    assert rec1.counts == {"approach": 200, "dwell": 0, "retract": 200}
    # the turning point is the minimum height, which is the last approach point
    assert rec2.counts == rec1.counts
    assert np.count_nonzero(segment_mask(c1, "approach")) == 200


def test_dwell_from_file_segments():
    h = np.concatenate([np.linspace(1, 0, 20), np.zeros(5), np.linspace(0, 1, 20)]) * 1e-6
    seg = np.repeat([0, 1, 2], [20, 5, 20])
    c = Curve(raw={"height_m": h, "deflection_V": np.zeros(45), "segment_file": seg}, metadata=CurveMetadata("x"))
    _, rec = segment(c)
    assert rec.counts == {"approach": 20, "dwell": 5, "retract": 20}


def test_empty_or_short_segment_is_an_error():
    h = np.linspace(1e-6, 0, 50)  # approach only: the retraction is empty
    c = Curve(raw={"height_m": h, "deflection_V": np.zeros(50)}, metadata=CurveMetadata("file.csv"))
    with pytest.raises(SegmentError, match="retract segment is empty"):
        segment(c)
    h = np.concatenate([np.linspace(1e-6, 0, 50), np.linspace(0, 1e-6, 4)[1:]])
    c = Curve(raw={"height_m": h, "deflection_V": np.zeros(h.size)}, metadata=CurveMetadata("file.csv"))
    with pytest.raises(SegmentError, match="only 3 points"):
        segment(c, min_points=10)
    seg = np.array([0, 1, 0, 1] * 10)
    c = Curve(raw={"height_m": np.zeros(40), "deflection_V": np.zeros(40), "segment_file": seg},
              metadata=CurveMetadata("file.csv"))
    with pytest.raises(SegmentError, match="time order"):
        segment(c)


def test_segment_mask_needs_segmentation():
    c, _ = make_curve(n=50)
    with pytest.raises(SegmentError):
        segment_mask(calibrate(c)[0], "approach")
