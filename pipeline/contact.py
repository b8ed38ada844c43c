"""Contact point of the approach, three methods, each with an uncertainty.

Scope: on the baseline-corrected approach force ``F(h)`` (N) versus piezo
height ``h`` (m; larger = farther from the sample) and the baseline noise
``sigma`` (N), locate the height ``h_c`` where the force starts to rise.  All
positions and uncertainties are in metres, never sample indices.

Methods (``method=``):

``"threshold"``
    Last crossing (walking from the far side toward the sample) of
    ``k_sigma * sigma``, linearly interpolated, then moved back to ``F = 0``
    along the local slope ``s`` of the contact branch: ``h_c = h_t +
    k_sigma*sigma/|s|``.  Uncertainty: twice that shift (a convex onset, up to
    ``F ~ d^2``, lies farther than the linear extrapolation) combined with the
    sampling step.
``"piecewise"``
    Least squares of ``F = b0`` (h >= h_c), ``F = b0 + a1 d + a15 d^1.5 + a2 d^2``
    with ``d = h_c - h`` (h < h_c; all ``a >= 0``: a rising onset, linear as for
    a tense membrane, Hertzian or quadratic) on a window around the crossing
    (contact side up to ``10 k_sigma sigma``, far side twice as long); ``h_c`` is
    profiled on a grid (chi-square profile, inner problem linear).  Uncertainty: half width of
    the interval where ``chi2 <= chi2_min + 4 max(1, chi2_min/dof)`` (about two
    standard deviations), at least one sampling step.
``"gradient"``
    ``-dF/dh`` from a Savitzky-Golay derivative on a uniform height grid
    (window ``window_m``); the contact is where this gradient, followed from the
    crossing toward the far side, falls below ``k_sigma`` times its own noise
    (measured on the far part).  Uncertainty: half the window plus one step.

No contact (the closest points of the approach are not significantly above the
baseline) gives ``status == "no_contact"`` and ``height_m = None``; a method
that cannot run gives ``status == "failed"`` with a message.  There is no
silent fallback.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.signal import savgol_filter

from nanodrum.errors import check_positive

from .baseline import robust_scale
from .curve import Curve
from .errors import CurveDataError
from .segments import segment_mask

__all__ = ["CONTACT_METHODS", "ContactResult", "contact_point", "find_contact"]

CONTACT_METHODS = ("threshold", "piecewise", "gradient")
_DELTA_CHI2 = 4.0  # profile interval (about 2 sigma): chi2 <= chi2_min + 4 max(1, chi2_min/dof)


@dataclass(frozen=True)
class ContactResult:
    """Contact point of one method.  ``status``: 'contact', 'no_contact' or 'failed'."""

    stage: str
    method: str
    status: str
    height_m: float | None
    uncertainty_m: float | None
    index: int | None = None
    message: str = ""
    details: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def ok(self) -> bool:
        return self.status == "contact"


def _result(method, status, h=None, u=None, msg="", **details):
    return ContactResult(stage="contact", method=method, status=status,
                         height_m=None if h is None else float(h),
                         uncertainty_m=None if u is None else float(u), message=msg, details=details)


def _crossing(h, f, thr):
    """Far->near sorted arrays: index j of the last point <= thr (before the final run above), height."""
    below = np.flatnonzero(f <= thr)
    if below.size == 0:
        return None, None
    j = int(below[-1])
    if j >= f.size - 1:
        return None, None
    # interpolate between j (<= thr) and j+1 (> thr)
    t = (thr - f[j]) / (f[j + 1] - f[j]) if f[j + 1] != f[j] else 0.0
    return j, float(h[j] + t * (h[j + 1] - h[j]))


def _first_above(f, level, start):
    """Index of the first point at or after ``start`` that is not ``<= level`` (above it or nan;
    ``f.size`` if none): where a walk ``while f[i] <= level: i += 1`` from ``start`` stops."""
    start = min(max(int(start), 0), f.size)
    above = np.flatnonzero(~(f[start:] <= level))
    return start + int(above[0]) if above.size else f.size


def _threshold(h, f, sigma, k_sigma, step):
    thr = k_sigma * sigma
    j, h_t = _crossing(h, f, thr)
    if j is None:
        return _result("threshold", "failed", msg="no threshold crossing"), None
    # local slope of the contact branch: points between thr and ~3 thr (at least 5)
    lo = j + 1
    hi = _first_above(f, 3 * thr, lo + 5)
    hs, fs = h[lo:hi], f[lo:hi]
    if hs.size >= 2 and np.ptp(hs) > 0:
        slope = float(np.polyfit(hs, fs, 1)[0])
    else:
        slope = float("nan")
    if not (np.isfinite(slope) and slope < 0):
        return _result("threshold", "failed", msg="contact branch has no negative slope dF/dh"), (j, h_t)
    shift = thr / abs(slope)
    u = float(np.hypot(2.0 * shift, step))
    return _result("threshold", "contact", h_t + shift, u, crossing_height_m=h_t,
                   threshold_N=thr, slope_N_per_m=slope), (j, h_t)


def _window(h, f, sigma, k_sigma, j, step):
    """Indices (far->near) of the fit window around crossing index j."""
    fmax = float(np.max(f[j:]))
    f_lim = min(fmax, 10 * k_sigma * sigma)
    end = min(_first_above(f, f_lim, j + 1) + 1, f.size)
    contact_len = max(h[j] - h[end - 1], 10 * step)
    start_h = h[j] + 2 * contact_len
    start = int(np.searchsorted(-h, -start_h, side="left"))
    return start, end


_SUBSETS = ((1, 1.5, 2), (1, 1.5), (1, 2), (1.5, 2), (1,), (1.5,), (2,), ())
#: column of each onset power in the design matrix [1, d, d^1.5, d^2 | f] of one grid height
_COLUMN = {1: 1, 1.5: 2, 2: 3}

#: elements of one block of design matrices (grid heights x 5 columns x window points) at a time: about
#: 1 MB, so that the block is built and factorised while it is in the cache
_STACK_ELEMENTS = 1 << 17
#: a subset's triangular factor with a diagonal ratio below this is solved by gelsd (rank cutoff) instead
_TRIANGULAR_RATIO = 1e-8

try:  # the gufunc behind np.linalg.lstsq, which takes stacks of matrices (same LAPACK gelsd per matrix)
    from numpy.linalg import _umath_linalg as _np_linalg_umath
    _LSTSQ_STACK = getattr(_np_linalg_umath, "lstsq", None)
except ImportError:  # pragma: no cover - other numpy layouts: the per-matrix loop below
    _LSTSQ_STACK = None


def _raise_lstsq(err, flag):
    raise np.linalg.LinAlgError("SVD did not converge in Linear Least Squares")


def _lstsq_stack(A, f, rcond=None):
    """``np.linalg.lstsq(A[k], b[k], rcond)[0]`` for every matrix of the stack ``A`` (K, n, p), with
    ``b = f`` (n,) for all or ``b[k] = f[k]`` for ``f`` (K, n); ``rcond`` None: numpy's default
    ``eps * max(n, p)``.

    The same LAPACK routine (gelsd) with the same cutoff on the same matrices,
    called once for the stack instead of once per matrix: the coefficients are
    identical to the per-matrix calls, bit for bit (asserted in the tests)."""
    K, n, p = A.shape
    rcond = np.finfo(float).eps * max(n, p) if rcond is None else float(rcond)
    bs = np.broadcast_to(f, (K, n)) if np.ndim(f) == 1 else np.asarray(f)
    if _LSTSQ_STACK is None:
        return np.array([np.linalg.lstsq(a, b, rcond=rcond)[0] for a, b in zip(A, bs)]).reshape(K, p)
    with np.errstate(call=_raise_lstsq, invalid="call", over="ignore", divide="ignore", under="ignore"):
        x = _LSTSQ_STACK(A, bs[:, :, None], rcond, signature="ddd->ddid")[0]
    return x[:, :, 0]


def _design_factors(h, f, grid, L, out):
    """The triangular factors R (K, 5, 5) of the augmented design matrices [1, d, d^1.5, d^2 | f]
    (window points x 5) of the grid heights, d = max(hc - h, 0) / L, written to ``out``: one stacked
    Householder QR per block of grid heights.

    Points at or beyond the block's highest contact height (h >= hc for every height of the block) have
    d = 0: their rows [1, 0, 0, 0, f_i] are replaced by their own triangular factor, the two rows
    [√s, 0, 0, 0, Σf/√s] and [0, 0, 0, 0, ‖f − mean‖] (s such points), which leaves every least-squares
    problem of the block unchanged (an orthogonal transformation of those rows) and the QR shorter."""
    n = h.size
    chunk = max(1, min(grid.size, _STACK_ELEMENTS // (5 * max(n, 5))))
    for a in range(0, grid.size, chunk):
        g = grid[a:a + chunk]
        far = h >= float(np.max(g))
        s = int(np.count_nonzero(far))
        hn, fn = (h[~far], f[~far]) if s else (h, f)
        m = hn.size
        head = 2 if s else 0
        rows = max(head + m, 5)  # fewer rows than columns: zero rows, which change no least-squares problem
        M = np.zeros((g.size, 5, rows))  # (grid, column, row): each column contiguous, as LAPACK reads it
        if s:
            ff = f[far]
            mean = float(np.mean(ff))
            M[:, 0, 0] = math.sqrt(s)
            M[:, 4, 0] = mean * math.sqrt(s)
            M[:, 4, 1] = float(np.sqrt(np.sum((ff - mean) ** 2)))
        d = M[:, 1, head:head + m]
        np.subtract(g[:, None], hn[None, :], out=d)
        np.maximum(d, 0.0, out=d)
        d /= L
        np.sqrt(d, out=M[:, 2, head:head + m])
        M[:, 2, head:head + m] *= d
        np.multiply(d, d, out=M[:, 3, head:head + m])
        M[:, 0, head:head + m] = 1.0
        M[:, 4, head:head + m] = fn
        out[a:a + g.size] = np.linalg.qr(M.transpose(0, 2, 1), mode="r")
    return out


#: column orders of the design factor in which every subset of the onset terms is a leading block:
#: (1), (1, 1.5), (1, 1.5, 2) | (1, 2) | (1.5), (1.5, 2) | (2)
_ORDERS = ((0, 1, 2, 3), (0, 1, 3, 2), (0, 2, 3, 1), (0, 3, 1, 2))


def _subset_fit(R, cols, rcond, factors=None):
    """Least squares of f on the columns ``cols`` of every grid height's design, from its factor R
    (K, 5, 5): ``||f - A_S c||² = ||r - R_S c||²`` (r the last column of R; the orthogonal factor
    keeps norms).  R is re-triangularised with its columns in an order of :data:`_ORDERS` in which
    ``cols`` come first (QR of the 5 x 5 block, shared by the subsets of one order through the dict
    ``factors``; none for the natural order): the coefficients by back substitution on the leading
    k x k block, the sum of squares is that of the f column below it.  Grid heights whose leading
    block is (nearly) rank deficient — a diagonal ratio below :data:`_TRIANGULAR_RATIO`, e.g. fewer
    contact points than onset terms — are solved by gelsd with the rank cutoff ``rcond`` instead.
    Returns (coefficients (K, k) in the order of ``cols``, sums of squares (K,))."""
    cols = tuple(cols)
    k = len(cols)
    order = next(o for o in _ORDERS if o[:k] == cols)
    factors = {} if factors is None else factors
    T = factors.get(order)
    if T is None:
        T = R if order == _ORDERS[0] else np.linalg.qr(R[:, :, list(order) + [4]], mode="r")
        factors[order] = T
    rhs = T[:, :, 4]
    sse = np.einsum("ki,ki->k", rhs[:, k:], rhs[:, k:])
    coef = np.empty((R.shape[0], k))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for i in range(k - 1, -1, -1):
            s = rhs[:, i] - np.einsum("kj,kj->k", T[:, i, i + 1:k], coef[:, i + 1:])
            coef[:, i] = s / T[:, i, i]
    dg = np.abs(np.diagonal(T[:, :k, :k], axis1=1, axis2=2))
    bad = ~(dg.min(axis=1) > _TRIANGULAR_RATIO * dg.max(axis=1))  # also nan
    if bad.any():
        A = R[bad][:, :, list(cols)]
        b = R[bad][:, :, 4]
        c = _lstsq_stack(A, b, rcond)
        r = b - np.einsum("kij,kj->ki", A, c)
        coef[bad] = c
        sse[bad] = np.einsum("ki,ki->k", r, r)
    return coef, sse


def _profile_sse(h, f, grid):
    """Least squares of the piecewise model at each contact height of ``grid`` (m) with
    non-negative onset coefficients (exact active set over the subsets of the basis).

    One row of distances ``d = max(hc - h, 0) / L`` per grid height, in units of the window length
    L = ptp(h): the sums of squares do not depend on that scale, but the rank cutoff of the least
    squares does — with d in metres the d^1.5 and d^2 columns are ~1e-12 and 1e-14 of the constant and
    fell below the cutoff, so the result depended on the length unit (the d² term was dropped for
    curves in metres).

    Per grid height, the augmented design [1, d, d^1.5, d^2 | f] is factorised once (Householder QR,
    stacked over the grid): every subset's problem is then a 5-row problem on the factor
    (:func:`_subset_fit`), instead of one gelsd on the window's points per subset.  The same
    minimisers and sums of squares as the per-subset gelsd (both backward stable; agreement to
    ~1e-15 relative in the sums of squares, asserted in the tests), the same rank cutoff for the
    (nearly) rank-deficient designs.  Returns the smallest feasible sum of squares per grid height
    (the constant-only subset is always feasible)."""
    h = np.asarray(h, dtype=float)
    f = np.asarray(f, dtype=float)
    grid = np.asarray(grid, dtype=float)
    L = float(np.ptp(h)) if h.size else 0.0
    L = L if L > 0 else 1.0
    # the constant alone does not depend on the contact height: one problem
    c0 = np.linalg.lstsq(np.ones((h.size, 1)), f, rcond=None)[0]
    r0 = f - np.ones((h.size, 1)) @ c0
    sse_const = float(r0 @ r0)
    best = np.full(grid.size, np.nan)
    have = np.zeros(grid.size, dtype=bool)
    R = _design_factors(h, f, grid, L, np.empty((grid.size, 5, 5)))
    factors: dict = {}
    for sub in _SUBSETS:
        if not sub:
            sse = np.full(grid.size, sse_const)
            feasible = np.ones(grid.size, dtype=bool)
        else:
            cols = (0,) + tuple(_COLUMN[p] for p in sub)
            coef, sse = _subset_fit(R, cols, np.finfo(float).eps * max(h.size, len(cols)), factors)
            feasible = ~np.any(coef[:, 1:] < 0, axis=1)
        upd = feasible & (~have | (sse < best))
        best[upd] = sse[upd]
        have |= feasible
    return best


def _piecewise(h, f, sigma, k_sigma, j, step, n_grid=300):
    start, end = _window(h, f, sigma, k_sigma, j, step)
    hw, fw = h[start:end], f[start:end]
    if hw.size < 8:
        return _result("piecewise", "failed", msg=f"fit window has only {hw.size} points")
    lo, hi = float(np.min(hw)), float(np.max(hw))
    grid = np.linspace(lo, hi, n_grid)
    sse = _profile_sse(hw, fw, grid)
    i = int(np.argmin(sse))
    g_lo, g_hi = grid[max(i - 2, 0)], grid[min(i + 2, n_grid - 1)]
    fine = np.linspace(g_lo, g_hi, 201)
    sse_f = _profile_sse(hw, fw, fine)
    i_f = int(np.argmin(sse_f))
    hc = float(fine[i_f])
    dof = max(hw.size - 4, 1)
    chi2 = sse / sigma**2
    chi2_min = float(np.min(sse_f) / sigma**2)
    delta = _DELTA_CHI2 * max(1.0, chi2_min / dof)
    inside = grid[chi2 <= chi2_min + delta]
    inside_f = fine[sse_f / sigma**2 <= chi2_min + delta]
    lo_u = min(inside.min() if inside.size else hc, inside_f.min())
    hi_u = max(inside.max() if inside.size else hc, inside_f.max())
    u = max(0.5 * (hi_u - lo_u), fine[1] - fine[0], step)
    return _result("piecewise", "contact", hc, u, chi2_min=chi2_min, dof=int(dof),
                   window_m=[lo, hi], n_points=int(hw.size))


def _gradient(h, f, sigma, k_sigma, j, h_t, step, window_m):
    asc = slice(None, None, -1)  # far->near reversed = ascending height
    ha, fa = h[asc], f[asc]
    if np.any(np.diff(ha) <= 0):
        ha, idx = np.unique(ha, return_index=True)
        fa = fa[idx]
    n_grid = int(np.ceil((ha[-1] - ha[0]) / step)) + 1
    if n_grid < 15:
        return _result("gradient", "failed", msg="too few points")
    grid = np.linspace(ha[0], ha[-1], n_grid)
    dg = grid[1] - grid[0]
    fg = np.interp(grid, ha, fa)
    win = int(round(window_m / dg)) if window_m else 0
    win = max(win, 11)
    win += (win + 1) % 2
    if win >= n_grid:
        return _result("gradient", "failed", msg="smoothing window longer than the approach")
    g = -savgol_filter(fg, win, 2, deriv=1, delta=dg)
    far = grid > h_t + 2 * win * dg
    if np.count_nonzero(far) < 10:
        return _result("gradient", "failed", msg="too few far points to estimate the gradient noise")
    g_noise = robust_scale(g[far])
    g_thr = float(np.median(g[far])) + k_sigma * g_noise
    i = int(np.searchsorted(grid, h_t))
    i = min(max(i, 0), n_grid - 1)
    quiet = g <= g_thr
    if quiet[i]:
        # toward the sample: the nearest grid height below the crossing that is not quiet
        loud = np.flatnonzero(~quiet[:i])
        if loud.size == 0:
            return _result("gradient", "failed", msg="gradient never significant")
        i = int(loud[-1])
    # toward the far side: the end of the run of significant gradients after i
    stop = np.flatnonzero(~(g[i + 1:] > g_thr))
    i = i + int(stop[0]) if stop.size else n_grid - 1
    if i < n_grid - 1:
        t = (g[i] - g_thr) / (g[i] - g[i + 1]) if g[i] != g[i + 1] else 0.0
        hc = grid[i] + t * dg
    else:
        hc = grid[i]
    u = 0.5 * win * dg + step
    return _result("gradient", "contact", hc, u, window_m=float(win * dg), gradient_noise_N_per_m=g_noise)


def contact_point(height_m, force_N, noise_N: float, method: str = "piecewise", k_sigma: float = 5.0,
                  window_m: float | None = None) -> ContactResult:
    """Contact point of an approach given as arrays (baseline-corrected force)."""
    if method not in CONTACT_METHODS:
        raise CurveDataError(f"unknown contact method {method!r}; known: {', '.join(CONTACT_METHODS)}")
    sigma = check_positive("noise_N", noise_N)
    k_sigma = check_positive("k_sigma", k_sigma)
    h = np.asarray(height_m, dtype=float)
    f = np.asarray(force_N, dtype=float)
    order = np.argsort(-h, kind="stable")
    h, f = h[order], f[order]
    if h.size < 10:
        return _result(method, "failed", msg=f"approach has only {h.size} points")
    step = float(np.median(np.abs(np.diff(h))))
    if not step > 0:
        step = float(np.ptp(h)) / max(h.size - 1, 1)
    n_end = max(5, h.size // 50)
    end_force = float(np.median(f[-n_end:]))
    if end_force <= k_sigma * sigma:
        return _result(method, "no_contact", msg=(
            f"force at the end of the approach ({end_force:.3g} N) is not above "
            f"{k_sigma:g} x noise ({k_sigma * sigma:.3g} N)"), end_force_N=end_force)
    thr_res, cross = _threshold(h, f, sigma, k_sigma, step)
    if method == "threshold" or cross is None:
        return thr_res if method == "threshold" else _result(method, "failed", msg=thr_res.message)
    j, h_t = cross
    if method == "piecewise":
        return _piecewise(h, f, sigma, k_sigma, j, step)
    return _gradient(h, f, sigma, k_sigma, j, h_t, step, window_m or 0.01 * float(np.ptp(h)))


def find_contact(curve: Curve, noise_N: float, method: str = "piecewise", k_sigma: float = 5.0,
                 window_m: float | None = None) -> tuple[Curve, ContactResult]:
    """Stage: contact point of the curve's approach (needs ``force_corrected_N``).

    The result's ``index`` is the index (in the full curve) of the approach point
    nearest to the contact height.
    """
    if "force_corrected_N" not in curve.derived:
        raise CurveDataError(f"{curve.label}: correct the baseline before locating the contact")
    app = segment_mask(curve, "approach")
    h = np.asarray(curve["height_m"], dtype=float)
    res = contact_point(h[app], curve.derived["force_corrected_N"][app], noise_N, method, k_sigma, window_m)
    if res.ok:
        idx_app = np.flatnonzero(app)
        i = int(idx_app[np.argmin(np.abs(h[app] - res.height_m))])
        res = ContactResult(**{**asdict(res), "index": i})
    return curve.with_derived(res.to_dict()), res
