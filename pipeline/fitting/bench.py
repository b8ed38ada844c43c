"""Timings of the fit strategies on simulated curves (for reports/).

:func:`fit_benchmark` simulates (seeded) the paper's experiment (R_tip 20 nm,
R_pore 90 nm, κ = 1e-19 J, σ = 1.1 mN/m) and pores of 60/90/150 nm, runs them
through the pipeline and times a single-curve linear fit, a single-curve
nonlinear fit (``nonlinear`` method, default collocation; the theory cache is
cleared first so the time includes the theory solves) and a 3-pore global
linear fit.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from ..simulate import SimulationParameters, process_simulated, write_simulated
from . import models
from .data import fit_data_from_processed
from .strategies import fit_multi_pore, fit_tension

__all__ = ["fit_benchmark"]


def _data(folder, **kw):
    p = SimulationParameters(**kw)
    csv, _ = write_simulated(Path(folder) / f"b_{int(p.pore_radius_m * 1e9)}_{p.seed}.csv", p)
    pc, side = process_simulated(csv)
    return fit_data_from_processed(pc), side


def fit_benchmark(nonlinear: str = "collocation", seed: int = 0) -> dict:
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        d, _ = _data(tmp, seed=seed)
        models._CACHE.clear()
        t = time.perf_counter()
        r = fit_tension(d, 1e-19, "linear")
        out["single_linear"] = {"seconds": time.perf_counter() - t, "nfev": r.nfev, "status": r.status,
                                "tension_N_per_m": r.tension_N_per_m}
        models._CACHE.clear()
        t = time.perf_counter()
        r = fit_tension(d, 1e-19, nonlinear)
        out["single_nonlinear"] = {"seconds": time.perf_counter() - t, "nfev": r.nfev, "status": r.status,
                                   "method": nonlinear, "tension_N_per_m": r.tension_N_per_m}
        ds = [_data(tmp, seed=seed + i, pore_radius_m=R)[0] for i, R in enumerate((60e-9, 90e-9, 150e-9))]
        models._CACHE.clear()
        t = time.perf_counter()
        r = fit_multi_pore(ds, "linear")
        out["multi_pore_3_linear"] = {"seconds": time.perf_counter() - t, "nfev": r.nfev, "status": r.status,
                                      "tension_N_per_m": r.tension_N_per_m,
                                      "bending_rigidity_J": r.bending_rigidity_J}
    return out
