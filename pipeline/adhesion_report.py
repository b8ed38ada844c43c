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

__all__ = ["write_adhesion_report"]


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
        sets[w] = classify(trace_branches(1.0, w, 3.0))
        res["timing_s"][f"trace+classify sigma=1 w={w:g}"] = time.perf_counter() - t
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
    fig, ax = plt.subplots(figsize=(6, 4.5))
    _plot_set(ax, sets[20.0])
    ax.set(xlabel="h0", ylabel="f", title="w=20: minima solid, maxima dotted")
    fig.savefig(os.path.join(out_dir, "adhesion_w20.png"), dpi=120); plt.close(fig)
    hh = res["hysteresis_w2"]
    md = ["# Adhesion report", "", "| quantity | paper | ours |", "|---|---|---|",
          f"| equal-energy transition f (w=2) | 0.414 | {hh['f_transition']:.4f} |",
          f"| barrier at transition (kappa) | ~1 | {hh['barrier_transition_kappa']:.3f} |",
          f"| barrier drop at f=0.5 | ~20 % | {100 * (1 - r05['barrier_from_small_h0'] / hh['barrier_transition']):.0f} % |",
          f"| f_det, h0 (w=20) | -49, 3.6 | {res['detachment_w20']['f_det']:.3f}, {res['detachment_w20']['h0_det']:.3f} |"]
    for s, t in res["threshold"].items():
        md.append(f"| w_thr(sigma={s}) | {'1.25' if s == '1' else '0.22'} | {t['w_thr']:.3f} |")
    md += ["", "Timing (s): " + ", ".join(f"{k}: {v:.1f}" for k, v in res["timing_s"].items()),
           f"", f"total {time.perf_counter() - t0:.0f} s"]
    with open(os.path.join(out_dir, "adhesion_report.md"), "w") as fh:
        fh.write("\n".join(md) + "\n")
    return ok
