"""End to end: the adhesive-tip example session -> report; σ and w of the joint fit against the truths of its
sidecars."""

from __future__ import annotations

import json
from html import unescape

import pytest

from pipeline.analyze import analyze_main

from anhelpers import READER, copy_session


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


def test_adhesion_auto_without_adhesion_fits_the_w0_theory_and_says_why(tmp_path):
    """A non-adhesive tip (w = 0) through `nanodrum analyze` with adhesion: auto: the pooled pull-off statistic
    stays below its threshold, w is fixed at 0 (not given an error), σ is recovered within 3 stderr and the
    record, the headline and the report state the decision and the statistic."""
    from nanodrum.scaling import kappa_from_kT
    from pipeline.simulate import SimulationParameters, write_simulated
    cfg = copy_session("adhesive", tmp_path)
    cur = cfg.parent / "curves"
    for f in cur.iterdir():
        f.unlink()
    p = SimulationParameters(seed=21, tip_radius_m=20e-9, pore_radius_m=60e-9, bending_rigidity_J=kappa_from_kT(20.0),
                             tension_N_per_m=0.2e-3, adhesion_J_per_m2=0.0, spring_constant_N_per_m=0.02,
                             approach_distance_m=100e-9, max_indentation_m=40e-9, n_approach=500, n_retract=500,
                             theory="mesh")
    write_simulated(cur / "flat.csv", p)
    text = cfg.read_text().replace("bending_rigidity_J: 80 zJ", f"bending_rigidity_J: {p.bending_rigidity_J!r}")
    cfg.write_text(text.replace("start_adhesion_J_per_m2: 0.25 mJ/m^2", "start_adhesion_J_per_m2: null"))
    assert analyze_main([str(cfg)]) == 0
    rep = cfg.parent / "report"
    res = json.loads((rep / "results.json").read_text())
    (fit,) = [f for f in res["fits"] if f["fit"] == "adhesive"]
    rec = fit["record"]
    sel = rec["model_selection"]
    assert sel["adhesion"] == "auto" and not sel["include"] and sel["Z"] <= sel["threshold"]
    assert rec["adhesion_J_per_m2"] == 0.0 and rec["adhesion_J_per_m2_fixed"] and rec["adhesion_J_per_m2_stderr"] is None
    assert rec["status"] == "ok", rec["message"]
    assert abs(rec["tension_N_per_m"] - p.tension_N_per_m) < 3 * rec["tension_N_per_m_stderr"]
    head = {r["quantity"]: r for r in res["headline"]}
    assert "w = 0 theory" in head["tension_N_per_m"]["how"]
    html = unescape((rep / "report.html").read_text())
    assert "no pull-off above the noise" in html and "likelihood ratio" in html and "the w = 0 theory fitted" in html


@pytest.mark.slow
def test_kappa_free_joint_adhesive_fit_over_three_pore_radii(tmp_path):
    """Three groups (R_pore 60, 90, 120 nm), one simulated adhesive curve each, no bending_rigidity_J: the joint
    fit frees κ, and σ, κ, w from the headline lie within 3 stderr of the truth."""
    from nanodrum.scaling import kappa_from_kT
    from pipeline.simulate import SimulationParameters, write_simulated
    kappa = kappa_from_kT(20.0)
    groups = []
    for i, R in enumerate((60e-9, 90e-9, 120e-9)):
        sub = tmp_path / f"pore{i}"
        sub.mkdir()
        write_simulated(sub / "c.csv", SimulationParameters(
            seed=10 + i, tip_radius_m=20e-9, pore_radius_m=R, bending_rigidity_J=kappa, tension_N_per_m=0.2e-3,
            adhesion_J_per_m2=0.35e-3, spring_constant_N_per_m=0.02, approach_distance_m=100e-9,
            max_indentation_m=80e-9, max_force_N=150e-12, n_approach=500, n_retract=500))
        groups.append(f"""  - name: pore{i}
    files: pore{i}/c.csv
    pore_radius_m: {R!r}
    tip_radius_m: 20 nm
    calibration: {{spring_constant_N_per_m: 0.02, sensitivity_m_per_V: 50 nm/V}}
""")
    cfg = tmp_path / "config.yaml"
    cfg.write_text(READER + "inputs:\n" + "".join(groups) + f"""fits:
  - name: adhesive
    strategy: adhesive_tip
    start_bending_rigidity_J: {1.3 * kappa!r}
    start_tension_N_per_m: 0.26 mN/m
    start_adhesion_J_per_m2: 0.25 mJ/m^2
output:
  folder: report
""")
    assert analyze_main([str(cfg)]) == 0
    res = json.loads((tmp_path / "report" / "results.json").read_text())
    head = {r["quantity"]: r for r in res["headline"] if r["fit"] == "adhesive"}
    truth = {"tension_N_per_m": 0.2e-3, "bending_rigidity_J": kappa, "adhesion_J_per_m2": 0.35e-3}
    assert set(head) == set(truth)
    for q, t in truth.items():
        r = head[q]
        assert r["status"] == "ok" and r["n_curves"] == 3 and "σ, κ, w shared" in r["how"]
        assert abs(r["value"] - t) < 3 * r["stderr"], (q, r["value"], r["stderr"])
    assert len(list((tmp_path / "report" / "figures").glob("fit_adhesive_*.png"))) == 3
