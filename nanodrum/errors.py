"""The one exception tree of nanodrum and its pipeline.

Every error raised on purpose by nanodrum derives from :class:`NanodrumError`,
which derives from :class:`Exception` (never from ``BaseException``), so a batch
can catch it, record the reason and go on.

Non-convergence of a solver is *not* an exception: solvers return a result whose
``success`` is false and whose ``status``/``message`` say why.  Exceptions are
for bad input (caught at the entry point, naming the argument) and for
processing errors in the pipeline.
"""

from __future__ import annotations

import math
from numbers import Real

__all__ = [
    "NanodrumError",
    "InputError",
    "ConfigError",
    "check_finite",
    "check_positive",
    "check_nonnegative",
    "check_problem",
]


class NanodrumError(Exception):
    """Base class of every error nanodrum raises on purpose."""


class InputError(NanodrumError, ValueError):
    """An argument has a value outside its domain.

    The message names the argument, the expected value and the actual value.
    """


class ConfigError(NanodrumError):
    """A configuration file or command line is invalid (CLI exit code 2)."""


def _as_float(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (Real,)):
        try:
            import numpy as np

            if isinstance(value, np.generic) and np.isrealobj(value):
                return float(value)
        except ImportError:  # pragma: no cover - numpy is a dependency
            pass
        raise InputError(f"{name}: expected a real number, got {value!r} ({type(value).__name__})")
    return float(value)


def check_finite(name: str, value) -> float:
    """Return ``value`` as float; raise :class:`InputError` unless it is finite."""
    x = _as_float(name, value)
    if not math.isfinite(x):
        raise InputError(f"{name}: expected a finite number, got {x!r}")
    return x


def check_positive(name: str, value) -> float:
    """Return ``value`` as float; raise unless it is finite and > 0."""
    x = check_finite(name, value)
    if not x > 0.0:
        raise InputError(f"{name}: expected a value > 0, got {x!r}")
    return x


def check_nonnegative(name: str, value) -> float:
    """Return ``value`` as float; raise unless it is finite and >= 0."""
    x = check_finite(name, value)
    if not x >= 0.0:
        raise InputError(f"{name}: expected a value >= 0, got {x!r}")
    return x


def check_problem(sigma, w, pore):
    """(σ̃, w̃, R̃_pore) of a membrane problem: σ̃ ≥ 0, w̃ ≥ 0, R̃_pore > 1 (finite)."""
    sigma = check_nonnegative("sigma", sigma)
    w = check_nonnegative("w", w)
    pore = check_positive("pore", pore)
    if not pore > 1.0:
        raise InputError(f"pore: expected R_pore/R_tip > 1, got {pore!r}")
    return sigma, w, pore
