"""Make the example sessions of data_examples/ with `nanodrum simulate` (seeded, reproducible).

    python data_examples/make_examples.py          # rewrites the curve files (configs are kept as committed)

Sessions (truth in every curve's JSON sidecar, key "parameters"):

* multi_pore/  — three pore radii (60, 90, 150 nm), four curves each, tip 20 nm,
  σ = 1.1 mN/m, κ = 1e-19 J, k_c = 0.01 N/m, thermal noise, linear theory, seeds 100.. / 200.. / 300..
* paper/       — one curve at the paper's experiment: R_pore = 90 nm, R_tip = 20 nm,
  κ = 1e-19 J (fixed in the fit), σ = 1.1 mN/m, k_c = 0.01 N/m, exact nonlinear theory ("fast"), seed 7.

* adhesive/    — three curves with an adhesive tip: R_pore = 60 nm, R_tip = 20 nm, κ = 80 zJ (fixed in
  the fit), σ = 0.2 mN/m, w = 0.35 mJ/m² (σ̃ = 1, w̃ = 3.5), k_c = 0.02 N/m, trigger 150 pN, thermal
  noise; nonlinear origin branch and cantilever path; seeds 400..402.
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


def make_adhesive(root: Path) -> None:
    out = root / "adhesive" / "curves"
    shutil.rmtree(out, ignore_errors=True)
    _run(["--out", out, "--n", 3, "--seed", 400, "--pore-radius-m", 60e-9, "--tip-radius-m", TIP,
          "--tension-N-per-m", 0.2e-3, "--bending-rigidity-J", 80e-21, "--adhesion-J-per-m2", 0.35e-3,
          "--spring-constant-N-per-m", 0.02, "--approach-distance-m", 150e-9, "--max-indentation-m", 80e-9,
          "--max-force-N", 150e-12])


if __name__ == "__main__":
    make_multi_pore(HERE)
    make_paper(HERE)
    make_adhesive(HERE)
