"""Generic delimited-text reader (YAML config) and the nanodrum export round trip."""

import numpy as np
import pytest

from pipeline.calibration import calibrate
from pipeline.errors import ReadError, TextFormatError
from pipeline.io_export import is_export, read_curve, write_curve
from pipeline.io_text import load_text_config, read_text
from pipeline.process import process_curve
from pipeline.reading import read_curves
from synthcurves import K, SENS, make_curve

CONFIG_YAML = """
height_column: "Z (nm)"
height_unit: nm
signal_column: "Deflection (mV)"
signal_unit: mV
segment_column: direction
spring_constant_N_per_m: 0.05
sensitivity_m_per_V: 5.0e-8
"""


def write_text_curve(path, curve, delimiter=",", with_segment=True):
    h = curve.raw["height_m"] * 1e9
    v = curve.raw["deflection_V"] * 1e3
    seg = np.where(curve.raw["segment_file"] == 0, "extend", "retract")
    cols = ["Z (nm)", "Deflection (mV)"] + (["direction"] if with_segment else [])
    lines = ["# exported by a test", delimiter.join(cols)]
    for i in range(h.size):
        row = [repr(float(h[i])), repr(float(v[i]))] + ([str(seg[i])] if with_segment else [])
        lines.append(delimiter.join(row))
    path.write_text("\n".join(lines) + "\n")
    return path


def test_text_reader_units_and_segments(tmp_path):
    c, truth = make_curve(n=200, seed=1)
    p = write_text_curve(tmp_path / "curve.csv", c)
    cfg = load_text_config(CONFIG_YAML)
    t = read_text(p, cfg)
    np.testing.assert_allclose(t.raw["height_m"], c.raw["height_m"], rtol=1e-12, atol=1e-21)
    np.testing.assert_allclose(t.raw["deflection_V"], c.raw["deflection_V"], rtol=1e-12)
    assert t.raw["segment_file"].tolist() == c.raw["segment_file"].tolist()
    assert t.metadata.spring_constant_N_per_m == K and t.metadata.sensitivity_m_per_V == SENS
    f1, _ = calibrate(t)
    f2, _ = calibrate(c)
    np.testing.assert_allclose(f1["force_N"], f2["force_N"], rtol=1e-9, atol=1e-20)


def test_text_reader_tab_no_segment_column(tmp_path):
    c, truth = make_curve(n=200, seed=2)
    p = write_text_curve(tmp_path / "curve.tsv", c, delimiter="\t", with_segment=False)
    cfg = {"height_column": 0, "height_unit": "nm", "signal_column": 1, "signal_unit": "mV",
           "spring_constant_N_per_m": K, "sensitivity_m_per_V": SENS}
    t = read_curves(p, text_config=cfg)[0]
    pc = process_curve(t)
    assert pc.segmentation.method == "turning_point"
    assert pc.contact.ok and abs(pc.contact.height_m - truth["h_c"]) <= pc.contact.uncertainty_m


def test_text_reader_config_errors(tmp_path):
    c, _ = make_curve(n=50)
    p = write_text_curve(tmp_path / "c.csv", c)
    with pytest.raises(TextFormatError, match="height_column"):
        load_text_config("signal_column: x\n")
    with pytest.raises(TextFormatError, match="unknown"):
        load_text_config({"height_column": 0, "signal_column": 1, "colour": "red"})
    with pytest.raises(TextFormatError, match="signal_unit"):
        load_text_config({"height_column": 0, "signal_column": 1, "signal_unit": "furlong"})
    with pytest.raises(TextFormatError, match="not in the header"):
        read_text(p, {"height_column": "Height", "signal_column": 1})
    bad = tmp_path / "bad.csv"
    bad.write_text("Z (nm),Deflection (mV)\n1.0,abc\n2.0,3.0\n")
    with pytest.raises(ReadError, match="bad.csv"):
        read_text(bad, {"height_column": 0, "signal_column": 1})


def test_text_reader_force_and_meters(tmp_path):
    p = tmp_path / "f.txt"
    p.write_text("z_um;F_pN;d_nm\n1.0;0.0;0.0\n0.5;10.0;0.2\n1.0;0.0;0.0\n")
    t = read_text(p, {"height_column": "z_um", "height_unit": "um", "signal_column": "F_pN", "signal_unit": "pN"})
    assert t.signal_column == "force_N"
    np.testing.assert_allclose(t.raw["force_N"], [0, 1e-11, 0])
    np.testing.assert_allclose(t.raw["height_m"], [1e-6, 0.5e-6, 1e-6])
    t = read_text(p, {"height_column": 0, "signal_column": 2, "signal_unit": "nm", "height_sign": -1})
    assert t.signal_column == "deflection_m" and t.raw["height_m"][1] == -0.5


def test_export_round_trip_is_identical(tmp_path):
    c, _ = make_curve(n=300, seed=3)
    pc = process_curve(c)
    p = write_curve(pc.curve, tmp_path / "processed.csv")
    assert is_export(p)
    back = read_curves(p)[0]  # dispatch recognises the magic line
    assert set(back.raw) == set(pc.curve.raw) and set(back.derived) == set(pc.curve.derived)
    for name in pc.curve.raw:
        assert np.array_equal(back.raw[name], pc.curve.raw[name])
        assert back.raw[name].dtype == pc.curve.raw[name].dtype
    for name in pc.curve.derived:
        assert np.array_equal(back.derived[name], pc.curve.derived[name]), name
        assert back.derived[name].dtype == pc.curve.derived[name].dtype, name
    assert back.metadata == pc.curve.metadata
    assert [h["stage"] for h in back.history] == [h["stage"] for h in pc.curve.history]
    p2 = write_curve(back, tmp_path / "again.csv")
    assert p2.read_bytes() == p.read_bytes()


def test_export_reader_rejects_garbage(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("# nanodrum-curve 1\n# {not json\nraw:height_m\n1\n")
    with pytest.raises(ReadError, match="JSON"):
        read_curve(p)
