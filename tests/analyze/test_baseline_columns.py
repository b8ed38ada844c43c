"""The curve table carries the baseline's own verdict on its region (pipeline/baseline.py): "ok" on clean
simulated curves, "warning" with the reason on a curve whose baseline is not a line."""

from __future__ import annotations

import csv

import numpy as np

from pipeline.analyze import analyze_main

from anhelpers import small_session

FITS = "  - {name: sigma, strategy: tension, bending_rigidity_J: 1e-19 J, model: linear, intervals: never}\n"


def _wavy(path, amplitude_V):
    """Add a slow sine (three periods over the approach) to the deflection of a simulated curve, in place."""
    lines = path.read_text().splitlines()
    head = [ln for ln in lines if ln.startswith("#") or ln.startswith("height_nm")]
    rows = [ln.split(",") for ln in lines if ln and not ln.startswith("#") and not ln.startswith("height_nm")]
    h = np.array([float(r[0]) for r in rows])
    span = np.ptp(h)
    out = []
    for r, x in zip(rows, h):
        r[1] = f"{float(r[1]) + amplitude_V * np.sin(6 * np.pi * (x - h.min()) / span):.9e}"
        out.append(",".join(r))
    path.write_text("\n".join(head + out) + "\n")


def test_curve_table_carries_the_baseline_status(tmp_path):
    cfg = small_session(tmp_path, {90: ["sim_0000", "sim_0001"]}, FITS)
    # 0.04 V = 20 pN (k 0.01 N/m, 50 nm/V), ~3x the force noise of these curves (7 pN)
    _wavy(tmp_path / "pore090" / "sim_0001.csv", 0.04)
    analyze_main([str(cfg), "--workers", "1"])
    rows = {r["file"]: r for r in csv.DictReader((tmp_path / "report" / "curves.csv").open())}
    clean, wavy = rows["pore090/sim_0000.csv"], rows["pore090/sim_0001.csv"]
    assert clean["baseline_status"] == "ok", clean["baseline_message"]
    assert wavy["baseline_status"] == "warning" and wavy["baseline_message"], wavy
