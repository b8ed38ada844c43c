"""The tracer's shortcuts change no result: the continuation corrector that stops iterating the candidates behind
the first one at which the accepted run is final (nanodrum.branches._prefix_drop) and integrates the fine
differences with the first call of each iteration accepts the same run of points, bitwise, as the plain corrector
that iterates every candidate and makes the fine differences a call of their own — checked inside a ribbon of
reaching profiles (sigma = 4, w = 25, R_pore = 3 near u = 0.4377, f = -5.15: |grad psi_rim| ~ 2e5, where the fine
differences are used and the far candidates do not converge)."""
import numpy as np

import nanodrum.branches as B


def test_pruned_corrector_accepts_the_same_run_in_a_ribbon():
    plane = B.Plane(4.0, 25.0, 3.0)
    S = B._refine_seeds(plane, np.array([[0.43773], [-5.1496 / B.F_SCALE]]), 1e-10)
    assert S.shape[1] == 1
    x = S[:, 0]
    t, g0, grad = B._gradient_tangent(plane, x, with_gradient=True)
    assert abs(g0) < 1e-9 and np.linalg.norm(grad) > 1e5  # on the curve, inside the ribbon
    K = 12
    runs = []
    for h in (6e-3, 2e-2):
        n = B._perp(t)
        P = x[:, None] + h * np.arange(1, K + 1)[None, :] * t[:, None]
        s_ref = np.sign(np.dot(grad, n))

        def decide(c, lam, slope, h=h, P=P, n=n, s_ref=s_ref):
            return B._prefix_drop(x, t, h, P, n, lam, c, slope, s_ref, K)

        calls = []
        real = plane.G

        def counting(X, calls=calls):
            calls.append(X.shape[1])
            return real(X)

        plane.G = counting
        plain = B._newton_normal(plane, P, n, 1e-10, maxit=6, return_slope=True, t_dir=t)
        n_plain = len(calls)
        info = {}
        fast = B._newton_normal(plane, P, n, 1e-10, maxit=6, return_slope=True, t_dir=t, prefix=decide, fine=True,
                                info=info)
        n_fast = len(calls) - n_plain
        plane.G = real
        m_plain = B._accepted_run(x, t, h, P, n, plain[0], plain[1], plain[2], s_ref, K)[0]
        m_fast = B._accepted_run(x, t, h, P, n, fast[0], fast[1], fast[2], s_ref, K)[0]
        assert info.get("fine_used")  # the fine differences were needed here
        assert m_fast == m_plain > 0
        for a, b in zip(plain, fast):  # lambda, conv, dG/dn, dG/dt of the accepted candidates
            assert np.array_equal(a[:m_plain], b[:m_plain])
        assert n_fast <= n_plain
        runs.append(m_plain)
    # the larger step leaves the ribbon within the run: candidates are rejected (the pruned ones were not needed)
    assert runs[1] < K
