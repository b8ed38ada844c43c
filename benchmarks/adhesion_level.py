"""The false-inclusion level of ``adhesion: auto`` by importance sampling: P(w kept | w = 0) at the 0.135 % scale.

``benchmarks/adhesion_choice.py`` fits plain null seeds (w = 0 curves); 0 of 120 kept w, which bounds the level
by 3 % (95 %) and cannot test the claimed 0.135 % (½·P(χ²₁ > 9)): that needs ~10⁴ seeds.  Here the same
end-to-end procedure (the same geometry, noise and fit as its null part: raw file -> pipeline ->
``fit_adhesive_joint(adhesion="auto")``) runs on curves whose thermal noise is drawn with its mean shifted by a
fixed vector δ in deflection space, and every seed is weighted by the likelihood ratio of the two noise laws.

The simulator's deflection noise is white Gaussian with a known sd n (``pipeline.simulate._raw_signal``), drawn as
ε₀ = rng(seed).normal(0, n, N).  A shifted seed has noise ε₀ + δ; its weight p₀/p_δ at that noise is

    W = exp(−ε₀·δ / n² − |δ|² / (2 n²)),

so that E_δ[1{kept}·W] = P₀(kept) exactly, for any fixed δ (unbiased; δ only sets the variance).  δ is chosen
where the kept seeds of the null are: the effect on the noiseless deflection of a weak adhesion (w̃ 0.5, below
the hysteresis threshold: no pull-off) made orthogonal, by least squares, to the effects of the fit's other
parameters (σ, the contact height, a force offset and a baseline tilt: finite differences of the simulator), and
scaled to |δ| / n = ``--shift`` (default 3.2 ≈ √10.3, the choice's median threshold: the "dominant point" of the
event under the linearised law).  The estimate is mean(1{kept}·W) with its standard error sd(1{kept}·W)/√N.

Known-answer check on the same seeds and weights: the linear one-sided statistic L = max(0, (ε₀ + δ)·δ̂ / n)²
(the Δχ² of a regular bounded parameter along δ̂) has P₀(L > c) = ½·P(χ²₁ > c) exactly; its importance-sampled
estimate must agree within its standard error (it tests the weights, the noise reconstruction and the estimator).
The same weights give P₀(Δχ² > c) of the fits' likelihood ratio for c = 1, 2.71, 5.41, 9 (the thresholds of
adhesion_choice's exceedance table; the large-probability ones are estimated less precisely, by construction).

    python benchmarks/adhesion_level.py [--seeds 200] [--shift 3.2] [--workers 1] [--out reports]
                                        [--resume rows.jsonl]

writes reports/adhesion_level.json and reports/adhesion_level.md.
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

sys.path.insert(0, str(Path(__file__).resolve().parent))
from adhesion_choice import (BASE, CLAIM, POWER_W, W_NULL, _map, auto_row, clopper_pearson)  # noqa: E402

#: the adhesion whose (nuisance-orthogonal) effect is the shift's direction: w~ 0.5, below the threshold
W_DIRECTION = POWER_W["w~ 0.5"]
THRESHOLDS = (1.0, 2.71, 5.41, 9.0)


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


def shift_direction() -> dict:
    """The unit shift direction δ̂ (deflection space, on the null curve's heights) and its ingredients: the w effect
    minus its least-squares projection on the nuisance effects (σ, contact height, offset, tilt)."""
    na = BASE["n_approach"]
    h0, d0 = _noiseless()
    cols = {}
    for name, change in (("w", {"adhesion_J_per_m2": W_DIRECTION}),
                         ("tension", {"tension_N_per_m": 1.02 * BASE["tension_N_per_m"]}),
                         ("contact", {"contact_height_m": 1.0e-6 + 1e-9})):
        h, d = _noiseless(**change)
        cols[name] = _on_grid(h0, h, d, na) - d0
    X = np.column_stack([cols["tension"], cols["contact"], np.ones_like(h0), h0 - h0.mean()])
    coef, *_ = np.linalg.lstsq(X, cols["w"], rcond=None)
    r = cols["w"] - X @ coef
    norm = float(np.linalg.norm(r))
    return {"height_m": h0, "direction": r / norm, "w_effect_norm_m": float(np.linalg.norm(cols["w"])),
            "orthogonal_norm_m": norm}


def _noise_sd():
    from pipeline.simulate import SimulationParameters, simulate_curve
    p = SimulationParameters(seed=0, adhesion_J_per_m2=W_NULL, **BASE)
    return float(simulate_curve(p)["truth"]["deflection_noise_m"])


def importance_weight(eps0, delta, noise):
    """p₀/p_δ at the noise ε₀ + δ (white Gaussian, sd ``noise``): exp(−ε₀·δ/n² − |δ|²/(2n²)), as its log."""
    return float(-np.dot(eps0, delta) / noise**2 - np.dot(delta, delta) / (2.0 * noise**2))


def level_one(args):
    """One shifted seed: simulate the null curve, add δ to its deflection noise, run the auto fit; the row has
    the log weight and the linear known-answer statistic."""
    seed, shift, direction = args
    from pipeline.fitting.adhesive import adhesive_data_from_processed
    from pipeline.simulate import SimulationParameters, process_simulated, simulate_curve, write_simulated
    p = SimulationParameters(seed=seed, adhesion_J_per_m2=W_NULL, **BASE)
    t0 = time.perf_counter()
    sim = simulate_curve(p)
    noise = float(sim["truth"]["deflection_noise_m"])
    eps0 = np.random.default_rng(seed).normal(0.0, noise, len(sim["height_m"]))   # the simulator's own draw
    u = np.asarray(direction, float)
    delta = shift * noise * u
    out = {"case": "shifted null", "seed": seed, "adhesion_J_per_m2": W_NULL, "shift": shift,
           "log_weight": importance_weight(eps0, delta, noise),
           "linear_statistic": float(max(0.0, np.dot(eps0 + delta, u) / noise)) ** 2,
           # the reconstruction check: the written signal minus the noiseless one is the simulator's noise
           "noise_reconstruction_error": float(np.max(np.abs(
               (np.asarray(sim["deflection_V"]) - p.baseline_offset_V - p.baseline_tilt_V_per_m
                * np.asarray(sim["height_m"])) * p.sensitivity_m_per_V - sim["truth"]["deflection_m"] - eps0)) / noise)}
    sim = {**sim, "deflection_V": np.asarray(sim["deflection_V"]) + delta / p.sensitivity_m_per_V}
    with tempfile.TemporaryDirectory() as d:
        try:
            csv, _ = write_simulated(Path(d) / f"s{seed}.csv", p, sim)
            pc, _ = process_simulated(csv)
            data = adhesive_data_from_processed(pc)
        except Exception as exc:   # recorded, counted as an error
            out.update(error=f"{type(exc).__name__}: {exc}")
            return out
    out["time_sim_s"] = time.perf_counter() - t0
    return auto_row(out, data)


def is_estimate(indicator, log_w) -> dict:
    """mean(1·W) and its standard error; the effective sample size of the weights on the event."""
    x = np.asarray(indicator, float) * np.exp(np.asarray(log_w, float))
    n = x.size
    est = float(x.mean())
    se = float(x.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    on = x[x > 0]
    ess = float(on.sum() ** 2 / np.sum(on**2)) if on.size else 0.0
    return {"estimate": est, "stderr": se, "n_event": int(np.count_nonzero(indicator)), "n": n,
            "ess_on_event": ess}


def summarise(rows, shift) -> dict:
    done = [r for r in rows if "include" in r]
    lw = np.array([r["log_weight"] for r in done], float)
    inc = np.array([r["include"] for r in done], bool)
    out = {"n_seeds": len(rows), "n_fitted": len(done), "n_errors": len(rows) - len(done),
           "errors": [(r["seed"], r["error"]) for r in rows if "error" in r],
           "statuses": {s: sum(1 for r in done if r["status"] == s) for s in sorted({r["status"] for r in done})},
           "shift": shift, "claim": CLAIM,
           "max_noise_reconstruction_error": float(max(r["noise_reconstruction_error"] for r in rows)),
           "level": is_estimate(inc, lw),
           "level_by_Z": is_estimate([r["include"] and r["by"] == "Z" for r in done], lw),
           "known_answer": [], "likelihood_ratio_exceedance": [],
           "median_fit_s": float(np.median([r["time_fit_s"] for r in done])) if done else None}
    lv = out["level"]
    out["level"]["z_vs_claim"] = (lv["estimate"] - CLAIM) / lv["stderr"] if lv["stderr"] > 0 else None
    L = np.array([r["linear_statistic"] for r in done], float)
    for c in THRESHOLDS:
        exact = 0.5 * float(stats.chi2.sf(c, 1))
        e = is_estimate(L > c, lw)
        out["known_answer"].append({"threshold": c, "exact": exact, **e,
                                    "z": (e["estimate"] - exact) / e["stderr"] if e["stderr"] > 0 else None})
        lr = np.array([r["likelihood_ratio"] if r.get("likelihood_ratio") is not None else -math.inf
                       for r in done], float)
        out["likelihood_ratio_exceedance"].append({"threshold": c, "regular_law": exact, **is_estimate(lr > c, lw)})
    thr = [r["likelihood_ratio_threshold"] for r in done if r.get("likelihood_ratio_threshold") is not None]
    out["threshold_quantiles"] = {q: float(np.quantile(thr, q)) for q in (0.0, 0.5, 1.0)} if thr else {}
    out["raw_inclusion"] = {"k": int(inc.sum()), "n": int(inc.size)}
    return out


def _p(x, d=3):
    return "–" if x is None or not math.isfinite(x) else f"{100 * x:.{d}f} %"


def render(doc) -> str:
    s = doc["summary"]
    lv = s["level"]
    L = ["# The false-inclusion level of `adhesion: auto`, by importance sampling", "",
         f"Generated by `{doc['command']}` (wall {doc['wall_s']:.0f} s; rows resumed {doc['n_rows_resumed']}; load "
         f"average at the end {doc['load_average_at_end'][0]:.1f} on 2 shared cores). Method and estimator: the "
         "module docstring of `benchmarks/adhesion_level.py`.", "",
         f"Curves and fit: those of `adhesion_choice`'s null part (σ̃ 0.97, R_pore 60 nm, w = 0, 500 + 500 points, "
         f"κ fixed, `fit_adhesive_joint(adhesion='auto')`), each seed's thermal noise drawn with its mean shifted by "
         f"δ, |δ|/n = {s['shift']:g}, along the w̃ 0.5 effect made orthogonal to σ, contact, offset and tilt "
         f"(its norm {doc['direction']['orthogonal_norm_m'] / doc['noise_m']:.2f} n of the unprojected "
         f"{doc['direction']['w_effect_norm_m'] / doc['noise_m']:.2f} n). Seeds fitted {s['n_fitted']} / "
         f"{s['n_seeds']}; statuses {s['statuses']}; median fit {s['median_fit_s']:.1f} s; noise reconstruction "
         f"error ≤ {s['max_noise_reconstruction_error']:.1e} n.", "",
         "## The level", "",
         "| quantity | estimate | stderr | kept seeds (shifted) | effective sample size on the event | claim |",
         "|---|---|---|---|---|---|",
         f"| P(w kept, w = 0) | **{_p(lv['estimate'])}** | {_p(lv['stderr'])} | {lv['n_event']} / {lv['n']} | "
         f"{lv['ess_on_event']:.1f} | {_p(s['claim'])} (z = {lv['z_vs_claim']:+.2f}) |",
         f"| of it kept by the pull-off Z | {_p(s['level_by_Z']['estimate'])} | {_p(s['level_by_Z']['stderr'])} | "
         f"{s['level_by_Z']['n_event']} | {s['level_by_Z']['ess_on_event']:.1f} | |", "",
         "## Known-answer check (same seeds and weights): the linear one-sided statistic along δ̂", "",
         "| c | exact ½·P(χ²₁ > c) | importance-sampled | stderr | z |", "|---|---|---|---|---|"]
    for k in s["known_answer"]:
        L.append(f"| {k['threshold']:g} | {_p(k['exact'])} | {_p(k['estimate'])} | {_p(k['stderr'])} | "
                 f"{k['z']:+.2f} |")
    L += ["", "## P(Δχ² > c) of the fits' likelihood ratio under w = 0 (same weights)", "",
          "| c | regular law ½·P(χ²₁ > c) | importance-sampled | stderr | shifted seeds above c | effective sample size |",
          "|---|---|---|---|---|---|"]
    for k in s["likelihood_ratio_exceedance"]:
        L.append(f"| {k['threshold']:g} | {_p(k['regular_law'])} | {_p(k['estimate'])} | {_p(k['stderr'])} | "
                 f"{k['n_event']} | {k['ess_on_event']:.1f} |")
    tq = s["threshold_quantiles"]
    if tq:
        L += ["", f"Thresholds used by the choice on the shifted seeds (min / median / max): {tq[0.0]:.2f} / "
              f"{tq[0.5]:.2f} / {tq[1.0]:.2f}."]
    if s["errors"]:
        L += ["", "Errors: " + "; ".join(f"seed {a}: {b}" for a, b in s["errors"])]
    return "\n".join(L) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--shift", type=float, default=3.2)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", default="reports")
    ap.add_argument("--resume", default=None, help="a JSON-lines file of finished rows: read and appended to")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    sd = shift_direction()
    noise = _noise_sd()
    done, log = {}, None
    if a.resume:
        rp = Path(a.resume)
        if rp.exists():
            for line in rp.read_text().splitlines():
                if line.strip():
                    e = json.loads(line)
                    done[json.dumps(e["key"])] = e["row"]
        log = rp.open("a")
    n_resumed = len(done)
    # the job key holds the seed and the shift only (the direction is recomputed: deterministic)
    jobs = [(s, a.shift) for s in range(a.seeds)]
    rows = _map(_Job([float(x) for x in sd["direction"]]), jobs, a.workers, done, log, "level")
    doc = {"command": f"python benchmarks/adhesion_level.py --seeds {a.seeds} --shift {a.shift:g} --workers "
                      f"{a.workers}", "base": BASE, "noise_m": noise,
           "direction": {k: v for k, v in sd.items() if k.endswith("_m")}, "wall_s": time.perf_counter() - t0,
           "n_rows_resumed": n_resumed, "load_average_at_end": os.getloadavg(),
           "summary": summarise(rows, a.shift), "rows": rows}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "adhesion_level.json").write_text(json.dumps(doc, indent=1, default=str))
    (out / "adhesion_level.md").write_text(render(doc))
    print(render(doc))
    return 0


@dataclasses.dataclass(frozen=True)
class _Job:
    """level_one with the direction bound (picklable for the process pool)."""
    direction: list

    def __call__(self, job):
        return level_one((job[0], job[1], self.direction))


if __name__ == "__main__":
    sys.exit(main())
