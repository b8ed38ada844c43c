"""The tabulated master curve against the exact solver at points between the grid nodes."""
import numpy as np
import pytest

from nanodrum.curve import force_indentation
from nanodrum.linear import LinearProblem
from pipeline.fitting.master_table import MasterTable, TABLE_PATH

#: bound asserted on the relative force error between the nodes; measured maximum 2.7e-4 over
#: (σ̃, R̃_pore) ∈ {(0.3, 2.5), (7, 4), (0, 3), (40, 6), (2.2, 1.6), (300, 3.5)} × u ∈ [0.002, 0.62]
ERROR_BOUND = 5e-4


@pytest.fixture(scope="module")
def table():
    if not TABLE_PATH.exists():
        pytest.fail(f"master table missing: {TABLE_PATH} (python -m pipeline.tables.make_master_table)")
    return MasterTable()


@pytest.mark.parametrize("sigma, pore, u_top", [(0.3, 2.5, 0.62), (7.0, 4.0, 0.62), (0.0, 3.0, 0.3),
                                                 (300.0, 3.5, 0.62)])
def test_table_force_between_nodes(table, sigma, pore, u_top):
    hmax = 0.5 * pore**2
    u = np.array([0.0023, 0.031, 0.17, u_top])
    h = u * hmax
    # the exact reference by the mesh solver (forces equal to collocation at tol 1e-10 within 2e-9 on these
    # cases, measured; ~100x cheaper): a solver independent of the one that built the table's nodes
    exact = force_indentation(sigma, 0.0, pore, h, method="mesh")
    assert exact.all_success and set(exact.methods_used) == {"mesh"}
    lin = LinearProblem(sigma, 0.0, pore)
    flin = np.array([lin.solutions_at_h0(x)[0].f for x in h])
    approx = table.ratio(sigma, pore, u) * flin
    assert np.all(np.isfinite(approx))
    assert np.max(np.abs(approx / exact.f - 1)) < ERROR_BOUND


def test_table_refuses_next_to_unsolved_points(table):
    """sigma = 0, R_pore = 3: some deep points were not solved when the table was built; queries
    whose cubic stencil touches them are refused."""
    assert np.isnan(table.ratio(0.0, 3.0, [0.62])[0])


def test_table_refuses_outside(table):
    assert np.all(np.isnan(table.ratio(5000.0, 3.0, [0.1])))  # sigma beyond the table
    assert np.all(np.isnan(table.ratio(1.0, 30.0, [0.1])))    # pore beyond the table
    assert np.all(np.isnan(table.ratio(1.0, 3.0, [0.95])))    # beyond the tabulated indentation


def test_small_indentation_extension_is_quadratic(table):
    r = table.ratio(1.0, 3.0, [1e-4, 2e-4])
    assert (1 - r[1]) / (1 - r[0]) == pytest.approx(4.0, rel=1e-9)


def test_table_theory_fit_equals_collocation_fit(tmp_path):
    """A single-curve sigma fit (kappa fixed) on nonlinear simulated data: the table theory gives the
    exact theory's sigma to well below its stderr (measured 1.4e-5 relative against collocation).  The exact
    fit and the simulation use the mesh solver, whose forces equal collocation's to ~1e-10
    (tests/core/test_mesh_curve.py): same sigma, a fraction of the cost."""
    from pipeline.fitting import models
    from pipeline.fitting.data import fit_data_from_processed
    from pipeline.fitting.strategies import fit_tension
    from pipeline.simulate import SimulationParameters, process_simulated, write_simulated

    p = SimulationParameters(seed=3, theory="mesh")
    csv, _ = write_simulated(tmp_path / "c.csv", p)
    pc, _ = process_simulated(csv)
    d = fit_data_from_processed(pc)
    models._CACHE.clear()
    a = fit_tension(d, p.bending_rigidity_J, "table")
    models._CACHE.clear()
    b = fit_tension(d, p.bending_rigidity_J, "mesh")
    assert a.status == b.status == "ok"
    assert abs(a.tension_N_per_m - b.tension_N_per_m) < 0.01 * b.tension_N_per_m_stderr
    assert abs(a.tension_N_per_m - 1.1e-3) < 2.5 * a.tension_N_per_m_stderr
