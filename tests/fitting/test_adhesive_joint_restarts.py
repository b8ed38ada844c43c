"""The joint adhesive fit's restarts (probes around the result, a new run from a lower probe), as the single-curve
fit's: the R_pore/λ = 30 curve on which one least-squares run stops in a local minimum."""

import pytest

from nanodrum.scaling import kappa_from_kT
from pipeline.fitting.adhesive import FIT_DT, PROBE_MIN_DROP, adhesive_data_from_processed, fit_adhesive_joint
from pipeline.simulate import SimulationParameters, process_simulated, write_simulated

KAPPA = 20 * 1.380649e-23 * 298.15
SIGMA, W = 20.6e-3, 6.0e-3   # σ̃ = 100, R_pore/λ = 30, w̃ = 60 (benchmarks/adhesive_recovery.py, high tension)


@pytest.mark.slow
def test_joint_fit_restarts_leave_the_local_minimum(tmp_path):
    """Seed 2: from its start search one run ends at χ² 596.1 with w 13 stderr off and status ok (a softened jump
    next to a noisy point: a minimum one data point deep); the probes find a lower point and the restarted run ends
    18.3 lower with σ and w within 3 stderr.  The single-curve fit does the same (reports/adhesive_recovery.md).
    At FIT_DT (unstaged), so that the record's runs are the restart loop's alone; the staged default (a coarse stage
    and a polish on a new grid) leaves the same local minimum too."""
    p = SimulationParameters(seed=2, tip_radius_m=20e-9, pore_radius_m=60e-9, bending_rigidity_J=KAPPA,
                             tension_N_per_m=SIGMA, adhesion_J_per_m2=W, spring_constant_N_per_m=0.02,
                             approach_distance_m=150e-9, max_indentation_m=80e-9, max_force_N=400e-12,
                             n_approach=1000, n_retract=1000)
    csv, _ = write_simulated(tmp_path / "c.csv", p)
    pc, _ = process_simulated(csv)
    d = adhesive_data_from_processed(pc)
    once = fit_adhesive_joint([d], bending_rigidity_J=KAPPA, restarts=0, dt=FIT_DT)
    again = fit_adhesive_joint([d], bending_rigidity_J=KAPPA, dt=FIT_DT)
    assert once.settings["runs"] and len(once.settings["runs"]) == 1 and not once.settings["probe_rounds"]
    w_pull = lambda r: (r.adhesion_J_per_m2 - W) / r.adhesion_J_per_m2_stderr
    s_pull = lambda r: (r.tension_N_per_m - SIGMA) / r.tension_N_per_m_stderr
    assert abs(w_pull(once)) > 5                              # the local minimum (the case this fixes)
    assert again.settings["chosen_run"] >= 1
    assert again.chisqr < once.chisqr - 10 * PROBE_MIN_DROP
    assert again.settings["restarts"]["chisqr_of_runs"][0] == pytest.approx(once.chisqr, rel=1e-9)
    assert again.status == "ok", again.message
    assert abs(w_pull(again)) < 3 and abs(s_pull(again)) < 3
    assert again.nfev > once.nfev
    # the staged default: the same local minimum without restarts, left with them
    once_s = fit_adhesive_joint([d], bending_rigidity_J=KAPPA, restarts=0)
    again_s = fit_adhesive_joint([d], bending_rigidity_J=KAPPA)
    assert abs(w_pull(once_s)) > 5 and not once_s.settings["probe_rounds"]
    assert again_s.status == "ok" and abs(w_pull(again_s)) < 3 and abs(s_pull(again_s)) < 3
    assert again_s.chisqr < once_s.chisqr - 10 * PROBE_MIN_DROP
