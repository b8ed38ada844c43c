"""The stacked (vectorised) contact search gives the results of the plain per-candidate loops.

References kept here: the chi-square profile of the piecewise method as it was
written before (one least-squares call per grid height and subset), and the
sample-by-sample walks of the threshold, window and gradient steps.  The walks
are reproduced bit for bit; the profile, now from one QR factor per grid height
(``contact._profile_sse``), agrees with the per-subset least squares to rounding
(sums of squares within 1e-12 relative, the same minimum and the same contact
height and uncertainty).  Simulated curves always; real instrument files from
``../shared/data/afm`` when present.
"""

import numpy as np
import pytest

import pipeline.contact as contact
from pipeline.baseline import correct_baseline
from pipeline.calibration import calibrate
from pipeline.contact import CONTACT_METHODS, contact_point
from pipeline.segments import segment, segment_mask
from synthcurves import make_curve


def _profile_sse_loop(h, f, grid, scaled=True):
    """The piecewise profile as one ``np.linalg.lstsq`` per grid height and subset (distances in units of
    the window length, as in the stacked version; ``scaled=False``: in the caller's unit, as before)."""
    out = []
    L = (float(np.ptp(h)) or 1.0) if scaled else 1.0
    for hc in grid:
        d = np.clip(hc - h, 0.0, None) / L
        one = np.ones_like(h)
        powers = {1: d, 1.5: d * np.sqrt(d), 2: d * d}
        best = None
        for sub in contact._SUBSETS:
            A = np.column_stack([one] + [powers[p] for p in sub])
            coef, *_ = np.linalg.lstsq(A, f, rcond=None)
            if np.any(coef[1:] < 0):
                continue
            r = f - A @ coef
            sse = float(r @ r)
            if best is None or sse < best:
                best = sse
        out.append(best)
    return np.array(out)


def _first_above_loop(f, level, start):
    i = max(start, 0)
    while i < f.size and f[i] <= level:  # the walks as written before (a nan stops them)
        i += 1
    return min(i, f.size)


def _approach(seed=0, **kw):
    c, _ = make_curve(seed=seed, **kw)
    c, _ = calibrate(c)
    c, _ = segment(c)
    cc, rec = correct_baseline(c)
    app = segment_mask(cc, "approach")
    return np.asarray(cc["height_m"])[app], np.asarray(cc["force_corrected_N"])[app], rec.noise_N


def _fit_window(h, f, noise):
    """The piecewise method's fit window (far -> near) of an approach."""
    order = np.argsort(-h, kind="stable")
    h, f = h[order], f[order]
    j, _ = contact._crossing(h, f, 5.0 * noise)
    start, end = contact._window(h, f, noise, 5.0, j, float(np.median(np.abs(np.diff(h)))))
    return h[start:end], f[start:end]


def test_stacked_lstsq_is_the_per_matrix_lstsq():
    rng = np.random.default_rng(3)
    for n, p in ((9, 1), (40, 2), (300, 3), (700, 4)):
        h = np.sort(rng.uniform(0.0, 10 ** rng.uniform(-8, -6), n))[::-1]
        grid = np.linspace(h.min(), h.max(), 17)
        d = np.clip(grid[:, None] - h[None, :], 0.0, None)  # first row all zero: rank-deficient
        A = np.stack([np.ones_like(d)] + [d ** e for e in (1.0, 1.5, 2.0)[:p - 1]], axis=-1)
        f = rng.normal(size=n) * 1e-11 + 0.02 * np.clip(np.median(h) - h, 0.0, None)
        ref = np.array([np.linalg.lstsq(a, f, rcond=None)[0] for a in A])
        np.testing.assert_array_equal(contact._lstsq_stack(A, f), ref)


def test_stacked_lstsq_fallback_loop(monkeypatch):
    rng = np.random.default_rng(4)
    A = rng.normal(size=(5, 30, 3))
    f = rng.normal(size=30)
    fast = contact._lstsq_stack(A, f)
    monkeypatch.setattr(contact, "_LSTSQ_STACK", None)
    np.testing.assert_array_equal(contact._lstsq_stack(A, f), fast)


def test_stacked_lstsq_treats_non_finite_data_like_lstsq():
    A = np.ones((2, 10, 2))
    A[:, :, 1] = np.arange(10.0)
    f = np.arange(10.0)
    f[3] = np.nan  # nan in the data: nan coefficients, no error
    ref = np.array([np.linalg.lstsq(a, f, rcond=None)[0] for a in A])
    np.testing.assert_array_equal(contact._lstsq_stack(A, f), ref)
    A[0, 2, 1] = np.nan  # nan in the matrix: LAPACK fails, the same error
    with pytest.raises(np.linalg.LinAlgError, match="SVD did not converge"):
        np.linalg.lstsq(A[0], np.arange(10.0), rcond=None)
    with pytest.raises(np.linalg.LinAlgError, match="SVD did not converge"):
        contact._lstsq_stack(A, np.arange(10.0))


@pytest.mark.parametrize("kw", [{}, {"noise": 20e-12}, {"hertz": 40.0}, {"snap_on_N": 2e-11}],
                         ids=["linear", "noisy", "hertz", "snap-on"])
def test_profile_is_the_per_grid_point_profile(kw, monkeypatch):
    hw, fw = _fit_window(*_approach(seed=1, **kw))
    grid = np.linspace(hw.min(), hw.max(), 60)
    ref = _profile_sse_loop(hw, fw, grid)
    fast = contact._profile_sse(hw, fw, grid)
    np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=0)
    assert int(np.argmin(fast)) == int(np.argmin(ref))
    # a small stack size: the grid in several blocks (each with its own far points folded), the same
    # profile to rounding
    monkeypatch.setattr(contact, "_STACK_ELEMENTS", 4 * hw.size * 7)
    np.testing.assert_allclose(contact._profile_sse(hw, fw, grid), ref, rtol=1e-12, atol=0)


def test_profile_near_rank_deficient_heights_and_tiny_windows():
    """Grid heights with no, one, two or three contact points (the onset columns are rank deficient and
    the rank cutoff decides) and windows with fewer points than the model has columns: the same sums of
    squares as the per-subset least squares."""
    hw, fw = _fit_window(*_approach(seed=4))
    order = np.sort(hw)
    grid = np.concatenate([[order[0]], 0.5 * (order[:4] + order[1:5]), np.linspace(order[0], order[-1], 7)])
    np.testing.assert_allclose(contact._profile_sse(hw, fw, grid), _profile_sse_loop(hw, fw, grid),
                               rtol=1e-12, atol=0)
    rng = np.random.default_rng(8)
    for n in (2, 3, 4, 5, 6):
        h = np.sort(rng.uniform(0.0, 1e-7, n))[::-1]
        f = 1e-11 * rng.normal(size=n) + 0.05 * np.clip(np.median(h) - h, 0.0, None)
        g = np.linspace(h.min(), h.max(), 9)
        np.testing.assert_allclose(contact._profile_sse(h, f, g), _profile_sse_loop(h, f, g), rtol=1e-12,
                                   atol=1e-12 * float(f @ f))


def test_subset_least_squares_from_the_factor_is_gelsd_on_the_design():
    """Each subset's problem solved on the 5 x 5 QR factor of the grid height's design: the sum of squares
    and the sign pattern of the coefficients (what the profile uses) of gelsd on the window's points, also
    where the onset columns are (nearly) rank deficient — no, one, two or three contact points."""
    hw, fw = _fit_window(*_approach(seed=4))
    order = np.sort(hw)
    grid = np.concatenate([[order[0]], 0.5 * (order[:4] + order[1:5]), np.linspace(order[0], order[-1], 7)])
    L = float(np.ptp(hw))
    R = contact._design_factors(hw, fw, grid, L, np.empty((grid.size, 5, 5)))
    d = np.clip(grid[:, None] - hw[None, :], 0.0, None) / L
    powers = {1: d, 1.5: d * np.sqrt(d), 2: d * d}
    for sub in contact._SUBSETS[:-1]:
        cols = (0,) + tuple(contact._COLUMN[p] for p in sub)
        coef, sse = contact._subset_fit(R, cols, np.finfo(float).eps * hw.size)
        for k in range(grid.size):
            A = np.column_stack([np.ones_like(hw)] + [powers[p][k] for p in sub])
            c_ref = np.linalg.lstsq(A, fw, rcond=None)[0]
            r = fw - A @ c_ref
            assert abs(sse[k] - r @ r) <= 1e-12 * (r @ r), (sub, k)
            assert np.array_equal(coef[k, 1:] < 0, c_ref[1:] < 0), (sub, k, coef[k], c_ref)


def test_first_above_is_the_sample_walk():
    rng = np.random.default_rng(5)
    f = rng.normal(size=50)
    f[[3, 17]] = np.nan
    for level in (-1.0, 0.0, 1.5, 10.0):
        for start in (-2, 0, 3, 16, 17, 49, 50, 60):
            assert contact._first_above(f, level, start) == _first_above_loop(f, level, start)


def _piecewise_results(h, f, noise, monkeypatch):
    new = contact_point(h, f, noise, "piecewise")
    with monkeypatch.context() as m:
        m.setattr(contact, "_profile_sse", _profile_sse_loop)
        ref = contact_point(h, f, noise, "piecewise")
    return new, ref


def _same_contact(new, ref):
    """The same contact result: height, uncertainty, status and window exactly; the profile's minimum
    chi-square (a sum of squares) to rounding."""
    if new.details.get("chi2_min") is None or ref.details.get("chi2_min") is None:
        return new == ref
    a, b = dict(new.details), dict(ref.details)
    ca, cb = a.pop("chi2_min"), b.pop("chi2_min")
    return (new.status, new.height_m, new.uncertainty_m, new.index, new.message, a) == \
        (ref.status, ref.height_m, ref.uncertainty_m, ref.index, ref.message, b) and abs(ca - cb) <= 1e-12 * abs(cb)


@pytest.mark.parametrize("seed", range(2))
def test_piecewise_contact_unchanged_on_simulated_curves(seed, monkeypatch):
    for kw in ({}, {"hertz": 40.0}):
        new, ref = _piecewise_results(*_approach(seed=seed, **kw), monkeypatch)
        assert new.ok and _same_contact(new, ref)


@pytest.mark.parametrize("method", CONTACT_METHODS)
def test_methods_agree_with_their_documented_behaviour_on_a_known_contact(method):
    """The walks replaced by array searches still land on the known contact (within the uncertainty)."""
    h, f, noise = _approach(seed=2)
    r = contact_point(h, f, noise, method)
    assert r.ok and abs(r.height_m - 0.3e-6) <= r.uncertainty_m


@pytest.mark.realdata
def test_piecewise_contact_unchanged_on_real_curves(monkeypatch):
    from pipeline.io_afm import read_afm
    from pipeline.process import ProcessOptions, process_curve
    from test_realdata import DATA, OVERRIDES, SPOT3

    names = [SPOT3, "fmt-igor-fd_SiN_FD_plot.ibw", "fmt-tab-fd_version_0.13.3.tab"]
    if not all((DATA / n).is_file() for n in names):
        pytest.skip(f"real AFM files not found in {DATA}")
    seen = 0
    for name in names:
        for c in read_afm(DATA / name, OVERRIDES.get(name)):
            pc = process_curve(c, ProcessOptions(overrides=OVERRIDES.get(name, {}), contact_method="threshold"))
            app = segment_mask(pc.curve, "approach")
            h = np.asarray(pc.curve["height_m"])[app]
            f = np.asarray(pc.curve.derived["force_corrected_N"])[app]
            new, ref = _piecewise_results(h, f, pc.baseline.noise_N, monkeypatch)
            assert _same_contact(new, ref), name
            seen += new.ok
    assert seen >= 2


@pytest.mark.parametrize("kw", [{}, {"hertz": 40.0}, {"noise": 20e-12}], ids=["linear", "hertz", "noisy"])
def test_piecewise_profile_does_not_depend_on_the_length_unit(kw):
    """The chi-square profile of one window in metres and in nanometres is the same (it was not while the
    distances were in the caller's unit: the d^1.5, d^2 columns fell below the least-squares rank cutoff
    in metres), and so is its minimum."""
    hw, fw = _fit_window(*_approach(seed=3, **kw))
    grid = np.linspace(hw.min(), hw.max(), 120)
    m, nm = contact._profile_sse(hw, fw, grid), contact._profile_sse(hw * 1e9, fw, grid * 1e9)
    np.testing.assert_allclose(nm, m, rtol=1e-10)
    assert int(np.argmin(nm)) == int(np.argmin(m))
    # the distances in the caller's unit (as before): metres and nanometres disagree
    old_m = _profile_sse_loop(hw, fw, grid, scaled=False)
    old_nm = _profile_sse_loop(hw * 1e9, fw, grid * 1e9, scaled=False)
    assert np.max(np.abs(old_m - old_nm) / old_nm) > 1e-6

