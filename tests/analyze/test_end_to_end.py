"""End to end: the example configs -> report; σ, κ against the truths of the sidecar files."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from pipeline.analyze import analyze_main
from pipeline.analyze.report import sha256_file

from anhelpers import copy_session, small_session


def _truth(folder: Path) -> dict:
    sides = [json.loads(p.read_text())["parameters"] for p in sorted(folder.rglob("*.json"))
             if "report" not in p.relative_to(folder).parts]
    assert sides
    for k in ("tension_N_per_m", "bending_rigidity_J"):
        assert len({s[k] for s in sides}) == 1
    return sides[0]


def _headline(report: Path) -> dict:
    d = json.loads((report / "results.json").read_text())
    return {(r["fit"], r["quantity"]): r for r in d["headline"]}


def _hashes(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): sha256_file(p) for p in sorted(folder.rglob("*"))
            if p.is_file() and "report" not in p.relative_to(folder).parts}


@pytest.fixture(scope="module")
def multi_pore_report(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("mp")
    cfg = copy_session("multi_pore", tmp)
    before = _hashes(cfg.parent)
    code = analyze_main([str(cfg)])          # default workers: all cores (process pool)
    after = _hashes(cfg.parent)
    return cfg, code, before, after


def test_multi_pore_example_recovers_truth(multi_pore_report):
    cfg, code, _, _ = multi_pore_report
    assert code == 0
    truth = _truth(cfg.parent)
    h = _headline(cfg.parent / "report")
    for q in ("tension_N_per_m", "bending_rigidity_J"):
        r = h[("global", q)]
        assert r["status"] == "ok" and r["n_curves"] == 12
        pull = (r["value"] - truth[q]) / r["stderr"]
        print(f"global {q}: {r['value']:.5g} ± {r['stderr']:.3g} (truth {truth[q]:.5g}, pull {pull:+.2f})")
        assert abs(pull) < 2.0


def test_single_curve_fits_of_the_multi_pore_example(multi_pore_report):
    cfg, _, _, _ = multi_pore_report
    truth = _truth(cfg.parent)["tension_N_per_m"]
    d = json.loads((cfg.parent / "report" / "results.json").read_text())
    per = [f["record"] for f in d["fits"] if f["fit"] == "sigma_kappa_fixed" and f["kind"] == "curve"]
    assert len(per) == 12 and all(r["status"] == "ok" and r["bending_rigidity_J_fixed"] for r in per)
    pulls = [(r["tension_N_per_m"] - truth) / r["tension_N_per_m_stderr"] for r in per]
    assert max(abs(p) for p in pulls) < 3.5, pulls


def test_combined_single_curve_sigma(multi_pore_report):
    """The 12 single-curve σ fits (κ fixed) of the example: combined by their inverse-variance weighted mean;
    their scatter matches their stderrs (the stderr of the
    mean is scaled by sqrt(chi2/dof) when that exceeds 1); the mean lies within 3 of its stderrs of the truth.

    3, not 2: this is one realisation (seeds 100-303, committed), and a 2-stderr check of one realisation fails
    for 5 % of correct pipelines.  Bias and coverage over many seeds are measured in
    reports/single_curve_bias.md (benchmarks/single_curve_bias.py, 40 seeds per pore: mean pulls within
    0.2 of 0, 2-stderr coverage 0.90-0.97).  This realisation's combined pull is about -2.6: the four 150 nm
    curves (94 % of the weight) have pulls -0.58/-1.00/-0.48/-0.79 even with the true contact, baseline and
    noise (oracle), and their fitted baselines, each off by about 1 of its own error in the same direction,
    lower them further (that error is now in the stderr through the baseline nuisances)."""
    import math
    from scipy import stats
    cfg, _, _, _ = multi_pore_report
    truth = _truth(cfg.parent)["tension_N_per_m"]
    d = json.loads((cfg.parent / "report" / "results.json").read_text())
    per = [f["record"] for f in d["fits"] if f["fit"] == "sigma_kappa_fixed" and f["kind"] == "curve"]
    v = [r["tension_N_per_m"] for r in per]
    w = [1.0 / r["tension_N_per_m_stderr"] ** 2 for r in per]
    mean = sum(a * b for a, b in zip(v, w)) / sum(w)
    r = _headline(cfg.parent / "report")[("sigma_kappa_fixed", "tension_N_per_m")]
    chi2 = sum(b * (a - mean) ** 2 for a, b in zip(v, w))
    dof = len(v) - 1
    se = math.sqrt(max(1.0, chi2 / dof) / sum(w))          # scaled by the scatter when it exceeds the errors
    assert abs(r["value"] - mean) < 1e-9 * mean and abs(r["stderr"] - se) < 1e-9 * se
    assert stats.chi2.ppf(0.0015, dof) < chi2 < stats.chi2.ppf(0.9985, dof), chi2   # stderrs honest here
    pull = (r["value"] - truth) / r["stderr"]
    print(f"combined single-curve sigma {r['value']:.5g} ± {r['stderr']:.3g}, pull {pull:+.2f}, "
          f"chi2 {chi2:.2f} / {dof}")
    assert abs(pull) < 3.0


def test_report_contents(multi_pore_report):
    cfg, _, _, _ = multi_pore_report
    rep = cfg.parent / "report"
    for name in ("results.json", "results.csv", "curves.csv", "report.html", "report.md", "provenance.json",
                 "config.resolved.yaml"):
        assert (rep / name).is_file(), name
    assert not (rep / "INCOMPLETE").exists()
    figs = {p.name for p in (rep / "figures").iterdir()}
    assert "sigma_kappa_global.png" in figs and "fit_global_000.png" in figs
    assert sum(n.startswith("curve_") for n in figs) == 12
    header = (rep / "results.csv").read_text().splitlines()[0].split(",")
    assert "tension_N_per_m" in header and "bending_rigidity_J_stderr" in header
    rows = list(csv.DictReader((rep / "curves.csv").open()))
    assert len(rows) == 12 and all(r["used"] == "True" and r["reason"] == "used" for r in rows)
    assert {"contact_height_m", "pull_off_force_N", "noise_N"} <= set(rows[0])
    prov = json.loads((rep / "provenance.json").read_text())
    assert len(prov["inputs"]) == 12 and all(len(v) == 64 for v in prov["inputs"].values())
    assert prov["versions"]["numpy"] and prov["resolved_config"]["fits"][0]["strategy"] == "multi_pore"
    assert prov["inputs_changed_during_run"] == []
    html = (rep / "report.html").read_text()
    assert 'id="results"' in html and "data:image/png;base64," in html and "src='figures/" not in html


def test_inputs_never_modified(multi_pore_report):
    cfg, _, before, after = multi_pore_report
    assert len(before) == 25 and before == after      # 12 curves + 12 sidecars + the config


def test_refuses_to_overwrite_without_force(multi_pore_report, capsys):
    cfg, _, _, _ = multi_pore_report
    rep = cfg.parent / "report"
    stamp = (rep / "results.json").stat().st_mtime_ns
    assert analyze_main([str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "exists" in err and "--force" in err and len(err.strip().splitlines()) == 1
    assert (rep / "results.json").stat().st_mtime_ns == stamp


def test_rerun_reproduces_numbers(tmp_path):
    fits = "  - {name: global, strategy: multi_pore, model: linear, intervals: never}\n"
    cfg = small_session(tmp_path, {90: ["sim_0000", "sim_0001"], 150: ["sim_0000", "sim_0001"]}, fits)
    assert analyze_main([str(cfg), "--workers", "2"]) == 0
    first = (tmp_path / "report" / "results.json").read_bytes()
    first_csv = (tmp_path / "report" / "results.csv").read_bytes()
    assert analyze_main([str(cfg), "--force", "--workers", "1"]) == 0
    assert (tmp_path / "report" / "results.json").read_bytes() == first
    assert (tmp_path / "report" / "results.csv").read_bytes() == first_csv
    assert not list(tmp_path.glob(".report.*"))


def test_paper_example_recovers_truth(tmp_path):   # ~3 s (master table)
    cfg = copy_session("paper", tmp_path)
    assert analyze_main([str(cfg)]) == 0
    truth = _truth(cfg.parent)
    r = _headline(cfg.parent / "report")[("sigma", "tension_N_per_m")]
    pull = (r["value"] - truth["tension_N_per_m"]) / r["stderr"]
    print(f"paper sigma {r['value']:.5g} ± {r['stderr']:.3g} (truth {truth['tension_N_per_m']}, pull {pull:+.2f}, "
          f"model {r['model']})")
    assert r["status"] == "ok" and abs(pull) < 2.0
