"""Theory report: the paper's figures and numbers recomputed, hard cases, and the solver benchmark.

Data first: every number goes to ``theory_results.json`` (``bench_results.json``);
the Markdown tables and PNG figures are rendered from those records.  Outputs are
written into a temporary folder and moved into place at the end, so a report
folder is complete or absent.
"""

from __future__ import annotations

import json
import math
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from nanodrum.linear import LinearProblem, linear_spring_constant, tension_only_indentation
from nanodrum.nonlinear import NonlinearProblem
from nanodrum.scaling import Scales

SIGMAS = [1 / 16, 1 / 4, 1.0, 4.0, 16.0, 64.0]


def _atomic_write(path: Path, text: str):
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def paper_numbers(tol=1e-9):
    P = NonlinearProblem(1.0, 0.0, 3.0)
    rows = []
    for h0, fp in [(0.3, 0.81), (1.0, 2.45), (2.0, 4.27)]:
        s = P.solve_h0(h0, tol=tol)
        rows.append({"quantity": f"f(h0={h0}) sigma=1 R_pore=3", "paper": fp, "ours": s.f, "success": s.success})
    ks = []
    for sg in SIGMAS:
        K = linear_spring_constant(sg, 3.0)
        ks.append({"sigma": sg, "K": K, "empirical": 1.76 + sg**0.89, "rel_dev": K / (1.76 + sg**0.89) - 1})
    return rows, ks


def experiment(tol=1e-8):
    """The paper's experiment: R_pore = 90 nm, R_tip = 20 nm, kappa = 1e-19 J, sigma = 1.1 mN/m."""
    sc = Scales(20e-9, 1e-19)
    sigma, pore = sc.sigma(1.1e-3), 90e-9 / 20e-9
    K0 = linear_spring_constant(sigma, pore)
    P = NonlinearProblem(sigma, 0.0, pore)
    h_nm = np.array([10, 20, 40, 60, 80, 100, 120, 150.0])
    sols = P.curve_h0(h_nm * 1e-9 / 20e-9, tol=tol)
    F = np.array([sc.force_N(s.f) for s in sols])
    ok = all(s.success for s in sols)
    def slope(upto_nm):
        m = h_nm <= upto_nm
        hh = np.concatenate([[0.0], h_nm[m] * 1e-9])
        ff = np.concatenate([[0.0], F[m]])
        return float(np.polyfit(hh, ff, 1)[0])
    return {
        "sigma_scaled": sigma, "pore_scaled": pore,
        "small_force_slope_N_per_m": sc.spring_constant_N_per_m(K0),
        "slope_0_40nm_N_per_m": slope(40), "slope_0_100nm_N_per_m": slope(100), "slope_0_150nm_N_per_m": slope(150),
        "measured_slope_N_per_m": 3.9e-3, "h0_nm": h_nm.tolist(), "force_nN": (F * 1e9).tolist(), "success": ok,
    }


def _energy_slope(P, h0, guess=None, rel=1e-3, tol=1e-9):
    """dẼ^h/dh̃0 by a central difference of two independent solves: an invariant check of f̃."""
    d = rel * h0
    lo = P.solve_h0(h0 - d, guess=guess, tol=tol)
    hi = P.solve_h0(h0 + d, guess=guess, tol=tol)
    if not (lo.success and hi.success):
        return float("nan")
    return (hi.energy - lo.energy) / (2 * d)


def hard_cases():
    """Each case solved at tol 1e-8 and checked against f = dE/dh0 (energies of two further
    solves, no force read-off involved) — agreement limited to ~1e-6 by the difference quotient."""
    cases = [
        ("R_pore=20, sigma=1000, h0=1", 1000.0, 20.0, 1.0),
        ("R_pore=40, sigma=100, h0=1", 100.0, 40.0, 1.0),
        ("sigma=0, R_pore=3, h0=1", 0.0, 3.0, 1.0),
        ("R_pore=1.2, sigma=1, h0=0.5", 1.0, 1.2, 0.5),
    ]
    rows = []
    for name, sg, rp, h0 in cases:
        P = NonlinearProblem(sg, 0.0, rp)
        t = time.perf_counter()
        a = P.solve_h0(h0, tol=1e-8)
        dt = time.perf_counter() - t
        dE = _energy_slope(P, h0, guess=a._guess)
        rows.append({"case": name, "R_pore_over_lambda": rp * math.sqrt(sg), "f": a.f, "check": "dE/dh0",
                     "f_check": dE, "rel_error": abs(a.f / dE - 1) if a.success and math.isfinite(dE) else None,
                     "time_s": dt, "success": a.success, "message": a.message, "tolerance": a.tolerance,
                     "H_residual": a.hamiltonian_residual})
    # tiny force (matched inner solution) against linear theory (nonlinear correction ~ 0.17 h0^2 ~ 2e-14)
    P = NonlinearProblem(1.0, 0.0, 3.0)
    t = time.perf_counter()
    a = P.solve_force(1e-6)
    dt = time.perf_counter() - t
    lin = P.linear.solutions_at_force(1e-6)[0]
    rows.append({"case": "f=1e-6, sigma=1, R_pore=3", "R_pore_over_lambda": 3.0, "f": 1e-6, "check": "linear theory",
                 "h0": a.h0, "h0_linear": lin.h0, "rel_error": abs(a.h0 / lin.h0 - 1), "time_s": dt,
                 "success": a.success, "message": a.message, "log_contact_radius": lin.log_c,
                 "tolerance": a.tolerance})
    # near-maximal indentation by continuation
    t = time.perf_counter()
    c = P.curve_h0([4.0, 4.3, 0.99 * 4.5])[-1]
    dt = time.perf_counter() - t
    dE = _energy_slope(P, c.h0, guess=c._guess, rel=2e-5)
    rows.append({"case": "h0 = 99% of max, sigma=1, R_pore=3", "R_pore_over_lambda": 3.0, "f": c.f, "check": "dE/dh0",
                 "f_check": dE, "rel_error": abs(c.f / dE - 1) if c.success and math.isfinite(dE) else None,
                 "time_s": dt, "success": c.success, "message": c.message, "tolerance": c.tolerance})
    return rows


def curves(quick=False):
    """Force–indentation curves for the figures (nonlinear, linear, sigma=0)."""
    n = 8 if quick else 16
    out = {}
    hmax = 4.5
    h = np.geomspace(0.01, 0.97 * hmax, n)
    for sg in SIGMAS + [0.0]:
        P = NonlinearProblem(sg, 0.0, 3.0)
        nl = P.curve_h0(h)
        lin = [P.linear.solutions_at_h0(x)[0].f for x in h]
        out[str(sg)] = {"sigma": sg, "h0": h.tolist(), "f_nonlinear": [s.f if s.success else None for s in nl],
                        "f_linear": lin}
    return out


def _plots(out: Path, data):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # profiles
    P = NonlinearProblem(1.0, 0.0, 3.0)
    fig, ax = plt.subplots(figsize=(6, 4))
    rr = np.linspace(0, 3, 300)
    for h0, col in [(0.3, "C0"), (1.0, "C1"), (2.0, "C2")]:
        s = P.solve_h0(h0)
        lin = P.linear.solutions_at_h0(h0)[0]
        rho, hl = lin.profile()
        ax.plot(s.rho, s.z, color=col, label=f"h0={h0}: nonlinear (f={s.f:.2f})")
        ax.plot(rho, hl, color=col, ls="--", label=f"h0={h0}: linear")
        tip = -h0 + rr**2 / 2
        ax.fill_between(rr[tip < 0.3], tip[tip < 0.3], 0.3, color=col, alpha=0.15)
    ax.set_xlabel("rho / R_tip")
    ax.set_ylabel("z / R_tip")
    ax.set_ylim(-2.2, 0.3)
    ax.set_title("Profiles, sigma~=1, R_pore=3 (tips shaded)")
    ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "profiles_sigma1.png", dpi=120)
    plt.close(fig)

    cv = data["curves"]
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for key, c in cv.items():
        f = np.array([np.nan if v is None else v for v in c["f_nonlinear"]])
        style = "-." if c["sigma"] == 0 else "-"
        ax.loglog(f, c["h0"], style, label=f"sigma~={c['sigma']:.4g}")
    ax.axhline(4.5, color="k", ls="--", lw=0.8, label="h0,max = R_pore^2/2")
    ax.set_xlabel("f~")
    ax.set_ylabel("h0~")
    ax.legend(fontsize=7)
    ax.set_title("Force-indentation, w=0, R_pore=3 (nonlinear)")
    fig.tight_layout()
    fig.savefig(out / "force_indentation_loglog.png", dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4.5))
    for key, c in cv.items():
        if c["sigma"] == 0:
            continue
        f = np.array([np.nan if v is None else v for v in c["f_nonlinear"]]) / c["sigma"]
        fl = np.array(c["f_linear"]) / c["sigma"]
        l, = ax.loglog(f, c["h0"], label=f"sigma~={c['sigma']:.4g}")
        ax.loglog(fl, c["h0"], ":", color=l.get_color())
    g = np.geomspace(1e-4, 10, 100)
    ax.loglog(g, tension_only_indentation(g, 3.0), "k-.", label="sigma -> inf (linear, eq. 17)")
    ax.set_xlabel("f~ / sigma~")
    ax.set_ylabel("h0~")
    ax.set_ylim(1e-3, 10)
    ax.legend(fontsize=7)
    ax.set_title("Tension scaled out (solid nonlinear, dotted linear)")
    fig.tight_layout()
    fig.savefig(out / "force_indentation_tension_scaled.png", dpi=120)
    plt.close(fig)

    ks = data["spring_constants"]
    fig, ax = plt.subplots(figsize=(5, 4))
    sg = np.array([k["sigma"] for k in ks])
    ax.loglog(sg, [k["K"] for k in ks], "o", label="ours (small-force limit)")
    ss = np.geomspace(1e-2, 100, 100)
    ax.loglog(ss, 1.76 + ss**0.89, "k--", label="1.76 + sigma^0.89 (paper)")
    ax.set_xlabel("sigma~")
    ax.set_ylabel("K~")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "spring_constant.png", dpi=120)
    plt.close(fig)


def _render_md(d) -> str:
    L = ["# Theory report (w = 0)", "", f"Generated by `nanodrum theory-report` ({d['generated']}).", "",
         "## Paper numbers against ours", "", "| quantity | paper | ours |", "|---|---|---|"]
    for r in d["paper_numbers"]:
        L.append(f"| {r['quantity']} | {r['paper']} | {r['ours']:.6f} |")
    L += ["", "Small-force spring constant at R_pore = 3 against the paper's empirical law K ≈ 1.76 + σ̃^0.89:", "",
          "| σ̃ | K̃ ours | 1.76 + σ̃^0.89 | deviation |", "|---|---|---|---|"]
    for k in d["spring_constants"]:
        L.append(f"| {k['sigma']:.4g} | {k['K']:.5f} | {k['empirical']:.5f} | {100 * k['rel_dev']:+.2f} % |")
    e = d["experiment"]
    L += ["", "## The paper's experiment (R_pore = 90 nm, R_tip = 20 nm, κ = 1e-19 J, σ = 1.1 mN/m)", "",
          f"σ̃ = {e['sigma_scaled']:.4g}, R̃_pore = {e['pore_scaled']:.4g}.", "",
          "| slope | mN/m |", "|---|---|",
          f"| small-force (linear theory) | {1e3 * e['small_force_slope_N_per_m']:.3f} |",
          f"| secant fit 0–40 nm (nonlinear) | {1e3 * e['slope_0_40nm_N_per_m']:.3f} |",
          f"| secant fit 0–100 nm (nonlinear) | {1e3 * e['slope_0_100nm_N_per_m']:.3f} |",
          f"| secant fit 0–150 nm (nonlinear) | {1e3 * e['slope_0_150nm_N_per_m']:.3f} |",
          "| measured (paper) | 3.9 |", "",
          "## Hard cases (collocation at tol 1e-8 against an independent check)", "",
          "| case | R_pore/λ | result | check | rel. difference | time [s] | status |", "|---|---|---|---|---|---|---|"]
    for r in d["hard_cases"]:
        res = f"f={r['f']:.8g}" if "h0" not in r else f"h0={r['h0']:.8g}"
        err = "—" if r["rel_error"] is None else f"{r['rel_error']:.2e}"
        L.append(f"| {r['case']} | {r['R_pore_over_lambda']:.4g} | {res} | {r['check']} | {err} | {r['time_s']:.2f} | "
                 f"{'ok' if r['success'] else 'FAILED: ' + r['message']} |")
    L += ["", "## Figures", "", "![profiles](profiles_sigma1.png)", "", "![loglog](force_indentation_loglog.png)", "",
          "![scaled](force_indentation_tension_scaled.png)", "", "![K](spring_constant.png)", ""]
    return "\n".join(L)


def _replace_dir_contents(tmp: Path, out: Path, names):
    out.mkdir(parents=True, exist_ok=True)
    for n in names:
        os.replace(tmp / n, out / n)


def write_theory_report(out="reports", quick=False) -> bool:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows, ks = paper_numbers()
    data = {"generated": time.strftime("%Y-%m-%d %H:%M:%S"), "python": platform.python_version(),
            "paper_numbers": rows, "spring_constants": ks, "experiment": experiment(),
            "hard_cases": hard_cases() if not quick else [], "curves": curves(quick)}
    with tempfile.TemporaryDirectory(dir=out) as td:
        tmp = Path(td)
        (tmp / "theory_results.json").write_text(json.dumps(data, indent=1))
        _plots(tmp, data)
        (tmp / "theory_report.md").write_text(_render_md(data))
        _replace_dir_contents(tmp, out, ["theory_results.json", "theory_report.md", "profiles_sigma1.png",
                                         "force_indentation_loglog.png", "force_indentation_tension_scaled.png",
                                         "spring_constant.png"])
    ok = all(r["success"] for r in rows) and data["experiment"]["success"] and all(
        r["success"] for r in data["hard_cases"])
    print(f"theory report written to {out / 'theory_report.md'}")
    return ok


def _solver_rows(quick=False):
    """Time per curve point and force error against a tight-tolerance reference (σ̃ = 1, R̃_pore = 3)."""
    P = NonlinearProblem(1.0, 0.0, 3.0)
    n = 6 if quick else 20
    h = np.linspace(0.1, 4.0, n)
    ref = P.curve_h0(h, tol=1e-11)
    fref = np.array([s.f for s in ref])
    rows = []

    def record(name, fn):
        t = time.perf_counter()
        f = np.asarray(fn(), dtype=float)
        dt = time.perf_counter() - t
        rows.append({"method": name, "points": n, "time_per_point_s": dt / n,
                     "max_rel_force_error": float(np.max(np.abs(f / fref - 1)))})

    from nanodrum.curve import force_indentation

    lin = P.linear
    record("linear theory (model error, not solver error)", lambda: [lin.solutions_at_h0(x)[0].f for x in h])
    for method, label in (("fast", "fast path (vectorised Newton shooting, all points at once)"),
                          ("branch", "branch (origin branch traced by ln c, points polished)"),
                          ("mesh", "mesh (fixed graded mesh, own Newton with a banded solve, continued along the curve)")):
        got = {}

        def curve(method=method, got=got):
            got["r"] = force_indentation(1.0, 0.0, 3.0, h, method=method)
            return got["r"].f

        record(label, curve)
        r = got["r"]
        rows[-1]["points_solved_by_fast_path"] = r.methods_used.count(method)
        if r.error_estimate is not None:
            rows[-1]["max_error_estimate"] = float(np.nanmax(r.error_estimate))
    for tol in (1e-6, 1e-8):
        record(f"collocation tol={tol:g}, linear guess per point", lambda tol=tol: [s.f for s in P.curve_h0(h, tol=tol)])
    # single shooting at the reference forces (fixed-force method): error in h0 at the reference force,
    # converted to a force error with the local slope of the reference curve
    m = max(2, n // 4)
    t = time.perf_counter()
    errs, missed = [], 0
    K = np.gradient(fref, h)
    for i in range(m):
        shots = [x for x in P.solve_force(fref[i], method="shooting") if x.success]
        if not shots:
            missed += 1
            continue
        sh = min(shots, key=lambda x: abs(x.h0 - h[i]))
        errs.append(abs(K[i] * (sh.h0 - h[i]) / fref[i]))
    dt = time.perf_counter() - t
    rows.append({"method": "single shooting + scan/Brent (paper's method, fixed force)", "points": m,
                 "time_per_point_s": dt / m, "max_rel_force_error": float(max(errs)) if errs else float("nan"),
                 "points_without_root": missed})
    # one 100-point curve by each exact fast path, in one run (bench.mesh_curve_rows: error on every 10th point
    # against collocation at tol 1e-11, not timed), with the profile of the fastest exact path ("mesh")
    from pipeline.fitting.bench import mesh_curve_rows
    mc = mesh_curve_rows(n_points=30 if quick else 100, methods=("fast", "branch", "mesh"), repeats=1)
    for r in mc["rows"]:
        r["method"] = {"fast": "fast path", "branch": "branch", "mesh": "mesh"}[r["name"]] + r["method"][len(r["name"]):]
        if r["name"] == "mesh":
            r["profile"] = mc["mesh_profile"]
        rows.append(r)
    # the tabulated master curve (w = 0), if built: ratio x linear theory, no solve
    from pipeline.fitting.master_table import TABLE_PATH, MasterTable
    if TABLE_PATH.exists():
        t = time.perf_counter()
        tab = MasterTable()
        lin_t = P.linear
        ft = np.array([tab.ratio(1.0, 3.0, [x / 4.5])[0] * lin_t.solutions_at_h0(x)[0].f for x in h])
        dt = time.perf_counter() - t
        rows.append({"method": "master table (interpolated ratio x linear theory)", "points": n,
                     "time_per_point_s": dt / n, "max_rel_force_error": float(np.nanmax(np.abs(ft / fref - 1))),
                     "points_outside_table": int(np.count_nonzero(~np.isfinite(ft)))})
    base = [r for r in rows if r["method"].startswith("single shooting")][0]["time_per_point_s"]
    for r in rows:
        r["speed_vs_shooting"] = base / r["time_per_point_s"]
    return rows


def _fmt(v, spec=".3g", none="—"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return none
    return format(v, spec)


def _render_benchmark_md(d) -> str:
    la0, la1 = d["load_start"]["loadavg_1_5_15"], d["load_end"]["loadavg_1_5_15"]
    L = ["# Speed against error", "",
         f"Generated by `nanodrum bench{' --quick' if d['quick'] else ''}` ({d['generated']}, "
         f"{d['elapsed_s']:.0f} s). Times on this machine ({d['load_start']['cpus']} CPUs); every ratio is "
         "measured in the same run as its baseline.", ""]
    if d.get("kept_from_previous_run"):
        pg = d.get("part_generated", {})
        L += ["Parts and when they were measured: " + "; ".join(f"{p} {pg.get(p)}" for p in BENCH_PARTS if p in pg)
              + f" (this run: {', '.join(d['parts'])}; the others kept from the previous run).", ""]
    if not d.get("complete", True):
        L += [f"**Incomplete run**: only the parts listed below finished (of {', '.join(d['parts'])}).", ""]
    if d["under_load"]:
        L += [f"**Timings were taken under load**: the machine is shared; 1-minute load average "
              f"{la0[0]:.2f} at the start and {la1[0]:.2f} at the end of the run (on {d['load_start']['cpus']} "
              "CPUs), so absolute times are inflated and noisy; ratios from the same run are more reliable.", ""]
    if d.get("plot"):
        L += [f"![time against force error per solver path, and cost against R_pore/λ]({d['plot']})", ""]
    if "solver" in d:
        L += ["## Solver paths (one curve)", "", f"{d['solver_case']}; reference: {d['solver_reference']}.", "",
              "| method | points | time/point [s] | max rel. force error | speed vs shooting |", "|---|---|---|---|---|"]
        for r in d["solver"]:
            L.append(f"| {r['method']} | {r['points']} | {r['time_per_point_s']:.4f} | "
                     f"{r['max_rel_force_error']:.2e} | {r['speed_vs_shooting']:.1f}× |")
        for r in d["solver"]:
            if r.get("curve_time_s") is not None:
                extra = (f"; the trace of the origin branch {r['trace_time_s']:.2f} s ({r['trace_points']} points)"
                         if r.get("trace_time_s") is not None else "")
                est = (f"; largest per-point error estimate {r['max_error_estimate']:.1e}"
                       if r.get("max_error_estimate") is not None else "")
                by_path = r.get("points_by_the_method", r.get("points_solved_by_fast_path"))
                newton = (f"; {r['newton_iterations']} Newton iterations (fine and coarse mesh)"
                          if r.get("newton_iterations") is not None else "")
                L.append(f"\n{r['method']}: {r['curve_time_s']:.3f} s for the curve{extra}{est}{newton}; points by "
                         f"that path: {by_path}/{r['points']} (error checked on every 10th point).")
            if r.get("profile"):
                L += ["", f"Where the time of the {r['method']} goes (cProfile of an untimed repeat; cumulative):", "",
                      "| function | calls | cumulative [s] | fraction | own [s] |", "|---|---|---|---|---|"]
                for e in r["profile"]["by_cumulative"]:
                    L.append(f"| `{e['function']}` | {e['calls']} | {e['cumulative_s']:.3f} | "
                             f"{100 * e['cumulative_fraction']:.0f} % | {e['own_s']:.3f} |")
                L += ["", "Top by own time:", "", "| function | calls | own [s] |", "|---|---|---|"]
                for e in r["profile"]["by_own_time"][:8]:
                    L.append(f"| `{e['function']}` | {e['calls']} | {e['own_s']:.3f} |")
            if r.get("points_outside_table"):
                L.append(f"\n{r['method']}: {r['points_outside_table']} of {r['points']} points lie outside the "
                         "table (u = h0/h0,max > 0.7) and are excluded from its error.")
        L.append("")
    if "fits" in d:
        f = d["fits"]
        t = f["truth"]
        L += ["## Fits: time against the σ difference to the exact-solver fit", "",
              f"Curves simulated with the exact nonlinear theory (σ = {1e3 * t['tension_N_per_m']:.3g} mN/m, "
              f"κ = {t['bending_rigidity_J']:.3g} J, R_tip = 20 nm; single curve R_pore = 90 nm; global fit "
              f"R_pore = {', '.join(f'{1e9 * r:.0f}' for r in t['multi_pore_radii_m'])} nm; seed {t['seed']}; "
              f"force noise {1e12 * t['force_noise_N']:.1f} pN), processed by the pipeline. Each fit starts "
              "from an empty theory cache (its time includes every theory solve). Δσ: fitted σ relative to "
              "the fit with the exact solver (collocation) on the same data; Δσ/SE: that difference in units "
              "of the exact fit's standard error. \"table\" is the master-table path (no solve per fit "
              "step), \"collocation\"/\"fast\"/\"branch\"/\"mesh\" the exact solver paths, \"linear\" the linear theory "
              "(a model error, not a solver error).", "",
              "| fit | theory | time [s] | target | σ [mN/m] | Δσ vs exact | Δσ/SE | κ [zJ] | nfev | status |",
              "|---|---|---|---|---|---|---|---|---|---|"]
        for r in f["rows"]:
            ok = "✓" if r["meets_target"] else "✗"
            kap = _fmt(None if r["bending_rigidity_J"] is None else 1e21 * r["bending_rigidity_J"], ".4g")
            L.append(f"| {r['fit']} | {r['theory']} | {r['seconds']:.2f} | < {r['target_s']:g} s {ok} | "
                     f"{1e3 * r['tension_N_per_m']:.5f} | {_fmt(r.get('tension_rel_diff_vs_exact'), '+.2e')} | "
                     f"{_fmt(r.get('tension_diff_over_stderr'), '+.3f')} | {kap} | {r['nfev']} | {r['status']} |")
        missing = [k for k in {r['fit'] for r in f['rows']} if not any(
            r['fit'] == k and r['theory'] == 'collocation' for r in f['rows'])]
        if missing:
            L.append(f"\nNo exact-solver fit in this run for: {', '.join(missing)} (—: no reference).")
        L.append("")
    if "fit_profile" in d:
        pr = d["fit_profile"]
        L += [f"### Where the time of a nonlinear fit goes (cProfile, theory \"{pr['theory']}\", "
              f"{pr['seconds_profiled']:.2f} s under the profiler)", "",
              "| function | calls | cumulative [s] | fraction | own [s] |", "|---|---|---|---|---|"]
        for e in pr["by_cumulative"]:
            L.append(f"| `{e['function']}` | {e['calls']} | {e['cumulative_s']:.3f} | "
                     f"{100 * e['cumulative_fraction']:.0f} % | {e['own_s']:.3f} |")
        L += ["", "Top by own time:", "", "| function | calls | own [s] |", "|---|---|---|"]
        for e in pr["by_own_time"][:8]:
            L.append(f"| `{e['function']}` | {e['calls']} | {e['own_s']:.3f} |")
        L.append("")
    if "cost" in d:
        c = d["cost"]
        L += ["## Cost per curve against R_pore/λ", "",
              f"λ = R_tip/√σ̃ (scaled), so R_pore/λ = R̃_pore √σ̃; R̃_pore = {c['pore_scaled']:g} fixed, σ̃ = "
              f"(R_pore/λ / R̃_pore)². One curve of {c['points']} points, h̃0 = u h̃0,max with u geometric in "
              f"[{c['u_range'][0]:g}, {c['u_range'][1]:g}]; solver tolerance {c['tol']:g}; accuracy: max. relative "
              f"force error against collocation at tol {c['ref_tol']:g} (same run, not timed). A curve under 1 s: best "
              f"of {c.get('repeats', 1)} timings.", "",
              "| R_pore/λ | σ̃ | method | time/curve [s] | cost vs R_pore/λ = 1 | max rel. force error | "
              "points by fast / branch path | reference: mean mesh nodes / Newton iterations | status |",
              "|---|---|---|---|---|---|---|---|---|"]
        for r in c["rows"]:
            fp = "—" if r["points_by_fast_path"] is None else f"{r['points_by_fast_path']}/{r['points']}"
            st = "ok" if r["all_success"] else f"{r['n_failed']} failed"
            L.append(f"| {r['pore_over_lambda']:g} | {r['sigma_scaled']:.4g} | {r['method']} | "
                     f"{r['time_per_curve_s']:.3f} | {r['cost_vs_ratio_1']:.2f}× | "
                     f"{_fmt(r['max_rel_force_error'], '.2e')} | {fp} | "
                     f"{_fmt(r.get('reference_mean_nodes'), '.0f')} / {_fmt(r.get('reference_mean_iterations'), '.0f')} "
                     f"| {st} |")
        L += ["", "Solver work per curve (an untimed profiled repeat of each timed solve): scipy `solve_bvp` calls, "
              "their Newton solves and sparse LU factorisations, the collocation formulations run (standard / "
              "τ-parametrised) and the share of the time in the LU factorisation.", "",
              "| R_pore/λ | method | solve_bvp | Newton solves | LU factorisations | standard / τ runs | LU share |",
              "|---|---|---|---|---|---|---|"]
        for r in c["rows"]:
            w = r.get("work")
            if not w:
                continue
            L.append(f"| {r['pore_over_lambda']:g} | {r['method']} | {w['bvp_solves']} | {w['newton_solves']} | "
                     f"{w['lu_factorisations']} | {w['standard_formulation_runs']} / {w['tau_formulation_runs']} | "
                     f"{_fmt(None if w['lu_time_fraction'] is None else 100 * w['lu_time_fraction'], '.0f')} % |")
        L.append("")
        for m, s in c["summary"].items():
            L.append(f"- **{m}**: max/min cost over the range = {s['max_over_min_cost']:.2f}× — "
                     f"{'within' if s['within_3x'] else 'NOT within'} the 3× target; worst force error "
                     f"{_fmt(s['worst_rel_force_error'], '.1e')}.")
        if d.get("cost_note"):
            L += ["", d["cost_note"]]
        L.append("")
    if "batch" in d:
        b = d["batch"]
        L += ["## Batch throughput", "",
              f"{b['n']} simulated curve files ({b['points_per_curve']} points each, tensions "
              f"{', '.join(f'{1e3 * s:g}' for s in b['tensions_N_per_m'])} mN/m cycled, distinct noise per "
              "curve), each read, processed (default options, piecewise contact) and fitted (linear theory, σ "
              "with κ = 1e-19 J fixed), reports streamed to a JSON Lines file "
              "(`pipeline.batch.stream_batch`). 1 worker: in this process; 2 workers: a process pool "
              "(start-up included).", "",
              "| workers | curves | time [s] | curves/s | speed-up vs 1 | time scaled to 1000 curves [s] | "
              "target < 60 s (2 cores) | load (1 min) before → after |", "|---|---|---|---|---|---|---|---|"]
        for r in b["runs"]:
            scaled = r["seconds"] * 1000.0 / max(b["n"], 1)
            tgt = ("✓" if scaled < 60 else "✗") if r["workers"] == 2 else ""
            L.append(f"| {r['workers']} | {r['curves']} | {r['seconds']:.1f} | {r['curves_per_s']:.2f} | "
                     f"{r['speedup_vs_1']:.2f}× | {scaled:.0f} | {tgt} | "
                     f"{r['load_before']['loadavg_1_5_15'][0]:.2f} → {r['load_after']['loadavg_1_5_15'][0]:.2f} |")
        cpu = [r for r in b["runs"] if r.get("cpu_seconds") is not None]
        if cpu:
            L += ["", "CPU time (this process and the pool's worker processes; independent of other load): "
                  + "; ".join(f"{r['workers']} worker(s) {r['cpu_seconds']:.1f} s = {r['cpu_ms_per_curve']:.1f} ms "
                              "per curve" for r in cpu)
                  + f". On {b['runs'][-1]['workers']} otherwise idle cores the {b['n']} curves would take about "
                    f"{cpu[-1]['cpu_seconds'] / max(b['runs'][-1]['workers'], 1):.0f} s (CPU time / cores; "
                    "the target is < 60 s for 1000)."]
        e = b["sigma_rel_error_vs_truth"]
        L += ["", f"Reports identical for 1 and 2 workers (timings removed): "
              f"{'yes' if b['reports_identical_across_workers'] else 'NO'}. Fit status: "
              f"{b['runs'][0]['fit_by_status']}. σ against the truth (linear fit of the linear-theory "
              f"simulation): median relative error {_fmt(e['median'], '+.2e')}, 90th percentile of |error| "
              f"{_fmt(e['p90_abs'], '.2e')} (n = {e['n']})."]
        if d.get("batch_note"):
            L += ["", d["batch_note"]]
        L.append("")
    if "memory" in d:
        m = d["memory"]
        L += ["## Memory over a force map (streamed)", "",
              "A synthetic force map, generated curve by curve (never held), streamed by "
              "`pipeline.batch.stream_curves`: each curve processed, fitted, its report written as one JSON "
              "line, then dropped. One fresh Python process per N; RSS = `resource.getrusage` peak.", ""]
        rows = [r for r in m["rows"] if "peak_rss_MB" in r]
        if rows:
            r0 = rows[0]
            L += [f"Per curve: {r0['points_per_curve']} points, contact method `{r0['contact_method']}`, fit "
                  f"`{r0['fit']}`. RSS now: `VmRSS` of /proc/self/status.", "",
                  "| curves | mode | RSS after 50 curves [MB] | RSS at the end [MB] | peak RSS [MB] | time [s] | "
                  "report file [MB] | status |", "|---|---|---|---|---|---|---|---|"]
            for r in rows:
                L.append(f"| {r['n']} | {r.get('mode', 'streamed')} | {_fmt(r.get('rss_after_50_MB'), '.1f')} | "
                         f"{_fmt(r.get('rss_end_MB'), '.1f')} | {r['peak_rss_MB']:.1f} | {r['seconds']:.0f} | "
                         f"{r['jsonl_bytes'] / 1e6:.1f} | {r['by_status']} |")
            st = [r for r in rows if r.get("mode", "streamed") == "streamed"]
            if len(st) >= 2:
                L.append(f"\nStreamed: peak RSS growth from {st[0]['n']} to {st[-1]['n']} curves "
                         f"{_fmt(m['peak_rss_growth_MB'], '+.1f')} MB; RSS at the end "
                         f"{_fmt(st[0].get('rss_end_MB'), '.1f')} → {_fmt(st[-1].get('rss_end_MB'), '.1f')} MB. "
                         "The held row is the contrast: the same curves generated into a list first.")
        for r in m["rows"]:
            if "error" in r:
                L.append(f"\nN = {r['n']}: the measurement failed: {r['error'][-300:]}")
        if d.get("memory_note"):
            L += ["", d["memory_note"]]
        L.append("")
    return "\n".join(L) + "\n"


BENCH_PARTS = ("solver", "fits", "cost", "batch", "memory")
BENCH_PLOT = "speed_vs_error.png"


def _bench_plot(out: Path, d) -> bool:
    """``speed_vs_error.png`` from the benchmark record: (left) time per point against the max. relative
    force error of each solver path, (right) time per curve against R_pore/λ per exact method.  False
    (no file) when neither part is in the record."""
    if "solver" not in d and "cost" not in d:
        return False
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    ax = axes[0]
    for i, r in enumerate(d.get("solver", [])):
        e = max(float(r["max_rel_force_error"]), 1e-16)
        ax.loglog(r["time_per_point_s"], e, "o", color=f"C{i % 10}", label=r["method"][:48])
    ax.set_xlabel("time per point [s]")
    ax.set_ylabel("max. relative force error")
    ax.set_title(d.get("solver_case", "solver paths"), fontsize=9)
    ax.legend(fontsize=6, loc="best")
    ax.grid(True, which="both", lw=0.3)
    ax = axes[1]
    if "cost" in d:
        rows = d["cost"]["rows"]
        for m in dict.fromkeys(r["method"] for r in rows):
            mine = [r for r in rows if r["method"] == m]
            line, = ax.loglog([r["pore_over_lambda"] for r in mine], [r["time_per_curve_s"] for r in mine], "o-",
                              label=m)
            fb = [r for r in mine if r.get("points_by_fast_path") == 0]  # every point by its collocation fallback
            if fb:
                ax.loglog([r["pore_over_lambda"] for r in fb], [r["time_per_curve_s"] for r in fb], "o", ms=11,
                          mfc="none", color=line.get_color())
        ax.set_xlabel("R_pore / λ")
        ax.set_ylabel(f"time per curve of {d['cost']['points']} points [s]")
        ax.set_title("cost against R_pore/λ (w = 0, R̃_pore = 3; ringed: all points by the collocation "
                     "fallback)", fontsize=8)
        ax.legend(fontsize=8)
        ax.grid(True, which="both", lw=0.3)
    la = d.get("load_start", {}).get("loadavg_1_5_15", [math.nan])[0]
    fig.suptitle(f"nanodrum bench ({d.get('generated')}; 1-min load at the start {la:.2f} on "
                 f"{d.get('load_start', {}).get('cpus')} CPUs: absolute times inflated, ratios within a run)",
                 fontsize=8)
    fig.tight_layout()
    tmp = out / (BENCH_PLOT + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, out / BENCH_PLOT)
    return True


def render_benchmark(out="reports") -> Path:
    """Re-render ``speed_vs_error.md`` and its plot from ``bench_results.json`` (no measurement)."""
    out = Path(out)
    d = json.loads((out / "bench_results.json").read_text())
    d["plot"] = BENCH_PLOT if _bench_plot(out, d) else None
    _atomic_write(out / "speed_vs_error.md", _render_benchmark_md(d))
    return out / "speed_vs_error.md"


def write_benchmark(out="reports", quick=False, batch_n=None, memory_n=None, parts=BENCH_PARTS):
    """``nanodrum bench``: every benchmark part into ``bench_results.json`` and ``speed_vs_error.md``.

    Parts: ``solver`` (time per point and force error of each solver path),
    ``fits`` (single-curve and 3-pore fits per theory, σ against the exact-solver
    fit, and a cProfile of one nonlinear fit), ``cost`` (cost per curve against
    R_pore/λ), ``batch`` (throughput on 1 and 2 cores, ``batch_n`` curves, default
    1000, quick 40) and ``memory`` (peak RSS of a streamed force map for
    ``memory_n`` curves, default (1000, 10000), quick (100, 1000)).
    """
    from pipeline.fitting import bench

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    d = {"generated": time.strftime("%Y-%m-%d %H:%M:%S"), "quick": bool(quick), "python": platform.python_version(),
         "parts": list(parts), "load_start": bench.load_info()}
    d["part_generated"] = {p: d["generated"] for p in parts}
    old = out / "bench_results.json"
    if set(parts) != set(BENCH_PARTS) and old.exists():
        # re-running some parts: keep the other parts of the previous run (each with its own time stamp;
        # every ratio is within one part, so still measured in the same run as its baseline)
        try:
            prev = json.loads(old.read_text())
        except (OSError, ValueError):
            prev = {}
        keys = {"solver": ("solver", "solver_case", "solver_reference"), "fits": ("fits", "fit_profile"),
                "cost": ("cost",), "batch": ("batch",), "memory": ("memory", "memory_note")}
        for p in BENCH_PARTS:
            if p in parts or keys[p][0] not in prev:
                continue
            for k in keys[p]:
                if k in prev:
                    d[k] = prev[k]
            d["part_generated"][p] = prev.get("part_generated", {}).get(p, prev.get("generated"))
            d.setdefault("kept_from_previous_run", []).append(p)

    def say(msg):
        print(f"[bench {time.perf_counter() - t0:6.0f} s] {msg}", flush=True)

    def flush(final=False):
        """Write what is done so far (a run stopped half-way leaves the finished parts)."""
        d["load_end"] = bench.load_info()
        d["elapsed_s"] = time.perf_counter() - t0
        d["complete"] = final
        cpus = d["load_start"]["cpus"] or 1
        d["under_load"] = bool(max(d["load_start"]["loadavg_1_5_15"][0], d["load_end"]["loadavg_1_5_15"][0])
                               > 0.5 * cpus)
        _atomic_write(out / "bench_results.json", json.dumps(d, indent=1, default=str))
        if final:
            d["plot"] = BENCH_PLOT if _bench_plot(out, d) else None
        _atomic_write(out / "speed_vs_error.md", _render_benchmark_md(d))

    if "solver" in parts:
        say("solver paths")
        d["solver"] = _solver_rows(quick)
        d["solver_case"] = "σ̃ = 1, w = 0, R̃_pore = 3, h̃0 in [0.1, 4]"
        d["solver_reference"] = "collocation tol = 1e-11"
        flush()
    if "fits" in parts:
        say("fits")
        d["fits"] = bench.fit_speed_error(quick=quick)
        say("profile of a nonlinear fit")
        d["fit_profile"] = bench.profile_fit("table" if quick else "collocation")
        flush()
    if "cost" in parts:
        say("cost against R_pore/lambda")
        d["cost"] = bench.cost_vs_pore_over_lambda(**(
            dict(ratios=(1, 1000), n_points=5) if quick else dict(ratios=(1, 10, 30, 100, 1000), n_points=10)))
        flush()
    if "batch" in parts:
        n = int(batch_n) if batch_n else (40 if quick else 1000)
        say(f"batch throughput, {n} curves")
        d["batch"] = bench.batch_throughput(n=n)
        flush()
    if "memory" in parts:
        ns = tuple(memory_n) if memory_n else ((100, 1000) if quick else (1000, 10000))
        say(f"memory, {ns} curves")
        d["memory"] = bench.memory_vs_n(ns=ns, fit="slope", contact_method="threshold")
        d["memory_note"] = ("The memory run uses the cheap `threshold` contact method and the slope fit so that "
                            "10 000 curves finish in minutes on this machine; the per-curve σ fit's only "
                            "persistent state is the theory cache, an LRU of 512 entries (bounded).")
    flush(final=True)
    say(f"benchmark written to {out / 'speed_vs_error.md'}")
    return d
