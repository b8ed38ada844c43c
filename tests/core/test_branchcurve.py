"""Curve method "branch" (nanodrum.branchcurve) against collocation at tol 1e-10, an independent method.

The stated bound of the method is 1e-6 relative force error per point; each point also carries an error
estimate, checked here to bound the true error up to the reference's own accuracy (~1e-9: collocation
at tol 1e-10 and the branch method at dt/2 differed by up to 3e-10 at tiny indentations)."""

import math

import numpy as np
import pytest

from nanodrum.curve import force_indentation
from nanodrum.nonlinear import NonlinearProblem

BOUND = 1e-6  # the method's stated per-point bound
REF_ACCURACY = 1e-9


def _reference(sigma, w, pore, h0):
    sols = NonlinearProblem(sigma, w, pore).curve_h0(np.asarray(h0, float), tol=1e-10)
    assert all(s.success for s in sols), [s.message for s in sols]
    return np.array([s.f for s in sols])


def _check(r, fr, by_branch=True):
    assert r.all_success, r.messages
    assert np.all(r.status == 0)
    assert r.evaluations and r.evaluations > 0
    err = np.abs(r.f / fr - 1.0)
    assert np.all(err <= BOUND), (err, r.messages)
    if by_branch:
        assert all(m == "branch" for m in r.methods_used), r.methods_used
        assert np.all(r.error_estimate <= BOUND)
        assert np.all(err <= r.error_estimate + REF_ACCURACY), (err, r.error_estimate)
    return err


@pytest.mark.parametrize("sigma,pore,h0", [
    (1.0 / 9.0, 3.0, [0.02, 2.0, 0.9 * 4.5]),  # R_pore/lambda = 1, tiny to near-maximal indentation
    (100.0, 3.0, [0.005, 0.2, 0.9 * 4.5]),  # R_pore/lambda = 30 (single shooting has no digits left)
    (10000.0 / 9.0, 3.0, [0.05, 0.9 * 4.5]),  # R_pore/lambda = 100
    (0.0, 1.2, [0.01, 0.3, 0.9 * 0.72]),  # sigma = 0, small pore
], ids=["ratio1", "ratio30", "ratio100", "sigma0_small_pore"])
def test_agrees_with_collocation_on_hard_cases(sigma, pore, h0):
    r = force_indentation(sigma, 0.0, pore, h0, method="branch")
    _check(r, _reference(sigma, 0.0, pore, h0))
    assert r.method == "branch" and r.info["trace"]["status"] == 0


def test_tiny_indentation_below_the_trace_is_solved_directly():
    # h0 = 0.01 lies below the traced branch (ln c ~ -146): solved directly from the linear predictor
    h0 = [0.01]
    r = force_indentation(1.0, 0.0, 3.0, h0, method="branch")
    _check(r, _reference(1.0, 0.0, 3.0, h0))
    assert "direct" in r.messages[0] and r.info["direct_points"] == 1


@pytest.mark.slow
def test_tinier_indentation_falls_back_to_collocation():
    # h0 = 1e-3 (ln c ~ -1459, below U_DIRECT_MIN) is handed to collocation, and says so
    h0 = [1e-3]
    r = force_indentation(1.0, 0.0, 3.0, h0, method="branch")
    _check(r, _reference(1.0, 0.0, 3.0, h0), by_branch=False)
    assert r.methods_used[0].startswith("collocation (fallback: contact radius below")
    assert math.isnan(r.error_estimate[0])


def test_beyond_the_branch_solver_range_falls_back_to_collocation():
    sigma = (200.0 / 3.0) ** 2  # R_pore/lambda = 200 > 150: origin.py refuses (status 3)
    h0 = [0.05, 1.0]
    r = force_indentation(sigma, 0.0, 3.0, h0, method="branch")
    assert all(m.startswith("collocation (fallback: R_pore/lambda = 200") for m in r.methods_used)
    assert all("status 3" in m for m in r.messages)
    c = force_indentation(sigma, 0.0, 3.0, h0, method="collocation", tol=1e-8)
    assert r.all_success and np.allclose(r.f, c.f, rtol=1e-12, atol=0)


def test_adhesive_origin_branch():
    h0 = [0.05, 2.0]
    r = force_indentation(1.0, 0.5, 3.0, h0, method="branch")
    _check(r, _reference(1.0, 0.5, 3.0, h0))


def test_result_record_and_input_checks():
    r = force_indentation(1.0, 0.0, 3.0, [0.5, 1.0], method="branch")
    d = r.to_dict()
    assert d["method"] == "branch" and d["status"] == [0, 0] and d["message"] == "all points solved"
    assert len(d["error_estimate"]) == 2 and d["evaluations"] > 0
    # monotone in h0 (w = 0: the force increases along the curve)
    assert r.f[1] > r.f[0] > 0
    with pytest.raises(Exception, match="h0"):
        force_indentation(1.0, 0.0, 3.0, [5.0], method="branch")
