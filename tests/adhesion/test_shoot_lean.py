"""shoot_batch(..., full=False) — the rim-condition-only integration of the tracer's corrector — gives the same
reached flags, ψ_rim, h̃0 and Hamiltonian residuals as the full call, bitwise (rows 0–4 are integrated by the same
operations; only the energy quadrature and the per-step maxima are left out), and leaves the skipped fields None."""

import numpy as np

from nanodrum.batchshoot import shoot_batch, contact_curvature


def test_lean_shot_equals_full_bitwise():
    rng = np.random.default_rng(3)
    for sigma, w in ((1.0, 20.0), (4.0, 25.0), (0.0625, 0.3)):
        u = np.concatenate([rng.uniform(-3.0, 1.09, 300), rng.uniform(-25.0, -3.0, 20)])
        f = rng.uniform(-60.0, 36.0, u.size)
        for k in (contact_curvature(u, w), rng.uniform(-6.0, 3.0, u.size)):  # regular lanes and free k
            a = shoot_batch(u, k, f, sigma, 3.0)
            b = shoot_batch(u, k, f, sigma, 3.0, full=False)
            assert a.reached.any() and not a.reached.all()
            for name in ("reached", "psi_rim", "h0", "hamiltonian_residual"):
                assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
            assert a.n_steps == b.n_steps
            assert b.energy_free is None and b.max_abs_psi is None and b.tip_penetration is None


def test_lean_profiles_equal_full_bitwise():
    """The sampled profiles (the tracer's end diagnostics read them from rim-only shots) are the full call's."""
    rng = np.random.default_rng(5)
    u = rng.uniform(-2.0, 1.09, 60)
    f = rng.uniform(-40.0, 30.0, 60)
    k = contact_curvature(u, 20.0)
    a = shoot_batch(u, k, f, 1.0, 3.0, profiles=True)
    b = shoot_batch(u, k, f, 1.0, 3.0, profiles=True, full=False)
    assert a.reached.any() and not a.reached.all()
    assert np.array_equal(a.reached, b.reached)
    for pa, pb in zip(a.profiles, b.profiles):
        for x, y in zip(pa, pb):
            assert np.array_equal(x, y, equal_nan=True)
