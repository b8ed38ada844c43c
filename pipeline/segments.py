"""Segmentation of a curve into approach, dwell and retraction.

Scope: label every point with one of :data:`APPROACH`, :data:`DWELL`,
:data:`RETRACT`, either from the segment numbers stored in the file (first =
approach, last = retraction, any in between = dwell) or, when the file has a
single segment, from the turning point of the piezo height (its minimum: the
height grows away from the sample).  Points at the turning point whose height is
within ``dwell_tolerance_m`` of the minimum form the dwell when there are at
least ``min_dwell_points`` (3) of them (a turning point written twice is not a
dwell).

The labels partition the points and preserve their order: they are
non-decreasing in time (approach, then dwell, then retraction).  An approach or
retraction with fewer than ``min_points`` points raises :class:`SegmentError`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from nanodrum.errors import check_nonnegative

from .curve import Curve
from .errors import SegmentError

__all__ = [
    "APPROACH",
    "DWELL",
    "RETRACT",
    "SEGMENT_NAMES",
    "labels_from_file_segments",
    "labels_from_turning_point",
    "SegmentRecord",
    "segment",
    "segment_mask",
]

APPROACH, DWELL, RETRACT = 0, 1, 2
SEGMENT_NAMES = {APPROACH: "approach", DWELL: "dwell", RETRACT: "retract"}


def labels_from_file_segments(segment_file) -> np.ndarray | None:
    """Map file segment numbers to labels; ``None`` when the file has one segment.

    Raises :class:`SegmentError` when the numbers are not in time order.
    """
    seg = np.asarray(segment_file)
    if seg.size == 0:
        raise SegmentError("the curve has no points")
    if np.any(np.diff(seg.astype(np.int64)) < 0):
        raise SegmentError("the file's segment numbers are not in time order")
    values = np.unique(seg)
    if values.size < 2:
        return None
    labels = np.full(seg.size, DWELL, dtype=np.int8)
    labels[seg == values[0]] = APPROACH
    labels[seg == values[-1]] = RETRACT
    return labels


def labels_from_turning_point(height_m, dwell_tolerance_m: float = 0.0, min_dwell_points: int = 3) -> np.ndarray:
    """Split at the minimum of the piezo height (closest approach to the sample).

    The run of points around the minimum whose height is within
    ``dwell_tolerance_m`` of it is the dwell if it has >= ``min_dwell_points``
    points; otherwise the (first) turning point ends the approach.
    """
    h = np.asarray(height_m, dtype=float)
    tol = check_nonnegative("dwell_tolerance_m", dwell_tolerance_m)
    if h.size == 0:
        raise SegmentError("the curve has no points")
    i_min = int(np.argmin(h))
    near = h <= h[i_min] + tol
    start = i_min
    while start > 0 and near[start - 1]:
        start -= 1
    stop = i_min
    while stop < h.size - 1 and near[stop + 1]:
        stop += 1
    labels = np.empty(h.size, dtype=np.int8)
    if stop - start + 1 >= max(int(min_dwell_points), 2):
        labels[:start] = APPROACH
        labels[start:stop + 1] = DWELL
        labels[stop + 1:] = RETRACT
    else:
        labels[:i_min + 1] = APPROACH
        labels[i_min + 1:] = RETRACT
    return labels


@dataclass(frozen=True)
class SegmentRecord:
    """What :func:`segment` did: method and the index range of each segment."""

    stage: str
    method: str
    counts: dict = field(default_factory=dict)
    ranges: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)


def segment(curve: Curve, min_points: int = 10, dwell_tolerance_m: float = 0.0,
            method: str = "auto") -> tuple[Curve, SegmentRecord]:
    """Add the derived ``segment`` labels.

    ``method``: ``"file"`` (the file's segments, error if it has one),
    ``"turning_point"``, or ``"auto"`` (file segments when there are several).
    """
    if method not in ("auto", "file", "turning_point"):
        raise SegmentError(f"unknown segmentation method {method!r}")
    labels = None
    used = "turning_point"
    if method in ("auto", "file"):
        try:
            labels = labels_from_file_segments(curve.raw["segment_file"])
        except SegmentError as exc:
            raise SegmentError(f"{curve.label}: {exc}") from None
        if labels is not None:
            used = "file"
        elif method == "file":
            raise SegmentError(f"{curve.label}: the file has a single segment")
    if labels is None:
        labels = labels_from_turning_point(curve.raw["height_m"], dwell_tolerance_m)
    counts, ranges = {}, {}
    for lab, name in SEGMENT_NAMES.items():
        idx = np.flatnonzero(labels == lab)
        counts[name] = int(idx.size)
        ranges[name] = [int(idx[0]), int(idx[-1]) + 1] if idx.size else None
    for name in ("approach", "retract"):
        if counts[name] < min_points:
            what = "empty" if counts[name] == 0 else f"has only {counts[name]} points (need {min_points})"
            raise SegmentError(f"{curve.label}: the {name} segment is {what}")
    h = np.asarray(curve.raw["height_m"], dtype=float)
    for name, sign in (("approach", -1.0), ("retract", 1.0)):
        a, b = ranges[name]
        _check_direction(curve, name, h[a:b], sign)
    rec = SegmentRecord(stage="segmentation", method=used, counts=counts, ranges=ranges)
    return curve.with_derived(rec.to_dict(), segment=labels), rec


def _check_direction(curve: Curve, name: str, h: np.ndarray, sign: float) -> None:
    """The approach must move the piezo towards the sample (height decreasing, see
    :mod:`pipeline.separation` for the convention) and the retraction away from it,
    each over most of its range: a constant or reversed piezo is an error, not a curve."""
    span = float(np.max(h) - np.min(h))
    if not span > 0:
        raise SegmentError(f"{curve.label}: the piezo height of the {name} segment is constant")
    net = sign * float(h[-1] - h[0])
    if net < 0.5 * span:
        direction = "decrease" if sign < 0 else "increase"
        raise SegmentError(f"{curve.label}: the piezo height of the {name} segment does not {direction} "
                           f"(net change {h[-1] - h[0]:.3g} m over a range of {span:.3g} m): "
                           "non-monotonic or reversed piezo")


def segment_mask(curve: Curve, name: str) -> np.ndarray:
    """Boolean mask of the points of segment ``name`` ('approach', 'dwell', 'retract')."""
    inverse = {v: k for k, v in SEGMENT_NAMES.items()}
    if name not in inverse:
        raise SegmentError(f"unknown segment {name!r}")
    if "segment" not in curve.derived:
        raise SegmentError(f"{curve.label}: the curve is not segmented yet (run pipeline.segments.segment)")
    return np.asarray(curve.derived["segment"]) == inverse[name]
