"""Make the example sessions of data_examples/ with `nanodrum simulate` (seeded, reproducible).

    python data_examples/make_examples.py          # rewrites the curve files (configs are kept as committed)

Sessions (truth in every curve's JSON sidecar, key "parameters"):

* multi_pore/  — three pore radii (60, 90, 150 nm), four curves each, tip 20 nm,
  σ = 1.1 mN/m, κ = 1e-19 J, k_c = 0.01 N/m, thermal noise, linear theory, seeds 100.. / 200.. / 300..
* paper/       — one curve at the paper's experiment: R_pore = 90 nm, R_tip = 20 nm,
  κ = 1e-19 J (fixed in the fit), σ = 1.1 mN/m, k_c = 0.01 N/m, exact nonlinear theory ("fast"), seed 7.

An adhesive-tip session is not made: the simulator refuses w > 0 until the
adhesion branch tracer exists (issue 3).
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from pipeline.simulate import simulate_main  # noqa: E402

SIGMA, KAPPA, TIP = 1.1e-3, 1e-19, 20e-9
MULTI = ((60e-9, 100), (90e-9, 200), (150e-9, 300))   # (pore radius, first seed)
N_PER_PORE = 4


def _run(args):
    code = simulate_main([str(a) for a in args])
    if code:
        raise SystemExit(f"nanodrum simulate failed ({code}): {args}")


def make_multi_pore(root: Path) -> None:
    for R, seed in MULTI:
        out = root / "multi_pore" / f"pore{round(R * 1e9):03d}"
        shutil.rmtree(out, ignore_errors=True)
        _run(["--out", out, "--n", N_PER_PORE, "--seed", seed, "--pore-radius-m", R, "--tip-radius-m", TIP,
              "--tension-N-per-m", SIGMA, "--bending-rigidity-J", KAPPA, "--theory", "linear"])


def make_paper(root: Path) -> None:
    out = root / "paper" / "curve.csv"
    for f in (out, out.with_suffix(".json")):
        f.unlink(missing_ok=True)
    _run(["--out", out, "--seed", 7, "--pore-radius-m", 90e-9, "--tip-radius-m", TIP,
          "--tension-N-per-m", SIGMA, "--bending-rigidity-J", KAPPA, "--theory", "fast"])


if __name__ == "__main__":
    make_multi_pore(HERE)
    make_paper(HERE)
