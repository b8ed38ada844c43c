"""End to end: the adhesive-tip example session -> report; σ and w against the truths of its sidecars."""

from __future__ import annotations

import json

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
        assert r["status"] == "ok" and r["n_curves"] == 3
        pull = (r["value"] - v) / r["stderr"]
        print(f"adhesive {q}: {r['value']:.5g} ± {r['stderr']:.3g} (truth {v:.5g}, pull {pull:+.2f})")
        assert abs(pull) < 2.5
    per = [f for f in res["fits"] if f.get("kind") == "curve"] if "fits" in res else []
    for f in per:
        rec = f["record"]
        assert rec["model"] == "nonlinear-origin-branch" and rec["bending_rigidity_J_fixed"]
        assert not rec["adhesion_J_per_m2_fixed"] and rec["adhesion_J_per_m2_stderr"] > 0
    # the report shows the adhesive fits (approach + retraction against piezo height)
    html = (rep / "report.html").read_text()
    assert "adhesive" in html and "Adhesive-tip fits" in html
    assert len(list((rep / "figures").glob("fit_adhesive_*.png"))) == 3
