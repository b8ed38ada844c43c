"""Contact point: three methods recover a known contact within their uncertainty."""

import numpy as np
import pytest

from pipeline.contact import CONTACT_METHODS, contact_point, find_contact
from pipeline.errors import CurveDataError
from pipeline.segments import segment_mask
from synthcurves import make_curve

SEEDS = range(6)


def _approach(prep, **kw):
    c, truth = make_curve(**kw)
    cc, rec = prep(c)
    app = segment_mask(cc, "approach")
    return cc, rec, cc["height_m"][app], cc["force_corrected_N"][app], truth


@pytest.mark.parametrize("method", CONTACT_METHODS)
@pytest.mark.parametrize("seed", SEEDS)
def test_linear_contact_within_uncertainty(prep, method, seed):
    _, rec, h, f, truth = _approach(prep, seed=seed)
    r = contact_point(h, f, rec.noise_N, method)
    assert r.status == "contact", r.message
    assert 0 < r.uncertainty_m < 10e-9  # a useful statement: below 10 nm (step 1 nm)
    assert abs(r.height_m - truth["h_c"]) <= r.uncertainty_m


@pytest.mark.parametrize("method", CONTACT_METHODS)
@pytest.mark.parametrize("seed", SEEDS)
def test_noisy_and_hertzian_contact(prep, method, seed):
    """Noisier linear contact and a Hertzian onset F ~ d^1.5: threshold and gradient
    stay within their uncertainty; the chi-square profile interval (about 2 sigma) of
    the piecewise fit is optimistic there, so it is allowed 3 times its uncertainty."""
    factor = 3.0 if method == "piecewise" else 1.0
    for kw in (dict(noise=20e-12), dict(hertz=40.0)):
        _, rec, h, f, truth = _approach(prep, seed=seed, **kw)
        r = contact_point(h, f, rec.noise_N, method)
        assert r.status == "contact", r.message
        assert abs(r.height_m - truth["h_c"]) <= factor * r.uncertainty_m, (kw, r)


@pytest.mark.parametrize("method", CONTACT_METHODS)
def test_no_contact_is_reported(prep, method):
    _, rec, h, f, _ = _approach(prep, contact=False, seed=7)
    r = contact_point(h, f, rec.noise_N, method)
    assert r.status == "no_contact"
    assert r.height_m is None and r.uncertainty_m is None and not r.ok
    assert "not above" in r.message


def test_stage_records_index_and_history(prep):
    c, truth = make_curve(seed=8)
    cc, rec = prep(c)
    out, res = find_contact(cc, rec.noise_N, method="threshold")
    assert res.ok and out.history[-1]["stage"] == "contact"
    assert abs(out["height_m"][res.index] - res.height_m) <= 1.1e-9
    with pytest.raises(CurveDataError):
        find_contact(c, 1e-12)  # not baseline-corrected
    with pytest.raises(CurveDataError):
        contact_point(np.zeros(20), np.zeros(20), 1e-12, method="middle-index")


def test_contact_in_distance_units_independent_of_sampling(prep):
    """Same physical curve sampled with 500 and 2000 points: same contact height."""
    res = []
    for n in (500, 2000):
        _, rec, h, f, truth = _approach(prep, n=n, seed=9)
        res.append(contact_point(h, f, rec.noise_N, "piecewise"))
    assert abs(res[0].height_m - res[1].height_m) <= res[0].uncertainty_m + res[1].uncertainty_m
