"""Adhesive tip: simulator with w > 0, the path-model fit of σ and w, and the pull-off inversion."""

import json
import math

import numpy as np
import pytest

from nanodrum.scaling import kappa_from_kT
from pipeline.fitting.adhesive import (PROBE_MIN_DROP, adhesion_from_pull_off, adhesive_data_from_processed,
                                       first_deviation_height, fit_adhesive)
from pipeline.simulate import AdhesiveSimulationError, SimulationParameters, process_simulated, simulate_curve, \
    write_simulated

KAPPA = kappa_from_kT(20.0)
# sigma~ = 0.97, w~ = 3.4, R_pore~ = 3, k_c~ = 31: adhesion peak of ~ -40 pN, noise ~ 9 pN
ADHESIVE = dict(tip_radius_m=20e-9, pore_radius_m=60e-9, bending_rigidity_J=KAPPA, tension_N_per_m=0.2e-3,
                adhesion_J_per_m2=0.35e-3, spring_constant_N_per_m=0.02, approach_distance_m=100e-9,
                max_indentation_m=80e-9, max_force_N=150e-12, n_approach=500, n_retract=500)


@pytest.fixture(scope="module")
def adhesive_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("adh")
    return write_simulated(d / "adh.csv", SimulationParameters(seed=3, **ADHESIVE))


def test_simulated_adhesive_curve_is_physical(adhesive_file):
    csv, js = adhesive_file
    side = json.loads(js.read_text())
    der = side["derived"]
    p = SimulationParameters(seed=3, **ADHESIVE)
    sim = simulate_curve(p)
    t = sim["truth"]
    n = p.n_approach
    F, h = t["force_N"], sim["height_m"]
    hc = p.contact_height_m
    # free cantilever before contact on approach, and at the end of the retraction
    assert np.all(F[:n][h[:n] > hc] == 0.0)
    assert F[-1] == 0.0
    # adhesion: the retraction holds negative force, its minimum is the recorded pull-off force
    assert der["pull_off_force_N"] < -3 * t["force_noise_N"]
    assert np.min(F[n:]) == pytest.approx(der["pull_off_force_N"], rel=1e-9)
    # approach stops at the trigger force
    assert F[n - 1] == pytest.approx(p.max_force_N, rel=0.05)
    # k d = F, and the tip position obeys the base relation x = h_c - (h + d) in contact
    assert np.allclose(p.spring_constant_N_per_m * t["deflection_m"], F)
    inside = F != 0
    assert np.allclose((hc - (h + t["deflection_m"]))[inside], t["indentation_m"][inside], atol=1e-12)
    assert der["branch"]["success"] and der["truth_theory"].startswith("nonlinear origin branch")
    # seeded
    csv2, _ = write_simulated(csv.parent / "again.csv", p)
    assert csv.read_text().splitlines()[2:] == csv2.read_text().splitlines()[2:]


def test_adhesive_simulation_refusals():
    # R_pore/λ ≈ 200: beyond the branch solver's range (nanodrum.origin.MAX_PORE_OVER_LAMBDA = 150)
    with pytest.raises(AdhesiveSimulationError, match="R_pore/lambda"):
        simulate_curve(SimulationParameters(tension_N_per_m=0.5, adhesion_J_per_m2=1e-4))
    short = dict(ADHESIVE, adhesion_J_per_m2=1.0e-3, approach_distance_m=2e-9)  # snaps off ~7 nm above contact
    with pytest.raises(AdhesiveSimulationError, match="approach_distance_m"):
        simulate_curve(SimulationParameters(**short))


def test_first_deviation_height():
    h = np.linspace(100.0, 0.0, 201)
    F = np.where(h < 40.0, -(40.0 - h), 0.0) + np.random.default_rng(0).normal(0, 0.5, h.size)
    hc = first_deviation_height(h, F, 0.5)
    assert 35.0 < hc <= 41.0
    assert first_deviation_height(h, np.random.default_rng(1).normal(0, 0.5, h.size), 0.5) is None


def test_fit_adhesive_recovers_sigma_and_w(adhesive_file):
    """From a start 30 % off in σ and w (no start search, to keep the test short) the fit returns
    σ and w within 3 stderr of the truths the curve was made from."""
    csv, _ = adhesive_file
    pc, side = process_simulated(csv)
    d = adhesive_data_from_processed(pc)
    rec = fit_adhesive(d, bending_rigidity_J=KAPPA, tension_N_per_m=0.26e-3, adhesion_J_per_m2=0.25e-3)
    assert rec.success, rec.message
    assert rec.bending_rigidity_J_fixed and not rec.tension_N_per_m_fixed and not rec.adhesion_J_per_m2_fixed
    assert rec.bending_rigidity_J_stderr is None
    for name, truth in (("tension_N_per_m", 0.2e-3), ("adhesion_J_per_m2", 0.35e-3)):
        v, e = getattr(rec, name), getattr(rec, name + "_stderr")
        assert e is not None and 0 < e < 0.5 * truth
        assert abs(v - truth) < 3 * e, (name, v, e)
    nu = rec.nuisance[d.curve_id]
    assert abs(nu["contact_height_m"] - 1e-6) < 3 * nu["contact_height_m_stderr"] + 1e-9
    assert rec.model == "nonlinear-origin-branch" and rec.strategy == "adhesive"
    # at a minimum every probe 3 stderr away (contact profiled) lies higher: no restart, one run reported
    rounds = rec.settings["probe_rounds"]
    assert len(rounds) == 1 and not rounds[0]["restart"]
    probes = rounds[0]["probes"]
    assert {q["parameter"] for q in probes} == {"tension", "adhesion", "major axis"} and len(probes) == 6
    assert all(q["chi2"] > rec.chisqr for q in probes)
    assert len(rec.settings["runs"]) == 1 and rec.settings["chosen_run"] == 0
    # the same data twice: the same numbers
    rec2 = fit_adhesive(d, bending_rigidity_J=KAPPA, tension_N_per_m=0.26e-3, adhesion_J_per_m2=0.25e-3)
    assert rec2.tension_N_per_m == rec.tension_N_per_m and rec2.adhesion_J_per_m2 == rec.adhesion_J_per_m2


def test_pull_off_inversion_recovers_w(adhesive_file):
    _, js = adhesive_file
    der = json.loads(js.read_text())["derived"]
    F = der["pull_off_force_N"]  # noise-free pull-off of the truth
    r = adhesion_from_pull_off(F, 0.2e-3, KAPPA, 20e-9, 60e-9, 0.02, der["max_indentation_m"],
                               pull_off_force_stderr_N=3e-12, tension_stderr_N_per_m=0.02e-3)
    assert r.success, r.message
    assert r.adhesion_J_per_m2 == pytest.approx(0.35e-3, rel=2e-3)
    assert r.dF_dw_m < 0
    assert r.adhesion_J_per_m2_stderr == pytest.approx(3e-12 / abs(r.dF_dw_m))
    assert r.adhesion_J_per_m2_stderr_from_tension > 0 and r.adhesion_J_per_m2_stderr_from_kappa == 0
    # a pull-off force above the non-adhesive one determines nothing
    none = adhesion_from_pull_off(0.0, 0.2e-3, KAPPA, 20e-9, 60e-9, 0.02, der["max_indentation_m"])
    assert not none.success and none.status == "undetermined"
    with pytest.raises(ValueError, match="tip_radius_m"):
        adhesion_from_pull_off(F, 0.2e-3, KAPPA, -1.0, 60e-9, 0.02, 1e-8)


def test_pull_off_of_the_processed_curve_matches_the_truth(adhesive_file):
    """From the raw file through the pipeline: the local-fit pull-off lies within 3 stderr of the
    simulator's noise-free pull-off, the fit's stderr below one 7-point mean's."""
    csv, js = adhesive_file
    truth = json.loads(js.read_text())["derived"]["pull_off_force_N"]
    pc, _ = process_simulated(csv)
    d = adhesive_data_from_processed(pc)
    po = d.pull_off
    assert po.success and po.status == "ok", po.message
    se = d.pull_off_force_stderr_N
    assert abs(po.force_N - truth) < 3 * se, (po.force_N, truth, se)
    assert po.stderr_N < d.noise_N / math.sqrt(7)
    # the stderr carries the subtracted baseline's error at the pull-off height as well
    base = d.baseline_stderr_N(po.height_m)
    assert 0 < base < d.noise_N and se == pytest.approx(math.hypot(po.stderr_N, base))
    assert d.pull_off_force_N == po.force_N


@pytest.mark.slow
def test_fit_adhesive_with_kappa_free_says_what_one_curve_cannot_determine(adhesive_file):
    """σ, κ and w free on one curve: the three are strongly correlated (σ–w ≈ 0.996 here), so the record
    must either recover all three within 3 stderr or say 'degenerate' and name the parameter — with every
    parameter marked free and given an error, never a silently confident number."""
    csv, _ = adhesive_file
    pc, _ = process_simulated(csv)
    d = adhesive_data_from_processed(pc)
    rec = fit_adhesive(d, bending_rigidity_J=1.3 * KAPPA, tension_N_per_m=0.26e-3, adhesion_J_per_m2=0.25e-3,
                       free=("tension", "kappa", "adhesion"))
    assert rec.status in ("ok", "degenerate"), (rec.status, rec.message)
    truth = {"tension_N_per_m": 0.2e-3, "bending_rigidity_J": KAPPA, "adhesion_J_per_m2": 0.35e-3}
    for name, t in truth.items():
        assert not getattr(rec, name + "_fixed")
        e = getattr(rec, name + "_stderr")
        assert e is not None and e > 0
        assert abs(getattr(rec, name) - t) < 3 * e, (name, getattr(rec, name), e)
    if rec.status == "degenerate":
        assert not rec.success and "not separately determined" in rec.message
    assert abs(rec.correlations["tension:adhesion"]) > 0.9
    assert rec.settings["solver"]["max_path_error_over_noise"] < 0.05


def test_soften_jumps_is_continuous_in_the_jump_position():
    """A jump moving through a sample changes that sample's model force continuously (the hard step
    would flip it), and far from the jump the path is untouched."""
    from pipeline.fitting.adhesive import soften_jumps
    Z = np.linspace(0.0, 1.0, 101)  # spacing 0.01
    before = lambda z: -1.0 - 0.5 * z   # the piece the tip leaves
    after = lambda z: np.zeros_like(z)  # free cantilever
    vals = []
    for Zj in np.linspace(0.495, 0.525, 61):
        hard = np.where(Z <= Zj, before(Z), after(Z))
        jump = [(Zj, 0.0, float(before(np.array(Zj))), 0.0, 0.0)]
        out = soften_jumps(Z, hard, jump, rising=True)
        assert np.array_equal(out[np.abs(Z - Zj) >= 0.01], hard[np.abs(Z - Zj) >= 0.01])
        vals.append(out[50:53].copy())
    steps = np.abs(np.diff(np.array(vals), axis=0))
    assert steps.max() < 0.05  # 61 positions over 3 spacings: no flip of size ~1
    # retraction (Z decreasing through the jump) mirrors it
    Zr = Z[::-1]
    hard = np.where(Zr >= 0.5, before(Zr), 0.0)
    out = soften_jumps(Zr, hard, [(0.5, 0.0, -1.25, 0.0, 0.0)], rising=False)
    assert out[np.argmin(np.abs(Zr - 0.5))] == pytest.approx(0.5 * (-1.25 + 0.0))


SOFT = dict(ADHESIVE, spring_constant_N_per_m=0.002, adhesion_J_per_m2=0.8e-3, approach_distance_m=150e-9,
            n_approach=1000, n_retract=1000)


@pytest.mark.slow
def test_soft_cantilever_jumps_give_an_honest_record(tmp_path):
    """k_c = 0.002 N/m, w = 0.8 mJ/m²: snap-on and snap-off of ~150 pN (50 noise).  The observed jumps
    are found, enter as positions, and the fit either recovers σ and w within 3 stderr or says it could
    not separate them — it must not report 'ok' with stderrs that miss the truth (it did, 60 stderr off,
    before jumps were handled)."""
    csv, js = write_simulated(tmp_path / "soft.csv", SimulationParameters(seed=400, **SOFT))
    pc, _ = process_simulated(csv)
    d = adhesive_data_from_processed(pc)
    kinds = sorted(j["segment"] for j in d.jumps)
    assert kinds == ["approach", "retract"], d.jumps
    assert all(abs(j["step_N"]) > 30 * d.noise_N for j in d.jumps)
    rec = fit_adhesive(d, bending_rigidity_J=KAPPA, tension_N_per_m=0.21e-3, adhesion_J_per_m2=0.78e-3)
    assert rec.status in ("ok", "degenerate"), (rec.status, rec.message)
    for name, truth in (("tension_N_per_m", 0.2e-3), ("adhesion_J_per_m2", 0.8e-3)):
        v, e = getattr(rec, name), getattr(rec, name + "_stderr")
        assert e is not None and abs(v - truth) < 3 * e, (name, v, e, rec.status)
    assert len(rec.settings["observed_jumps"]) == 2
    assert all(abs(j["model_offset_over_stderr"]) < 3 for j in rec.settings["observed_jumps"])


@pytest.mark.slow
@pytest.mark.parametrize("tension, adhesion, ratio", [
    (8.9e-3, 3e-3, 20),
    (20.6e-3, 6e-3, 30),
])
def test_fit_adhesive_at_high_tension(tmp_path, tension, adhesion, ratio):
    """R_pore/λ ≈ 20 and 30 (beyond single shooting: the branch is solved by multiple shooting; σ̃ = 45 and 103,
    w̃ = 30 and 60, beyond the start search's base grid, which extends itself from the curve's own estimates):
    from the start search the fit returns σ and w within 3 stderr of the truth.  At this tension w must be of
    the order of σ to show: with w = 0.35 mJ/m² (σ = 8.9 mN/m) the fit reports "degenerate" (w rel. stderr 3).
    At R_pore/λ 30 (seed 5) the first least-squares run stops in a local minimum one data point deep (the softened
    snap-off passing a noisy point next to the observed jump's window: w 9.4 stderr off, χ² 375.6); a probe
    3 stderr away is lower and the restart from it reaches χ² 363.1 (issue 5).  Every run is in the record, and
    the reported one has the lowest χ² of them."""
    p = dict(ADHESIVE, tension_N_per_m=tension, adhesion_J_per_m2=adhesion, max_force_N=400e-12)
    csv, js = write_simulated(tmp_path / "ht.csv", SimulationParameters(seed=5, **p))
    assert 0.9 * ratio < json.loads(js.read_text())["derived"]["pore_over_lambda"] < 1.1 * ratio
    pc, _ = process_simulated(csv)
    d = adhesive_data_from_processed(pc)
    rec = fit_adhesive(d, bending_rigidity_J=KAPPA)
    print(rec.status, rec.message, rec.tension_N_per_m, rec.tension_N_per_m_stderr, rec.adhesion_J_per_m2,
          rec.adhesion_J_per_m2_stderr, rec.elapsed_s)
    assert rec.status == "ok", rec.message
    assert abs(rec.tension_N_per_m - p["tension_N_per_m"]) < 3 * rec.tension_N_per_m_stderr
    assert abs(rec.adhesion_J_per_m2 - p["adhesion_J_per_m2"]) < 3 * rec.adhesion_J_per_m2_stderr
    runs = rec.settings["runs"]
    chosen = runs[rec.settings["chosen_run"]]
    dt = rec.settings["solver"]["dt"]
    assert chosen["chisqr"] == pytest.approx(rec.chisqr, rel=1e-12) and chosen["dt"] == dt
    assert all(rec.chisqr <= r["chisqr"] for r in runs if r["dt"] == dt)  # χ² compare at the same dt
    assert rec.nfev == sum(r["nfev"] for r in runs)
    # the last probe round found nothing lower than its stage's minimum by more than the restart threshold
    last = rec.settings["probe_rounds"][-1]
    stage_chi2 = next(st["chisqr"] for st in rec.settings["stages"] if st["dt"] == last["dt"])
    assert not last["restart"] and all(q["chi2"] > stage_chi2 - PROBE_MIN_DROP for q in last["probes"])
