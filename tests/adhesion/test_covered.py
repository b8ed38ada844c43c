"""branches._covered (the seed-skip and merge test of the tracer) forms only the point pairs within the radius on both
coordinates; its booleans must be those of the all-pairs minimum distance it replaced, also for points at the radius."""

import numpy as np

from nanodrum.branches import _covered, _densify


def _all_pairs(X, curve, radius):
    d = np.min(np.linalg.norm(X[:, :, None] - curve[:, None, :], axis=0), axis=1)
    return d < radius


def test_covered_equals_all_pairs():
    rng = np.random.default_rng(11)
    n_in = n_out = 0
    t = np.linspace(0.0, 1.0, 300)
    curves = [np.array([np.cos(6 * t), 2 * np.sin(3 * t)]),  # a winding curve
              np.array([0.3 + 1e-3 * t, 8 * t - 4]),  # nearly vertical (sorted along its second coordinate)
              np.array([30 * t - 29, 0.1 * t])]  # long, nearly horizontal
    for C in curves:
        dense = _densify(C)
        lo, hi = C.min(axis=1, keepdims=True) - 0.3, C.max(axis=1, keepdims=True) + 0.3
        for X in (C[:, ::5] + rng.normal(0.0, 0.08, (2, 60)), rng.uniform(lo, hi, (2, 400))):
            for r in (0.08, 0.16, 0.5):
                got = _covered(X, dense, r)
                assert np.array_equal(got, _all_pairs(X, dense, r))
                n_in += int(got.sum())
                n_out += int((~got).sum())
    assert n_in > 1000 and n_out > 1000  # both answers occur often
    C = np.array([[0.0, 1.0, 2.0], [0.0, 0.0, 0.0]])
    for r in (0.08, 0.1, 0.3):  # points at the radius and one ulp inside, along the axes and the diagonal
        X = np.array([[r, -r, 1 + r, 2.0, r / np.sqrt(2), np.nextafter(r, 0), 0.5],
                      [0.0, 0.0, 0.0, r, r / np.sqrt(2), 0.0, 0.0]])
        assert np.array_equal(_covered(X, C, r), _all_pairs(X, C, r))
    assert not _covered(np.zeros((2, 3)), np.zeros((2, 0)), 0.1).any()
