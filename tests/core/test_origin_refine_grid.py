"""The origin branch's grid refined where its cubic splines miss the branch (nanodrum.origin.refine_grid, the
``interp_tol`` of origin_branch): issue 7/5, a fit's χ² depended on the spline grid its branch inherited."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nanodrum.origin import origin_branch, refine_grid, _mid_solve

KW = dict(refine=False, dt=0.2)


def _miss(br, frac):
    """max |spline − exact| over the points at ``frac`` of every interval of br's grid (solved independently)."""
    um = br.u[:-1] + frac * np.diff(br.u)
    fm, _, cm, _, _ = _mid_solve(br, br.solver(), um, 1e-10)
    assert cm.all()
    return float(np.max(np.abs(fm - br.splines()[1](um))))


@pytest.mark.parametrize("args", [(0.97, 3.4, 3.0, 6.0), (8.7, 19.4, 10.0, 60.0)])
def test_cold_grid_refined_to_the_tolerance(args):
    """σ̃ 0.97 (moderate adhesion) and σ̃ 8.7, w̃ 19.4, R̃_pore 10 (R_pore/λ 30: the cold grid misses the adhesive
    plateau by 3.6 in f̃): with interp_tol a tenth of the plain grid's measured error, the refined grid's splines
    miss points at 1/4 and 1/2 of its intervals (solved independently) by at most 1.5 interp_tol, the plain grid's
    by more than interp_tol; the refined grid keeps every node of the plain one (same march) and its reported error
    is the measured one, below the tolerance."""
    plain = origin_branch(*args, **KW)
    tol = 0.1 * plain.interpolation_error
    fine = origin_branch(*args, interp_tol=tol, **KW)
    assert fine.success and plain.success
    assert np.isin(plain.u, fine.u).all() and fine.u.size > plain.u.size
    assert fine.interpolation_error <= tol
    assert "grid refined by" in fine.message
    assert max(_miss(fine, 0.25), _miss(fine, 0.5)) <= 1.5 * tol
    assert max(_miss(plain, 0.25), _miss(plain, 0.5)) > tol
    assert fine.nfev > plain.nfev


def test_refine_grid_measures_and_keeps_an_adequate_grid():
    """A tolerance the grid meets: the same nodes and forces, the measured mid-point error reported (equal to the
    cold start's own measurement at refine=False); the rounds running out above the tolerance: NaN, not a bound."""
    br = origin_branch(0.97, 3.4, 3.0, 6.0, **KW)
    same = refine_grid(br, math.inf)
    assert np.array_equal(same.u, br.u) and np.array_equal(same.f, br.f)
    assert same.interpolation_error == pytest.approx(br.interpolation_error, rel=1e-6)
    short = refine_grid(br, 1e-3 * br.interpolation_error, max_rounds=1)
    assert math.isnan(short.interpolation_error) and short.u.size > br.u.size


def test_interp_tol_must_be_positive():
    from nanodrum.errors import InputError
    with pytest.raises(InputError):
        origin_branch(0.97, 3.4, 3.0, 6.0, interp_tol=0.0, **KW)
