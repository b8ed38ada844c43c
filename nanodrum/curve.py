"""Force–indentation curves as arrays: the entry point for fitting and reports.

Scope: for (σ̃, w̃, R̃_pore) and an array of indentations h̃0 (scaled units),
the force f̃ of the linear or the nonlinear theory on the branch connected to the
origin (the only branch for w̃ = 0), with a per-point success flag and the
method used.  A point that could not be solved has ``f = nan``,
``success = False`` and its reason in ``messages`` — never a silent number.

Methods are chosen by exact name from :data:`METHODS`:

``"linear"``       closed-form linear theory (:mod:`nanodrum.linear`);
``"collocation"``  exact nonlinear theory by collocation with continuation
                   (:meth:`nanodrum.nonlinear.NonlinearProblem.curve_h0`);
``"fast"``         exact nonlinear theory by vectorised Newton shooting over all
                   points at once (:mod:`nanodrum.fastshoot`), falling back to
                   collocation for every point it cannot certify.
``"branch"``       exact nonlinear theory on the origin branch traced by contact
                   radius (:mod:`nanodrum.origin`, batched multiple shooting), each
                   point polished by a secant step in ln c with a per-point error
                   estimate (:mod:`nanodrum.branchcurve`); collocation per point
                   where the branch solver refuses (R_pore/λ > 150, …) or cannot
                   certify a point.
``"mesh"``         exact nonlinear theory by our own Newton on a fixed graded mesh
                   (Hermite–Simpson, banded solve), continued along the curve, with a
                   Richardson error estimate per point (:mod:`nanodrum.meshcurve`);
                   the exact per-point solver where it refuses (w̃ > 0, u > 0.97,
                   exponentially small contact radius) or cannot certify a point.

The default is ``"collocation"``: with the cached linear guess it is the fastest
exact path measured (reports/speed_vs_error.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from .errors import InputError, check_finite
from .linear import LinearProblem
from .nonlinear import NonlinearProblem

__all__ = ["CurveResult", "force_indentation", "METHODS"]

METHODS = ("linear", "collocation", "fast", "branch", "mesh")


@dataclass(frozen=True)
class CurveResult:
    sigma: float
    w: float
    pore: float
    method: str
    h0: np.ndarray
    f: np.ndarray
    success: np.ndarray
    messages: tuple = field(default=())
    methods_used: tuple = field(default=())
    error_estimate: np.ndarray | None = None  # per point, estimated relative force error (None: not estimated)
    evaluations: int | None = None  # solver work ("branch": shooting lanes + collocation Newton iterations)
    info: dict | None = None  # method-specific diagnostics (method "branch": the trace, point counts, time)

    @property
    def all_success(self) -> bool:
        return bool(np.all(self.success))

    @property
    def status(self) -> np.ndarray:
        """Per point: 0 solved, 1 not solved (its reason in ``messages``)."""
        return np.where(np.asarray(self.success, bool), 0, 1)

    @property
    def message(self) -> str:
        n = int(np.size(self.success))
        bad = int(n - np.count_nonzero(self.success))
        return "all points solved" if bad == 0 else f"{bad} of {n} points not solved"

    def to_dict(self) -> dict:
        return {"sigma": self.sigma, "w": self.w, "pore": self.pore, "method": self.method,
                "h0": self.h0.tolist(), "f": [None if not np.isfinite(v) else float(v) for v in self.f],
                "success": self.success.tolist(), "messages": list(self.messages),
                "methods_used": list(self.methods_used), "status": self.status.tolist(), "message": self.message,
                "error_estimate": None if self.error_estimate is None else
                [None if not np.isfinite(v) else float(v) for v in self.error_estimate],
                "evaluations": self.evaluations}


def force_indentation(sigma: float, w: float, pore: float, h0, method: str = "collocation", tol: float = 1e-8) -> CurveResult:
    """f̃(h̃0) for an array of h̃0 (each 0 < h̃0 < R̃_pore²/2)."""
    if method not in METHODS:
        raise InputError(f"method: expected one of {METHODS}, got {method!r}")
    h0 = np.atleast_1d(np.asarray(h0, dtype=float))
    for v in h0:
        check_finite("h0", v)
    hmax = 0.5 * float(pore) ** 2
    if np.any(h0 <= 0) or np.any(h0 >= hmax):
        raise InputError(f"h0: expected all 0 < h0 < R_pore^2/2 = {hmax!r}, got range "
                         f"[{h0.min()!r}, {h0.max()!r}]")
    if method == "linear":
        prob = LinearProblem(sigma, w, pore)
        f = np.empty_like(h0)
        ok = np.zeros(h0.shape, bool)
        msgs = []
        for i, x in enumerate(h0):
            sols = [s for s in prob.solutions_at_h0(x) if s.success]
            if sols:
                s = min(sols, key=lambda s: s.energy)
                f[i], ok[i] = s.f, True
                msgs.append(s.message)
            else:
                f[i] = math.nan
                msgs.append("no linear solution")
        return CurveResult(prob.sigma, prob.w, prob.pore, method, h0, f, ok, tuple(msgs), ("linear",) * len(h0))
    prob = NonlinearProblem(sigma, w, pore)
    if method == "fast":
        from .fastshoot import fast_curve
        return fast_curve(prob, h0, tol=tol)
    if method == "branch":
        from .branchcurve import branch_curve
        return branch_curve(prob, h0, tol=tol)
    if method == "mesh":
        from .meshcurve import mesh_curve
        return mesh_curve(prob, h0, tol=tol)
    sols = prob.curve_h0(h0, tol=tol)
    f = np.array([s.f if s.success else math.nan for s in sols])
    ok = np.array([s.success for s in sols])
    return CurveResult(prob.sigma, prob.w, prob.pore, method, h0, f, ok, tuple(s.message for s in sols),
                       tuple(s.method for s in sols))
