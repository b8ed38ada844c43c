"""The adhesive fit's fast path (issues 5 and 7): a warm start that continues a short guess to f_max, the refusal
memo's premise (the branch splitting is monotone in σ̃ and w̃), and the race of the start search's local minima."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from nanodrum.origin import origin_branch
from pipeline.fitting import adhesive as A


def test_warm_start_continues_a_guess_that_ends_below_f_max():
    """A deeper path than the guess reached (the probes ask for 1.3 × the depth): the warm start marches on from the
    guess's last points instead of starting cold; every node, old and new, is a converged branch point (a fresh
    solve from the cold branch's values lands on it) and the new part follows the cold branch within its spline
    error."""
    guess = origin_branch(1.0, 2.0, 3.0, 3.0, dt=0.2, refine=False)
    warm = origin_branch(1.02, 2.05, 3.0, 8.0, guess=guess, dt=0.2, refine=False)
    cold = origin_branch(1.02, 2.05, 3.0, 8.0, dt=0.2, refine=False)
    assert guess.success and guess.f[-1] < 8.0
    assert warm.success and warm.start == "warm" and "grid continued" in warm.message, warm.message
    assert warm.f[-1] >= 8.0 and np.all(np.diff(warm.u) > 0)
    new = warm.u > guess.u[-1]
    assert new.sum() >= 2
    sh, sf = cold.splines()
    m = (warm.u > cold.u[0]) & (warm.u < cold.u[-1])
    tol = max(1e-3, 2.0 * cold.interpolation_error)
    assert np.max(np.abs(sf(warm.u[m]) - warm.f[m])) < tol
    assert np.max(np.abs(sh(warm.u[m]) - warm.h0[m])) < tol
    sol = cold.solver()
    aux = sol.decode(warm.u[m], CubicSpline(cold.u, sol.encode(cold.u, cold._aux), axis=0)(warm.u[m]))
    f, shot, conv, _, _ = sol.newton(warm.u[m], sf(warm.u[m]), aux, 1e-11)
    assert conv.all()
    assert np.max(np.abs(f - warm.f[m]) / (1 + np.abs(f))) < 1e-8
    assert np.max(np.abs(shot.h0 - warm.h0[m]) / (1 + np.abs(shot.h0))) < 1e-8


def test_branch_splitting_is_monotone_and_the_memo_uses_only_that():
    """The memo's premise: beyond the branch splitting (R̃_pore 3, σ̃ 1: w̃ ≈ 15.3) less tension or more adhesion
    turns back too — checked by cold solves; the memo refuses exactly the dominated quadrant."""
    refused = origin_branch(1.0, 20.0, 3.0, 10.0, dt=0.2, refine=False)
    assert refused.status == A.TURNS_BACK_STATUS
    for s, w in ((0.6, 20.0), (1.0, 24.0), (0.6, 24.0)):
        b = origin_branch(s, w, 3.0, 10.0, dt=0.2, refine=False)
        assert b.status == A.TURNS_BACK_STATUS, (s, w, b.message)
    # and the splitting moves up with σ̃: more tension at the same w̃ is a regular branch again
    assert origin_branch(3.0, 20.0, 3.0, 10.0, dt=0.2, refine=False).success
    memo = A.RefusalMemo()
    memo.add(refused, 3.0)
    assert memo.implied(0.6, 24.0, 3.0, 10.0) is not None and memo.implied(1.0, 20.0, 3.0, 10.0) is not None
    assert memo.implied(3.0, 20.0, 3.0, 10.0) is None        # more tension: not implied
    assert memo.implied(1.0, 15.0, 3.0, 10.0) is None        # less adhesion: not implied
    assert memo.implied(0.6, 24.0, 3.5, 10.0) is None        # another pore
    assert "implied by the refused" in A.RefusalMemo.message(0.6, 24.0, 3.0, memo.implied(0.6, 24.0, 3.0, 10.0))


def _fake(name, chisqr, nfree=100, nfev=10):
    return SimpleNamespace(name=name, chisqr=chisqr, redchi=chisqr / nfree, nfree=nfree, nfev=nfev, success=False,
                           params=name)


def test_race_keeps_the_close_starts_continues_the_lowest_and_stops_at_a_good_fit(monkeypatch):
    """Bookkeeping of :func:`_raced_starts` on stand-in runs: a first round of RACE_FIRST_NFEV evaluations from every
    start; the starts within RACE_KEEP_FACTOR of the lowest run on to RACE_NFEV; the lowest is continued first, a fit
    that is not poor ends the loop; ``chosen`` marks the lowest final χ²; evaluations add up."""
    monkeypatch.setattr(A, "_continued", lambda r: r)
    first = {"a": 5e4, "b": 300.0, "c": 900.0}   # a: more than RACE_KEEP_FACTOR above b
    second = {"a": 4.5e4, "b": 200.0, "c": 800.0}
    final = {"a": 4e4, "b": 120.0, "c": 110.0}   # redchi 1.2 (b) and 1.1 (c): neither is poor
    cands = [({"sigma": 1.0, "w": 2.0}, 0.0, "a"), ({"sigma": 5.0, "w": 9.0}, 0.0, "b"),
             ({"sigma": 0.1, "w": 1.0}, 0.0, "c")]
    calls, budgets = [], []

    def short(params, n, max_refused=None):
        budgets.append(n)
        if isinstance(params, str):
            return _fake(params, first[params], nfev=n), []
        return _fake(params.name, second[params.name], nfev=n), []

    def full(res, origin):
        calls.append(res.name)
        return _fake(res.name, final[res.name], nfev=7), [], [{"chisqr": final[res.name]}], [], 0, 7, 2

    row = lambda o, r: {"from": o, "chisqr": r.chisqr}
    out, starts, nfev, n_probe = A._raced_starts(cands, short, full, row)
    n2 = A.RACE_NFEV - A.RACE_FIRST_NFEV
    assert budgets == [A.RACE_FIRST_NFEV] * 3 + [n2, n2]     # a is not kept: no second round
    assert [st["kept"] for st in starts] == [False, True, True]
    assert calls == ["b"]                                    # the lowest race χ² first, and it is good: done
    assert out[0].chisqr == 120.0 and [r["chisqr"] for r in out[2]] == [300.0, 200.0, 120.0] and out[4] == 2
    assert [st["chosen"] for st in starts] == [False, True, False]
    assert [st["race_chisqr"] for st in starts] == [5e4, 200.0, 800.0]
    assert nfev == 3 * A.RACE_FIRST_NFEV + 2 * n2 + 7 and n_probe == 2
    # all poor: the kept starts first (in race order), then the dropped one; the lowest final χ² is chosen
    final.update(b=600.0, c=350.0)
    calls.clear()
    out, starts, nfev, _ = A._raced_starts(cands, short, full, row)
    assert calls == ["b", "c", "a"]
    assert out[0].chisqr == 350.0 and [st["chosen"] for st in starts] == [False, False, True]
    assert all(st["continued"] for st in starts) and nfev == 3 * A.RACE_FIRST_NFEV + 2 * n2 + 3 * 7


@pytest.mark.slow
def test_large_pore_search_finds_the_truth_and_is_raced(tmp_path):
    """R_pore/λ 30 (benchmarks/adhesive_fit_speed's large-pore case, seed 1): the grid's best point lies in a wrong
    valley; the race continues the start that leads to the truth; σ, w within 3 stderr of it, status ok."""
    from pipeline.simulate import SimulationParameters, process_simulated, write_simulated
    kT20 = 20 * 1.380649e-23 * 298.15
    truth = dict(tension_N_per_m=1.8e-3, adhesion_J_per_m2=2.0e-3)
    p = SimulationParameters(tip_radius_m=20e-9, pore_radius_m=200e-9, bending_rigidity_J=kT20,
                             spring_constant_N_per_m=0.02, approach_distance_m=150e-9, max_indentation_m=80e-9,
                             max_force_N=400e-12, n_approach=1000, n_retract=1000, seed=1, **truth)
    csv, _ = write_simulated(tmp_path / "c.csv", p)
    pc, _ = process_simulated(csv)
    rec = A.fit_adhesive(A.adhesive_data_from_processed(pc), bending_rigidity_J=kT20)
    assert rec.status == "ok", rec.message
    assert abs(rec.tension_N_per_m - truth["tension_N_per_m"]) < 3 * rec.tension_N_per_m_stderr
    assert abs(rec.adhesion_J_per_m2 - truth["adhesion_J_per_m2"]) < 3 * rec.adhesion_J_per_m2_stderr
    starts = rec.settings["search_starts"]
    assert len(starts) >= 2 and sum(st["chosen"] for st in starts) == 1
    chosen = next(st for st in starts if st["chosen"])
    assert chosen["chisqr"] == min(st["chisqr"] for st in starts if st["continued"])
    assert math.isclose(chosen["chisqr"], rec.chisqr, rel_tol=1e-12)


@pytest.mark.slow
def test_joint_fit_of_one_curve_races_like_the_single_curve_fit(tmp_path):
    """fit_adhesive_joint on one curve runs the same race of the search's local minima (_raced_starts) as fit_adhesive:
    the same starts, the same chosen start and the same minimum (large-pore case, where the grid's best point is in
    a wrong valley; before the race the joint fit had no further starts and ended there, poor)."""
    from pipeline.simulate import SimulationParameters, process_simulated, write_simulated
    kT20 = 20 * 1.380649e-23 * 298.15
    p = SimulationParameters(tip_radius_m=20e-9, pore_radius_m=200e-9, bending_rigidity_J=kT20,
                             spring_constant_N_per_m=0.02, approach_distance_m=150e-9, max_indentation_m=80e-9,
                             max_force_N=400e-12, n_approach=1000, n_retract=1000, seed=1, tension_N_per_m=1.8e-3,
                             adhesion_J_per_m2=2.0e-3)
    csv, _ = write_simulated(tmp_path / "c.csv", p)
    pc, _ = process_simulated(csv)
    data = A.adhesive_data_from_processed(pc)
    one = A.fit_adhesive(data, bending_rigidity_J=kT20)
    joint = A.fit_adhesive_joint([data], bending_rigidity_J=kT20)
    assert joint.status == "ok", joint.message
    s1, sj = one.settings["search_starts"], joint.settings["search_starts"]
    assert [(st["sigma"], st["w"]) for st in s1] == [(st["sigma"], st["w"]) for st in sj] and len(sj) >= 2
    assert [st["chosen"] for st in s1] == [st["chosen"] for st in sj]
    assert joint.chisqr == pytest.approx(one.chisqr, abs=0.5)
    assert abs(joint.tension_N_per_m - one.tension_N_per_m) < 0.1 * one.tension_N_per_m_stderr
