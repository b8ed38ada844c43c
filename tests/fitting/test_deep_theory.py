"""The fit's interpolated theories reach the deepest indentations a fit's grid asks for (0.98 h0max).

The linear table's ln c nodes used to end at c/R_pore = 0.87 (about 0.91 of the maximal indentation):
a nonlinear grid with nodes above it divided by the linear force there (nan) and the interpolant's
constructor raised ("y must contain only finite values") — a deep curve's nonlinear fit failed.
"""

import numpy as np

from nanodrum.curve import force_indentation
from nanodrum.linear import LinearProblem
from pipeline.fitting.models import ScaledTheory

SIGMA, PORE = 0.97, 3.0          # R_tip 20 nm, R_pore 60 nm, kappa 20 kT, sigma 0.2 mN/m
HMAX = 0.5 * PORE**2


def test_linear_table_reaches_the_maximal_indentation():
    t = ScaledTheory(SIGMA, PORE, "linear")
    assert 0.98 * HMAX < t.h_hi < 0.99 * HMAX        # LINEAR_TABLE_TOP: just above the nonlinear grids' cap
    prob = LinearProblem(SIGMA, 0.0, PORE)
    # the table's interpolation error (measured, pipeline.fitting.models._logc_nodes): small where fits
    # live, larger but bounded near the maximum, where it used to be nan (above 0.91 h0max)
    for u, bound in ((0.3, 1e-4), (0.5, 1e-4), (0.7, 2e-4), (0.8, 5e-3), (0.9, 3e-2), (0.95, 5e-3), (0.98, 5e-3)):
        h0 = u * HMAX
        exact = min((s for s in prob.solutions_at_h0(h0) if s.success), key=lambda s: s.energy).f
        assert abs(float(t.force(np.array([h0]))[0]) / exact - 1) < bound, u


def test_nonlinear_grid_to_098_of_the_maximum_builds_and_matches_the_solver():
    t = ScaledTheory(SIGMA, PORE, "collocation", h_max=0.98 * HMAX, n_grid=12)
    assert t.n_failed == 0, t.messages
    assert t.h_hi >= 0.98 * HMAX * (1 - 1e-12)
    # interpolation error of the 12-node grid (exact at its nodes): measured 4e-4 at 0.5 h0max and 7 % at
    # 0.9-0.95 h0max, where the force rises steeply towards the maximum (a known limit of the grid, said in
    # the issue notes); before, the build raised
    h0 = np.array([0.5 * HMAX, 0.9 * HMAX, 0.95 * HMAX])
    ref = force_indentation(SIGMA, 0.0, PORE, h0, method="collocation", tol=1e-10)
    assert ref.success.all()
    err = np.abs(t.force(h0) / ref.f - 1)
    assert err[0] < 1e-3 and np.all(err[1:] < 0.1), err
