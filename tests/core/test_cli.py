import json

import pytest

from pipeline.cli import main


def test_theory_curve_json_prints_the_paper_numbers(capsys):
    rc = main(["theory", "curve", "--sigma", "1", "--w", "0", "--pore", "3", "--h0", "0.3", "1", "2", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["model"] == "nonlinear"
    fs = [round(p["solutions"][0]["f"], 2) for p in out["points"]]
    assert fs == [0.81, 2.45, 4.27]
    for p in out["points"]:
        (s,) = p["solutions"]
        assert {"f", "alpha", "energy", "stable"} <= set(s)
        assert s["stable"] is True


def test_theory_curve_linear_text(capsys):
    assert main(["theory", "curve", "--sigma", "1", "--pore", "3", "--h0", "0.3", "--model", "linear"]) == 0
    assert "0.3" in capsys.readouterr().out


def test_theory_curve_si(capsys):
    # the paper's experiment in SI: 20 nm tip, kappa 1e-19 J, sigma 1.1 mN/m, 90 nm pore, 20 nm indentation
    rc = main(["theory", "curve", "--si", "--tip-radius", "20e-9", "--kappa", "1e-19", "--sigma", "1.1e-3",
               "--pore", "90e-9", "--h0", "20e-9", "--json", "--model", "linear"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    s = out["points"][0]["solutions"][0]
    assert s["force_N"] > 0 and out["points"][0]["h0_m"] == pytest.approx(20e-9)


@pytest.mark.parametrize("argv", [["theory", "curve", "--sigma", "-1", "--pore", "3", "--h0", "1"],
                                  ["theory", "curve", "--sigma", "1", "--pore", "0.5", "--h0", "1"],
                                  ["theory", "curve", "--sigma", "1"], ["nonsense"], []])
def test_usage_errors_exit_2(argv, capsys):
    assert main(argv) == 2


def test_h0_beyond_maximum_is_a_usage_error(capsys):
    assert main(["theory", "curve", "--sigma", "1", "--pore", "3", "--h0", "5"]) == 2
    assert "h0" in capsys.readouterr().err


def test_simulate_is_wired(tmp_path, capsys):
    out = tmp_path / "sim.csv"
    assert main(["simulate", "--out", str(out), "--seed", "1"]) == 0
    assert out.exists() and out.with_suffix(".json").exists()
    assert main(["simulate"]) == 2  # --out is required


def test_adhesion_commands_are_wired(capsys):
    """theory detach prints the paper's usual detachment (sigma=1, w=20: f ~ -49, h0 ~ 3.6)."""
    assert main(["theory", "detach", "--sigma", "1", "--w", "20", "--pore", "3", "--json"]) == 0
    det = json.loads(capsys.readouterr().out)["detachment"]
    assert det["success"] and round(det["f_det"]) == -49 and round(det["h0_det"], 1) == 3.6


def test_analyze_and_validate_are_wired(tmp_path, capsys):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("inputz: []\n")
    assert main(["validate", str(cfg)]) == 2
    assert "inputs" in capsys.readouterr().err  # the nearest valid key is suggested
    assert main(["analyze", str(tmp_path / "missing.yaml")]) == 2
