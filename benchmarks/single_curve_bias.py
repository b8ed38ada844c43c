"""Bias and honesty of the single-curve σ fit (κ fixed, linear theory) over many seeds.

    python benchmarks/single_curve_bias.py                       # -> reports/single_curve_bias.md
    python benchmarks/single_curve_bias.py --seeds 20 --pores 150 --noise 1 3 --out /tmp/x.md

The curves are those of the multi-pore example session (``data_examples/multi_pore``:
σ = 1.1 mN/m, κ = 1e-19 J, R_tip = 20 nm, k_c = 0.01 N/m, thermal noise, linear
theory, default indentation 20 % of R_pore²/(2R_tip), i.e. 112 nm for the 150 nm
pores), simulated with :mod:`pipeline.simulate`; every row (pore, noise) has its own seeds
(``first + 1000 k`` for row k: the same seed draws the same noise sequence for every
pore, which would correlate the rows).
Each curve is fitted twice per source, once against the noise-free piezo push
(``abscissa="push"``, the default) and once against the noisy indentation with
effective-variance weights (``abscissa="indentation"``, the former default):

* ``pipeline`` — raw text file -> :func:`pipeline.simulate.process_simulated` (baseline,
  contact point, separation) -> :func:`pipeline.fitting.data.fit_data_from_processed`
  (default fit window), as ``nanodrum analyze`` does;
* ``oracle`` — the same noisy deflection, but the true contact height, the true
  baseline and the true noise (no pipeline estimate): what the fitter alone does.

Per row: the mean pull (σ_fit - σ_true)/stderr with its standard error, the mean
error over the mean stderr (the bias criterion of issue 5), the pull spread (≈ 1 when the stderr is honest), the 2-stderr coverage, the mean reduced
chi-square and the mean ratio of the noise the fit used to the true one.

Asserted for the rows against the push (the default abscissa; the exit status is 1 when one fails): the recovery
rule of issue 5 in ``benchmarks/recovery_verdict.py`` — the mean error is consistent with |bias| <= 0.25 mean
stderr at 99 %, and the number of covering seeds (|error| <= 2 stderr; a seed without a fit or a stderr does
not cover) lies in the 99 % binomial range for a coverage of 90-98 %.  The indentation rows document the bias
that the push abscissa removes and are not asserted.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from pipeline.fitting.data import FitData, NoContactError, fit_data_from_processed  # noqa: E402
from pipeline.fitting.strategies import fit_tension  # noqa: E402
from pipeline.simulate import SimulationParameters, process_simulated, simulate_curve, write_simulated  # noqa: E402
from nanodrum.scaling import BOLTZMANN_J_PER_K  # noqa: E402
from recovery_verdict import verdict  # noqa: E402

SIGMA, KAPPA, TIP, KC = 1.1e-3, 1e-19, 20e-9, 0.01
ABSCISSAE = ("push", "indentation")
ASSERTED_ABSCISSA = "push"  # the default; the indentation rows show the bias it removes


def params(pore_m: float, seed: int, noise_factor: float) -> SimulationParameters:
    noise = noise_factor * math.sqrt(BOLTZMANN_J_PER_K * 298.15 / KC)
    return SimulationParameters(pore_radius_m=pore_m, tip_radius_m=TIP, tension_N_per_m=SIGMA,
                                bending_rigidity_J=KAPPA, spring_constant_N_per_m=KC, theory="linear",
                                deflection_noise_m=noise, seed=seed)


def oracle_data(p: SimulationParameters, pre_contact_m: float) -> FitData:
    """FitData from the simulated signal with the true contact, baseline and noise."""
    sim = simulate_curve(p)
    app = sim["segment"] == "approach"
    h = sim["height_m"][app]
    d = ((sim["deflection_V"][app] - p.baseline_offset_V - p.baseline_tilt_V_per_m * h)
         * p.sensitivity_m_per_V)                      # measured (noisy) deflection, true baseline removed
    push = p.contact_height_m - h
    x = push - d
    limit = 0.9 * p.pore_radius_m**2 / (2 * p.tip_radius_m)
    sel = (x > -pre_contact_m) & (x <= limit)
    return FitData("oracle", x[sel], KC * d[sel], sim["truth"]["force_noise_N"], KC, p.tip_radius_m,
                   p.pore_radius_m, info={"pre_contact_m": pre_contact_m}, push_m=push[sel])


def run(pores, seeds: int, first: int, noise_factors, sources=("pipeline", "oracle"), row0: int = 0):
    rows = []
    k = row0
    with tempfile.TemporaryDirectory() as tmp:
        for pore in pores:
            for nf in noise_factors:
                acc = {(s, a): {"pull": [], "err": [], "se": [], "redchi": [], "noise": [], "t": 0.0}
                       for s in sources for a in ABSCISSAE}
                s0 = first + 1000 * k
                k += 1
                for seed in range(s0, s0 + seeds):
                    p = params(pore, seed, nf)
                    true_noise = p.deflection_noise_m * KC
                    datas = {}
                    if "pipeline" in sources:
                        csv, _ = write_simulated(Path(tmp) / f"c_{seed}.csv", p)
                        pc, _ = process_simulated(csv)
                        try:
                            datas["pipeline"] = fit_data_from_processed(pc)
                        except NoContactError:      # counted: n below the number of seeds
                            continue
                    if "oracle" in sources:
                        pre = datas["pipeline"].info["pre_contact_m"] if "pipeline" in datas else 0.2 * pore**2 / (
                            2 * TIP)
                        datas["oracle"] = oracle_data(p, pre)
                    for s, d in datas.items():
                        for a in ABSCISSAE:
                            t0 = time.perf_counter()
                            r = fit_tension(d, KAPPA, "linear", profile="never", abscissa=a)
                            acc[s, a]["t"] += time.perf_counter() - t0
                            if r.tension_N_per_m_stderr is None:
                                continue
                            acc[s, a]["pull"].append((r.tension_N_per_m - SIGMA) / r.tension_N_per_m_stderr)
                            acc[s, a]["err"].append(r.tension_N_per_m - SIGMA)
                            acc[s, a]["se"].append(r.tension_N_per_m_stderr)
                            acc[s, a]["redchi"].append(r.redchi)
                            acc[s, a]["noise"].append(d.noise_N / true_noise)
                for (s, a), v in acc.items():
                    pl = np.asarray(v["pull"])
                    n = pl.size
                    vd = verdict(v["err"], v["se"], n_seeds=seeds)
                    rows.append({"pore_nm": round(pore * 1e9), "noise_factor": nf, "source": s, "abscissa": a,
                                 "seeds": f"{s0}..{s0 + seeds - 1}", "n": n, "n_seeds": seeds,
                                 "covered": vd["covered"], "coverage_count_range": vd["coverage_count_range"],
                                 "bias_limit_over_stderr": vd["bias_limit_over_stderr"],
                                 "verdict": vd["verdict"] if a == ASSERTED_ABSCISSA else "not asserted",
                                 "mean_pull": float(pl.mean()),
                                 "err_over_se": float(np.mean(v["err"]) / np.mean(v["se"])),
                                 "mean_pull_se": float(pl.std(ddof=1) / math.sqrt(n)),
                                 "pull_sd": float(pl.std(ddof=1)),
                                 "coverage_2se": float(np.mean(np.abs(pl) <= 2.0)),
                                 "redchi": float(np.mean(v["redchi"])), "noise_ratio": float(np.mean(v["noise"])),
                                 "time_per_fit_s": v["t"] / seeds})
                    print(_line(rows[-1]), flush=True)
    return rows


def example_seeds(pore_m: float, seeds) -> list[str]:
    """Per seed of the example session's 150 nm pores: pulls of the pipeline data (push, indentation), of the
    pipeline data with the true baseline put back (pipeline contact and window), of the oracle; the
    pipeline's baseline error (line fitted to pipeline - true corrected force against the height)."""
    import dataclasses
    out = ["| seed | pipeline, push | pipeline, indentation | pipeline with the true baseline, push | oracle, push "
           "| baseline error at contact (pN) | baseline error slope (pN/nm of height) | noise used / true |",
           "|---|---|---|---|---|---|---|---|"]

    def pull(d, ab="push"):
        r = fit_tension(d, KAPPA, "linear", profile="never", abscissa=ab)
        return (r.tension_N_per_m - SIGMA) / r.tension_N_per_m_stderr

    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            p = params(pore_m, seed, 1.0)
            csv, _ = write_simulated(Path(tmp) / f"e_{seed}.csv", p)
            pc, _ = process_simulated(csv)
            dp = fit_data_from_processed(pc)
            do = oracle_data(p, dp.info["pre_contact_m"])
            h = pc.contact.height_m - dp.push_m                      # heights of the pipeline's fit points
            ho = p.contact_height_m - do.push_m
            f_true = np.interp(h, ho[::-1], do.force_N[::-1])        # true-baseline force, same heights
            slope, at_contact = np.polyfit(h - p.contact_height_m, dp.force_N - f_true, 1)
            dt = dataclasses.replace(dp, force_N=f_true, indentation_m=dp.push_m - f_true / KC)
            out.append(f"| {seed} | {pull(dp):+.2f} | {pull(dp, 'indentation'):+.2f} | {pull(dt):+.2f} | "
                       f"{pull(do):+.2f} | {at_contact * 1e12:+.2f} | {slope * 1e3:+.4f} | "
                       f"{dp.noise_N / do.noise_N:.3f} |")
            print(out[-1], flush=True)
    return out


_HEAD = ("| pore | noise × thermal | data | abscissa | seeds (usable) | mean pull ± se | mean err / mean stderr | "
         "limit | pull sd | covered (range) | 2-se coverage | verdict | mean redchi | noise used / true | s / fit |\n"
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")


def _line(r) -> str:
    lo, hi = r["coverage_count_range"]
    return (f"| {r['pore_nm']} nm | {r['noise_factor']:g} | {r['source']} | {r['abscissa']} | {r['seeds']} "
            f"({r['n']}) | {r['mean_pull']:+.2f} ± {r['mean_pull_se']:.2f} | {r['err_over_se']:+.2f} | "
            f"{r['bias_limit_over_stderr']:.2f} | {r['pull_sd']:.2f} | {r['covered']} ({lo}–{hi}) | "
            f"{r['covered'] / r['n_seeds']:.2f} | {r['verdict']} | "
            f"{r['redchi']:.3f} | {r['noise_ratio']:.3f} | {r['time_per_fit_s']:.2f} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=40)
    ap.add_argument("--first-seed", type=int, default=5000)
    ap.add_argument("--pores", type=float, nargs="+", default=[60, 90, 150], help="pore radii in nm")
    ap.add_argument("--noise", type=float, nargs="+", default=[1.0], help="noise factors (× thermal)")
    ap.add_argument("--deep-noise", type=float, nargs="*", default=[3.0],
                    help="extra noise factors for the largest pore only (amplify a noise-driven bias)")
    ap.add_argument("--no-example-seeds", dest="example_seeds", action="store_false",
                    help="skip the per-seed table of the example session's 150 nm pores (seeds 300..305)")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "reports" / "single_curve_bias.md"))
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    rows = run([x * 1e-9 for x in a.pores], a.seeds, a.first_seed, a.noise)
    if a.deep_noise:
        rows += run([max(a.pores) * 1e-9], a.seeds, a.first_seed, a.deep_noise,
                    row0=len(a.pores) * len(a.noise))
    rows.sort(key=lambda r: (r["pore_nm"], r["noise_factor"], r["source"], r["abscissa"]))
    ex = example_seeds(150e-9, range(300, 306)) if a.example_seeds else []
    text = "\n".join([
        "# Single-curve σ fit (κ fixed, linear theory): bias and pull spread over seeds",
        "",
        f"Made by `python benchmarks/single_curve_bias.py --seeds {a.seeds}` ({time.perf_counter() - t0:.0f} s on "
        "a shared 2-core machine).  Curves as in `data_examples/multi_pore` (σ = 1.1 mN/m, "
        "κ = 1e-19 J, R_tip = 20 nm, k_c = 0.01 N/m, linear theory, indentation 20 % of R_pore²/(2R_tip)).",
        "`push`: model force against the noise-free piezo push h_c − h (the default); `indentation`: against "
        "the noisy indentation with effective-variance weights (the former default).  `pipeline`: raw file → "
        "baseline, contact, separation → default fit window; `oracle`: same noisy deflection with the true "
        "contact, baseline and noise.  Pull = (σ_fit − σ_true)/stderr; an honest, unbiased fit has mean "
        "pull ≈ 0 and pull sd ≈ 1.",
        "",
        "Asserted for the push rows (exit status 1 when one fails; `benchmarks/recovery_verdict.py`): bias — "
        "|mean error| ≤ 0.25 mean stderr + 2.576 sd(error)/√n (the limit column, in mean stderr); coverage — "
        "the number of seeds with |error| ≤ 2 stderr within the 99 % binomial range for a coverage of 90–98 % "
        "(a seed without a fit or a stderr does not cover). The indentation rows show the bias that the push "
        "abscissa removes and are not asserted.",
        "", _HEAD] + [_line(r) for r in rows]
        + (["", "## The example session's 150 nm pores (seeds 300..303 are its four curves)", "",
            "Pulls per seed; the baseline error is the pipeline's corrected force minus the true-baseline one on "
            "the fit points, as a line in h − h_c (contact at h < h_c: a positive slope lowers the force in "
            "contact, i.e. makes the membrane look softer).", ""] + ex if ex else [])) + "\n"
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(text, encoding="utf-8")
    print(a.out)
    failed = [f"{r['pore_nm']} nm ×{r['noise_factor']:g} {r['source']}" for r in rows if r["verdict"] == "FAIL"]
    if failed:
        print("recovery FAILED for: " + "; ".join(failed), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
