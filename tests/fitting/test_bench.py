"""The benchmark functions (correctness of what they report, not their timings)."""

import json
import math

import pytest

from pipeline.fitting import bench


def test_reference_differences_are_relative_to_the_exact_fit():
    rows = [{"fit": "single", "theory": "collocation", "tension_N_per_m": 1.0e-3, "tension_N_per_m_stderr": 1e-5,
             "bending_rigidity_J": 1e-19},
            {"fit": "single", "theory": "table", "tension_N_per_m": 1.001e-3, "tension_N_per_m_stderr": 1e-5,
             "bending_rigidity_J": 1e-19},
            {"fit": "multi", "theory": "table", "tension_N_per_m": 1.0e-3, "tension_N_per_m_stderr": 1e-5,
             "bending_rigidity_J": 1e-19}]
    bench._add_reference(rows)
    assert rows[0]["tension_rel_diff_vs_exact"] == 0.0
    assert rows[1]["tension_rel_diff_vs_exact"] == pytest.approx(1e-3)
    assert rows[1]["tension_diff_over_stderr"] == pytest.approx(0.1)
    assert rows[2]["tension_rel_diff_vs_exact"] is None  # no exact fit of that kind


@pytest.mark.slow  # the collocation fit takes 10-100 s on this machine
def test_table_fit_agrees_with_the_exact_solver_fit():
    """The fast master-table path gives the σ of the collocation fit, far inside the statistical error."""
    out = bench.fit_speed_error(single_theories=("table", "collocation"), multi_theories=("linear",))
    rows = {(r["fit"].split(",")[0], r["theory"]): r for r in out["rows"]}
    tab = rows[("single curve", "table")]
    exact = rows[("single curve", "collocation")]
    assert tab["status"] == exact["status"] == "ok"
    assert abs(tab["tension_rel_diff_vs_exact"]) < 1e-3
    assert abs(tab["tension_diff_over_stderr"]) < 0.05
    # σ of the exact fit within 4 standard errors of the truth of the (nonlinear) simulation
    assert abs(exact["tension_N_per_m"] - bench.SIGMA) < 4 * exact["tension_N_per_m_stderr"]
    multi = rows[("3-pore global", "linear")]
    assert multi["bending_rigidity_J"] is not None and multi["tension_rel_diff_vs_exact"] is None
    json.dumps(out)  # plain data


def test_profile_names_the_theory_work():
    pr = bench.profile_fit("table", top=10)
    names = [e["function"] for e in pr["by_cumulative"]]
    assert any("fit_tension" in n for n in names)
    assert all(0 <= e["cumulative_fraction"] <= 1.0 + 1e-9 for e in pr["by_cumulative"])


def test_cost_rows_carry_the_accuracy_at_each_ratio():
    c = bench.cost_vs_pore_over_lambda(ratios=(1, 100), n_points=2, u_range=(0.01, 0.05), methods=("collocation",),
                                     ref_tol=1e-9)
    assert [r["pore_over_lambda"] for r in c["rows"]] == [1.0, 100.0]
    for r in c["rows"]:
        assert r["sigma_scaled"] * r["pore_scaled"] ** 2 == pytest.approx(r["pore_over_lambda"] ** 2)
        assert r["all_success"] and r["reference_ok"]
        assert r["max_rel_force_error"] < 1e-6
        assert r["work"]["bvp_solves"] >= r["points"]  # at least one collocation solve per point
    assert c["rows"][0]["cost_vs_ratio_1"] == 1.0
    s = c["summary"]["collocation"]
    assert s["within_3x"] == (s["max_over_min_cost"] <= 3.0)


def test_cost_rows_of_the_branch_method_carry_its_error_estimate():
    c = bench.cost_vs_pore_over_lambda(ratios=(3,), n_points=2, u_range=(0.05, 0.5), methods=("branch",),
                                       ref_tol=1e-9)
    (r,) = c["rows"]
    assert r["method"] == "branch" and r["all_success"] and r["reference_ok"]
    assert r["points_by_fast_path"] == 2  # both points by the branch path, no fallback
    assert r["max_rel_force_error"] < 1e-6 and r["max_error_estimate"] < 1e-6


def test_batch_throughput_same_reports_on_one_and_two_workers():
    b = bench.batch_throughput(n=6, workers=(1, 2), profile_n=None)
    assert "profile" not in b
    assert b["reports_identical_across_workers"]
    for r in b["runs"]:
        assert r["curves"] == 6 and r["by_status"] == {"ok": 6}
        assert r["fit_by_status"] == {"ok": 6}
        assert r["curves_per_s"] > 0
        assert r["cpu_seconds"] > 0 and r["cpu_ms_per_curve"] == pytest.approx(1e3 * r["cpu_seconds"] / 6)
    e = b["sigma_rel_error_vs_truth"]
    assert e["n"] == 6 and abs(e["median"]) < 0.2  # linear fit of linear-theory curves: near the truth


def test_memory_child_process_reports_rss():
    m = bench.memory_vs_n(ns=(3, 6), contact_method="threshold")
    assert [(r["n"], r["mode"]) for r in m["rows"]] == [(3, "streamed"), (6, "streamed"), (6, "held in a list")]
    for r in m["rows"]:
        assert "error" not in r, r.get("error")
        assert r["peak_rss_MB"] > 10 and r["by_status"] == {"ok": r["n"]}
        assert r["rss_end_MB"] > 10
    assert math.isfinite(m["peak_rss_growth_MB"])


def test_bench_cli_writes_the_report(tmp_path):
    from pipeline.cli import main
    assert main(["bench", "--parts", "memory", "--memory-n", "3", "6", "--out", str(tmp_path)]) == 0
    md = (tmp_path / "speed_vs_error.md").read_text()
    data = json.loads((tmp_path / "bench_results.json").read_text())
    assert "Memory over a force map" in md and data["parts"] == ["memory"]
    # re-running one part keeps the others of the previous run
    assert main(["bench", "--parts", "batch", "--batch-n", "2", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "bench_results.json").read_text())
    assert data["parts"] == ["batch"] and data["kept_from_previous_run"] == ["memory"]
    assert data["memory"]["rows"][0]["n"] == 3 and data["batch"]["n"] == 2
    assert "Batch throughput" in (tmp_path / "speed_vs_error.md").read_text()
    assert main(["bench", "--batch-n", "0", "--out", str(tmp_path)]) == 2


def test_benchmark_plot_and_report_are_rendered_from_the_record(tmp_path):
    from pipeline.theory_report import BENCH_PLOT, render_benchmark
    load = {"loadavg_1_5_15": [0.1, 0.1, 0.1], "cpus": 2}
    d = {"generated": "now", "quick": True, "parts": ["solver", "cost"], "load_start": load, "load_end": load,
         "elapsed_s": 1.0, "under_load": False, "complete": True, "solver_case": "case", "solver_reference": "ref",
         "solver": [{"method": "a", "points": 2, "time_per_point_s": 0.1, "max_rel_force_error": 1e-9,
                     "speed_vs_shooting": 1.0}],
         "cost": {"pore_scaled": 3.0, "points": 2, "u_range": [0.1, 0.5], "tol": 1e-8, "ref_tol": 1e-10,
                  "rows": [{"pore_over_lambda": x, "sigma_scaled": 1.0, "method": "branch", "points": 2,
                            "time_per_curve_s": t, "cost_vs_ratio_1": 1.0, "max_rel_force_error": 1e-9,
                            "points_by_fast_path": n, "all_success": True, "n_failed": 0}
                           for x, t, n in ((1.0, 1.0, 2), (1000.0, 5.0, 0))],
                  "summary": {"branch": {"max_over_min_cost": 5.0, "within_3x": False,
                                         "worst_rel_force_error": 1e-9}}}}
    (tmp_path / "bench_results.json").write_text(json.dumps(d))
    md = render_benchmark(tmp_path).read_text()
    assert (tmp_path / BENCH_PLOT).stat().st_size > 1000 and f"]({BENCH_PLOT})" in md
    assert "| 1000 | 1 | branch |" in md


def test_batch_profile_names_the_stages_of_a_curve():
    pr = bench.profile_batch(n=3)
    assert pr["n"] == 3 and pr["by_status"] == {"ok": 3}
    stages = {r["stage"].strip(): r for r in pr["stages"]}
    assert [r["stage"] for r in pr["stages"]] == [s for s, _, _ in bench.BATCH_STAGES]
    for name in ("process the curve", "contact point", "fit σ", "read the file", "write the report line"):
        assert stages[name]["calls"] >= 3 and stages[name]["cumulative_s"] > 0, name
    assert stages["contact point"]["cumulative_s"] <= stages["process the curve"]["cumulative_s"]
    top = (stages["read the file"]["cumulative_s"] + stages["process the curve"]["cumulative_s"]
           + stages["fit σ"]["cumulative_s"])
    assert top <= 1.05 * pr["seconds_profiled"]
    assert any(e["function"].startswith("pipeline/batch.py") for e in pr["by_cumulative"])  # relative to the checkout
    json.dumps(pr)  # plain data
