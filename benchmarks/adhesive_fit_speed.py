"""Time of one adhesive-tip fit, this checkout against a baseline checkout, on the same data in the same run.

One simulated raw curve per case (written once by this checkout's ``pipeline.simulate``; both sides read the
same file): ``fit_adhesive`` from fixed start values (30 % off; best of ``--repeats``) and with its start
search (best of ``--search-repeats``; on a checkout with ``workers`` also with the search's rows on 2 processes),
each side's default step (staged where the checkout has COARSE_DT, else FIT_DT).  Each side runs in its own subprocess (``PYTHONPATH`` = the
checkout), one after the other, never in parallel.  Ratios, not absolute times, are what this loaded 2-core
machine can quote.  Accuracy: the difference of the fitted σ and w between the two sides in units of their
stderr, and the path error each fit measured at its result against its reference step (settings["solver"]).

The high-tension case (R_pore/λ ≈ 30) runs with the fit's bound on σ at ``nanodrum.origin.MAX_PORE_OVER_LAMBDA``
(the value of ``pipeline.fitting.adhesive.MAX_FIT_PORE_OVER_LAMBDA`` since the fit accepts the multiple-shooting
range; a baseline checkout with the older bound 8 gets it raised at run time in its worker) — the solver side
of issue 5's "R_pore/λ > 30": a baseline whose engine refuses there shows its refusal.

A second table times the branch engine alone (``origin_branch`` cold, then 8 warm starts with σ̃, w̃ moved by
1 %, as inside a fit) for single and multiple shooting, and its force error against multiple shooting at
dt = REFERENCE_DT / 4 at the same nodes.

    python benchmarks/adhesive_fit_speed.py [--repeats 2] [--out reports] [--baseline /path/to/old/checkout]
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

KT20 = 20 * 1.380649e-23 * 298.15
BASE = dict(tip_radius_m=20e-9, pore_radius_m=60e-9, bending_rigidity_J=KT20, spring_constant_N_per_m=0.02,
            approach_distance_m=150e-9, max_indentation_m=80e-9, max_force_N=150e-12, n_approach=1000,
            n_retract=1000, seed=1)
CASES = {"moderate adhesion (σ̃ 0.97, w̃ 3.4, R_pore/λ 2.9)": dict(tension_N_per_m=0.2e-3, adhesion_J_per_m2=0.35e-3),
         "higher tension (σ̃ 4.9, w̃ 4.9, R_pore/λ 6.6)": dict(tension_N_per_m=1.0e-3, adhesion_J_per_m2=0.5e-3),
         "high tension, large pore (σ̃ 8.8, w̃ 9.8, R_pore/λ 30)": dict(tension_N_per_m=1.8e-3, adhesion_J_per_m2=2.0e-3,
                                                                       pore_radius_m=200e-9, max_force_N=400e-12),
         # the recovery's R_pore/λ 30 case (benchmarks/adhesive_recovery.py): its start search is extended to 8 × 9
         # grid points by the curve's own estimates
         "high tension, small pore (σ̃ 100, w̃ 58, R_pore/λ 30)": dict(tension_N_per_m=20.6e-3,
                                                                      adhesion_J_per_m2=6.0e-3, max_force_N=400e-12)}
BRANCH_CASES = [(0.97, 3.4, 3.0, 6.0), (4.9, 4.9, 3.0, 20.0), (100.0, 130.0, 3.0, 100.0)]


def _simulate(d: Path):
    from pipeline.simulate import SimulationParameters, write_simulated
    out = {}
    for i, (case, truth) in enumerate(CASES.items()):
        p = {**BASE, **truth}
        csv, _ = write_simulated(d / f"case{i}.csv", SimulationParameters(**p))
        out[case] = {"csv": str(csv), "truth": truth}
    return out


def _worker(spec_path: str, out_path: str):
    """Fits of every case with whatever nanodrum/pipeline this interpreter imports."""
    import nanodrum
    import pipeline.fitting.adhesive as A
    from pipeline.simulate import process_simulated
    spec = json.loads(Path(spec_path).read_text())
    try:
        from nanodrum.origin import MAX_PORE_OVER_LAMBDA
    except ImportError:
        MAX_PORE_OVER_LAMBDA = 25.0
    rows = []
    for case, c in spec["cases"].items():
        pc, _ = process_simulated(c["csv"])
        data = A.adhesive_data_from_processed(pc)
        truth = c["truth"]
        bound = A.MAX_FIT_PORE_OVER_LAMBDA
        if data.pore_radius_m * (truth["tension_N_per_m"] / KT20) ** 0.5 > 0.9 * bound:
            A.MAX_FIT_PORE_OVER_LAMBDA = MAX_PORE_OVER_LAMBDA
        starts = {"start values": dict(tension_N_per_m=1.3 * truth["tension_N_per_m"],
                                       adhesion_J_per_m2=0.7 * truth["adhesion_J_per_m2"]),
                  "start search": {}}
        if "workers" in inspect.signature(A.fit_adhesive).parameters:  # the search's rows on 2 processes
            starts["start search, 2 workers"] = {"workers": 2}
        for mode, kw in starts.items():
            times, rec = [], None
            for _ in range(spec["repeats"] if mode == "start values" else spec["search_repeats"]):
                t0, c0 = time.perf_counter(), time.process_time()
                rec = A.fit_adhesive(data, bending_rigidity_J=KT20, **kw)
                times.append((time.perf_counter() - t0, time.process_time() - c0))
            best = min(times)
            rows.append({"case": case, "start": mode, "time_s": best[0], "cpu_s": best[1], "times_s": times,
                         "status": rec.status, "message": rec.message, "tension": rec.tension_N_per_m,
                         "tension_stderr": rec.tension_N_per_m_stderr, "adhesion": rec.adhesion_J_per_m2,
                         "adhesion_stderr": rec.adhesion_J_per_m2_stderr,
                         "n_branches": rec.settings.get("n_branches"), "n_cold": rec.settings.get("n_cold_starts"),
                         "search_starts": [{k: st.get(k) for k in ("sigma", "w", "race_chisqr", "race_nfev",
                                                                    "race_stopped_by", "chisqr", "continued", "chosen")}
                                           for st in rec.settings.get("search_starts", [])],
                         "solver": rec.settings.get("solver"), "stages": rec.settings.get("stages"),
                         "nfev": rec.nfev, "fit_bound_pore_over_lambda": A.MAX_FIT_PORE_OVER_LAMBDA})
        A.MAX_FIT_PORE_OVER_LAMBDA = bound
    Path(out_path).write_text(json.dumps({"nanodrum": nanodrum.__file__, "rows": rows}, default=str))


def _branch_table():
    """Branch engine alone: cold + 8 warm starts (σ̃, w̃ moved by 1 %), single vs multiple shooting."""
    import numpy as np
    from scipy.interpolate import CubicSpline
    from pipeline.fitting.adhesive import FIT_DT, REFERENCE_DT
    from nanodrum.origin import origin_branch
    out = []
    for s, w, R, fmax in BRANCH_CASES:
        ratio = R * s ** 0.5
        for method in ("single", "multiple"):
            if method == "single" and ratio > 8:
                out.append({"case": (s, w, R), "ratio": ratio, "method": method, "status": "refused (R_pore/λ > 8)"})
                continue
            rng = np.random.default_rng(0)
            t0 = time.perf_counter()
            br = origin_branch(s, w, R, fmax, refine=False, dt=FIT_DT, method=method)
            t_cold = time.perf_counter() - t0
            g, tw, nf = br, [], []
            for _ in range(8):
                d = 1e-2 * rng.standard_normal(2)
                t0 = time.perf_counter()
                b = origin_branch(s * (1 + d[0]), w * (1 + d[1]), R, fmax, guess=g, dt=FIT_DT, refine=False,
                                  method=method)
                tw.append(time.perf_counter() - t0)
                nf.append(b.nfev)
                g = b if b.success else g
            # force error of the cold branch at its nodes against multiple shooting at dt = REFERENCE_DT/4
            rb = origin_branch(s, w, R, fmax, refine=False, dt=REFERENCE_DT / 4, method="multiple")
            sol = rb.solver()
            uu = br.u[(br.u >= rb.u[0]) & (br.u <= rb.u[-1])]
            aux = sol.decode(uu, CubicSpline(rb.u, sol.encode(rb.u, rb._aux), axis=0)(uu))
            f_ref, _, conv, _, _ = sol.newton(uu, rb.splines()[1](uu), aux, 1e-11)
            f_br = br.splines()[1](uu)  # = br.f at its nodes
            err = float(np.max(np.abs(f_ref[conv] - f_br[conv]) / (1 + np.abs(f_ref[conv])))) if conv.any() else None
            out.append({"case": (s, w, R), "ratio": ratio, "method": method, "status": br.status,
                        "n_points": int(br.u.size), "n_segments": br.n_segments, "cold_s": t_cold,
                        "warm_s": float(np.mean(tw)), "warm_lanes": float(np.mean(nf)), "rel_force_error": err,
                        "error_checked_points": int(conv.sum())})
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--search-repeats", type=int, default=1, help="repeats of the fits with the start search")
    ap.add_argument("--out", default="reports")
    ap.add_argument("--baseline", default=None, help="checkout to compare with (e.g. git worktree add /tmp/base REV)")
    ap.add_argument("--worker", nargs=2, metavar=("SPEC", "OUT"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        _worker(*a.worker)
        return 0
    here = Path(__file__).resolve().parents[1]
    sides = {"new": here}
    if a.baseline:
        sides = {"baseline": Path(a.baseline).resolve(), "new": here}
    results = {}
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        spec = {"cases": _simulate(d), "repeats": a.repeats, "search_repeats": a.search_repeats}
        (d / "spec.json").write_text(json.dumps(spec))
        for side, root in sides.items():
            env = dict(os.environ, PYTHONPATH=str(root))
            out = d / f"{side}.json"
            subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker", str(d / "spec.json"), str(out)],
                           env=env, cwd=str(root), check=True)
            results[side] = json.loads(out.read_text())
    branch = _branch_table()
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here, capture_output=True, text=True).stdout.strip()
        brev = (subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=a.baseline, capture_output=True,
                               text=True).stdout.strip() if a.baseline else None)
    except OSError:
        rev, brev = None, None
    doc = {"repeats": a.repeats, "load_average_at_end": os.getloadavg(), "revision": rev, "baseline_revision": brev,
           "sides": {k: {"nanodrum": v["nanodrum"], "rows": v["rows"]} for k, v in results.items()}, "branch": branch}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "adhesive_fit_speed.json").write_text(json.dumps(doc, indent=1, default=str))
    new = results["new"]["rows"]
    old = {(r["case"], r["start"]): r for r in results.get("baseline", {"rows": []})["rows"]}
    L = ["# Adhesive-tip fit: time, this checkout against a baseline", "",
         f"Generated by `python benchmarks/adhesive_fit_speed.py --repeats {a.repeats} "
         f"--search-repeats {a.search_repeats}"
         + (" --baseline <checkout of " + str(brev) + ">`" if a.baseline else "`")
         + f" on {rev} (load average at the end {doc['load_average_at_end'][0]:.1f} on 2 cores). One simulated "
         "curve per case (1000 + 1000 points, κ fixed), the same file for both sides; each side's default fit "
         "(a side with `COARSE_DT`: staged, the stage reported in the last columns; else at FIT_DT); \"2 workers\": "
         "the start search's rows on 2 processes (new side only); time = the best of the repeats; ratio = "
         "baseline time / new time, same run. Δ = |new − baseline| / stderr; path error = the fit's own measured "
         "error at its result against its reference step (noise units). CPU = process time of the same fit (the machine "
         "is shared: wall time carries the other processes' load, CPU time much less of it); evaluations = "
         "least-squares evaluations of all runs (restarts and the race of the search's starts included); branches = "
         "branch solves (in brackets the cold starts among them).", "",
         "| case | start | baseline | new | ratio | CPU baseline → new | CPU ratio | status (baseline → new) | "
         "Δσ/stderr | Δw/stderr | path error (new) | branches (cold) (baseline → new) | evaluations (baseline → new) | "
         "reported stage (new): dt, shift σ / w in stderr |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    def stage(r):
        st = [x for x in (r.get("stages") or []) if x.get("kept")]
        if not st:
            return "–"
        sh = st[0].get("shift_over_stderr") or {}
        return (f"{st[0]['dt']:g}" + (" (polished)" if len(r["stages"]) > 1 else "") + ", "
                + " / ".join(f"{sh[k]:.3f}" for k in ("tension", "adhesion") if k in sh))
    for r in new:
        o = old.get((r["case"], r["start"])) or (old.get((r["case"], "start search")) if "workers" in r["start"]
                                                 else None)
        pe = (r["solver"] or {}).get("max_path_error_over_noise")
        if o is not None:
            ok = o["status"] == "ok" and r["status"] == "ok"
            ds = abs(r["tension"] - o["tension"]) / r["tension_stderr"] if ok and r["tension_stderr"] else float("nan")
            dw = abs(r["adhesion"] - o["adhesion"]) / r["adhesion_stderr"] if ok and r["adhesion_stderr"] else float("nan")
            L.append(f"| {r['case']} | {r['start']} | {o['time_s']:.1f} s | {r['time_s']:.1f} s | "
                     f"{o['time_s'] / r['time_s']:.2f} | {o['cpu_s']:.1f} → {r['cpu_s']:.1f} s | "
                     f"{o['cpu_s'] / r['cpu_s']:.2f} | {o['status']} → {r['status']} | {ds:.1e} | {dw:.1e} | "
                     f"{'–' if pe is None else format(pe, '.1e')} | {o['n_branches']} ({o.get('n_cold')}) → "
                     f"{r['n_branches']} ({r.get('n_cold')}) | {o['nfev']} → {r['nfev']} | {stage(r)} |")
        else:
            L.append(f"| {r['case']} | {r['start']} | – | {r['time_s']:.1f} s | – | – → {r['cpu_s']:.1f} s | – | "
                     f"{r['status']} | – | – | {'–' if pe is None else format(pe, '.1e')} | {r['n_branches']} | "
                     f"{r['nfev']} | {stage(r)} |")
    failed = [(s, r) for s, v in results.items() for r in v["rows"] if r["status"] != "ok"]
    if failed:
        L += ["", "Fits not ok:", ""]
        L += [f"- {s}, {r['case']}, {r['start']}: {r['status']}: {r['message'][:300]}" for s, r in failed]
    L += ["", "## The branch engine alone", "",
          "`origin_branch` at FIT_DT, refine=False: one cold start, then 8 warm starts with σ̃ and w̃ moved by 1 % "
          "(each from the previous), as inside a fit; lanes = integrated segment-lanes per warm start; force error = "
          "max |f̃ − f̃_ref| / (1 + |f̃_ref|) at the cold branch's nodes against multiple shooting at dt = REFERENCE_DT/4.",
          "", "| σ̃, w̃, R̃_pore | R_pore/λ | method | points | segments | cold | warm (mean) | lanes/warm | force error |",
          "|---|---|---|---|---|---|---|---|---|"]
    for b in branch:
        if "cold_s" not in b:
            L.append(f"| {b['case']} | {b['ratio']:.1f} | {b['method']} | – | – | {b['status']} | – | – | – |")
            continue
        err = "–" if b["rel_force_error"] is None else format(b["rel_force_error"], ".1e")
        L.append(f"| {b['case']} | {b['ratio']:.1f} | {b['method']} | {b['n_points']} | {b['n_segments']} | "
                 f"{b['cold_s']:.2f} s | {b['warm_s'] * 1e3:.0f} ms | {b['warm_lanes']:.0f} | {err} |")
    (out / "adhesive_fit_speed.md").write_text("\n".join(L) + "\n")
    print("\n".join(L))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
