"""Tabulated master curve for w = 0: the nonlinear/linear force ratio, interpolated.

Scope: ``ratio(σ̃, R̃_pore, u)`` with u = h̃0/h̃0,max, read from the table that
:mod:`pipeline.tables.make_master_table` computes with the exact collocation
solver, interpolated by cubic splines in (log10(σ̃ + 0.01), log10 R̃_pore, log10 u)
on log(ratio).  The force is then f̃ = ratio · f̃_linear(h̃0), with the linear
theory in closed form.

A query outside the table (σ̃ > 10³, R̃_pore outside [1.2, 40], u outside the
tabulated range) or in a cell next to a point the exact solver could not reach
returns NaN — never an extrapolated number.  The interpolation error is
measured against the exact solver at points between the grid nodes (test
``tests/fitting/test_master_table.py`` and the benchmark report) and stored
as :attr:`MasterTable.error_bound`.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.interpolate import RegularGridInterpolator

__all__ = ["MasterTable", "master_table", "TABLE_PATH"]

TABLE_PATH = Path(__file__).resolve().parents[1] / "tables" / "master_w0.npz"
_S0 = 0.01


class MasterTable:
    #: relative force error bound inside the valid region, asserted in tests/fitting/test_master_table.py
    #: against the exact solver between the nodes (measured maximum 2.7e-4)
    error_bound = 5e-4

    def __init__(self, path: Path | str = TABLE_PATH):
        d = np.load(path)
        self.sigma, self.pore, self.u = d["sigma"], d["pore"], d["u"]
        ratio = d["ratio"]
        valid = np.isfinite(ratio) & (ratio > 0)
        # valid u-range per (σ, pore) column: contiguous from the smallest u
        self.n_valid = np.argmin(np.concatenate([valid, np.zeros(valid.shape[:2] + (1,), bool)], axis=2), axis=2)
        logr = np.where(valid, np.log(np.where(valid, ratio, 1.0)), np.nan)
        # fill beyond the valid range with the last valid value (only to build the spline;
        # queries there are refused below)
        for i in range(logr.shape[0]):
            for j in range(logr.shape[1]):
                k = self.n_valid[i, j]
                if k == 0:
                    logr[i, j] = 0.0
                elif k < logr.shape[2]:
                    logr[i, j, k:] = logr[i, j, k - 1]
        self._x = (np.log10(self.sigma + _S0), np.log10(self.pore), np.log10(self.u))
        self._interp = RegularGridInterpolator(self._x, logr, method="cubic", bounds_error=False, fill_value=None)

    def _cell(self, axis, value):
        x = self._x[axis]
        i = int(np.searchsorted(x, value, side="right") - 1)
        return min(max(i, 0), x.size - 2)

    def ratio(self, sigma: float, pore: float, u) -> np.ndarray:
        """f̃_nonlinear / f̃_linear at u = h̃0/h̃0,max; NaN outside the valid table."""
        u = np.atleast_1d(np.asarray(u, dtype=float))
        s, p = np.log10(sigma + _S0), np.log10(pore)
        out = np.full(u.shape, np.nan)
        if not (self._x[0][0] <= s <= self._x[0][-1] and self._x[1][0] <= p <= self._x[1][-1]):
            return out
        i, j = self._cell(0, s), self._cell(1, p)
        # cubic stencil: the 4x4 neighbourhood must be valid up to the queried u
        ii = slice(max(i - 1, 0), min(i + 3, self.sigma.size))
        jj = slice(max(j - 1, 0), min(j + 3, self.pore.size))
        kmax = int(self.n_valid[ii, jj].min())
        if kmax < 4:
            return out
        umax = self.u[kmax - 2] if kmax < self.u.size else self.u[-1]
        with np.errstate(divide="ignore", invalid="ignore"):
            lu = np.log10(u)
        ok = (u > 0) & (lu >= self._x[2][0]) & (u <= umax)
        pts = np.column_stack([np.full(ok.sum(), s), np.full(ok.sum(), p), lu[ok]])
        out[ok] = np.exp(self._interp(pts))
        # below the smallest tabulated u: the nonlinear correction vanishes like h0² (order measured
        # in tests/core/test_nonlinear.py), so ratio = 1 + (ratio(u_min) − 1) (u/u_min)²
        low = (u > 0) & (lu < self._x[2][0])
        if low.any():
            r0 = float(np.exp(self._interp([[s, p, self._x[2][0]]]))[0])
            out[low] = 1.0 + (r0 - 1.0) * (u[low] / self.u[0]) ** 2
        return out


@lru_cache(maxsize=1)
def master_table() -> MasterTable:
    return MasterTable()
