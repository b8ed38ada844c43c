"""Real instrument files from ../shared/data/afm (afmformats test data, see its README).

Skipped when the folder is absent; NANODRUM_AFM_DATA overrides the location.
Every file is loaded once per module (module-scoped fixtures).
"""

import os
from pathlib import Path

import numpy as np
import pytest

from pipeline.calibration import calibrate
from pipeline.contact import CONTACT_METHODS, contact_point
from pipeline.errors import MissingMetadataError
from pipeline.io_afm import read_afm
from pipeline.process import ProcessOptions, process_curve
from pipeline.segments import segment_mask

pytestmark = pytest.mark.realdata

DATA = Path(os.environ.get("NANODRUM_AFM_DATA")
            or Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "afm").resolve()

NTMDT = "fmt-ntmdt-txt-fd_2015_01_17_gel4-0,1_mQ_adh_6B_Curve_DFL_Height_51.txt"
WS_VOLT = "fmt-afm-workshop-fd_single_2018-08-01_13.06.09.csv"
NO_K = "fmt-jpk-fd_single-modified_2023.jpk-force"
CALIB = "fmt-jpk-cl_calibration_force-save-2015.02.04-11.25.21.294.jpk-force"
SPOT3 = "fmt-jpk-fd_spot3-0192.jpk-force"
QI = "fmt-jpk-fd_2020.02.07-16.29.05.036.jpk-qi-data"

# file -> (number of curves, (approach, retract) points of curve 0 or total points, k N/m or None)
FILES = {
    SPOT3: (1, (2000, 2000), 0.0435),
    "fmt-jpk-fd_flipsign_2015.05.22-15.31.49.352.jpk-force": (1, (10000, 4000), 0.0187),
    "force-save-example.jpk-force": (1, (6000, 2400), None),
    "fmt-jpk-fd_map2x2_extracted.jpk-force-map": (4, (12030, 12030), None),
    QI: (4, (300, 300), None),
    "fmt-igor-fd_SiN_FD_plot.ibw": (1, 2016, None),
    "fmt-igor-fd_U3_3_p10004.ibw": (1, 10097, 0.3145),
    "fmt-afm-workshop-fd_single_2020-02-14_13.41.25.csv": (1, (1015, 1015), None),
    WS_VOLT: (1, None, None),
    NTMDT: (1, None, None),
    "fmt-tab-fd_version_0.13.3.tab": (1, (3146, 882), None),
    "fmt-hdf5-fd_version_0.13.3.h5": (1, (5396, 2400), None),
    NO_K: (1, None, None),
    CALIB: (1, None, None),
}
# values a user would supply for the files that lack them (README: 61 nm/V, 0.055 N/m)
OVERRIDES = {
    NTMDT: {"sensitivity_m_per_V": 61e-9, "spring_constant_N_per_m": 0.055},
    WS_VOLT: {"sensitivity_m_per_V": 61e-9, "spring_constant_N_per_m": 0.055},
    NO_K: {"spring_constant_N_per_m": 0.05},
    CALIB: {"spring_constant_N_per_m": 0.05, "sensitivity_m_per_V": 60e-9},
}
# README: adhesion of the retraction (N)
ADHESION = {SPOT3: 0.5e-9, "fmt-jpk-fd_flipsign_2015.05.22-15.31.49.352.jpk-force": 0.9e-9,
            "force-save-example.jpk-force": 0.35e-9}
# curves with a weak or no contact: the QI curves rise by only a few sigma in their
# last few points (1 and 3 stay below 5 sigma), the modified file has none
WEAK_CONTACT = {(QI, 0), (QI, 1), (QI, 2), (QI, 3), (NO_K, 0)}
# AFM Workshop force export: the baseline oscillates by ~1 sigma over hundreds of nm
# (not white noise) and the onset is gradual, so the piecewise fit places the
# contact up to ~0.2 um early and the gradient method up to ~0.8 um late
WAVY_BASELINE = {("fmt-afm-workshop-fd_single_2020-02-14_13.41.25.csv", 0)}


def _path(name):
    return DATA / name


@pytest.fixture(scope="module")
def data_dir():
    if not DATA.is_dir():
        pytest.skip(f"real AFM data folder not found: {DATA}")
    missing = [n for n in FILES if not _path(n).is_file()]
    if missing:
        pytest.skip(f"real AFM files missing in {DATA}: {missing}")
    return DATA


@pytest.fixture(scope="module")
def loaded(data_dir):
    return {name: read_afm(_path(name), OVERRIDES.get(name)) for name in FILES}


@pytest.fixture(scope="module")
def processed(loaded):
    return {(name, c.metadata.curve_index): process_curve(c, ProcessOptions(overrides=OVERRIDES.get(name, {})))
            for name, curves in loaded.items() for c in curves}


@pytest.mark.parametrize("name", list(FILES))
def test_each_file_loads(loaded, name):
    n_curves, points, k = FILES[name]
    curves = loaded[name]
    assert len(curves) == n_curves
    c = curves[0]
    if isinstance(points, tuple):
        seg = c.raw["segment_file"]
        assert (np.count_nonzero(seg == 0), np.count_nonzero(seg == 1)) == points
    elif isinstance(points, int):
        assert c.n_points == points
    if k is not None:
        assert c.metadata.spring_constant_N_per_m == pytest.approx(k, rel=2e-3)
    for cur in curves:
        assert np.all(np.isfinite(cur.raw["height_m"])) and np.all(np.isfinite(cur.raw["force_N"]))
        assert not cur.raw["force_N"].flags.writeable


@pytest.mark.parametrize("name", [n for n in FILES if n not in OVERRIDES])
def test_calibration_matches_file_and_afmformats(loaded, name):
    import afmformats

    ref = afmformats.load_data(_path(name))
    for c, fd in zip(loaded[name], ref):
        md = fd.metadata
        assert c.metadata.spring_constant_N_per_m == md.get("spring constant")
        assert c.metadata.sensitivity_m_per_V == md.get("sensitivity")
        cal, rec = calibrate(c)
        np.testing.assert_array_equal(cal["force_N"], np.asarray(fd["force"], dtype=float))
        k, s = md.get("spring constant"), md.get("sensitivity")
        if k is not None and s is not None:
            np.testing.assert_allclose(cal["deflection_V"] * s * k, cal["force_N"], rtol=1e-12)
            np.testing.assert_allclose(cal["deflection_m"] * k, cal["force_N"], rtol=1e-12)


def test_override_rescaling_matches_afmformats_raw_recalibration(loaded):
    """Our rescaling of the file's force by k'/k and s'/s equals afmformats' own
    re-calibration of the JPK raw data with the new values."""
    import afmformats

    c = loaded[SPOT3][0]
    new = {"spring_constant_N_per_m": 0.0600, "sensitivity_m_per_V": 8.0e-8}
    ours, rec = calibrate(c, new)
    ref = afmformats.load_data(_path(SPOT3), meta_override={"spring constant": 0.06, "sensitivity": 8e-8})[0]
    np.testing.assert_allclose(ours["force_N"], ref["force"], rtol=1e-9, atol=1e-21)
    assert rec.sources["spring_constant_N_per_m"] == "override"


def test_workshop_volt_file_calibration_against_raw_columns(loaded):
    """force = T-B(V) * sensitivity * k, checked against the CSV read independently."""
    c = loaded[WS_VOLT][0]
    lines = _path(WS_VOLT).read_text().splitlines()
    i = next(j for j, ln in enumerate(lines) if ln.startswith("Extend Z-Sense"))
    raw = np.loadtxt(lines[i + 1:], delimiter=",")
    ov = OVERRIDES[WS_VOLT]
    expected = np.concatenate([raw[:, 1], raw[:, 3]]) * ov["sensitivity_m_per_V"] * ov["spring_constant_N_per_m"]
    cal, _ = calibrate(c, ov)
    np.testing.assert_allclose(cal["force_N"], expected, rtol=1e-12)
    np.testing.assert_allclose(cal["deflection_V"], np.concatenate([raw[:, 1], raw[:, 3]]), rtol=1e-12)


def test_ntmdt_sensitivity_per_exported_unit(loaded):
    c = loaded[NTMDT][0]
    raw = np.loadtxt([ln.replace(",", ".") for ln in _path(NTMDT).read_text().splitlines()])
    cal, _ = calibrate(c, OVERRIDES[NTMDT])
    defl = np.round(cal["deflection_V"], 4)
    assert set(defl[c.raw["segment_file"] == 0]) <= set(np.round(raw[:, 1], 4))
    assert c.metadata.sensitivity_m_per_V == pytest.approx(61e-9)


@pytest.mark.parametrize("name, keys", [(NO_K, ["spring_constant_N_per_m"]),
                                        (CALIB, ["spring_constant_N_per_m", "sensitivity_m_per_V"]),
                                        (WS_VOLT, ["sensitivity_m_per_V", "spring_constant_N_per_m"]),
                                        (NTMDT, ["sensitivity_m_per_V", "spring_constant_N_per_m"])])
def test_missing_calibration_is_a_clear_error(data_dir, loaded, name, keys):
    with pytest.raises(MissingMetadataError) as ei:
        read_afm(_path(name))
    err = ei.value
    assert sorted(err.keys) == sorted(keys) and err.key == keys[0] or err.key in keys
    assert str(_path(name)) in str(err)
    for key in keys:
        assert key in str(err)
    # with the values supplied it loads and calibrates (the fixture did exactly that)
    c = loaded[name][0]
    for key in keys:
        assert c.metadata.provenance[key] == "override"
    cal, _ = calibrate(c, OVERRIDES[name])
    assert np.all(np.isfinite(cal["force_N"]))


@pytest.mark.parametrize("name", list(FILES))
def test_baseline_flat_before_contact(processed, name):
    for (n, idx), pc in processed.items():
        if n != name:
            continue
        b = pc.baseline
        cc = pc.curve
        app = segment_mask(cc, "approach")
        h, f = cc["height_m"][app], cc["force_corrected_N"][app]
        far = (h >= b.region_m[0]) & (h <= b.region_m[1])
        npts = np.count_nonzero(far)
        slope, off = np.polyfit(h[far] - h[far].mean(), f[far], 1)
        # residual offset and tilt within 3 standard errors of white noise of the baseline's level
        assert abs(off) < 3 * b.noise_N / np.sqrt(npts), (idx, off, b.noise_N)
        assert abs(slope) * np.ptp(h[far]) < 3 * b.noise_N * np.sqrt(12 / npts), (idx, slope)
        assert b.noise_N > 0


@pytest.mark.parametrize("method", CONTACT_METHODS)
def test_contact_where_force_starts_to_rise(processed, method):
    n_contact = 0
    for (name, idx), pc in processed.items():
        cc, b = pc.curve, pc.baseline
        app = segment_mask(cc, "approach")
        h, f = cc["height_m"][app], cc["force_corrected_N"][app]
        r = contact_point(h, f, b.noise_N, method)
        if (name, idx) in WEAK_CONTACT and r.status == "no_contact":
            continue
        assert r.status == "contact", (name, idx, r.message)
        n_contact += 1
        hc, u = r.height_m, r.uncertainty_m
        if (name, idx) in WAVY_BASELINE:
            # the baseline says its region is structured (Durbin-Watson 0.02) and the force rises smoothly over
            # ~3 um without a sharp onset, so a point "clearly in contact" by a multiple of the noise moves with the
            # noise estimate (9 nN from the region's short far end, 17 nN from a longer one); weaker check: the
            # contact lies in the baseline-to-contact transition, below the region and before the force has
            # reached half its maximum
            assert b.status == "warning" and "structure" in b.message, (name, b.status, b.message)
            half = h[np.argmax(f > 0.5 * np.max(f))]
            assert half < hc < b.region_m[0] + 0.5e-6, (name, method, hc, half)
            continue
        band = 0.05 * np.ptp(h)
        beyond = f[(h > hc + u) & (h < hc + u + band)]
        top = hc - u if np.count_nonzero(h < hc - u) >= 3 else hc  # contact at the very end (QI)
        inside = f[(h < top) & (h > top - band)]
        # the force rises across the contact ...
        rise = 1.0 if (name, idx) in WEAK_CONTACT else 3.0
        assert np.median(inside) > np.median(beyond) + rise * b.noise_N, (name, idx)
        # ... and has not risen before it
        assert np.mean(f[h > hc + u] > 5 * b.noise_N) < 0.1, (name, idx)
    assert n_contact >= 14


@pytest.mark.parametrize("name", list(ADHESION))
def test_adhesion_peak_sign_and_magnitude(processed, name):
    ev = processed[(name, 0)].events
    assert ev.pull_off_force_N is not None and ev.pull_off_force_N < 0  # attractive
    assert abs(ev.pull_off_force_N) == pytest.approx(ADHESION[name], rel=0.2)
    assert ev.adhesion_work_J > 0
    assert ev.distance_column == "separation_m"


def test_no_contact_curves_have_explicit_status(processed):
    pc = processed[(NO_K, 0)]
    assert pc.contact.status in ("contact", "no_contact")
    if pc.contact.status == "no_contact":
        assert pc.contact.height_m is None and pc.contact.message


def test_batch_over_the_real_folder(data_dir):
    import hashlib

    from pipeline.batch import run_batch

    def digest():
        return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(data_dir.iterdir())}

    before = digest()
    reports = run_batch(data_dir)
    by_file = {}
    for r in reports:
        by_file.setdefault(Path(r.source_path).name, []).append(r)
    # files without calibration are recorded with the missing key; the rest go on
    for name in OVERRIDES:
        (r,) = by_file[name]
        assert r.status == "error" and r.error_type == "MissingMetadataError" and "spring_constant_N_per_m" in r.message
    lic = by_file["LICENSE-afmformats-MIT.txt"][0]
    assert lic.status == "error" and lic.error_type == "ReadError"
    assert len(by_file["fmt-jpk-fd_map2x2_extracted.jpk-force-map"]) == 4  # one record per map curve
    for name in set(FILES) - set(OVERRIDES):
        for r in by_file[name]:
            assert r.status in ("ok", "no_contact"), (name, r.message)
    assert digest() == before  # inputs untouched


@pytest.mark.parametrize("name", ["fmt-igor-fd_SiN_FD_plot.ibw", "fmt-igor-fd_U3_3_p10004.ibw"])
def test_single_segment_files_split_at_turning_point(processed, name):
    seg = processed[(name, 0)].segmentation
    assert seg.method == "turning_point"
    n = sum(seg.counts.values())
    assert seg.counts["approach"] > 0.4 * n and seg.counts["retract"] > 0.4 * n
    assert seg.ranges["approach"][1] <= seg.ranges["retract"][0]


def test_file_segments_used_for_jpk(processed):
    seg = processed[(SPOT3, 0)].segmentation
    assert seg.method == "file" and seg.counts == {"approach": 2000, "dwell": 0, "retract": 2000}
