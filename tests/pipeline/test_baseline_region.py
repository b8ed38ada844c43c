"""The baseline region chosen from the data (pipeline.baseline, steps 1 and 3-4 of its module doc).

Known answers: a region that ends above the true contact even where the detectable contact (rough contact)
lies well below it; a pure line + noise keeps (nearly) the whole approach; a curve mostly in contact keeps its
preliminary line off the contact; the structure statistics are N(0, 1) under white noise and find a known
curvature; the line's stated stderr at the contact matches the scatter of its error over noise realisations;
real instrument files get a baseline with a status.
"""

import os
from pathlib import Path

import numpy as np
import pytest

from pipeline.baseline import correct_baseline, region_structure
from pipeline.calibration import calibrate
from pipeline.curve import Curve, CurveMetadata
from pipeline.segments import segment
from synthcurves import K, SENS, make_curve


def _prep(curve, **kw):
    c, _ = calibrate(curve)
    c, _ = segment(c)
    return correct_baseline(c, **kw)


def _onset_curve(seed, n=500, span=177e-9, free=100e-9, slope=1.4e-3, noise=9e-12, hertz=None, k=0.02,
                 sens=50e-9):
    """Approach + retraction: flat (plus a raw line) for ``free`` from the top, then a gentle onset
    (``slope`` N/m, or ``hertz * d**1.5``): the geometry of benchmarks/adhesion_choice.py's bias part."""
    rng = np.random.default_rng(seed)
    ha = np.linspace(span, 0.0, n)
    h = np.concatenate([ha, ha[::-1]])
    hc = span - free
    d = np.clip(hc - h, 0, None)
    f = (hertz * d ** 1.5) if hertz is not None else slope * d
    line = 2e-10 - 3e-4 * h
    raw = {"height_m": h, "deflection_V": (f + line + rng.normal(0, noise, h.size)) / (k * sens),
           "segment_file": np.repeat([0, 1], n), "time_s": np.arange(h.size) * 1e-3}
    md = CurveMetadata(source_path="synthetic", spring_constant_N_per_m=k, sensitivity_m_per_V=sens,
                       format="synthetic")
    return Curve(raw=raw, metadata=md), hc, (lambda x: 2e-10 - 3e-4 * np.asarray(x))


@pytest.mark.parametrize("shape", ["linear", "hertz"])
def test_region_ends_above_a_gentle_contact(shape):
    """The rough contact (where the force becomes detectable) lies nanometres inside the contact; a region
    ending there, or at a small fixed margin above it, runs into the contact; the data's region does not."""
    kw = {"hertz": 0.5e-12 / 1e-9 ** 1.5} if shape == "hertz" else {}   # 0.5 pN/nm^1.5
    into_fixed = 0
    for seed in range(8):
        c, hc, _ = _onset_curve(seed, **kw)
        _, rec = _prep(c)
        _, rec0 = _prep(c, margin_fraction=0.0)
        assert rec.rough_contact_height_m < hc            # the detection is inside the contact ...
        assert rec.region_m[0] > hc, (seed, rec.region_m[0] - hc, rec.message)   # ... the region is not
        assert rec.region_method == "data" and rec.status == "ok", rec.message
        assert rec.region_choice["end"]["contact_side"]["rising"]
        into_fixed += rec0.region_m[0] < hc
        # still most of the free part: the region ends less than 60 nm above the contact (free part 100 nm)
        assert rec.region_m[0] - hc < 60e-9
    assert into_fixed == 8   # a region at the rough contact would include the contact in every seed


def test_pure_line_keeps_nearly_the_whole_region():
    """No contact: the whole approach, unless the last points' noise fakes a rough contact — then its contact
    side does not rise, which is a warning with the fixed 5 % margin (never a silent choice)."""
    kept = []
    for seed in range(10):
        c, _ = make_curve(contact=False, seed=100 + seed)
        _, rec = _prep(c)
        if rec.rough_contact_height_m is None:
            assert rec.n_points == 1000 and rec.status == "ok", rec.message
        else:
            assert rec.status == "warning" and "does not grow" in rec.message, rec.message
        kept.append(rec.n_points)
    assert min(kept) >= 850 and np.median(kept) == 1000, kept


def test_mostly_in_contact_keeps_the_preliminary_line_off_it():
    """Contact after 12 % of the approach: the farthest 30 % (the old preliminary region) contains 18 % of
    contact; the grown preliminary region stops before it and the noise is the baseline's."""
    for seed in range(4):
        c, truth = make_curve(h_c=0.88e-6, slope=0.02, noise=5e-12, seed=seed)
        _, rec = _prep(c)
        pre = rec.region_choice["preliminary"]
        assert pre["stopped"] and pre["region_m"][0] > truth["h_c"], pre
        assert rec.region_m[0] > truth["h_c"]
        assert rec.noise_N == pytest.approx(5e-12, rel=0.25)
        assert rec.status == "ok", rec.message


def test_snap_on_plateau_over_most_of_the_approach():
    """The large-pore adhesive case of benchmarks/adhesive_fit_speed.py in miniature: free for the top 13 % of
    the approach, then a snap-on to an attractive plateau (-220 pN, slowly deepening) and a repulsive end.  The
    farthest 30 % (the old fixed preliminary region) straddles the jump; the grown one stops above it, and the
    region ends above the jump with the baseline's noise (the old baseline: 61 pN against 9 pN thermal)."""
    n, top, h_jump, noise = 1000, 1150e-9, 1004e-9, 9e-12
    for seed in range(3):
        rng = np.random.default_rng(seed)
        ha = np.linspace(top, 0.0, n)
        h = np.concatenate([ha, ha[::-1]])
        f = np.where(h < h_jump, -220e-12 - 0.2e-3 * (h_jump - h), 0.0) + np.where(h < 60e-9, 0.02 * (60e-9 - h), 0)
        raw = {"height_m": h, "deflection_V": (f + 1e-10 + 2e-4 * h + rng.normal(0, noise, h.size)) / (0.02 * 50e-9),
               "segment_file": np.repeat([0, 1], n), "time_s": np.arange(h.size) * 1e-3}
        md = CurveMetadata(source_path="synthetic", spring_constant_N_per_m=0.02, sensitivity_m_per_V=50e-9,
                           format="synthetic")
        _, rec = _prep(Curve(raw=raw, metadata=md))
        assert rec.region_choice["preliminary"]["stopped"]
        assert rec.region_choice["preliminary"]["region_m"][0] > h_jump
        # at or above the jump, within the rough contact's moving-average window (10 points of 1.15 nm)
        assert h_jump <= rec.rough_contact_height_m < h_jump + 12e-9
        assert rec.region_m[0] > h_jump and rec.region_choice["end"]["contact_side"]["jump"]
        assert rec.noise_N == pytest.approx(noise, rel=0.25)
        assert rec.slope_N_per_m == pytest.approx(2e-4, abs=5 * rec.slope_stderr_N_per_m)
        assert rec.status == "ok", rec.message


def test_structure_statistics_are_standard_normal_under_white_noise_and_find_curvature():
    rng = np.random.default_rng(3)
    x = np.linspace(0.0, 1.0, 300)
    zq, ze = [], []
    for _ in range(300):
        r = rng.normal(0, 1.0, x.size)
        s = region_structure(x, r, np.ones_like(x), 1.0)
        zq.append(s["quadratic_z"])
        ze.append(s["near_end_z"])
        assert 1.5 < s["durbin_watson"] < 2.5
    for z in (zq, ze):
        assert abs(np.mean(z)) < 0.2 and np.std(z) == pytest.approx(1.0, abs=0.15)
    # a known curvature on white noise: r = c t^2 + e with t = (x - mean)/ptp; E z = c / se(c), se from the
    # 1, t, t^2 design and the noise (the smooth term is removed before the autocorrelation is estimated)
    t = (x - x.mean()) / np.ptp(x)
    A = np.column_stack([np.ones_like(t), t, t ** 2])
    se = np.sqrt(np.linalg.inv(A.T @ A)[2, 2])
    c = 8.0 * se   # 8 standard errors
    zc = [region_structure(x, c * t ** 2 + rng.normal(0, 1.0, x.size), np.ones_like(x), 1.0)["quadratic_z"]
          for _ in range(100)]
    assert np.mean(zc) == pytest.approx(8.0, abs=0.4) and np.std(zc) == pytest.approx(1.0, abs=0.25)


def test_no_region_passes_on_a_wavy_baseline_is_a_warning():
    c, _ = make_curve(contact=False, seed=9)
    h = c.raw["height_m"]
    v = c.raw["deflection_V"] + 4 * 5e-12 * np.sin(2 * np.pi * h / 0.6e-6) / (K * SENS)
    _, rec = _prep(Curve(raw={**c.raw, "deflection_V": v}, metadata=c.metadata))
    assert rec.status == "warning"
    assert "structure" in rec.message and not rec.region_choice["structure_tests"][-1]["passed"]
    assert rec.n_points == 1000   # the unshrunk region is used, and said so


def test_line_stderr_at_the_contact_matches_its_scatter():
    """Over noise realisations of the gentle-onset curve, the fitted line's error at the true contact has the
    scatter its stated stderr claims (the default region; the old fixed 5 % margin understated it)."""
    errs, ses = [], []
    for seed in range(120):
        c, hc, line = _onset_curve(1000 + seed)
        _, rec = _prep(c)
        errs.append(float(rec.line(hc) - line(hc)))
        ses.append(float(rec.line_stderr(hc)))
    errs, ses = np.array(errs), np.array(ses)
    ratio = np.std(errs, ddof=1) / np.sqrt(np.mean(ses ** 2))
    assert ratio == pytest.approx(1.0, abs=0.15), ratio
    assert abs(np.mean(errs)) < 3 * np.std(errs, ddof=1) / np.sqrt(errs.size)


DATA = Path(os.environ.get("NANODRUM_AFM_DATA")
            or Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "afm").resolve()
REAL = ["fmt-jpk-fd_spot3-0192.jpk-force", "fmt-jpk-fd_flipsign_2015.05.22-15.31.49.352.jpk-force",
        "fmt-afm-workshop-fd_single_2020-02-14_13.41.25.csv"]


@pytest.mark.realdata
@pytest.mark.parametrize("name", REAL)
def test_real_files_get_a_baseline_with_a_status(name):
    from pipeline.io_afm import read_afm
    from pipeline.process import process_curve
    path = DATA / name
    if not path.is_file():
        pytest.skip(f"real AFM file not found: {path}")
    curve = read_afm(path)[0]
    pc = process_curve(curve)
    b = pc.baseline
    assert b.status in ("ok", "warning") and b.message
    assert b.region_method == "data" and b.noise_N > 0
    assert np.isfinite(b.offset_stderr_N) and np.isfinite(b.slope_stderr_N_per_m)
    if b.rough_contact_height_m is not None:
        assert b.region_m[0] > b.rough_contact_height_m
    if b.status == "ok":
        fin = b.region_choice["final"]
        assert abs(fin["quadratic_z"]) <= 3 and abs(fin["near_end_z"]) <= 3
