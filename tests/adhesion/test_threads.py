"""Re-entrancy of the batched shooter (nanodrum.batchshoot): integrations running at once in several threads give
exactly the values of one thread, and so do whole branch traces (whose end diagnostics integrate in tracer threads
beside the batched rounds; before the work arrays were per thread a lock in branches.py had to serialise them)."""
import threading

import numpy as np
import pytest

from nanodrum.batchshoot import shoot_batch, contact_curvature, shoot_segments, start_state
from nanodrum.branches import trace_branches


def _lanes(seed, n):
    rng = np.random.default_rng(seed)
    u = rng.uniform(-2.0, 0.9, n)
    f = rng.uniform(-3.0, 6.0, n)
    return u, contact_curvature(u, 2.0), f


def _run_threads(fns):
    out = [None] * len(fns)
    errs = []
    barrier = threading.Barrier(len(fns))

    def run(i):
        try:
            barrier.wait()
            out[i] = fns[i]()
        except BaseException as exc:  # re-raised below
            errs.append(exc)

    ths = [threading.Thread(target=run, args=(i,)) for i in range(len(fns))]
    for th in ths:
        th.start()
    for th in ths:
        th.join()
    if errs:
        raise errs[0]
    return out


def test_concurrent_shoot_batch_equals_serial():
    """Four threads, each 6 integrations of its own 400 lanes (the same lane counts in every thread, so a shared
    work array would be used by several threads at once): every result bitwise equal to the serial one."""
    sets = [_lanes(s, 400) for s in range(4)]
    ref = [shoot_batch(u, k, f, 1.0, 3.0) for u, k, f in sets]

    def job(i):
        u, k, f = sets[i]
        return lambda: [shoot_batch(u, k, f, 1.0, 3.0) for _ in range(6)]

    got = _run_threads([job(i) for i in range(4)])
    for r, runs in zip(ref, got):
        for b in runs:
            for name in ("psi_rim", "h0", "energy_free", "max_abs_psi", "tip_penetration"):
                assert np.array_equal(getattr(r, name), getattr(b, name), equal_nan=True), name
            assert np.array_equal(r.reached, b.reached)


def test_concurrent_shoot_segments_equals_serial():
    sets = [_lanes(10 + s, 300) for s in range(3)]
    y0s = [start_state(u, k, f, 1.0) for u, k, f in sets]
    ref = [shoot_segments(y0, f, 0.05, 60, 1.0).y for y0, (_, _, f) in zip(y0s, sets)]
    got = _run_threads([(lambda i=i: [shoot_segments(y0s[i], sets[i][2], 0.05, 60, 1.0).y for _ in range(4)])
                        for i in range(3)])
    for r, runs in zip(ref, got):
        for y in runs:
            assert np.array_equal(r, y, equal_nan=True)


def _summary(bs):
    return [(b.ends, b.u.copy(), b.f.copy(), b.h0.copy(), [(fo.kind, fo.f, fo.h0) for fo in b.folds])
            for b in bs.branches]


@pytest.mark.slow   # ~12 s; the kernel-level race is covered by the default tests above
def test_two_traces_in_threads_equal_serial():
    """sigma = 1, w = 2 and w = 5 traced at once in two threads (each with its own tracer threads): the same branches
    point for point, the same end labels and folds as each traced alone."""
    cases = [(1.0, 2.0, 3.0), (1.0, 5.0, 3.0)]
    serial = [_summary(trace_branches(*c)) for c in cases]
    threaded = _run_threads([(lambda c=c: _summary(trace_branches(*c))) for c in cases])
    for s, t in zip(serial, threaded):
        assert len(s) == len(t) > 0
        for (e1, u1, f1, h1, fo1), (e2, u2, f2, h2, fo2) in zip(s, t):
            assert e1 == e2
            assert np.array_equal(u1, u2) and np.array_equal(f1, f2) and np.array_equal(h1, h2)
            assert fo1 == fo2
