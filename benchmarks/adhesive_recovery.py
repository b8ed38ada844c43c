"""Recovery of σ and w by the adhesive-tip strategy on simulated raw curves (many seeds).

End to end for every seed: ``pipeline.simulate`` writes the raw file (piezo height, deflection in V,
baseline offset and tilt, thermal noise, cantilever jumps) -> the pipeline reads, calibrates,
corrects the baseline -> ``adhesive_data_from_processed`` -> ``fit_adhesive`` with the start search
(nothing about the truth is passed to the fit).  Also the pull-off inversion with σ known.

Writes reports/adhesive_recovery.json and .md: per case the bias (mean error / mean stderr), the
coverage of the 2-stderr intervals, the median time and every seed's numbers.

The acceptance of issue 5, asserted per case and quantity (the exit status is 1 when one fails):
* bias: the mean error is consistent with |bias| <= BIAS_FRACTION mean stderr at 99 % confidence, i.e.
  |mean error| <= BIAS_FRACTION * mean stderr + 2.576 * sd(error) / sqrt(n);
* coverage: the number of seeds whose |error| <= 2 stderr lies in the range a binomial with a coverage
  probability in 90-98 % gives at 99 % confidence: from the 0.5 % quantile at 90 % to the 99.5 % quantile at
  98 % (20 seeds: 14-20).  Every seed counts: a fit without a usable result (status failed or not_converged,
  or no stderr) counts as not covering.
A quantity without any result (the pull-off inversion where the retraction has no adhesion minimum) is "n/a".

    python benchmarks/adhesive_recovery.py [--seeds 20] [--workers 2] [--out reports]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from recovery_verdict import BIAS_FRACTION, verdict  # noqa: E402  (the acceptance rule of issue 5)

KT20 = 20 * 1.380649e-23 * 298.15
BASE = dict(tip_radius_m=20e-9, pore_radius_m=60e-9, bending_rigidity_J=KT20, spring_constant_N_per_m=0.02,
            approach_distance_m=150e-9, max_indentation_m=80e-9, max_force_N=150e-12, n_approach=1000,
            n_retract=1000)
CASES = {
    # sigma~ = 0.97, w~ = 3.4: adhesion peak ~ -40 pN, no jumps at k_c~ = 31
    "moderate adhesion": dict(tension_N_per_m=0.2e-3, adhesion_J_per_m2=0.35e-3),
    # w~ = 1.0 < w_thr(sigma~ = 1) = 1.19: no hysteresis, no adhesion peak
    "weak adhesion (below the hysteresis threshold)": dict(tension_N_per_m=0.2e-3, adhesion_J_per_m2=0.103e-3),
    # sigma~ = 4.9, R_pore/lambda = 6.6, w~ = 4.9
    "higher tension": dict(tension_N_per_m=1.0e-3, adhesion_J_per_m2=0.5e-3),
    # sigma~ = 100, R_pore/lambda = 30 (multiple shooting), w~ = 60: at this tension w must be of the order of
    # sigma to show in the curve
    "high tension (R_pore/lambda 30)": dict(tension_N_per_m=20.6e-3, adhesion_J_per_m2=6.0e-3, max_force_N=400e-12),
}


def one(args):
    case, seed = args
    from pipeline.simulate import SimulationParameters, process_simulated, write_simulated
    from pipeline.fitting.adhesive import adhesion_from_pull_off, adhesive_data_from_processed, fit_adhesive
    truth = CASES[case]
    p = SimulationParameters(seed=seed, **{**BASE, **truth})
    out = {"case": case, "seed": seed}
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        try:
            csv, js = write_simulated(Path(d) / "c.csv", p)
        except Exception as exc:
            out["error"] = f"simulation: {exc}"
            return out
        side = json.loads(Path(js).read_text())
        pc, _ = process_simulated(csv)
        try:
            data = adhesive_data_from_processed(pc)
        except Exception as exc:
            out["error"] = f"data: {exc}"
            return out
        t1 = time.perf_counter()
        rec = fit_adhesive(data, bending_rigidity_J=KT20)
        out.update(time_fit_s=time.perf_counter() - t1, status=rec.status, message=rec.message,
                   tension=rec.tension_N_per_m, tension_stderr=rec.tension_N_per_m_stderr,
                   adhesion=rec.adhesion_J_per_m2, adhesion_stderr=rec.adhesion_J_per_m2_stderr,
                   redchi=rec.redchi, corr=rec.correlations.get("tension:adhesion"), chisqr=rec.chisqr,
                   nfev=rec.nfev, runs_chisqr=[r["chisqr"] for r in rec.settings.get("runs", [])],
                   chosen_run=rec.settings.get("chosen_run"),
                   probe_restarts=sum(bool(q.get("restart")) for q in rec.settings.get("probe_rounds", [])),
                   stages=[{k: st.get(k) for k in ("dt", "kept", "shift_over_stderr", "chisqr")}
                           for st in rec.settings.get("stages", [])],
                   true_pull_off_N=side["derived"]["pull_off_force_N"], data_pull_off_N=data.pull_off_force_N)
        t2 = time.perf_counter()
        if not math.isfinite(data.pull_off_force_N):   # no adhesion minimum in the retraction (weak adhesion)
            out.update(pulloff_status="no pull-off", pulloff_w=None, pulloff_w_stderr=None,
                       time_pulloff_s=0.0, time_total_s=time.perf_counter() - t0)
            return out
        po = adhesion_from_pull_off(data.pull_off_force_N, truth["tension_N_per_m"], KT20, BASE["tip_radius_m"],
                                    BASE["pore_radius_m"], BASE["spring_constant_N_per_m"],
                                    side["derived"]["max_indentation_m"],
                                    pull_off_force_stderr_N=data.pull_off_force_stderr_N)
        out.update(pulloff_status=po.status, pulloff_w=po.adhesion_J_per_m2, pulloff_w_stderr=po.adhesion_J_per_m2_stderr,
                   time_pulloff_s=time.perf_counter() - t2, time_total_s=time.perf_counter() - t0)
    return out


UNUSABLE = ("failed", "not_converged")


def summarise(rows, truth, key, ekey, n_seeds=None):
    """Bias and coverage over the seeds with a usable value and stderr; the coverage count is out of
    ``n_seeds`` (every seed; default len(rows)): a seed without a usable result does not cover."""
    n_seeds = len(rows) if n_seeds is None else n_seeds
    ok = [r for r in rows if r.get(key) is not None and r.get(ekey) and r.get("status") not in UNUSABLE]
    if not ok:
        return {"n": 0, "n_seeds": n_seeds, "verdict": "n/a"}
    return verdict([r[key] - truth for r in ok], [r[ekey] for r in ok], n_seeds=n_seeds)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="reports")
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    ap.add_argument("--from-rows", default=None, help="summarise the rows of an earlier (possibly interrupted) run's "
                    "adhesive_recovery.rows.jsonl instead of fitting")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if a.from_rows:
        rows = [json.loads(x) for x in Path(a.from_rows).read_text().splitlines() if x.strip()]
        rows = [r for r in rows if r["case"] in a.cases]
        a.seeds = min(sum(1 for r in rows if r["case"] == c) for c in a.cases)
        rows = [r for r in rows if r["seed"] < a.seeds]
        wall = sum(r.get("time_total_s", 0.0) for r in rows)
    else:
        # seed-major order, every row appended as it finishes: an interrupted run still covers every case
        jobs = [(c, s) for s in range(a.seeds) for c in a.cases]
        rows_path = out / "adhesive_recovery.rows.jsonl"
        rows_path.write_text("")
        rows = []
        with ProcessPoolExecutor(a.workers) as ex:
            for r in ex.map(one, jobs):
                rows.append(r)
                with rows_path.open("a") as fh:
                    fh.write(json.dumps(r, default=str) + "\n")
                print(f"{time.perf_counter() - t0:7.0f} s  {r['case']}  seed {r['seed']}: {r.get('status', r.get('error'))}"
                      f"  fit {r.get('time_fit_s', float('nan')):.1f} s", flush=True)
        wall = time.perf_counter() - t0
    load = os.getloadavg()
    summary = {}
    for c in a.cases:
        rr = [r for r in rows if r["case"] == c]
        fitted = rr
        tr = CASES[c]
        summary[c] = {"truth": tr, "n_seeds": len(rr), "n_ok": sum(1 for r in rr if r.get("status") == "ok"),
                      "statuses": {s: sum(1 for r in rr if r.get("status", "error") == s)
                                   for s in sorted({r.get("status", "error") for r in rr})},
                      "tension": summarise(fitted, tr["tension_N_per_m"], "tension", "tension_stderr"),
                      "adhesion": summarise(fitted, tr["adhesion_J_per_m2"], "adhesion", "adhesion_stderr"),
                      "pull_off_inversion": summarise([{**r, "status": "ok"} for r in rr
                                                       if r.get("pulloff_status") == "ok"],
                                                      tr["adhesion_J_per_m2"], "pulloff_w", "pulloff_w_stderr",
                                                      n_seeds=sum(1 for r in rr if r.get("pulloff_status")
                                                                  not in (None, "no pull-off"))),
                      "pull_off_statuses": {s: sum(1 for r in rr if r.get("pulloff_status") == s)
                                            for s in sorted({str(r.get("pulloff_status")) for r in rr})},
                      "median_fit_s": float(np.median([r["time_fit_s"] for r in rr if "time_fit_s" in r]))
                      if any("time_fit_s" in r for r in rr) else None,
                      "median_pulloff_s": float(np.median([r["time_pulloff_s"] for r in rr if "time_pulloff_s" in r]))
                      if any("time_pulloff_s" in r for r in rr) else None}
    doc = {"seeds": a.seeds, "workers": a.workers, "wall_s": wall, "load_average_at_end": load, "base": BASE,
           "summary": summary, "rows": rows}
    (out / "adhesive_recovery.json").write_text(json.dumps(doc, indent=1, default=str))
    L = ["# Adhesive-tip recovery on simulated raw curves", "",
         f"Generated by `python benchmarks/adhesive_recovery.py --seeds {a.seeds}` ({a.workers} workers, wall "
         f"{wall:.0f} s{' (sum of the seeds’ times; summarised from the rows file with --from-rows)' if a.from_rows else ''}, "
         f"load average at the end {load[0]:.1f}). Geometry: R_tip 20 nm, R_pore 60 nm, κ = 20 k_BT "
         "(fixed in the fit), k_c 0.02 N/m, thermal noise (~9 pN), trigger 150 pN, 1000 + 1000 points, baseline "
         "offset and tilt. Every seed end to end: raw file -> pipeline -> `fit_adhesive` with its start search "
         "(no truth passed). Bias = mean error / mean stderr; coverage = fraction of seeds whose |error| ≤ 2 stderr "
         "(target 90–98 %). Pull-off inversion: w from the data's pull-off force (local polynomial fit around "
         "the adhesion minimum, pipeline/pulloff.py) with σ known.", "",
         f"Asserted (exit status 1 when a row fails): bias — |mean error| ≤ {BIAS_FRACTION:g} mean stderr + "
         "2.576 sd(error)/√n (consistent with |bias| ≤ "
         f"{BIAS_FRACTION:g} stderr at 99 %; the limit column, in mean stderr); coverage — the count of covering seeds "
         "within the range a binomial with coverage probability 90–98 % gives at 99 % (0.5 % quantile at 90 %, "
         "99.5 % quantile at 98 %; computed with scipy.stats.binom for the number of seeds); a seed without a usable "
         "fit (failed, not_converged, no stderr) counts as not covering. n = seeds with a usable fit.", "",
         "| case | quantity | truth | n / seeds (ok) | bias/stderr | limit | scatter/stderr | covered (range) | "
         "coverage 2σ | verdict | median time |",
         "|---|---|---|---|---|---|---|---|---|---|---|"]
    for c, s in summary.items():
        for q, tk, unit, fac in (("tension", "tension_N_per_m", "mN/m", 1e3), ("adhesion", "adhesion_J_per_m2", "mJ/m²", 1e3),
                                 ("pull_off_inversion", "adhesion_J_per_m2", "mJ/m²", 1e3)):
            m = s[q]
            n_ok = s["n_ok"] if q != "pull_off_inversion" else m["n"]
            if not m.get("n"):
                L.append(f"| {c} | {q} | {s['truth'][tk] * fac:.4g} {unit} | 0 / {m['n_seeds']} | – | – | – | – | – | "
                         f"n/a | – |")
                continue
            t = s["median_pulloff_s"] if q == "pull_off_inversion" else s["median_fit_s"]
            fm = lambda v, f: "–" if v is None else format(v, f)
            L.append(f"| {c} | {q} | {s['truth'][tk] * fac:.4g} {unit} | {m['n']} / {m['n_seeds']} ({n_ok}) | "
                     f"{fm(m['bias_over_stderr'], '+.2f')} | {m['bias_limit_over_stderr']:.2f} | "
                     f"{fm(m['scatter_over_stderr'], '.2f')} | {m['covered']} ({m['coverage_count_range'][0]}–"
                     f"{m['coverage_count_range'][1]}) | {100 * m['coverage_2se']:.0f} % | "
                     f"{m['verdict']}{'' if m['bias_ok'] else ' (bias)'}{'' if m['coverage_ok'] else ' (coverage)'} | "
                     f"{fm(t, '.1f')} s |")
    L += ["", "Statuses of the fits per case: " + "; ".join(f"{c}: {s['statuses']}" for c, s in summary.items()),
          "", "Pull-off inversion statuses: " + "; ".join(f"{c}: {s['pull_off_statuses']}" for c, s in summary.items()),
          ""]
    restarted = {c: sum(1 for r in rows if r["case"] == c and (r.get("probe_restarts") or 0) > 0) for c in a.cases}
    polished = {c: sum(1 for r in rows if r["case"] == c and len(r.get("stages") or []) > 1) for c in a.cases}
    at_fit_dt = {c: sum(1 for r in rows if r["case"] == c and len(r.get("stages") or []) > 1
                        and r["stages"][-1]["dt"] != r["stages"][0]["dt"]) for c in a.cases}
    L += ["Seeds whose fit restarted from a probe lower than a run's minimum (pipeline.fitting.adhesive."
          "_fit_with_restarts): " + "; ".join(f"{c}: {n}" for c, n in restarted.items()), "",
          "Seeds whose coarse stage (dt COARSE_DT) was polished because its numerical error moved σ or w by more than "
          "SOLVER_SHIFT_MAX stderr (pipeline.fitting.adhesive._staged: on a new grid at COARSE_DT, or at FIT_DT; the "
          "others report the coarse stage): " + "; ".join(f"{c}: {n} ({at_fit_dt[c]} at FIT_DT)"
                                                          for c, n in polished.items()), ""]
    fails = [(c, q) for c, s in summary.items() for q in ("tension", "adhesion", "pull_off_inversion")
             if s[q]["verdict"] == "FAIL"]
    L += ["Verdict: " + ("every asserted row passes" if not fails else
                         "FAIL: " + "; ".join(f"{c} / {q}" for c, q in fails)), ""]
    doc["failures"] = fails
    (out / "adhesive_recovery.json").write_text(json.dumps(doc, indent=1, default=str))
    (out / "adhesive_recovery.md").write_text("\n".join(L) + "\n")
    print("\n".join(L))
    return 1 if fails else 0


if __name__ == "__main__":
    raise SystemExit(main())
