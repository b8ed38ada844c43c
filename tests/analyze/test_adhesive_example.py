"""End to end: the adhesive-tip example session -> report; σ and w of the joint fit against the truths of its
sidecars."""

from __future__ import annotations

import json
from html import unescape

from pipeline.analyze import analyze_main

from anhelpers import copy_session


def test_adhesive_example_recovers_sigma_and_w(tmp_path):
    cfg = copy_session("adhesive", tmp_path)
    assert analyze_main([str(cfg)]) == 0
    sides = [json.loads(p.read_text())["parameters"] for p in sorted((cfg.parent / "curves").glob("*.json"))]
    truth = {k: sides[0][k] for k in ("tension_N_per_m", "adhesion_J_per_m2")}
    assert all(s[k] == truth[k] for s in sides for k in truth)
    rep = cfg.parent / "report"
    res = json.loads((rep / "results.json").read_text())
    head = {(r["fit"], r["quantity"]): r for r in res["headline"]}
    for q, v in truth.items():
        r = head[("adhesive", q)]
        assert r["status"] == "ok" and r["n_curves"] == 3 and r["how"].startswith("joint adhesive-tip fit")
        pull = (r["value"] - v) / r["stderr"]
        print(f"adhesive {q}: {r['value']:.5g} ± {r['stderr']:.3g} (truth {v:.5g}, pull {pull:+.2f})")
        assert abs(pull) < 2.5
    # one joint fit of the three curves: per-curve nuisances, the adhesion decision and its statistic
    (joint,) = [f for f in res["fits"] if f["fit"] == "adhesive"]
    rec = joint["record"]
    assert joint["kind"] == "global" and rec["strategy"] == "adhesive_tip:joint" and rec["n_curves"] == 3
    assert rec["model"] == "nonlinear-origin-branch" and rec["bending_rigidity_J_fixed"]
    assert not rec["adhesion_J_per_m2_fixed"] and rec["adhesion_J_per_m2_stderr"] > 0
    assert len(rec["nuisance"]) == 3 and all(n["contact_height_m_stderr"] > 0 for n in rec["nuisance"].values())
    sel = rec["model_selection"]
    assert sel["adhesion"] == "auto" and sel["include"] and sel["Z"] > sel["threshold"]
    assert len(rec["settings"]["per_curve"]) == 3
    # the report shows every curve of the joint fit (approach + retraction against piezo height)
    html = unescape((rep / "report.html").read_text())
    assert "Adhesive-tip fit 'adhesive': one joint fit of all its curves" in html
    assert "pooled pull-off statistic" in html
    assert len(list((rep / "figures").glob("fit_adhesive_*.png"))) == 3


def test_adhesive_per_curve_option_fits_each_curve_alone(tmp_path):
    """adhesive_fit: per_curve on one curve of the example: one single-curve fit (kind 'curve') and the
    headline from it; σ and w within 3 stderr of the truth."""
    cfg = copy_session("adhesive", tmp_path)
    text = cfg.read_text().replace("files: curves/*.csv", "files: curves/sim_0000.csv")
    text = text.replace("adhesive_fit: joint ", "adhesive_fit: per_curve ")
    assert "per_curve " in text and "sim_0000.csv" in text
    cfg.write_text(text)
    assert analyze_main([str(cfg)]) == 0
    res = json.loads((cfg.parent / "report" / "results.json").read_text())
    (one,) = [f for f in res["fits"] if f["kind"] == "curve"]
    assert one["record"]["strategy"] == "single:adhesive_tip" and one["record"]["n_curves"] == 1
    side = json.loads((cfg.parent / "curves" / "sim_0000.json").read_text())["parameters"]
    for r in res["headline"]:
        assert r["how"] == "single-curve fit" and r["status"] == "ok"
        assert abs(r["value"] - side[r["quantity"]]) < 3 * r["stderr"], r
