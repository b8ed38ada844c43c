"""Pull-off force with its standard error: a local polynomial fit around the adhesion minimum.

Scope: one retraction (piezo height, baseline-corrected force, white noise of known standard
deviation).  The theory (nanodrum.origin) says the lowest force on retraction is a *smooth* minimum of
the force along the branch (df/dh0 = 0 there, which the cantilever passes without jumping; it jumps
later, where dF/dh0 = -k_c) — or sits at an end of the contact stretch (the turnaround, for strong
adhesion, or right before a jump).  So the estimate is the minimum of a polynomial fitted to the
points around it, not the lowest (moving-average) point: the minimum over many noisy samples is
biased low by about one noise/sqrt(width) (measured: 1.0–1.9 of its stderr on simulated curves,
``tests/fitting/test_pulloff.py``, ``reports/pull_off_recovery.md``).  The stderr here is the local
fit's; the corrected force also carries the subtracted baseline's error at that height
(``BaselineRecord.line_stderr``), which ``AdhesiveData.pull_off_force_stderr_N`` adds.

Algorithm (distances in metres; only the coarse locator counts points):
1. coarse minimum of a ``coarse_points`` moving average; upward jumps (``pipeline.events.detect_jumps``)
   bound the stretch the fit may use (a snap-off is not part of the smooth minimum);
2. a quadratic over the contiguous points whose moving average lies within ``rise_noise`` noise of the
   coarse minimum gives the curvature c and the window half-width ``sqrt(rise_noise·noise/c)`` in height;
3. a polynomial of ``degree`` (4: the minimum is asymmetric) over that window, re-centred on its
   minimum until the window stops moving (at most 3 times); the estimate is its lowest interior local
   minimum (else its lower window end); where a data limit is too close for a symmetric window, a
   quadratic over the one-sided stretch from that limit (2 half-widths) — and the stderr follows from the fit covariance (envelope theorem: dF_min/dc_k = x_min^k).

Statuses: ``ok`` (interior minimum), ``edge`` (the minimum sits at a data limit — the first retraction
point or the last point before a jump — and the estimate is the fitted force there), ``too_few_points``,
``no_minimum`` (no force below the noise band, or the fit has no minimum on its window).  A failed
estimate carries NaN, never a substitute number.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
import math

import numpy as np

from nanodrum.errors import check_positive

from .errors import CurveDataError
from .events import detect_jumps

__all__ = ["PullOffEstimate", "estimate_pull_off", "refine_split"]


@dataclass(frozen=True)
class PullOffEstimate:
    force_N: float
    stderr_N: float
    height_m: float
    window_m: tuple[float, float]
    n_points: int
    degree: int
    success: bool
    status: str
    message: str

    def to_dict(self) -> dict:
        return asdict(self)


def _fail(status, msg, n=0, deg=0):
    nan = math.nan
    return PullOffEstimate(nan, nan, nan, (nan, nan), n, deg, False, status, msg)


def _moving_average(y, w):
    w = max(1, min(int(w), y.size))
    c = np.concatenate([[0.0], np.cumsum(y)])
    m = np.full(y.size, np.inf)
    half = w // 2
    m[half:half + y.size - w + 1] = (c[w:] - c[:-w]) / w
    return m


def _poly_min(x, y, deg):
    """Least-squares polynomial (x scaled to [-1, 1]) and its minimum on [x.min(), x.max()]:
    (value, stderr factor, x of the minimum, which edge or None)."""
    x0, L = 0.5 * (x.max() + x.min()), 0.5 * (x.max() - x.min())
    if not L > 0:
        return None
    t = (x - x0) / L
    A = np.vander(t, deg + 1, increasing=True)
    c, *_ = np.linalg.lstsq(A, y, rcond=None)
    d = np.polynomial.polynomial.polyder(c)
    r = np.roots(d[::-1]) if d.size > 1 else np.array([])
    r = r[np.abs(r.imag) < 1e-12].real if r.size else r
    r = r[(r > -1.0) & (r < 1.0)]
    r = r[np.polynomial.polynomial.polyval(r, np.polynomial.polynomial.polyder(c, 2)) > 0]
    # an interior local minimum wins over a lower window edge (a degree-4 tail dipping at the edge
    # is the fit's artefact, not the force's); without one, the lower edge
    cand = r if r.size else np.array([-1.0, 1.0])
    vals = np.polynomial.polynomial.polyval(cand, c)
    k = int(np.argmin(vals))
    tm = float(cand[k])
    cov = np.linalg.inv(A.T @ A)
    g = tm ** np.arange(deg + 1)
    se = math.sqrt(max(float(g @ cov @ g), 0.0))
    edge = "low" if tm == -1.0 else ("high" if tm == 1.0 else None)
    return float(vals[k]), se, x0 + tm * L, edge


def refine_split(F, p, w):
    """The first index after a step detected near ``p``, moved point by point to the level each point
    is closer to (the windowed step score can miss the split by one point)."""
    w = max(int(w), 1)
    lo_level = float(np.mean(F[max(p - w, 0):p])) if p > 0 else float(F[0])
    hi_level = float(np.mean(F[p:p + w]))
    mid = 0.5 * (lo_level + hi_level)
    q = p
    while q < min(F.size - 1, p + w) and (F[q] < mid) == (lo_level < mid):
        q += 1
    while q > max(1, p - w) and (F[q - 1] < mid) != (lo_level < mid):
        q -= 1
    return q


def estimate_pull_off(height_m, force_N, noise_N: float, *, rise_noise: float = 2.0, degree: int = 4,
                      coarse_points: int = 21, k_sigma: float = 5.0, jump_window_points: int = 5
                      ) -> PullOffEstimate:
    """Pull-off force (< 0) and its stderr from one retraction in time order (see the module doc)."""
    h = np.asarray(height_m, dtype=float)
    F = np.asarray(force_N, dtype=float)
    noise = check_positive("noise_N", noise_N)
    rise = check_positive("rise_noise", rise_noise)
    if h.shape != F.shape or h.ndim != 1:
        raise CurveDataError(f"height_m and force_N: expected two 1-D arrays of one length, got {h.shape} "
                             f"and {F.shape}")
    if not (np.all(np.isfinite(h)) and np.all(np.isfinite(F))):
        raise CurveDataError("height_m and force_N: expected finite values")
    deg = int(degree)
    if deg < 2:
        raise ValueError(f"degree: expected an integer >= 2, got {degree!r}")
    n = F.size
    if n < 3 * 3:
        return _fail("too_few_points", f"{n} retraction points; at least 9 are needed", n)
    # the stretch between upward jumps that holds the coarse minimum
    m = _moving_average(F / noise, coarse_points)
    i0 = int(np.argmin(m))
    if not m[i0] < -k_sigma / math.sqrt(max(min(coarse_points, n), 1)):
        return _fail("no_minimum", f"the retraction force never leaves the noise band (lowest "
                     f"{coarse_points}-point mean {m[i0] * noise:.3g} N)", n)
    jumps = [refine_split(F, p, jump_window_points) for p, _ in detect_jumps(F, noise, jump_window_points, k_sigma,
                                                                        direction=+1)]
    left = max([p for p in jumps if p <= i0], default=0)
    right = min([p - 1 for p in jumps if p > i0], default=n - 1)
    # curvature from a quadratic over the points within `rise` noise of the coarse minimum
    ok = m <= m[i0] + rise
    lo = i0
    while lo > left and ok[lo - 1]:
        lo -= 1
    hi = i0
    while hi < right and ok[hi + 1]:
        hi += 1
    lo, hi = max(left, min(lo, i0 - 3)), min(right, max(hi, i0 + 3))
    if hi - lo + 1 < 6:
        return _fail("too_few_points", f"only {hi - lo + 1} points around the minimum between jumps", n)
    x, y = h[lo:hi + 1], F[lo:hi + 1] / noise
    L = 0.5 * (x.max() - x.min())
    c2 = np.polynomial.polynomial.polyfit((x - x.mean()) / L, y, 2)[2] if L > 0 else 0.0
    half = math.sqrt(rise / c2) * L if c2 > 0 else L
    centre = float(h[i0])
    hs = h[left:right + 1]
    h_lo, h_hi = float(hs.min()), float(hs.max())
    sel = None
    res = None
    for _ in range(4):
        # a symmetric window about the minimum, shrunk where a data limit (turnaround, jump) is closer
        # than the half-width; too few points left there -> the one-sided stretch from that limit with a
        # quadratic (a degree-4 fit would bend into the edge), whose lowest value may be the end point
        hw = min(half, centre - h_lo, h_hi - centre)
        idx = np.flatnonzero(np.abs(hs - centre) <= hw) + left
        d = min(deg, idx.size // 3 - 1)
        if d < deg:
            lo_side = centre - h_lo <= h_hi - centre
            idx = np.flatnonzero((hs - h_lo <= 2 * half) if lo_side else (h_hi - hs <= 2 * half)) + left
            d = min(2, idx.size // 3 - 1)
        if idx.size and np.array_equal(idx, sel):
            break
        sel = idx
        if d < 2:
            return _fail("too_few_points", f"{sel.size} points in the window of ±{half:.3g} m around the "
                         "minimum; a polynomial of degree 2 needs 9", n, d)
        res = _poly_min(h[sel], F[sel] / noise, d)
        if res is None:
            return _fail("too_few_points", "the window around the minimum has no extent in height", n, d)
        centre = min(max(res[2], h_lo), h_hi)
    val, se, xm, edge = res
    # which end in time the edge is (heights usually rise along a retraction, but need not)
    first_is_low = h[sel[0]] <= h[sel[-1]]
    end = None if edge is None else ("first" if (edge == "low") == first_is_low else "last")
    at_limit = (end == "first" and sel[0] == left) or (end == "last" and sel[-1] == right)
    window = (float(h[sel].min()), float(h[sel].max()))
    if end is not None and not at_limit:
        return _fail("no_minimum", "the fitted force keeps falling at the edge of its window (no smooth "
                     "minimum found)", n, d)
    status = "edge" if end is not None else "ok"
    where = {"first": "the first point of the stretch" if left == 0 else "the point after a jump",
             "last": "the last point before a jump" if right < n - 1 else "the last retraction point"}
    msg = (f"degree-{d} fit over {sel.size} points ({window[1] - window[0]:.3g} m)"
           + (f"; the minimum sits at {where[end]} (fitted force there)" if end else ""))
    return PullOffEstimate(val * noise, se * noise, float(xm), window, int(sel.size), d, True, status, msg)
