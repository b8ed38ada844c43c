"""The baseline's slope error as a nuisance of the adhesive fit (a tilt with the baseline fit's slope stderr as a
Gaussian prior): the σ stderr it gives equals first-order propagation of the slope's variance, computed
independently by refitting the data with a tilt added."""

import dataclasses
import math

import numpy as np
import pytest

from nanodrum.scaling import kappa_from_kT
from pipeline.fitting.adhesive import adhesive_data_from_processed, baseline_tilt_prior_N_per_m, fit_adhesive_joint
from pipeline.simulate import SimulationParameters, process_simulated, write_simulated

KAPPA = kappa_from_kT(20.0)
BASE = dict(tip_radius_m=20e-9, pore_radius_m=60e-9, bending_rigidity_J=KAPPA, tension_N_per_m=0.2e-3,
            adhesion_J_per_m2=1e-9, spring_constant_N_per_m=0.02, approach_distance_m=100e-9,
            max_indentation_m=80e-9, max_force_N=150e-12, n_approach=500, n_retract=500)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    csv, _ = write_simulated(tmp_path_factory.mktemp("tilt") / "c.csv", SimulationParameters(seed=3, **BASE))
    pc, _ = process_simulated(csv)
    return adhesive_data_from_processed(pc)


def _fit(d, tilt):
    return fit_adhesive_joint([d], bending_rigidity_J=KAPPA, tension_N_per_m=0.26e-3, adhesion="none",
                              fit_baseline_tilt=tilt)


def test_tilt_nuisance_propagates_the_baseline_slope_variance(data):
    se_b = baseline_tilt_prior_N_per_m(data)
    assert se_b is not None and se_b > 0
    plain, tilted = _fit(data, False), _fit(data, True)
    assert plain.status == "ok" and tilted.status == "ok", (plain.message, tilted.message)
    assert tilted.settings["baseline_tilt"]["fitted_for"] == [data.curve_id]
    assert plain.settings["baseline_tilt"]["fitted_for"] == []
    nu = tilted.nuisance[data.curve_id]
    # the fit window hardly constrains the slope: its posterior stderr is the prior's at most (lmfit scales the
    # covariance by redchi)
    assert nu["baseline_tilt_N_per_m_stderr"] <= se_b * math.sqrt(max(tilted.redchi, 1.0)) * 1.001
    assert abs(nu["baseline_tilt_N_per_m"]) < 3 * se_b
    # second method: dσ/d(slope) by refitting the data with a tilt of the corrected force added (no nuisance)
    eps = 3.0 * se_b
    shifted = dataclasses.replace(
        data, force_approach_N=data.force_approach_N + eps * (data.height_approach_m - data.contact_height_m),
        force_retract_N=data.force_retract_N + eps * (data.height_retract_m - data.contact_height_m))
    moved = _fit(shifted, False)
    assert moved.status == "ok", moved.message
    dsig = (moved.tension_N_per_m - plain.tension_N_per_m) / eps
    propagated = math.hypot(plain.tension_N_per_m_stderr, se_b * dsig)
    assert tilted.tension_N_per_m_stderr > 1.05 * plain.tension_N_per_m_stderr   # the slope error matters here
    assert tilted.tension_N_per_m_stderr == pytest.approx(propagated, rel=0.1)
    # the prior term counts as one residual and the tilt as one parameter: redchi's degrees of freedom unchanged
    assert tilted.n_points - tilted.n_free == plain.n_points - plain.n_free


def test_no_tilt_without_a_baseline_covariance(data):
    d = dataclasses.replace(data, baseline_covariance=None)
    rec = _fit(d, True)
    assert rec.settings["baseline_tilt"]["fitted_for"] == []
    assert "no baseline covariance" in rec.settings["baseline_tilt"]["message"]
    assert "baseline_tilt_N_per_m" not in rec.nuisance[d.curve_id]
