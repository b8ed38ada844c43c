"""Adhesion events: snap-on on the approach, snap-off / rupture on the retraction.

Scope: on the baseline-corrected force (N) with baseline noise ``sigma`` (N):

* **jumps**: a step detector compares the means of ``window_points`` points
  before and after each index; ``z = (after - before) / (sigma * sqrt(2/w))``.
  Local extrema with ``|z| >= k_sigma * c`` (at least ``w`` points apart) are
  jumps; ``c`` (``step_score_scale``, >= 1) is the robust spread of ``z`` on the
  baseline part of the approach when its range is given, else 1.
* **snap-off events** (retraction, time order): upward jumps preceded (within
  ``w`` points) by a force below ``-k_sigma * sigma``.  Each event reports the
  adhesion peak = the last point before the jump (position, force < 0; for a
  ramp this is the force minimum, for a tether plateau its end) and the size of the
  jump (``step_N`` > 0: mean force of the ``w`` points after the jump minus the
  peak force).  Several events per curve (membrane tethers) are kept.
* **snap-on** (approach): downward jumps that end below ``-k_sigma * sigma``
  (jump to contact); the minimum after the jump is reported, ``step_N`` < 0
  is that minimum minus the mean of the ``w`` points before the jump.
* **pull-off force**: the most negative corrected force on the retraction
  (``pull_off_force_N`` < 0, attractive); ``None`` unless below
  ``-k_sigma * sigma``.
* **adhesion work** (J, >= 0): ``-integral min(F, 0) dz`` over the retraction
  dip, from where the force first turns negative after contact to where it
  returns to zero after the pull-off point and the last event; ``z`` is the
  tip-sample separation when known, else the piezo height (``distance_column``).

Nothing is reported that is not significant against the noise.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.signal import find_peaks

from nanodrum.errors import check_positive

from .baseline import robust_scale
from .curve import Curve
from .errors import CurveDataError
from .segments import segment_mask

__all__ = ["AdhesionEvent", "EventsRecord", "step_scores", "detect_jumps", "null_scale", "find_events"]


@dataclass(frozen=True)
class AdhesionEvent:
    """One event.  ``kind``: 'snap_on' or 'snap_off'.  Forces relative to the baseline."""

    kind: str
    index: int
    height_m: float
    separation_m: float | None
    force_N: float
    step_N: float
    significance: float

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class EventsRecord:
    """What :func:`find_events` found."""

    stage: str
    noise_N: float
    k_sigma: float
    window_points: int
    distance_column: str
    step_score_scale: float
    snap_on: list = field(default_factory=list)
    snap_off: list = field(default_factory=list)
    pull_off_force_N: float | None = None
    pull_off_height_m: float | None = None
    pull_off_separation_m: float | None = None
    min_retract_force_N: float | None = None
    adhesion_work_J: float = 0.0

    @property
    def n_events(self) -> int:
        return len(self.snap_off)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["n_events"] = self.n_events
        return d


def step_scores(force_N, noise_N: float, window_points: int) -> np.ndarray:
    """z-score of a step at each index (mean of w after minus mean of w before); NaN near the ends."""
    y = np.asarray(force_N, dtype=float)
    w = int(window_points)
    z = np.full(y.size, np.nan)
    if y.size < 2 * w:
        return z
    c = np.concatenate([[0.0], np.cumsum(y)])
    i = np.arange(w, y.size - w + 1)
    before = (c[i] - c[i - w]) / w
    after = (c[i + w] - c[i]) / w
    z[i] = (after - before) / (noise_N * np.sqrt(2.0 / w))
    return z


def detect_jumps(force_N, noise_N: float, window_points: int = 5, k_sigma: float = 5.0,
                 direction: int = +1) -> list[tuple[int, float]]:
    """Indices (first point after the step) and z of significant steps up (+1) or down (-1)."""
    z = step_scores(force_N, noise_N, window_points)
    s = np.nan_to_num(direction * z, nan=-np.inf)
    peaks, props = find_peaks(s, height=k_sigma, distance=max(int(window_points), 1))
    return [(int(p), float(direction * z[p])) for p in peaks]


def _dist_at(dist, i):
    return None if dist is None else float(dist[i])


def null_scale(curve: Curve, noise_N: float, window_points: int, region_m) -> float:
    """Robust std of the step scores on the baseline part of the approach (>= 1).

    For white noise it is 1; correlated noise or a periodic disturbance makes it
    larger, and dividing the scores by it keeps the false-event rate in check.
    """
    app = np.flatnonzero(segment_mask(curve, "approach"))
    h = np.asarray(curve["height_m"], dtype=float)[app]
    sel = (h >= region_m[0]) & (h <= region_m[1])
    f = np.asarray(curve.derived["force_corrected_N"], dtype=float)[app][sel]
    z = step_scores(f, noise_N, window_points)
    z = z[np.isfinite(z)]
    if z.size < 20:
        return 1.0
    return max(1.0, robust_scale(z))


def find_events(curve: Curve, noise_N: float, k_sigma: float = 5.0, window_points: int = 5,
                baseline_region_m=None) -> tuple[Curve, EventsRecord]:
    """Stage: snap-on, snap-off events, pull-off force and adhesion work (needs ``force_corrected_N``).

    ``baseline_region_m`` (height range of the baseline fit, e.g.
    ``BaselineRecord.region_m``): when given, the step scores are calibrated
    against their spread there (:func:`null_scale`), so that correlated noise
    does not produce events.
    """
    sigma = check_positive("noise_N", noise_N)
    k_sigma = check_positive("k_sigma", k_sigma)
    w = int(window_points)
    if w < 1:
        raise CurveDataError("window_points must be >= 1")
    if "force_corrected_N" not in curve.derived:
        raise CurveDataError(f"{curve.label}: correct the baseline before detecting events")
    f_all = np.asarray(curve.derived["force_corrected_N"], dtype=float)
    h_all = np.asarray(curve["height_m"], dtype=float)
    sep_all = np.asarray(curve.derived["separation_m"], dtype=float) if "separation_m" in curve.derived else None
    thr = k_sigma * sigma
    zscale = null_scale(curve, sigma, w, baseline_region_m) if baseline_region_m is not None else 1.0
    z_k = k_sigma * zscale

    # snap-on on the approach
    app_idx = np.flatnonzero(segment_mask(curve, "approach"))
    fa = f_all[app_idx]
    snap_on = []
    for p, z in detect_jumps(fa, sigma, w, z_k, direction=-1):
        seg = fa[p:p + 2 * w]
        j = p + int(np.argmin(seg))
        if fa[j] < -thr:
            gi = int(app_idx[j])
            step = float(fa[j] - np.mean(fa[max(p - w, 0):p]))
            snap_on.append(AdhesionEvent("snap_on", gi, float(h_all[gi]), _dist_at(sep_all, gi), float(fa[j]),
                                         step, z).to_dict())

    # snap-off on the retraction (time order)
    ret_idx = np.flatnonzero(segment_mask(curve, "retract"))
    fr = f_all[ret_idx]
    snap_off = []
    for p, z in detect_jumps(fr, sigma, w, z_k, direction=+1):
        j = p - 1  # rupture: last point before the jump
        lo = max(p - w, 0)
        if np.min(fr[lo:p]) < -thr:
            gi = int(ret_idx[j])
            step = float(np.mean(fr[p:p + w]) - fr[j])
            snap_off.append(AdhesionEvent("snap_off", gi, float(h_all[gi]), _dist_at(sep_all, gi), float(fr[j]),
                                          step, z).to_dict())

    # pull-off force and adhesion work
    j_min = int(np.argmin(fr))
    f_min = float(fr[j_min])
    pull, pull_h, pull_s, work = None, None, None, 0.0
    dist_name = "separation_m" if sep_all is not None else "height_m"
    z_all = sep_all if sep_all is not None else h_all
    if f_min < -thr:
        gi = int(ret_idx[j_min])
        pull, pull_h, pull_s = f_min, float(h_all[gi]), _dist_at(sep_all, gi)
        # dip: from the last non-negative point before the minimum to the first
        # non-negative point after the minimum and after the last event
        last_event = max([j_min] + [int(np.searchsorted(ret_idx, e["index"])) for e in snap_off])
        nonneg = np.flatnonzero(fr[:j_min] >= 0)
        start = int(nonneg[-1]) if nonneg.size else 0
        after = np.flatnonzero(fr[last_event:] >= 0)
        stop = last_event + int(after[0]) if after.size else fr.size - 1
        zr = z_all[ret_idx][start:stop + 1]
        neg = np.minimum(fr[start:stop + 1], 0.0)
        work = float(abs(np.trapezoid(-neg, zr)))
    rec = EventsRecord(
        stage="events",
        noise_N=sigma,
        k_sigma=k_sigma,
        window_points=w,
        distance_column=dist_name,
        step_score_scale=zscale,
        snap_on=snap_on,
        snap_off=snap_off,
        pull_off_force_N=pull,
        pull_off_height_m=pull_h,
        pull_off_separation_m=pull_s,
        min_retract_force_N=f_min,
        adhesion_work_J=work,
    )
    return curve.with_derived(rec.to_dict()), rec
