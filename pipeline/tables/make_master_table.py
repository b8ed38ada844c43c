"""Tabulate the nonlinear/linear force ratio for w = 0 (the master table used by fast fits).

    python -m pipeline.tables.make_master_table [OUT.npz] [--quick]

For σ̃ on a log grid (plus σ̃ = 0), R̃_pore on a log grid and u = h̃0/h̃0,max on a
log grid, stores ratio = f̃_nonlinear(h̃0) / f̃_linear(h̃0) (collocation, tol 1e-8)
with a success mask.  Points the solver could not reach are stored as NaN and
masked: the interpolator refuses to extrapolate into them.  Seeded nothing:
deterministic.  Runs the (σ̃, R̃_pore) columns in a process pool.
"""
from __future__ import annotations

import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

SIGMA = np.concatenate([[0.0], np.logspace(-2, 3, 21)])
PORE = np.logspace(np.log10(1.2), np.log10(8.0), 9)
U = np.concatenate([np.geomspace(1e-3, 0.08, 9), np.linspace(0.1, 0.7, 13)])


def column(args):
    sigma, pore = args
    from nanodrum.nonlinear import NonlinearProblem

    P = NonlinearProblem(sigma, 0.0, pore)
    hmax = 0.5 * pore**2
    h = U * hmax
    t = time.perf_counter()
    out = np.full(U.size, np.nan)
    prev = None
    for i, x in enumerate(h):
        # the linear guess first; on failure one continuation step from the previous u (no long
        # continuation: a point that fails both is stored as NaN and masked)
        s = P.solve_h0(x, tol=1e-8)
        if not s.success and prev is not None:
            s = P.solve_h0(x, guess=prev._guess, tol=1e-8)
        if s.success:
            prev = s
            lin = min(P.linear.solutions_at_h0(x), key=lambda q: q.energy)
            out[i] = s.f / lin.f
    return sigma, pore, out, time.perf_counter() - t


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    out = Path(argv[0]) if argv and not argv[0].startswith("--") else Path(__file__).with_name("master_w0.npz")
    jobs = [(s, p) for s in SIGMA for p in PORE]
    ratio = np.full((SIGMA.size, PORE.size, U.size), np.nan)
    seconds = np.zeros((SIGMA.size, PORE.size))
    with ProcessPoolExecutor(max_workers=2) as ex:
        for k, (s, p, col, dt) in enumerate(ex.map(column, jobs)):
            i, j = int(np.flatnonzero(SIGMA == s)[0]), int(np.flatnonzero(PORE == p)[0])
            ratio[i, j] = col
            seconds[i, j] = dt
            print(f"[{k + 1}/{len(jobs)}] sigma={s:.4g} pore={p:.4g}: {np.isfinite(col).sum()}/{U.size} points, "
                  f"{dt:.1f} s", flush=True)
    tmp = out.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, sigma=SIGMA, pore=PORE, u=U, ratio=ratio, seconds=seconds)
    tmp.replace(out)
    print(f"written {out}")


if __name__ == "__main__":
    main()
