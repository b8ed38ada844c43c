"""`nanodrum inspect FILE`: what was read, and how the curve was corrected.

Scope: read one file (any supported format), run the Pipeline I stages on each
curve in it, and return one plain record per curve (curves, points, metadata,
units, calibration, baseline noise, contact point, pull-off force, events).
Optionally draw the raw and corrected curves with the contact point and events
marked.  Processing errors of a curve are recorded in its record; the function
raises only when the file cannot be read at all.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from nanodrum.errors import NanodrumError
from .process import ProcessOptions, process_curve
from .reading import read_curves

__all__ = ["inspect_file", "render_text", "plot_inspection"]


def _finite(x):
    if x is None:
        return None
    try:
        v = float(x)
    except (TypeError, ValueError):
        return x
    return v if math.isfinite(v) else None


def inspect_file(path, overrides: Mapping[str, Any] | None = None, text_config=None,
                 options: ProcessOptions | None = None):
    """Records for every curve of ``path`` and the processed curves (for plotting)."""
    path = Path(path)
    curves = read_curves(path, overrides=overrides, text_config=text_config)
    opt = options or ProcessOptions(overrides=dict(overrides or {}))
    records, processed = [], []
    for c in curves:
        md = c.metadata
        rec = {
            "file": str(path), "curve_index": md.curve_index, "n_points": c.n_points,
            "columns": list(c.raw.keys()),
            "units": {k: _unit(k) for k in c.raw.keys()},
            "metadata": {"spring_constant_N_per_m": md.spring_constant_N_per_m,
                         "sensitivity_m_per_V": md.sensitivity_m_per_V, "format": md.format,
                         "pore_radius_m": md.pore_radius_m, "tip_radius_m": md.tip_radius_m},
        }
        try:
            p = process_curve(c, opt)
        except NanodrumError as exc:
            rec.update(status="error", error_type=type(exc).__name__, message=str(exc))
            records.append(rec)
            processed.append(None)
            continue
        con, ev, base = p.contact, p.events, p.baseline
        rec.update(
            status="ok" if con.ok else con.status,
            message=con.message,
            segments={k: int(v) for k, v in p.segmentation.to_dict().get("counts", {}).items()},
            noise_N=_finite(base.noise_N),
            contact_height_m=_finite(con.height_m) if con.ok else None,
            contact_height_stderr_m=_finite(con.uncertainty_m) if con.ok else None,
            contact_method=con.method,
            pull_off_force_N=_finite(ev.pull_off_force_N),
            adhesion_work_J=_finite(ev.adhesion_work_J),
            n_snap_off_events=len(ev.snap_off),
            n_snap_on_events=len(ev.snap_on),
        )
        records.append(rec)
        processed.append(p)
    return records, processed


def _unit(column: str) -> str:
    for suffix, unit in (("_m", "m"), ("_N", "N"), ("_V", "V"), ("_s", "s")):
        if column.endswith(suffix):
            return unit
    return "1"


def render_text(records) -> str:
    lines = []
    for r in records:
        lines.append(f"{r['file']} [curve {r['curve_index']}]: {r['n_points']} points, status {r['status']}")
        md = r["metadata"]
        lines.append(f"  format {md['format']}; spring constant {md['spring_constant_N_per_m']} N/m; "
                     f"sensitivity {md['sensitivity_m_per_V']} m/V")
        lines.append("  columns: " + ", ".join(f"{c} [{r['units'][c]}]" for c in r["columns"]))
        if r["status"] == "error":
            lines.append(f"  error ({r['error_type']}): {r['message']}")
            continue
        lines.append(f"  segments: {r['segments']}; baseline noise {r['noise_N']:.3g} N")
        if r["contact_height_m"] is not None:
            lines.append(f"  contact ({r['contact_method']}): height {r['contact_height_m']:.6g} m "
                         f"± {r['contact_height_stderr_m']:.2g} m")
        else:
            lines.append(f"  contact: {r['status']} — {r['message']}")
        if r["pull_off_force_N"] is not None:
            lines.append(f"  pull-off force {r['pull_off_force_N']:.3g} N; adhesion work "
                         f"{r['adhesion_work_J']:.3g} J; {r['n_snap_off_events']} snap-off event(s)")
    return "\n".join(lines)


def plot_inspection(processed, out_png) -> None:
    """Raw and corrected force against height, contact point and events marked.

    Written to a temporary file and moved into place (complete or absent)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    good = [p for p in processed if p is not None]
    n = max(len(good), 1)
    fig, axes = plt.subplots(n, 2, figsize=(10, 3.2 * n), squeeze=False)
    for row, p in zip(axes, good):
        c = p.curve
        h = c["height_m"]
        raw = c["force_N"] if "force_N" in c else c[c.signal_column]
        cor = c["force_corrected_N"] if "force_corrected_N" in c else raw
        row[0].plot(h * 1e6, raw * 1e9, lw=0.6)
        row[0].set_title(f"raw: {Path(c.metadata.source_path or '').name} [{c.metadata.curve_index}]", fontsize=8)
        row[0].set_xlabel("piezo height [µm]")
        row[0].set_ylabel("force [nN]")
        row[1].plot(h * 1e6, cor * 1e9, lw=0.6, label="baseline-corrected")
        if p.contact.ok:
            row[1].axvline(p.contact.height_m * 1e6, color="k", ls="--", lw=0.8, label="contact")
        for e in p.events.snap_off:
            e = e if isinstance(e, dict) else e.to_dict()
            row[1].plot(e["height_m"] * 1e6, e["force_N"] * 1e9, "rv", ms=5)
        for e in p.events.snap_on:
            e = e if isinstance(e, dict) else e.to_dict()
            row[1].plot(e["height_m"] * 1e6, e["force_N"] * 1e9, "g^", ms=5)
        row[1].set_xlabel("piezo height [µm]")
        row[1].legend(fontsize=7)
    fig.tight_layout()
    out_png = Path(out_png)
    tmp = out_png.with_name(out_png.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, out_png)
