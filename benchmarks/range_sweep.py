"""Coarse sweep of the issue-2 range with the exact w = 0 nonlinear solver (nanodrum.nonlinear).

    python benchmarks/range_sweep.py [--out reports/range_sweep.md] [--timeout 300]

R̃_pore ∈ {1.2, 3, 10, 20, 40} × σ̃ ∈ {0, 1e-3, 1, 100, 1000}; for each case the constant-
indentation curve (NonlinearProblem.curve_h0, continuation included) at u = h0/h0max in
U_GRID, and the two force ends f̃ = 1e-6 and 1e4 (NonlinearProblem.solve_force: the linear limit where
its bound holds, else collocation from the linear guess, then the root search in h0).
Each case runs in its own process with a wall-clock limit, so a case that does not finish is
reported as such (never silently dropped).  Every point is either solved (success, with its
rim and Hamiltonian residuals) or listed with its status and message.  Cases run one after the
other (the machine is shared); times are wall-clock and noisy.
"""
from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import os
import sys
import time

PORES = (1.2, 3.0, 10.0, 20.0, 40.0)
SIGMAS = (0.0, 1e-3, 1.0, 100.0, 1000.0)
U_GRID = (1e-4, 1e-2, 0.1, 0.2, 0.4, 0.7, 0.9, 0.99)
FORCES = (1e-6, 1e4)

STATUS = {
    1: "solve_bvp: mesh-node limit",
    2: "solve_bvp: singular Jacobian",
    3: "solve_bvp: boundary conditions not met",
    4: "collocation raised",
    5: "unphysical result (contact angle / rho <= 0 / non-finite)",
    6: "no linear solution to start from",
    7: "continuation stalled",
    8: "profile enters the tip (second contact, not in the model)",
    9: "point-force limit not valid",
    10: "force not reached on the solved branch (solve_force fallback)",
    11: "linear limit not valid (bound on the nonlinear correction above the tolerance; only when forced)",
    -1: "exception raised (a bug: reported, not hidden)",
}


def _point(kind, target, s, dt=None):
    return {"kind": kind, "target": target, "success": bool(s.success), "status": int(s.status),
            "method": s.method, "h0": s.h0, "f": s.f, "log_c": s.log_c if s.success else math.nan,
            "rim": s.rim_residual, "H": s.hamiltonian_residual, "message": s.message, "time": dt}


def run_case(pore, sigma, queue):
    from nanodrum.nonlinear import NonlinearProblem
    P = NonlinearProblem(sigma, 0.0, pore)
    hmax = 0.5 * pore**2
    out = []
    t0 = time.perf_counter()
    sols = P.curve_h0([u * hmax for u in U_GRID])
    dt = time.perf_counter() - t0
    for u, s in zip(U_GRID, sols):
        out.append(_point("h0", u, s))
    out[-1]["curve_time"] = dt
    for f in FORCES:
        t1 = time.perf_counter()
        try:
            s = P.solve_force(f)
            out.append(_point("f", f, s, time.perf_counter() - t1))
        except Exception as exc:  # recorded as a failure of the point, never dropped
            out.append({"kind": "f", "target": f, "success": False, "status": -1, "method": "collocation",
                        "h0": math.nan, "f": math.nan, "log_c": math.nan, "rim": math.inf, "H": math.inf,
                        "message": f"{type(exc).__name__}: {exc}", "time": time.perf_counter() - t1})
    queue.put(out)


def sweep(timeout):
    rows = []
    ctx = mp.get_context("fork")
    for pore in PORES:
        for sigma in SIGMAS:
            q = ctx.Queue()
            p = ctx.Process(target=run_case, args=(pore, sigma, q))
            t0 = time.perf_counter()
            p.start()
            res = None
            try:
                res = q.get(timeout=timeout)
            except Exception:
                res = None
            p.join(5)
            if p.is_alive():
                p.kill()
                p.join()
            dt = time.perf_counter() - t0
            rows.append({"pore": pore, "sigma": sigma, "points": res, "time": dt})
            state = "done" if res is not None else f"NOT FINISHED within {timeout:.0f} s"
            print(f"R_pore={pore:g} sigma={sigma:g}: {state} in {dt:.1f} s", file=sys.stderr, flush=True)
    return rows


def _fmt(v, spec=".4g"):
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def report(rows, timeout):
    L = ["# Range sweep of the exact w = 0 nonlinear solver (issue 2)", "",
         "Produced by `python benchmarks/range_sweep.py` (one process per case, run one after the other, "
         f"wall-clock limit {timeout:.0f} s per case).  Scaled units (R_tip = 1).  "
         f"Indentations u = h0/h0max ∈ {list(U_GRID)} via `NonlinearProblem.curve_h0` (continuation "
         "in h0, closed point-force limit at σ̃ = 0 where ln c < −50, linear limit where its bound 3ψ_max² on "
         "the nonlinear correction is ≤ 1e-2 tol), forces f̃ ∈ {1e-6, 1e4} via "
         "`NonlinearProblem.solve_force` (linear limit where its bound holds, else collocation from the linear "
         "guess; where that fails, root search of f(h0) on the branch from the origin, continued geometrically "
         "in 1 − u beyond u = 0.999, status 10 if the force is not on it).  Every point is solved or "
         "carries an explicit status; a case that does not finish in time is listed as such.", "",
         "Status codes: " + "; ".join(f"{k} = {v}" for k, v in STATUS.items()) + ".", "",
         "## Summary", "",
         "| R̃_pore | σ̃ | R̃_pore/λ | h0 points solved | f̃ range solved (h0 grid) | f̃=1e-6 | f̃=1e4 | "
         "failures (u: status) | max rim / H residual | curve time [s] |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    details = []
    for r in rows:
        pore, sigma = r["pore"], r["sigma"]
        ratio = pore * math.sqrt(sigma)
        pts = r["points"]
        if pts is None:
            L.append(f"| {pore:g} | {sigma:g} | {ratio:.3g} | not finished within {timeout:.0f} s | | | | | | "
                     f"{r['time']:.0f} |")
            details.append(f"- R̃_pore={pore:g}, σ̃={sigma:g}: the case did not finish within {timeout:.0f} s "
                           "(killed; no result is reported for it)")
            continue
        hp = [p for p in pts if p["kind"] == "h0"]
        fp = {p["target"]: p for p in pts if p["kind"] == "f"}
        ok = [p for p in hp if p["success"]]
        fs = [p["f"] for p in ok]
        fails = [f"{p['target']:g}: {p['status']}" for p in hp if not p["success"]]
        methods = sorted({p["method"] for p in ok})
        res = [max(p["rim"], p["H"]) for p in ok] + [max(p["rim"], p["H"]) for p in fp.values() if p["success"]]

        def fcell(p):
            t = p.get("time")
            ts = "" if t is None else f", {t:.0f} s"
            if p["success"]:
                m = "" if p["method"] == "collocation" else f"{p['method']}"
                return f"h0={p['h0']:.3g} ({m}{', ' if m else ''}u={p['h0'] / (0.5 * pore**2):.4g}{ts})"
            return f"status {p['status']}{ts}"
        L.append(f"| {pore:g} | {sigma:g} | {ratio:.3g} | {len(ok)}/{len(hp)} ({', '.join(methods)}) | "
                 f"{_fmt(min(fs) if fs else None, '.3g')} … {_fmt(max(fs) if fs else None, '.3g')} | "
                 f"{fcell(fp[1e-6])} | {fcell(fp[1e4])} | {', '.join(fails) or '—'} | "
                 f"{_fmt(max(res) if res else None, '.1e')} | {hp[-1].get('curve_time', math.nan):.1f} |")
        for p in pts:
            if not p["success"]:
                what = f"u={p['target']:g}" if p["kind"] == "h0" else f"f={p['target']:g}"
                msg = p["message"]
                if len(msg) > 600:
                    msg = msg[:600] + " …"
                details.append(f"- R̃_pore={pore:g}, σ̃={sigma:g}, {what}: status {p['status']} "
                               f"({STATUS.get(p['status'], '?')}): {msg}")
    L += ["", "## Failures (each with its solver message)", ""] + (details or ["none"])
    return "\n".join(L) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "reports", "range_sweep.md"))
    ap.add_argument("--timeout", type=float, default=300.0)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    rows = sweep(a.timeout)
    text = report(rows, a.timeout)
    text += f"\nTotal wall-clock time {time.perf_counter() - t0:.0f} s.\n"
    with open(a.out, "w") as fh:
        fh.write(text)
    print(f"wrote {os.path.normpath(a.out)}", file=sys.stderr)


if __name__ == "__main__":
    main()
