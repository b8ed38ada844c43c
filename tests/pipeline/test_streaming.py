"""Streaming batch: the same reports as run_batch, one curve at a time, memory flat in N."""

import concurrent.futures as cf
import dataclasses
import gc
import json
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from pipeline.batch import FitSpec, iter_file_curves, process_file, run_batch, stream_batch, stream_curves
from pipeline.process import ProcessOptions
from pipeline.reading import read_curves
from test_cli_inspect import CONFIG, good_arrays, write_csv

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "afm"


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("stream")
    for seed, kw in enumerate([{}, {"contact": False}, {}]):
        write_csv(d / f"curve{seed}.csv", *good_arrays(**kw))
    (d / "broken.csv").write_text("Z (nm),Deflection (mV),direction\n1,")
    (d / "format.yaml").write_text(CONFIG)
    return d


def _cfg(folder):
    from pipeline.io_text import load_text_config
    return load_text_config(folder / "format.yaml")


def _lines(path):
    return [json.loads(x) for x in Path(path).read_text().splitlines()]


def _plain(reports):
    return [json.loads(json.dumps(r.to_dict(), default=str)) for r in reports]


def test_stream_batch_writes_the_reports_of_run_batch(folder, tmp_path):
    cfg = _cfg(folder)
    local = run_batch(str(folder / "*.csv"), text_config=cfg)
    s = stream_batch(str(folder / "*.csv"), tmp_path / "r.jsonl", text_config=cfg)
    assert _lines(tmp_path / "r.jsonl") == _plain(local)
    assert s.n_reports == len(local) == 4
    assert s.by_status == {"ok": 2, "no_contact": 1, "error": 1}


def test_stream_batch_pool_keeps_input_order_with_a_small_window(folder, tmp_path):
    cfg = _cfg(folder)
    local = run_batch(str(folder / "*.csv"), text_config=cfg)
    with cf.ProcessPoolExecutor(max_workers=2) as ex:
        stream_batch(str(folder / "*.csv"), tmp_path / "p.jsonl", text_config=cfg, executor=ex, max_in_flight=1)
    assert _lines(tmp_path / "p.jsonl") == _plain(local)


def test_per_curve_fit_in_the_report(folder, tmp_path):
    from pipeline.io_text import load_text_config
    # without radii the fit is recorded as an error in the report, the batch goes on
    rep = process_file(folder / "curve0.csv", None, _cfg(folder), FitSpec("slope"))[0]
    assert rep.status == "ok" and rep.result["fit"]["status"] == "error"
    assert "MissingMetadataError" in rep.result["fit"]["message"]
    (tmp_path / "radii.yaml").write_text(CONFIG + "\npore_radius_m: 9.0e-8\ntip_radius_m: 2.0e-8\n")
    cfg = load_text_config(tmp_path / "radii.yaml")
    got = []
    s = stream_batch(str(folder / "curve*.csv"), got.append, text_config=cfg, fit=FitSpec("slope"))
    assert [r.status for r in got] == ["ok", "no_contact", "ok"]
    assert got[0].result["fit"]["status"] in ("ok", "no_uncertainty")
    assert got[0].result["fit"]["apparent_spring_constant_N_per_m"] > 0
    assert "fit" not in got[1].result  # no contact: no fit attempted
    assert sum(s.fit_by_status.values()) == 2
    # the same per-curve fit through process_file (the executor's unit of work)
    rep = process_file(folder / "curve0.csv", None, cfg, FitSpec("slope"))[0]
    assert rep.result["fit"]["apparent_spring_constant_N_per_m"] == got[0].result["fit"][
        "apparent_spring_constant_N_per_m"]


def _same_curves(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert set(x.raw) == set(y.raw)
        for k in x.raw:
            assert np.array_equal(x.raw[k], y.raw[k]), k
        fields = lambda m: {f.name: getattr(m, f.name) for f in dataclasses.fields(m)}
        mx, my = fields(x.metadata), fields(y.metadata)
        ix, iy = dict(mx.pop("instrument")), dict(my.pop("instrument"))
        assert mx == my
        # afmformats' lazy metadata values are distinct objects per read (repr with an address)
        strip = lambda d: {k: v for k, v in d.items() if "object at 0x" not in str(v)}
        assert strip(ix) == strip(iy)


def test_iter_file_curves_equals_read_curves_text(folder):
    cfg = _cfg(folder)
    p = folder / "curve0.csv"
    _same_curves(read_curves(p, None, cfg), list(iter_file_curves(p, None, cfg)))
    with pytest.raises(Exception) as e1:
        read_curves(folder / "broken.csv", None, cfg)
    with pytest.raises(type(e1.value)):
        list(iter_file_curves(folder / "broken.csv", None, cfg))


@pytest.mark.skipif(not REAL.is_dir(), reason="instrument example files absent")
def test_iter_file_curves_equals_read_curves_instrument_files():
    from pipeline.reading import supported_suffixes
    ov = {"spring_constant_N_per_m": 0.05, "sensitivity_m_per_V": 6e-8}
    seen_map = False
    for f in sorted(REAL.iterdir()):
        if f.suffix not in supported_suffixes() or f.suffix == ".md":
            continue
        ref = err = None
        for o in (None, ov):
            try:
                ref = read_curves(f, o)
                break
            except Exception as exc:
                err = exc
        if ref is None:  # unreadable either way: the same error from the stream
            with pytest.raises(type(err)):
                list(iter_file_curves(f, ov))
            continue
        _same_curves(ref, list(iter_file_curves(f, o)))
        seen_map |= len(ref) > 1
    assert seen_map  # a force map (several curves in one file) was among them


def test_synthetic_curves_match_the_simulator_and_the_reader(tmp_path):
    from pipeline.fitting.bench import noisy_variant, synthetic_force_map, write_curve_csv, _reader_config
    from pipeline.io_text import read_text
    from pipeline.simulate import SimulationParameters, simulate_curve
    p = SimulationParameters(n_approach=120, n_retract=120, tension_N_per_m=0.5e-3)
    sim = simulate_curve(p)
    for seed in (3, 4):
        direct = simulate_curve(dataclasses.replace(p, seed=seed))
        v = noisy_variant(sim, p, seed)
        for k in ("height_m", "deflection_V", "time_s"):
            assert np.array_equal(v[k], direct[k]), k
    c = next(synthetic_force_map(1, n_points=120))
    r = read_text(write_curve_csv(tmp_path / "c.csv", noisy_variant(sim, p, 0)), _reader_config(p))
    assert set(c.raw) == set(r.raw)
    for k in c.raw:
        np.testing.assert_allclose(c.raw[k], r.raw[k], rtol=1e-8, atol=1e-12, err_msg=k)
    for k in ("spring_constant_N_per_m", "sensitivity_m_per_V", "pore_radius_m", "tip_radius_m"):
        assert getattr(c.metadata, k) == getattr(r.metadata, k)


def _peak(n):
    """(peak, retained after a collection) of traced allocations while streaming n synthetic curves."""
    from pipeline.fitting.bench import synthetic_force_map
    gen = synthetic_force_map(n, n_points=100)  # the noise-free simulations are made before tracing
    first = next(gen)
    gc.collect()
    tracemalloc.start()
    count = [0]

    def sink(rep):
        count[0] += 1
        json.dumps(rep.to_dict(), default=str)

    def curves():
        yield first
        yield from gen

    s = stream_curves(curves(), sink, ProcessOptions(contact_method="threshold"), FitSpec("slope"))
    _, peak = tracemalloc.get_traced_memory()
    gc.collect()
    retained, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert count[0] == s.n_reports == n
    assert s.by_status.get("ok", 0) == n
    return peak, retained


@pytest.mark.slow  # 1120 curves under tracemalloc: about a minute on this machine
def test_memory_does_not_grow_with_the_number_of_curves():
    _peak(20)  # warm-up: imports, caches
    (p_small, r_small), (p_large, r_large) = _peak(100), _peak(1000)
    # 10x the curves: the peak of traced allocations stays within 25 % (+ 256 kB of slack), and
    # what is left after a collection does not grow; holding the curves (~10 kB of arrays each)
    # would add ~10 MB
    assert p_large < 1.25 * p_small + 256e3, (p_small, p_large)
    assert r_large < r_small + 256e3, (r_small, r_large)


def test_iter_file_curves_raises_the_errors_of_read_curves(tmp_path):
    """A damaged instrument file and (where present) files lacking calibration: the streaming reader
    raises what read_curves raises, with the same message."""
    bad = tmp_path / "damaged.jpk-force"
    bad.write_bytes(b"not a zip archive")
    from pipeline.reading import supported_suffixes
    real = sorted(f for f in REAL.iterdir() if f.suffix in supported_suffixes()) if REAL.is_dir() else []
    files = [bad] + real
    compared = 0
    for f in files:
        try:
            read_curves(f, None)
            continue
        except Exception as exc:
            err = exc
        with pytest.raises(type(err)) as e2:
            list(iter_file_curves(f, None))
        assert str(e2.value) == str(err), f
        compared += 1
    assert compared >= 1
