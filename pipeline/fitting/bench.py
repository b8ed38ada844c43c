"""Timings of the fit strategies, the solver cost against R_pore/λ, batch throughput and memory (for reports/).

:func:`fit_benchmark` simulates (seeded) the paper's experiment (R_tip 20 nm,
R_pore 90 nm, κ = 1e-19 J, σ = 1.1 mN/m) and pores of 60/90/150 nm, runs them
through the pipeline and times a single-curve linear fit, a single-curve
nonlinear fit (``nonlinear`` method, default collocation; the theory cache is
cleared first so the time includes the theory solves) and a 3-pore global
linear fit.

:func:`fit_speed_error` does the same for every theory of the fitter
(``linear``, ``table``, ``collocation``, ``fast``) on curves simulated with the
exact nonlinear theory, and reports the fitted σ of each against the
exact-solver (collocation) fit.  :func:`profile_fit` gives the cProfile top
entries of one fit.  :func:`cost_vs_pore_over_lambda` times the exact solver
paths (collocation, fast, branch, mesh) on a curve for R_pore/λ = R̃_pore √σ̃ from 1 to 1000;
:func:`mesh_curve_rows` the 100-point curve of the solver table by "mesh", "branch" and
collocation in one run (with the cProfile of the mesh curve).
:func:`batch_throughput` runs a batch of simulated curve files (processing + a
per-curve fit) through :func:`pipeline.batch.stream_batch` on 1 and 2 worker
processes; :func:`memory_vs_n` measures the peak RSS of a streamed synthetic
force map of N curves in a fresh process per N.
"""

from __future__ import annotations

import cProfile
import dataclasses
import io
import json
import math
import os
import pstats
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..simulate import SimulationParameters, process_simulated, simulate_curve, write_simulated
from . import models
from .data import fit_data_from_processed
from .strategies import fit_multi_pore, fit_tension

__all__ = ["fit_benchmark", "fit_speed_error", "profile_fit", "cost_vs_pore_over_lambda", "mesh_curve_rows",
           "noisy_variant",
           "write_curve_csv", "synthetic_force_map", "batch_throughput", "profile_batch", "memory_vs_n", "load_info"]

KAPPA = 1e-19
SIGMA = 1.1e-3
PORES_M = (60e-9, 90e-9, 150e-9)


def _data(folder, **kw):
    p = SimulationParameters(**kw)
    csv, _ = write_simulated(Path(folder) / f"b_{int(p.pore_radius_m * 1e9)}_{p.seed}_{p.theory}.csv", p)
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


# ------------------------------------------------------------------ fits: speed against σ difference
def _timed_fit(fn):
    models._CACHE.clear()
    t = time.perf_counter()
    r = fn()
    return r, time.perf_counter() - t


def _fit_row(kind, theory, rec, seconds, target_s):
    return {"fit": kind, "theory": theory, "seconds": seconds, "target_s": target_s,
            "meets_target": bool(seconds < target_s), "status": rec.status, "nfev": rec.nfev,
            "tension_N_per_m": rec.tension_N_per_m, "tension_N_per_m_stderr": rec.tension_N_per_m_stderr,
            "bending_rigidity_J": rec.bending_rigidity_J, "bending_rigidity_J_stderr": rec.bending_rigidity_J_stderr,
            "message": rec.message}


def _add_reference(rows, ref_theory="collocation"):
    """σ (and κ) difference of every row against the exact-solver fit of the same kind."""
    for kind in {r["fit"] for r in rows}:
        ref = [r for r in rows if r["fit"] == kind and r["theory"] == ref_theory]
        for r in rows:
            if r["fit"] != kind:
                continue
            if not ref or ref[0]["tension_N_per_m"] is None or r["tension_N_per_m"] is None:
                r["tension_rel_diff_vs_exact"] = None
                r["tension_diff_over_stderr"] = None
                continue
            s0 = ref[0]["tension_N_per_m"]
            r["tension_rel_diff_vs_exact"] = r["tension_N_per_m"] / s0 - 1.0
            se = ref[0]["tension_N_per_m_stderr"]
            r["tension_diff_over_stderr"] = (r["tension_N_per_m"] - s0) / se if se else None
            k0 = ref[0]["bending_rigidity_J"]
            r["kappa_rel_diff_vs_exact"] = (r["bending_rigidity_J"] / k0 - 1.0
                                            if kind.startswith("multi") and k0 and r["bending_rigidity_J"] else None)


def fit_speed_error(quick: bool = False, seed: int = 0, single_theories=None, multi_theories=None) -> dict:
    """Single-curve σ fit (κ fixed) and 3-pore global (σ, κ) fit for each theory.

    The curves are simulated with the exact nonlinear theory (collocation truth,
    σ = 1.1 mN/m, κ = 1e-19 J) and processed by the pipeline.  Every fit starts
    from an empty theory cache, so its time includes all theory solves.
    Defaults: full — single: linear, table, collocation, fast, branch, mesh; 3-pore: linear,
    table, collocation, mesh.  Quick — single: linear, table, collocation, mesh; 3-pore:
    linear, table, mesh.
    """
    single_theories = single_theories or (("linear", "table", "collocation", "mesh") if quick else
                                          ("linear", "table", "collocation", "fast", "branch", "mesh"))
    multi_theories = multi_theories or (("linear", "table", "mesh") if quick else
                                        ("linear", "table", "collocation", "mesh"))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        d, side = _data(tmp, seed=seed, theory="collocation")
        ds = [_data(tmp, seed=seed + 1 + i, pore_radius_m=R, theory="collocation")[0] for i, R in enumerate(PORES_M)]
        for th in single_theories:
            rec, dt = _timed_fit(lambda th=th: fit_tension(d, KAPPA, th))
            rows.append(_fit_row("single curve, σ (κ fixed)", th, rec, dt, 1.0))
        for th in multi_theories:
            rec, dt = _timed_fit(lambda th=th: fit_multi_pore(ds, th))
            rows.append(_fit_row("3-pore global, σ and κ", th, rec, dt, 3.0))
    _add_reference(rows)
    return {"truth": {"tension_N_per_m": SIGMA, "bending_rigidity_J": KAPPA, "theory": "collocation",
                      "pore_radius_m": 90e-9, "multi_pore_radii_m": list(PORES_M), "seed": seed,
                      "force_noise_N": side["derived"]["force_noise_N"]},
            "rows": rows}


def profile_fit(theory: str = "collocation", seed: int = 0, top: int = 15) -> dict:
    """cProfile of one single-curve σ fit (empty theory cache): the top entries by cumulative and by own time.
    The curve is simulated (outside the profile) with the exact theory by the mesh solver, the cheapest."""
    with tempfile.TemporaryDirectory() as tmp:
        d, _ = _data(tmp, seed=seed, theory="mesh")
        models._CACHE.clear()
        pr = cProfile.Profile()
        t = time.perf_counter()
        pr.enable()
        fit_tension(d, KAPPA, theory)
        pr.disable()
        dt = time.perf_counter() - t
    return {"theory": theory, "seconds_profiled": dt, **_profile_tops(pr, top)}


_REPO_ROOT = str(Path(__file__).resolve().parents[2]) + "/"


def _short_name(fn: str) -> str:
    """A profiled file name relative to site-packages or to this checkout."""
    short = fn.replace(str(Path(sys.prefix)), "<py>")
    for marker in ("site-packages/", _REPO_ROOT):
        if marker in short:
            short = short.split(marker, 1)[1]
    return short


def _profile_tops(pr: cProfile.Profile, top: int) -> dict:
    """The ``top`` entries of a profile by cumulative and by own time (fraction of the root's time)."""
    st = pstats.Stats(pr)
    total = max([st.total_tt] + [v[3] for v in st.stats.values()] + [1e-12])  # the root's cumulative time

    def entries(key):
        out = []
        for (fn, line, name), (cc, nc, tt, ct, _) in sorted(st.stats.items(), key=lambda kv: -kv[1][key])[:top]:
            out.append({"function": f"{_short_name(fn)}:{line}({name})", "calls": nc, "own_s": tt,
                        "cumulative_s": ct, "cumulative_fraction": ct / total})
        return out

    return {"by_cumulative": entries(3), "by_own_time": entries(2)}


# ------------------------------------------------------------------ solver cost against R_pore / λ
_WORK_NAMES = {"solve_bvp": "bvp_solves", "solve_newton": "newton_solves", "gstrf": "lu_factorisations",
               "_run_once": "standard_formulation_runs", "_run_once_tau": "tau_formulation_runs"}


def _solver_work(fn) -> dict:
    """Where a solve spends its effort, from an untimed profiled repeat: calls of scipy's solve_bvp,
    its Newton solves and sparse LU factorisations (and the collocation formulations tried), and the
    share of the time in the LU factorisation."""
    pr = cProfile.Profile()
    pr.enable()
    fn()
    pr.disable()
    st = pstats.Stats(pr)
    out = {v: 0 for v in _WORK_NAMES.values()}
    lu = 0.0
    for (_, _, name), (cc, nc, tt, ct, _) in st.stats.items():
        for key, label in _WORK_NAMES.items():
            if name == key or (key == "gstrf" and "gstrf" in name):
                out[label] += nc
                if key == "gstrf":
                    lu += tt
    out["lu_time_fraction"] = lu / st.total_tt if st.total_tt > 0 else None
    return out


def cost_vs_pore_over_lambda(ratios=(1, 3, 10, 30, 100, 300, 1000), pore: float = 3.0, n_points: int = 10,
                             u_range=(0.01, 0.5), methods=("collocation", "fast", "branch", "mesh"),
                             ref_tol: float = 1e-10,
                             tol: float = 1e-8, repeats: int = 3) -> dict:
    """Time per curve of each exact solver path for R_pore/λ = R̃_pore √σ̃ in ``ratios``.

    Fixed R̃_pore (= ``pore``), σ̃ = (ratio / R̃_pore)²; the curve: ``n_points``
    indentations h̃0 = u h̃0,max with u geometric in ``u_range``.  The accuracy of
    each path is its maximal relative force error against collocation at
    ``ref_tol`` (solved in the same run, not timed).  A curve that takes under 1 s is
    timed ``repeats`` times and the best is kept (``timings`` in the row): one timing of
    a 20–70 ms curve on a shared machine is mostly the machine's noise.
    """
    from nanodrum.curve import force_indentation
    from nanodrum.nonlinear import NonlinearProblem

    rows = []
    hmax = 0.5 * pore**2
    h = np.geomspace(u_range[0], u_range[1], n_points) * hmax
    for x in ratios:
        sigma = (x / pore) ** 2
        t = time.perf_counter()
        ref = NonlinearProblem(sigma, 0.0, pore).curve_h0(h, tol=ref_tol)
        t_ref = time.perf_counter() - t
        fr = np.array([s.f if s.success else np.nan for s in ref])
        nodes = float(np.mean([s.n_nodes for s in ref]))
        iters = float(np.mean([s.n_iterations for s in ref]))
        for m in methods:
            timings = []
            while not timings or (len(timings) < repeats and timings[0] < 1.0):
                t = time.perf_counter()
                r = force_indentation(sigma, 0.0, pore, h, method=m, tol=tol)
                timings.append(time.perf_counter() - t)
            dt = min(timings)
            err = np.abs(r.f / fr - 1.0)
            work = _solver_work(lambda: force_indentation(sigma, 0.0, pore, h, method=m, tol=tol))
            rows.append({"pore_over_lambda": float(x), "sigma_scaled": sigma, "pore_scaled": pore, "method": m,
                         "points": int(h.size), "time_per_curve_s": dt, "time_per_point_s": dt / h.size,
                         "timings_s": timings,
                         "max_rel_force_error": float(np.nanmax(err)) if np.isfinite(err).any() else None,
                         "all_success": bool(r.all_success), "n_failed": int(np.count_nonzero(~r.success)),
                         "points_by_fast_path": r.methods_used.count(m) if m in ("fast", "branch", "mesh") else None,
                         "max_error_estimate": (float(np.nanmax(r.error_estimate)) if r.error_estimate is not None
                                                and np.isfinite(r.error_estimate).any() else None),
                         "reference_time_s": t_ref, "reference_ok": bool(np.isfinite(fr).all()),
                         "reference_mean_nodes": nodes, "reference_mean_iterations": iters, "work": work})
    for m in methods:
        mine = [r for r in rows if r["method"] == m]
        base = mine[0]["time_per_curve_s"]
        for r in mine:
            r["cost_vs_ratio_1"] = r["time_per_curve_s"] / base
    summary = {}
    for m in methods:
        ts = [r["time_per_curve_s"] for r in rows if r["method"] == m]
        errs = [r["max_rel_force_error"] for r in rows if r["method"] == m]
        summary[m] = {"max_over_min_cost": max(ts) / min(ts), "within_3x": bool(max(ts) / min(ts) <= 3.0),
                      "worst_rel_force_error": max(e for e in errs if e is not None) if any(
                          e is not None for e in errs) else None}
    return {"pore_scaled": pore, "points": int(h.size), "u_range": list(u_range), "tol": tol, "ref_tol": ref_tol, "repeats": repeats,
            "rows": rows, "summary": summary}


def mesh_curve_rows(n_points: int = 100, methods=("mesh", "branch", "collocation"), check_every: int = 10,
                    ref_tol: float = 1e-11, repeats: int = 3, profile_top: int = 14) -> dict:
    """The solver table's 100-point curve (σ̃ = 1, w = 0, R̃_pore = 3, h̃0 in [0.1, 4]) by each of
    ``methods`` in one run: best of ``repeats`` timings (collocation: one), the max relative force error
    on every ``check_every``-th point against collocation at ``ref_tol`` (not timed), the points solved
    by the method itself, the largest per-point error estimate; ratios to "branch" and "collocation"
    measured in this run; the cProfile top entries of one more (untimed) mesh curve."""
    from nanodrum.curve import force_indentation
    from nanodrum.nonlinear import NonlinearProblem

    h = np.linspace(0.1, 4.0, n_points)
    sub = NonlinearProblem(1.0, 0.0, 3.0).curve_h0(h[::check_every], tol=ref_tol)
    fref = np.array([x.f if x.success else np.nan for x in sub])
    rows = []
    for m in methods:
        best, r = math.inf, None
        for _ in range(1 if m == "collocation" else repeats):
            t = time.perf_counter()
            r = force_indentation(1.0, 0.0, 3.0, h, method=m)
            best = min(best, time.perf_counter() - t)
        err = np.abs(r.f[::check_every] / fref - 1.0)
        est = r.error_estimate
        rows.append({"method": f"{m}, one {h.size}-point curve", "name": m, "points": int(h.size),
                     "curve_time_s": best, "time_per_point_s": best / h.size,
                     "max_rel_force_error": float(np.nanmax(err)), "all_success": bool(r.all_success),
                     "points_by_the_method": r.methods_used.count(m) if m != "collocation" else int(h.size),
                     "max_error_estimate": (float(np.nanmax(est)) if est is not None and np.isfinite(est).any()
                                            else None),
                     "newton_iterations": (int(sum(r.info["iterations"])) if m == "mesh" else None)})
    by = {r["name"]: r["curve_time_s"] for r in rows}
    for r in rows:
        r["time_vs_branch"] = r["curve_time_s"] / by["branch"] if "branch" in by else None
        r["time_vs_collocation"] = r["curve_time_s"] / by["collocation"] if "collocation" in by else None
    out = {"case": "σ̃ = 1, w = 0, R̃_pore = 3, h̃0 in [0.1, 4]", "reference": f"collocation tol = {ref_tol:g}",
           "rows": rows}
    if "mesh" in methods:
        pr = cProfile.Profile()
        pr.enable()
        force_indentation(1.0, 0.0, 3.0, h, method="mesh")
        pr.disable()
        out["mesh_profile"] = _profile_tops(pr, profile_top)
    return out


# ------------------------------------------------------------------ synthetic curves (batch, memory)
def noisy_variant(sim: dict, p: SimulationParameters, seed: int) -> dict:
    """The arrays :func:`pipeline.simulate.simulate_curve` returns for ``p`` with ``seed`` instead of
    ``p.seed``, from one noise-free simulation ``sim`` of ``p`` (only the noise depends on the seed):
    thousands of distinct curves without re-solving the theory for each."""
    h = sim["height_m"]
    d = sim["truth"]["deflection_m"]
    noise = sim["truth"]["deflection_noise_m"]
    rng = np.random.default_rng(seed)
    d_meas = d + rng.normal(0.0, noise, h.size)
    V = d_meas / p.sensitivity_m_per_V + p.baseline_offset_V + p.baseline_tilt_V_per_m * h
    return {"height_m": h, "deflection_V": V, "segment": sim["segment"], "time_s": sim["time_s"]}


def write_curve_csv(path, arrays: dict) -> Path:
    """The text file of :func:`pipeline.simulate.write_simulated` (same header and number format)."""
    path = Path(path)
    lines = ["# nanodrum simulated force-distance curve (benchmark)", "height_nm,deflection_V,segment,time_s"]
    lines += [f"{h * 1e9:.6f},{v:.9e},{s},{t:.6f}" for h, v, s, t in
              zip(arrays["height_m"], arrays["deflection_V"], arrays["segment"], arrays["time_s"])]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _reader_config(p: SimulationParameters) -> dict:
    from ..simulate import _reader_config as rc
    return rc(p)


def _param_sets(tensions, **kw):
    return [SimulationParameters(tension_N_per_m=s, **kw) for s in tensions]


def synthetic_force_map(n: int, tensions=(0.5e-3, 1.1e-3, 2e-3, 4e-3), n_points: int = 250, seed: int = 0):
    """A generator of ``n`` distinct simulated curves (pipeline :class:`Curve`), made on demand from one
    noise-free simulation per tension: a force map that is never held in memory."""
    from ..curve import Curve, CurveMetadata

    params = _param_sets(tensions, n_approach=n_points, n_retract=n_points)
    sims = [simulate_curve(p) for p in params]
    for i in range(n):
        k = i % len(params)
        p, sim = params[k], sims[k]
        a = noisy_variant(sim, p, seed + i)
        labels = a["segment"]
        raw = {"height_m": np.asarray(a["height_m"], float).copy(),
               "deflection_V": np.asarray(a["deflection_V"], float),
               "segment_file": (labels != labels[0]).astype(np.int64),
               "time_s": np.asarray(a["time_s"], float).copy()}
        meta = CurveMetadata(source_path=f"<synthetic map>#{i}", curve_index=i,
                             spring_constant_N_per_m=p.spring_constant_N_per_m,
                             sensitivity_m_per_V=p.sensitivity_m_per_V, pore_radius_m=p.pore_radius_m,
                             tip_radius_m=p.tip_radius_m, format="synthetic", height_channel="height_nm",
                             provenance={"spring_constant_N_per_m": "file-config",
                                         "sensitivity_m_per_V": "file-config"},
                             instrument={"signal column": "deflection_V", "signal unit": "V"})
        yield Curve(raw=raw, metadata=meta)


def load_info() -> dict:
    """Load average and CPU count at the time of the call (the machine is shared)."""
    try:
        la = os.getloadavg()
    except OSError:
        la = (math.nan,) * 3
    return {"loadavg_1_5_15": list(la), "cpus": os.cpu_count()}


def _batch_files(folder: Path, n: int, tensions, seed: int):
    """``n`` simulated curve files (one curve each, 2000 points; tensions cycled, noise seed ``seed + i``):
    (folder, {path: true σ}, reader configuration, points per curve)."""
    params = _param_sets(tensions)
    sims = [simulate_curve(p) for p in params]
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    truth = {}
    for i in range(n):
        k = i % len(params)
        path = write_curve_csv(folder / f"c{i:05d}.csv", noisy_variant(sims[k], params[k], seed + i))
        truth[str(path)] = params[k].tension_N_per_m
    return folder, truth, _reader_config(params[0]), int(sims[0]["height_m"].size)


#: stages of one curve in the batch: (label, file suffix, function) -- cumulative times from the profile
BATCH_STAGES = (
    ("read the file", "pipeline/batch.py", "iter_file_curves"),
    ("process the curve", "pipeline/process.py", "process_curve"),
    ("  baseline", "pipeline/baseline.py", "correct_baseline"),
    ("  contact point", "pipeline/contact.py", "find_contact"),
    ("  adhesion events", "pipeline/events.py", "find_events"),
    ("fit σ", "pipeline/fitting/strategies.py", "fit_processed"),
    ("  theory built for a new σ (ScaledTheory)", "pipeline/fitting/models.py", "__init__"),
    ("    linear theory h0_f_of_logc (nodes; also K̃0 since 8021cda)", "nanodrum/linear.py", "h0_f_of_logc"),
    ("write the report line", "pipeline/batch.py", "__call__"),
)


def profile_batch(n: int = 50, tensions=(0.5e-3, 1.1e-3, 2e-3, 4e-3), seed: int = 0, folder=None,
                  top: int = 20) -> dict:
    """cProfile of one batch of ``n`` curve files through :func:`pipeline.batch.stream_batch` in this
    process (the curves and the per-curve fit of :func:`batch_throughput`; empty theory cache): the
    cumulative time of each stage of :data:`BATCH_STAGES` and the top entries by cumulative and own time."""
    from ..batch import FitSpec, stream_batch

    tmp = tempfile.TemporaryDirectory() if folder is None else None
    root = Path(tmp.name if tmp else folder)
    try:
        files, _, cfg, points = _batch_files(root / "curves", n, tensions, seed)
        models._CACHE.clear()
        pr = cProfile.Profile()
        t = time.perf_counter()
        pr.enable()
        s = stream_batch(files, root / "reports.jsonl", text_config=cfg, fit=FitSpec("tension", "linear", KAPPA))
        pr.disable()
        dt = time.perf_counter() - t
    finally:
        if tmp:
            tmp.cleanup()
    st = pstats.Stats(pr)
    stages = []
    for label, suffix, name in BATCH_STAGES:
        hits = [(nc, ct) for (fn, _, fname), (_, nc, _, ct, _) in st.stats.items()
                if fname == name and fn.endswith(suffix)]
        cum = sum(ct for _, ct in hits)
        stages.append({"stage": label, "function": f"{suffix}:{name}", "calls": sum(nc for nc, _ in hits),
                       "cumulative_s": cum, "per_curve_s": cum / max(n, 1), "fraction": cum / dt if dt > 0 else None})
    return {"n": n, "points_per_curve": points, "seconds_profiled": dt, "by_status": s.by_status,
            "stages": stages, **_profile_tops(pr, top)}


def batch_throughput(n: int = 1000, workers=(1, 2), tensions=(0.5e-3, 1.1e-3, 2e-3, 4e-3), seed: int = 0,
                     folder=None, profile_n: int | None = 50) -> dict:
    """Curves per second of a batch of ``n`` simulated curve files (one curve each, 2000 points):
    read + process + a linear-theory σ fit (κ = 1e-19 J fixed) per curve, streamed to a JSON Lines file.

    ``workers``: 1 runs in this process; k > 1 uses a ``ProcessPoolExecutor(k)``
    (pool start-up included in the time); the CPU time of each run (this process and the pool's worker
    processes) is recorded beside the wall time, since the machine is shared.  The theory cache is cleared before
    each run.  Checks: the reports of all runs are identical (timings removed),
    and the fitted σ against the truth.  ``profile_n``: after the timed runs, an
    untimed :func:`profile_batch` of that many curves (at most ``n``; None: none)
    says where the time goes.
    """
    import concurrent.futures as cf

    from ..batch import FitSpec, stream_batch

    own = folder is None
    tmp = tempfile.TemporaryDirectory() if own else None
    root = Path(tmp.name if own else folder)
    try:
        t = time.perf_counter()
        files, truth, cfg, points = _batch_files(root / "curves", n, tensions, seed)
        t_write = time.perf_counter() - t
        fit = FitSpec("tension", "linear", KAPPA)
        runs, reports = [], {}
        import resource

        def cpu_now():
            ch = resource.getrusage(resource.RUSAGE_CHILDREN)
            return time.process_time() + ch.ru_utime + ch.ru_stime

        for w in workers:
            models._CACHE.clear()
            sink = root / f"reports_{w}.jsonl"
            load_before = load_info()
            cpu0 = cpu_now()
            if w == 1:
                s = stream_batch(files, sink, text_config=cfg, fit=fit)
            else:
                t = time.perf_counter()
                with cf.ProcessPoolExecutor(max_workers=w) as ex:
                    s = stream_batch(files, sink, text_config=cfg, fit=fit, executor=ex)
                s.elapsed_s = time.perf_counter() - t
            cpu = cpu_now() - cpu0  # this process + its reaped children (the pool's workers)
            reports[w] = _strip_times(sink)
            runs.append({"workers": w, "curves": s.n_reports, "seconds": s.elapsed_s, "cpu_seconds": cpu,
                         "cpu_ms_per_curve": 1e3 * cpu / max(s.n_reports, 1),
                         "curves_per_s": s.n_reports / s.elapsed_s, "by_status": s.by_status,
                         "fit_by_status": s.fit_by_status, "meets_60s_target_scaled_to_1000": bool(
                             s.elapsed_s * 1000.0 / max(n, 1) < 60.0), "load_before": load_before,
                         "load_after": load_info()})
        first = reports[workers[0]]
        identical = all(reports[w] == first for w in workers)
        rel = []
        for line in first:
            f = (line.get("result") or {}).get("fit") or {}
            if f.get("tension_N_per_m") is not None:
                rel.append(f["tension_N_per_m"] / truth[line["source_path"]] - 1.0)
        base = runs[0]["seconds"]
        for r in runs:
            r["speedup_vs_1"] = base / r["seconds"]
        out = {"n": n, "points_per_curve": points, "tensions_N_per_m": list(tensions),
                "fit": dataclasses.asdict(fit), "write_seconds_untimed": t_write, "runs": runs,
                "reports_identical_across_workers": identical,
                "sigma_rel_error_vs_truth": {"n": len(rel), "median": float(np.median(rel)) if rel else None,
                                             "p90_abs": float(np.percentile(np.abs(rel), 90)) if rel else None}}
        if profile_n:
            out["profile"] = profile_batch(min(int(profile_n), n), tensions, seed, folder=root / "profiled")
        return out
    finally:
        if own:
            tmp.cleanup()


def _strip_times(sink) -> list:
    out = []
    with open(sink, encoding="utf-8") as fh:
        for line in fh:
            d = json.loads(line)
            f = (d.get("result") or {}).get("fit")
            if f:
                f.pop("elapsed_s", None)
            out.append(d)
    return out


# ------------------------------------------------------------------ memory against N
def _current_rss_MB() -> float | None:
    """Resident set size now (Linux /proc), MB."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _memory_child(n: int, fit: str = "slope", n_points: int = 250, contact_method: str = "piecewise",
                  held: bool = False) -> dict:
    """In a fresh process: stream ``n`` synthetic curves (process + fit + JSON line written, curve dropped)
    and report the RSS after the first 50 curves and at the end, and the peak RSS.

    ``held=True``: the contrast — all curves are generated into a list first (as
    :func:`pipeline.reading.read_curves` does for a force map), then processed."""
    import resource

    from ..batch import FitSpec, stream_curves
    from ..process import ProcessOptions

    spec = FitSpec("slope") if fit == "slope" else FitSpec("tension", fit, KAPPA)
    opt = ProcessOptions(contact_method=contact_method)
    peak = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: kB -> MB
    warm = {}

    def sink_factory(fh):
        count = [0]

        def sink(rep):
            fh.write(json.dumps(rep.to_dict(), default=str) + "\n")
            count[0] += 1
            if count[0] == 50:
                warm["peak"], warm["now"] = peak(), _current_rss_MB()
        return sink

    with tempfile.TemporaryDirectory() as tmp:
        with open(Path(tmp) / "reports.jsonl", "w", encoding="utf-8") as fh:
            t = time.perf_counter()
            curves = synthetic_force_map(n, n_points=n_points)
            if held:
                curves = list(curves)
            s = stream_curves(curves, sink_factory(fh), opt, spec)
            dt = time.perf_counter() - t
            end_now = _current_rss_MB()
        size = (Path(tmp) / "reports.jsonl").stat().st_size
    return {"n": n, "fit": fit, "points_per_curve": 2 * n_points, "contact_method": contact_method,
            "mode": "held in a list" if held else "streamed",
            "rss_after_50_MB": warm.get("now"), "peak_rss_after_50_MB": warm.get("peak"), "rss_end_MB": end_now,
            "peak_rss_MB": peak(), "seconds": dt, "by_status": s.by_status, "fit_by_status": s.fit_by_status,
            "jsonl_bytes": size}


def memory_vs_n(ns=(1000, 10000), fit: str = "slope", n_points: int = 250, contact_method: str = "piecewise",
                held_contrast: bool = True) -> dict:
    """Peak RSS of a streamed synthetic force map for each N (one fresh Python process per N); with
    ``held_contrast`` also the largest N with every curve held in a list first (what streaming avoids)."""
    rows = []
    runs = [(n, False) for n in ns] + ([(max(ns), True)] if held_contrast else [])
    for n, held in runs:
        code = ("import json,sys; from pipeline.fitting.bench import _memory_child; "
                f"print('RESULT'+json.dumps(_memory_child({int(n)}, {fit!r}, {int(n_points)}, {contact_method!r}, "
                f"{held!r})))")
        cp = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
        line = [x for x in cp.stdout.splitlines() if x.startswith("RESULT")]
        if cp.returncode != 0 or not line:
            rows.append({"n": n, "mode": "held in a list" if held else "streamed",
                         "error": (cp.stderr or cp.stdout)[-2000:]})
            continue
        rows.append(json.loads(line[-1][len("RESULT"):]))
    ok = [r for r in rows if "peak_rss_MB" in r and r["mode"] == "streamed"]
    growth = (ok[-1]["peak_rss_MB"] - ok[0]["peak_rss_MB"]) if len(ok) >= 2 else None
    return {"rows": rows, "peak_rss_growth_MB": growth}
