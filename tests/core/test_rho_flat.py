"""The flat membrane's ρ(t) (multiple shooting's node seeds and state scales): the inverse of t(ρ), checked
against a plain bisection (the known answer) and by the round trip t(ρ(t)) = t."""

import numpy as np
import pytest

from nanodrum.origin import _rho_flat, _t_flat


def _bisect(t, c, sigma, beta=3.0):
    lo = np.log(c) + 0.0 * t
    hi = np.log(np.maximum(c, 1.0)) + np.maximum(t, 0.0) * beta + 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        with np.errstate(over="ignore", invalid="ignore"):
            below = _t_flat(np.exp(mid), c, sigma, beta) < t
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    return np.exp(0.5 * (lo + hi))


@pytest.mark.parametrize("sigma", [0.0, 1e-3, 0.05, 1.0, 30.0, 1e4])
def test_rho_flat_inverts_t_flat(sigma):
    rng = np.random.default_rng(1)
    c = np.exp(rng.uniform(-30.0, np.log(10.0), (200, 1)))
    t = rng.uniform(0.0, 1.0, (1, 24)) * np.repeat([1e-6, 1e-2, 1.0, 10.0, 100.0, 600.0], 4)[None, :]
    rho = _rho_flat(t, c, sigma)
    assert np.all(rho >= c)
    np.testing.assert_allclose(rho, _bisect(t, c, sigma), rtol=1e-13, atol=0)
    # the round trip within the rounding of t(ρ) itself: |dt| ≤ ε (|ln ρ| + |ln c| + (ρ + c)/ℓ) up to a few ε
    ell = 0.5 * min(1.0, 1.0 / np.sqrt(sigma)) if sigma > 0 else 0.5
    scale = np.abs(np.log(rho)) + np.abs(np.log(c)) + (rho + c) / ell + t
    assert np.all(np.abs(_t_flat(rho, c, sigma) - t) <= 64 * np.finfo(float).eps * scale)


def test_rho_flat_at_zero_is_the_contact_radius():
    c = np.array([1e-12, 0.3, 2.0])
    np.testing.assert_allclose(_rho_flat(np.zeros(3), c, 1.0), c, rtol=4e-15)
