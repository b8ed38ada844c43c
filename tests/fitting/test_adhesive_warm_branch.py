"""The branch solver's warm start answers only with the branch its cold start traces, and the fit's race bookkeeping
(refusal budget of the first round, one warm state per start): issue 5/7 speed work on the adhesive fit."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

import pipeline.fitting.adhesive as A
from nanodrum.origin import origin_branch

KW = dict(refine=False, dt=0.2, homotopy=(1, 4, 16))


def test_warm_start_near_the_splitting_is_the_cold_branch_or_refused():
    """σ̃ 0.05, R̃_pore 10 (the large-pore case's search row): warm from w̃ 0.5, Newton at the guess's grid converged
    to another branch's points from u ≈ 1.5 on (f̃ up to ~3 off at w̃ 1.0, where the cold start's branch runs on) and
    gave a branch at w̃ 1.0043, beyond the splitting, where the cold start refuses (the branch turns back).  The warm
    answer must be one the cold start gives: the cold branch (on its range) at w̃ 1.0, the refusal at 1.0043."""
    guess = origin_branch(0.05, 0.5, 10.0, 20.0, **KW)
    beyond = origin_branch(0.05, 1.0043, 10.0, 20.0, guess=guess, **KW)
    assert not beyond.success and beyond.status == 2, beyond.message
    assert "warm start" in beyond.message and "dropped" in beyond.message, beyond.message   # it says why
    below = origin_branch(0.05, 1.0, 10.0, 20.0, guess=guess, **KW)
    cold = origin_branch(0.05, 1.0, 10.0, 20.0, **KW)
    assert below.success and cold.success
    on = below.u <= cold.u[-1]
    err = np.abs(below.f[on] - cold.splines()[1](below.u[on])) / (1.0 + np.abs(below.f[on]))
    assert on.sum() > 20 and float(err.max()) < 1e-3, float(err.max())


def test_race_round_stops_after_the_refusal_budget():
    """_tracked_minimize with max_refused: the run ends once that many evaluations were refused (its lowest evaluation
    kept, stopped_by "refusals"); without the budget the same run goes on."""
    import lmfit

    def make():
        refused, lowest = [], [math.inf, None]

        def resid(pp):
            x = pp["x"].value
            if x > 2.0:   # the solver's boundary: a refused evaluation
                refused.append(f"refused at {x}")
                return np.full(3, 1e3)
            r = np.array([x - 3.0, 0.1 * (x - 3.0), 0.0])
            c2 = float(r @ r)
            if c2 < lowest[0]:
                lowest[:] = [c2, {"x": x}]
            return r
        p = lmfit.Parameters()
        p.add("x", 0.0, min=-10, max=10)
        return resid, p, refused, lowest
    resid, p, refused, lowest = make()
    res = A._tracked_minimize(resid, p, lowest, 40, True, None, refused=refused, max_refused=2)
    assert res.stopped_by == "refusals" and len(refused) == 2 and not res.success
    assert res.chisqr == pytest.approx(lowest[0]) and res.params["x"].value <= 2.0
    resid, p, refused, lowest = make()
    res = A._tracked_minimize(resid, p, lowest, 40, True, None, refused=refused)
    assert res.stopped_by is None and len(refused) > 2


def test_race_rounds_continue_from_their_own_warm_state():
    """_raced_starts with ``state``: every start but the gated first begins cold (put(None)); a start's continuation
    and full run begin from the state its own previous round ended on, whatever was raced in between."""
    first = {"a": 5e4, "b": 300.0, "c": 900.0}
    cands = [({"sigma": 1.0, "w": 2.0}, 0.0, "a"), ({"sigma": 5.0, "w": 9.0}, 0.0, "b"),
             ({"sigma": 0.1, "w": 1.0}, 0.0, "c")]
    current, log = ["after search"], []

    def fake(name, chisqr, nfev):
        return SimpleNamespace(name=name, chisqr=chisqr, redchi=chisqr / 100, nfree=100, nfev=nfev, success=False,
                               params=name)

    def short(params, n, max_refused=None):
        name = params if isinstance(params, str) else params.name
        log.append(("round", name, current[0]))
        current[0] = f"end of {name} round {sum(1 for e in log if e[1] == name)}"
        return fake(name, first[name] * (1.0 if isinstance(params, str) else 0.5), n), []

    def full(res, origin):
        log.append(("full", res.name, current[0]))
        return fake(res.name, 110.0, 7), [], [{"chisqr": 110.0}], [], 0, 7, 0

    state = (lambda: current[0], lambda s: current.__setitem__(0, "cold" if s is None else s))
    orig = A._continued
    A._continued = lambda r: r
    try:
        gated = (fake("a", first["a"], A.RACE_FIRST_NFEV), [])
        current[0] = "end of a round 1"
        A._raced_starts(cands, short, full, lambda o, r: {"from": o, "chisqr": r.chisqr}, first=gated, state=state)
    finally:
        A._continued = orig
    assert log[0] == ("round", "b", "cold") and log[1] == ("round", "c", "cold")
    # b and c are kept (within RACE_KEEP_FACTOR): each continuation starts from its own first round's end
    assert ("round", "b", "end of b round 1") in log and ("round", "c", "end of c round 1") in log
    # the lowest (b) is continued in full from the end of its own second round, not from c's
    assert log[-1] == ("full", "b", "end of b round 2")
