"""`nanodrum inspect` on good and bad inputs: a specific message, no traceback, inputs untouched."""
import hashlib
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
from synthcurves import make_curve

from test_io_text_export import CONFIG_YAML as CONFIG  # the same column map as the text-reader tests


def write_csv(path, h_nm, v_mV, seg):
    lines = ["Z (nm),Deflection (mV),direction"]
    lines += [f"{float(a)!r},{float(b)!r},{s}" for a, b, s in zip(h_nm, v_mV, seg)]
    path.write_text("\n".join(lines) + "\n")
    return path


def good_arrays(**kw):
    c, _ = make_curve(n=300, seed=3, **kw)
    h = c.raw["height_m"] * 1e9
    v = c.raw["deflection_V"] * 1e3
    seg = np.where(c.raw["segment_file"] == 0, "extend", "retract")
    return h, v, seg


@pytest.fixture
def cfg(tmp_path):
    p = tmp_path / "format.yaml"
    p.write_text(CONFIG)
    return p


def sha(p):
    return hashlib.sha256(Path(p).read_bytes()).hexdigest()


def run(argv, capsys):
    rc = main(argv)
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return rc, out, err


def test_inspect_good_text_file_with_plot(tmp_path, cfg, capsys):
    f = write_csv(tmp_path / "good.csv", *good_arrays())
    before = sha(f)
    png = tmp_path / "out.png"
    rc, out, err = run(["inspect", str(f), "--text-config", str(cfg), "--plot", str(png)], capsys)
    assert rc == 0, err
    assert "600 points" in out and "contact" in out and "pull-off force" in out
    assert png.stat().st_size > 10_000
    assert sha(f) == before


def test_inspect_json(tmp_path, cfg, capsys):
    import json
    f = write_csv(tmp_path / "good.csv", *good_arrays())
    rc, out, _ = run(["inspect", str(f), "--text-config", str(cfg), "--json"], capsys)
    rec = json.loads(out)[0]
    assert rc == 0 and rec["status"] == "ok"
    assert rec["contact_height_m"] == pytest.approx(0.3e-6, abs=20e-9)
    assert rec["pull_off_force_N"] < 0


def test_no_contact_is_reported_not_failed(tmp_path, cfg, capsys):
    f = write_csv(tmp_path / "flat.csv", *good_arrays(contact=False))
    rc, out, _ = run(["inspect", str(f), "--text-config", str(cfg)], capsys)
    assert rc == 0 and "no_contact" in out


@pytest.mark.parametrize("name, make, expect", [
    ("empty.csv", lambda p: p.write_text(""), "empty"),
    ("header_only.csv", lambda p: p.write_text("Z (nm),Deflection (mV),direction\n"), ""),
    ("truncated.csv", lambda p: p.write_text("Z (nm),Deflection (mV),direction\n1.0,2.0,extend\n3.0,"), ""),
    ("wrong_columns.csv", lambda p: p.write_text("height,volts\n1,2\n3,4\n"), "Z (nm)"),
])
def test_bad_text_files(tmp_path, cfg, capsys, name, make, expect):
    f = tmp_path / name
    make(f)
    before = sha(f)
    rc, out, err = run(["inspect", str(f), "--text-config", str(cfg)], capsys)
    assert rc in (1, 2)
    assert err.startswith("nanodrum:") and (expect in err)
    assert sha(f) == before


def test_nan_and_infinite_samples(tmp_path, cfg, capsys):
    h, v, seg = good_arrays()
    v = v.copy()
    v[10] = np.nan
    v[20] = np.inf
    f = write_csv(tmp_path / "nan.csv", h, v, seg)
    rc, out, err = run(["inspect", str(f), "--text-config", str(cfg)], capsys)
    assert rc == 1
    assert "finite" in (out + err).lower() or "nan" in (out + err).lower()


@pytest.mark.parametrize("kind", ["constant", "non-monotonic"])
def test_bad_piezo(tmp_path, cfg, capsys, kind):
    h, v, seg = good_arrays()
    h = np.full_like(h, 500.0) if kind == "constant" else np.concatenate([h[:300][::-1], h[300:]])
    f = write_csv(tmp_path / f"{kind}.csv", h, v, seg)
    rc, out, err = run(["inspect", str(f), "--text-config", str(cfg)], capsys)
    assert rc == 1
    assert "piezo" in (out + err).lower() or "height" in (out + err).lower()


def test_segment_with_one_point(tmp_path, cfg, capsys):
    h, v, seg = good_arrays()
    seg = np.array(["extend"] * 599 + ["retract"])
    f = write_csv(tmp_path / "onepoint.csv", h, v, seg)
    rc, out, err = run(["inspect", str(f), "--text-config", str(cfg)], capsys)
    assert rc == 1
    assert "retract" in (out + err) and "point" in (out + err)


def test_unknown_format_and_missing_file(tmp_path, capsys):
    f = tmp_path / "curve.xyz"
    f.write_bytes(b"\x00\x01garbage")
    rc, out, err = run(["inspect", str(f)], capsys)
    assert rc in (1, 2) and "nanodrum:" in err
    rc, out, err = run(["inspect", str(tmp_path / "nope.jpk-force")], capsys)
    assert rc == 2 and "no such file" in err


def test_truncated_instrument_file(tmp_path, capsys):
    src = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "afm" / "fmt-jpk-fd_spot3-0192.jpk-force"
    if not src.exists():
        pytest.skip("shared AFM data folder absent")
    f = tmp_path / "truncated.jpk-force"
    f.write_bytes(src.read_bytes()[:5000])
    rc, out, err = run(["inspect", str(f)], capsys)
    assert rc == 1 and "nanodrum:" in err
