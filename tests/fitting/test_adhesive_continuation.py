"""A least-squares run of the adhesive fit that stops at its evaluation budget is continued once from its end
(pipeline.fitting.adhesive._exhausted): with a budget too small for one run the fit still converges, to the
minimum the full-budget fit finds."""

import pytest

from nanodrum.scaling import kappa_from_kT
from pipeline.fitting.adhesive import adhesive_data_from_processed, fit_adhesive, fit_adhesive_joint
from pipeline.simulate import SimulationParameters, process_simulated, write_simulated

KAPPA = kappa_from_kT(20.0)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    p = SimulationParameters(seed=3, tip_radius_m=20e-9, pore_radius_m=60e-9, bending_rigidity_J=KAPPA,
                             tension_N_per_m=0.2e-3, adhesion_J_per_m2=1e-9, spring_constant_N_per_m=0.02,
                             approach_distance_m=100e-9, max_indentation_m=80e-9, max_force_N=150e-12,
                             n_approach=500, n_retract=500)
    csv, _ = write_simulated(tmp_path_factory.mktemp("cont") / "c.csv", p)
    pc, _ = process_simulated(csv)
    return adhesive_data_from_processed(pc)


@pytest.mark.parametrize("joint", [False, True])
def test_a_run_that_exhausts_its_budget_is_continued(data, joint):
    def fit(max_nfev):
        kw = dict(bending_rigidity_J=KAPPA, tension_N_per_m=0.4e-3, max_nfev=max_nfev, restarts=0)
        if joint:
            return fit_adhesive_joint([data], adhesion="none", **kw)
        return fit_adhesive(data, adhesion_J_per_m2=0.0, free=("tension",), **kw)
    full = fit(300)
    assert full.status == "ok" and len(full.settings["runs"]) == 1, full.message
    n_one = full.settings["runs"][0]["nfev"]
    budget = (3 * n_one) // 4                # too small for one run, enough for two
    assert budget < n_one
    short = fit(budget)
    runs = short.settings["runs"]
    assert not runs[0]["success"] and runs[0]["nfev"] >= budget
    assert runs[1]["from"].startswith("continued from run 0") and short.settings["chosen_run"] == 1
    assert short.status == "ok", short.message
    assert short.chisqr == pytest.approx(full.chisqr, abs=1e-3)
    assert short.tension_N_per_m == pytest.approx(full.tension_N_per_m, rel=1e-3)
    assert short.nfev == runs[0]["nfev"] + runs[1]["nfev"]
