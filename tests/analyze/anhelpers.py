"""Helpers of the analyze tests: example sessions copied to a temporary folder (inputs stay pristine)."""

from __future__ import annotations

import shutil
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[2] / "data_examples"


def copy_session(name: str, dest: Path) -> Path:
    """Copy data_examples/<name> (without any report) to dest/<name>; return the config path."""
    out = dest / name
    shutil.copytree(EXAMPLES / name, out, ignore=shutil.ignore_patterns("report", ".*"))
    return out / "config.yaml"


READER = """reader:
  height_column: height_nm
  height_unit: nm
  signal_column: deflection_V
  signal_unit: V
  segment_column: segment
  time_column: time_s
  time_unit: s
  delimiter: ","
"""


def small_session(dest: Path, files_by_pore: dict, fits: str, extra_inputs: str = "") -> Path:
    """A config over some of the multi-pore example's files (copied into dest); returns the config path."""
    dest.mkdir(parents=True, exist_ok=True)
    groups = []
    for pore_nm, names in files_by_pore.items():
        sub = dest / f"pore{pore_nm:03d}"
        sub.mkdir(exist_ok=True)
        for n in names:
            for suf in (".csv", ".json"):
                shutil.copy(EXAMPLES / "multi_pore" / f"pore{pore_nm:03d}" / (n + suf), sub / (n + suf))
        groups.append(f"""  - name: pore{pore_nm}
    files: pore{pore_nm:03d}/*.csv
    pore_radius_m: {pore_nm} nm
    tip_radius_m: 20 nm
    calibration: {{spring_constant_N_per_m: 0.01, sensitivity_m_per_V: 50 nm/V}}
""")
    text = READER + "inputs:\n" + "".join(groups) + extra_inputs + "fits:\n" + fits + "output:\n  folder: report\n"
    cfg = dest / "config.yaml"
    cfg.write_text(text, encoding="utf-8")
    return cfg
