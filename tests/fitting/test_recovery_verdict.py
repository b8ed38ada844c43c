"""The recovery acceptance rule of the benchmarks (benchmarks/recovery_verdict.py): known answers."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binom

_path = Path(__file__).resolve().parents[2] / "benchmarks" / "recovery_verdict.py"
_spec = importlib.util.spec_from_file_location("recovery_verdict", _path)
rv = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rv)


def test_coverage_range_is_the_binomial_quantiles():
    assert rv.coverage_count_range(20) == (14, 20)
    lo, hi = rv.coverage_count_range(40)
    # at the lower end, a 90 % coverage gives fewer covering seeds with probability below 0.5 %
    assert binom.cdf(lo - 1, 40, 0.90) < 0.005 <= binom.cdf(lo, 40, 0.90)
    assert hi == 40  # 98 % coverage makes 40 of 40 likely
    lo, hi = rv.coverage_count_range(400)
    assert binom.sf(hi, 400, 0.98) < 0.005 and hi < 400   # many seeds: too good a coverage fails too


def test_honest_gaussian_errors_pass_and_a_shift_fails():
    rng = np.random.default_rng(1)
    se = np.full(400, 2.0)
    e = rng.normal(0.0, 2.0, 400)
    v = rv.verdict(e, se)
    assert v["verdict"] == "pass" and abs(v["scatter_over_stderr"] - 1) < 0.1
    bad = rv.verdict(e + 1.5 * se, se)          # biased by 1.5 stderr: bias and coverage both fail
    assert not bad["bias_ok"] and not bad["coverage_ok"] and bad["verdict"] == "FAIL"
    small = rv.verdict(e, 0.5 * se)             # stderr 2x too small: coverage fails, bias alone would not
    assert small["bias_ok"] and not small["coverage_ok"]


def test_seeds_without_a_result_count_as_not_covering():
    e, se = np.zeros(17), np.ones(17)
    assert rv.verdict(e, se, n_seeds=20)["covered"] == 17 and rv.verdict(e, se, n_seeds=20)["coverage_ok"]
    assert not rv.verdict(e[:13], se[:13], n_seeds=20)["coverage_ok"]      # 13 of 20 < 14
    assert rv.verdict([], [], n_seeds=5)["verdict"] == "n/a"
    with pytest.raises(ValueError, match="n_seeds"):
        rv.verdict(e, se, n_seeds=3)
    with pytest.raises(ValueError, match="stderrs"):
        rv.verdict([0.0], [0.0])
