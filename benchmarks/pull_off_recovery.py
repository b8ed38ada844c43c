"""Pull-off force from simulated raw curves: the local-fit estimator (pipeline.pulloff) against the lowest
7-point moving average, and the pull-off inversion w(F_pull-off) with σ known.

End to end for every seed: ``pipeline.simulate`` writes the raw file (thermal noise, baseline offset and
tilt, cantilever jumps) -> the pipeline reads, calibrates and corrects the baseline ->
``adhesive_data_from_processed`` -> ``AdhesiveData.pull_off`` (the estimator).  The truth is the
noise-free pull-off of the simulator's sidecar.  Bias = mean error / mean stderr; scatter = standard
deviation of the errors / mean stderr (1 for an honest stderr); coverage of ±2 stderr.

Writes reports/pull_off_recovery.json and .md.

    python benchmarks/pull_off_recovery.py [--seeds 40] [--inversion-seeds 8] [--workers 2] [--out reports]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

KT20 = 20 * 1.380649e-23 * 298.15
BASE = dict(tip_radius_m=20e-9, pore_radius_m=60e-9, bending_rigidity_J=KT20, tension_N_per_m=0.2e-3,
            spring_constant_N_per_m=0.02, approach_distance_m=150e-9, max_indentation_m=80e-9,
            max_force_N=150e-12, n_approach=1000, n_retract=1000)
CASES = {
    "moderate adhesion (w 0.35 mJ/m², k_c 0.02 N/m)": dict(adhesion_J_per_m2=0.35e-3),
    "stronger adhesion (w 0.6 mJ/m², k_c 0.02 N/m)": dict(adhesion_J_per_m2=0.6e-3),
    "soft cantilever (w 0.35 mJ/m², k_c 0.005 N/m)": dict(adhesion_J_per_m2=0.35e-3, spring_constant_N_per_m=0.005),
}


def one(args):
    case, seed, invert = args
    from pipeline.simulate import SimulationParameters, process_simulated, write_simulated
    from pipeline.fitting.adhesive import adhesion_from_pull_off, adhesive_data_from_processed
    par = dict(BASE, **CASES[case])
    out = {"case": case, "seed": seed}
    with tempfile.TemporaryDirectory() as d:
        p = SimulationParameters(seed=seed, **par)
        csv, js = write_simulated(Path(d) / "c.csv", p)
        side = json.loads(Path(js).read_text())
        pc, _ = process_simulated(csv)
        data = adhesive_data_from_processed(pc)
    po = data.pull_off
    fr = data.force_retract_N
    out.update(true_N=side["derived"]["pull_off_force_N"], status=po.status, estimate_N=po.force_N,
               stderr_N=data.pull_off_force_stderr_N, fit_stderr_N=po.stderr_N,
               baseline_stderr_N=data.baseline_stderr_N(po.height_m) if po.success else None,
               n_points=po.n_points, noise_N=data.noise_N,
               moving_min_N=float(np.min(np.convolve(fr, np.ones(7) / 7, "valid"))))
    if invert and po.success:
        t0 = time.perf_counter()
        r = adhesion_from_pull_off(po.force_N, par["tension_N_per_m"], KT20, par["tip_radius_m"], par["pore_radius_m"],
                                   par["spring_constant_N_per_m"], side["derived"]["max_indentation_m"],
                                   pull_off_force_stderr_N=data.pull_off_force_stderr_N)
        out.update(inversion_status=r.status, w=r.adhesion_J_per_m2, w_stderr=r.adhesion_J_per_m2_stderr,
                   w_true=par["adhesion_J_per_m2"], inversion_s=time.perf_counter() - t0)
    return out


def _stats(err, se):
    err, se = np.asarray(err, float), np.asarray(se, float)
    if err.size < 2:
        return None
    return {"n": int(err.size), "bias_over_stderr": float(err.mean() / se.mean()),
            "scatter_over_stderr": float(err.std(ddof=1) / se.mean()),
            "coverage_2se": float(np.mean(np.abs(err) <= 2 * se)), "mean_stderr": float(se.mean())}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=40)
    ap.add_argument("--inversion-seeds", type=int, default=8, help="seeds per case that also run the inversion")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="reports")
    a = ap.parse_args(argv)
    jobs = [(c, s, s < a.inversion_seeds) for c in CASES for s in range(a.seeds)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.workers) as ex:
        rows = list(ex.map(one, jobs))
    wall = time.perf_counter() - t0
    summary = {}
    for c in CASES:
        rr = [r for r in rows if r["case"] == c]
        ok = [r for r in rr if r["status"] in ("ok", "edge")]
        inv = [r for r in rr if r.get("inversion_status") == "ok"]
        ma_se = [r["noise_N"] / math.sqrt(7) for r in ok]
        summary[c] = {
            "n_seeds": len(rr), "statuses": {s: sum(r["status"] == s for r in rr) for s in sorted({r["status"] for r in rr})},
            "local_fit": _stats([r["estimate_N"] - r["true_N"] for r in ok], [r["stderr_N"] for r in ok]),
            "local_fit_without_baseline_error": _stats([r["estimate_N"] - r["true_N"] for r in ok],
                                                       [r["fit_stderr_N"] for r in ok]),
            "moving_min": _stats([r["moving_min_N"] - r["true_N"] for r in ok], ma_se),
            "inversion": _stats([r["w"] - r["w_true"] for r in inv], [r["w_stderr"] for r in inv]),
            "inversion_statuses": {s: sum(r.get("inversion_status") == s for r in rr)
                                   for s in sorted({r["inversion_status"] for r in rr if "inversion_status" in r})},
            "median_inversion_s": float(np.median([r["inversion_s"] for r in inv])) if inv else None}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"seeds": a.seeds, "inversion_seeds": a.inversion_seeds, "workers": a.workers, "wall_s": wall,
           "load_average_at_end": os.getloadavg(), "base": BASE, "summary": summary, "rows": rows}
    tmp = out / "pull_off_recovery.json.tmp"
    tmp.write_text(json.dumps(doc, indent=1, default=str))
    tmp.replace(out / "pull_off_recovery.json")
    fm = lambda v, f: "–" if v is None else format(v, f)
    L = ["# Pull-off force from simulated raw curves", "",
         f"Generated by `python benchmarks/pull_off_recovery.py --seeds {a.seeds} --inversion-seeds "
         f"{a.inversion_seeds}` ({a.workers} workers, wall {wall:.0f} s). R_tip 20 nm, R_pore 60 nm, σ 0.2 mN/m, "
         "κ 20 k_BT, thermal noise, 1000 + 1000 points, baseline offset and tilt; end to end from the raw file. "
         "Truth: the simulator's noise-free pull-off. Bias = mean error / mean stderr, scatter = sd(error) / mean "
         "stderr (1 for an honest stderr), coverage of ±2 stderr. `local fit` = `pipeline.pulloff` (the "
         "estimator) with its stderr combined with the subtracted baseline line's stderr at the pull-off height "
         "(`AdhesiveData.pull_off_force_stderr_N`); `local fit without baseline error` = the same estimates "
         "against the local fit's stderr alone; `moving min` = the lowest 7-point moving average with stderr noise/√7 (the previous "
         "estimator); `inversion` = w from the local-fit pull-off with σ and κ known "
         "(`adhesion_from_pull_off`).", "",
         "| case | estimator | n | bias/stderr | scatter/stderr | coverage 2σ | mean stderr |",
         "|---|---|---|---|---|---|---|"]
    for c, s in summary.items():
        for k, unit, fac in (("local_fit", "pN", 1e12), ("local_fit_without_baseline_error", "pN", 1e12),
                             ("moving_min", "pN", 1e12), ("inversion", "mJ/m²", 1e3)):
            m = s[k]
            if m is None:
                L.append(f"| {c} | {k.replace('_', ' ')} | 0 | – | – | – | – |")
                continue
            L.append(f"| {c} | {k.replace('_', ' ')} | {m['n']} | {m['bias_over_stderr']:+.2f} | "
                     f"{m['scatter_over_stderr']:.2f} | {100 * m['coverage_2se']:.0f} % | "
                     f"{m['mean_stderr'] * fac:.3g} {unit} |")
    L += ["", "Estimator statuses: " + "; ".join(f"{c}: {s['statuses']}" for c, s in summary.items()),
          "", "Inversion statuses: " + "; ".join(f"{c}: {s['inversion_statuses']} (median "
                                                 f"{fm(s['median_inversion_s'], '.1f')} s)" for c, s in summary.items()), ""]
    tmp = out / "pull_off_recovery.md.tmp"
    tmp.write_text("\n".join(L) + "\n")
    tmp.replace(out / "pull_off_recovery.md")
    print("\n".join(L))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
