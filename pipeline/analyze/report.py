"""The report folder of ``nanodrum analyze``.

Contents::

    results.json          headline numbers, every fit record, the per-curve table (no timings: reproducible)
    results.csv           one row per fit record (columns as FitRecord; units in the column names)
    curves.csv            per-curve table: file, curve, group, status, contact point, pull-off force, noise,
                          used / rejected and why (units in the column names)
    report.html           self-contained (figures embedded as base64 PNG; opens offline)
    report.md             the same in Markdown, figures from figures/
    figures/*.png         raw and corrected curves with contact point and events; fits with residuals; the
                          multi-pore global fit; per-curve results; the σ–κ confidence region
    provenance.json       resolved config, package versions, SHA-256 of every input file, times, command line
    config.resolved.yaml  the resolved configuration (defaults filled in)

Atomicity: everything is written into a hidden sibling folder
``.<name>.incomplete-<pid>`` that holds a file ``INCOMPLETE`` while it is
written; only at the very end is the marker removed and the folder renamed to
its final name (an existing report is replaced only with ``force``).  Any
exception or Ctrl-C while writing removes the temporary folder, so a folder
with the final name is always complete.
"""

from __future__ import annotations

import base64
import csv
import dataclasses
import hashlib
import html
import io
import json
import math
import os
import shutil
from pathlib import Path

import numpy as np

from nanodrum.errors import ConfigError

__all__ = ["ReportExistsError", "write_report", "sha256_file", "headline", "package_versions", "CURVE_COLUMNS"]

CURVE_COLUMNS = ("file", "curve_index", "group", "status", "used", "reason", "contact_height_m",
                 "contact_uncertainty_m", "pull_off_force_N", "noise_N", "max_indentation_m", "n_fit_points",
                 "n_contact_points", "n_snap_off_events", "error_type", "message", "adhesive_reason",
                 "baseline_status", "baseline_message")
_QUANT = {"tension_N_per_m": ("σ", "mN/m", 1e3), "bending_rigidity_J": ("κ", "zJ", 1e21),
          "apparent_spring_constant_N_per_m": ("K", "mN/m", 1e3), "adhesion_J_per_m2": ("w", "mJ/m²", 1e3)}
_STRAT_Q = {"tension": ["tension_N_per_m"], "kappa": ["bending_rigidity_J"],
            "both": ["tension_N_per_m", "bending_rigidity_J"], "slope": ["apparent_spring_constant_N_per_m"],
            "multi_pore": ["tension_N_per_m", "bending_rigidity_J"],
            "adhesive_tip": ["tension_N_per_m", "adhesion_J_per_m2"]}


class ReportExistsError(ConfigError):
    """The report folder exists and ``--force`` was not given."""


def sha256_file(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def package_versions() -> dict:
    import platform
    from importlib import metadata
    out = {"python": platform.python_version()}
    for name in ("nanodrum", "numpy", "scipy", "lmfit", "matplotlib", "pandas", "pyyaml", "afmformats"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _clean(v):
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, np.ndarray):
        return _clean(v.tolist())
    if isinstance(v, (np.floating, float)):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def _curve_row(c) -> dict:
    return {k: c.get(k) for k in CURVE_COLUMNS}


def headline(result) -> list[dict]:
    """The numbers a reader wants first: one row per fit and quantity."""
    rows = []
    for f in result.fits:
        if f["kind"] == "global":
            r = f["record"]
            qs = list(_STRAT_Q.get(f["strategy"], []))
            how = "global fit of all used curves (σ, κ shared; one contact offset per curve)"
            if f["strategy"] == "adhesive_tip":
                if not r.get("bending_rigidity_J_fixed", True):
                    qs.insert(1, "bending_rigidity_J")
                shared = "σ, κ, w" if "bending_rigidity_J" in qs else "σ, w (κ fixed)"
                how = (f"joint adhesive-tip fit of {r.get('n_curves')} curve(s) ({shared} shared; contact height "
                       f"and force offset per curve)")
                sel = r.get("model_selection") or {}
                if sel.get("include") is False:
                    how += "; w = 0 theory: " + str(sel.get("reason", ""))
            for q in qs:
                rows.append({"fit": f["fit"], "strategy": f["strategy"], "quantity": q, "value": r.get(q),
                             "stderr": r.get(q + "_stderr"), "sys_stderr": r.get(q + "_sys_stderr"),
                             "lower": r.get(q + "_lower"), "upper": r.get(q + "_upper"),
                             "interval_level": r.get("interval_level"), "n_curves": r.get("n_curves"),
                             "model": r.get("model"), "status": r.get("status"), "determined": r.get("determined"),
                             "how": how})
        elif f["kind"] == "combined":
            per = [g for g in result.fits if g["fit"] == f["fit"] and g["kind"] == "curve"]
            models = sorted({g["record"].get("model") for g in per if g["record"].get("model")})
            n_ok = sum(1 for g in per if g["record"]["status"] == "ok")
            for q, v in f["quantities"].items():
                one = per[0]["record"] if len(per) == 1 else None
                sys_e = one.get(q + "_sys_stderr") if one else None
                rows.append({"fit": f["fit"], "strategy": f["strategy"], "quantity": q, "value": v["value"],
                             "stderr": v["stderr"], "sys_stderr": sys_e,
                             "lower": one.get(q + "_lower") if one else None,
                             "upper": one.get(q + "_upper") if one else None,
                             "interval_level": one.get("interval_level") if one else None,
                             "n_curves": v["n"], "model": "/".join(models),
                             "status": "ok" if v["value"] is not None and n_ok == len(per) else
                             ("partial" if v["value"] is not None else "failed"),
                             "determined": one.get("determined") if one else "",
                             "how": ("single-curve fit" if len(per) == 1 else
                                     f"inverse-variance weighted mean of {v['n']} single-curve fits")})
    return rows


# --- figures -----------------------------------------------------------------------------------------------

def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, folder: Path, name: str, dpi: int) -> str:
    plt = _plt()
    path = folder / name
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return name


def _fig_curve(c, k, folder, dpi):
    plt = _plt()
    p = c["plot"]
    fig, ax = plt.subplots(1, 2, figsize=(9, 2.9))
    h = p["height_m"] * 1e9
    a = p["approach"]
    ax[0].plot(h[a], p["raw_force_N"][a] * (1e9 if p["raw_is_force"] else 1), lw=0.6, label="approach")
    ax[0].plot(h[~a], p["raw_force_N"][~a] * (1e9 if p["raw_is_force"] else 1), lw=0.6, label="retract")
    ax[0].set_ylabel("raw force [nN]" if p["raw_is_force"] else "raw signal")
    ax[0].set_title(f"raw: {c['file']} #{c['curve_index']}", fontsize=8)
    ax[1].plot(h[a], p["corrected_force_N"][a] * 1e12, lw=0.6, label="approach")
    ax[1].plot(h[~a], p["corrected_force_N"][~a] * 1e12, lw=0.6, label="retract")
    if c.get("contact_height_m") is not None:
        ax[1].axvline(c["contact_height_m"] * 1e9, color="k", ls="--", lw=0.8, label="contact")
    for e in p["events"]:
        if e["height_m"] is not None and e["force_N"] is not None:
            ax[1].plot(e["height_m"] * 1e9, e["force_N"] * 1e12, "rv" if e["kind"] == "snap_off" else "g^", ms=5)
    if p.get("pull_off_height_m") is not None and p.get("pull_off_force_N") is not None:
        ax[1].plot(p["pull_off_height_m"] * 1e9, p["pull_off_force_N"] * 1e12, "ms", ms=4, label="pull-off")
    ax[1].set_ylabel("corrected force [pN]")
    ax[1].set_title(f"corrected ({c['status']}, {'used' if c['used'] else 'not used'})", fontsize=8)
    for x in ax:
        x.set_xlabel("piezo height [nm]")
        x.tick_params(labelsize=7)
    ax[1].legend(fontsize=6)
    fig.tight_layout()
    return _save(fig, folder, f"curve_{k:03d}.png", dpi)


def _label(rec) -> str:
    parts = []
    for q in ("tension_N_per_m", "bending_rigidity_J", "adhesion_J_per_m2", "apparent_spring_constant_N_per_m"):
        v = rec.get(q)
        if v is None or (q == "apparent_spring_constant_N_per_m" and rec.get("model") != "slope") or \
                (q == "adhesion_J_per_m2" and rec.get("adhesion_J_per_m2_fixed", True)):
            continue
        sym, unit, fac = _QUANT[q]
        if rec.get(q + "_fixed"):
            parts.append(f"{sym}={v * fac:.4g} {unit} (fixed)")
        else:
            e = rec.get(q + "_stderr")
            parts.append(f"{sym}={v * fac:.4g}" + (f"±{e * fac:.2g}" if e else "") + f" {unit}")
    return ", ".join(parts)


def _fig_adhesive(f, k, folder, dpi, title, m, suffix=""):
    """Adhesive tip, one curve ``m`` of the fit: approach and retraction against the piezo height (relative
    to the fitted contact), data and the fitted cantilever path on the origin branch, with normalised
    residuals."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 4.6), sharex=True, gridspec_kw={"height_ratios": [3, 1.2]})
    hc = m["contact_height_m"]
    for seg, col in (("approach", "C0"), ("retract", "C1")):
        z = (hc - m[f"height_{seg}_m"]) * 1e9
        o = np.argsort(z)
        a1.plot(z, m[f"force_{seg}_N"] * 1e12, ".", ms=1.5, color=col, alpha=0.4)
        a1.plot(z[o], m[f"model_{seg}_N"][o] * 1e12, "-", lw=1.0, color=col, label=f"{seg} (model)")
        a2.plot(z, (m[f"force_{seg}_N"] - m[f"model_{seg}_N"]) / m["noise_N"], ".", ms=1.5, color=col, alpha=0.5)
    a1.axhline(m["model_pull_off_force_N"] * 1e12, color="m", lw=0.6, ls=":", label="model pull-off")
    a1.axhline(0, color="k", lw=0.4)
    a1.legend(fontsize=7)
    return _finish_fit_figure(fig, a1, a2, f, k, folder, dpi, title, "piezo push from the fitted contact height [nm]",
                              suffix)


def _finish_fit_figure(fig, a1, a2, f, k, folder, dpi, title, xlabel, suffix=""):
    """Axes labels, the record's title line and the file of a fit figure (force above, residual below)."""
    a2.axhline(0, color="k", lw=0.6)
    a1.set_ylabel("force [pN]")
    a2.set_ylabel("residual [σ]")
    a2.set_xlabel(xlabel)
    rec = f["record"]
    a1.set_title(f"{title}\n{rec.get('model')}: {_label(rec)}; χ²_red={rec.get('redchi') or float('nan'):.3g}",
                 fontsize=8)
    fig.tight_layout()
    return _save(fig, folder, f"fit_{_safe(f['fit'])}_{k:03d}{suffix}.png", dpi)


def _fig_fit(f, k, folder, dpi, title):
    plt = _plt()
    models = f["model"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 4.6), sharex=True, gridspec_kw={"height_ratios": [3, 1.2]})
    cmap = plt.get_cmap("viridis")
    radii = sorted({m["pore_radius_m"] for m in models})
    for m in models:
        col = cmap(radii.index(m["pore_radius_m"]) / max(len(radii) - 1, 1)) if len(radii) > 1 else "C0"
        o = np.argsort(m["h0_m"])
        a1.plot(m["h0_m"] * 1e9, m["force_N"] * 1e12, ".", ms=1.5, color=col, alpha=0.5)
        a1.plot(m["h0_m"][o] * 1e9, m["model_N"][o] * 1e12, "-", lw=1.0, color="k" if len(radii) == 1 else col)
        a2.plot(m["h0_m"] * 1e9, m["residual_sigma"], ".", ms=1.5, color=col, alpha=0.5)
    for R in radii if len(radii) > 1 else []:
        a1.plot([], [], "-", color=cmap(radii.index(R) / max(len(radii) - 1, 1)), label=f"R_pore={R * 1e9:.0f} nm")
    if len(radii) > 1:
        a1.legend(fontsize=7)
    return _finish_fit_figure(fig, a1, a2, f, k, folder, dpi, title, "indentation h0 = x + offset [nm]")


def _fig_sigma_kappa(f, folder, dpi):
    """Linearised (covariance) confidence region of (σ, κ): Δχ² = 2.30 (68 %) and 5.99 (95 %)."""
    rec = f["record"]
    s, k = rec.get("tension_N_per_m"), rec.get("bending_rigidity_J")
    es, ek = rec.get("tension_N_per_m_stderr"), rec.get("bending_rigidity_J_stderr")
    corr = rec.get("correlations", {})
    rho = corr.get("tension:kappa", corr.get("kappa:tension"))
    if None in (s, k, es, ek, rho):
        return None
    plt = _plt()
    C = np.array([[es**2, rho * es * ek], [rho * es * ek, ek**2]])
    w, V = np.linalg.eigh(C)
    t = np.linspace(0, 2 * np.pi, 200)
    fig, ax = plt.subplots(figsize=(4.8, 4))
    for d2, ls, lab in ((2.30, "-", "68 %"), (5.99, "--", "95 %")):
        pts = V @ (np.sqrt(np.maximum(w, 0) * d2)[:, None] * np.array([np.cos(t), np.sin(t)]))
        ax.plot((s + pts[0]) * 1e3, (k + pts[1]) * 1e21, ls, color="C0", label=f"{lab} (Δχ²={d2})")
    ax.plot(s * 1e3, k * 1e21, "k+", ms=10, label="best fit")
    for q, fac, axis in (("tension_N_per_m", 1e3, "x"), ("bending_rigidity_J", 1e21, "y")):
        lo, hi = rec.get(q + "_lower"), rec.get(q + "_upper")
        if lo is not None and hi is not None:
            (ax.axvspan if axis == "x" else ax.axhspan)(lo * fac, hi * fac, color="C1", alpha=0.12)
    ax.set_xlabel("σ [mN/m]")
    ax.set_ylabel("κ [zJ]")
    ax.set_title(f"{f['fit']}: σ–κ confidence region (covariance; corr={rho:.3f})", fontsize=8)
    ax.legend(fontsize=7)
    ax.tick_params(labelsize=7)
    fig.tight_layout()
    return _save(fig, folder, f"sigma_kappa_{_safe(f['fit'])}.png", dpi)


def _fig_per_curve(result, comb, folder, dpi):
    per = [g for g in result.fits if g["fit"] == comb["fit"] and g["kind"] == "curve"]
    q = next(iter(comb["quantities"]), None)
    if q is None or len(per) < 2:
        return None
    plt = _plt()
    sym, unit, fac = _QUANT[q]
    fig, ax = plt.subplots(figsize=(6, 3))
    for i, g in enumerate(per):
        r = g["record"]
        if r.get(q) is None:
            continue
        ax.errorbar(i, r[q] * fac, yerr=(r.get(q + "_stderr") or 0) * fac, fmt="o" if r["status"] == "ok" else "x",
                    ms=4, color="C0" if r["status"] == "ok" else "C3")
    v = comb["quantities"][q]
    if v["value"] is not None:
        ax.axhline(v["value"] * fac, color="k", lw=0.8)
        ax.axhspan((v["value"] - v["stderr"]) * fac, (v["value"] + v["stderr"]) * fac, color="k", alpha=0.1)
    ax.set_xlabel("curve (order of the per-curve table)")
    ax.set_ylabel(f"{sym} [{unit}]")
    ax.set_title(f"{comb['fit']}: per-curve {sym} and the weighted mean", fontsize=8)
    fig.tight_layout()
    return _save(fig, folder, f"per_curve_{_safe(comb['fit'])}.png", dpi)


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in str(name))


def make_figures(result, cfg, folder: Path) -> list[dict]:
    """All figures into ``folder``; a list of {'file', 'caption', 'section'}."""
    folder.mkdir(parents=True, exist_ok=True)
    dpi = cfg.data["output"]["dpi"]
    nmax = cfg.data["output"]["curve_figures"]
    figs = []
    shown = 0
    for k, c in enumerate(result.curves):
        if c.get("plot") is None or shown >= nmax:
            continue
        shown += 1
        figs.append({"file": _fig_curve(c, k, folder, dpi), "section": "curves",
                     "caption": f"{c['file']} #{c['curve_index']} ({c['group']}): raw and baseline-corrected "
                                f"force; dashed line = contact point; triangles = snap-off/on events; "
                                f"{c['reason']}"})
    n_fit = 0
    for k, f in enumerate(result.fits):
        if f["kind"] == "combined" or not f.get("model"):
            continue
        if f["kind"] == "curve":
            if n_fit >= nmax:
                continue
            n_fit += 1
            title = f"fit {f['fit']}: {f['curve']}"
        else:
            title = f"fit {f['fit']}: global fit of {len(f['model'])} curves"
        if f["model"][0].get("kind") == "adhesive":   # one figure per curve of the fit (joint or single)
            for i, m in enumerate(f["model"]):
                if f["kind"] != "curve" and i >= nmax:
                    break
                t = title if f["kind"] == "curve" else f"fit {f['fit']}: joint fit, curve {i + 1} of " \
                    f"{len(f['model'])}: {m['curve_id']} (R_pore {m['pore_radius_m'] * 1e9:.4g} nm, R_tip " \
                    f"{m['tip_radius_m'] * 1e9:.4g} nm)"
                figs.append({"file": _fig_adhesive(f, k, folder, dpi, t, m, "" if f["kind"] == "curve"
                                                   else f"_{i:03d}"), "section": "fits",
                             "caption": f"{t} — approach and retraction: data, model (shared parameters, this "
                                        f"curve's contact height and force offset) and normalised residuals "
                                        f"(status {f['record']['status']})"})
        else:
            figs.append({"file": _fig_fit(f, k, folder, dpi, title), "section": "fits",
                         "caption": f"{title} — data, model and normalised residuals "
                                    f"(status {f['record']['status']})"})
        r = f["record"]
        if not r.get("bending_rigidity_J_fixed", True) and not r.get("tension_N_per_m_fixed", True) \
                and r.get("model") != "slope":
            name = _fig_sigma_kappa(f, folder, dpi)
            if name:
                figs.append({"file": name, "section": "fits",
                             "caption": f"{f['fit']}: σ–κ confidence region from the fit covariance "
                                        f"(linearised; shaded bands: profile-likelihood intervals where computed)"})
    for f in result.fits:
        if f["kind"] == "combined":
            name = _fig_per_curve(result, f, folder, dpi)
            if name:
                figs.append({"file": name, "section": "fits", "caption": f"{f['fit']}: single-curve results "
                                                                         f"and their weighted mean (band: ±1 stderr)"})
    return figs


# --- text outputs ------------------------------------------------------------------------------------------

def _fmt(v, q=None):
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if q in _QUANT:
            return f"{v * _QUANT[q][2]:.4g}"
        return f"{v:.4g}"
    return str(v)


def _headline_table(rows):
    head = ["fit", "quantity", "value", "± stderr (stat.)", "± sys.", "interval", "curves", "model", "status"]
    body = []
    for r in rows:
        sym, unit, fac = _QUANT[r["quantity"]]
        iv = "—"
        if r["lower"] is not None and r["upper"] is not None:
            iv = f"[{r['lower'] * fac:.4g}, {r['upper'] * fac:.4g}] ({(r['interval_level'] or 0) * 100:.0f} %)"
        body.append([r["fit"], f"{sym} [{unit}]", _fmt(r["value"], r["quantity"]), _fmt(r["stderr"], r["quantity"]),
                     _fmt(r["sys_stderr"], r["quantity"]), iv, _fmt(r["n_curves"]), r["model"], r["status"]])
    return head, body


def _fits_table(result):
    head = ["fit", "curve(s)", "model", "why this model", "status", "σ [mN/m]", "κ [zJ]", "w [mJ/m²]", "K [mN/m]",
            "χ²_red", "message"]
    body = []
    for f in result.fits:
        if f["kind"] == "combined":
            continue
        r = f["record"]
        sk = []
        for q in ("tension_N_per_m", "bending_rigidity_J", "adhesion_J_per_m2", "apparent_spring_constant_N_per_m"):
            v, e = r.get(q), r.get(q + "_stderr")
            fac = _QUANT[q][2]
            sk.append("—" if v is None else f"{v * fac:.4g}" + (" (fixed)" if r.get(q + "_fixed") else
                                                              (f" ± {e * fac:.2g}" if e else "")))
        why = (r.get("model_selection") or {}).get("reason") or "set in the config"
        body.append([f["fit"], f.get("curve") or f"{r.get('n_curves')} curves", r.get("model"), why, r.get("status"),
                     *sk, _fmt(r.get("redchi")), r.get("message", "")])
    return head, body


def _curves_table(result):
    head = ["#", "file", "curve", "group", "status", "contact [nm]", "pull-off [pN]", "noise [pN]",
            "used / rejected"]
    body = []
    for k, c in enumerate(result.curves):
        ch = c.get("contact_height_m")
        po, nz = c.get("pull_off_force_N"), c.get("noise_N")
        why = c["reason"] + (f" — {c['message']}" if c["status"] == "error" else "")
        body.append([str(k), c["file"], _fmt(c["curve_index"]), c["group"], c["status"],
                     "—" if ch is None else f"{ch * 1e9:.2f}", "—" if po is None else f"{po * 1e12:.3g}",
                     "—" if nz is None else f"{nz * 1e12:.3g}", why])
    return head, body


def _md_table(head, body) -> str:
    esc = lambda s: str(s).replace("|", "\\|").replace("\n", " ")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(esc(x) for x in row) + " |" for row in body]
    return "\n".join(lines)


def _html_table(head, body, table_id) -> str:
    e = html.escape
    rows = "".join("<tr>" + "".join(f"<td>{e(str(x))}</td>" for x in r) + "</tr>\n" for r in body)
    return (f'<table id="{table_id}"><thead><tr>' + "".join(f"<th>{e(h)}</th>" for h in head) +
            f"</tr></thead><tbody>\n{rows}</tbody></table>")


def _settings_lines(cfg) -> list[str]:
    """How the curves were corrected and fitted, in words (from the resolved config)."""
    pre = cfg.data["preprocessing"]
    L = [f"Preprocessing (every curve): calibration from the file or the config overrides; baseline fitted to the "
         f"non-contact part and subtracted{' (with drag correction)' if pre['correct_drag'] else ''}; contact "
         f"point by the '{pre['contact_method']}' method at {pre['k_sigma']:g} noise standard deviations; "
         f"snap-off/on events with a {pre['event_window_points']}-point window; fit window "
         + (f"up to {pre['max_indentation_m'] * 1e9:.4g} nm" if pre['max_indentation_m'] else
            "up to 90 % of the theory's domain R_pore²/(2R_tip)")
         + (f", from {pre['pre_contact_m'] * 1e9:.4g} nm before the contact." if pre['pre_contact_m'] is not None
            else ", with an automatic pre-contact part (the fit's contact offset refines the contact).")]
    for f in cfg.data["fits"]:
        fixed = [f"κ = {f['bending_rigidity_J']:.4g} J" if f["bending_rigidity_J"] is not None else "",
                 f"σ = {f['tension_N_per_m']:.4g} N/m" if f["tension_N_per_m"] is not None else ""]
        fixed = ", ".join(x for x in fixed if x)
        L.append(f"Fit '{f['name']}': strategy {f['strategy']} over {', '.join(f['groups'])}; model {f['model']}"
                 + (f" (nonlinear: {f['nonlinear_method']})" if f["model"] != "linear" and f["strategy"] != "slope"
                    else "") + (f"; fixed {fixed}" if fixed else "")
                 + f"; profile intervals {f['intervals']}; systematic Monte Carlo draws {f['systematic_draws']}.")
    if any(f["strategy"] == "adhesive_tip" for f in cfg.data["fits"]):
        for f in (f for f in cfg.data["fits"] if f["strategy"] == "adhesive_tip"):
            kfree = f["bending_rigidity_J"] is None
            L.append(f"Adhesive-tip fit '{f['name']}': "
                     + ("one joint fit of all its curves" if f["adhesive_fit"] == "joint" else
                        "one fit per curve, σ and w combined by an inverse-variance weighted mean")
                     + (" sharing σ, κ and w (κ free: the groups have different pore or tip radii)" if kfree else
                        " of σ and w (κ fixed)")
                     + " from approach and retraction against the piezo height — the tip driven through the "
                       "cantilever along the nonlinear branch connected to the flat membrane, snap-on/off and the "
                       "pull-off force included (nanodrum.origin); each curve's contact height and force offset as "
                       "nuisance parameters; a coarse (σ, w) start search on the curve with the largest force range "
                       "unless start values are given. Adhesion: "
                     + {"auto": "auto — w is fitted when the pooled pull-off statistic Z = Σ(−F_pull-off/"
                                "stderr)/√n exceeds 5; else the w = 0 and the adhesive theory are both fitted and "
                                "w is kept when χ²(w = 0) − χ²(w free) > 9 (the fits table says which and why)",
                        "fit": "always fitted", "none": "not fitted (w = 0 theory)"}[f["adhesion"]] + ".")
        if any(f["strategy"] != "adhesive_tip" for f in cfg.data["fits"]):
            L.append("Other fits assume a non-adhesive tip (w = 0).")
    else:
        L.append("Adhesion w is not fitted: every fit assumes a non-adhesive tip (w = 0) (strategy adhesive_tip fits "
                 "it). Pull-off forces are listed per curve.")
    return L


def _summary_lines(result, cfg, prov) -> list[str]:
    n = len(result.curves)
    used = sum(1 for c in result.curves if c["used"])
    return [f"Configuration: `{cfg.path.name}` ({len(cfg.data['inputs'])} group(s), {len(prov['inputs'])} input "
            f"file(s)); {n} curve(s), {used} used, {result.n_failed_curves} failed; "
            f"{sum(1 for f in result.fits if f['kind'] != 'combined')} fit(s), {result.n_failed_fits} not usable.",
            f"Exit status: {'all well' if result.exit_code == 0 else 'some curves or fits failed (see the tables)'}.",
            f"Written {prov['finished_utc']} by nanodrum {prov['versions'].get('nanodrum')}; "
            f"input hashes and versions in provenance.json."]


_CSS = """body{font-family:sans-serif;max-width:1100px;margin:1em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0 1.5em;font-size:12px}td,th{border:1px solid #bbb;padding:2px 6px;
text-align:left;vertical-align:top}th{background:#eee}figure{margin:1em 0}img{max-width:100%;border:1px solid #ddd}
figcaption{font-size:12px;color:#444}code{background:#f4f4f4}"""


def _write_html(path: Path, result, cfg, prov, figs, fig_folder: Path):
    e = html.escape
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>nanodrum report: "
             f"{e(cfg.path.name)}</title><style>{_CSS}</style></head><body>",
             f"<h1>nanodrum analyze report: {e(cfg.path.name)}</h1>"]
    parts += [f"<p>{e(s).replace('`', '')}</p>" for s in _summary_lines(result, cfg, prov)]
    parts.append("<h2>Results</h2>")
    parts.append(_html_table(*_headline_table(headline(result)), "results"))
    parts.append("<p>stderr: statistical (fit covariance, scaled by √χ²_red only when χ²_red is significantly "
                 "above 1); sys.: Monte Carlo over the stated calibration and geometry uncertainties (when "
                 "requested); interval: profile likelihood (when computed).</p>")
    parts.append("<h2>How the data were processed</h2>")
    parts += [f"<p>{e(x)}</p>" for x in _settings_lines(cfg)]
    parts.append("<h2>Fits</h2>")
    parts.append(_html_table(*_fits_table(result), "fits"))
    for sec, title in (("fits", "Fit figures"), ("curves", "Curves")):
        parts.append(f"<h2>{title}</h2>")
        if sec == "curves":
            parts.append(_html_table(*_curves_table(result), "curves"))
        for fg in figs:
            if fg["section"] != sec:
                continue
            b64 = base64.b64encode((fig_folder / fg["file"]).read_bytes()).decode("ascii")
            parts.append(f"<figure><img alt='{e(fg['file'])}' src='data:image/png;base64,{b64}'>"
                         f"<figcaption>{e(fg['caption'])}</figcaption></figure>")
    parts.append("<h2>Provenance</h2><pre>" + e(json.dumps({k: prov[k] for k in ("started_utc", "finished_utc",
                 "versions", "inputs", "command")}, indent=1)) + "</pre>")
    parts.append("</body></html>\n")
    path.write_text("\n".join(parts), encoding="utf-8")


def _write_md(path: Path, result, cfg, prov, figs):
    L = [f"# nanodrum analyze report: {cfg.path.name}", ""]
    L += [s + "  " for s in _summary_lines(result, cfg, prov)]
    L += ["", "## Results", "", _md_table(*_headline_table(headline(result))), "",
          "## How the data were processed", ""] + [x + "\n" for x in _settings_lines(cfg)] + [
          "## Fits", "", _md_table(*_fits_table(result)), "", "## Fit figures", ""]
    L += [f"![{fg['caption']}](figures/{fg['file']})" + "\n" for fg in figs if fg["section"] == "fits"]
    L += ["## Curves", "", _md_table(*_curves_table(result)), ""]
    L += [f"![{fg['caption']}](figures/{fg['file']})" + "\n" for fg in figs if fg["section"] == "curves"]
    L += ["## Provenance", "", "See `provenance.json` (resolved config, package versions, input SHA-256, times).",
          ""]
    path.write_text("\n".join(L), encoding="utf-8")


def _results_json(result, cfg) -> dict:
    fits = [{k: f[k] for k in f if k != "model"} for f in result.fits]
    return _clean({"format": "nanodrum-analyze-results/1", "config": cfg.path.name,
                   "exit_code": result.exit_code, "n_curves": len(result.curves),
                   "n_used_curves": sum(1 for c in result.curves if c["used"]),
                   "n_failed_curves": result.n_failed_curves, "n_failed_fits": result.n_failed_fits,
                   "headline": headline(result), "fits": fits,
                   "curves": [_curve_row(c) for c in result.curves]})


def _results_csv(result) -> str:
    from ..fitting.records import FitRecord
    names = [f.name for f in dataclasses.fields(FitRecord)]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["fit", "kind", "groups", "curve"] + names)
    for f in result.fits:
        if f["kind"] == "combined":
            continue
        r = _clean(f["record"])
        w.writerow([f["fit"], f["kind"], ";".join(f["groups"]), f.get("curve") or ""] +
                   [json.dumps(r.get(n), sort_keys=True) if isinstance(r.get(n), (dict, list)) else
                    ("" if r.get(n) is None else r.get(n)) for n in names])
    return buf.getvalue()


def _curves_csv(result) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CURVE_COLUMNS)
    for c in result.curves:
        row = _clean(_curve_row(c))
        w.writerow(["" if row[k] is None else row[k] for k in CURVE_COLUMNS])
    return buf.getvalue()


def write_report(result, cfg, provenance: dict, force: bool = False, folder=None) -> Path:
    """Write the report folder atomically (see the module docstring); return its final path."""
    from .config import resolved_to_yaml
    final = Path(folder) if folder is not None else cfg.output_folder
    final = final if final.is_absolute() else Path.cwd() / final
    parent = final.parent
    parent.mkdir(parents=True, exist_ok=True)
    if final.exists() and not force:
        raise ReportExistsError(f"{final}: the report folder exists (use --force to replace it)")
    tmp = parent / f".{final.name}.incomplete-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        (tmp / "INCOMPLETE").write_text("nanodrum analyze is writing this folder; if it is still here the run was "
                                        "interrupted and nothing in it is to be trusted\n", encoding="utf-8")
        figs = make_figures(result, cfg, tmp / "figures")
        (tmp / "results.json").write_text(json.dumps(_results_json(result, cfg), indent=1, sort_keys=True) + "\n",
                                          encoding="utf-8")
        (tmp / "results.csv").write_text(_results_csv(result), encoding="utf-8")
        (tmp / "curves.csv").write_text(_curves_csv(result), encoding="utf-8")
        (tmp / "config.resolved.yaml").write_text(resolved_to_yaml(cfg), encoding="utf-8")
        (tmp / "provenance.json").write_text(json.dumps(_clean(provenance), indent=1, sort_keys=True) + "\n",
                                             encoding="utf-8")
        _write_md(tmp / "report.md", result, cfg, provenance, figs)
        _write_html(tmp / "report.html", result, cfg, provenance, figs, tmp / "figures")
        (tmp / "INCOMPLETE").unlink()
        if final.exists():
            old = parent / f".{final.name}.old-{os.getpid()}"
            os.rename(final, old)
            os.rename(tmp, final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final
