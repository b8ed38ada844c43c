"""Config errors: one line on stderr, exit code 2, no traceback; validate and --print-config."""

from __future__ import annotations

import pytest

from pipeline.analyze import analyze_main, validate_main
from pipeline.analyze.config import load_config, parse_quantity
from nanodrum.errors import ConfigError

from anhelpers import copy_session

GOOD = """reader: {height_column: height_nm, height_unit: nm, signal_column: deflection_V, segment_column: segment}
inputs:
  - name: a
    files: [a.csv]
    pore_radius_m: 90 nm
    tip_radius_m: 20e-9
fits:
  - strategy: tension
    bending_rigidity_J: 1e-19 J
"""


def _write(tmp_path, text, make_file=True):
    if make_file:
        (tmp_path / "a.csv").write_text("height_nm,deflection_V,segment\n1,2,approach\n")
    p = tmp_path / "config.yaml"
    p.write_text(text)
    return p


def _run_both(capsys, cfg):
    out = []
    for fn in (validate_main, analyze_main):
        code = fn([str(cfg)])
        err = capsys.readouterr().err
        out.append((code, err))
    return out


@pytest.mark.parametrize("text, expect", [
    (GOOD.replace("pore_radius_m:", "pore_radus_m:"), ["inputs[0].pore_radus_m", "did you mean 'pore_radius_m'"]),
    (GOOD.replace("fits:", "fitz:"), ["fitz", "did you mean 'fits'"]),
    (GOOD.replace("    tip_radius_m: 20e-9\n", ""), ["inputs[0]", "missing required key 'tip_radius_m'"]),
    (GOOD.replace("90 nm", "-90 nm"), ["inputs[0].pore_radius_m", "must be positive"]),
    (GOOD.replace("a.csv", "missing.csv"), ["inputs[0].files[0]", "no such file", "missing.csv"]),
    (GOOD.replace("90 nm", "90 mN/m"), ["inputs[0].pore_radius_m", "not a length"]),
    (GOOD.replace("strategy: tension", "strategy: tensoin"), ["fits[0].strategy", "did you mean 'tension'"]),
    (GOOD.replace("    bending_rigidity_J: 1e-19 J\n", ""), ["fits[0]", "needs a fixed bending_rigidity_J"]),
    (GOOD.replace("segment_column", "segmnt_column"), ["reader.segmnt_column", "did you mean 'segment_column'"]),
    (GOOD + "  - strategy: adhesive_tip\n", ["fits[1]", "adhesive_tip' needs a fixed bending_rigidity_J"]),
    (GOOD + "  - {strategy: adhesive_tip, bending_rigidity_J: 80 zJ, tension_N_per_m: 1 mN/m}\n",
     ["fits[1].tension_N_per_m", "start_tension_N_per_m"]),
    (GOOD.replace("strategy: tension", "strategy: tension\n    start_adhesion_J_per_m2: 0.3 mJ/m^2"),
     ["fits[0]", "belong to strategy 'adhesive_tip'"]),
    (GOOD + "  - {strategy: adhesive_tip, adhesive_fit: per_curve}\n", ["fits[1]", "two different pore_radius_m"]),
    (GOOD + "  - {strategy: adhesive_tip, bending_rigidity_J: 80 zJ, start_bending_rigidity_J: 80 zJ}\n",
     ["fits[1].start_bending_rigidity_J", "fixed by bending_rigidity_J"]),
    (GOOD + "  - {strategy: adhesive_tip, bending_rigidity_J: 80 zJ, adhesion: maybe}\n",
     ["fits[1].adhesion", "auto, fit, none"]),
    (GOOD.replace("strategy: tension", "strategy: tension\n    adhesion: fit"),
     ["fits[0].adhesion", "belongs to strategy 'adhesive_tip'"]),
    ("inputs: [\n", ["not valid YAML"]),
])
def test_config_error_one_line_exit_2(tmp_path, capsys, text, expect):
    cfg = _write(tmp_path, text)
    for code, err in _run_both(capsys, cfg):
        assert code == 2, err
        assert "Traceback" not in err
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        for e in expect:
            assert e in lines[0], lines[0]


def test_missing_config_file(tmp_path, capsys):
    assert analyze_main([str(tmp_path / "nope.yaml")]) == 2
    err = capsys.readouterr().err
    assert "no such configuration file" in err and len(err.strip().splitlines()) == 1


def test_usage_error_exit_2(capsys):
    assert analyze_main(["--bogus"]) == 2
    assert validate_main([]) == 2


def test_validate_and_print_config(tmp_path, capsys):
    cfg = copy_session("multi_pore", tmp_path)
    assert validate_main([str(cfg)]) == 0
    assert "valid (3 group(s), 12 input file(s)" in capsys.readouterr().out
    assert analyze_main([str(cfg), "--print-config"]) == 0
    out = capsys.readouterr().out
    import yaml
    doc = yaml.safe_load(out)
    assert doc["preprocessing"]["contact_method"] == "piecewise"          # a default filled in
    assert doc["inputs"][0]["pore_radius_m"] == 60e-9                       # "60 nm" resolved to SI
    assert doc["fits"][0]["groups"] == ["pore60", "pore90", "pore150"]      # default: all groups
    assert len(doc["inputs"][2]["files"][0]["paths"]) == 4
    assert not (cfg.parent / "report").exists()                            # nothing run


def test_quantities():
    assert parse_quantity("x", "90 nm", "length") == 90e-9
    assert parse_quantity("x", "1e-19", "energy") == 1e-19                # YAML 1.1 reads 1e-19 as a string
    assert parse_quantity("x", "1.1 mN/m", "tension") == pytest.approx(1.1e-3)
    assert parse_quantity("x", "100 zJ", "energy") == pytest.approx(1e-19)
    with pytest.raises(ConfigError, match="x: expected an energy"):
        parse_quantity("x", [1], "energy")


def test_paths_relative_to_config_folder(tmp_path, monkeypatch):
    cfg = _write(tmp_path, GOOD)
    monkeypatch.chdir("/")
    c = load_config(cfg)
    assert c.input_files() == [tmp_path.resolve() / "a.csv"]
    assert c.output_folder == tmp_path.resolve() / "report"


def test_folder_and_recursive_glob_inputs(tmp_path):
    sub = tmp_path / "d" / "e"
    sub.mkdir(parents=True)
    for name in ("x.csv", "y.csv", "notes.json"):
        (sub / name).write_text("height_nm,deflection_V\n")
    text = GOOD.replace("files: [a.csv]", "files: [d/e, 'd/**/*.csv']")
    c = load_config(_write(tmp_path, text))
    assert [e["paths"] for e in c.data["inputs"][0]["files"]] == [["d/e/x.csv", "d/e/y.csv"]] * 2
    assert c.input_files() == [sub.resolve() / "x.csv", sub.resolve() / "y.csv"]     # each file once


TWO_PORES = GOOD.replace("fits:", """  - name: b
    files: [a.csv]
    pore_radius_m: 60 nm
    tip_radius_m: 20e-9
fits:""")


def test_adhesive_tip_with_kappa_free_needs_two_radii_and_the_joint_fit(tmp_path, capsys):
    """κ free for adhesive_tip: accepted with two pore radii (joint fit, the default), refused for one
    geometry or per-curve fits, each with a one-line message."""
    from pipeline.analyze.config import validate_config
    import yaml
    ok = yaml.safe_load(TWO_PORES + "  - {strategy: adhesive_tip, start_bending_rigidity_J: 90 zJ}\n")
    _write(tmp_path, "")
    f = validate_config(ok, tmp_path).data["fits"][1]
    assert f["bending_rigidity_J"] is None and f["start_bending_rigidity_J"] == pytest.approx(9e-20)
    assert f["adhesive_fit"] == "joint" and f["adhesion"] == "auto"
    with pytest.raises(ConfigError, match="needs the joint fit"):
        validate_config(yaml.safe_load(TWO_PORES + "  - {strategy: adhesive_tip, adhesive_fit: per_curve}\n"),
                        tmp_path)
    one = yaml.safe_load(TWO_PORES + "  - {strategy: adhesive_tip, groups: [a]}\n")
    with pytest.raises(ConfigError, match="at least two different pore_radius_m or tip_radius_m"):
        validate_config(one, tmp_path)
