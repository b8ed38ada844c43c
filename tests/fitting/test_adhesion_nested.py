"""adhesion: auto without a pull-off compares the w = 0 theory with the adhesive one by Δχ².

The w-free model contains the w = 0 one (w on its bound 0), so its χ² minimum cannot lie above the
w = 0 minimum.  On some w = 0 curves the w-free fit, started at w̃ = 1, ended in another valley (σ three
times too high and w compensating) with χ² several units *above* the w = 0 fit (30 of 120 seeds of
reports/adhesion_choice.md; this seed: Δχ² = −3.69).  The fit is now restarted from the w = 0 fit in
that case, and Δχ² is the likelihood ratio it is meant to be.
"""

import tempfile
from pathlib import Path

from pipeline.fitting.adhesive import NESTED_CHI2_TOL, adhesive_data_from_processed, fit_adhesive_joint
from pipeline.simulate import SimulationParameters, process_simulated, write_simulated

KT20 = 20 * 1.380649e-23 * 298.15
GEOMETRY = dict(tip_radius_m=20e-9, pore_radius_m=60e-9, bending_rigidity_J=KT20, tension_N_per_m=0.2e-3,
                spring_constant_N_per_m=0.02, approach_distance_m=100e-9, max_indentation_m=80e-9,
                max_force_N=150e-12, n_approach=500, n_retract=500)


def test_the_w_free_fit_never_ends_above_the_w0_fit_it_contains():
    p = SimulationParameters(seed=69, adhesion_J_per_m2=1e-9, **GEOMETRY)   # no adhesion to speak of
    with tempfile.TemporaryDirectory() as d:
        csv, _ = write_simulated(Path(d) / "s69.csv", p)
        pc, _ = process_simulated(csv)
        data = adhesive_data_from_processed(pc)
    rec = fit_adhesive_joint([data], bending_rigidity_J=KT20, tension_N_per_m=0.26e-3, adhesion="auto")
    ms = rec.model_selection
    tried = {t["theory"]: t for t in ms["tried"]}
    flat = tried["w = 0"]
    assert ms["likelihood_ratio"] > -NESTED_CHI2_TOL, ms["tried"]
    assert not ms["include"] and rec.adhesion_J_per_m2 == 0.0
    # the first w-free fit ended above the w = 0 minimum; the restart from it found the nested minimum
    assert tried["w free"]["chisqr"] > flat["chisqr"] + 1.0
    again = tried["w free, restarted from the w = 0 fit"]
    assert again["kept"] and not tried["w free"]["kept"]
    assert abs(again["chisqr"] - flat["chisqr"]) < 0.1
    assert abs(rec.tension_N_per_m / 0.2e-3 - 1) < 3 * rec.tension_N_per_m_stderr / 0.2e-3
