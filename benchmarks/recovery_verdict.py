"""The recovery acceptance of issue 5, in one place: is a fitted quantity unbiased, and do its 2-stderr
intervals cover the truth in 90-98 % of the seeds?

Used by the recovery benchmarks (multi_pore_recovery.py, single_curve_bias.py, adhesive_recovery.py), each of
which exits with status 1 when an asserted row fails.

* bias: the mean error is consistent with |bias| <= BIAS_FRACTION mean stderr at 99 % confidence, i.e.
  |mean error| <= BIAS_FRACTION * mean stderr + 2.576 * sd(error) / sqrt(n);
* coverage: the number of seeds whose |error| <= 2 stderr lies in the range a binomial with a coverage
  probability in 90-98 % gives at 99 % confidence: from the 0.5 % quantile at 90 % to the 99.5 % quantile at
  98 % (20 seeds: 14-20; 30 seeds: 23-30; 40 seeds: 31-40).  Every seed counts: a seed without a usable result
  (no fit, no stderr) counts as not covering.
"""

from __future__ import annotations

import math

import numpy as np

BIAS_FRACTION = 0.25  # |bias| <= this many mean stderr (the "fraction of the stderr" of issue 5)
COVERAGE_RANGE = (0.90, 0.98)
CONFIDENCE = 0.99
Z_TWO_SIDED = 2.576  # the two-sided 99 % normal quantile used for the bias limit


def coverage_count_range(n: int, lo: float = COVERAGE_RANGE[0], hi: float = COVERAGE_RANGE[1],
                         confidence: float = CONFIDENCE):
    """Counts of covering seeds out of n consistent with a coverage probability in [lo, hi]: from the
    (1 - confidence)/2 quantile of Binomial(n, lo) to the (1 + confidence)/2 quantile of Binomial(n, hi)."""
    from scipy.stats import binom
    if n < 1:
        raise ValueError(f"n: expected at least 1 seed, got {n}")
    a = (1.0 - confidence) / 2.0
    return int(binom.ppf(a, n, lo)), int(binom.isf(a, n, hi))


def verdict(errors, stderrs, n_seeds: int | None = None) -> dict:
    """Bias and coverage of one quantity over seeds.

    ``errors`` and ``stderrs`` are the usable seeds' (fit − truth) and stderr (same unit); ``n_seeds`` is the
    number of seeds tried (default: the usable ones), so that a seed without a usable result does not cover.
    Returns the numbers, ``bias_ok``, ``coverage_ok`` and ``verdict`` ("pass", "FAIL", or "n/a" without any
    usable seed)."""
    e = np.asarray(errors, float)
    s = np.asarray(stderrs, float)
    if e.shape != s.shape:
        raise ValueError(f"errors, stderrs: expected the same length, got {e.size} and {s.size}")
    n = int(e.size)
    n_seeds = n if n_seeds is None else int(n_seeds)
    if n_seeds < n:
        raise ValueError(f"n_seeds: expected at least the {n} usable seeds, got {n_seeds}")
    if n == 0:
        return {"n": 0, "n_seeds": n_seeds, "verdict": "n/a"}
    if not (np.all(np.isfinite(e)) and np.all(np.isfinite(s)) and np.all(s > 0)):
        raise ValueError("errors, stderrs: expected finite errors and positive finite stderrs")
    sd = float(e.std(ddof=1)) if n > 1 else math.inf
    mean_se = float(s.mean())
    bias_limit = BIAS_FRACTION * mean_se + Z_TWO_SIDED * sd / math.sqrt(n)
    covered = int(np.count_nonzero(np.abs(e) <= 2.0 * s))
    c_lo, c_hi = coverage_count_range(n_seeds)
    bias_ok = bool(abs(float(e.mean())) <= bias_limit)
    cov_ok = bool(c_lo <= covered <= c_hi)
    return {"n": n, "n_seeds": n_seeds, "mean_error": float(e.mean()), "mean_stderr": mean_se,
            "bias_over_stderr": float(e.mean()) / mean_se,
            "bias_over_sem": float(e.mean()) / (sd / math.sqrt(n)) if n > 1 and sd > 0 else None,
            "scatter_over_stderr": sd / mean_se if n > 1 else None,
            "coverage_2se": covered / n_seeds, "covered": covered, "coverage_count_range": [c_lo, c_hi],
            "bias_limit_over_stderr": bias_limit / mean_se, "bias_ok": bias_ok, "coverage_ok": cov_ok,
            "verdict": "pass" if bias_ok and cov_ok else "FAIL"}
