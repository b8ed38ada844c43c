"""Baseline correction: offset and tilt of the non-contact part of the approach.

Scope: a robust straight line ``F_base(h) = offset + slope * (h - h_ref)``
(force vs piezo height) fitted to the part of the approach far from the
sample, subtracted from the whole curve; optionally a separate constant offset
of the retraction (hydrodynamic drag shifts approach and retraction in opposite
directions); the baseline noise (robust standard deviation, N) and the line's
covariance, both from the final region.

Algorithm
---------
1. Preliminary Huber fit (IRLS, MAD scale), grown from the far end in
   distance: it starts on the farthest ``start_fraction`` of the approach height
   range and takes the next ``grow_fraction`` slab while that slab agrees with
   the line (fewer than 10 % of its points outside ``k_sigma`` noise; its mean
   residual's z is recorded, not used: real baselines' noise is correlated),
   up to ``prelim_fraction``.
   A curve whose contact (or snap-on) begins inside the farthest 30 % thus keeps
   its preliminary line off the contact.
2. Rough contact: walking from the closest point of the approach toward the
   far side, the contact (and an attractive dip next to it) goes on while the
   residual or its moving average lies outside ``k_sigma`` times its noise; it
   ends at the first sustained stretch inside the noise band.  No significant
   force at the end of the approach means no contact: the whole approach is
   baseline.
3. Region end, from the data (default, ``margin_fraction=None``): the rough
   contact ``h_r`` lies where the contact force became detectable, not where it
   began.  A line fitted to the contact side below ``h_r`` (from where its moving
   average last leaves the band of 2 noise-of-the-average, ``h_s <= h_r``, down to
   where the force reaches ``2 k_sigma`` noise) gives the force ``F_r`` at ``h_s`` and
   the contact slope ``s``; the onset ``h_0 = h_s + delta``, ``delta = F_r/|s|`` (0 when
   the line at ``h_s`` is on the baseline's side of zero) holds for a linear onset,
   ``h_s + 2 delta`` for a convex one up to ``F ~ d^2``.  The region ends at
   ``max(h_s + 2 delta + buffer_noise * noise/|s|, h_r + 3 steps)`` (the second term: the height
   over which the contact force changes by ``buffer_noise`` single-point noise
   units, i.e. the onset's height resolution at this noise and slope), at least
   three sampling steps; the onset's statistical stderr from the window fit
   (propagated from ``F_r`` and ``s``, inflated for the residuals' lag-1
   autocorrelation) is recorded, and is small against that.  A jump
   (``F_r`` beyond ``k_sigma`` noise: snap-on) has ``delta = 0`` and the slope
   ``max(|s|, F_r/step)``.
   A contact side whose force does not grow significantly toward the sample
   gets the fixed margin ``fallback_margin_fraction`` with ``status == "warning"``;
   a buffer above ``max_buffer_fraction`` of the range or above half of the
   approach beyond the rough contact (a very gradual onset, a dip, drift) is
   capped there, also with a warning.
4. Structure test of the region (:func:`region_structure`): the Huber line's
   residuals against the measured noise — the quadratic term of a
   ``1, x, x^2`` fit and a step of the region's nearest ``near_fraction`` (in
   height) against the line through the rest, both as z statistics whose
   standard errors are inflated by ``sqrt((1 + rho)/(1 - rho))`` for the lag-1
   autocorrelation ``rho >= 0`` of the residuals (real instruments' noise is
   correlated at their sampling rate; white noise: factor ~1).  The Durbin-Watson
   statistic is recorded too.  A region
   with ``|z| > structure_z`` is shrunk from its near end in steps of
   ``shrink_step`` of its length (at most ``max_shrink``); the first region that
   passes is used.  When none passes, the unshrunk region is used with
   ``status == "warning"`` and the statistics in the message (never silently).
   With a fixed ``margin_fraction`` the region is ``h > h_r + margin * span`` as
   before; its test statistics are recorded and a failure is a warning.
5. Final Huber fit on the region (robust to spikes); noise, covariance of
   (offset, slope) at its weights.

Every step is equivariant: adding ``a + b*h`` to the raw signal leaves the
corrected force, the region and its statistics unchanged (up to rounding).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import math

import numpy as np

from nanodrum.errors import check_positive

from .curve import Curve
from .errors import BaselineError, CurveDataError
from .segments import segment_mask

__all__ = ["robust_scale", "huber_line", "region_structure", "BaselineRecord", "correct_baseline"]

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


def _line_cov(x, w, scale):
    """Covariance of (offset, slope) of a weighted line fit at weights ``w`` and noise ``scale``."""
    A = np.column_stack([np.ones_like(x), x])
    try:
        return scale ** 2 * np.linalg.inv(A.T @ (A * w[:, None]))
    except np.linalg.LinAlgError:
        return np.full((2, 2), np.nan)


def _ar1(r_sorted):
    """Lag-1 autocorrelation of residuals in height order (after removing their moving average) and the AR(1)
    stderr inflation of a mean / slope, ``sqrt((1 + rho)/(1 - rho))`` with ``rho`` clipped to [0, 0.9]."""
    r = np.asarray(r_sorted, float)
    # short-range (sampling-rate) correlation only: a smooth structure is removed first by a moving average over
    # ~5 % of the points, so that a wave or an onset stays structure instead of counting as correlated noise
    W = max(11, (r.size // 20) | 1)
    if r.size > 2 * W:
        pad = np.pad(r, W // 2, mode="edge")
        r = r - np.convolve(pad, np.ones(W) / W, mode="valid")
    r = r - r.mean()
    ss = float(np.sum(r * r))
    rho = float(np.sum(r[1:] * r[:-1]) / ss) if ss > 0 and r.size > 2 else 0.0
    rc = min(max(rho, 0.0), 0.9)
    return rho, math.sqrt((1.0 + rc) / (1.0 - rc))


def region_structure(x, r, w, scale, near_fraction: float = 0.2) -> dict:
    """Structure of line-fit residuals ``r`` (at heights ``x``, Huber weights ``w``) against the noise ``scale``.

    * ``quadratic_z``: the ``x^2`` coefficient of a weighted ``1, x, x^2`` fit of ``r`` over its standard error;
    * ``near_end_z``: the coefficient of a step on the lowest ``near_fraction`` of the height range (the end next
      to the contact) in a weighted ``1, x, step`` fit, over its standard error: is the near end off the line
      through the rest?
    * ``durbin_watson``: sum of squared successive differences (in height order) over the sum of squares (2 for
      white noise; recorded, not used to decide).
    Standard errors are ``scale`` (the measured noise) times the weighted least-squares factor times the AR(1)
    inflation ``sqrt((1 + rho)/(1 - rho))`` of the residuals' lag-1 autocorrelation ``rho`` (clipped to [0, 0.9]).
    """
    x = np.asarray(x, float)
    r = np.asarray(r, float)
    w = np.asarray(w, float)
    out = {"n": int(x.size), "quadratic_z": math.nan, "near_end_z": math.nan, "durbin_watson": math.nan,
           "near_fraction": near_fraction}
    if x.size < 6 or not scale > 0 or not np.ptp(x) > 0:
        return out
    t = (x - x.mean()) / np.ptp(x)
    sw = np.sqrt(w)
    rho, infl = _ar1(r[np.argsort(x, kind="stable")])
    out.update(lag1_autocorrelation=rho, stderr_inflation=infl)
    for key, col in (("quadratic_z", t ** 2), ("near_end_z", (x <= x.min() + near_fraction * np.ptp(x)) * 1.0)):
        if key == "near_end_z" and not (0 < col.sum() < x.size - 2):
            continue
        A = np.column_stack([np.ones_like(t), t, col])
        try:
            cov = np.linalg.inv(A.T @ (A * w[:, None]))
        except np.linalg.LinAlgError:
            continue
        coef = np.linalg.lstsq(A * sw[:, None], r * sw, rcond=None)[0]
        out[key] = float(coef[2] / (infl * scale * math.sqrt(cov[2, 2]))) if cov[2, 2] > 0 else math.nan
    o = np.argsort(x, kind="stable")
    ss = float(np.sum(r ** 2))
    if ss > 0:
        out["durbin_watson"] = float(np.sum(np.diff(r[o]) ** 2) / ss)
    return out


def _grow_prelim(dist, x, f, span, start_fraction, grow_fraction, prelim_fraction, k_sigma, min_points):
    """The preliminary far region grown in distance from the far end (module doc, step 1).

    Returns (mask, (a, b, scale), record)."""
    n_min = min(max(min_points, 3), dist.size)
    L = max(start_fraction * span, float(np.sort(dist)[n_min - 1]))
    L_max = max(prelim_fraction * span, L)
    cur = dist <= L
    a, b, s, w, *_ = huber_line(x[cur], f[cur])
    stop = None
    while L < L_max:
        L_new = min(L + grow_fraction * span, L_max)
        slab = (dist > L) & (dist <= L_new)
        n_s = int(np.count_nonzero(slab))
        if n_s >= 3 and s > 0:
            r = f[slab] - (a + b * x[slab])
            cov = _line_cov(x[cur], w, s)
            xm = float(np.mean(x[slab]))
            v_line = cov[0, 0] + 2 * xm * cov[0, 1] + xm * xm * cov[1, 1]
            z = float(np.mean(r) / math.sqrt(s * s / n_s + max(v_line, 0.0)))
            frac_out = float(np.mean(np.abs(r) > k_sigma * s))
            if frac_out > 0.1:
                stop = {"distance_m": L, "slab_mean_z": z, "slab_fraction_outside": frac_out}
                break
        L = L_new
        cur = dist <= L
        a, b, s, w, *_ = huber_line(x[cur], f[cur])
    rec = {"distance_from_far_end_m": L, "stopped": stop is not None, "stop": stop}
    return cur, (a, b, s), rec


def _contact_side(hd, rd, i_r, scale, k_sigma, win):
    """Contact slope and onset distance from the contact side just below the rough contact (module doc, step 3).

    ``hd``, ``rd``: heights and residuals ordered far -> near; ``i_r``: index of the rough contact."""
    n = hd.size
    rs = np.convolve(rd, np.ones(win) / win, mode="same")
    big = np.flatnonzero(np.abs(rs[i_r + 2 * win:]) >= 2 * k_sigma * scale)
    end = i_r + 2 * win + int(big[0]) if big.size else n
    end = min(max(end, i_r + 5), n)
    # the window starts where the contact side's moving average last entered (walking back from ``end`` toward the
    # far side) the band of 2 noise-of-the-average around zero: a noise excursion that kept the rough contact's
    # walk going above the real onset is not part of it
    sgn0 = math.copysign(1.0, float(np.mean(rd[max(end - win, i_r):end])))
    lim = 2.0 * scale / math.sqrt(win)
    inside = np.flatnonzero(sgn0 * rs[i_r:end] <= lim)
    i_s = i_r + int(inside[-1]) + 1 if inside.size else i_r
    if end - i_s < 5:
        i_s = max(i_r, end - 5)
    hs, fs = hd[i_s:end], rd[i_s:end]
    out = {"window_m": [float(hs.min()), float(hs.max())] if hs.size else None, "n_points": int(hs.size),
           "start_height_m": float(hd[i_s]) if i_s < n else None}
    if hs.size < 3 or not np.ptp(hs) > 0:
        out.update(usable=False, reason=f"only {hs.size} contact-side points below the rough contact")
        return out
    (s, c0), V = np.polyfit(hs - hd[i_s], fs, 1, cov="unscaled")
    res = fs - (c0 + s * (hs - hd[i_s]))
    _, infl = _ar1(res[::-1])
    var_res = float(np.sum(res ** 2)) / max(hs.size - 2, 1) * infl ** 2
    s_se = math.sqrt(max(V[0, 0], 0.0) * var_res)
    F_se = math.sqrt(max(V[1, 1], 0.0) * var_res)
    F_r = float(c0)
    # the contact force's sign: that of the contact side's mean force (F_r, at the window's start, may lie on
    # either side of zero)
    sgn = math.copysign(1.0, float(np.mean(fs)))
    F_on = F_r * sgn   # > 0: the line at the window's start is already on the contact's side of zero
    jump = F_on > k_sigma * scale
    # |F| grows toward the sample (dF/dh of the opposite sign of F), significantly (3 stderr)
    rising = float(s) * sgn < 0 and abs(float(s)) > 3.0 * s_se
    out.update(slope_N_per_m=float(s), slope_stderr_N_per_m=s_se, force_at_start_N=F_r,
               force_at_start_stderr_N=F_se, jump=bool(jump), rising=bool(rising))
    if not (rising or jump):
        out.update(usable=False, reason="the contact-side force does not grow significantly toward the sample")
        return out
    step = float(np.median(np.abs(np.diff(hd)))) if n > 1 else 0.0
    s_eff = max(abs(float(s)), F_on / step if jump and step > 0 else 0.0)
    if not s_eff > 0:
        out.update(usable=False, reason="zero contact slope")
        return out
    delta = 0.0 if jump else max(F_on, 0.0) / s_eff
    # se of h_0 = h_r + F_r/|s| (first order in the window fit's errors); a jump is placed to one step
    se_h0 = step if jump else math.sqrt(F_se ** 2 + (delta * s_se) ** 2) / s_eff
    out.update(usable=True, onset_distance_m=delta, onset_stderr_m=se_h0, effective_slope_N_per_m=s_eff,
               step_m=step)
    return out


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
    #: "ok", or "warning" (the region failed its structure test, or its end could not be set from the data: see
    #: ``message``)
    status: str = "ok"
    message: str = ""
    #: how the region's end was chosen: "data" (contact slope and noise, structure-tested) or "fixed-margin"
    region_method: str = "fixed-margin"
    #: what chose the region: preliminary growth, contact side (slope, onset distance, buffer), structure test
    #: statistics of every region tried and of the final one
    region_choice: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def covariance(self) -> np.ndarray:
        """Covariance matrix of (offset at ``reference_height_m`` [N], slope [N/m])."""
        c = self.offset_slope_covariance_N2_per_m
        return np.array([[self.offset_stderr_N ** 2, c], [c, self.slope_stderr_N_per_m ** 2]])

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


def correct_baseline(curve: Curve, prelim_fraction: float = 0.3, margin_fraction: float | None = None,
                     k_sigma: float = 5.0, min_points: int = 20, correct_drag: bool = False,
                     drag_fraction: float = 0.3, start_fraction: float = 0.1, grow_fraction: float = 0.05,
                     buffer_noise: float = 2.0, structure_z: float = 3.0, near_fraction: float = 0.2,
                     shrink_step: float = 0.05, max_shrink: int = 10,
                     fallback_margin_fraction: float = 0.05, max_buffer_fraction: float = 0.3) -> tuple[Curve, BaselineRecord]:
    """Fit and subtract the baseline; adds ``baseline_N``, ``force_corrected_N``
    (and ``deflection_corrected_m`` when the spring constant is known).

    Needs a calibrated (``force_N``) and segmented curve.  ``margin_fraction=None`` (default): the region's end
    from the data (module doc, steps 3-4); a number: the fixed rule ``h > rough contact + margin * span``.
    """
    check_positive("prelim_fraction", prelim_fraction)
    check_positive("k_sigma", k_sigma)
    check_positive("structure_z", structure_z)
    if margin_fraction is not None and not margin_fraction >= 0:
        raise ValueError(f"margin_fraction must be >= 0 or None, got {margin_fraction!r}")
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
    x = h - h_ref
    # 1. preliminary fit on the far part, grown from the far end
    far_all = h >= h_max - prelim_fraction * span
    if np.count_nonzero(far_all) < min_points:
        raise BaselineError(f"{curve.label}: only {np.count_nonzero(far_all)} far approach points (need {min_points})")
    far, (a0, b0, s0), prelim = _grow_prelim(h_max - h, x, f, span, start_fraction, grow_fraction,
                                             prelim_fraction, k_sigma, min_points)
    prelim["region_m"] = [float(np.min(h[far])), h_max]
    # 2. rough contact from the contact end of the approach
    r = f - (a0 + b0 * x)
    order = np.argsort(-h, kind="stable")  # far -> near
    hd, rd = h[order], r[order]
    i_rough = _rough_contact(rd, s0, k_sigma)
    choice = {"preliminary": prelim}
    notes = []
    status = "ok"
    rough = None
    if i_rough is None:
        h_end, strict = -math.inf, False
        choice["end"] = {"rule": "no contact: the whole approach"}
    else:
        rough = float(hd[i_rough])
        if margin_fraction is not None:
            buffer = margin_fraction * span
            choice["end"] = {"rule": f"fixed margin {margin_fraction:g} of the approach range", "buffer_m": buffer}
        else:
            side = _contact_side(hd, rd, i_rough, s0 if s0 > 0 else float(np.std(rd)), k_sigma,
                                 max(5, hd.size // 100))
            if side["usable"]:
                res_h = s0 / side["effective_slope_N_per_m"]   # height over which the onset force changes by 1 noise
                # from the window's start (at or below the rough contact), never ending below the rough contact
                buffer = max(side["start_height_m"] - rough + 2.0 * side["onset_distance_m"] + buffer_noise * res_h,
                             3.0 * side["step_m"])
                choice["end"] = {"rule": "contact side's start + 2 onset distance + buffer_noise * noise / contact slope",
                                 "buffer_m": buffer, "height_resolution_m": res_h, "buffer_noise": buffer_noise,
                                 "contact_side": side}
                cap = min(max_buffer_fraction * span, 0.5 * (h_max - rough))
                if buffer > cap:
                    status = "warning"
                    notes.append(f"the contact's onset is too gradual for the data rule (contact slope "
                                 f"{side['slope_N_per_m']:.3g} N/m, buffer {buffer:.3g} m): buffer capped at "
                                 f"{cap:.3g} m (min of {max_buffer_fraction:g} of the approach range and half the "
                                 "approach above the rough contact)")
                    buffer = cap
                    choice["end"].update(buffer_m=buffer, capped=True)
            else:
                buffer = fallback_margin_fraction * span
                status = "warning"
                notes.append(f"region end not set from the data ({side['reason']}); fixed margin "
                             f"{fallback_margin_fraction:g} of the approach range used")
                choice["end"] = {"rule": "fallback: fixed margin", "buffer_m": buffer, "contact_side": side}
        h_end, strict = rough + buffer, True
    region0 = h > h_end if strict else np.ones_like(h, dtype=bool)
    if np.count_nonzero(region0) < min_points and rough is not None:
        above = h > rough
        if np.count_nonzero(above) < min_points:
            raise BaselineError(
                f"{curve.label}: only {np.count_nonzero(above)} non-contact approach points (need {min_points}); "
                "contact starts too early in the approach")
        h_end = float(np.sort(h[above])[-min_points]) - 0.5 * float(np.median(np.abs(np.diff(hd))))
        region0 = h > h_end
        status = "warning"
        notes.append(f"the region's buffer above the rough contact left fewer than {min_points} points: the "
                     f"farthest {min_points} used (they may lie in the contact's onset)")
    # 3-4. structure test; shrink from the near end (data rule only)
    lo0 = float(np.min(h[region0]))
    length0 = h_max - lo0
    tried = []
    chosen = None
    n_try = max_shrink + 1 if margin_fraction is None else 1
    for kk in range(n_try):
        region = region0 & (h >= lo0 + kk * shrink_step * length0)
        if np.count_nonzero(region) < min_points:
            break
        fit = huber_line(x[region], f[region])
        st = region_structure(x[region], f[region] - (fit[0] + fit[1] * x[region]), fit[3], fit[2], near_fraction)
        st["region_low_m"] = float(np.min(h[region]))
        # a statistic that could not be computed (nan) does not fail the test
        passed = bool(not abs(st["quadratic_z"]) > structure_z and not abs(st["near_end_z"]) > structure_z)
        st["passed"] = passed
        tried.append(st)
        if kk == 0:
            unshrunk = (fit, st)
        if passed:
            chosen = (region, fit, kk, st)
            break
    if chosen is None:
        region = region0   # = the first region tried (lo0 is region0's lowest height)
        fit, final = unshrunk if tried else (huber_line(x[region], f[region]), None)
        status = "warning"
        t0 = tried[0] if tried else {}
        notes.append(
            ("the fixed-margin region" if margin_fraction is not None else
             f"no region passed the structure test (|z| <= {structure_z:g}) in {len(tried)} tried; the unshrunk one")
            + f" shows structure against the measured noise: quadratic z {t0.get('quadratic_z', math.nan):.2f}, "
            f"near-end z {t0.get('near_end_z', math.nan):.2f}, Durbin-Watson {t0.get('durbin_watson', math.nan):.2f}"
            + ("" if margin_fraction is not None else " (used)"))
        shrunk = 0
    else:
        region, fit, shrunk, final = chosen
    choice["structure_tests"] = tried
    choice["shrink_steps"] = shrunk
    choice["structure_z"] = structure_z
    a, b, noise, w, it, conv = fit
    n_region = int(np.count_nonzero(region))
    # the chosen region's statistics were computed by its test (same fit, same residuals), without the test's keys
    final = region_structure(x[region], f[region] - (a + b * x[region]), w, noise, near_fraction) if final is None \
        else {k: v for k, v in final.items() if k not in ("region_low_m", "passed")}
    choice["final"] = final
    # 5. covariance of the final fit (weighted least squares at the Huber weights, the final region's noise)
    cov = _line_cov(x[region], w, noise)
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
    region_lo = float(np.min(h[region]))
    msg = (f"region {region_lo:.4g}-{h_max:.4g} m ({n_region} points"
           + ("" if rough is None else f", ends {region_lo - rough:.3g} m above the rough contact")
           + f"; quadratic z {final['quadratic_z']:.2f}, near-end z {final['near_end_z']:.2f}, "
           f"Durbin-Watson {final['durbin_watson']:.2f})")
    rec = BaselineRecord(
        stage="baseline",
        method="huber-irls",
        offset_N=a,
        slope_N_per_m=b,
        reference_height_m=h_ref,
        noise_N=noise,
        n_points=n_region,
        n_downweighted=int(np.count_nonzero(w < 1.0)),
        region_m=(region_lo, float(np.max(h[region]))),
        rough_contact_height_m=rough,
        drag_offset_N=drag,
        iterations=it,
        converged=conv,
        offset_stderr_N=float(np.sqrt(cov[0, 0])),
        slope_stderr_N_per_m=float(np.sqrt(cov[1, 1])),
        offset_slope_covariance_N2_per_m=float(cov[0, 1]),
        status=status,
        message="; ".join(notes + [msg]),
        region_method="data" if margin_fraction is None else "fixed-margin",
        region_choice=choice,
    )
    cols = {"baseline_N": base_all, "force_corrected_N": corrected}
    k = curve.metadata.spring_constant_N_per_m
    if k is not None:
        cols["deflection_corrected_m"] = corrected / k
    return curve.with_derived(rec.to_dict(), **cols), rec
