"""Baseline correction: offset and tilt of the non-contact part of the approach.

Scope: a robust straight line ``F_base(h) = offset + slope * (h - h_ref)``
(force vs piezo height) fitted to the part of the approach far from the
sample, subtracted from the whole curve; optionally a separate constant offset
of the retraction (hydrodynamic drag shifts approach and retraction in opposite
directions); the baseline noise (robust standard deviation, N).

Algorithm
---------
1. Preliminary Huber fit (IRLS, MAD scale) on the farthest
   ``prelim_fraction`` of the approach height range.
2. Rough contact: walking from the closest point of the approach toward the
   far side, the contact (and an attractive dip next to it) goes on while the
   residual or its moving average lies outside ``k_sigma`` times its noise; it
   ends at the first sustained stretch inside the noise band.  No significant
   force at the end of the approach means no contact: the whole approach is
   baseline.
3. Final Huber fit on the approach points farther than the rough contact plus
   ``margin_fraction`` of the height range (robust to spikes and to an adhesion
   / snap-on dip near contact, which is excluded by the margin or down-weighted).

Steps 1-3 are equivariant: adding ``a + b*h`` to the raw signal leaves the
corrected force unchanged (up to rounding).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import math

import numpy as np

from nanodrum.errors import check_positive

from .curve import Curve
from .errors import BaselineError, CurveDataError
from .segments import segment_mask

__all__ = ["robust_scale", "huber_line", "BaselineRecord", "correct_baseline"]

_MAD_TO_SIGMA = 1.482602218505602


def robust_scale(residuals) -> float:
    """Robust standard deviation: 1.4826 * median absolute deviation from the median."""
    r = np.asarray(residuals, dtype=float)
    if r.size == 0:
        return float("nan")
    return float(_MAD_TO_SIGMA * np.median(np.abs(r - np.median(r))))


def huber_line(x, y, c: float = 1.345, max_iter: int = 100, rtol: float = 1e-12):
    """Huber M-estimate of ``y = a + b*x`` by iteratively reweighted least squares.

    Returns ``(a, b, scale, weights, iterations, converged)``; ``scale`` is the
    robust std of the final residuals.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.size < 3:
        raise BaselineError(f"need >= 3 points for a line fit, got {x.size}")
    A = np.column_stack([np.ones_like(x), x])
    w = np.ones_like(x)
    coef = np.linalg.lstsq(A, y, rcond=None)[0]
    converged = False
    it = 0
    tiny = np.finfo(float).tiny
    yscale = max(float(np.max(np.abs(y))), tiny)  # the convergence scales (constant over the iterations)
    xscale = max(float(np.max(np.abs(x))), tiny)
    for it in range(1, max_iter + 1):
        r = y - A @ coef
        scale = robust_scale(r)
        if not scale > 0:
            scale = float(np.std(r)) or tiny
        ar = np.abs(r)
        w = np.where(ar <= c * scale, 1.0, c * scale / np.maximum(ar, tiny))
        sw = np.sqrt(w)
        new = np.linalg.lstsq(A * sw[:, None], y * sw, rcond=None)[0]
        done = abs(new[0] - coef[0]) <= rtol * yscale and abs(new[1] - coef[1]) * xscale <= rtol * yscale
        coef = new
        if done:
            converged = True
            break
    r = y - A @ coef
    return float(coef[0]), float(coef[1]), robust_scale(r), w, it, converged


def _rough_contact(r, scale: float, k_sigma: float) -> int | None:
    """Index (far->near ordered residuals) where the non-baseline part begins, or None.

    Walking from the near end toward the far side, the non-baseline part goes on
    while the residual, or its moving average over ``w`` points, deviates by more
    than ``k_sigma`` times the noise (of a point, resp. of the average) in either
    direction; it ends at the first stretch of ``3 w`` *quiet* points — inside the
    noise band with the moving average within 2 noise-of-the-average of zero — so
    that an attractive dip next to the contact is excluded too (the zero crossing
    between the repulsive part and a dip is inside the k_sigma band but not quiet).
    When no quiet stretch leaves at least a fifth of the approach on the far side
    (drifting or correlated real baselines), the stretch need only be inside the band.
    """
    n = r.size
    if not scale > 0:
        scale = float(np.std(r)) or np.finfo(float).tiny
    if r[-1] <= k_sigma * scale and np.mean(r[-max(5, n // 50):]) <= k_sigma * scale / np.sqrt(max(5, n // 50)):
        return None
    w = max(5, n // 100)
    rs = np.convolve(r, np.ones(w) / w, mode="same")
    outside = (np.abs(r) > k_sigma * scale) | (np.abs(rs) > k_sigma * scale / np.sqrt(w))
    quiet = ~outside & (np.abs(rs) < 2.0 * scale / np.sqrt(w))

    def walk(inside):
        run, last_out = 0, n - 1
        for i in range(n - 1, -1, -1):
            if outside[i]:
                last_out, run = i, 0
            elif not inside[i]:
                run = 0
            else:
                run += 1
                if run >= 3 * w:
                    return last_out, True
        return last_out, False
    strict, found = walk(quiet)
    if found and strict >= max(3 * w, n // 5):
        return strict
    # no quiet stretch leaves a fifth of the approach (correlated noise, drift): the band rule alone
    return walk(~outside)[0]


@dataclass(frozen=True)
class BaselineRecord:
    """What :func:`correct_baseline` did (forces in N, heights in m)."""

    stage: str
    method: str
    offset_N: float
    slope_N_per_m: float
    reference_height_m: float
    noise_N: float
    n_points: int
    n_downweighted: int
    region_m: tuple
    rough_contact_height_m: float | None
    drag_offset_N: float
    iterations: int
    converged: bool
    # covariance of (offset, slope) of the final fit (weighted least squares at the Huber weights):
    # the baseline's own uncertainty, common to every corrected point
    offset_stderr_N: float = math.nan
    slope_stderr_N_per_m: float = math.nan
    offset_slope_covariance_N2_per_m: float = math.nan

    def to_dict(self) -> dict:
        d = asdict(self)
        d["region_m"] = list(self.region_m)
        return d

    def line(self, height_m) -> np.ndarray:
        """The fitted baseline at ``height_m`` (N)."""
        return self.offset_N + self.slope_N_per_m * (np.asarray(height_m, dtype=float) - self.reference_height_m)

    def line_stderr(self, height_m) -> np.ndarray:
        """Standard error of the fitted baseline at ``height_m`` (N): the error every corrected force
        there shares (it grows with the distance extrapolated from the fitted region)."""
        x = np.asarray(height_m, dtype=float) - self.reference_height_m
        v = (self.offset_stderr_N ** 2 + 2.0 * x * self.offset_slope_covariance_N2_per_m
             + (x * self.slope_stderr_N_per_m) ** 2)
        return np.sqrt(np.maximum(v, 0.0))


def correct_baseline(curve: Curve, prelim_fraction: float = 0.3, margin_fraction: float = 0.05,
                     k_sigma: float = 5.0, min_points: int = 20, correct_drag: bool = False,
                     drag_fraction: float = 0.3) -> tuple[Curve, BaselineRecord]:
    """Fit and subtract the baseline; adds ``baseline_N``, ``force_corrected_N``
    (and ``deflection_corrected_m`` when the spring constant is known).

    Needs a calibrated (``force_N``) and segmented curve.
    """
    check_positive("prelim_fraction", prelim_fraction)
    check_positive("k_sigma", k_sigma)
    if "force_N" not in curve.derived:
        raise CurveDataError(f"{curve.label}: calibrate the curve before the baseline correction")
    app = segment_mask(curve, "approach")
    h_all = np.asarray(curve["height_m"], dtype=float)
    f_all = np.asarray(curve.derived["force_N"], dtype=float)
    h, f = h_all[app], f_all[app]
    h_max, h_min = float(np.max(h)), float(np.min(h))
    span = h_max - h_min
    if not span > 0:
        raise BaselineError(f"{curve.label}: the approach has no height range")
    h_ref = float(np.median(h))
    # 1. preliminary fit on the far part
    far = h >= h_max - prelim_fraction * span
    if np.count_nonzero(far) < min_points:
        raise BaselineError(f"{curve.label}: only {np.count_nonzero(far)} far approach points (need {min_points})")
    a0, b0, s0, *_ = huber_line(h[far] - h_ref, f[far])
    # 2. rough contact from the contact end of the approach
    r = f - (a0 + b0 * (h - h_ref))
    order = np.argsort(-h, kind="stable")  # far -> near
    rough = _rough_contact(r[order], s0, k_sigma)
    if rough is not None:
        rough = float(h[order][rough])
        region = h > rough + margin_fraction * span
    else:
        region = np.ones_like(h, dtype=bool)
    n_region = int(np.count_nonzero(region))
    if n_region < min_points:
        raise BaselineError(
            f"{curve.label}: only {n_region} non-contact approach points (need {min_points}); "
            "contact starts too early in the approach")
    # 3. final fit
    a, b, noise, w, it, conv = huber_line(h[region] - h_ref, f[region])
    A = np.column_stack([np.ones(n_region), h[region] - h_ref])
    try:
        cov = noise ** 2 * np.linalg.inv(A.T @ (A * w[:, None]))
    except np.linalg.LinAlgError:
        cov = np.full((2, 2), np.nan)
    base_all = a + b * (h_all - h_ref)
    corrected = f_all - base_all
    drag = 0.0
    if correct_drag:
        ret = segment_mask(curve, "retract")
        hr = h_all[ret]
        far_r = hr >= np.max(hr) - drag_fraction * (np.max(hr) - np.min(hr))
        if np.count_nonzero(far_r) >= min_points:
            drag = float(np.median(corrected[ret][far_r]))
            corrected = corrected - np.where(ret, drag, 0.0)
    rec = BaselineRecord(
        stage="baseline",
        method="huber-irls",
        offset_N=a,
        slope_N_per_m=b,
        reference_height_m=h_ref,
        noise_N=noise,
        n_points=n_region,
        n_downweighted=int(np.count_nonzero(w < 1.0)),
        region_m=(float(np.min(h[region])), float(np.max(h[region]))),
        rough_contact_height_m=rough,
        drag_offset_N=drag,
        iterations=it,
        converged=conv,
        offset_stderr_N=float(np.sqrt(cov[0, 0])),
        slope_stderr_N_per_m=float(np.sqrt(cov[1, 1])),
        offset_slope_covariance_N2_per_m=float(cov[0, 1]),
    )
    cols = {"baseline_N": base_all, "force_corrected_N": corrected}
    k = curve.metadata.spring_constant_N_per_m
    if k is not None:
        cols["deflection_corrected_m"] = corrected / k
    return curve.with_derived(rec.to_dict(), **cols), rec
