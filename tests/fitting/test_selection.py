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
from pipeline.fitting.strategies import _offset_bound_nm, fit_curves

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
        Fn = optimize.brentq(lambda F: F - fnl(u - F / kc), 0.0, kc * (u + off), xtol=1e-22, rtol=1e-13)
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
    h_max = float(np.max(d.piezo_push_m)) + _offset_bound_nm(d) * 1e-9
    want = _delta_chi2_at_push_by_root_finding(d, v, h_max)
    assert want > 5.0                                              # the nonlinear corrections matter here
    assert abs(got - want) < 1e-6 * want, (got, want)
    # the old statistic (theories compared at the measured indentation with the plain noise) overstates it
    x = d.indentation_m
    old = np.sum(((force_theory_N(x, SIGMA, KAPPA, TIP, PORE, theory="collocation", h_max_m=h_max, n_grid=12)
                   - force_theory_N(x, SIGMA, KAPPA, TIP, PORE, theory="linear")) / d.noise_N) ** 2)
    assert old > 1.5 * got, (old, got)
