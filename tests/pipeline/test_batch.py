"""Batch: a broken file is recorded with its reason, the others succeed, inputs untouched."""

import hashlib

from pipeline.batch import collect_inputs, run_batch
from pipeline.io_export import write_curve
from synthcurves import make_curve
from test_io_text_export import CONFIG_YAML, write_text_curve


def _hashes(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def test_batch_records_bad_files_and_goes_on(tmp_path):
    for i in range(3):
        write_text_curve(tmp_path / f"good_{i}.csv", make_curve(n=200, seed=i)[0])
    good = (tmp_path / "good_0.csv").read_text()
    (tmp_path / "truncated.csv").write_text(good[: len(good) // 3].rsplit("\n", 1)[0] + "\n12.5,")
    (tmp_path / "garbage.csv").write_bytes(b"\x00\xff\xfe garbage \x01\n" * 10)
    write_curve(make_curve(n=200, seed=5)[0], tmp_path / "exported.csv")  # own format, also read
    (tmp_path / "notes.md").write_text("not an input")
    before = _hashes(tmp_path)

    reports = run_batch(tmp_path, text_config=CONFIG_YAML)
    by_name = {r.source_path.rsplit("/", 1)[-1]: r for r in reports}
    assert set(by_name) == {"good_0.csv", "good_1.csv", "good_2.csv", "truncated.csv", "garbage.csv",
                            "exported.csv"}
    for name in ("good_0.csv", "good_1.csv", "good_2.csv", "exported.csv"):
        r = by_name[name]
        assert r.status == "ok", (name, r.message)
        assert r.result["contact"]["status"] == "contact"
        assert r.result["events"]["n_events"] == 2
    for name in ("truncated.csv", "garbage.csv"):
        r = by_name[name]
        assert r.status == "error" and r.error_type and r.message
        assert name in r.message
    assert by_name["truncated.csv"].error_type in ("ReadError", "SegmentError")
    assert _hashes(tmp_path) == before  # inputs not modified
    assert all(isinstance(r.to_dict(), dict) for r in reports)


def test_batch_glob_and_no_contact(tmp_path):
    write_text_curve(tmp_path / "a.csv", make_curve(n=200, seed=1)[0])
    write_text_curve(tmp_path / "b.csv", make_curve(n=200, seed=2, contact=False)[0])
    assert [p.name for p in collect_inputs(str(tmp_path / "*.csv"))] == ["a.csv", "b.csv"]
    reports = run_batch(str(tmp_path / "*.csv"), text_config=CONFIG_YAML)
    assert [r.status for r in reports] == ["ok", "no_contact"]
    assert reports[1].result["contact"]["height_m"] is None


def test_batch_missing_file_is_recorded(tmp_path):
    reports = run_batch([tmp_path / "does-not-exist.jpk-force"])
    assert len(reports) == 1 and reports[0].status == "error" and reports[0].error_type == "ReadError"
