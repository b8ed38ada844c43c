"""Recovery of σ and κ by the multi-pore global fit on curves simulated with the exact nonlinear theory.

    python benchmarks/multi_pore_recovery.py                  # -> reports/multi_pore_recovery.md (+ .json)
    python benchmarks/multi_pore_recovery.py --seeds 10 --out /tmp/x.md

Each seed: three curves from three pore radii (one tip), simulated with :mod:`pipeline.simulate` from the
exact nonlinear theory (``theory="fast"``: vectorised shooting, collocation where shooting is refused),
written as raw text files, read and processed by the pipeline (baseline, contact point, separation, default
fit window) and fitted once by the global fit with σ and κ free (``fit_multi_pore``, abscissa = push):

* with the nonlinear theory (``table``: the master table of :mod:`pipeline.fitting.master_table`, whose
  interpolation error is measured in ``reports/speed_vs_error.md``), and
* with the linear theory (the model error a linear-only tool would make at these indentations).

Scenes (``SCENES``): the paper's geometry at a deep indentation (nonlinear corrections well above the noise),
and a high-tension scene (R_pore/λ up to ~45, where single shooting would fail).

Per scene and theory: mean pull (fit − truth)/stderr with its standard error, mean error over mean stderr,
pull spread, 2-stderr coverage, fit status counts and time per fit.

Asserted for the nonlinear theories (the exit status is 1 when a row fails; the linear rows show a model error
and are not asserted): the recovery rule of issue 5 in ``benchmarks/recovery_verdict.py`` — the mean error is
consistent with |bias| <= 0.25 mean stderr at 99 %, and the number of covering seeds (|error| <= 2 stderr; a
seed without a stderr does not cover) lies in the 99 % binomial range for a coverage of 90-98 %.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from pipeline.fitting.data import fit_data_from_processed  # noqa: E402
from pipeline.fitting.strategies import fit_multi_pore  # noqa: E402
from pipeline.simulate import SimulationParameters, process_simulated, write_simulated  # noqa: E402
from pipeline.fitting.models import NONLINEAR_THEORIES  # noqa: E402
from recovery_verdict import verdict  # noqa: E402

KAPPA, TIP, KC = 1e-19, 20e-9, 0.01

#: name -> (σ [N/m], pore radii [m], indentation as a fraction of R_pore²/(2 R_tip), description)
SCENES = {
    "deep": (1.1e-3, (60e-9, 90e-9, 150e-9), 0.4,
             "σ = 1.1 mN/m, pores 60/90/150 nm, indentation 40 % of R_pore²/(2R_tip) (R_pore/λ 4.9-12.2)"),
    "high_tension": (5e-3, (60e-9, 100e-9, 200e-9), 0.15,
                     "σ = 5 mN/m, pores 60/100/200 nm, indentation 15 % of R_pore²/(2R_tip) (R_pore/λ 13-45)"),
}
THEORIES = ("table", "linear")


def simulate_seed(folder: Path, scene: str, seed: int):
    """The three processed curves of one seed (FitData list) and the per-curve R_pore/λ."""
    sigma, pores, frac, _ = SCENES[scene]
    out, ratio = [], []
    for i, R in enumerate(pores):
        p = SimulationParameters(pore_radius_m=R, tip_radius_m=TIP, tension_N_per_m=sigma, bending_rigidity_J=KAPPA,
                                 spring_constant_N_per_m=KC, theory="fast", seed=seed * 10 + i,
                                 max_indentation_m=frac * R**2 / (2 * TIP))
        csv, _ = write_simulated(folder / f"{scene}_{seed}_{i}.csv", p)
        pc, side = process_simulated(csv)
        out.append(fit_data_from_processed(pc))
        ratio.append(side["derived"]["pore_over_lambda"])
    return out, ratio


def summarise(err, se, status, asserted: bool):
    """Pull statistics of the usable seeds and the recovery verdict over all seeds (``len(status)``)."""
    e, s = np.asarray(err, float), np.asarray(se, float)
    n = e.size
    pull = e / s
    v = verdict(e, s, n_seeds=len(status))
    return {"n": n, "n_seeds": len(status), "mean_pull": float(pull.mean()),
            "mean_pull_se": float(pull.std(ddof=1) / math.sqrt(n)),
            "mean_err_over_mean_stderr": float(e.mean() / s.mean()), "pull_sd": float(pull.std(ddof=1)),
            "coverage_2se": v["coverage_2se"], "covered": v["covered"],
            "coverage_count_range": v["coverage_count_range"], "bias_limit_over_stderr": v["bias_limit_over_stderr"],
            "verdict": v["verdict"] if asserted else "not asserted",
            "status": {k: status.count(k) for k in sorted(set(status))}}


def run(seeds: int, first: int, scenes=tuple(SCENES), theories=THEORIES) -> dict:
    res = {"seeds": seeds, "first_seed": first, "theories": list(theories), "scenes": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for scene in scenes:
            rows = {t: {"sigma": ([], []), "kappa": ([], []), "status": [], "time": []} for t in theories}
            ratios = None
            sigma = SCENES[scene][0]
            for k in range(seeds):
                datas, ratios = simulate_seed(Path(tmp), scene, first + k)
                for t in theories:
                    t0 = time.perf_counter()
                    r = fit_multi_pore(datas, t, profile="never")
                    rows[t]["time"].append(time.perf_counter() - t0)
                    rows[t]["status"].append(r.status)
                    if r.tension_N_per_m_stderr and r.bending_rigidity_J_stderr:
                        rows[t]["sigma"][0].append(r.tension_N_per_m - sigma)
                        rows[t]["sigma"][1].append(r.tension_N_per_m_stderr)
                        rows[t]["kappa"][0].append(r.bending_rigidity_J - KAPPA)
                        rows[t]["kappa"][1].append(r.bending_rigidity_J_stderr)
                print(f"{scene} seed {first + k}: " + ", ".join(
                    f"{t} pulls σ {rows[t]['sigma'][0][-1] / rows[t]['sigma'][1][-1]:+.2f} "
                    f"κ {rows[t]['kappa'][0][-1] / rows[t]['kappa'][1][-1]:+.2f}" if rows[t]["sigma"][0] else t
                    for t in theories), flush=True)
            res["scenes"][scene] = {"description": SCENES[scene][3], "pore_over_lambda": ratios, "theories": {
                t: {"sigma": summarise(*rows[t]["sigma"], rows[t]["status"], t in NONLINEAR_THEORIES),
                    "kappa": summarise(*rows[t]["kappa"], rows[t]["status"], t in NONLINEAR_THEORIES),
                    "time_per_fit_s": float(np.mean(rows[t]["time"]))} for t in theories}}
    return res


def markdown(res: dict, elapsed: float, cmd: str) -> str:
    L = ["# Multi-pore global fit (σ and κ free): recovery on exact nonlinear curves", "",
         f"Made by `{cmd}` ({elapsed:.0f} s on a shared 2-core machine). "
         "Each seed: three curves (one per pore radius, R_tip = 20 nm, κ = 1e-19 J, k_c = 0.01 N/m, thermal "
         "noise), simulated from the exact nonlinear theory, written as raw files and processed by the pipeline; "
         "one global fit per theory (abscissa = piezo push, baseline nuisances). Pull = (fit − truth)/stderr: an "
         "honest, unbiased fit has mean pull ≈ 0, pull sd ≈ 1, 2-stderr coverage ≈ 95 %.", "",
         "Asserted for the nonlinear theory (exit status 1 when a row fails; `benchmarks/recovery_verdict.py`): "
         "bias — |mean error| ≤ 0.25 mean stderr + 2.576 sd(error)/√n (the limit column, in mean stderr); "
         "coverage — the number of seeds with |error| ≤ 2 stderr within the 99 % binomial range for a coverage "
         "of 90–98 % (a seed without a stderr does not cover). The linear rows show the linear theory's model "
         "error and are not asserted.", "",
         "| scene | theory | quantity | seeds (usable) | mean pull ± se | mean err / mean stderr | limit | pull sd | "
         "covered (range) | coverage 2se | verdict | status | s / fit |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for scene, sc in res["scenes"].items():
        for t, tr in sc["theories"].items():
            for q in ("sigma", "kappa"):
                s = tr[q]
                lo, hi = s["coverage_count_range"]
                L.append(f"| {scene} | {t} | {'σ' if q == 'sigma' else 'κ'} | {s['n_seeds']} ({s['n']}) | "
                         f"{s['mean_pull']:+.2f} ± {s['mean_pull_se']:.2f} | {s['mean_err_over_mean_stderr']:+.2f} | "
                         f"{s['bias_limit_over_stderr']:.2f} | {s['pull_sd']:.2f} | {s['covered']} ({lo}–{hi}) | "
                         f"{s['coverage_2se']:.2f} | {s['verdict']} | {s['status']} | {tr['time_per_fit_s']:.2f} |")
    L += [""] + [f"- **{k}**: {v['description']}; R_pore/λ per pore {', '.join(f'{r:.1f}' for r in v['pore_over_lambda'])}."
                 for k, v in res["scenes"].items()]
    L += ["", "`table` is the nonlinear theory (master table; its interpolation error against the exact solver is in "
          "`reports/speed_vs_error.md`); `linear` shows the model error of the linear theory at these indentations.",
          ""]
    return "\n".join(L)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--first", type=int, default=9000)
    ap.add_argument("--scenes", nargs="+", default=list(SCENES), choices=list(SCENES))
    ap.add_argument("--theories", nargs="+", default=list(THEORIES), choices=["linear", *NONLINEAR_THEORIES],
                    help="fit theories (the nonlinear ones are asserted)")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "reports" /
                    "multi_pore_recovery.md")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    res = run(a.seeds, a.first, tuple(a.scenes), tuple(a.theories))
    el = time.perf_counter() - t0
    cmd = "python benchmarks/multi_pore_recovery.py" + ("" if argv is None and len(sys.argv) == 1 else
                                                         " " + " ".join(argv if argv is not None else sys.argv[1:]))
    text = markdown(res, el, cmd)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = a.out.with_suffix(".md.tmp")
    tmp.write_text(text)
    tmp.replace(a.out)
    a.out.with_suffix(".json").write_text(json.dumps(res, indent=1))
    print(text)
    failed = [f"{sc} {t} {q}" for sc, v in res["scenes"].items() for t, tr in v["theories"].items()
              for q in ("sigma", "kappa") if tr[q]["verdict"] == "FAIL"]
    if failed:
        print("recovery FAILED for: " + "; ".join(failed), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
