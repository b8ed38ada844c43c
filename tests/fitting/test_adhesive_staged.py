"""The staged adhesive fit (dt=None): the fit at COARSE_DT, its solver error carried to the parameters by the fit's
Jacobian (solver_shift), a polish at FIT_DT only when that shift exceeds SOLVER_SHIFT_MAX stderr."""

import dataclasses

import numpy as np
import pytest

import pipeline.fitting.adhesive as A
from nanodrum.scaling import kappa_from_kT
from pipeline.simulate import SimulationParameters, process_simulated, write_simulated

KAPPA = kappa_from_kT(20.0)
# σ̃ 0.97, w̃ 3.4, R̃_pore 3 (as tests/fitting/test_adhesive.py)
ADHESIVE = dict(tip_radius_m=20e-9, pore_radius_m=60e-9, bending_rigidity_J=KAPPA, tension_N_per_m=0.2e-3,
                adhesion_J_per_m2=0.35e-3, spring_constant_N_per_m=0.02, approach_distance_m=100e-9,
                max_indentation_m=80e-9, max_force_N=150e-12, n_approach=500, n_retract=500)
START = dict(bending_rigidity_J=KAPPA, tension_N_per_m=0.26e-3, adhesion_J_per_m2=0.25e-3)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    csv, _ = write_simulated(tmp_path_factory.mktemp("staged") / "adh.csv", SimulationParameters(seed=3, **ADHESIVE))
    pc, _ = process_simulated(csv)
    return A.adhesive_data_from_processed(pc)


@pytest.fixture(scope="module")
def direct(data):
    """The fit at FIT_DT throughout (the reference of the staged one)."""
    return A.fit_adhesive(data, dt=A.FIT_DT, **START)


def test_solver_shift_known_answers():
    rng = np.random.default_rng(0)
    J = rng.standard_normal((50, 4))
    names = ["tension", "contact", "adhesion", "f0"]
    se = np.sqrt(np.diag(np.linalg.inv(J.T @ J)))
    # a residual change along a column moves only that parameter, by minus the coefficient
    sh = A.solver_shift(J, names, 0.3 * J[:, 2])
    assert set(sh) == {"tension", "adhesion"}
    assert sh["adhesion"] == pytest.approx(-0.3 / se[2], rel=1e-12)
    assert abs(sh["tension"]) < 1e-12
    # orthogonal to every column: no move; linear in the change
    q, _ = np.linalg.qr(np.column_stack([J, rng.standard_normal(50)]))
    assert max(abs(v) for v in A.solver_shift(J, names, q[:, -1]).values()) < 1e-12
    d = rng.standard_normal(50)
    a, b = A.solver_shift(J, names, d), A.solver_shift(J, names, -2.0 * d)
    assert b["tension"] == pytest.approx(-2.0 * a["tension"], rel=1e-12)
    # no answer without a usable Jacobian
    assert A.solver_shift(None, names, d) is None
    assert A.solver_shift(J[:, :3], names, d) is None
    assert A.solver_shift(np.column_stack([J[:, :3], J[:, 0]]), names, d) is None


def test_solver_shift_predicts_the_refit(data):
    """The shift is what a refit does: a change of the approach forces by Δ (data − Δ is the same residual change
    as a model + Δ) moves the least-squares minimum as solver_shift says, to the optimizer's tolerance."""
    model = A.AdhesiveModel(data, dt=A.FIT_DT)
    p = A._start_parameters(data, ("tension", "adhesion"), KAPPA, 0.2e-3, 0.35e-3, data.contact_height_m, True)
    r1, _ = A._least_squares(data, model, p, 200)
    ma, mr = data.jump_masks()
    x = data.height_approach_m
    bump = np.exp(-0.5 * ((x - (data.contact_height_m - 40e-9)) / 15e-9) ** 2)  # where the tip indents
    dF = 0.6 * data.noise_N * bump
    delta = np.zeros(r1.residual.size)
    delta[:int(ma.sum())] = dF[ma] / data.noise_N
    pred = A.solver_shift(r1.jac, list(r1.var_names), delta)
    moved = dataclasses.replace(data, force_approach_N=data.force_approach_N - dF)
    r2, _ = A._least_squares(moved, A.AdhesiveModel(moved, dt=A.FIT_DT), r1.params, 200)
    se = np.sqrt(np.diag(np.linalg.inv(r1.jac.T @ r1.jac)))  # the unscaled stderr, computed apart
    for k, name in enumerate(r1.var_names):
        if name in pred:
            actual = (r2.params[name].value - r1.params[name].value) / se[k]
            assert abs(pred[name]) > 0.3  # a move well above the optimizer's tolerance (~0.01 stderr)
            assert actual == pytest.approx(pred[name], rel=0.1, abs=0.02), name


def test_staged_fit_keeps_the_coarse_stage_when_its_error_is_small(data, direct):
    rec = A.fit_adhesive(data, **START)
    assert rec.success, rec.message
    (stage,) = rec.settings["stages"]
    assert stage["kept"] and stage["dt"] == A.COARSE_DT == rec.settings["solver"]["dt"]
    sh = rec.settings["solver"]["shift_over_stderr"]
    assert set(sh) == {"tension", "adhesion"} and max(abs(v) for v in sh.values()) <= A.SOLVER_SHIFT_MAX
    # the shift is that of the dt error and the spline-grid error together (linear in the residual change)
    parts = rec.settings["solver"]["shift_parts"]
    for k in sh:
        assert sh[k] == pytest.approx(parts["dt"][k] + parts["spline"][k], rel=1e-9, abs=1e-12)
    assert all(r["dt"] == A.COARSE_DT for r in rec.settings["runs"])
    # the bound holds against the fit at FIT_DT (plus the optimizer's tolerance)
    for name in ("tension_N_per_m", "adhesion_J_per_m2"):
        e = getattr(direct, name + "_stderr")
        assert abs(getattr(rec, name) - getattr(direct, name)) <= (A.SOLVER_SHIFT_MAX + 0.02) * e, name


def test_staged_fit_polishes_when_the_shift_is_too_large(data, direct, monkeypatch):
    monkeypatch.setattr(A, "SOLVER_SHIFT_MAX", 0.0)
    rec = A.fit_adhesive(data, **START)
    assert rec.success, rec.message
    coarse, fine = rec.settings["stages"]
    assert not coarse["kept"] and fine["kept"] and "stderr (> 0)" in coarse["why"]
    assert coarse["dt"] == A.COARSE_DT and fine["dt"] == A.FIT_DT == rec.settings["solver"]["dt"]
    assert rec.nfev == coarse["nfev"] + fine["nfev"] == sum(r["nfev"] for r in rec.settings["runs"])
    assert [r["dt"] for r in rec.settings["runs"]][-1] == A.FIT_DT
    assert rec.settings["runs"][rec.settings["chosen_run"]]["dt"] == A.FIT_DT
    assert rec.settings["start"]["polish_start"] == "the previous stage's result"
    for name in ("tension_N_per_m", "adhesion_J_per_m2"):
        e = getattr(direct, name + "_stderr")
        assert abs(getattr(rec, name) - getattr(direct, name)) <= 0.03 * e, name


def test_start_search_rows_on_two_processes_are_the_rows_on_one(data):
    """The search's rows are independent (each begins cold): on two forked processes the table, the grid branches
    and the refusals are the same numbers as on one."""
    one = A.start_search(data, KAPPA, dt=A.COARSE_DT, workers=1)
    two = A.start_search(data, KAPPA, dt=A.COARSE_DT, workers=2)
    assert one[0] == two[0] and one[1] == two[1]
    g1, g2 = one[2].grid_branches, two[2].grid_branches
    assert g1 and set(g1) == set(g2)
    for k in g1:
        assert np.array_equal(g1[k][0].f, g2[k][0].f) and np.array_equal(g1[k][0].u, g2[k][0].u)
    assert one[2].refusals._refused == two[2].refusals._refused
    assert (one[2].n_branches, one[2].n_cold) == (two[2].n_branches, two[2].n_cold)
    # every grid point that is a local minimum of the table (a race start) has its branch
    assert all((r["sigma"], r["w"]) in g1 for r in A._grid_local_minima(one[0]))


def test_staged_fit_at_high_tension_keeps_its_bound(tmp_path):
    """R_pore/λ ≈ 30 (σ̃ 100, w̃ 60, multiple shooting; the hard case of the fast path): from start values at the
    truth the staged fit (coarse stage, polished when its numerical error moves σ or w by more than
    SOLVER_SHIFT_MAX stderr) lands within SOLVER_SHIFT_MAX (+ the optimizer's tolerance) of the fit at FIT_DT
    throughout, whichever stage it reports."""
    p = dict(ADHESIVE, tension_N_per_m=20.6e-3, adhesion_J_per_m2=6e-3, max_force_N=400e-12)
    csv, _ = write_simulated(tmp_path / "ht.csv", SimulationParameters(seed=5, **p))
    pc, _ = process_simulated(csv)
    d = A.adhesive_data_from_processed(pc)
    start = dict(bending_rigidity_J=KAPPA, tension_N_per_m=p["tension_N_per_m"], adhesion_J_per_m2=6e-3)
    staged = A.fit_adhesive(d, **start)
    fine = A.fit_adhesive(d, dt=A.FIT_DT, **start)
    assert staged.status == fine.status == "ok", (staged.message, fine.message)
    kept = [st for st in staged.settings["stages"] if st["kept"]]
    assert len(kept) == 1 and kept[0]["dt"] == staged.settings["solver"]["dt"]
    assert max(abs(v) for v in staged.settings["solver"]["shift_over_stderr"].values()) <= max(
        A.SOLVER_SHIFT_MAX, max(abs(v) for v in fine.settings["solver"]["shift_over_stderr"].values()))
    for name in ("tension_N_per_m", "adhesion_J_per_m2"):
        e = getattr(fine, name + "_stderr")
        assert abs(getattr(staged, name) - getattr(fine, name)) <= (A.SOLVER_SHIFT_MAX + 0.02) * e, name


def _record(shift, dt_part, chisqr=1.0):
    from pipeline.fitting.records import FitRecord
    rec = FitRecord(strategy="adhesive", model="nonlinear-origin-branch", status="ok", tension_N_per_m=1e-3,
                    adhesion_J_per_m2=1e-3, chisqr=chisqr, nfev=5)
    rec.settings = {"solver": {"shift_over_stderr": {"tension": shift}, "shift_parts": {"dt": {"tension": dt_part}}},
                    "runs": [{"chisqr": chisqr, "nfev": 5}], "chosen_run": 0, "probe_rounds": []}
    return rec


@pytest.mark.parametrize("coarse, polishes, chain", [
    ((0.01, 0.01), [], [A.COARSE_DT]),                                       # kept
    ((0.3, 0.01), [(0.01, 0.01)], [A.COARSE_DT, A.COARSE_DT]),               # the grid was the problem: new grid
    ((0.3, 0.01), [(0.2, 0.01), (0.001, 0.001)], [A.COARSE_DT, A.COARSE_DT, A.FIT_DT]),  # still above: FIT_DT
    ((0.3, 0.2), [(0.001, 0.001)], [A.COARSE_DT, A.FIT_DT]),                 # the dt part itself: FIT_DT
    ((0.3, 0.2), [(0.2, 0.2)], [A.COARSE_DT, A.FIT_DT]),                     # FIT_DT is the last stage
])
def test_staged_chain_of_polishes(coarse, polishes, chain):
    asked = []
    todo = list(polishes)

    def polish(rec, dt):
        asked.append(dt)
        return _record(*todo.pop(0))
    rec = A._staged(_record(*coarse), polish, 0.0)
    assert [A.COARSE_DT] + asked == chain == [st["dt"] for st in rec.settings["stages"]]
    assert [st["kept"] for st in rec.settings["stages"]] == [False] * (len(chain) - 1) + [True]
    assert rec.nfev == 5 * len(chain) and len(rec.settings["runs"]) == len(chain)
    assert rec.settings["chosen_run"] == len(chain) - 1
