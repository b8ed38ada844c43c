"""The null law of the adhesion choice's likelihood ratio (``adhesion: auto`` without a pull-off): w >= 0 on its
bound, with an effect on the data whose direction turns as w grows.  Known answers of the linearised law and the
Davies bound, and the choice on a simulated w = 0 curve."""

import math

import numpy as np
import pytest
from scipy import stats

from nanodrum.scaling import kappa_from_kT
from pipeline.fitting.adhesive import (ADHESION_ALPHA, ADHESION_LR_MIN, adhesive_data_from_processed,
                                       fit_adhesive_joint, likelihood_ratio_p_value, likelihood_ratio_threshold,
                                       linearised_null_law)
from pipeline.simulate import SimulationParameters, process_simulated, write_simulated

KAPPA = kappa_from_kT(20.0)


def _law(directions, q_norm, draws=200_000, free_amplitude=True):
    """The linearised law for unit directions (rows) and effect sizes, as w_direction_rotation gives them."""
    U = np.asarray(directions, float)
    R = np.linalg.qr(U.T, mode="r")
    return linearised_null_law({"gram_factor": R.tolist(), "q_norm": list(q_norm)}, draws=draws,
                               free_amplitude=free_amplitude)


def test_one_direction_gives_the_regular_boundary_law():
    """A w effect that keeps its direction (dense grid of sizes): Δχ² = max(0, ζ)², i.e. ½χ²₀ + ½χ²₁."""
    q = np.geomspace(0.01, 20.0, 400)
    for free in (True, False):   # with a dense grid of sizes the fixed-amplitude law is the free one
        law = _law(np.tile([1.0, 0.0, 0.0], (q.size, 1)), q, free_amplitude=free)
        for c in (0.5, 1.0, 2.71, 5.41):
            expected = 0.5 * stats.chi2.sf(c, 1)
            assert np.mean(law > c) == pytest.approx(expected, abs=4 * math.sqrt(expected / law.size) + 2e-3)
        assert np.mean(law == 0.0) == pytest.approx(0.5, abs=0.005)


def test_two_orthogonal_directions_give_the_sup_of_two_normals():
    """The effect jumps to an orthogonal direction halfway (dense sizes on each): Δχ² = max(0, ζ1, ζ2)²,
    P(Δχ² > c) = 1 − Φ(√c)², above the regular law — the excess a turning w effect makes."""
    q = np.geomspace(0.01, 20.0, 200)
    U = np.vstack([np.tile([1.0, 0.0], (q.size, 1)), np.tile([0.0, 1.0], (q.size, 1))])
    law = _law(U, np.concatenate([q, q]))
    assert np.array_equal(law, _law(U[[0, -1]], [1.0, 1.0]))   # free amplitude: only the directions count
    for c in (1.0, 2.71, 5.41):
        expected = 1.0 - stats.norm.cdf(math.sqrt(c)) ** 2
        assert np.mean(law > c) == pytest.approx(expected, abs=4 * math.sqrt(expected / law.size) + 2e-3)
        assert expected > 1.8 * 0.5 * stats.chi2.sf(c, 1)


def test_the_law_is_seeded():
    q = np.geomspace(0.1, 8.0, 10)
    ang = np.linspace(0.0, 1.5, 10)
    U = np.c_[np.cos(ang), np.sin(ang)]
    assert np.array_equal(_law(U, q, 20_000), _law(U, q, 20_000))


def test_davies_bound():
    """No rotation: the regular law's level ½·P(χ²₁ > 9) at 9; the bound grows with the rotation, and bounds
    the linearised law of a direction turning through a quarter circle."""
    assert ADHESION_ALPHA == pytest.approx(0.5 * stats.chi2.sf(ADHESION_LR_MIN, 1), rel=1e-12)
    assert likelihood_ratio_threshold(0.0) == pytest.approx(ADHESION_LR_MIN, rel=1e-9)
    assert likelihood_ratio_threshold(1.0) < likelihood_ratio_threshold(3.0)
    assert likelihood_ratio_p_value(-0.1, 2.0) == 1.0
    ang = np.linspace(0.0, math.pi / 2, 60)
    q = np.geomspace(0.05, 8.0, 60)
    law = _law(np.c_[np.cos(ang), np.sin(ang)], q)
    fixed = _law(np.c_[np.cos(ang), np.sin(ang)], q, free_amplitude=False)
    for c in (1.0, 2.71, 5.41):
        assert np.mean(fixed > c) <= np.mean(law > c) <= likelihood_ratio_p_value(c, math.pi / 2) + 3e-3


def test_auto_on_a_w0_curve_uses_the_threshold_of_its_rotation(tmp_path):
    """A w = 0 curve: the record says the rotation of the w effect (measured, > 1 rad here), the threshold of its
    null law (above 9, at level ADHESION_ALPHA) and the p-value of the observed Δχ²."""
    p = SimulationParameters(seed=7, tip_radius_m=20e-9, pore_radius_m=60e-9, bending_rigidity_J=KAPPA,
                             tension_N_per_m=0.2e-3, adhesion_J_per_m2=1e-9, spring_constant_N_per_m=0.02,
                             approach_distance_m=100e-9, max_indentation_m=80e-9, max_force_N=150e-12,
                             n_approach=500, n_retract=500)
    csv, _ = write_simulated(tmp_path / "c.csv", p)
    pc, _ = process_simulated(csv)
    d = adhesive_data_from_processed(pc)
    rec = fit_adhesive_joint([d], bending_rigidity_J=KAPPA, tension_N_per_m=0.26e-3, adhesion="auto")
    sel = rec.model_selection
    rot = sel["w_direction_rotation"]
    assert rot["success"], rot["message"]
    assert rot["rotation_rad"] > 1.0 and rot["q_norm"][-1] > 8.0
    # the fixed-amplitude law: above 9, below the free-amplitude law, which is at most the Davies bound of its rotation
    # (the bound is for the sup over the continuous curve; the grid's sup is lower; ± the draws' precision)
    assert ADHESION_LR_MIN < sel["likelihood_ratio_threshold"] < rot["free_amplitude_law_threshold"]
    assert rot["free_amplitude_law_threshold"] < likelihood_ratio_threshold(rot["rotation_rad"]) + 0.2
    assert not sel["include"] and sel["likelihood_ratio"] < sel["likelihood_ratio_threshold"]
    assert 0.0 < sel["likelihood_ratio_p_value"] <= 1.0 and sel["level"] == ADHESION_ALPHA
    assert "turning by" in sel["reason"]
    # the rotation from the w = 0 fit's own least-squares Jacobian and warm model: no Jacobian evaluation (r(0) and
    # the w grid only); test_adhesion_model_interval checks it against central differences (slow)
    assert rot["jacobian"].startswith("the w = 0 fit's least-squares Jacobian")
    assert rot["n_evaluations"] == 1 + len(rot["w_tilde"])
    # w rejected: sigma over the w the data do not exclude contains the w = 0 fit's 2-stderr interval, up to a w > 0
    se = rec.tension_N_per_m_stderr
    assert rec.tension_model_lower_N_per_m <= rec.tension_N_per_m - 2 * se
    assert rec.tension_model_upper_N_per_m >= rec.tension_N_per_m + 2 * se
    assert rec.adhesion_upper_J_per_m2 > 0 and "not excluded" in rec.model_interval_message
    mi = sel["tension_model_interval"]
    assert mi["success"] and mi["method"] == "exact profile" and not mi["open"]
    lowest = min([0.0, -sel["likelihood_ratio"]] + [p["delta_chi2"] for p in mi["profile"]])
    for p in mi["profile"]:   # every exact point is classified by the threshold the choice used
        assert p["allowed"] == (p["delta_chi2"] - lowest <= sel["likelihood_ratio_threshold"])
    allowed = [p["adhesion_J_per_m2"] for p in mi["profile"] if p["allowed"]]
    excluded = [p["adhesion_J_per_m2"] for p in mi["profile"] if not p["allowed"]]
    assert excluded and max(allowed, default=0.0) <= rec.adhesion_upper_J_per_m2 <= min(excluded)
