"""Model choice (pipeline.fitting.selection): the linear–nonlinear distance is the fit's own.

The fits compare model and data at the piezo push u (the cantilever shares every force change:
a membrane force difference dF at fixed indentation shows up at fixed push reduced by
k_c / (k_c + K)).  The decision statistic must be computed the same way, else it overstates the
difference for a soft cantilever and picks the nonlinear theory where the fit cannot tell them apart.
"""

import numpy as np
from scipy import optimize

from pipeline.fitting.data import FitData
from pipeline.fitting.models import force_theory_N
from pipeline.fitting.selection import nonlinear_delta_chi2
from pipeline.fitting.strategies import fit_curves, grid_top_m

SIGMA, KAPPA, TIP, PORE = 1.1e-3, 1e-19, 20e-9, 90e-9


def _noise_free_linear_curve(kc, noise=2e-12):
    x = np.linspace(-10e-9, 45e-9, 120)
    F = force_theory_N(x, SIGMA, KAPPA, TIP, PORE, theory="linear")
    return FitData("lin", x, F, noise, kc, TIP, PORE, info={"pre_contact_m": 10e-9}, push_m=x + F / kc)


def _delta_chi2_at_push_by_root_finding(d, v, h_max):
    """Independent evaluation: at each push u solve F = F_nl(u - F/k_c + δ) with a scalar root finder."""
    s, k, off = v["tension"] * 1e-3, v["kappa"] * 1e-21, v["offset_0"] * 1e-9
    kc = d.spring_constant_N_per_m
    fnl = lambda h: float(force_theory_N(np.array([h]), s, k, TIP, PORE, off, theory="collocation",
                                         h_max_m=h_max, n_grid=12)[0])
    fl = lambda h: float(force_theory_N(np.array([h]), s, k, TIP, PORE, off, theory="linear")[0])
    total = 0.0
    for u in d.piezo_push_m:
        if u + off <= 0:
            continue   # not in contact: both theories give zero force
        lo = max(0.0, kc * (u + off - h_max * (1 - 1e-9)))      # h0 = u + off - F/kc stays on the grid
        Fn = optimize.brentq(lambda F: F - fnl(u - F / kc), lo, kc * (u + off), xtol=1e-22, rtol=1e-13)
        Fl = optimize.brentq(lambda F: F - fl(u - F / kc), 0.0, kc * (u + off), xtol=1e-22, rtol=1e-13)
        total += ((Fn - Fl) / d.noise_N) ** 2
    return total


def test_delta_chi2_is_evaluated_at_the_push_like_the_fit():
    kc = 0.004   # soft against the membrane (K ~ 4 mN/m): the push reduces the difference ~ (kc/(kc+K))^2
    d = _noise_free_linear_curve(kc)
    _, ctx, res = fit_curves([d], "linear", ("tension",), bending_rigidity_J=KAPPA, return_context=True,
                             profile="never")
    assert ctx.push
    v = res.params.valuesdict()
    assert abs(v["tension"] * 1e-3 / SIGMA - 1) < 1e-6          # noise-free: the truth
    got = nonlinear_delta_chi2(ctx, res, "collocation")
    h_max = grid_top_m(d, push=True)
    want = _delta_chi2_at_push_by_root_finding(d, v, h_max)
    assert want > 5.0                                              # the nonlinear corrections matter here
    assert abs(got - want) < 1e-6 * want, (got, want)
    # the old statistic (theories compared at the measured indentation with the plain noise) overstates it
    x = d.indentation_m
    old = np.sum(((force_theory_N(x, SIGMA, KAPPA, TIP, PORE, theory="collocation", h_max_m=h_max, n_grid=12)
                   - force_theory_N(x, SIGMA, KAPPA, TIP, PORE, theory="linear")) / d.noise_N) ** 2)
    assert old > 1.5 * got, (old, got)


def test_tight_grid_top_gives_the_loose_fit_and_refits_when_needed(monkeypatch):
    """The nonlinear grid's top against the push (grid_top_m): the tight top gives the same fit as the loose
    bound h0 <= push + offset; a solution with points beyond the tight top is refitted with the loose one."""
    from pipeline.fitting.strategies import _build
    kc = 0.01
    x = np.linspace(-10e-9, 60e-9, 100)
    F = force_theory_N(x, SIGMA, KAPPA, TIP, PORE, theory="collocation", h_max_m=70e-9, n_grid=16)
    F = F + np.random.default_rng(5).normal(0.0, 4e-12, x.size)
    d = FitData("nl", x, F, 4e-12, kc, TIP, PORE, info={"pre_contact_m": 10e-9}, push_m=x + F / kc)
    assert grid_top_m(d, True) < grid_top_m(d, True, loose=True) - 5e-9
    r, ctx, res = fit_curves([d], "table", ("tension",), bending_rigidity_J=KAPPA, return_context=True,
                             profile="never")
    assert r.success and r.settings["grid_top"] == "tight" and ctx.n_outside == 0
    ctx_l = _build([d], "table", ("tension",), None, KAPPA, False, None, 12, None, loose_grid=True)
    res_l = ctx_l.minimize()
    sl = res_l.params["tension"].value * 1e-3
    assert abs(r.tension_N_per_m - sl) < 0.05 * r.tension_N_per_m_stderr, (r.tension_N_per_m, sl)
    assert abs(r.tension_N_per_m - SIGMA) < 3 * r.tension_N_per_m_stderr
    # a top that cuts the solution (here: half the indentation range): the fit is redone with the loose top
    # and gives the loose fit, not a fit with penalised points
    import pipeline.fitting.strategies as st
    real = st.grid_top_m
    monkeypatch.setattr(st, "grid_top_m", lambda dd, push, loose=False: real(dd, push, loose) if loose
                        else 0.5 * float(np.max(dd.indentation_m)))
    r2 = fit_curves([d], "table", ("tension",), bending_rigidity_J=KAPPA, profile="never")
    assert r2.settings["grid_top"].startswith("loose"), r2.settings
    assert "outside the theory's domain" not in r2.message
    assert abs(r2.tension_N_per_m - sl) < 0.05 * r.tension_N_per_m_stderr, (r2.tension_N_per_m, sl)


def test_points_beyond_the_nonlinear_grid_are_counted_and_block_the_shortcut(monkeypatch):
    """Where the nonlinear theory has no force at the linear best fit (here: a grid top at half the
    indentation range), Δχ² over the remaining points says nothing about the missing ones: they are
    counted, and the 'below noise' shortcut is not taken on a partial sum."""
    from pipeline.fitting import selection
    from pipeline.fitting.selection import choose_model
    d = _noise_free_linear_curve(kc=0.05, noise=200e-12)   # large noise: Δχ² below 1
    _, ctx, res = fit_curves([d], "linear", ("tension",), bending_rigidity_J=KAPPA, return_context=True,
                             profile="never")
    full = nonlinear_delta_chi2(ctx, res, "table", detail=True)
    assert full["n_missing"] == 0 and full["delta_chi2"] < 1.0      # shortcut territory with the full grid
    half = 0.5 * float(np.max(d.indentation_m))
    monkeypatch.setattr(selection, "grid_top_m", lambda dd, push, loose=False: half)
    cut = nonlinear_delta_chi2(ctx, res, "table", detail=True)
    n_beyond = int(np.count_nonzero(d.indentation_m > half + 1e-9))
    assert cut["n_missing"] >= n_beyond > 10, (cut, n_beyond)
    assert cut["n_points"] + cut["n_missing"] == d.n_points
    assert cut["delta_chi2"] < full["delta_chi2"]
    rec = choose_model([d], ("tension",), nonlinear="table", bending_rigidity_J=KAPPA, profile="never")
    sel = rec.model_selection
    assert sel["delta_chi2_points_missing"] == cut["n_missing"]
    assert "table" in sel["tried"], sel            # the nonlinear theory was fitted, not skipped
    assert "no force at the linear best fit" in sel["reason"], sel["reason"]


def test_a_theory_that_raises_inside_the_fit_gives_a_failed_record(monkeypatch):
    """A theory failure inside the minimiser is reported (status "failed", the exception named), in the first
    fit and in the refit with the loose grid top alike — never a record that looks like a fit."""
    import pipeline.fitting.strategies as st
    from pipeline.fitting import models
    d = _noise_free_linear_curve(kc=0.01, noise=4e-12)

    def boom(self, h0):
        raise FloatingPointError("theory blew up")
    with monkeypatch.context() as m:
        m.setattr(models.ScaledTheory, "force_stiffness", lambda self, h0, need_force=True: boom(self, h0))
        m.setattr(models.ScaledTheory, "force", boom)
        r = fit_curves([d], "table", ("tension",), bending_rigidity_J=KAPPA, profile="never")
    assert r.status == "failed" and not r.success
    assert r.message.startswith("fit raised FloatingPointError: theory blew up"), r.message
    assert r.curve_ids == ["lin"] and r.tension_N_per_m is None
    # the refit path: the first fit's solution "reaches the tight top", and building the loose grid raises
    real_build = st._build

    def build(*a, loose_grid=False, **k):
        if loose_grid:
            raise MemoryError("no room for the loose grid")
        return real_build(*a, **k)
    monkeypatch.setattr(st, "_inside_tight_grid", lambda ctx, res: False)
    monkeypatch.setattr(st, "_build", build)
    r2 = fit_curves([d], "table", ("tension",), bending_rigidity_J=KAPPA, profile="never")
    assert r2.status == "failed"
    assert r2.message == "refit with the loose grid top raised MemoryError: no room for the loose grid"
