"""Models (interpolation accuracy, domain), simulator (format, physics, errors, CLI)."""

import json
import math

import numpy as np
import pytest

from nanodrum.curve import force_indentation
from pipeline.fitting import models
from pipeline.fitting.models import ScaledTheory, force_theory_N, make_lmfit_model, max_indentation_m
from pipeline.io_text import read_text
from pipeline.simulate import (AdhesiveSimulationError, SimulationParameters, membrane_force_function, simulate_curve,
                               simulate_main, write_simulated)


@pytest.mark.parametrize("sigma,pore", [(4.4, 4.5), (0.01, 3.0), (400.0, 5.0)])
def test_linear_interpolant_matches_direct_linear_theory(sigma, pore):
    th = ScaledTheory(sigma, pore, "linear")
    h = np.geomspace(1e-3, 0.25 * pore**2, 4)
    ref = force_indentation(sigma, 0.0, pore, h, method="linear").f
    assert np.max(np.abs(th.force(h) / ref - 1)) < 1e-4


def test_nonlinear_interpolant_error_against_direct_collocation():
    # measured: 1e-4 .. 3e-3 relative over sigma~ 0..1e4 (see report); here the paper's case
    th = ScaledTheory(4.4, 4.5, "collocation", h_max=3.0, n_grid=12)
    h = np.array([0.37, 1.3, 2.6])  # off the grid nodes
    ref = force_indentation(4.4, 0.0, 4.5, h, method="collocation").f
    assert th.n_failed == 0
    assert np.max(np.abs(th.force(h) / ref - 1)) < 1e-3


def test_domain_before_contact_and_beyond_limit():
    R, Rp = 20e-9, 90e-9
    hmax = max_indentation_m(R, Rp)
    x = np.array([-5e-9, 0.0, 10e-9, hmax, 1.1 * hmax])
    f = force_theory_N(x, 1e-3, 1e-19, R, Rp, force_offset_N=2e-12)
    assert f[0] == f[1] == 2e-12
    assert f[2] > 2e-12
    assert np.isnan(f[3]) and np.isnan(f[4])


def test_cache_reuses_theory():
    models._CACHE.clear()
    a = models.theory_cache(1.0, 3.0, "linear")
    assert models.theory_cache(1.0, 3.0, "linear") is a


def test_lmfit_model_wrapper():
    m = make_lmfit_model("linear", 20e-9, 90e-9)
    x = np.linspace(-5e-9, 30e-9, 30)
    y = m.eval(x=x, tension=1.1, kappa=100.0, offset=0.0, f0=0.0)
    assert np.allclose(y, force_theory_N(x, 1.1e-3, 1e-19, 20e-9, 90e-9))


def test_simulated_file_reads_and_obeys_force_balance(tmp_path):
    p = SimulationParameters(seed=3)
    csv, js = write_simulated(tmp_path / "s.csv", p)
    side = json.loads(js.read_text())
    curve = read_text(csv, side["reader_config"])
    assert curve.n_points == p.n_approach + p.n_retract
    assert side["parameters"]["tension_N_per_m"] == p.tension_N_per_m
    sim = simulate_curve(p)
    t = sim["truth"]
    u = p.contact_height_m - sim["height_m"]
    # tip position = piezo + deflection; indentation = h_c - tip; k d = F(x)
    x = p.contact_height_m - (sim["height_m"] + t["deflection_m"])
    assert np.allclose(np.where(u > 0, x, 0.0), t["indentation_m"], atol=1e-13)
    assert np.allclose(p.spring_constant_N_per_m * t["deflection_m"], t["force_N"])
    assert math.isclose(t["deflection_noise_m"], math.sqrt(1.380649e-23 * 298.15 / p.spring_constant_N_per_m))
    # seeded: the same file twice
    csv2, _ = write_simulated(tmp_path / "s2.csv", p)
    assert csv.read_text().splitlines()[2:] == csv2.read_text().splitlines()[2:]


def test_adhesive_force_function_refused():
    """With adhesion the force is not a function of the indentation (jumps, hysteresis)."""
    with pytest.raises(AdhesiveSimulationError, match="not a function of the indentation"):
        membrane_force_function(SimulationParameters(adhesion_J_per_m2=1e-4))


def test_simulate_main(tmp_path, capsys):
    assert simulate_main(["--out", str(tmp_path / "c.csv"), "--seed", "2", "--tension-N-per-m", "0.002"]) == 0
    assert (tmp_path / "c.csv").exists() and (tmp_path / "c.json").exists()
    assert json.loads((tmp_path / "c.json").read_text())["parameters"]["tension_N_per_m"] == 0.002
    assert simulate_main(["--out", str(tmp_path / "d"), "--n", "2"]) == 0
    assert len(list((tmp_path / "d").glob("*.csv"))) == 2
    # an adhesive case the branch solver refuses (R_pore/λ ≈ 200 > nanodrum.origin.MAX_PORE_OVER_LAMBDA): exit 1
    # with the reason
    assert simulate_main(["--out", str(tmp_path / "e.csv"), "--adhesion-J-per-m2", "1e-4",
                          "--tension-N-per-m", "0.5"]) == 1
    assert "R_pore/lambda" in capsys.readouterr().out
    assert simulate_main(["--bogus"]) == 2
