"""The importance-sampling estimator of benchmarks/adhesion_level.py (the adhesion choice's false-inclusion level):
known answers on Gaussian noise, no fits."""

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
from scipy import stats

_path = Path(__file__).resolve().parents[2] / "benchmarks" / "adhesion_level.py"
_spec = importlib.util.spec_from_file_location("adhesion_level", _path)
al = importlib.util.module_from_spec(_spec)
sys.modules["adhesion_level"] = al   # its dataclass looks itself up there
_spec.loader.exec_module(al)

DIM = 50


def _mixture(rng):
    """A null component and three shifted ones along directions at 25-40 degrees from each other."""
    u = np.linalg.qr(rng.normal(size=(DIM, 3)))[0].T
    dirs = [u[0], 0.8 * u[0] + 0.6 * u[1], 0.5 * u[0] + 0.6 * u[1] + math.sqrt(0.39) * u[2]]
    comps = [{"name": "null", "direction": None, "amplitude": 0.0}]
    comps += [{"name": f"d{k}", "direction": d / np.linalg.norm(d), "amplitude": 3.2} for k, d in enumerate(dirs)]
    return comps


def _draw(comps, counts, rng):
    noises, index = [], []
    for k, (c, nk) in enumerate(zip(comps, counts)):
        z = rng.normal(size=(nk, DIM))
        noises.append(z if c["direction"] is None else z + c["amplitude"] * c["direction"])
        index += [k] * nk
    return np.vstack(noises), np.array(index)


def test_weights_average_to_one_and_tail_of_a_half_space_is_exact():
    rng = np.random.default_rng(3)
    comps = _mixture(rng)
    counts = [400, 1200, 1200, 1200]
    X, ci = _draw(comps, counts, rng)
    W = np.exp(al.log_weights(X, comps, counts))
    # E_q[W] = 1 for any mixture q (W = p0/q); the null component bounds W by N/n0
    assert W.max() <= sum(counts) / counts[0] * (1 + 1e-12)
    e = al.is_estimate(W, ci, counts)
    assert abs(e["estimate"] - 1.0) < 4 * e["stderr"]
    for k in (1, 2, 3):   # P0(z·u > 3) = Φ̄(3) along each component's direction
        e = al.is_estimate((X @ comps[k]["direction"] > 3.0) * W, ci, counts)
        exact = float(stats.norm.sf(3.0))
        assert abs(e["estimate"] - exact) < 4 * e["stderr"], (k, e, exact)
        assert e["stderr"] < 0.15 * exact   # and efficiently: ~5000 plain draws would give 40 %


def test_union_of_half_spaces_matches_plain_monte_carlo():
    """The event the mixture is built for: max over directions of z·u_k above 3, whose probability exceeds any
    single half-space's (the turning w effect)."""
    rng = np.random.default_rng(4)
    comps = _mixture(rng)
    counts = [400, 1200, 1200, 1200]
    X, ci = _draw(comps, counts, rng)
    W = np.exp(al.log_weights(X, comps, counts))
    U = np.array([c["direction"] for c in comps[1:]])
    e = al.is_estimate((np.max(X @ U.T, axis=1) > 3.0) * W, ci, counts)
    B = np.linalg.qr(U.T)[0]            # white noise projects to N(0, I) on an orthonormal basis of the span
    Z = rng.normal(size=(2_000_000, B.shape[1]))
    plain = float(np.mean(np.max(Z @ (B.T @ U.T), axis=1) > 3.0))
    assert plain > 1.5 * stats.norm.sf(3.0)
    assert abs(e["estimate"] - plain) < 4 * math.hypot(e["stderr"], math.sqrt(plain / 2e6)), (e, plain)


def test_linear_statistic_tail_by_monte_carlo_is_the_regular_law_for_one_direction():
    """linear_tail_exact with a single effect e: L = max(0, 2 z·e − |e|²) > c  ⇔  z·ê > (c + |e|²)/(2|e|)."""
    e = np.zeros(DIM)
    e[7] = 2.5
    got = al.linear_tail_exact({1.0: e}, [1.0, 9.0], draws=400_000, seed=11)
    for c in (1.0, 9.0):
        exact = float(stats.norm.sf((c + 6.25) / 5.0))
        g = got[f"{c:g}"]
        assert abs(g["p"] - exact) < 4 * g["stderr"] + 1e-12, (c, g, exact)
