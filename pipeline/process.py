"""Processing chain of Pipeline I for one curve (no I/O).

Scope: calibrate -> segment -> baseline -> contact -> separation -> events,
each stage's record kept.  A curve without contact is processed through the
events stage with ``contact.status == "no_contact"`` and no separation.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from .baseline import BaselineRecord, correct_baseline
from .calibration import CalibrationRecord, calibrate
from .contact import ContactResult, find_contact
from .curve import Curve
from .events import EventsRecord, find_events
from .segments import SegmentRecord, segment
from .separation import add_separation

__all__ = ["ProcessOptions", "ProcessedCurve", "process_curve"]


@dataclass(frozen=True)
class ProcessOptions:
    """Options of :func:`process_curve` (all SI)."""

    overrides: Mapping[str, Any] = field(default_factory=dict)
    contact_method: str = "piecewise"
    k_sigma: float = 5.0
    min_points: int = 10
    correct_drag: bool = False
    event_window_points: int = 5
    dwell_tolerance_m: float = 0.0
    #: None (default): the baseline region's end chosen from the data (contact slope and noise, structure-tested:
    #: :func:`pipeline.baseline.correct_baseline`); a number: the fixed rule, this fraction of the approach's height
    #: range left out between the baseline fit and the rough contact
    baseline_margin_fraction: float | None = None


@dataclass(frozen=True, eq=False)
class ProcessedCurve:
    """The processed curve and the records of its stages."""

    curve: Curve
    calibration: CalibrationRecord
    segmentation: SegmentRecord
    baseline: BaselineRecord
    contact: ContactResult
    events: EventsRecord

    def to_dict(self) -> dict:
        return {
            "source_path": self.curve.metadata.source_path,
            "curve_index": self.curve.metadata.curve_index,
            "calibration": self.calibration.to_dict(),
            "segmentation": self.segmentation.to_dict(),
            "baseline": self.baseline.to_dict(),
            "contact": self.contact.to_dict(),
            "events": self.events.to_dict(),
        }


def process_curve(curve: Curve, options: ProcessOptions | None = None) -> ProcessedCurve:
    """Run all stages on a raw curve; errors of the stages propagate (NanodrumError subclasses)."""
    opt = options or ProcessOptions()
    c, cal = calibrate(curve, opt.overrides)
    c, seg = segment(c, min_points=opt.min_points, dwell_tolerance_m=opt.dwell_tolerance_m)
    c, base = correct_baseline(c, margin_fraction=opt.baseline_margin_fraction, k_sigma=opt.k_sigma,
                               correct_drag=opt.correct_drag)
    c, con = find_contact(c, base.noise_N, method=opt.contact_method, k_sigma=opt.k_sigma)
    if "deflection_corrected_m" in c.derived:
        c, _ = add_separation(c, con.height_m if con.ok else None)
    c, ev = find_events(c, base.noise_N, k_sigma=opt.k_sigma, window_points=opt.event_window_points,
                        baseline_region_m=base.region_m)
    return ProcessedCurve(c, cal, seg, base, con, ev)
