"""Adhesion report: branch figures, hysteresis numbers and paper comparison (PNG + Markdown + JSON).

``write_adhesion_report(out_dir, quick=False) -> bool`` computes the data first (JSON), then draws
the figures with matplotlib and writes a Markdown summary.  The physics lives in nanodrum/.
"""

from __future__ import annotations

import json
import math
import os
import time

import numpy as np

__all__ = ["write_adhesion_report", "write_timing"]


def _plot_set(ax, bs, mark="stability"):
    for b in bs.branches:
        x, y = b.h0, b.f
        if mark == "stability":
            st = b.labels["stable_force"]
            ax.plot(np.where(st, x, np.nan), np.where(st, y, np.nan), "-", color="k", lw=1.5)
            ax.plot(np.where(~st, x, np.nan), np.where(~st, y, np.nan), ":", color="k", lw=1)
        else:
            ov = b.labels["overhang"]
            l, = ax.plot(np.where(~ov, x, np.nan), np.where(~ov, y, np.nan), "-", lw=1.8)
            ax.plot(np.where(ov, x, np.nan), np.where(ov, y, np.nan), "-", lw=0.6, color=l.get_color())


def write_adhesion_report(out_dir, quick=False) -> bool:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from nanodrum.branches import trace_branches
    from nanodrum.stability import classify
    from nanodrum import adhesion as A

    os.makedirs(out_dir, exist_ok=True)
    t0 = time.perf_counter()
    res = {"timing_s": {}}
    sets = {}
    ws = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0] if not quick else [0.0, 2.0]
    for w in ws + ([10.0, 15.0, 20.0] if not quick else [20.0]):
        t = time.perf_counter()
        bs = trace_branches(1.0, w, 3.0)
        t1 = time.perf_counter()
        sets[w] = classify(bs)
        res["timing_s"][f"trace sigma=1 w={w:g} ({len(bs.branches)} branches)"] = t1 - t
        res["timing_s"][f"classify sigma=1 w={w:g}"] = time.perf_counter() - t1
    ends_sets = [(1.0, w, sets[w]) for w in sets]
    if not quick:  # the sigma = 4 hairpin case (R_pore = 3): ends and timing
        t = time.perf_counter()
        bs4 = trace_branches(4.0, 25.0, 3.0)
        res["timing_s"][f"trace sigma=4 w=25 ({len(bs4.branches)} branches)"] = time.perf_counter() - t
        ends_sets.append((4.0, 25.0, bs4))
    res["branch_ends"] = _branch_ends(ends_sets)
    res["timing_compare"] = [] if quick else _compare_fold_batching(trace_branches, sets, res["timing_s"])
    h = A.hysteresis(1.0, 2.0, 3.0, sets[2.0])
    res["hysteresis_w2"] = h.to_dict()
    r05 = A.barrier_at(1.0, 2.0, 3.0, A._origin_branch(sets[2.0]), 0.5)
    res["barrier_f0.5_w2"] = r05
    res["detachment_w20"] = A.detachment(1.0, 20.0, 3.0, sets[20.0]).to_dict()
    res["threshold"] = {}
    for s in ([1.0] if quick else [1.0 / 16, 1.0]):
        res["threshold"][f"{s:g}"] = A.threshold_adhesion(s, 3.0).to_dict()
    res["branches"] = {f"{w:g}": sets[w].to_dict(points=True) for w in sets}
    ok = bool(h.success and res["detachment_w20"]["found"])
    res["splitting"] = A.splitting_point(1.0, 3.0, 0.24, -8.4, 15.3).to_dict()
    res["detachment_curves"] = {}
    for s_, ws_ in (((1.0, 3.0),) if quick else ((1 / 16, 0.6), (0.25, 1.2), (1.0, 3.0), (4.0, 25.0))):
        res["detachment_curves"][f"{s_:g}"] = A.detachment_curve(s_, 3.0, ws_, n_up=30, n_down=25).to_dict()
    if "4" in res["detachment_curves"]:
        res["sigma4"] = _sigma4_detachment(A, res["detachment_curves"]["4"], res["timing_s"])
    with open(os.path.join(out_dir, "adhesion_results.json"), "w") as fh:
        json.dump(res, fh, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else float(o))
    # figures
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for w in ws:
        br = A._origin_branch(sets[w])
        if br is not None:
            st = br.labels["stable_force"]
            l, = ax.plot(np.where(st, br.h0, np.nan), br.f, "-", label=f"w={w:g}")
            ax.plot(np.where(~st, br.h0, np.nan), br.f, ":", color=l.get_color())
    ax.set(xlabel="h0 / R_tip", ylabel="f", xlim=(0, 4.5), ylim=(-1, 6), title="sigma=1, origin branches")
    ax.legend(); fig.savefig(os.path.join(out_dir, "adhesion_force_indentation_w0-5.png"), dpi=120); plt.close(fig)
    if not quick:
        fig, ax = plt.subplots(figsize=(6, 4.5))
        for w in (5.0, 10.0, 15.0):
            _plot_set(ax, sets[w], mark="overhang")
        ax.set(xlabel="h0", ylabel="f", title="w=5,10,15 (thin: overhang)")
        fig.savefig(os.path.join(out_dir, "adhesion_w5_10_15.png"), dpi=120); plt.close(fig)
    _extra_figures(out_dir, plt, sets, res, quick)
    _write_timing(out_dir, res)
    hh = res["hysteresis_w2"]
    md = ["# Adhesion report", "", "| quantity | paper | ours |", "|---|---|---|",
          f"| equal-energy transition f (w=2) | 0.414 | {hh['f_transition']:.4f} |",
          f"| barrier at transition (kappa) | ~1 | {hh['barrier_transition_kappa']:.3f} |",
          f"| barrier drop at f=0.5 | ~20 % | {100 * (1 - r05['barrier_from_small_h0'] / hh['barrier_transition']):.0f} % |",
          f"| f_det, h0 (w=20) | -49, 3.6 | {res['detachment_w20']['f_det']:.3f}, {res['detachment_w20']['h0_det']:.3f} |"]
    for s, t in res["threshold"].items():
        md.append(f"| w_thr(sigma={s}) | {'1.25' if s == '1' else '0.22'} | {t['w_thr']:.3f} |")
    sp = res["splitting"]
    md.append(f"| branch splitting w (sigma=1) | ~15.3 | {sp['w_split']:.5f} (f={sp['f']:.3f}, h0={sp['h0']:.3f}) |")
    for s_, dc in res["detachment_curves"].items():
        w0 = (f"{dc['w_zero']:.4f}" if dc["w_zero_status"] == "found" else
              f"{dc['w_zero_status'].replace('_', ' ')}: {dc['w_zero_message']}")
        md.append(f"| w_0 (back-bend touches f=0), sigma={s_} | - | {w0} |")
        md.append(f"| f_det/w at w={dc['w'][-1]:g}, sigma={s_} (limit -sqrt(1+R_pore^2)={dc['limit_geometric']:.4f}) |"
                  f" geometry only | {dc['large_w_ratio']:.4f} |")
    if "sigma4" in res:
        md += _sigma4_markdown(res["sigma4"], res["detachment_curves"]["4"])
    md += _branch_ends_markdown(res["branch_ends"])
    md += ["", "Timing (s): " + ", ".join(f"{k}: {v:.1f}" for k, v in res["timing_s"].items()),
           f"", f"total {time.perf_counter() - t0:.0f} s"]
    with open(os.path.join(out_dir, "adhesion_report.md"), "w") as fh:
        fh.write("\n".join(md) + "\n")
    return ok


_END_MEANING = {
    "origin": "c -> 0 (the branch from the flat membrane)",
    "pore_edge": "contact radius at the pore edge",
    "f_min": "force window (default domain)", "f_max": "force window (default domain)", "domain": "domain",
    "rim_crossing_switch": "the free membrane touches the pore wall below the rim",
    "closed_loop": "the branch closes on itself",
    "axis": "the profile runs into the symmetry axis (self-contact)",
    "max_arclength": "profile length at the shooting's limit 3 R_pore + 3 (growing tether)",
    "tether": ("growing tether at |f| ~ 2 sqrt(2 sigma) (radius 1/sqrt(2 sigma)), traced until the shooting"
               " residual is too steep to follow (the stage of the max_arclength ends; continuation not traced)"),
    "hairpin": "turn not followed (set incomplete)",
    "no_rim_solution": "profiles nearby stop reaching the rim (unresolved)",
    "step_underflow": "step underflow (unresolved)", "max_points": "point limit (unresolved)",
}


def _branch_ends(ends_sets):
    out = []
    for sig, w, bs in ends_sets:
        out.append({"sigma": sig, "w": w, "complete": bool(bs.complete), "message": bs.message,
                    "branches": [{"ends": list(b.ends), "n_points": int(b.u.size),
                                  "f_range": [float(b.f.min()), float(b.f.max())]} for b in bs.branches]})
    return out


def _branch_ends_markdown(rows):
    md = ["", "## Branch ends (R_pore = 3, default domain)", "",
          "Every branch of `trace_branches` with the reason its tracing stopped at either end; hairpins",
          "(turns tighter than the smallest step) are followed in stretched local coordinates.", "",
          "| sigma | w | complete | branch ends (f range) |", "|---|---|---|---|"]
    seen = set()
    for r in rows:
        ends = "; ".join(f"{b['ends'][0]} / {b['ends'][1]} ({b['f_range'][0]:.2f}..{b['f_range'][1]:.2f})"
                         for b in r["branches"])
        seen.update(e for b in r["branches"] for e in b["ends"])
        md.append(f"| {r['sigma']:g} | {r['w']:g} | {'yes' if r['complete'] else 'NO'} | {ends} |")
    md += ["", "End labels: " + "; ".join(f"`{e}`: {_END_MEANING.get(e, e)}" for e in sorted(seen)) + "."]
    return md


def _sigma4_detachment(A, dc, timing):
    """sigma = 4 (R_pore = 3): f_det against w from the detachment curve, and the protocol on traced sets."""
    from nanodrum.branches import trace_branches
    from nanodrum.stability import classify
    rows = []
    for w in (4.2, 4.6, 5.0, 5.3, 5.4, dc["w_exchange"], 5.5, 6.0, 10.0, 25.0, 100.0, 400.0):
        if math.isfinite(w):
            r = A.detachment_at(_Curve(dc), w)
            if r is not None:
                rows.append(r)
    checks = []
    for w in (5.0, 5.3, 10.0):
        t = time.perf_counter()
        bs = classify(trace_branches(4.0, w, 3.0))
        d = A.detachment(4.0, w, 3.0, bs)
        timing[f"trace+classify sigma=4 w={w:g}"] = time.perf_counter() - t
        r = A.detachment_at(_Curve(dc), w)
        checks.append({"w": w, "protocol_f_det": d.f_det, "protocol_h0_det": d.h0_det, "protocol_kind": d.kind,
                       "protocol_f_backbend": d.f_backbend, "curve_f_det": r["f"] if r else math.nan,
                       "curve_fold": r["fold"] if r else "", "message": d.message})
    return {"table": rows, "protocol_checks": checks}


class _Curve:
    """Attribute view of a DetachmentCurve dict (for adhesion.detachment_at)."""

    def __init__(self, d):
        self.__dict__.update(d)


def _sigma4_markdown(s4, dc):
    md = ["", "## Detachment at sigma = 4 (R_pore = 3)", "",
          f"- The origin branch starts into the third quadrant (f < 0 at c = e^-8) above w = {dc['w_third_quadrant']:.6f}"
          " (4 in the limit c -> 0; linear theory 4): from there a pull-off force exists, at a fold of the"
          " origin branch near h0 = 0 (near-origin fold).",
          f"- The back-bend fold is born at w = {dc['w_low_end']:.4f} (cusp with the upper spinodal) already at f < 0.",
          f"- The leaving point exchanges from the near-origin fold to the back-bend at w_x = {dc['w_exchange']:.6f}"
          f" (brentq bracket {dc['exchange_bracket']:.0e} in w, |f_bb - f_no| = {dc['exchange_mismatch']:.1e} there):"
          f" f_det = {dc['f_exchange']:.5f} is continuous, h0_det jumps from {dc['h0_exchange_near_origin']:.4f}"
          f" to {dc['h0_exchange_back_bend']:.4f}.",
          f"- w_0: {dc['w_zero_status'].replace('_', ' ')} ({dc['w_zero_message']}).", "",
          "| w | f_det | h0_det | f_det/w | fold |", "|---|---|---|---|---|"]
    for r in s4["table"]:
        md.append(f"| {r['w']:.6g} | {r['f']:.5f} | {r['h0']:.4f} | {r['f'] / r['w']:.4f} | {r['fold']} |")
    md += ["", "Cross-check: the push-and-pull protocol (`detachment`) on traced branch sets against the curve.", "",
           "| w | protocol f_det | protocol h0_det | back-bend f | curve f_det | curve fold |", "|---|---|---|---|---|---|"]
    for c in s4["protocol_checks"]:
        md.append(f"| {c['w']:g} | {c['protocol_f_det']:.6f} | {c['protocol_h0_det']:.4f} | "
                  f"{c['protocol_f_backbend']:.6f} | {c['curve_f_det']:.6f} | {c['curve_fold']} |")
    return md


def _compare_fold_batching(trace_branches, sets, timing, ws=(2.0, 10.0, 20.0), cpu=None):
    """Same run: trace_branches with the folds refined per branch (batch_folds=False, the earlier code
    path) against the batched default already timed in ``timing`` (and, if given, ``cpu``: CPU times of the
    same keys); folds compared value by value."""
    out = []
    for w in ws:
        t, c = time.perf_counter(), time.process_time()
        old = trace_branches(1.0, w, 3.0, batch_folds=False)
        t_old, c_old = time.perf_counter() - t, time.process_time() - c
        key = next(k for k in timing if k.startswith(f"trace sigma=1 w={w:g} "))
        fa = [fo for b in old.branches for fo in b.folds]
        fb = [fo for b in sets[w].branches for fo in b.folds]
        diff = (max([max(abs(x.f - y.f), abs(x.h0 - y.h0), abs(x.u - y.u), abs(x.index - y.index))
                     for x, y in zip(fa, fb)] + [0.0]) if len(fa) == len(fb) else math.inf)
        row = {"w": w, "per_branch_s": t_old, "batched_s": timing[key], "ratio": t_old / timing[key],
               "n_folds": len(fb), "max_fold_difference": diff}
        if cpu and key in cpu:
            row.update(per_branch_cpu_s=c_old, batched_cpu_s=cpu[key])
        out.append(row)
    return out


def _load():
    try:
        return ", ".join(f"{v:.1f}" for v in os.getloadavg()) + " (1, 5, 15 min)"
    except OSError:
        return "unknown"


def _write_timing(out_dir, res):
    cpu = res.get("cpu_s", {})
    lines = ["# Adhesion: timing of tracing all branches", "",
             "Wall time of `trace_branches` (all branches, folds refined) and of `classify`, R_pore = 3,",
             "default domain (sigma = 4 rows: trace + classify + detachment); measured by the run that",
             f"wrote this file on this machine (2 cores shared with other jobs; load at the end:",
             f"{_load()}" + (f"; at the start: {res['load_start']}" if res.get("load_start") else "") + ")."]
    if cpu:
        lines += ["CPU: the process time of the same call (all threads; the tracer's threads take turns, so",
                  "on an idle machine wall ≈ CPU, and on a loaded one CPU is the better measure of the code)."]
    lines += ["", "| case | seconds |" + (" CPU s |" if cpu else ""), "|---|---|" + ("---|" if cpu else "")]
    for k, v in res["timing_s"].items():
        lines.append(f"| {k} | {v:.1f} |" + (f" {cpu[k]:.1f} |" if k in cpu else (" |" if cpu else "")))
    if res.get("timing_compare"):
        lines += ["", "Same run, sigma = 1: folds of all branches refined in one batch (default) against one",
                  "refinement per branch (`trace_branches(..., batch_folds=False)`, the earlier code path).", "",
                  "| w | per branch (s) | batched (s) | ratio | CPU per branch / batched (s) | folds | "
                  "max fold difference |", "|---|---|---|---|---|---|---|"]
        for c in res["timing_compare"]:
            cc = (f"{c['per_branch_cpu_s']:.1f} / {c['batched_cpu_s']:.1f}" if "batched_cpu_s" in c else "")
            lines.append(f"| {c['w']:g} | {c['per_branch_s']:.1f} | {c['batched_s']:.1f} | {c['ratio']:.2f} | {cc} | "
                         f"{c['n_folds']} | {c['max_fold_difference']:.1e} |")
    with open(os.path.join(out_dir, "adhesion_timing.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")


def write_timing(out_dir="reports", ws=(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 10.0, 15.0, 20.0), sigma4=True, compare=True):
    """Time the cases of the adhesion report's timing table and write adhesion_timing.md (only that file): for
    sigma = 1, R_pore = 3 trace_branches and classify at each w; with ``sigma4`` the sigma = 4 hairpin case
    (w = 25, trace) and the protocol checks (w = 5, 5.3, 10: trace + classify + detachment); with ``compare``
    the fold-batching comparison of :func:`write_adhesion_report` (w = 2, 10, 20 in ``ws``).  The rows are those
    of the full report (plus the shooting lanes and calls per trace) — the table without the rest of the report."""
    from nanodrum.branches import trace_branches
    from nanodrum.stability import classify
    from nanodrum import adhesion as A
    res = {"timing_s": {}, "cpu_s": {}, "load_start": _load()}
    sets = {}

    def timed(fn):  # (result, wall s, CPU s)
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        return out, time.perf_counter() - t, time.process_time() - c

    def record(key, wall, cpu):
        res["timing_s"][key], res["cpu_s"][key] = wall, cpu

    for w in ws:
        bs, tw, tc = timed(lambda: trace_branches(1.0, w, 3.0))
        record(f"trace sigma=1 w={w:g} ({len(bs.branches)} branches, {bs.n_lanes} lanes)", tw, tc)
        sets[w], tw, tc = timed(lambda: classify(bs))
        record(f"classify sigma=1 w={w:g}", tw, tc)
    if sigma4:
        bs4, tw, tc = timed(lambda: trace_branches(4.0, 25.0, 3.0))
        record(f"trace sigma=4 w=25 ({len(bs4.branches)} branches, {bs4.n_lanes} lanes)", tw, tc)
        for w in (5.0, 5.3, 10.0):
            def run(w=w):
                bs = classify(trace_branches(4.0, w, 3.0))
                A.detachment(4.0, w, 3.0, bs)
            _, tw, tc = timed(run)
            record(f"trace+classify sigma=4 w={w:g}", tw, tc)
    cw = tuple(w for w in (2.0, 10.0, 20.0) if w in sets)
    res["timing_compare"] = (_compare_fold_batching(trace_branches, sets, res["timing_s"], cw, res["cpu_s"])
                             if compare and cw else [])
    os.makedirs(out_dir, exist_ok=True)
    _write_timing(out_dir, res)
    return res


def _extra_figures(out_dir, plt, sets, res, quick):
    from nanodrum.batchshoot import shoot_batch
    from nanodrum.constrained import constrained_family, cusp_point, cusp_branch
    from nanodrum.stability import stability_indices
    bs = sets[20.0]
    # cusp branch: start at a sign change of d psi_rim/dk on a w = 20 branch, continued both ways in f
    start = None
    for b in bs.branches:
        _, _, _, p = stability_indices(1.0, 20.0, 3.0, b.u, b.f)
        j = np.flatnonzero(p["G_k"][:-1] * p["G_k"][1:] < 0)
        j = [i for i in j if -30 < b.f[i] < -20]
        if j:
            start = (b.f[j[0]], b.u[j[0]], b.k[j[0]])
            break
    cusp = []
    if start is not None:
        f0, u0, k0 = start
        uu, kk, _, ok = cusp_point(1.0, 3.0, f0, u0, k0)
        if ok:
            dn = cusp_branch(1.0, 3.0, np.linspace(f0, -60, 60), uu, kk)
            upb = cusp_branch(1.0, 3.0, np.linspace(f0, 10, 60), uu, kk)
            cusp = dn[::-1] + upb[1:]
    res["cusp_branch"] = cusp
    fig, ax = plt.subplots(figsize=(6.5, 5))
    _plot_set(ax, bs)
    if cusp:
        ax.plot([c["h0"] for c in cusp], [c["f"] for c in cusp], "-", color="tab:red", lw=1, label="cusp branch")
        ax.legend()
    ax.set(xlabel="h0 / R_tip", ylabel="f", title="w=20: minima solid, maxima dotted, cusp branch red")
    fig.savefig(os.path.join(out_dir, "adhesion_w20.png"), dpi=120); plt.close(fig)
    # energy against contact angle at several forces (w = 20)
    fig, ax = plt.subplots(figsize=(6.5, 5))
    for f in ((-4.0,) if quick else (-3.0, -4.0, -4.8, -6.0)):
        fams = constrained_family(1.0, 20.0, 3.0, f)
        col = None
        for fam in fams:
            l, = ax.plot(np.degrees(fam.alpha), fam.energy_force, "-", color=col, lw=1,
                         label=None if col else f"f={f:g}")
            col = l.get_color()
    # y range around the stationary (regular) solutions at these forces, which are marked
    est = []
    for b in bs.branches:
        for f in ((-4.0,) if quick else (-3.0, -4.0, -4.8, -6.0)):
            j = np.flatnonzero((b.f[:-1] - f) * (b.f[1:] - f) < 0)
            est += [(math.degrees(b.alpha[i]), b.energy_force[i]) for i in j]
    if est:
        ea = np.array(est)
        ax.plot(ea[:, 0], ea[:, 1], "k.", ms=4, label="regular solutions")
        ax.set_ylim(ea[:, 1].min() - 3, min(ea[:, 1].max(), ea[:, 1].min() + 40) + 3)
    ax.set(xlabel="contact angle alpha (deg)", ylabel="E^F (pi kappa)", title="w=20: energy vs contact angle",
           xlim=(30, 75))
    ax.legend()
    fig.savefig(os.path.join(out_dir, "adhesion_energy_vs_angle_w20.png"), dpi=120); plt.close(fig)
    # typical profiles with the tip: w = 20 solutions at f = -4 on every branch
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for b in bs.branches:
        for i in range(b.f.size - 1):
            if (b.f[i] + 4.0) * (b.f[i + 1] + 4.0) < 0:
                sh = shoot_batch(b.u[i:i + 1], b.k[i:i + 1], b.f[i:i + 1], 1.0, 3.0, profiles=True)
                r, z, _ = sh.profiles[0]
                if not sh.reached[0]:
                    continue
                l, = ax.plot(r, z, "-", lw=1.2, label=f"h0={b.h0[i]:.2f}, {'min' if b.labels['stable_force'][i] else 'max'}")
                rt = np.linspace(0, min(2.0, 3.0), 100)
                ax.plot(rt, rt ** 2 / 2 - b.h0[i], ":", color=l.get_color(), lw=0.8)
    ax.set(xlabel="rho / R_tip", ylabel="z / R_tip", title="w=20, f=-4: profiles (solid) and tip (dotted)",
           ylim=(-5, 3), xlim=(0, 3.05))
    ax.set_aspect("equal", adjustable="box")
    ax.legend(fontsize=7)
    fig.savefig(os.path.join(out_dir, "adhesion_profiles_w20.png"), dpi=120); plt.close(fig)
    # detachment force against w for four sigma
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for s_, dc in res["detachment_curves"].items():
        w = np.array(dc["w"]); m = w <= 20
        ax.plot(w[m], np.array(dc["f_det"])[m], "-", label=f"sigma={s_}")
        if math.isfinite(dc.get("w_exchange", math.nan)):
            ax.plot([dc["w_exchange"]], [dc["f_exchange"]], "o", ms=4, color="k")
    ax.axhline(0, color="0.7", lw=0.5)
    ax.set(xlabel="w", ylabel="f_det", title="detachment force (R_pore=3); dot: near-origin/back-bend exchange")
    ax.legend()
    fig.savefig(os.path.join(out_dir, "adhesion_detachment_vs_w.png"), dpi=120); plt.close(fig)
