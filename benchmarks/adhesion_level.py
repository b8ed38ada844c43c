"""The false-inclusion level of ``adhesion: auto`` by importance sampling: P(w kept | w = 0) at the 0.135 % scale.

``benchmarks/adhesion_choice.py`` fits plain null seeds (w = 0 curves); 0 of 120 kept w, which bounds the level
by 3 % (95 %) and cannot test the claimed 0.135 % (½·P(χ²₁ > 9)): that needs ~10⁴ seeds.  Here the same
end-to-end procedure (the same geometry, noise and fit as its null part: raw file -> pipeline ->
``fit_adhesive_joint(adhesion="auto")``) runs on curves whose thermal noise is drawn with its mean shifted, and
every seed is weighted by the likelihood ratio of the noise laws (multiple importance sampling).

The simulator's deflection noise is white Gaussian with a known sd n (``pipeline.simulate._raw_signal``), drawn as
ε₀ = rng(seed).normal(0, n, N).  Component k of the sampling mixture shifts it by a fixed δ_k (a seed of
component k has the noise ε = ε₀ + δ_k); with n_k seeds per component (N in all; δ = 0 is the null itself, a
defensive component that bounds every weight by N/n_0), a seed's weight is the balance-heuristic ratio

    W(ε) = p₀(ε) / Σ_k (n_k/N) p_k(ε) = 1 / Σ_k (n_k/N) exp(ε·δ_k / n² − |δ_k|² / (2 n²)),

and mean(1{kept}·W) is an unbiased estimate of P₀(kept) for any fixed δ_k (they set only the variance; the
standard error is the stratified one, Σ_k n_k Var_k(1·W) / N²).  The shifts sit where the null's kept seeds are:
in the linearised model the fit's Δχ² is max over w of 2 ε·e(w)/n² − |e(w)|²/n² (the fixed-amplitude law of
``linearised_null_law``), e(w) the effect of w on the noiseless deflection made orthogonal (least squares) to the
effects of the other parameters (σ, the contact height, a force offset, a baseline tilt; finite differences of
the simulator), and the nearest noise that reaches Δχ² = c along e(w) has the size a(w) = (c + |e|²/n²)/(2|e|/n)
(c = 10.3, the choice's median threshold; smallest, √c, where |e| = √c n, at w̃ ≈ 1.2).  The direction of e(w)
turns as w grows (cos 0.67 between w̃ 0.5 and 1.2), so one shift covers only part of the event: the mixture has
shifts along e(w̃) for w̃ 0.5 (|δ| = 3.2 n, the first run's), 0.8, 1.2, 1.6 (|δ| = a(w) ≈ 3.2–3.3 n;
beyond w̃ ≈ 1.6 the snap-on makes |e| grow fast and a(w) with it).

Known-answer checks on the same seeds and weights:
* the half-space statistic along each component's direction, max(0, ε·δ̂_k/n)² > c: exact ½·P(χ²₁ > c);
* the linearised statistic L = max(0, max_w 2 ε·e(w)/n² − |e(w)|²/n²) on a w̃ grid 0.02–4: its P₀(L > c) by
  plain Monte Carlo in the span of the e(w) (2·10⁶ draws; cheap, no fits) against its importance-sampled estimate.
The fits' own Δχ² is then compared with L on the same seeds (a paired estimate of P₀(Δχ² > c) − P₀(L > c)).

    python benchmarks/adhesion_level.py [--scale 1] [--workers 1] [--out reports] [--resume rows.jsonl]

(``--scale`` multiplies every component's seed count); writes reports/adhesion_level.json and .md.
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
from pathlib import Path

import numpy as np
from scipy import stats
from scipy.special import logsumexp

from nanodrum.scaling import Scales

sys.path.insert(0, str(Path(__file__).resolve().parent))
from adhesion_choice import BASE, CLAIM, POWER_W, W_NULL, _map, auto_row, open_resume  # noqa: E402

THRESHOLDS = (1.0, 2.71, 5.41, 9.0)
#: the Δχ² at which the shifts' sizes a(w) are set: the choice's median threshold on the null seeds
LEVEL_C = 10.3
#: adhesion_choice's power case "w~ 0.5" (0.0515 mJ/m², w~ 0.50044) in scaled units: the first component's direction
W_05 = Scales(BASE["tip_radius_m"], BASE["bending_rigidity_J"]).w(POWER_W["w~ 0.5"])
#: the sampling mixture: (name, w~ of the shift's direction (None: no shift), |δ|/n (None: a(w)), seeds, first seed)
COMPONENTS = (("null", None, 0.0, 30, 20000), ("w~0.5", W_05, 3.2, 160, 0), ("w~0.8", 0.8, None, 50, 1000),
              ("w~1.2", 1.2, None, 60, 2000), ("w~1.6", 1.6, None, 60, 3000))
#: the w~ grid of the linearised statistic L (the components' w~ are added)
W_GRID = tuple(float(x) for x in np.geomspace(0.02, 4.0, 18))
MC_DRAWS = 2_000_000


def _noiseless(**change):
    """(height_m, noiseless deflection_m) of the null curve with ``change`` applied to its parameters."""
    from pipeline.simulate import SimulationParameters, simulate_curve
    sim = simulate_curve(SimulationParameters(**{**BASE, "seed": 0, "adhesion_J_per_m2": W_NULL, **change}))
    return np.asarray(sim["height_m"], float), np.asarray(sim["truth"]["deflection_m"], float)


def _on_grid(h_to, h, d, n_approach):
    """d(h) of another simulation interpolated onto the heights ``h_to``, approach and retraction separately
    (each segment's heights are monotone), continued linearly from its two end points beyond a segment's range
    (the trigger ends the other curve's segments at a slightly different depth)."""
    out = np.empty_like(h_to)
    for sl in (slice(0, n_approach), slice(n_approach, None)):
        o = np.argsort(h[sl])
        hh, dd, x = h[sl][o], d[sl][o], h_to[sl]
        y = np.interp(x, hh, dd)
        lo, hi = x < hh[0], x > hh[-1]
        y[lo] = dd[0] + (x[lo] - hh[0]) * (dd[1] - dd[0]) / (hh[1] - hh[0])
        y[hi] = dd[-1] + (x[hi] - hh[-1]) * (dd[-1] - dd[-2]) / (hh[-1] - hh[-2])
        out[sl] = y
    return out


def _noise_sd():
    from pipeline.simulate import SimulationParameters, simulate_curve
    return float(simulate_curve(SimulationParameters(**{**BASE, "seed": 0, "adhesion_J_per_m2": W_NULL}))
                 ["truth"]["deflection_noise_m"])


def w_effects(w_tildes) -> dict:
    """{w~: e(w) / n}: the effect of w on the null curve's noiseless deflection minus its least-squares projection
    on the nuisance effects (σ, contact height, offset, tilt), in noise units, on the null curve's heights."""
    na = BASE["n_approach"]
    n = _noise_sd()
    h0, d0 = _noiseless()
    cols = []
    for change in ({"tension_N_per_m": 1.02 * BASE["tension_N_per_m"]}, {"contact_height_m": 1.0e-6 + 1e-9}):
        h, d = _noiseless(**change)
        cols.append(_on_grid(h0, h, d, na) - d0)
    X = np.column_stack(cols + [np.ones_like(h0), h0 - h0.mean()])
    sc = Scales(BASE["tip_radius_m"], BASE["bending_rigidity_J"])
    out = {}
    for wt in sorted(set(w_tildes)):
        h, d = _noiseless(adhesion_J_per_m2=sc.adhesion_J_per_m2(wt))
        e = _on_grid(h0, h, d, na) - d0
        coef, *_ = np.linalg.lstsq(X, e, rcond=None)
        out[wt] = (e - X @ coef) / n
    return out


def shifts(effects: dict, scale: float = 1.0) -> list:
    """The mixture's components: dicts name, w_tilde, amplitude (|δ|/n), seeds (list), direction (unit, or None)."""
    out = []
    for name, wt, amp, count, first in COMPONENTS:
        u, a = None, 0.0
        if wt is not None:
            e = effects[wt]
            E = float(np.linalg.norm(e))
            u, a = e / E, (amp if amp is not None else (LEVEL_C + E * E) / (2.0 * E))
        out.append({"name": name, "w_tilde": wt, "amplitude": float(a),
                    "seeds": list(range(first, first + max(1, round(count * scale)))), "direction": u})
    return out


def sample_noise(seed: int, size: int, comp: dict) -> np.ndarray:
    """The noise of a seed of component ``comp`` in noise units: the simulator's own draw plus the shift."""
    z = np.random.default_rng(seed).normal(0.0, 1.0, size)
    return z if comp["direction"] is None else z + comp["amplitude"] * comp["direction"]


def log_weights(noises: np.ndarray, comps: list, counts: list) -> np.ndarray:
    """log W for noises (rows, in noise units) under the balance heuristic of the mixture (module doc)."""
    N = float(sum(counts))
    terms = []
    for c, nk in zip(comps, counts):
        if nk == 0:
            continue
        d = np.zeros(noises.shape[1]) if c["direction"] is None else c["amplitude"] * c["direction"]
        terms.append(math.log(nk / N) + noises @ d - 0.5 * float(d @ d))
    return -logsumexp(np.array(terms), axis=0)


def linear_statistic(noises: np.ndarray, effects: dict) -> np.ndarray:
    """L = max(0, max_w 2 ε·e(w) − |e(w)|²) (noise units): the linearised fixed-amplitude Δχ²."""
    E = np.array(list(effects.values()))
    return np.maximum(0.0, np.max(2.0 * noises @ E.T - np.sum(E * E, axis=1), axis=1))


def linear_tail_exact(effects: dict, thresholds, draws: int = MC_DRAWS, seed: int = 7) -> dict:
    """P₀(L > c) by plain Monte Carlo in the span of the e(w) (white noise projects to N(0, I) there)."""
    E = np.array(list(effects.values()))
    U, S, _ = np.linalg.svd(E.T, full_matrices=False)
    B = U[:, S > 1e-10 * S[0]]
    Ec = E @ B                                # coordinates of every e(w) in the basis
    ee = np.sum(E * E, axis=1)
    rng = np.random.default_rng(seed)
    hits = np.zeros(len(thresholds))
    for a in range(0, draws, 200_000):
        m = min(200_000, draws - a)
        L = np.maximum(0.0, np.max(2.0 * rng.normal(size=(m, B.shape[1])) @ Ec.T - ee, axis=1))
        hits += [np.count_nonzero(L > c) for c in thresholds]
    p = hits / draws
    return {f"{c:g}": {"p": float(pc), "stderr": float(math.sqrt(pc * (1 - pc) / draws))}
            for c, pc in zip(thresholds, p)}


def level_one(args):
    """One seed of a component: simulate the null curve with the shifted noise, run the auto fit."""
    comp_name, seed, amplitude, direction = args
    from pipeline.fitting.adhesive import adhesive_data_from_processed
    from pipeline.simulate import SimulationParameters, process_simulated, simulate_curve, write_simulated
    p = SimulationParameters(**{**BASE, "seed": seed, "adhesion_J_per_m2": W_NULL})
    t0 = time.perf_counter()
    sim = simulate_curve(p)
    noise = float(sim["truth"]["deflection_noise_m"])
    eps0 = np.random.default_rng(seed).normal(0.0, noise, len(sim["height_m"]))   # the simulator's own draw
    out = {"case": "shifted null", "component": comp_name, "seed": seed, "amplitude": amplitude,
           # the written signal minus the noiseless one is the simulator's noise (what the weights assume)
           "noise_reconstruction_error": float(np.max(np.abs(
               (np.asarray(sim["deflection_V"]) - p.baseline_offset_V - p.baseline_tilt_V_per_m
                * np.asarray(sim["height_m"])) * p.sensitivity_m_per_V - sim["truth"]["deflection_m"] - eps0)) / noise)}
    if direction is not None:
        delta = amplitude * noise * np.asarray(direction, float)
        sim = {**sim, "deflection_V": np.asarray(sim["deflection_V"]) + delta / p.sensitivity_m_per_V}
    with tempfile.TemporaryDirectory() as d:
        try:
            csv, _ = write_simulated(Path(d) / f"s{seed}.csv", p, sim)
            pc, _ = process_simulated(csv)
            data = adhesive_data_from_processed(pc)
        except Exception as exc:   # recorded; counts as not kept
            out.update(error=f"{type(exc).__name__}: {exc}")
            return out
    out["time_sim_s"] = time.perf_counter() - t0
    return auto_row(out, data)


def is_estimate(x, comp_index, counts) -> dict:
    """mean of x (= indicator·W, per seed) with the stratified standard error; ESS of the non-zero terms."""
    x = np.asarray(x, float)
    ci = np.asarray(comp_index)
    N = float(sum(counts))
    var = sum(nk * float(np.var(x[ci == k], ddof=1)) for k, nk in enumerate(counts) if nk > 1) / N**2
    on = np.abs(x[x != 0])
    return {"estimate": float(x.sum() / N), "stderr": math.sqrt(var), "n_event": int(on.size),
            "ess_on_event": float(on.sum() ** 2 / np.sum(on**2)) if on.size else 0.0}


def replicated_precision(comps, counts, effects, thresholds, reps: int = 1000, seed: int = 5) -> list:
    """The estimator's own sampling law for the linearised statistic L (known-answer replication): the mixture
    redrawn ``reps`` times with the same counts in the span of the shifts and effects (white noise projects to
    N(0, I) there; the weights and L depend on nothing else); per threshold the mean of the estimates (unbiased:
    the exact tail), their sd (the estimator's true precision) and the median of the stratified stderr it reports
    (heavy-tailed weights make that one low)."""
    A = np.array([c["direction"] for c in comps if c["direction"] is not None] + list(effects.values()))
    U, S, _ = np.linalg.svd(A.T, full_matrices=False)
    B = U[:, S > 1e-10 * S[0]]
    cb = [{**c, "direction": None if c["direction"] is None else B.T @ c["direction"]} for c in comps]
    eb = {k: B.T @ v for k, v in effects.items()}
    ci = np.concatenate([np.full(nk, k) for k, nk in enumerate(counts)])
    rng = np.random.default_rng(seed)
    est = np.empty((reps, len(thresholds)))
    se = np.empty_like(est)
    for r in range(reps):
        X = np.vstack([rng.normal(size=(nk, B.shape[1])) + (0.0 if c["direction"] is None
                                                             else c["amplitude"] * c["direction"])
                       for c, nk in zip(cb, counts)])
        W = np.exp(log_weights(X, cb, counts))
        Ls = linear_statistic(X, eb)
        for j, c in enumerate(thresholds):
            e = is_estimate((Ls > c) * W, ci, counts)
            est[r, j], se[r, j] = e["estimate"], e["stderr"]
    return [{"threshold": float(c), "mean": float(est[:, j].mean()), "sd": float(est[:, j].std(ddof=1)),
             "median_reported_stderr": float(np.median(se[:, j])),
             "sd_over_reported": float(est[:, j].std(ddof=1) / np.median(se[:, j]))}
            for j, c in enumerate(thresholds)]


def summarise(rows, comps, effects) -> dict:
    names = [c["name"] for c in comps]
    by = {c["name"]: c for c in comps}
    counts = [sum(1 for r in rows if r["component"] == nm) for nm in names]
    size = BASE["n_approach"] + BASE["n_retract"]
    noises = np.array([sample_noise(r["seed"], size, by[r["component"]]) for r in rows])
    lw = log_weights(noises, comps, counts)
    W = np.exp(lw)
    ci = np.array([names.index(r["component"]) for r in rows])
    done = [("include" in r) for r in rows]
    kept = np.array([bool(r.get("include")) for r in rows])
    lr = np.array([r["likelihood_ratio"] if r.get("likelihood_ratio") is not None else -math.inf for r in rows])
    # the compared statistic Δχ²/s² (the F form; rows of a checkout before it have none: then Δχ²)
    lr_s = np.array([r["likelihood_ratio_scaled"] if r.get("likelihood_ratio_scaled") is not None else lv_
                     for r, lv_ in zip(rows, lr)])
    L = linear_statistic(noises, effects)
    out = {"n_seeds": len(rows), "n_fitted": int(sum(done)), "counts": dict(zip(names, counts)),
           "errors": [(r["component"], r["seed"], r["error"]) for r in rows if "error" in r],
           "statuses": {s: sum(1 for r in rows if r.get("status") == s) for s in sorted({r.get("status", "error")
                                                                                       for r in rows})},
           "claim": CLAIM, "max_weight": float(W.max()),
           "max_noise_reconstruction_error": float(max(r["noise_reconstruction_error"] for r in rows)),
           "level": is_estimate(kept * W, ci, counts),
           "level_by_Z": is_estimate(np.array([bool(r.get("include")) and r.get("by") == "Z" for r in rows]) * W,
                                     ci, counts),
           "kept_per_component": {nm: int(np.sum(kept[ci == k])) for k, nm in enumerate(names)},
           "median_fit_s": float(np.median([r["time_fit_s"] for r in rows if "time_fit_s" in r])),
           "seconds_summed": float(sum(r.get("time_fit_s", 0.0) + r.get("time_sim_s", 0.0) for r in rows))}
    lv = out["level"]
    lv["z_vs_claim"] = (lv["estimate"] - CLAIM) / lv["stderr"] if lv["stderr"] > 0 else None
    exact_L = linear_tail_exact(effects, THRESHOLDS)
    out["known_half_space"], out["known_linear"], out["exceedance"] = [], [], []
    for c in THRESHOLDS:
        exact = 0.5 * float(stats.chi2.sf(c, 1))
        for k, comp in enumerate(comps):
            if comp["direction"] is None:
                continue
            e = is_estimate((noises @ comp["direction"] > math.sqrt(c)) * W, ci, counts)
            out["known_half_space"].append({"threshold": c, "direction": comp["name"], "exact": exact, **e,
                                            "z": (e["estimate"] - exact) / e["stderr"] if e["stderr"] > 0 else None})
        ex = exact_L[f"{c:g}"]
        e = is_estimate((L > c) * W, ci, counts)
        out["known_linear"].append({"threshold": c, "exact": ex["p"], "exact_stderr": ex["stderr"], **e,
                                    "z": (e["estimate"] - ex["p"]) / math.hypot(e["stderr"], ex["stderr"])})
        e = is_estimate((lr > c) * W, ci, counts)
        dpair = is_estimate(((lr > c).astype(float) - (L > c)) * W, ci, counts)
        es = is_estimate((lr_s > c) * W, ci, counts)
        out["exceedance"].append({"threshold": c, "regular_law": exact, "linear_exact": ex["p"], **e,
                                  "paired_minus_linear": dpair["estimate"], "paired_stderr": dpair["stderr"],
                                  "scaled_estimate": es["estimate"], "scaled_stderr": es["stderr"]})
    thr = [r["likelihood_ratio_threshold"] for r in rows if r.get("likelihood_ratio_threshold") is not None]
    out["threshold_quantiles"] = {q: float(np.quantile(thr, q)) for q in (0.0, 0.5, 1.0)} if thr else {}
    # the level of the fitted rule at its thresholds, in the linearised model: P₀(L > each seed's threshold) ≈
    c_med = out["threshold_quantiles"][0.5]
    out["linear_level_at_median_threshold"] = linear_tail_exact(effects, [c_med])
    out["replicated_precision"] = replicated_precision(comps, counts, effects, list(THRESHOLDS) + [c_med])
    # the level's stderr scaled by the replication's sd / reported stderr at the median threshold
    lv["stderr_replicated"] = lv["stderr"] * out["replicated_precision"][-1]["sd_over_reported"]
    lv["z_vs_claim_replicated"] = (lv["estimate"] - CLAIM) / lv["stderr_replicated"] if lv["stderr"] > 0 else None
    return out


def _p(x, d=3):
    return "–" if x is None or not math.isfinite(x) else f"{100 * x:.{d}f} %"


def render(doc) -> str:
    s = doc["summary"]
    lv = s["level"]
    comps = ", ".join(f"{c['name']} ({len(c['seeds'])} seeds, |δ|/n {c['amplitude']:.2f})" for c in doc["components"])
    L = ["# The false-inclusion level of `adhesion: auto`, by importance sampling", "",
         f"Generated by `{doc['command']}` (wall {doc['wall_s']:.0f} s of this invocation; rows resumed "
         f"{doc['n_rows_resumed']}; simulation and fit time summed over the rows {s['seconds_summed']:.0f} s; load "
         f"average at the end {doc['load_average_at_end'][0]:.1f} on 2 shared cores). "
         "Method, weights and checks: the module docstring of `benchmarks/adhesion_level.py`.", "",
         "Curves and fit: those of `adhesion_choice`'s null part (σ̃ 0.97, R_pore 60 nm, w = 0, 500 + 500 points, "
         "κ fixed, `fit_adhesive_joint(adhesion='auto')`), the thermal noise of each seed drawn with its mean shifted "
         f"by a component of the mixture: {comps}. Seeds {s['n_seeds']} (fitted {s['n_fitted']}); statuses "
         f"{s['statuses']}; median fit {s['median_fit_s']:.1f} s; largest weight {s['max_weight']:.3g}; noise "
         f"reconstruction error ≤ {s['max_noise_reconstruction_error']:.1e} n. Kept seeds per component: "
         f"{s['kept_per_component']}.", "",
         "## The level", "",
         "| quantity | estimate | stderr | seeds on the event | effective sample size | claim |",
         "|---|---|---|---|---|---|",
         f"| P(w kept, w = 0) | **{_p(lv['estimate'])}** | {_p(lv['stderr'])} | {lv['n_event']} | "
         f"{lv['ess_on_event']:.1f} | {_p(s['claim'])} (z = {lv['z_vs_claim']:+.2f}) |",
         f"| of it kept by the pull-off Z | {_p(s['level_by_Z']['estimate'])} | {_p(s['level_by_Z']['stderr'])} | "
         f"{s['level_by_Z']['n_event']} | {s['level_by_Z']['ess_on_event']:.1f} | |"]
    L += ["", f"The stderr is the stratified one; the estimator's true sd, measured by replicating the mixture for the "
          f"linearised statistic (below), is {s['replicated_precision'][-1]['sd_over_reported']:.2f}× the median "
          f"reported stderr at the median threshold: with that factor the level is {_p(lv['estimate'])} ± "
          f"{_p(lv['stderr_replicated'])} (z = {lv['z_vs_claim_replicated']:+.2f} against the claim)."]
    lin = s["linear_level_at_median_threshold"]
    (c_med, v), = lin.items()
    L += ["", f"The linearised statistic L (known exactly) at the median threshold {c_med}: P₀(L > c) = "
          f"{_p(v['p'])} ± {_p(v['stderr'])}.", "",
          "## P(Δχ² > c) of the fits' likelihood ratio under w = 0 (same weights)", "",
          "| c | regular law ½·P(χ²₁ > c) | linearised L, exact | fits' Δχ², importance-sampled | stderr | "
          "paired Δχ² − L | stderr | seeds above c | effective sample size | fits' Δχ²/s² (compared) | stderr |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for k in s["exceedance"]:
        L.append(f"| {k['threshold']:g} | {_p(k['regular_law'])} | {_p(k['linear_exact'])} | {_p(k['estimate'])} | "
                 f"{_p(k['stderr'])} | {_p(k['paired_minus_linear'])} | {_p(k['paired_stderr'])} | {k['n_event']} | "
                 f"{k['ess_on_event']:.1f} | {_p(k['scaled_estimate'])} | {_p(k['scaled_stderr'])} |")
    L += ["", "## Known-answer checks (same seeds and weights)", "",
          "The linearised statistic L: exact by plain Monte Carlo (2·10⁶ draws in the span of the e(w)) against its "
          "importance-sampled estimate:", "",
          "| c | exact | importance-sampled | stderr | z |", "|---|---|---|---|---|"]
    for k in s["known_linear"]:
        L.append(f"| {k['threshold']:g} | {_p(k['exact'])} | {_p(k['estimate'])} | {_p(k['stderr'])} | {k['z']:+.2f} |")
    L += ["", "The estimator's precision, by replicating the mixture (same counts) 1000 times for L: mean of the "
          "estimates (= the exact tail: unbiased), their sd, and the median stderr the estimator reports:", "",
          "| c | mean | sd | median reported stderr | sd / reported |", "|---|---|---|---|---|"]
    for k in s["replicated_precision"]:
        L.append(f"| {k['threshold']:.4g} | {_p(k['mean'])} | {_p(k['sd'])} | {_p(k['median_reported_stderr'])} | "
                 f"{k['sd_over_reported']:.2f} |")
    L += ["", "The half-space along each component's direction, max(0, ε·δ̂/n)² > c, exact ½·P(χ²₁ > c):", "",
          "| c | direction | exact | importance-sampled | stderr | z |", "|---|---|---|---|---|---|"]
    for k in s["known_half_space"]:
        L.append(f"| {k['threshold']:g} | {k['direction']} | {_p(k['exact'])} | {_p(k['estimate'])} | "
                 f"{_p(k['stderr'])} | {k['z']:+.2f} |")
    tq = s["threshold_quantiles"]
    if tq:
        L += ["", f"Thresholds used by the choice on these seeds (min / median / max): {tq[0.0]:.2f} / "
              f"{tq[0.5]:.2f} / {tq[1.0]:.2f}."]
    if s["errors"]:
        L += ["", "Errors (counted as not kept): " + "; ".join(f"{a} seed {b}: {c}" for a, b, c in s["errors"])]
    return "\n".join(L) + "\n"


@dataclasses.dataclass(frozen=True)
class _Job:
    """level_one with each component's shift bound (picklable for the process pool)."""
    shift: dict   # name -> (amplitude, direction list or None)

    def __call__(self, job):
        name, seed = job
        a, u = self.shift[name]
        return level_one((name, seed, a, u))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--scale", type=float, default=1.0, help="multiplies every component's number of seeds")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", default="reports")
    ap.add_argument("--resume", default=None, help="a JSON-lines file of finished rows: read and appended to")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    effects = w_effects(list(W_GRID) + [c[1] for c in COMPONENTS if c[1] is not None])
    comps = shifts(effects, a.scale)
    done, log = open_resume(a.resume)
    n_resumed = len(done)
    # a job is (component, seed); its shift is recomputed (deterministic) and checked against the row's
    job = _Job({c["name"]: (c["amplitude"], None if c["direction"] is None else [float(x) for x in c["direction"]])
                for c in comps})
    jobs = [(c["name"], s) for c in comps for s in c["seeds"]]
    rows = _map(job, jobs, a.workers, done, log, "level")
    for r in rows:
        want = job.shift[r["component"]][0]
        if not math.isclose(r["amplitude"], want, rel_tol=1e-9, abs_tol=1e-12):
            raise SystemExit(f"resumed row {r['component']} seed {r['seed']} has |delta|/n {r['amplitude']}, "
                             f"this run {want}: not the same mixture")
    doc = {"command": f"python benchmarks/adhesion_level.py --scale {a.scale:g} --workers {a.workers}",
           "base": BASE, "level_c": LEVEL_C, "w_grid": list(W_GRID),
           "components": [{k: v for k, v in c.items() if k != "direction"} for c in comps],
           "effect_norms": {f"{k:g}": float(np.linalg.norm(v)) for k, v in effects.items()},
           "wall_s": time.perf_counter() - t0, "n_rows_resumed": n_resumed, "load_average_at_end": os.getloadavg(),
           "summary": summarise(rows, comps, effects), "rows": rows}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = {}
    for name, text in (("adhesion_level.json", json.dumps(doc, indent=1, default=str)),
                       ("adhesion_level.md", render(doc))):
        tmp[name] = out / (name + ".tmp")
        tmp[name].write_text(text)
    for name, t in tmp.items():
        t.replace(out / name)
    print(render(doc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
