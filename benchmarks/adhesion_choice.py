"""The adhesion choice of the adhesive-tip fit (``adhesion: auto``) on simulated curves, and the σ bias of the
w = 0 theory fitted by the adhesive path model.

Part 1 — false inclusion (``null``): curves simulated with w = 0 (the origin branch at w = 1e-9 J/m², w̃ = 5e-6:
see W_NULL) go end to end through the pipeline
(raw file -> calibration -> baseline -> ``adhesive_data_from_processed``) into
``fit_adhesive_joint(adhesion="auto")``: pooled pull-off statistic Z > ADHESION_Z_MIN, else the likelihood ratio
Δχ² = χ²(w = 0) − χ²(w free) above the 1 − ADHESION_ALPHA (0.135 %) quantile of the fit's own linearised null law
(w on its bound, its effect on the data turning as w grows: w_direction_rotation, linearised_null_law; 9 would be
that quantile for a regular parameter, ½χ²₀ + ½χ²₁).  The observed inclusion rate gets an exact binomial
(Clopper–Pearson) interval and is compared with the level 0.135 %.  Because that cannot be resolved with a few
hundred seeds, the Δχ² distribution is also compared at lower thresholds (1, 2.71, 5.41), where the expected counts
are large enough to test, with the regular law and with the sum of the per-seed linearised laws.

Part 2 — power (``power``): the same geometry and noise (same seeds) with a weak adhesion below the hysteresis
threshold (w̃ = 1.0 and 0.5 at σ̃ = 0.97; w̃_thr ≈ 1.19): the fraction of seeds where ``auto`` keeps w.

Part 3 — σ bias of the w = 0 theory (``bias``): w = 0 curves fitted with ``adhesion="none"`` in controlled variants
of the data, same seeds, same fit (σ start 30 % high, κ fixed):
  * ``pipeline``: the pipeline's default baseline (robust line on the far approach; since issue 5's data-driven
    region its end is set from the contact slope and the noise and structure-tested, before that it was the rough
    contact + 5 % margin) and contact start (first deviation of the approach);
  * ``true baseline``: the same points and windows, the force corrected with the simulator's true offset and tilt
    (the noise estimate and the windows kept);
  * ``true baseline + true contact``: also the contact start at the true contact height;
  * ``margin 0.15`` / ``margin 0.30``: the pipeline with the baseline region ending 15 % / 30 % of the approach range
    beyond the rough contact (``correct_baseline(margin_fraction=...)``).
  Per variant: mean σ pull (σ − truth)/stderr with its standard error, sd, coverage; the contact-height pull; and per
  seed where the baseline region ended relative to the true contact, and the baseline line's error at the contact.

    python benchmarks/adhesion_choice.py [--null-seeds 120] [--power-seeds 30] [--bias-seeds 20] [--workers 1]

writes reports/adhesion_choice.json and reports/adhesion_choice.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy import stats

KT20 = 20 * 1.380649e-23 * 298.15
TRUE_TENSION = 0.2e-3
BASE = dict(tip_radius_m=20e-9, pore_radius_m=60e-9, bending_rigidity_J=KT20, tension_N_per_m=TRUE_TENSION,
            spring_constant_N_per_m=0.02, approach_distance_m=100e-9, max_indentation_m=80e-9, max_force_N=150e-12,
            n_approach=500, n_retract=500)
#: the "w = 0" truth: the origin branch (the fit's own model family) at w = 1e-9 J/m² (w~ = 5e-6, no pull-off, force
#: effect far below the noise); the simulator's w = 0 path (collocation theory) cannot reach this depth (its grid
#: fails near the domain limit) and agrees with the branch to 4e-4 noise where both run (40 nm deep)
W_NULL = 1e-9
START_TENSION = 0.26e-3   # 30 % above the truth, as the example configs' rough start values
POWER_W = {"w~ 1.0": 0.103e-3, "w~ 0.5": 0.0515e-3}
BIAS_VARIANTS = ("pipeline", "true baseline", "true baseline + true contact", "margin 0.15", "margin 0.30")
LR_VARIANTS = ("pipeline", "true baseline")   # also fitted with w free: the likelihood ratio of the choice
CLAIM = 0.5 * float(stats.chi2.sf(9.0, 1))   # 0.00135


def clopper_pearson(k: int, n: int, level: float = 0.95):
    """Exact binomial interval of k successes in n trials."""
    a = 1.0 - level
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def _simulate(folder, seed, w):
    from pipeline.simulate import SimulationParameters, process_simulated, write_simulated
    p = SimulationParameters(seed=seed, adhesion_J_per_m2=w, **BASE)
    csv, _ = write_simulated(Path(folder) / f"s{seed}.csv", p)
    pc, side = process_simulated(csv)
    return p, pc, side


def choice_one(args):
    """One seed of parts 1/2: the ``auto`` fit and its statistics."""
    case, seed, w = args
    from pipeline.fitting.adhesive import adhesive_data_from_processed
    out = {"case": case, "seed": seed, "adhesion_J_per_m2": w}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        try:
            _, pc, _ = _simulate(d, seed, w)
            data = adhesive_data_from_processed(pc)
        except Exception as exc:   # recorded, counted as an error
            out.update(error=f"{type(exc).__name__}: {exc}")
            return out
    out["time_sim_s"] = time.perf_counter() - t0
    return auto_row(out, data)


def auto_row(out: dict, data) -> dict:
    """``out`` updated with the ``auto`` fit of ``data`` (an AdhesiveData) and its statistics (or an error)."""
    from pipeline.fitting.adhesive import fit_adhesive_joint
    t1 = time.perf_counter()
    try:
        rec = fit_adhesive_joint([data], bending_rigidity_J=KT20, tension_N_per_m=START_TENSION, adhesion="auto")
    except Exception as exc:
        out.update(error=f"fit raised {type(exc).__name__}: {exc}")
        return out
    ms = rec.model_selection
    tried = {t["theory"]: t for t in ms.get("tried", [])}
    rot = ms.get("w_direction_rotation") or {}
    out.update(status=rec.status, message=rec.message, include=bool(ms["include"]), Z=ms["Z"],
               by=("Z" if ms["Z"] > ms["threshold"] else "likelihood ratio"),
               likelihood_ratio=ms.get("likelihood_ratio"), likelihood_ratio_scaled=ms.get("likelihood_ratio_scaled"),
               residual_variance_ratio=ms.get("residual_variance_ratio"),
               likelihood_ratio_threshold=ms.get("likelihood_ratio_threshold"),
               likelihood_ratio_p_value=ms.get("likelihood_ratio_p_value"),
               rotation_rad=rot.get("rotation_rad"), rotation_success=rot.get("success"),
               null_law_exceedance=rot.get("null_law_exceedance"), redchi=rec.redchi,
               tension=rec.tension_N_per_m, tension_stderr=rec.tension_N_per_m_stderr,
               adhesion=rec.adhesion_J_per_m2, adhesion_stderr=rec.adhesion_J_per_m2_stderr,
               tried={k: {"status": v["status"], "chisqr": v["chisqr"], "tension_N_per_m": v["tension_N_per_m"],
                          "adhesion_J_per_m2": v["adhesion_J_per_m2"]} for k, v in tried.items()},
               time_fit_s=time.perf_counter() - t1)
    return out


def _process(curve, margin_fraction=None):
    """pipeline.process.process_curve with the baseline's margin as the option to vary (None: the default)."""
    from pipeline.process import ProcessOptions, process_curve
    return process_curve(curve, ProcessOptions(baseline_margin_fraction=margin_fraction))


def bias_one(seed):
    """One seed of part 3: the w = 0 theory fitted to the variants of the same simulated curve."""
    from nanodrum.scaling import Scales
    from pipeline.fitting.adhesive import adhesive_data_from_processed, fit_adhesive_joint
    from pipeline.simulate import SimulationParameters, read_simulated, write_simulated
    out = {"seed": seed, "variants": {}}
    with tempfile.TemporaryDirectory() as d:
        p = SimulationParameters(seed=seed, adhesion_J_per_m2=W_NULL, **BASE)
        csv, _ = write_simulated(Path(d) / f"s{seed}.csv", p)
        raw, side = read_simulated(csv)
    hc_true = p.contact_height_m
    noise_true = side["derived"]["force_noise_N"]
    pcs = {"pipeline": _process(raw), "margin 0.15": _process(raw, 0.15), "margin 0.30": _process(raw, 0.30)}
    pc = pcs["pipeline"]
    c = pc.curve
    h = np.asarray(c["height_m"], float)
    k, s = p.spring_constant_N_per_m, p.sensitivity_m_per_V
    true_line = k * s * (p.baseline_offset_V + p.baseline_tilt_V_per_m * h)
    out["baseline"] = {}
    for name, q in pcs.items():
        bl = q.baseline
        err_at_contact = float(bl.line(hc_true) - k * s * (p.baseline_offset_V + p.baseline_tilt_V_per_m * hc_true))
        out["baseline"][name] = {
            "region_low_minus_true_contact_m": float(bl.region_m[0] - hc_true),
            "rough_contact_minus_true_contact_m": None if bl.rough_contact_height_m is None
            else float(bl.rough_contact_height_m - hc_true),
            "line_error_at_contact_over_noise": err_at_contact / noise_true,
            "line_stderr_at_contact_over_noise": float(bl.line_stderr(hc_true)) / noise_true,
            "slope_error_N_per_m": float(bl.slope_N_per_m - k * s * p.baseline_tilt_V_per_m),
            "noise_over_true": float(bl.noise_N / noise_true)}
    # the true-baseline variant: the same processed curve, the force corrected with the true line
    c_true = c.with_derived({"stage": "true baseline (benchmark)"},
                            force_corrected_N=np.asarray(c.derived["force_N"], float) - true_line)
    bl_true = dataclasses.replace(pc.baseline, offset_stderr_N=math.nan)   # exact line: no baseline covariance
    datas = {}
    for name in ("pipeline", "margin 0.15", "margin 0.30"):
        datas[name] = adhesive_data_from_processed(pcs[name])
    dt = adhesive_data_from_processed(dataclasses.replace(pc, curve=c_true, baseline=bl_true))
    datas["true baseline"] = dt
    datas["true baseline + true contact"] = dataclasses.replace(dt, contact_height_m=hc_true,
                                                                 info={**dt.info, "contact_start": "truth"})
    for name in BIAS_VARIANTS:
        dd = datas[name]
        t1 = time.perf_counter()
        try:
            rec = fit_adhesive_joint([dd], bending_rigidity_J=KT20, tension_N_per_m=START_TENSION, adhesion="none")
        except Exception as exc:
            out["variants"][name] = {"error": f"{type(exc).__name__}: {exc}"}
            continue
        nu = rec.nuisance[dd.curve_id]
        out["variants"][name] = {
            "status": rec.status, "message": rec.message, "tension": rec.tension_N_per_m,
            "tension_stderr": rec.tension_N_per_m_stderr, "contact_height_m": nu["contact_height_m"],
            "contact_height_m_stderr": nu["contact_height_m_stderr"], "force_offset_N": nu.get("force_offset_N"),
            "contact_start_minus_true_m": dd.contact_height_m - hc_true, "pre_contact_m": dd.info.get("pre_contact_m"),
            "n_points": dd.n_points, "chisqr": rec.chisqr, "redchi": rec.redchi, "noise_over_true": dd.noise_N / noise_true,
            "time_fit_s": time.perf_counter() - t1}
        if name in LR_VARIANTS:   # the likelihood ratio of the auto choice on this variant (same fits as 'auto')
            sc = Scales(dd.tip_radius_m, KT20)
            try:
                st = fit_adhesive_joint([dd], bending_rigidity_J=KT20, tension_N_per_m=START_TENSION,
                                        adhesion_J_per_m2=sc.adhesion_J_per_m2(1.0), adhesion="fit")
                out["variants"][name].update(w_free_status=st.status, w_free_chisqr=st.chisqr,
                                             likelihood_ratio=rec.chisqr - st.chisqr, w_free_adhesion=st.adhesion_J_per_m2)
            except Exception as exc:
                out["variants"][name]["w_free_error"] = f"{type(exc).__name__}: {exc}"
    return out


def _pulls(rows, key, ekey, truth):
    ok = [r for r in rows if r.get("status") in ("ok", "degenerate") and r.get(key) is not None and r.get(ekey)]
    if not ok:
        return {"n": 0}
    z = np.array([(r[key] - truth) / r[ekey] for r in ok])
    return {"n": len(ok), "mean_pull": float(z.mean()),
            "mean_pull_sem": float(z.std(ddof=1) / math.sqrt(len(z))) if len(z) > 1 else None,
            "sd_pull": float(z.std(ddof=1)) if len(z) > 1 else None, "coverage_2se": float(np.mean(np.abs(z) <= 2))}


def open_resume(path):
    """({job key: row} of the JSON-lines file ``path`` (empty when None or missing), the file opened for
    appending (None when ``path`` is None)): what --resume reads and where :func:`_map` logs new rows."""
    done = {}
    if not path:
        return done, None
    rp = Path(path)
    if rp.exists():
        for line in rp.read_text().splitlines():
            if line.strip():
                e = json.loads(line)
                done[json.dumps(e["key"])] = e["row"]
    return done, rp.open("a")


def _map(fn, jobs, workers, done=None, log=None, kind=""):
    """fn over jobs (in order); ``done``: {job key: row} already computed (resumed), ``log``: an open file that
    gets every new row as one JSON line (so that an interrupted run can be resumed with --resume)."""
    done = done if done is not None else {}
    todo = [j for j in jobs if json.dumps([kind, j]) not in done]
    t0 = time.perf_counter()

    def keep(j, r, i):
        done[json.dumps([kind, j])] = r
        if log is not None:
            log.write(json.dumps({"key": [kind, j], "row": r}, default=str) + "\n")
            log.flush()
        print(f"[{kind} {i + 1}/{len(todo)} {time.perf_counter() - t0:.0f} s] {j}", file=sys.stderr, flush=True)
    if workers <= 1:
        for i, j in enumerate(todo):
            keep(j, fn(j), i)
    else:
        with ProcessPoolExecutor(workers) as ex:
            for i, (j, r) in enumerate(zip(todo, ex.map(fn, todo))):
                keep(j, r, i)
    return [done[json.dumps([kind, j])] for j in jobs]


def summarise_choice(rows):
    from pipeline.fitting.adhesive import likelihood_ratio_p_value, likelihood_ratio_threshold
    done = [r for r in rows if "include" in r]
    n, k = len(done), sum(r["include"] for r in done)
    lo, hi = clopper_pearson(k, n) if n else (None, None)
    lrs = np.array([r["likelihood_ratio"] for r in done if r.get("likelihood_ratio") is not None], float)
    out = {"n_seeds": len(rows), "n_fitted": n, "n_errors": len(rows) - n, "n_included": k,
           "rate": k / n if n else None, "clopper_pearson_95": [lo, hi],
           "n_included_by_Z": sum(1 for r in done if r["include"] and r["by"] == "Z"),
           "n_included_by_likelihood_ratio": sum(1 for r in done if r["include"] and r["by"] != "Z"),
           "statuses": {s: sum(1 for r in done if r["status"] == s) for s in sorted({r["status"] for r in done})},
           "n_likelihood_ratio": int(lrs.size),
           "likelihood_ratio_quantiles": {q: float(np.quantile(lrs, q)) for q in (0.05, 0.25, 0.5, 0.75, 0.95)}
           if lrs.size else {},
           "n_negative_likelihood_ratio": int(np.sum(lrs < 0)), "min_likelihood_ratio": float(lrs.min()) if lrs.size
           else None, "max_likelihood_ratio": float(lrs.max()) if lrs.size else None,
           "median_fit_s": float(np.median([r["time_fit_s"] for r in done])) if done else None}
    ex = []
    with_law = [r for r in done if r.get("likelihood_ratio") is not None and r.get("null_law_exceedance")]
    for c in (1.0, 2.71, 5.41, 9.0):
        m = int(np.sum(lrs > c))
        p = 0.5 * float(stats.chi2.sf(c, 1))
        # the per-seed linearised null laws of the fit (w_direction_rotation): expected count = sum of P_seed(> c)
        probs = np.array([r["null_law_exceedance"][f"{c:g}"] for r in with_law], float)
        m_law = int(sum(r["likelihood_ratio"] > c for r in with_law))
        # the Davies bound at each seed's rotation (≈ the free-amplitude law: 0.433 / 0.167 / 0.040 vs 0.429 / 0.164 /
        # 0.039 at 2.84 rad); available for rows of either version of the law
        dav = np.array([likelihood_ratio_p_value(c, r["rotation_rad"]) for r in with_law
                        if r.get("rotation_rad") is not None], float)
        ex.append({"threshold": c, "observed": m, "n": int(lrs.size), "null_probability": p,
                   "expected": p * lrs.size, "clopper_pearson_95": list(clopper_pearson(m, int(lrs.size)))
                   if lrs.size else None,
                   "binomial_p_value_two_sided": float(stats.binomtest(m, int(lrs.size), p).pvalue) if lrs.size else None,
                   "n_with_law": len(with_law), "observed_with_law": m_law,
                   "expected_linearised_law": float(probs.sum()) if probs.size else None,
                   # Poisson-binomial sd of that count
                   "expected_linearised_law_sd": float(np.sqrt(np.sum(probs * (1 - probs)))) if probs.size else None,
                   "expected_davies": float(dav.sum()) if dav.size else None,
                   "expected_davies_sd": float(np.sqrt(np.sum(dav * (1 - dav)))) if dav.size else None})
    out["exceedance"] = ex
    thr = [r["likelihood_ratio_threshold"] for r in done if r.get("likelihood_ratio_threshold") is not None]
    rot = [r["rotation_rad"] for r in done if r.get("rotation_rad") is not None]
    pv = np.array([r["likelihood_ratio_p_value"] for r in with_law if r.get("likelihood_ratio_p_value") is not None])
    rc = [r["redchi"] for r in done if r.get("redchi") is not None]
    out["threshold_quantiles"] = {q: float(np.quantile(thr, q)) for q in (0.0, 0.5, 1.0)} if thr else {}
    out["rotation_quantiles"] = {q: float(np.quantile(rot, q)) for q in (0.0, 0.5, 1.0)} if rot else {}
    out["n_rotation_failed"] = sum(1 for r in done if r.get("rotation_success") is False)
    out["p_value_below"] = {f"{a:g}": int(np.sum(pv < a)) for a in (0.5, 0.1, 0.05)} if pv.size else {}
    out["redchi_mean_sd"] = [float(np.mean(rc)), float(np.std(rc, ddof=1))] if len(rc) > 1 else None
    # inclusion at the Davies threshold of each seed's rotation (the free-amplitude law's threshold within ~0.05)
    dv = [(r["likelihood_ratio"], likelihood_ratio_threshold(r["rotation_rad"])) for r in done
          if r.get("likelihood_ratio") is not None and r.get("rotation_rad") is not None and not r["by"] == "Z"]
    out["n_included_at_davies_threshold"] = sum(1 for lr, t in dv if lr > t) + out["n_included_by_Z"]
    out["davies_thresholds"] = [float(min(t for _, t in dv)), float(max(t for _, t in dv))] if dv else None
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--null-seeds", type=int, default=120)
    ap.add_argument("--power-seeds", type=int, default=30)
    ap.add_argument("--bias-seeds", type=int, default=20)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", default="reports")
    ap.add_argument("--resume", default=None, help="a JSON-lines file of finished rows: read (rows already there are "
                    "not recomputed) and appended to")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    done, log = open_resume(a.resume)
    jobs = [("null (w = 0)", s, W_NULL) for s in range(a.null_seeds)]
    jobs += [(f"power ({name})", s, w) for name, w in POWER_W.items() for s in range(a.power_seeds)]
    n_resumed = len(done)
    rows = _map(choice_one, jobs, a.workers, done, log, "choice")
    t_choice = time.perf_counter() - t0
    bias = _map(bias_one, list(range(a.bias_seeds)), a.workers, done, log, "bias")
    wall = time.perf_counter() - t0
    load = os.getloadavg()
    cases = {}
    for case in dict.fromkeys(r["case"] for r in rows):
        rr = [r for r in rows if r["case"] == case]
        cases[case] = summarise_choice(rr)
        cases[case]["adhesion_J_per_m2"] = rr[0]["adhesion_J_per_m2"]
        cases[case]["tension_pulls_of_the_chosen_fit"] = _pulls(rr, "tension", "tension_stderr", TRUE_TENSION)
    bsum = {}
    for v in BIAS_VARIANTS:
        vr = [b["variants"].get(v, {}) for b in bias]
        bsum[v] = {"tension": _pulls(vr, "tension", "tension_stderr", TRUE_TENSION),
                   "contact": _pulls(vr, "contact_height_m", "contact_height_m_stderr", 1e-6),
                   "statuses": {s: sum(1 for r in vr if r.get("status", "error") == s)
                                for s in sorted({r.get("status", "error") for r in vr})}}
    for v in BIAS_VARIANTS:
        vr = [b["variants"].get(v, {}) for b in bias]
        rc = [r["redchi"] for r in vr if r.get("redchi") is not None]
        bsum[v]["median_redchi"] = float(np.median(rc)) if rc else None
        bsum[v]["mean_noise_over_true"] = float(np.mean([r["noise_over_true"] for r in vr if "noise_over_true" in r])) \
            if any("noise_over_true" in r for r in vr) else None
        lr = [r["likelihood_ratio"] for r in vr if r.get("likelihood_ratio") is not None]
        if lr:
            bsum[v]["likelihood_ratio"] = {"n": len(lr), "values": lr, "n_above_2.71": int(np.sum(np.array(lr) > 2.71)),
                                           "n_above_1": int(np.sum(np.array(lr) > 1.0)),
                                           "n_negative": int(np.sum(np.array(lr) < 0))}
    # paired: the same seed's variant minus its pipeline fit, in units of the pipeline fit's stderr
    for v in BIAS_VARIANTS[1:]:
        for q, key, ekey in (("tension", "tension", "tension_stderr"),
                             ("contact", "contact_height_m", "contact_height_m_stderr")):
            dz = []
            for b in bias:
                a0, a1 = b["variants"].get("pipeline", {}), b["variants"].get(v, {})
                if all(r.get("status") in ("ok", "degenerate") and r.get(key) is not None for r in (a0, a1)) \
                        and a0.get(ekey):
                    dz.append((a1[key] - a0[key]) / a0[ekey])
            bsum[v][q + "_paired_shift_vs_pipeline"] = {
                "n": len(dz), "mean": float(np.mean(dz)) if dz else None,
                "sem": float(np.std(dz, ddof=1) / math.sqrt(len(dz))) if len(dz) > 1 else None}
    bl = {}
    for name in ("pipeline", "margin 0.15", "margin 0.30"):
        xs = [b["baseline"][name] for b in bias]
        bl[name] = {"n_region_into_contact": sum(1 for x in xs if x["region_low_minus_true_contact_m"] < 0),
                    "median_region_low_minus_true_contact_nm": float(np.median(
                        [x["region_low_minus_true_contact_m"] for x in xs])) * 1e9 if xs else None,
                    "mean_line_error_at_contact_over_noise": float(np.mean(
                        [x["line_error_at_contact_over_noise"] for x in xs])) if xs else None,
                    "sd_line_error_at_contact_over_noise": float(np.std(
                        [x["line_error_at_contact_over_noise"] for x in xs], ddof=1)) if len(xs) > 1 else None,
                    "mean_line_stderr_at_contact_over_noise": float(np.mean(
                        [x["line_stderr_at_contact_over_noise"] for x in xs])) if xs else None}
    doc = {"command": f"python benchmarks/adhesion_choice.py --null-seeds {a.null_seeds} --power-seeds "
                      f"{a.power_seeds} --bias-seeds {a.bias_seeds} --workers {a.workers}",
           "base": BASE, "start_tension_N_per_m": START_TENSION, "claim": CLAIM, "wall_s": wall,
           "choice_s": t_choice, "bias_s": wall - t_choice, "load_average_at_end": load, "n_rows_resumed": n_resumed,
           "fit_seconds_total": float(sum(r.get("time_fit_s", 0.0) for r in rows)),
           "choice": cases, "bias": bsum, "baseline_region": bl, "rows": rows, "bias_rows": bias}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "adhesion_choice.json").write_text(json.dumps(doc, indent=1, default=str))
    (out / "adhesion_choice.md").write_text(render(doc))
    print(render(doc))
    return 0


def _f(x, spec):
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def _pct(x, d=2):
    return "–" if x is None else f"{100 * x:.{d}f} %"


def render(doc) -> str:
    b = doc["base"]
    L = ["# The adhesion choice (`adhesion: auto`) and the σ bias of the w = 0 theory on simulated curves", "",
         f"Generated by `{doc['command']}` (wall {doc['wall_s']:.0f} s of this invocation: choice "
         f"{doc['choice_s']:.0f} s, bias {doc['bias_s']:.0f} s; rows resumed from earlier invocations "
         f"{doc['n_rows_resumed']}; fit time summed over the choice rows {doc['fit_seconds_total']:.0f} s; load average at the end {doc['load_average_at_end'][0]:.1f}; other agents shared "
         "the 2 cores).", "",
         f"Curves: R_tip {b['tip_radius_m'] * 1e9:g} nm, R_pore {b['pore_radius_m'] * 1e9:g} nm, κ = 20 k_BT (fixed "
         f"in the fits), σ = {b['tension_N_per_m'] * 1e3:g} mN/m (σ̃ = 0.97), k_c {b['spring_constant_N_per_m']} N/m, "
         f"thermal noise (~9 pN), {b['n_approach']} + {b['n_retract']} points, trigger "
         f"{b['max_force_N'] * 1e12:g} pN (~70 nm deep), baseline offset and tilt; truth: the origin branch and the "
         "cantilever path (nanodrum.origin), 'w = 0' = 1e-9 J/m² (w̃ = 5e-6; the simulator's exact w = 0 path cannot "
         "reach this depth, and agrees with the branch to 4e-4 noise where it can). Each seed end to end (raw file -> pipeline -> `fit_adhesive_joint`), σ start "
         f"{doc['start_tension_N_per_m'] * 1e3:g} mN/m (30 % high, as the example configs), no truth passed. Seed s "
         "has the same noise realisation in every case.", "",
         "## 1–2. Inclusion rate of `adhesion: auto`", "",
         f"Claim: 0.13 % ({100 * doc['claim']:.3f} %: ½·P(χ²₁ > 9), the null law ½χ²₀ + ½χ²₁ of Δχ² with w ≥ 0 on "
         "its bound). Interval: exact binomial (Clopper–Pearson) 95 %.", "",
         "| case | w | seeds fitted | w kept | rate | 95 % interval | by Z / by Δχ² | statuses | median fit |",
         "|---|---|---|---|---|---|---|---|---|"]
    for case, s in doc["choice"].items():
        lo, hi = s["clopper_pearson_95"]
        L.append(f"| {case} | {s['adhesion_J_per_m2'] * 1e3:g} mJ/m² | {s['n_fitted']} / {s['n_seeds']} | "
                 f"{s['n_included']} | {_pct(s['rate'])} | [{_pct(lo)}, {_pct(hi)}] | {s['n_included_by_Z']} / "
                 f"{s['n_included_by_likelihood_ratio']} | {s['statuses']} | "
                 f"{'–' if s['median_fit_s'] is None else format(s['median_fit_s'], '.1f')} s |")
    null = next((s for c, s in doc["choice"].items() if c.startswith("null")), None)
    if null:
        L += ["", "Δχ² = χ²(w = 0) − χ²(w free) on the w = 0 curves against the regular null law ½χ²₀ + ½χ²₁ "
              "(exceedance counts; the binomial test is two-sided) and against the sum over the seeds of each fit's "
              "linearised null law (`linearised_null_law`: w's effect turning in data space; ± its Poisson-binomial "
              "sd), whose 1 − 0.135 % quantile is the threshold the choice uses:", "",
              "| threshold c | observed Δχ² > c | expected, regular law (½·P(χ²₁ > c)·n) | observed rate, 95 % interval "
              "| p-value (regular law) | expected, the fits' linearised laws (fixed amplitude: the choice's) | expected, "
              "Davies bound at each seed's rotation (≈ free-amplitude law) |",
              "|---|---|---|---|---|---|---|"]
        for e in null["exceedance"]:
            lo, hi = e["clopper_pearson_95"] or (None, None)
            law = ("–" if e.get("expected_linearised_law") is None else
                   f"{e['expected_linearised_law']:.2f} ± {e['expected_linearised_law_sd']:.2f} "
                   f"(observed {e['observed_with_law']} / {e['n_with_law']})")
            dav = ("–" if e.get("expected_davies") is None else
                   f"{e['expected_davies']:.2f} ± {e['expected_davies_sd']:.2f}")
            L.append(f"| {e['threshold']:g} | {e['observed']} / {e['n']} | {e['expected']:.2f} "
                     f"({_pct(e['null_probability'])}) | {_pct(e['observed'] / e['n'] if e['n'] else None)} "
                     f"[{_pct(lo)}, {_pct(hi)}] | {e['binomial_p_value_two_sided']:.3g} | {law} | {dav} |")
        tq, rq = null.get("threshold_quantiles") or {}, null.get("rotation_quantiles") or {}
        if tq:
            L += ["", "Thresholds used (min / median / max): " + " / ".join(f"{v:.3g}" for v in tq.values())
                  + "; rotation of the w effect (rad): " + " / ".join(f"{v:.3g}" for v in rq.values())
                  + f"; rotation not measured (Davies bound at 2π used) in {null.get('n_rotation_failed', 0)} seeds; "
                  "p-values of the linearised law below 0.5 / 0.1 / 0.05: "
                  + " / ".join(str(v) for v in (null.get("p_value_below") or {}).values())
                  + f" (uniform: {0.5 * null['n_fitted']:.0f} / {0.1 * null['n_fitted']:.0f} / "
                  f"{0.05 * null['n_fitted']:.0f}); redchi of the chosen fit mean / sd: "
                  + (" / ".join(f"{v:.3f}" for v in null["redchi_mean_sd"]) if null.get("redchi_mean_sd") else "–")]
        q = null["likelihood_ratio_quantiles"]
        L += ["", f"Δχ² quantiles (5/25/50/75/95 %): " + " / ".join(f"{v:.3g}" for v in q.values())
              + f"; negative Δχ² (the w-free fit ended above the nested w = 0 minimum: optimizer tolerance or a "
              f"local minimum) in {null['n_negative_likelihood_ratio']} of {null['n_likelihood_ratio']} seeds, "
              f"min {null['min_likelihood_ratio']:.3g}, max {null['max_likelihood_ratio']:.3g}. Under the null law "
              "half the seeds have Δχ² = 0 exactly (w at its bound)."]
    L += ["", "Inclusions at the Davies threshold of each seed's rotation (≈ the free-amplitude law's threshold: the "
          "conservative alternative, not used by the choice): " + "; ".join(
              f"{c}: {s.get('n_included_at_davies_threshold')} of {s['n_fitted']} (thresholds "
              + ("–" if not s.get("davies_thresholds") else " – ".join(f"{t:.3g}" for t in s["davies_thresholds"]))
              + ")" for c, s in doc["choice"].items())]
    L += ["", "σ pulls of the chosen fit, (σ − truth)/stderr: " + "; ".join(
        f"{c}: mean {_f(t.get('mean_pull'), '+.2f')} ± {_f(t.get('mean_pull_sem'), '.2f')}, sd "
        f"{_f(t.get('sd_pull'), '.2f')}, coverage {_pct(t.get('coverage_2se'), 0)} (n {t['n']})"
        for c, t in ((c, s['tension_pulls_of_the_chosen_fit']) for c, s in doc["choice"].items())), "",
        "## 3. σ bias of the w = 0 theory fitted by the adhesive path model", "",
        "The same w = 0 curves (seeds 0…), `adhesion: none`, in controlled variants of the data (module doc). "
        "Pull = (value − truth)/stderr; ± is the standard error of the mean pull.", "",
        "| variant | n | σ mean pull | σ sd | σ coverage 2se | σ shift vs pipeline (paired) | contact mean pull | "
        "contact sd | contact shift vs pipeline (paired) | statuses |",
        "|---|---|---|---|---|---|---|---|---|---|"]
    for v, s in doc["bias"].items():
        t, c = s["tension"], s["contact"]
        if not t.get("n"):
            L.append(f"| {v} | 0 | – | – | – | – | – | {s['statuses']} |")
            continue
        ps, pc_ = s.get("tension_paired_shift_vs_pipeline", {}), s.get("contact_paired_shift_vs_pipeline", {})
        L.append(f"| {v} | {t['n']} | {_f(t['mean_pull'], '+.2f')} ± {_f(t['mean_pull_sem'], '.2f')} | "
                 f"{_f(t['sd_pull'], '.2f')} | {_pct(t['coverage_2se'], 0)} | "
                 f"{_f(ps.get('mean'), '+.2f')} ± {_f(ps.get('sem'), '.2f')} | {_f(c.get('mean_pull'), '+.2f')} ± "
                 f"{_f(c.get('mean_pull_sem'), '.2f')} | {_f(c.get('sd_pull'), '.2f')} | "
                 f"{_f(pc_.get('mean'), '+.2f')} ± {_f(pc_.get('sem'), '.2f')} | {s['statuses']} |")
    L += ["", "Median redchi of the w = 0 fit and mean noise estimate / true noise per variant: " + "; ".join(
        f"{v}: {_f(s.get('median_redchi'), '.3f')}, {_f(s.get('mean_noise_over_true'), '.3f')}"
        for v, s in doc["bias"].items())]
    for v, s in doc["bias"].items():
        if s.get("likelihood_ratio"):
            lr = s["likelihood_ratio"]
            L.append(f"- Δχ²(w = 0 − w free) on the {v} variant: {lr['n_above_1']} / {lr['n']} above 1 (null law "
                     f"15.9 %), {lr['n_above_2.71']} / {lr['n']} above 2.71 (null 5 %), {lr['n_negative']} negative; "
                     "values " + ", ".join(f"{x:.2f}" for x in lr["values"]))
    L += ["", "Where the baseline fit ends (its lowest height minus the true contact height; < 0: the fitted region "
          "reaches into the contact) and the line's error at the true contact (fitted − true, in noise units):", "",
          "| baseline | seeds with region into contact | median region end − contact | mean line error at contact "
          "| sd | mean line stderr at contact |", "|---|---|---|---|---|---|"]
    for name, s in doc["baseline_region"].items():
        L.append(f"| {name} | {s['n_region_into_contact']} / {len(doc['bias_rows'])} | "
                 f"{_f(s['median_region_low_minus_true_contact_nm'], '+.1f')} nm | "
                 f"{_f(s['mean_line_error_at_contact_over_noise'], '+.3f')} | "
                 f"{_f(s['sd_line_error_at_contact_over_noise'], '.3f')} | "
                 f"{_f(s['mean_line_stderr_at_contact_over_noise'], '.3f')} |")
    return "\n".join(L) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
