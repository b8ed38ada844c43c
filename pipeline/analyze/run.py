"""Orchestration of ``nanodrum analyze``: load -> preprocess -> fit, in parallel, deterministic.

Scope: from a :class:`pipeline.analyze.config.ResolvedConfig` build one task
per input file (read every curve of it and run the Pipeline I stages, then take
the fit data), run the tasks on a process pool over the machine's cores
(:class:`concurrent.futures.ProcessPoolExecutor`; results are placed by task
index, so the order and the numbers do not depend on the number of workers),
then one task per fit (per curve for the single-curve strategies, one global
fit for ``multi_pore`` and for ``adhesive_tip`` with ``adhesive_fit: joint`` —
the default, since all curves then enter one likelihood with σ, w (and κ)
shared; ``per_curve`` fits each adhesive curve alone and combines σ, w by an
inverse-variance weighted mean, to look at curve-to-curve scatter).  When there is only one fit (the joint adhesive
fit), it runs in this process and its start search's rows use the run's workers (the same numbers as with one:
:func:`pipeline.fitting.adhesive.start_search`).  A file, curve or fit that fails is recorded with its
reason (exception type and message) and the run goes on.  Input files are only
read.

A progress bar over curves and fits is drawn on stderr (when it is a terminal,
or with ``run.progress: true``).
"""

from __future__ import annotations

import math
import os
import signal
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field

import numpy as np

__all__ = ["AnalysisResult", "run_analysis", "curve_tasks", "Progress", "FIT_OK_STATUSES"]

#: fit statuses that count as a usable result (others make the exit code 1)
FIT_OK_STATUSES = ("ok", "degenerate")
_FREE = {"tension": ("tension",), "kappa": ("kappa",), "both": ("tension", "kappa"), "slope": (),
         "multi_pore": ("tension", "kappa")}


# --- progress ----------------------------------------------------------------------------------------------

class Progress:
    """A one-line text progress bar on stderr (``enabled=False``: silent)."""

    def __init__(self, total: int, label: str, enabled: bool, stream=None):
        self.total, self.label, self.enabled, self.n = max(int(total), 0), label, enabled, 0
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self._draw()

    def _draw(self, final=False):
        if not self.enabled:
            return
        width = 30
        frac = self.n / self.total if self.total else 1.0
        bar = "#" * int(round(width * frac)) + "." * (width - int(round(width * frac)))
        el = time.perf_counter() - self.t0
        self.stream.write(f"\r{self.label:<8} [{bar}] {self.n}/{self.total} {el:6.1f} s" + ("\n" if final else ""))
        self.stream.flush()

    def update(self, k: int = 1):
        self.n += k
        self._draw()

    def close(self):
        self._draw(final=True)


# --- workers (module level: picklable) --------------------------------------------------------------------

def _worker_init():
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is handled by the parent, which stops the pool


def _finite(x):
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def process_file_task(task: dict) -> list[dict]:
    """Read one file and process its curves; one outcome dict per curve (or one for an unreadable file)."""
    from ..process import ProcessOptions, process_curve
    from ..reading import read_curves
    from ..fitting.data import NoContactError, fit_data_from_processed

    pre = task["preprocessing"]
    base = {"group": task["group"], "file": task["file"], "curve_index": None, "status": "error",
            "error_type": "", "message": "", "contact_height_m": None, "contact_uncertainty_m": None,
            "pull_off_force_N": None, "noise_N": None, "n_snap_off_events": None, "max_indentation_m": None,
            "n_fit_points": 0, "n_contact_points": 0, "used": False, "reason": "", "fit_data": None, "plot": None,
            "baseline_status": "", "baseline_message": ""}
    overrides = {k: v for k, v in task["calibration"].items() if k in ("spring_constant_N_per_m",
                                                                      "sensitivity_m_per_V") and v is not None}
    try:
        curves = read_curves(task["path"], overrides or None, task["reader"])
    except Exception as exc:  # recorded, the run goes on
        return [{**base, "error_type": type(exc).__name__, "message": _oneline(exc),
                 "reason": f"file not read: {type(exc).__name__}"}]
    opt = ProcessOptions(overrides=overrides, contact_method=pre["contact_method"], k_sigma=pre["k_sigma"],
                         min_points=pre["min_points"], correct_drag=pre["correct_drag"],
                         event_window_points=pre["event_window_points"], dwell_tolerance_m=pre["dwell_tolerance_m"])
    out = []
    for c in curves:
        row = dict(base, curve_index=c.metadata.curve_index, adhesive_data=None)
        try:
            pc = process_curve(c, opt)
        except Exception as exc:  # recorded, the run goes on
            row.update(error_type=type(exc).__name__, message=_oneline(exc),
                       reason=f"processing failed: {type(exc).__name__}")
            out.append(row)
            continue
        con, ev, bl = pc.contact, pc.events, pc.baseline
        row.update(status="ok" if con.ok else con.status, message=con.message or "",
                   contact_height_m=_finite(con.height_m) if con.ok else None,
                   contact_uncertainty_m=_finite(con.uncertainty_m) if con.ok else None,
                   pull_off_force_N=_finite(ev.pull_off_force_N), noise_N=_finite(bl.noise_N),
                   n_snap_off_events=len(ev.snap_off), plot=_plot_arrays(pc),
                   # the baseline's own verdict on its region ("warning": structure, a capped gap, no clear contact
                   # side; pipeline/baseline.py), so that a user sees it beside the curve
                   baseline_status=bl.status or "", baseline_message=bl.message or "")
        if "indentation_m" in pc.curve.derived:
            row["max_indentation_m"] = _finite(np.nanmax(pc.curve.derived["indentation_m"]))
        if task.get("adhesive"):
            _add_adhesive_data(row, pc, task, c)
        try:
            d = fit_data_from_processed(pc, tip_radius_m=task["tip_radius_m"], pore_radius_m=task["pore_radius_m"],
                                        max_indentation_m=pre["max_indentation_m"], pre_contact_m=pre["pre_contact_m"],
                                        curve_id=f"{task['file']}#{c.metadata.curve_index}")
        except NoContactError as exc:
            if row["adhesive_data"] is not None:  # repulsive-curve contact failed, the adhesive data exist
                row.update(used=True, reason="used (adhesive-tip data; the repulsive contact point failed: "
                                             f"{_oneline(exc)})")
            else:
                row.update(reason=f"rejected: no contact ({_oneline(exc)})")
            out.append(row)
            continue
        except Exception as exc:  # recorded
            row.update(status="error", error_type=type(exc).__name__, message=_oneline(exc),
                       reason=f"fit data failed: {type(exc).__name__}")
            out.append(row)
            continue
        nc = int(np.count_nonzero(d.indentation_m > 0))
        row.update(n_fit_points=d.n_points, n_contact_points=nc, fit_data=d)
        if nc < 3 or d.n_points < 5:
            row.update(reason=f"rejected: only {nc} contact points in the fit window")
        else:
            row.update(used=True, reason="used")
        out.append(row)
    return out


def _add_adhesive_data(row, pc, task, c):
    """Approach + retraction data for the adhesive-tip fit (recorded reason when they cannot be built)."""
    from ..fitting.adhesive import adhesive_data_from_processed
    try:
        row["adhesive_data"] = adhesive_data_from_processed(
            pc, tip_radius_m=task["tip_radius_m"], pore_radius_m=task["pore_radius_m"],
            pre_contact_m=task["preprocessing"]["pre_contact_m"], curve_id=f"{task['file']}#{c.metadata.curve_index}")
        row["adhesive_reason"] = "adhesive-tip data built"
    except Exception as exc:  # recorded
        row["adhesive_reason"] = f"no adhesive-tip data: {type(exc).__name__}: {_oneline(exc)}"


def _oneline(exc) -> str:
    return " ".join(str(exc).split())


def _plot_arrays(pc) -> dict:
    """Downsampled arrays for the curve figure (raw and corrected force against piezo height)."""
    from ..segments import segment_mask
    c = pc.curve
    h = np.asarray(c["height_m"], float)
    raw = np.asarray(c["force_N"] if "force_N" in c else c[c.signal_column], float)
    cor = np.asarray(c["force_corrected_N"], float) if "force_corrected_N" in c else raw
    app = np.asarray(segment_mask(c, "approach"), bool)
    step = max(1, h.size // 1500)
    ev = []
    for kind, lst in (("snap_off", pc.events.snap_off), ("snap_on", pc.events.snap_on)):
        for e in lst:
            e = e if isinstance(e, dict) else e.to_dict()
            ev.append({"kind": kind, "height_m": _finite(e.get("height_m")), "force_N": _finite(e.get("force_N"))})
    return {"height_m": h[::step], "raw_force_N": raw[::step], "corrected_force_N": cor[::step],
            "approach": app[::step], "raw_is_force": "force_N" in c, "events": ev,
            "pull_off_height_m": _finite(pc.events.pull_off_height_m),
            "pull_off_force_N": _finite(pc.events.pull_off_force_N)}


def fit_task(task: dict) -> dict:
    """Run one fit; returns {'record': FitRecord.to_dict(), 'model': per-curve arrays, 'elapsed_s': ...}."""
    import time as _t
    from ..fitting.records import FitRecord
    t0 = _t.perf_counter()
    spec, datas = task["spec"], task["datas"]
    model = None
    try:
        rec = _fit(spec, datas, task["uncertainty"], task.get("search_workers", 1))
    except Exception as exc:  # recorded, the run goes on
        rec = FitRecord(strategy=spec["strategy"], model=spec["model"], status="failed", n_curves=len(datas),
                        curve_ids=[d.curve_id for d in datas], message=f"fit raised {type(exc).__name__}: "
                                                                        f"{_oneline(exc)}")
    else:
        try:  # the figure's model arrays; a failure here must not replace the fit record
            model = _model_arrays(rec, datas)
        except Exception as exc:
            rec.message += f"; model curve for the figure not computed ({type(exc).__name__}: {_oneline(exc)})"
    el = _t.perf_counter() - t0
    d = rec.to_dict()
    d["elapsed_s"] = None   # timings live in provenance.json, so that results.json is reproducible
    return {"record": d, "model": model, "elapsed_s": el}


def _fit(spec, datas, unc, search_workers: int = 1):
    from ..fitting.selection import choose_model
    from ..fitting.strategies import fit_curves
    from ..fitting.uncertainty import systematic_mc

    s = spec["strategy"]
    if s == "adhesive_tip":
        from ..fitting.adhesive import fit_adhesive_joint
        kappa_free = spec["bending_rigidity_J"] is None
        joint = spec["adhesive_fit"] == "joint"
        # per_curve: the joint fit of one curve is the single-curve fit (tests/fitting/test_adhesive_multi.py)
        rec = fit_adhesive_joint(datas, bending_rigidity_J=spec["bending_rigidity_J"] if not kappa_free
                                 else (spec["start_bending_rigidity_J"] or 20 * 4.11e-21),
                                 tension_N_per_m=spec["start_tension_N_per_m"],
                                 adhesion_J_per_m2=spec["start_adhesion_J_per_m2"],
                                 free=("tension", "kappa", "adhesion") if kappa_free else ("tension", "adhesion"),
                                 strategy="adhesive_tip:joint" if joint else "single:adhesive_tip",
                                 adhesion=spec["adhesion"], fit_force_offset=spec["fit_force_offset"],
                                 workers=search_workers)
        if spec["systematic_draws"] > 0:
            _adhesive_systematic_mc(rec, spec, datas, unc, free=("tension", "kappa", "adhesion") if kappa_free
                                    else ("tension", "adhesion"))
        return rec
    free = _FREE[s]
    label = "multi_pore" if s == "multi_pore" else f"single:{s}"
    kw = dict(tension_N_per_m=spec["tension_N_per_m"], bending_rigidity_J=spec["bending_rigidity_J"],
              fit_force_offset=spec["fit_force_offset"])
    if s == "slope":
        rec = fit_curves(datas, "slope", (), strategy=label, fit_force_offset=spec["fit_force_offset"])
    elif spec["model"] == "auto":
        rec = choose_model(datas, free, nonlinear=spec["nonlinear_method"], strategy=label,
                           profile=spec["intervals"], **kw)
    else:
        theory = "linear" if spec["model"] == "linear" else spec["nonlinear_method"]
        rec = fit_curves(datas, theory, free, strategy=label, profile=spec["intervals"], **kw)
    if spec["systematic_draws"] > 0 and rec.status in FIT_OK_STATUSES:
        theory = rec.model
        systematic_mc(lambda ds, **k: fit_curves(ds, theory, free, strategy=label, profile="never", **kw),
                      datas, n_draws=spec["systematic_draws"], seed=spec["seed"],
                      spring_constant_rel=unc["spring_constant_rel"], tip_radius_rel=unc["tip_radius_rel"],
                      pore_radius_rel=unc["pore_radius_rel"], record=rec)
    elif spec["systematic_draws"] > 0:
        _note(rec, f"systematic Monte Carlo not run: the nominal fit's status is {rec.status}")
    return rec


def _note(rec, text):
    rec.message = (rec.message + "; " if rec.message and rec.message != "ok" else "") + text


def _adhesive_systematic_mc(rec, spec, datas, unc, free):
    """Systematic Monte Carlo of an adhesive-tip fit (:func:`pipeline.fitting.uncertainty.systematic_mc`):
    every draw is refitted from the nominal fit's σ, κ, w (no start search; each curve's contact height
    profiled at those values), with the same free parameters and the adhesion choice fixed to the nominal
    fit's (``adhesion: auto`` is not decided again per draw: the spread is that of the chosen model)."""
    from ..fitting.adhesive import fit_adhesive_joint
    from ..fitting.uncertainty import systematic_mc
    if rec.status not in FIT_OK_STATUSES:
        _note(rec, f"systematic Monte Carlo not run: the nominal fit's status is {rec.status}")
        return
    include = bool(rec.model_selection.get("include", not rec.adhesion_J_per_m2_fixed))
    start = dict(bending_rigidity_J=rec.bending_rigidity_J, tension_N_per_m=rec.tension_N_per_m,
                 adhesion_J_per_m2=rec.adhesion_J_per_m2 if include else 0.0)

    def refit(ds):
        return fit_adhesive_joint(ds, **start, free=free, strategy=rec.strategy, search=False,
                                  adhesion="fit" if include else "none", fit_force_offset=spec["fit_force_offset"])
    systematic_mc(refit, datas, n_draws=spec["systematic_draws"], seed=spec["seed"],
                  spring_constant_rel=unc["spring_constant_rel"], tip_radius_rel=unc["tip_radius_rel"],
                  pore_radius_rel=unc["pore_radius_rel"], record=rec)
    mc = rec.settings["systematic_mc"]
    mc["refit"] = {"start": start, "free": list(free), "adhesion": "fit" if include else "none", "search": False}


def _model_arrays(rec, datas) -> list[dict] | None:
    """The fitted model on each curve's points (same theory, grid and abscissa as the fit), for the
    figures; residuals in units of the noise the fit weighted with."""
    from ..fitting.models import (NONLINEAR_THEORIES, force_slope_at_push_N, force_slope_N,
                                  force_theory_at_push_N, force_theory_N)
    from ..fitting.strategies import grid_top_m
    if rec.status in ("failed", "no_contact"):
        return None
    if rec.model == "nonlinear-origin-branch":
        return _adhesive_model_arrays(rec, datas)
    push = rec.settings.get("abscissa", "indentation") == "push"
    out = []
    for d in datas:
        nu = rec.nuisance.get(d.curve_id, {})
        off = nu.get("contact_offset_m") or 0.0
        f0 = nu.get("force_offset_N") or 0.0
        x = d.indentation_m
        kc = d.spring_constant_N_per_m or 0.0
        u = d.piezo_push_m if push else x
        # the fit's own grid top (tight, or loose after a refit: settings["grid_top"])
        hm = grid_top_m(d, push, loose=str(rec.settings.get("grid_top", "")).startswith("loose")) \
            if rec.model in NONLINEAR_THEORIES else None
        if rec.model == "slope":
            m = (force_slope_at_push_N(u, rec.apparent_spring_constant_N_per_m, kc, off, f0) if push
                 else force_slope_N(x, rec.apparent_spring_constant_N_per_m, off, f0))
        elif push:
            m = force_theory_at_push_N(u, rec.tension_N_per_m, rec.bending_rigidity_J, d.tip_radius_m,
                                       d.pore_radius_m, kc, off, f0, theory=rec.model, h_max_m=hm,
                                       n_grid=rec.settings.get("n_grid", 12))
        else:
            m = force_theory_N(x, rec.tension_N_per_m, rec.bending_rigidity_J, d.tip_radius_m, d.pore_radius_m,
                               off, f0, theory=rec.model, h_max_m=hm, n_grid=rec.settings.get("n_grid", 12))
        # the baseline-error nuisances (see pipeline.fitting.strategies.FitContext.tilt_force)
        lever = d.piezo_push_m if kc else x
        m = m + (nu.get("baseline_offset_N") or 0.0) - (nu.get("baseline_tilt_N_per_m") or 0.0) * lever
        h0 = x + off
        if push:  # the fit weights with the plain noise (the push carries none)
            sig = np.full(x.size, d.noise_N)
        else:     # effective variance of the indentation fit
            K = nu.get("apparent_spring_constant_N_per_m") or rec.apparent_spring_constant_N_per_m or 0.0
            sig = d.noise_N * (1.0 + np.where(h0 > 0, K / kc if kc else 0.0, 0.0))
        out.append({"curve_id": d.curve_id, "h0_m": h0, "force_N": d.force_N, "model_N": m,
                    "residual_sigma": (d.force_N - m) / sig, "pore_radius_m": d.pore_radius_m,
                    "tip_radius_m": d.tip_radius_m})
    return out


def _adhesive_model_arrays(rec, datas) -> list[dict]:
    """Data and fitted path model against piezo height, approach and retraction (adhesive tip), for every
    curve of the fit (one branch per geometry at the result, as in the fit)."""
    from ..fitting.adhesive import JointAdhesiveModel
    hcs = [rec.nuisance[d.curve_id]["contact_height_m"] for d in datas]
    outs = JointAdhesiveModel(datas).forces(rec.tension_N_per_m, rec.bending_rigidity_J, rec.adhesion_J_per_m2, hcs)
    res = []
    for d, hc, (Fa, Fr, _) in zip(datas, hcs, outs):
        f0 = rec.nuisance[d.curve_id].get("force_offset_N") or 0.0
        Fa, Fr = Fa + f0, Fr + f0
        res.append({"kind": "adhesive", "curve_id": d.curve_id, "contact_height_m": hc,
                    "height_approach_m": d.height_approach_m, "force_approach_N": d.force_approach_N,
                    "model_approach_N": Fa, "height_retract_m": d.height_retract_m,
                    "force_retract_N": d.force_retract_N, "model_retract_N": Fr, "noise_N": d.noise_N,
                    "pore_radius_m": d.pore_radius_m, "tip_radius_m": d.tip_radius_m,
                    "pull_off_force_N": _finite(d.pull_off_force_N), "model_pull_off_force_N": float(min(Fr.min(), 0.0))})
    return res


# --- orchestration -----------------------------------------------------------------------------------------

@dataclass
class AnalysisResult:
    curves: list            # one outcome dict per curve (config order, then curve index)
    fits: list              # one dict per fit: spec name, kind ('curve'/'global'/'combined'), record, model
    timings: dict = field(default_factory=dict)
    workers: int = 1

    @property
    def n_failed_curves(self) -> int:
        return sum(1 for c in self.curves if c["status"] == "error")

    @property
    def n_failed_fits(self) -> int:
        return sum(1 for f in self.fits if f["kind"] != "combined" and f["record"]["status"] not in FIT_OK_STATUSES)

    @property
    def exit_code(self) -> int:
        return 0 if self.n_failed_curves == 0 and self.n_failed_fits == 0 else 1


def curve_tasks(cfg) -> list[dict]:
    """One task per (group, file), in config order."""
    tasks = []
    d = cfg.data
    for g in d["inputs"]:
        seen = set()
        for entry in g["files"]:
            for rel in entry["paths"]:
                if rel in seen:
                    continue
                seen.add(rel)
                tasks.append({"group": g["name"], "file": rel, "path": str(cfg.abspath(rel)),
                              "adhesive": any(f["strategy"] == "adhesive_tip" and g["name"] in f["groups"]
                                              for f in d["fits"]),
                              "reader": g["reader"], "calibration": g["calibration"],
                              "pore_radius_m": g["pore_radius_m"], "tip_radius_m": g["tip_radius_m"],
                              "preprocessing": d["preprocessing"]})
    return tasks


def _n_workers(cfg, n_tasks: int, workers=None) -> int:
    w = workers if workers is not None else cfg.data["run"]["workers"]
    if w == "auto":
        w = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(int(w), max(n_tasks, 1)))


def _map(fn, tasks, n_workers, progress: Progress, weight=lambda r: 1):
    """Results of ``fn`` over ``tasks`` in task order; on a pool."""
    results = [None] * len(tasks)
    if n_workers <= 1 or len(tasks) <= 1:
        for i, t in enumerate(tasks):
            results[i] = fn(t)
            progress.update(weight(results[i]))
        return results
    import multiprocessing as mp
    import threading
    methods = mp.get_all_start_methods()
    # fork on Linux: workers start at once (no re-import) and are all launched at the first submit, before
    # the executor's manager thread exists; elsewhere forkserver/spawn
    method = "fork" if sys.platform.startswith("linux") and "fork" in methods else \
        ("forkserver" if "forkserver" in methods else "spawn")
    ctx = mp.get_context(method)
    main_thread = threading.current_thread() is threading.main_thread()
    ex = ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx, initializer=_worker_init)
    try:
        # the workers inherit an ignored SIGINT (Ctrl-C reaches the whole process group; the parent handles it)
        old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main_thread and method == "fork" else None
        try:
            futs = {ex.submit(fn, t): i for i, t in enumerate(tasks)}
        finally:
            if old is not None:
                signal.signal(signal.SIGINT, old)
        for fut in as_completed(futs):
            i = futs[fut]
            try:
                results[i] = fut.result()
            except BrokenProcessPool as exc:
                results[i] = exc
            progress.update(weight(results[i]) if not isinstance(results[i], BaseException) else 1)
    except BaseException:
        # Ctrl-C or another interruption: stop the workers we started, then re-raise.  A worker terminated while
        # writing its result leaves a partial message in the result pipe, and the executor's manager thread then
        # blocks in recv() for ever (the interpreter hangs at exit joining it).  Once the workers are gone, closing
        # the parent's copy of the pipe's write end leaves no writer: recv() sees end-of-file, the manager thread
        # takes the pool as broken and exits.
        procs = list(getattr(ex, "_processes", {}).values())
        for p in procs:
            p.terminate()
        for p in procs:
            p.join(timeout=5.0)
        writer = getattr(getattr(ex, "_result_queue", None), "_writer", None)
        if writer is not None and all(not p.is_alive() for p in procs):
            try:
                writer.close()
            except OSError:
                pass
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    ex.shutdown(wait=True)
    return results


def _progress_enabled(cfg, progress):
    p = cfg.data["run"]["progress"] if progress is None else progress
    return sys.stderr.isatty() if p == "auto" else bool(p)


def run_analysis(cfg, workers=None, progress=None, log=None) -> AnalysisResult:
    """Process all curves and run all fits of ``cfg`` (see the module docstring)."""
    log = log or (lambda msg: print(msg, file=sys.stderr))
    show = _progress_enabled(cfg, progress)
    tasks = curve_tasks(cfg)
    nw = _n_workers(cfg, len(tasks), workers)
    t0 = time.perf_counter()
    log(f"nanodrum analyze: {len(tasks)} file(s) in {len(cfg.data['inputs'])} group(s), {nw} worker(s)")
    bar = Progress(len(tasks), "curves", show)
    raw = _map(process_file_task, tasks, nw, bar)
    bar.close()
    curves = []
    for t, r in zip(tasks, raw):
        if isinstance(r, BaseException):
            r = [{"group": t["group"], "file": t["file"], "curve_index": None, "status": "error",
                  "error_type": type(r).__name__, "message": _oneline(r), "used": False,
                  "reason": "worker process failed", "fit_data": None, "plot": None}]
        curves.extend(r)
    t_proc = time.perf_counter() - t0

    # fit tasks
    groups = {g["name"]: g for g in cfg.data["inputs"]}
    ftasks, meta = [], []
    for spec in cfg.data["fits"]:
        used = [c for c in curves if c["group"] in spec["groups"] and c["used"]]
        gs = [groups[n] for n in spec["groups"]]
        unc = {"spring_constant_rel": max(g["calibration"]["spring_constant_rel_uncertainty"] for g in gs),
               "tip_radius_rel": max(g["tip_radius_rel_uncertainty"] for g in gs),
               "pore_radius_rel": max(g["pore_radius_rel_uncertainty"] for g in gs)}
        if spec["strategy"] == "adhesive_tip" and spec["adhesive_fit"] == "joint":
            ads = [c for c in curves if c["group"] in spec["groups"] and c.get("adhesive_data") is not None]
            ftasks.append({"spec": spec, "datas": [c["adhesive_data"] for c in ads], "uncertainty": unc})
            meta.append({"fit": spec["name"], "kind": "global", "strategy": spec["strategy"],
                         "groups": list(spec["groups"]), "n_used": len(ads),
                         "curves": [f"{c['file']}#{c['curve_index']}" for c in ads]})
            continue
        if spec["strategy"] == "adhesive_tip":
            for c in curves:
                if c["group"] in spec["groups"] and c.get("adhesive_data") is not None:
                    ftasks.append({"spec": spec, "datas": [c["adhesive_data"]], "uncertainty": unc})
                    meta.append({"fit": spec["name"], "kind": "curve", "strategy": spec["strategy"],
                                 "groups": [c["group"]], "curve": f"{c['file']}#{c['curve_index']}"})
            continue
        used = [c for c in used if c.get("fit_data") is not None]
        if spec["strategy"] == "multi_pore":
            ftasks.append({"spec": spec, "datas": [c["fit_data"] for c in used], "uncertainty": unc})
            meta.append({"fit": spec["name"], "kind": "global", "strategy": spec["strategy"],
                         "groups": list(spec["groups"]), "n_used": len(used)})
        else:
            for c in used:
                ftasks.append({"spec": spec, "datas": [c["fit_data"]], "uncertainty": unc})
                meta.append({"fit": spec["name"], "kind": "curve", "strategy": spec["strategy"],
                             "groups": [c["group"]], "curve": f"{c['file']}#{c['curve_index']}"})
    empty = []
    for spec in cfg.data["fits"]:
        if not any(m["fit"] == spec["name"] for m in meta) or \
                (_is_global(spec) and not any(t["datas"] for t in ftasks
                                                              if t["spec"]["name"] == spec["name"])):
            empty.append(spec["name"])
    keep = [i for i, t in enumerate(ftasks) if t["datas"]]
    ftasks, meta = [ftasks[i] for i in keep], [meta[i] for i in keep]
    t1 = time.perf_counter()
    nwf = _n_workers(cfg, len(ftasks), workers)
    if len(ftasks) == 1:  # one fit runs in this process: an adhesive fit's start search may use the run's workers
        ftasks[0]["search_workers"] = _n_workers(cfg, 1 << 20, workers)
    log(f"nanodrum analyze: {sum(c['used'] for c in curves)} of {len(curves)} curve(s) used; "
        f"{len(ftasks)} fit(s), {nwf} worker(s)")
    bar = Progress(len(ftasks), "fits", show)
    fres = _map(fit_task, ftasks, nwf, bar)
    bar.close()
    fits, fit_times = [], []
    for m, t, r in zip(meta, ftasks, fres):
        if isinstance(r, BaseException):
            from ..fitting.records import FitRecord
            rec = FitRecord(strategy=m["strategy"], model=t["spec"]["model"], status="failed",
                            message=f"worker process failed: {_oneline(r)}").to_dict()
            r = {"record": rec, "model": None, "elapsed_s": None}
        fits.append({**m, "record": r["record"], "model": r["model"]})
        fit_times.append({"fit": m["fit"], "curve": m.get("curve"), "elapsed_s": r["elapsed_s"]})
    for name in empty:
        from ..fitting.records import FitRecord
        spec = next(s for s in cfg.data["fits"] if s["name"] == name)
        rec = FitRecord(strategy=spec["strategy"], model=spec["model"], status="no_contact",
                        message="no usable curve in the groups " + ", ".join(spec["groups"])).to_dict()
        fits.append({"fit": name, "kind": "global", "strategy": spec["strategy"], "groups": spec["groups"],
                     "record": rec, "model": None})
    fits.extend(combine_single(cfg, fits))
    t_fit = time.perf_counter() - t1
    return AnalysisResult(curves, fits, {"processing_s": t_proc, "fitting_s": t_fit, "fits": fit_times}, max(nw, nwf))


def _is_global(spec) -> bool:
    """One fit of all the spec's curves (multi_pore; adhesive_tip with adhesive_fit: joint)."""
    return spec["strategy"] == "multi_pore" or (spec["strategy"] == "adhesive_tip"
                                                and spec.get("adhesive_fit", "joint") == "joint")


_QUANTITY = {"tension": ["tension_N_per_m"], "kappa": ["bending_rigidity_J"],
             "both": ["tension_N_per_m", "bending_rigidity_J"], "slope": ["apparent_spring_constant_N_per_m"],
             "adhesive_tip": ["tension_N_per_m", "adhesion_J_per_m2"]}


def combine_single(cfg, fits) -> list[dict]:
    """Inverse-variance weighted mean of each per-curve fit's quantity (one 'combined' entry per fit spec).

    The standard error is 1/sqrt(sum w), multiplied by sqrt(chi2/dof) of the
    curves' scatter about the mean when that is above one (curves that scatter
    more than their error bars say); ``n`` counts the curves with a usable fit.
    """
    out = []
    for spec in cfg.data["fits"]:
        if _is_global(spec):
            continue
        per = [f for f in fits if f["fit"] == spec["name"] and f["kind"] == "curve"]
        comb = {"fit": spec["name"], "kind": "combined", "strategy": spec["strategy"], "groups": spec["groups"],
                "n_curves": len(per), "quantities": {}}
        for q in _QUANTITY[spec["strategy"]]:
            vals = [(f["record"].get(q), f["record"].get(q + "_stderr")) for f in per
                    if f["record"]["status"] == "ok" and f["record"].get(q) is not None
                    and f["record"].get(q + "_stderr")]
            if not vals:
                comb["quantities"][q] = {"value": None, "stderr": None, "n": 0}
                continue
            x = np.array([v for v, _ in vals])
            w = 1.0 / np.array([e for _, e in vals]) ** 2
            mean = float(np.sum(w * x) / np.sum(w))
            se = float(1.0 / math.sqrt(np.sum(w)))
            chi2 = float(np.sum(w * (x - mean) ** 2))
            dof = len(x) - 1
            scale = math.sqrt(chi2 / dof) if dof > 0 and chi2 / dof > 1.0 else 1.0
            comb["quantities"][q] = {"value": mean, "stderr": se * scale, "n": len(x),
                                     "scatter_chi2_per_dof": chi2 / dof if dof > 0 else None,
                                     "std": float(np.std(x, ddof=1)) if len(x) > 1 else None}
        out.append(comb)
    return out
