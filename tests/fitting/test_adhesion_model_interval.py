"""σ's model interval when the adhesion choice rejects w (``adhesion: auto`` without a pull-off): σ over the w the
data do not exclude (pipeline.fitting.adhesive.tension_model_interval), and the rotation of the w effect from the
w = 0 fit's own least-squares Jacobian (w_direction_rotation with the fit's state).

Known answers: a problem linear in the other parameters (σ and an offset) with a w effect nonlinear in w, whose
profile χ²(w) and σ(w) are exact least squares; there the linearised profile is exact and the exact walk must agree
with it.  On a simulated curve: the rotation from the fit's Jacobian against central differences (a second method).
"""

import math

import numpy as np
import pytest
from scipy import optimize

from nanodrum.scaling import Scales, kappa_from_kT
from pipeline.fitting.adhesive import (MODEL_INTERVAL_K, PROFILE_MAX_FACTOR, PROFILE_W_FACTOR, ROTATION_W_GRID, _bounded_lstsq,
                                       adhesive_data_from_processed, fit_adhesive_joint, linearised_null_law,
                                       tension_model_interval, w_direction_rotation, ADHESION_ALPHA)
from pipeline.fitting.records import FitRecord
from pipeline.simulate import SimulationParameters, process_simulated, write_simulated

KAPPA = kappa_from_kT(20.0)
SC = Scales(20e-9, KAPPA)


def test_bounded_least_squares_against_scipy():
    """min |y + X c| with c_0 >= lo: the same minimum as scipy's bounded linear least squares."""
    rng = np.random.default_rng(1)
    X = rng.standard_normal((50, 3)) * [1.0, 30.0, 0.01]    # badly scaled columns, as fit units make them
    for shift in (-3.0, 0.0, 3.0):
        y = rng.standard_normal(50) + shift * X[:, 0]
        for lo in (-1.0, 0.5, 5.0):
            c, active = _bounded_lstsq(X, y, 0, lo)
            ref = optimize.lsq_linear(X, -y, bounds=([lo, -np.inf, -np.inf], [np.inf, np.inf, np.inf]),
                                      method="bvls", tol=1e-12)
            assert c[0] >= lo - 1e-12
            assert np.sum((y + X @ c) ** 2) == pytest.approx(np.sum((y + X @ ref.x) ** 2), rel=1e-9, abs=1e-9)
            assert active == bool(ref.x[0] <= lo + 1e-9)


class LinearProblem:
    """Data y = 2·A + noise; model σ·A + c·B + f(w̃) (σ in mN/m, c an offset); f nonlinear in w̃ and correlated
    with A, so σ(w) moves.  Profile χ²(w), σ(w): least squares at each w (exact)."""

    def __init__(self, amp, seed=3, n=300):
        rng = np.random.default_rng(seed)
        x = np.linspace(0.0, 1.0, n)
        self.M = np.c_[5.0 * x, np.ones(n)]
        self.C1 = 3.0 * x + 4.0 * x ** 2 + 2.0 * np.sin(6.0 * x)
        self.C2 = 3.0 * np.cos(9.0 * x)
        self.amp = amp
        self.y = self.M @ [2.0, 0.0] + rng.standard_normal(n)
        (self.s0, self.c0), self.chi0 = self.fit(0.0)
        self.r0 = self.y - self.M @ [self.s0, self.c0]
        self.se = math.sqrt(np.linalg.inv(self.M.T @ self.M)[0, 0]) * 1e-3

    def f(self, wt):
        return self.amp * (wt * self.C1 + 0.3 * wt ** 2 * self.C2)

    def fit(self, wt):
        coef, *_ = np.linalg.lstsq(self.M, self.y - self.f(wt), rcond=None)
        res = self.y - self.f(wt) - self.M @ coef
        return coef, float(res @ res)

    def residual(self, w):   # at the w = 0 fit's σ and offset, w in J/m²
        return self.y - self.M @ [self.s0, self.c0] - self.f(SC.w(w))

    def interval(self, threshold=10.3, m=12, profile=False):
        g = [(wt, self.residual(SC.adhesion_J_per_m2(wt)) - self.r0) for wt in ROTATION_W_GRID[:m]]
        lin = {"X": -self.M, "r0": self.r0, "g": g, "r": lambda w: self.residual(w), "scales": SC, "k_next": m,
               "columns": [("tension", 1.0), ("contact", 1.0)], "values": {"tension": self.s0, "contact": self.c0}}
        flat = FitRecord(strategy="test", model="linear", tension_N_per_m=self.s0 * 1e-3,
                         tension_N_per_m_stderr=self.se, chisqr=self.chi0, status="ok")
        # the truth: a dense profile; the w-free fit at its minimum
        wd = np.geomspace(1e-4, 40.0, 4001)   # steps of 0.3 %
        fits = [self.fit(w) for w in wd]
        chi = np.array([c for _, c in fits])
        sig = np.array([co[0] for co, _ in fits]) * 1e-3
        i = int(np.argmin(chi))
        sticky = FitRecord(strategy="test", model="linear", tension_N_per_m=sig[i], chisqr=chi[i], status="ok")
        ok = chi - min(chi[i], self.chi0) <= threshold
        truth = {"edge": SC.adhesion_J_per_m2(wd[ok].max()), "open": bool(ok[-1]),
                 "range": (min(sig[ok].min(), flat.tension_N_per_m), max(sig[ok].max(), flat.tension_N_per_m))}

        def exact(w, start):
            (s, c), x2 = self.fit(SC.w(w))
            return {"chisqr": x2, "tension_N_per_m": s * 1e-3, "values": {"tension": s, "contact": c},
                    "tension_stderr_N_per_m": self.se,   # at fixed w the same as at w = 0 (linear in σ, offset)
                    "status": "ok", "message": "exact least squares", "nfev": 1}
        out = tension_model_interval({"_linear": lin, "message": ""}, flat, threshold, self.chi0 - chi[i], sticky,
                                     profile=exact if profile else None)
        return out, truth


@pytest.mark.parametrize("amp", [0.3, 1.0, 3.0])
@pytest.mark.parametrize("profile", [False, True])
def test_the_interval_of_a_problem_linear_in_the_other_parameters(amp, profile):
    """The edge of the allowed w lies in the grid step (linearised) or walk step (exact) that brackets the true edge,
    within 5 % of it (log-linear interpolation over a step of 1.33 or 1.5); σ's range is the true one over the allowed
    set to 5 % of its width (σ(w) is near linear in w: the edge's precision); the interval is that range ± MODEL_INTERVAL_K stderr; w = 0 is allowed (w rejected)."""
    P = LinearProblem(amp)
    out, truth = P.interval(profile=profile)
    assert out["success"], out["message"]
    assert out["method"] == ("exact profile" if profile else "linearised")
    assert not out["open"] and not truth["open"]
    edge = out["adhesion_upper_J_per_m2"]
    if profile:
        ws = sorted(p["adhesion_J_per_m2"] for p in out["profile"])
        assert all(PROFILE_W_FACTOR * (1 - 1e-9) <= b / a <= PROFILE_MAX_FACTOR * (1 + 1e-9) for a, b in zip(ws, ws[1:]))
        allowed = [p["adhesion_J_per_m2"] for p in out["profile"] if p["allowed"]]
        excluded = [p["adhesion_J_per_m2"] for p in out["profile"] if not p["allowed"]]
    else:
        L = out["linearised"]
        allowed = [w for w, a in zip(L["adhesion_J_per_m2"], L["allowed"]) if a]
        excluded = [w for w, a in zip(L["adhesion_J_per_m2"], L["allowed"]) if not a]
    lo_w, hi_w = max(allowed, default=0.0), min(w for w in excluded if w > max(allowed, default=0.0))
    assert lo_w <= truth["edge"] <= hi_w and lo_w <= edge <= hi_w
    assert edge == pytest.approx(truth["edge"], rel=0.05)
    width = truth["range"][1] - truth["range"][0]
    assert width > 2 * P.se          # σ(w) moves by more than its stderr over the allowed w (the case this is for)
    got = out["tension_range_N_per_m"]
    assert got[0] == pytest.approx(truth["range"][0], abs=0.05 * width)
    assert got[1] == pytest.approx(truth["range"][1], abs=0.05 * width)
    assert out["tension_model_lower_N_per_m"] == pytest.approx(max(got[0] - MODEL_INTERVAL_K * P.se, 0.0))
    assert out["tension_model_upper_N_per_m"] == pytest.approx(got[1] + MODEL_INTERVAL_K * P.se)
    assert out["tension_model_lower_N_per_m"] <= P.s0 * 1e-3 <= out["tension_model_upper_N_per_m"]


@pytest.mark.parametrize("profile", [False, True])
def test_an_allowed_set_beyond_what_was_computed_is_said_to_be_open(profile):
    """A w effect too small to exclude any w of the grid (or of the walk): the edge is the last w computed and the
    record says the range is a bound of what was computed, not of what the data allow."""
    P = LinearProblem(1e-12)   # |f| < 1e-4 noise up to w~ 5000, beyond the walk's farthest point (20 · 4^4)
    out, truth = P.interval(profile=profile)
    assert truth["open"] and out["success"] and out["open"]
    assert "open" in out["message"]
    if profile:
        assert all(p["allowed"] for p in out["profile"])
        assert out["adhesion_upper_J_per_m2"] == pytest.approx(max(p["adhesion_J_per_m2"] for p in out["profile"]))
    else:
        assert out["linearised"]["w_tilde"][-1] == ROTATION_W_GRID[-1]   # the grid went on to its end


def test_no_sigma_column_is_an_explicit_failure():
    P = LinearProblem(1.0)
    lin = {"X": -P.M[:, 1:], "r0": P.r0, "g": [], "r": P.residual, "scales": SC, "k_next": 0,
           "columns": [("contact", 1.0)], "values": {}}
    flat = FitRecord(strategy="test", model="linear", tension_N_per_m=P.s0 * 1e-3, chisqr=P.chi0)
    out = tension_model_interval({"_linear": lin}, flat, 10.3, 0.0)
    assert not out["success"] and out["tension_model_lower_N_per_m"] is None
    assert out["message"].startswith("not computed")
    out = tension_model_interval({"message": "stopped at w~ 0.02: branch refused (x)"}, flat, 10.3, 0.0)
    assert not out["success"] and "branch refused" in out["message"]


#: benchmarks/adhesion_choice.py's geometry (σ̃ 0.97, w̃ 1 = 0.103 mJ/m²)
CHOICE_CASE = dict(tip_radius_m=20e-9, pore_radius_m=60e-9, bending_rigidity_J=KAPPA, tension_N_per_m=0.2e-3,
                   spring_constant_N_per_m=0.02, approach_distance_m=100e-9, max_indentation_m=80e-9,
                   max_force_N=150e-12, n_approach=500, n_retract=500)


def _choice_curve(folder, seed, w):
    csv, _ = write_simulated(folder / "c.csv", SimulationParameters(seed=seed, adhesion_J_per_m2=w, **CHOICE_CASE))
    pc, _ = process_simulated(csv)
    return adhesive_data_from_processed(pc)


@pytest.fixture(scope="module")
def w0_curve(tmp_path_factory):
    return _choice_curve(tmp_path_factory.mktemp("w0"), 7, 1e-9)


@pytest.mark.slow
def test_the_rotation_from_the_fits_jacobian_matches_central_differences(w0_curve):
    """The w = 0 fit's own least-squares Jacobian (forward differences at its solution, no evaluation) in place of
    the rotation's central differences: the same rotation and threshold (to 0.05), fewer evaluations and branches.
    (~25 s with the simulation: slow; the default run's test_adhesive_null_law checks the record's label and count.)"""
    state = {}
    flat = fit_adhesive_joint([w0_curve], bending_rigidity_J=KAPPA, tension_N_per_m=0.26e-3, adhesion="none",
                              _state=state)
    assert flat.status == "ok", flat.message
    by_fit = w_direction_rotation([w0_curve], flat, fit_state=state)
    by_cd = w_direction_rotation([w0_curve], flat)
    assert by_fit["success"] and by_cd["success"]
    assert by_fit["jacobian"].startswith("the w = 0 fit's least-squares Jacobian")
    assert by_cd["jacobian"].startswith("central differences")
    assert by_fit["rotation_rad"] == pytest.approx(by_cd["rotation_rad"], abs=0.05)
    thr = [float(np.quantile(linearised_null_law(r), 1 - ADHESION_ALPHA)) for r in (by_fit, by_cd)]
    assert thr[0] == pytest.approx(thr[1], abs=0.05)
    assert by_fit["n_evaluations"] <= by_cd["n_evaluations"] - 8     # r(0) and 4 central-difference columns × 2
    assert by_fit["n_branch_solves"] < by_cd["n_branch_solves"]


@pytest.mark.slow
def test_weak_adhesion_rejected_sigma_interval_covers_the_truth(tmp_path):
    """w~ 0.5 (below the hysteresis threshold: no pull-off), seed 3 of benchmarks/adhesion_choice.py's power part:
    ``auto`` rejects w and the w = 0 fit's σ is many stderr low (its 2-stderr interval misses the truth, as on 10 of
    12 such seeds); σ over the w not excluded covers the truth, the true w is among the w not excluded, and the
    record's plain fields carry the interval into its JSON."""
    import json
    w_true, sigma_true = 0.0515e-3, CHOICE_CASE["tension_N_per_m"]
    rec = fit_adhesive_joint([_choice_curve(tmp_path, 3, w_true)], bending_rigidity_J=KAPPA, tension_N_per_m=0.26e-3,
                             adhesion="auto")
    assert not rec.model_selection["include"] and rec.adhesion_J_per_m2 == 0.0
    assert abs(rec.tension_N_per_m - sigma_true) > 3 * rec.tension_N_per_m_stderr      # the bias this is for
    assert rec.tension_model_lower_N_per_m <= sigma_true <= rec.tension_model_upper_N_per_m
    assert rec.adhesion_upper_J_per_m2 >= w_true
    d = json.loads(rec.to_json())
    assert d["tension_model_lower_N_per_m"] == pytest.approx(rec.tension_model_lower_N_per_m)
    assert d["model_interval_message"].startswith("sigma over the w not excluded")
    assert d["model_selection"]["tension_model_interval"]["method"] == "exact profile"
