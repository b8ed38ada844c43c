# Subnormal inputs (< 2.2e-308) are excluded: they cannot round-trip through a multiplication.
import math

import pytest
from hypothesis import given, strategies as st

from nanodrum.errors import InputError, NanodrumError
from nanodrum.scaling import Scales, kappa_from_kT, kappa_to_kT, BOLTZMANN_J_PER_K

pos = st.floats(min_value=1e-30, max_value=1e30, allow_nan=False, allow_infinity=False)
R = st.floats(min_value=1e-10, max_value=1e-6)
K = st.floats(min_value=1e-21, max_value=1e-17)


# σ = 0 or from 1e-30 N/m: far below ~1e-300 N/m the scaled σ R²/κ (×1e-23…1e-3 here) is a subnormal float and
# loses digits (hypothesis found σ = 2.2e-308: relative error 4e-14), a floating-point limit, not the conversion's
@given(R, K, st.one_of(st.just(0.0), st.floats(min_value=1e-30, max_value=1.0)))
def test_tension_round_trip(r, k, sigma_si):
    s = Scales(r, k)
    assert s.tension_N_per_m(s.sigma(sigma_si)) == pytest.approx(sigma_si, rel=1e-14, abs=0)


@given(R, K, st.floats(min_value=-1e-6, max_value=1e-6, allow_subnormal=False))
def test_force_and_length_round_trip(r, k, x):
    s = Scales(r, k)
    assert s.force_N(s.f(x)) == pytest.approx(x, rel=1e-14, abs=0)
    assert s.length_m(s.length(x)) == pytest.approx(x, rel=1e-14, abs=0)
    assert s.energy_J(s.energy(x)) == pytest.approx(x, rel=1e-14, abs=0)
    assert s.spring_constant_N_per_m(s.spring_constant(x)) == pytest.approx(x, rel=1e-14, abs=0)


@given(R, K, st.floats(min_value=0, max_value=0.1, allow_subnormal=False))
def test_adhesion_round_trip(r, k, w):
    s = Scales(r, k)
    assert s.adhesion_J_per_m2(s.w(w)) == pytest.approx(w, rel=1e-14, abs=0)


def test_paper_definitions():
    # sigma~ = sigma R^2/kappa, w~ = 2 w R^2/kappa, f~ = F R/(pi kappa)
    s = Scales(20e-9, 1e-19)
    assert s.sigma(1.1e-3) == pytest.approx(1.1e-3 * 400e-18 / 1e-19)
    assert s.w(1e-3) == pytest.approx(2 * 1e-3 * 400e-18 / 1e-19)
    assert s.f(1e-9) == pytest.approx(1e-9 * 20e-9 / (math.pi * 1e-19))
    # the paper: R_tip = 10 nm, kappa = 20 kT -> K = K~ x 2.6 mN/m
    s10 = Scales(10e-9, kappa_from_kT(20.0, 298.0))
    assert s10.spring_constant_N_per_m(1.0) == pytest.approx(2.6e-3, rel=0.02)


@given(st.floats(min_value=0.1, max_value=1000), st.floats(min_value=1, max_value=1000))
def test_kT_round_trip(kt, T):
    assert kappa_to_kT(kappa_from_kT(kt, T), T) == pytest.approx(kt, rel=1e-14)


def test_energy_units():
    s = Scales(10e-9, 1e-19)
    assert s.energy_to_kappa(1.0) == pytest.approx(math.pi)
    assert s.energy_to_kT(1.0, 300.0) == pytest.approx(math.pi * 1e-19 / (BOLTZMANN_J_PER_K * 300.0))


@pytest.mark.parametrize("args, name", [((-1e-9, 1e-19), "tip_radius_m"), ((1e-9, 0.0), "bending_rigidity_J"),
                                        ((float("nan"), 1e-19), "tip_radius_m")])
def test_bad_scales_name_the_argument(args, name):
    with pytest.raises(InputError, match=name):
        Scales(*args)


def test_errors_are_exceptions_not_base_exceptions():
    assert issubclass(NanodrumError, Exception)
    assert issubclass(InputError, ValueError)
    with pytest.raises(InputError, match="tension_N_per_m"):
        Scales(1e-8, 1e-19).sigma(-1.0)
