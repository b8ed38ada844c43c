"""The delimited-text reader's row split is the csv module's (with cells stripped), whatever the text:
plain cells, cells with surrounding whitespace, quoted cells, empty cells, tabs, semicolons, whitespace."""

import csv
import io

import numpy as np
import pytest

from pipeline.io_text import TextFormat, _split_rows, read_text


def _reference(text, cfg):
    """The split as the csv module does it (the reader before its fast path)."""
    lines = [ln for ln in text.splitlines()[cfg.skip_rows:]
             if ln.strip() and not (cfg.comment and ln.lstrip().startswith(cfg.comment))]
    delim = cfg.delimiter or next((d for d in ("\t", ",", ";") if d in lines[0]), None)
    if delim is None:
        rows = [ln.split() for ln in lines]
    else:
        rows = list(csv.reader(io.StringIO("\n".join(lines)), delimiter=delim))
    return [h.strip() for h in rows[0]], [[c.strip() for c in r] for r in rows[1:]]


TEXTS = {
    "plain": "# c\nz,d,s\n1.5,2e-3,a\n2.5,3e-3,b\n",
    "spaces": "z, d ,s\n 1.5,2e-3 , a\n2.5 ,3e-3,b \n",
    "quoted": 'z,d,s\n1.5,2e-3,"a,b"\n2.5,3e-3,"c"\n',
    "empty cells": "z,d,s,\n1.5,,a,\n2.5,3e-3,,\n",
    "tabs": "z\td\ts\n1.5\t2e-3\ta\n2.5\t 3e-3\tb\n",
    "semicolons": "z;d;s\n1,5;2;a\n2;3;b\n",
    "whitespace": "z d s\n1.5   2e-3 a\n\t2.5 3e-3\tb\n",
    "vertical tab": "z,d,s\n1.5,\x0b2e-3,a\n2.5,3e-3,b\x0c\n",
    "non-ascii": "z,d,s\n1.5,2e-3,\u00e9\n2.5,3e-3,\u00a0b\u00a0\n",
}


@pytest.mark.parametrize("name", sorted(TEXTS))
def test_split_is_the_csv_modules(name):
    cfg = TextFormat(height_column=0, signal_column=1)
    assert _split_rows(TEXTS[name], cfg, "x.csv") == _reference(TEXTS[name], cfg)


def test_a_file_reads_the_same_numbers_as_float(tmp_path):
    rng = np.random.default_rng(2)
    z, v = rng.normal(size=300) * 1e3, rng.normal(size=300) * 1e-2
    p = tmp_path / "c.csv"
    p.write_text("z_nm,defl_V\n" + "".join(f"{a:.6f},{b:.9e}\n" for a, b in zip(z, v)), encoding="utf-8")
    c = read_text(p, {"height_column": "z_nm", "height_unit": "nm", "signal_column": "defl_V",
                      "spring_constant_N_per_m": 0.05, "sensitivity_m_per_V": 5e-8})
    lines = p.read_text().splitlines()[1:]
    np.testing.assert_array_equal(c.raw["height_m"], 1e-9 * np.array([float(x.split(",")[0]) for x in lines]))
    np.testing.assert_array_equal(c.raw["deflection_V"], np.array([float(x.split(",")[1]) for x in lines]))


def test_segments_numbered_in_order_of_first_appearance_and_bad_cells_named(tmp_path):
    from pipeline.errors import ReadError

    cfg = {"height_column": "z", "signal_column": "d", "segment_column": "s", "signal_unit": "N"}
    p = tmp_path / "s.csv"
    p.write_text("z,d,s\n3,0,retract\n2,0,approach\n1,0,retract\n0,0,dwell\n", encoding="utf-8")
    np.testing.assert_array_equal(read_text(p, cfg).raw["segment_file"], [0, 1, 0, 2])
    p.write_text("z,d,s\n3,0,a\n2,x1,a\n", encoding="utf-8")
    with pytest.raises(ReadError, match="column 'd': could not convert string to float: 'x1'"):
        read_text(p, cfg)
    p.write_text("z,d,s\n3,0,a\n2,0\n", encoding="utf-8")
    with pytest.raises(ReadError, match="a row is shorter than the header"):
        read_text(p, cfg)
