"""Systematic Monte Carlo (spring constant, tip and pore radius) of the adhesive-tip fit, on a curve simulated
from the theory and processed by the pipeline (σ̃ ≈ 1, w̃ ≈ 3.4, κ fixed)."""

import math

import numpy as np
import pytest

from nanodrum.scaling import kappa_from_kT
from pipeline.analyze.run import _fit
from pipeline.fitting.adhesive import adhesive_data_from_processed, fit_adhesive_joint
from pipeline.fitting.uncertainty import scaled_spring_constant, systematic_mc
from pipeline.simulate import SimulationParameters, process_simulated, write_simulated

KAPPA = kappa_from_kT(20.0)
SIGMA, W = 0.2e-3, 0.35e-3
BASE = dict(tip_radius_m=20e-9, pore_radius_m=60e-9, bending_rigidity_J=KAPPA, tension_N_per_m=SIGMA,
            adhesion_J_per_m2=W, spring_constant_N_per_m=0.02, approach_distance_m=100e-9,
            max_indentation_m=80e-9, max_force_N=150e-12, n_approach=500, n_retract=500)


@pytest.fixture(scope="module")
def curve(tmp_path_factory):
    csv, _ = write_simulated(tmp_path_factory.mktemp("sysmc") / "c3.csv", SimulationParameters(seed=3, **BASE))
    pc, _ = process_simulated(csv)
    return adhesive_data_from_processed(pc)


@pytest.fixture(scope="module")
def nominal(curve):
    rec = fit_adhesive_joint([curve], bending_rigidity_J=KAPPA, tension_N_per_m=0.26e-3, adhesion_J_per_m2=0.25e-3)
    assert rec.status == "ok", rec.message
    return rec


def _refit(rec, kappa=KAPPA, **kw):
    return lambda ds: fit_adhesive_joint(ds, bending_rigidity_J=kappa, tension_N_per_m=rec.tension_N_per_m,
                                         adhesion_J_per_m2=rec.adhesion_J_per_m2, search=False, **kw)


def test_spring_constant_scaling_of_the_data(curve):
    """k_c·f: forces, noise, k_c ×f, baseline covariance's force terms ×f², heights and the deflection F/k_c
    unchanged; the observed jumps (if any) and the pull-off scale with f."""
    f = 1.3
    s = scaled_spring_constant(curve, f)
    assert np.array_equal(s.height_approach_m, curve.height_approach_m)
    assert np.array_equal(s.height_retract_m, curve.height_retract_m)
    assert np.allclose(s.force_retract_N / s.spring_constant_N_per_m,
                       curve.force_retract_N / curve.spring_constant_N_per_m, rtol=1e-14, atol=0)
    assert s.noise_N == pytest.approx(f * curve.noise_N, rel=1e-14)
    b0, b1 = curve.baseline_covariance, s.baseline_covariance
    assert b1[0] == b0[0] and all(x1 == pytest.approx(f * f * x0, rel=1e-14) for x0, x1 in zip(b0[1:], b1[1:]))
    assert s.baseline_stderr_N(curve.contact_height_m) == pytest.approx(
        f * curve.baseline_stderr_N(curve.contact_height_m), rel=1e-12)
    assert s.pull_off_force_N == pytest.approx(f * curve.pull_off_force_N, rel=1e-9)


def test_draws_are_seeded(curve, nominal):
    """Same seed: the same factors and the same fitted numbers, bit for bit; the spring-constant factor is the
    first normal of numpy's default_rng(seed), scaled by the relative uncertainty."""
    kw = dict(n_draws=2, seed=7, spring_constant_rel=0.05, tip_radius_rel=0.05, pore_radius_rel=0.02)
    a = systematic_mc(_refit(nominal), [curve], **kw)
    b = systematic_mc(_refit(nominal), [curve], **kw)
    assert a["n_failed"] == 0, a["draws"]
    for ra, rb in zip(a["draws"], b["draws"]):
        for k in ("spring_constant_factor", "geometry_factors", "tension_N_per_m", "adhesion_J_per_m2", "chisqr"):
            assert ra[k] == rb[k], k
    assert a["draws"][0]["spring_constant_factor"] == 1.0 + 0.05 * np.random.default_rng(7).standard_normal()
    assert a["adhesion_J_per_m2"]["std"] == b["adhesion_J_per_m2"]["std"] > 0
    assert a["draws"][0]["tension_N_per_m"] != a["draws"][1]["tension_N_per_m"]


def test_spring_constant_draw_obeys_the_scaling_law(curve, nominal):
    """Derived check (module doc of pipeline.fitting.uncertainty): forces ×f at fixed lengths is the same model
    with (σ, κ, w) ×f, so the draw at k_c·f with κ fixed at κ₀ must equal f times the fit of the *unscaled*
    data with κ fixed at κ₀/f — an independent fit that scales no data.  Also the draw moved σ by much more
    than that agreement (the check is not trivially met by an unperturbed fit)."""
    mc = systematic_mc(_refit(nominal), [curve], n_draws=1, seed=6, spring_constant_rel=0.1, tip_radius_rel=0.0,
                       pore_radius_rel=0.0)
    d = mc["draws"][0]
    f = d["spring_constant_factor"]
    assert d["status"] == "ok", d["message"]
    assert abs(f - 1.0) > 0.05 and d["geometry_factors"][0] == {"tip_radius": 1.0, "pore_radius": 1.0}
    ref = _refit(nominal, kappa=KAPPA / f)([curve])
    assert ref.status == "ok", ref.message
    se_s, se_w = nominal.tension_N_per_m_stderr, nominal.adhesion_J_per_m2_stderr
    assert abs(d["tension_N_per_m"] - f * ref.tension_N_per_m) < 0.1 * f * se_s
    assert abs(d["adhesion_J_per_m2"] - f * ref.adhesion_J_per_m2) < 0.1 * f * se_w
    assert d["chisqr"] == pytest.approx(ref.chisqr, rel=1e-3)   # the same χ² surface
    assert abs(d["tension_N_per_m"] - nominal.tension_N_per_m) > 0.5 * se_s


def test_failed_draws_are_counted_not_hidden(curve, nominal):
    """A draw whose fit does not converge, or raises, is counted with its status and message; with fewer than
    two usable draws there is no systematic stderr and the record's message says so."""
    rec = fit_adhesive_joint([curve], bending_rigidity_J=KAPPA, tension_N_per_m=nominal.tension_N_per_m,
                             adhesion_J_per_m2=nominal.adhesion_J_per_m2, search=False, max_nfev=3)
    rec.status, rec.message = "ok", "ok"   # stands for a nominal fit; only the draws' bookkeeping is tested
    mc = systematic_mc(_refit(nominal, max_nfev=3), [curve], n_draws=2, seed=1, record=rec)
    assert mc["n_failed"] == 2 and mc["failed_statuses"] == {"not_converged": 2}
    assert all(r["status"] == "not_converged" and "did not succeed" in r["message"] for r in mc["draws"])
    assert rec.tension_N_per_m_sys_stderr is None and "tension_N_per_m" not in mc
    assert "2 of 2 draw(s) failed (not_converged: 2)" in rec.message
    assert "no systematic stderr for tension_N_per_m, adhesion_J_per_m2" in rec.message

    def raises(ds):
        raise ValueError("no good")
    mc = systematic_mc(raises, [curve], n_draws=3, seed=1)
    assert mc["n_failed"] == 3 and mc["failed_statuses"] == {"failed": 3}
    assert mc["draws"][0]["message"] == "fit raised ValueError: no good"


def test_analyze_fit_runs_the_systematic_mc_for_adhesive_tip(curve):
    """run._fit (what `nanodrum analyze` calls) with systematic_draws > 0 on adhesive_tip: the Monte Carlo runs
    (no 'not run' in the message), every draw refitted from the nominal values without a start search and with
    the nominal adhesion choice; every draw is either used or counted as failed, and the message says how many
    failed.  (Small uncertainties: with 10 % on k_c and the tip radius some draws of this curve end at σ = 0,
    see the report of issue 5.)"""
    spec = {"strategy": "adhesive_tip", "model": "auto", "bending_rigidity_J": KAPPA, "start_bending_rigidity_J": None,
            "start_tension_N_per_m": 0.26e-3, "start_adhesion_J_per_m2": 0.25e-3, "adhesive_fit": "joint",
            "adhesion": "auto", "fit_force_offset": True, "systematic_draws": 2, "seed": 2}
    unc = {"spring_constant_rel": 0.03, "tip_radius_rel": 0.02, "pore_radius_rel": 0.01}
    rec = _fit(spec, [curve], unc)
    assert rec.status == "ok", rec.message
    assert "not run" not in rec.message
    mc = rec.settings["systematic_mc"]
    assert mc["refit"]["start"] == pytest.approx({"bending_rigidity_J": KAPPA, "tension_N_per_m": rec.tension_N_per_m,
                                                  "adhesion_J_per_m2": rec.adhesion_J_per_m2}, rel=1e-12)
    assert {k: mc["refit"][k] for k in ("free", "adhesion", "search")} == {
        "free": ["tension", "adhesion"], "adhesion": "fit", "search": False}
    assert rec.model_selection["include"]
    good = [r for r in mc["draws"] if r["status"] in ("ok", "degenerate")]
    assert mc["n_draws"] == 2 and mc["n_failed"] == 2 - len(good)
    assert ("draw(s) failed" in rec.message) == (mc["n_failed"] > 0)
    assert len(good) == 2, mc["draws"]
    assert rec.tension_N_per_m_sys_stderr == pytest.approx(np.std([r["tension_N_per_m"] for r in good], ddof=1))
    assert mc["adhesion_J_per_m2"]["std"] == pytest.approx(np.std([r["adhesion_J_per_m2"] for r in good], ddof=1))
    assert rec.adhesion_J_per_m2_sys_stderr == pytest.approx(mc["adhesion_J_per_m2"]["std"])  # a record field
    assert rec.to_dict()["adhesion_J_per_m2_sys_stderr"] == rec.adhesion_J_per_m2_sys_stderr
    assert rec.tension_N_per_m_sys_stderr > 0


def test_curves_with_the_same_radii_share_the_geometry_draw(curve):
    """Three curves stated with one tip and one pore radius (the adhesive example: one tip, one pore) get the same
    tip and pore factor in every draw; a curve with another pore radius gets its own pore factor, the same tip
    factor.  (The fit function only records the drawn data: this checks the draws, not a fit.)"""
    import dataclasses
    other = dataclasses.replace(curve, curve_id="other pore", pore_radius_m=90e-9)
    same = [dataclasses.replace(curve, curve_id=f"c{i}") for i in range(2)]
    seen = []

    def record(ds):
        seen.append([(d.tip_radius_m, d.pore_radius_m, d.spring_constant_N_per_m) for d in ds])
        raise RuntimeError("not fitted")
    mc = systematic_mc(record, [curve, *same, other], n_draws=4, seed=3)
    assert mc["n_failed"] == 4
    for ds in seen:
        (t0, p0, k0), (t1, p1, k1), (t2, p2, k2), (t3, p3, k3) = ds
        assert t0 == t1 == t2 == t3 and p0 == p1 == p2 and k0 == k1 == k2 == k3
        assert p3 / 90e-9 != p0 / 60e-9
    assert len({ds[0][0] for ds in seen}) == 4   # a new tip factor in every draw
