"""Does the adhesive fit's χ² depend on the spline grid of the branch it inherits?  (issue 7/5)

Fits one case of ``benchmarks/adhesive_fit_speed.py`` (default: the large-pore case, R_pore/λ 30, the same simulated
file: seed 1) with the start search, then evaluates the fit's model at its result (same σ̃, w̃, contact height, force
offset, baseline tilt) on branches with different grids, all at the fit's RK4 step FIT_DT:

* the fit's own result branch (the warm chain it inherited);
* a cold ``origin_branch`` at the result (refine=False: the march's grid), with ``refine=True`` (mid-points added),
  and with the fit's spline tolerance (``interp_tol``, :func:`pipeline.fitting.adhesive.spline_tolerance`; a
  checkout without it skips the row);
* the reference: the refine=True grid with 3 exact points added in every interval, then once more 1 (8x its
  intervals; Newton at fixed u, so the same branch at the same dt: only the interpolation differs).

Per branch: χ² of the fit's residual, its difference to the reference's, max and rms |ΔF| / noise against the
reference over the data points, where the largest mid-point miss of the branch's splines is (f̃) and its size
in noise units (measured by solving every interval's mid-point), and the error the branch itself reports
(``interpolation_error``).

    python benchmarks/adhesive_spline_grid.py [--case large] [--homotopy 1,4,16]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

sys.path.insert(0, str(Path(__file__).resolve().parent))
import adhesive_fit_speed as S  # noqa: E402  (the cases and the simulated files of the speed benchmark)


def _densify(br, k):
    """br with k − 1 exact points added in each interval (Newton at fixed u from br's splines and node states)."""
    t = np.linspace(0.0, 1.0, k + 1)[1:-1]
    un = (br.u[:-1, None] + np.diff(br.u)[:, None] * t[None, :]).ravel()
    sol = br.solver()
    an = None if br._aux is None else sol.decode(un, CubicSpline(br.u, sol.encode(br.u, br._aux), axis=0)(un))
    fn, bn, cn, _, an = sol.newton(un, br.splines()[1](un), an, 1e-10)
    if not cn.all():
        raise RuntimeError("densify: a point did not converge")
    o = np.argsort(np.concatenate([br.u, un]))
    cat = lambda a, b: None if a is None else np.concatenate([a, b])[o]
    out = dataclasses.replace(br, u=cat(br.u, un), f=cat(br.f, fn), h0=cat(br.h0, bn.h0),
                              psi_rim=cat(br.psi_rim, bn.psi_rim), max_abs_psi=cat(br.max_abs_psi, bn.max_abs_psi),
                              _aux=cat(br._aux, an), _jac=None, _splines=None, _lin_pred=None)
    return out, (un, fn)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default="large", help="a word of the case's name in adhesive_fit_speed.CASES")
    ap.add_argument("--homotopy", default=None, help="FIT_HOMOTOPY for this run, e.g. 1,4 (default: the fit's)")
    a = ap.parse_args(argv)
    import pipeline.fitting.adhesive as A
    from nanodrum.origin import origin_branch, MAX_PORE_OVER_LAMBDA
    from nanodrum.scaling import Scales
    from pipeline.simulate import SimulationParameters, process_simulated, write_simulated
    if a.homotopy:
        A.FIT_HOMOTOPY = tuple(int(x) for x in a.homotopy.split(","))
    case = next(c for c in S.CASES if a.case in c)
    truth = S.CASES[case]
    with tempfile.TemporaryDirectory() as d:
        csv, _ = write_simulated(Path(d) / "case.csv", SimulationParameters(**{**S.BASE, **truth}))
        pc, _ = process_simulated(str(csv))
    data = A.adhesive_data_from_processed(pc)
    if data.pore_radius_m * (truth["tension_N_per_m"] / S.KT20) ** 0.5 > 0.9 * A.MAX_FIT_PORE_OVER_LAMBDA:
        A.MAX_FIT_PORE_OVER_LAMBDA = MAX_PORE_OVER_LAMBDA  # as adhesive_fit_speed's worker
    models = []
    init = A.AdhesiveModel.__init__

    def record(self, *args, **kw):
        init(self, *args, **kw)
        models.append(self)
    A.AdhesiveModel.__init__ = record
    c0 = time.process_time()
    rec = A.fit_adhesive(data, bending_rigidity_J=S.KT20, dt=A.FIT_DT)  # at FIT_DT throughout (not staged)
    cpu = time.process_time() - c0
    A.AdhesiveModel.__init__ = init
    kappa = rec.bending_rigidity_J
    nu = rec.nuisance[data.curve_id]
    hc, f0, tilt = nu["contact_height_m"], nu.get("force_offset_N", 0.0), nu.get("baseline_tilt_N_per_m")
    sc = Scales(data.tip_radius_m, kappa)
    sig, w, pore = sc.sigma(rec.tension_N_per_m), sc.w(rec.adhesion_J_per_m2), sc.length(data.pore_radius_m)
    noise_f = data.noise_N / sc.force_unit_N
    warm = [m.guess for m in models if m.dt == A.FIT_DT and m.guess is not None
            and math.isclose(m.guess.sigma, sig, rel_tol=1e-12) and math.isclose(m.guess.w, w, rel_tol=1e-12)][-1]
    print(f"{case}: fit {rec.status}, σ {rec.tension_N_per_m * 1e3:.9f} ± {rec.tension_N_per_m_stderr * 1e3:.6f} mN/m, "
          f"w {rec.adhesion_J_per_m2 * 1e3:.9f} ± {rec.adhesion_J_per_m2_stderr * 1e3:.6f} mJ/m², χ² {rec.chisqr:.4f}, "
          f"{rec.nfev} evaluations, {cpu:.1f} s CPU; homotopy {A.FIT_HOMOTOPY}; solver {rec.settings.get('solver')}")
    print(f"result: σ̃ {sig:.6g}, w̃ {w:.6g}, R̃_pore {pore:.6g}; noise {data.noise_N * 1e12:.3f} pN = {noise_f:.4f} f̃")

    def model(br):
        Fa, Fr, path = A.path_force_N(data.height_approach_m, data.height_retract_m, br, hc, data.tip_radius_m, kappa,
                                      data.spring_constant_N_per_m)
        r = A.residual(data, Fa, Fr, path, hc, kappa, f0, tilt)
        return np.concatenate([Fa, Fr]), float(r @ r)

    f_max = float(warm.f[-1])
    kw = dict(refine=False, dt=A.FIT_DT)
    branches = [("fit's result branch (warm chain)", warm), ("cold, refine=False", origin_branch(sig, w, pore, f_max, **kw)),
                ("cold, refine=True", origin_branch(sig, w, pore, f_max, **{**kw, "refine": True}))]
    if hasattr(A, "spline_tolerance"):
        tol = A.spline_tolerance(data.noise_N, data.tip_radius_m, kappa)
        branches.append((f"cold, interp_tol {A.SPLINE_TOL_NOISE:g} noise",
                         origin_branch(sig, w, pore, f_max, interp_tol=tol, **kw)))
    ref = _densify(_densify(branches[2][1], 4)[0], 2)[0]
    F_ref, c2_ref = model(ref)
    print(f"reference: {ref.u.size} points, χ² {c2_ref:.4f}")
    print("| branch | points | χ² | χ² − ref | max |ΔF| / noise | rms |ΔF| / noise | largest mid-point miss / noise "
          "(at f̃) | reported interpolation_error / noise |")
    print("|---|---|---|---|---|---|---|---|")
    for name, br in branches:
        F, c2 = model(br)
        dF = np.abs(F - F_ref) / data.noise_N
        _, (um, fm) = _densify(br, 2)
        miss = np.abs(fm - br.splines()[1](um))
        i = int(np.argmax(miss))
        print(f"| {name} | {br.u.size} | {c2:.4f} | {c2 - c2_ref:+.4f} | {dF.max():.4f} | {np.sqrt(np.mean(dF ** 2)):.5f} | "
              f"{miss[i] / noise_f:.4f} ({fm[i]:.1f}) | {br.interpolation_error / noise_f:.4f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
