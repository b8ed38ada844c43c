"""The two ends of sigma = 4, w = 25, R_pore = 3 that were 'no_rim_solution': growing tethers ('tether').

Both branches run towards the tether force +-2 sqrt(2 sigma) = +-5.657 while a neck grows into a cylinder of the
tether radius 1/sqrt(2 sigma) = 0.354.  The shooting residual psi_rim becomes very steep there (|grad| ~ 1e5-1e6:
the profiles that reach the rim form a ribbon ~1e-6 wide), so Newton stalled at the rounding noise of G (~1e-10 =
tol) and the trace stopped at f = -5.14 and 4.69.  Now it follows the ribbon to |f| = 1.006 f_t, a tether 4.7
radii long: the stage at which the sigma = 1 tether ends reach the shooting's length limit ('max_arclength').

Independent checks: scipy DOP853 at rtol 1e-12 (the points are solutions, and the profile holds the cylinder), the
tether radius and force in closed form, and the sigma = 1 tether end traced with the same code.
"""
import math

import numpy as np
import pytest

from nanodrum.batchshoot import contact_curvature
from nanodrum.branches import F_SCALE, trace_branches, tether_measures, unreached_modes
from rimshot import PHYSICAL_ENDS, dop853_shot

SIGMA, W, PORE = 4.0, 25.0, 3.0
RT, FT = 1.0 / math.sqrt(2 * SIGMA), 2.0 * math.sqrt(2 * SIGMA)


def _dop853(u, f, sigma=SIGMA, w=W, pore=PORE):
    """(psi at the first crossing of rho = R_pore, the profile (s, rho, z, psi) dense) by DOP853, None if not reached."""
    return dop853_shot(u, f, sigma, w, pore)


def _end_side(b):
    sides = [i for i, e in zip((0, -1), b.ends) if e == "tether"]
    assert len(sides) == 1, b.ends
    return sides[0]


def _check_tether_end(bs, f_sign):
    assert bs.success and bs.complete, bs.message
    assert len(bs.branches) == 1
    b = bs.branches[0]
    assert set(b.ends) <= PHYSICAL_ENDS
    i = _end_side(b)
    # the last 12 points towards the end, in order
    idx = np.arange(b.u.size)[::-1][:12][::-1] if i == -1 else np.arange(12)[::-1]
    L, fr, grad = tether_measures(SIGMA, W, PORE, b.u[idx], b.f[idx])
    # a tether grows along the branch as the force runs to the tether force (overshooting it slightly)
    assert np.all(np.diff(L) > 0)
    assert L[-1] > 4.0
    assert np.sign(fr[-1]) == f_sign
    assert abs(abs(fr[-1]) - 1.0) < 0.01
    assert np.all(np.diff(np.abs(b.f[idx])) > 0)
    # the residual is steep along this stretch (why the plain tracer stopped short of it)
    assert grad.max() > 1e5
    # independent: DOP853 at the end and 3 points before it: the points are on the zero curve of psi_rim (its
    # distance |psi| / |grad psi|, the DOP853 gradient by 1e-9 differences, below 1e-8 in the scaled plane)
    for j in idx[[-1, -4, -8, -12]]:
        r, sol = _dop853(b.u[j], b.f[j])
        assert r is not None
        r2, _ = _dop853(b.u[j] + 1e-9, b.f[j])
        r3, _ = _dop853(b.u[j], b.f[j] + 1e-9 * F_SCALE)
        g = math.hypot((r2 - r) / 1e-9, (r3 - r) / 1e-9)
        assert abs(r) / g < 1e-8
    # the end's profile by DOP853 holds the cylinder: >= 4 tether radii of arclength with rho within 20 % of
    # 1/sqrt(2 sigma) (a neck of radius ~0.89 r_t in its middle) and the tangent within 25 degrees of the vertical
    _, sol = _dop853(b.u[i], b.f[i])
    s = np.linspace(0.0, sol.t[-1], 40001)
    y = sol.sol(s)
    band = np.abs(y[1] / RT - 1.0) < 0.2
    assert (s[1] - s[0]) * band.sum() / RT > 4.0
    assert np.all(np.abs(np.cos(y[0][band])) < math.sin(math.radians(25.0)))
    # profiles just ahead of the end (continued along the last chord) do not reach the rim
    X = np.array([b.u, b.f / F_SCALE])
    d = X[:, i] - X[:, i - 1 if i == -1 else 1]
    d /= np.linalg.norm(d)
    P = X[:, i][:, None] + 4e-4 * d[:, None] + np.linspace(-2e-3, 2e-3, 9)[None, :] * np.array([-d[1], d[0]])[:, None]
    modes, _, _, _ = unreached_modes(SIGMA, PORE, P[0], contact_curvature(P[0], W), P[1] * F_SCALE)
    assert "reached" not in modes


def test_pulled_branch_ends_on_a_tether():
    """The returning arm of the hairpin at f = -4.0044 (branch 2 of the full set): the end was 'no_rim_solution' at
    f = -5.144; now 'tether' at f = -1.006 f_t."""
    bs = trace_branches(SIGMA, W, PORE, seeds=[[0.442479, -5.39025]], f_min=-7.0, f_max=-4.4, refine_folds=False)
    _check_tether_end(bs, -1.0)


@pytest.mark.slow   # ~10 s; the pulled end (default run) checks the same stage
def test_pushed_branch_ends_on_a_tether():
    """The branch that ends at the axis near f = 0.04 (branch 4 of the full set): its other end was
    'no_rim_solution' at f = 4.686; now 'tether' at f = +1.006 f_t (the tether runs down from the rim, the tip
    below it)."""
    bs = trace_branches(SIGMA, W, PORE, seeds=[[0.596397, 4.72161]], f_min=3.8, f_max=7.0, refine_folds=False)
    _check_tether_end(bs, 1.0)


def test_sigma1_length_limit_end_is_the_same_stage_of_the_tether():
    """sigma = 1, w = 20: the 'max_arclength' end (traced to the shooting's length limit) has the same force ratio
    and the same tether length in tether radii as the sigma = 4 'tether' ends, and also satisfies the tether test
    (its label is decided by the length limit first)."""
    bs = trace_branches(1.0, 20.0, 3.0, f_min=-4.0, f_max=-1.0, refine_folds=False)
    ends = [(b, i) for b in bs.branches for i, e in zip((0, -1), b.ends) if e == "max_arclength"]
    assert ends
    for b, i in ends:
        L, fr, _ = tether_measures(1.0, 20.0, 3.0, b.u[[i]], b.f[[i]])
        assert abs(abs(fr[0]) - 1.0) < 0.01 and fr[0] < 0
        assert 4.0 < L[0] < 6.0
