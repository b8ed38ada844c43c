"""Joint adhesive-tip fit of several curves (shared σ, w, κ; per-curve contact height and force offset) and
the automatic adhesion choice, on curves simulated from the theory and processed by the pipeline."""

import math

import pytest

from nanodrum.scaling import kappa_from_kT
from pipeline.fitting.adhesive import (ADHESION_LR_MIN, ADHESION_Z_MIN, NESTED_CHI2_TOL, adhesion_decision, adhesive_data_from_processed,
                                       fit_adhesive, fit_adhesive_joint)
from pipeline.simulate import SimulationParameters, process_simulated, write_simulated

KAPPA = kappa_from_kT(20.0)
SIGMA, W = 0.2e-3, 0.35e-3
BASE = dict(tip_radius_m=20e-9, pore_radius_m=60e-9, bending_rigidity_J=KAPPA, tension_N_per_m=SIGMA,
            adhesion_J_per_m2=W, spring_constant_N_per_m=0.02, approach_distance_m=100e-9,
            max_indentation_m=80e-9, max_force_N=150e-12, n_approach=500, n_retract=500)


def _data(folder, seed, **over):
    csv, _ = write_simulated(folder / f"c{seed}.csv", SimulationParameters(seed=seed, **dict(BASE, **over)))
    pc, _ = process_simulated(csv)
    return adhesive_data_from_processed(pc)


@pytest.fixture(scope="module")
def two_pores(tmp_path_factory):
    d = tmp_path_factory.mktemp("joint")
    return [_data(d, 3, pore_radius_m=60e-9), _data(d, 4, pore_radius_m=90e-9)]


def _within(rec, truths, n_se=3.0):
    for name, t in truths.items():
        v, e = getattr(rec, name), getattr(rec, name + "_stderr")
        assert e is not None and e > 0, (name, e)
        assert abs(v - t) < n_se * e, (name, v, e, (v - t) / e)


def test_joint_fit_of_two_pores_recovers_sigma_and_w(two_pores):
    """Two curves (R_pore 60 and 90 nm) share σ and w (κ fixed): both recovered within 3 stderr, with a
    smaller stderr than the single-curve fit of the first curve; per-curve contact heights near the true
    1 µm; the stacked χ² is the sum of the per-curve χ²."""
    rec = fit_adhesive_joint(two_pores, bending_rigidity_J=KAPPA, tension_N_per_m=0.26e-3, adhesion_J_per_m2=0.25e-3)
    assert rec.status == "ok", rec.message
    assert rec.n_curves == 2 and rec.curve_ids == [d.curve_id for d in two_pores]
    assert rec.bending_rigidity_J_fixed and rec.bending_rigidity_J_stderr is None
    _within(rec, {"tension_N_per_m": SIGMA, "adhesion_J_per_m2": W})
    # residuals: the force points outside the jump windows, one per observed jump, one prior term per fitted tilt
    assert rec.settings["baseline_tilt"]["fitted_for"] == [d.curve_id for d in two_pores]
    assert rec.n_points == sum(int(d.jump_masks()[0].sum() + d.jump_masks()[1].sum()) + len(d.jumps) + 1
                               for d in two_pores)
    per = rec.settings["per_curve"]
    assert sum(p["chisqr"] for p in per) == pytest.approx(rec.chisqr, rel=1e-6)
    for d in two_pores:
        nu = rec.nuisance[d.curve_id]
        assert abs(nu["contact_height_m"] - 1e-6) < 3 * nu["contact_height_m_stderr"] + 1e-9
        assert "force_offset_N" in nu and nu["pull_off_force_N"] < 0
    assert rec.settings["n_geometries"] == 2
    assert rec.settings["solver"]["max_path_error_over_noise"] < 0.05
    assert rec.model_selection["include"] and rec.model_selection["adhesion"] == "fit"
    one = fit_adhesive(two_pores[0], bending_rigidity_J=KAPPA, tension_N_per_m=0.26e-3, adhesion_J_per_m2=0.25e-3)
    assert rec.tension_N_per_m_stderr < one.tension_N_per_m_stderr
    assert rec.adhesion_J_per_m2_stderr < one.adhesion_J_per_m2_stderr


def test_joint_fit_of_one_curve_is_the_single_curve_fit(two_pores):
    """A second code path: the joint fit of one curve is the single-curve fit (same residual, same start)."""
    d = two_pores[0]
    a = fit_adhesive(d, bending_rigidity_J=KAPPA, tension_N_per_m=0.26e-3, adhesion_J_per_m2=0.25e-3)
    b = fit_adhesive_joint([d], bending_rigidity_J=KAPPA, tension_N_per_m=0.26e-3, adhesion_J_per_m2=0.25e-3)
    assert a.status == b.status == "ok"
    for q in ("tension_N_per_m", "adhesion_J_per_m2"):
        assert getattr(b, q) == pytest.approx(getattr(a, q), rel=1e-4)
        assert getattr(b, q + "_stderr") == pytest.approx(getattr(a, q + "_stderr"), rel=1e-2)
    assert b.chisqr == pytest.approx(a.chisqr, rel=1e-6)
    assert b.nuisance[d.curve_id]["contact_height_m"] == pytest.approx(a.nuisance[d.curve_id]["contact_height_m"],
                                                                        abs=1e-11)


def test_joint_fit_refuses_bad_input(two_pores):
    with pytest.raises(ValueError, match="unique"):
        fit_adhesive_joint([two_pores[0], two_pores[0]], bending_rigidity_J=KAPPA)
    with pytest.raises(ValueError, match="adhesion"):
        fit_adhesive_joint(two_pores, bending_rigidity_J=KAPPA, adhesion="maybe")
    with pytest.raises(ValueError, match="bending_rigidity_J"):
        fit_adhesive_joint(two_pores)


@pytest.mark.slow
def test_joint_fit_with_kappa_free_over_three_pores_recovers_all_three(tmp_path):
    """σ, κ and w all free, curves from three pore radii (60, 90, 120 nm; R_pore/λ = 3, 4.5, 6): each
    recovered within 3 stderr and the record not degenerate (one curve alone leaves them 0.99+ correlated)."""
    datas = [_data(tmp_path, 10 + i, pore_radius_m=R) for i, R in enumerate((60e-9, 90e-9, 120e-9))]
    rec = fit_adhesive_joint(datas, bending_rigidity_J=1.3 * KAPPA, tension_N_per_m=0.26e-3,
                             adhesion_J_per_m2=0.25e-3, free=("tension", "kappa", "adhesion"))
    assert rec.status == "ok", rec.message
    assert not rec.bending_rigidity_J_fixed
    _within(rec, {"tension_N_per_m": SIGMA, "bending_rigidity_J": KAPPA, "adhesion_J_per_m2": W})
    assert rec.bending_rigidity_J_stderr < 0.5 * KAPPA
    assert rec.settings["n_geometries"] == 3


# --- the adhesion choice ------------------------------------------------------------------------------------

def test_adhesion_auto_includes_adhesion_when_the_pull_off_is_significant(two_pores):
    dec = adhesion_decision(two_pores)
    assert dec["include"] and dec["Z"] > ADHESION_Z_MIN
    z = [r["z"] for r in dec["per_curve"]]
    assert dec["Z"] == pytest.approx(sum(z) / math.sqrt(2))
    for d, r in zip(two_pores, dec["per_curve"]):
        assert r["z"] == pytest.approx(-d.pull_off_force_N / d.pull_off_force_stderr_N)
    rec = fit_adhesive_joint(two_pores[:1], bending_rigidity_J=KAPPA, tension_N_per_m=0.26e-3,
                             adhesion_J_per_m2=0.25e-3, adhesion="auto")
    assert rec.model_selection["adhesion"] == "auto" and rec.model_selection["include"]
    assert not rec.adhesion_J_per_m2_fixed and rec.status == "ok"
    assert f"{ADHESION_Z_MIN:g}" in rec.model_selection["reason"]


def test_adhesion_auto_fits_the_w0_theory_without_adhesion(tmp_path):
    """A non-adhesive tip (w = 0, exact nonlinear theory, 40 nm deep): no pull-off above the noise, so 'auto' fits the
    w = 0 theory — adhesion fixed at 0 and marked fixed, σ recovered within 3 stderr, the reason recorded."""
    d = _data(tmp_path, 21, adhesion_J_per_m2=0.0, theory="fast", max_force_N=None, max_indentation_m=40e-9)
    dec = adhesion_decision([d])
    assert not dec["include"] and dec["Z"] <= ADHESION_Z_MIN
    rec = fit_adhesive_joint([d], bending_rigidity_J=KAPPA, tension_N_per_m=0.26e-3, adhesion="auto")
    assert rec.status == "ok", rec.message
    assert rec.adhesion_J_per_m2 == 0.0 and rec.adhesion_J_per_m2_fixed and rec.adhesion_J_per_m2_stderr is None
    sel = rec.model_selection
    assert not sel["include"] and "w = 0 theory" in sel["reason"]
    # without a pull-off both theories were fitted; the adhesive one does not improve χ² by the threshold
    # (a w-free fit that ended above the w = 0 minimum is restarted from it: tests/fitting/test_adhesion_nested.py)
    names = [t["theory"] for t in sel["tried"]]
    # (a restarted fit that ends on the bound w = 0 above the w = 0 fit stopped short there: the w = 0 fit is the
    # w-free model's minimum, Δχ² = 0)
    assert names[:2] == ["w = 0", "w free"] and names[2:] in (
        [], ["w free, restarted from the w = 0 fit"],
        ["w free, restarted from the w = 0 fit", "w free, at its bound w = 0: the w = 0 fit"])
    kept = [t for t in sel["tried"][1:] if t["kept"]]
    assert len(kept) == 1
    assert sel["likelihood_ratio"] == pytest.approx(sel["tried"][0]["chisqr"] - kept[0]["chisqr"])
    assert -NESTED_CHI2_TOL < sel["likelihood_ratio"] <= ADHESION_LR_MIN     # nested: not below 0 beyond tolerance
    _check_f_form(sel)
    _within(rec, {"tension_N_per_m": SIGMA})
    assert rec.settings["free"] == ["tension"]


def _check_f_form(sel, free_rec=None):
    """The compared statistic is Δχ²/s², s² = min(χ²(w = 0), χ²(w free)) over the w-free fit's dof (the F form:
    pipeline.fitting.adhesive.residual_variance_ratio), and the decision is that statistic against the threshold."""
    chi = [t["chisqr"] for t in sel["tried"] if t["kept"]]
    s2 = sel["residual_variance_ratio"]
    assert 0.5 < s2 < 2.0
    if free_rec is not None:   # the kept w-free fit: its dof from its own redchi
        assert s2 == pytest.approx(min(chi) / (free_rec.chisqr / free_rec.redchi), rel=1e-12)
    assert sel["likelihood_ratio_scaled"] == pytest.approx(sel["likelihood_ratio"] / s2, rel=1e-12)
    assert sel["include"] == (sel["likelihood_ratio_scaled"] > sel["likelihood_ratio_threshold"])
    assert f"/ {s2:.3g}" in sel["reason"]


def test_adhesion_auto_keeps_weak_adhesion_without_pull_off(tmp_path):
    """w = 0.1 mJ/m² (w̃ = 1): the branch never reaches negative force, so there is no pull-off (Z = 0), yet
    the adhesion shapes the curve; 'auto' fits both theories and keeps w by the likelihood ratio, with σ and
    w within 3 stderr (the w = 0 theory alone misses σ by tens of stderr on this curve)."""
    d = _data(tmp_path, 1000, adhesion_J_per_m2=0.1e-3)
    assert d.pull_off.status == "no_minimum"
    rec = fit_adhesive_joint([d], bending_rigidity_J=KAPPA, tension_N_per_m=0.26e-3, adhesion="auto")
    sel = rec.model_selection
    assert sel["Z"] == 0.0 and sel["include"] and sel["likelihood_ratio"] > ADHESION_LR_MIN, sel["reason"]
    _check_f_form(sel, rec)
    assert not rec.adhesion_J_per_m2_fixed and rec.status == "ok", rec.message
    _within(rec, {"tension_N_per_m": SIGMA, "adhesion_J_per_m2": 0.1e-3})
    flat = sel["tried"][0]
    assert flat["theory"] == "w = 0" and flat["chisqr"] > rec.chisqr + ADHESION_LR_MIN


def test_contact_hidden_in_the_noise_is_found_with_a_wider_pre_contact_window(tmp_path):
    """w = 0.2 mJ/m² at σ̃ = 1 (w̃ = 2): attraction and repulsion nearly cancel, the force stays within the
    noise for ~60 nm after contact, and the contact start (first deviation) lies ~63 nm below the true
    contact.  With the default window (0.3 × the indentation above the start) the true contact is outside
    the data; with pre_contact_m = 80 nm the profiled start reaches it and σ, w come back within 3 stderr."""
    csv, _ = write_simulated(tmp_path / "hid.csv", SimulationParameters(seed=1000, **dict(BASE, adhesion_J_per_m2=0.2e-3)))
    pc, _ = process_simulated(csv)
    d = adhesive_data_from_processed(pc, pre_contact_m=80e-9)
    assert 1e-6 - d.contact_height_m > 40e-9  # the start is far below the true contact (1 µm)
    rec = fit_adhesive_joint([d], bending_rigidity_J=KAPPA, tension_N_per_m=0.26e-3, adhesion_J_per_m2=0.16e-3)
    assert rec.status == "ok", rec.message
    _within(rec, {"tension_N_per_m": SIGMA, "adhesion_J_per_m2": 0.2e-3})
    nu = rec.nuisance[d.curve_id]
    assert abs(nu["contact_height_m"] - 1e-6) < 3 * nu["contact_height_m_stderr"] + 1e-9
