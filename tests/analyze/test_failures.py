"""A corrupt file among good ones; interruption while writing the report."""

from __future__ import annotations

import csv
import json

import pytest

from pipeline.analyze import analyze_main, report as report_mod

from anhelpers import small_session

FITS = "  - {name: sigma, strategy: tension, bending_rigidity_J: 1e-19 J, model: linear, intervals: never}\n"


def _per_curve(folder):
    d = json.loads((folder / "report" / "results.json").read_text())
    return {f["curve"]: (f["record"]["tension_N_per_m"], f["record"]["tension_N_per_m_stderr"])
            for f in d["fits"] if f["kind"] == "curve"}


def test_corrupt_file_among_good_ones(tmp_path, capsys):
    good = small_session(tmp_path / "good", {90: ["sim_0000", "sim_0001"]}, FITS)
    assert analyze_main([str(good), "--workers", "1"]) == 0
    bad = small_session(tmp_path / "bad", {90: ["sim_0000", "sim_0001"]}, FITS)
    (bad.parent / "pore090" / "sim_0000b.csv").write_text("# truncated transfer\nheight_nm,deflection_V,segment\n"
                                                          "1.0,abc,approach\n\x00\x01\x02\n")
    capsys.readouterr()
    code = analyze_main([str(bad)])
    assert code == 1
    assert "failed" in capsys.readouterr().err
    rows = list(csv.DictReader((bad.parent / "report" / "curves.csv").open()))
    assert [r["file"] for r in rows] == ["pore090/sim_0000.csv", "pore090/sim_0000b.csv", "pore090/sim_0001.csv"]
    broken = rows[1]
    assert broken["status"] == "error" and broken["used"] == "False"
    assert broken["error_type"] and broken["message"] and "not read" in broken["reason"]
    assert "sim_0000b.csv" in (bad.parent / "report" / "report.html").read_text()
    assert _per_curve(good.parent) == _per_curve(bad.parent)            # good files' numbers unchanged


@pytest.mark.parametrize("exc", [KeyboardInterrupt, RuntimeError])
def test_interrupt_while_writing_leaves_no_report(tmp_path, monkeypatch, exc):
    cfg = small_session(tmp_path, {90: ["sim_0000"]}, FITS)

    def boom(*a, **k):
        raise exc("interrupted")

    monkeypatch.setattr(report_mod, "_write_html", boom)
    if exc is KeyboardInterrupt:
        assert analyze_main([str(cfg), "--workers", "1"]) == 130
    else:
        with pytest.raises(RuntimeError):
            analyze_main([str(cfg), "--workers", "1"])
    assert not (tmp_path / "report").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".report")]


def test_interrupt_keeps_the_previous_report(tmp_path, monkeypatch):
    cfg = small_session(tmp_path, {90: ["sim_0000"]}, FITS)
    assert analyze_main([str(cfg), "--workers", "1"]) == 0
    old = (tmp_path / "report" / "results.json").read_bytes()
    monkeypatch.setattr(report_mod, "_write_md", lambda *a, **k: (_ for _ in ()).throw(KeyboardInterrupt()))
    assert analyze_main([str(cfg), "--workers", "1", "--force"]) == 130
    assert (tmp_path / "report" / "results.json").read_bytes() == old
    assert not (tmp_path / "report" / "INCOMPLETE").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".report")]


def test_curve_without_contact_is_rejected_with_reason(tmp_path):
    from pipeline.simulate import SimulationParameters, write_simulated
    cfg = small_session(tmp_path, {90: ["sim_0000"]}, FITS)
    write_simulated(tmp_path / "pore090" / "sim_noind.csv", SimulationParameters(seed=9, max_indentation_m=0.05e-9))
    code = analyze_main([str(cfg), "--workers", "1"])
    rows = {r["file"]: r for r in csv.DictReader((tmp_path / "report" / "curves.csv").open())}
    r = rows["pore090/sim_noind.csv"]
    assert r["used"] == "False" and r["reason"].startswith("rejected"), r
    assert code in (0, 1)


@pytest.mark.parametrize("to_group, delay", [(False, 1.0), (True, 0.3), (True, 1.5)])
def test_ctrl_c_during_the_run(tmp_path, to_group, delay):
    """SIGINT while curves are processed on the pool (to the parent only, or to the whole process group as a
    terminal's Ctrl-C does): exit 130, no report folder, no temporary folder, no traceback."""
    import os
    import signal
    import subprocess
    import sys
    import time
    import shutil
    cfg = small_session(tmp_path, {90: ["sim_0000", "sim_0001", "sim_0002", "sim_0003"],
                                   150: ["sim_0000", "sim_0001", "sim_0002", "sim_0003"]}, FITS)
    # ten copies of every curve (80 in all): the run must still be going when the signal comes, also on a fast
    # idle machine (8 curves took < 1.5 s there, and the run ended before the 1.5 s signal); it is killed anyway
    for csv_path in sorted(tmp_path.glob("pore*/*.csv")):
        for k in range(1, 10):
            for suf in (".csv", ".json"):
                shutil.copy(csv_path.with_suffix(suf), csv_path.with_name(f"{csv_path.stem}_copy{k}{suf}"))
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    proc = subprocess.Popen([sys.executable, "-c", "import sys; from pipeline.analyze import analyze_main; "
                             f"sys.exit(analyze_main([{str(cfg)!r}, '--workers', '2']))"],
                            cwd=root, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            start_new_session=True,
                            # a test run started in the background (`pytest &` in a script) has SIGINT ignored, which
                            # the child would inherit (Python then installs no KeyboardInterrupt handler): restore it
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    line = proc.stderr.readline()            # "nanodrum analyze: N file(s) ..." -- the run has started
    assert "file(s)" in line, line
    time.sleep(delay)
    if to_group:
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, (proc.returncode, err[-2000:])
    assert "Traceback" not in err
    assert not (tmp_path / "report").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".report")]


def test_other_strategies_and_systematic_mc(tmp_path):
    fits = ("  - {name: slope, strategy: slope}\n"
            "  - {name: both, strategy: both, model: linear, intervals: never}\n"
            "  - {name: kappa, strategy: kappa, tension_N_per_m: 1.1 mN/m, model: linear, intervals: never,\n"
            "     systematic_draws: 3, seed: 1}\n")
    cfg = small_session(tmp_path, {90: ["sim_0000"]}, fits)
    code = analyze_main([str(cfg), "--workers", "1"])
    d = json.loads((tmp_path / "report" / "results.json").read_text())
    recs = {f["fit"]: f["record"] for f in d["fits"] if f["kind"] == "curve"}
    assert recs["slope"]["model"] == "slope" and recs["slope"]["apparent_spring_constant_N_per_m"] > 0
    assert recs["both"]["status"] in ("ok", "degenerate", "at_bound")      # one near-linear curve: usually degenerate
    assert recs["kappa"]["status"] == "ok" and recs["kappa"]["tension_N_per_m_fixed"]
    assert recs["kappa"]["bending_rigidity_J_sys_stderr"] is not None
    head = {(r["fit"], r["quantity"]): r for r in d["headline"]}
    assert head[("kappa", "bending_rigidity_J")]["sys_stderr"] == recs["kappa"]["bending_rigidity_J_sys_stderr"]
    assert code == (0 if recs["both"]["status"] in ("ok", "degenerate") else 1)
