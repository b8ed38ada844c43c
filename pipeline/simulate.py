"""Realistic raw force-distance curves from the theory (seeded), in the generic text format.

Scope: one approach + retraction of a cantilever (spring constant k_c,
sensitivity s) on a nanodrum (tip radius R_tip, pore radius R_pore, bending
rigidity κ, tension σ, adhesion w).

Physics of the raw signal (conventions of :mod:`pipeline.separation`):

* piezo height ``h`` (grows away from the sample), contact height ``h_c``;
  the tip position is ``t = h + d`` with the deflection ``d``; the indentation is
  ``x = h_c - t``; the cantilever force is ``k_c d``;
* force balance at every piezo height: ``k_c d = F_membrane(x)``, i.e. with the
  piezo push ``u = h_c - h``: ``x + F_membrane(x)/k_c = u`` (monotone in x for
  w = 0: no jump), solved by monotone interpolation of u(x) on a dense grid of
  the theory;
* thermal deflection noise ``sqrt(k_B T / k_c)`` per point (white), or the
  given ``deflection_noise_m``;
* photodiode signal ``V = d / s + offset_V + tilt_V_per_m * h``;
* approach from ``h_c + approach_distance_m`` down to the piezo height where the
  indentation reaches ``max_indentation_m`` (or the force ``max_force_N``), then
  retraction back along the same heights (no hysteresis for w = 0).

Adhesive tip (w > 0): the truth is always the nonlinear branch connected to the
flat membrane (:func:`nanodrum.origin.origin_branch`) and the cantilever path
along it (:func:`nanodrum.origin.instrument_path`): out of contact before the
tip reaches the membrane, snap-on at contact (or later) where the branch's
dF/dh0 falls below −k_c, retraction along the branch through the adhesion
peak and snap-off back to the free cantilever — the jumps appear where a real
instrument makes them.  The retraction must be long enough for the tip to
come free (else :class:`AdhesiveSimulationError` names ``approach_distance_m``);
cases the branch solver refuses (e.g. R_pore/λ too large for single shooting,
strong adhesion beyond the branch splitting) raise it with the solver's
message.  ``theory`` applies to w = 0 only.

Theory of the truth (w = 0): ``"linear"`` uses the exact parametric (h0, f) pairs of the
linear theory on a dense grid (interpolation error < 1e-6); ``"collocation"`` /
``"fast"`` / ``"mesh"`` use :mod:`pipeline.fitting.models` with a 32-point grid (denser than
the fits' default 12).  All three are the exact nonlinear theory (they agree to ~1e-9 in
force); ``"mesh"`` (:mod:`nanodrum.meshcurve`) is the cheapest (R_pore/λ 45, 8 nm:
0.4 s against 55 s for collocation on a loaded machine, forces equal to 4e-10).

Output: ``<stem>.csv`` with columns ``height_nm, deflection_V, segment, time_s``
and ``<stem>.json`` with the true parameters, the derived quantities and the
reader configuration for :func:`pipeline.io_text.read_text` (key
``reader_config``).
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass
import json
import math
from pathlib import Path

import numpy as np
from scipy.interpolate import PchipInterpolator

from nanodrum.linear import LinearProblem, linear_spring_constant
from nanodrum.scaling import BOLTZMANN_J_PER_K, Scales

from .errors import PipelineError

__all__ = ["SimulationParameters", "AdhesiveSimulationError", "membrane_force_function", "simulate_curve",
           "write_simulated", "read_simulated", "process_simulated", "simulate_main"]


class AdhesiveSimulationError(PipelineError):
    """An adhesive curve (w > 0) cannot be simulated for these parameters (the message says why)."""


@dataclass(frozen=True)
class SimulationParameters:
    """All SI.  ``deflection_noise_m=None``: thermal, sqrt(k_B T / k_c)."""

    tip_radius_m: float = 20e-9
    pore_radius_m: float = 90e-9
    bending_rigidity_J: float = 1e-19
    tension_N_per_m: float = 1.1e-3
    adhesion_J_per_m2: float = 0.0
    spring_constant_N_per_m: float = 0.01
    sensitivity_m_per_V: float = 50e-9
    temperature_K: float = 298.15
    deflection_noise_m: float | None = None
    contact_height_m: float = 1.0e-6
    approach_distance_m: float = 200e-9
    max_indentation_m: float | None = None     # default: 20 % of R_pore²/(2R_tip)
    max_force_N: float | None = None           # trigger force instead of max_indentation_m
    n_approach: int = 1000
    n_retract: int = 1000
    sampling_rate_Hz: float = 2000.0
    baseline_offset_V: float = 0.05
    baseline_tilt_V_per_m: float = -2.0e4
    theory: str = "linear"
    seed: int = 0

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def membrane_force_function(p: SimulationParameters):
    """(F(x) [N] as a vectorised function of the indentation [m], x_grid_max [m]); w = 0 only (with
    adhesion the force is not a function of the indentation: see :func:`adhesive_branch`)."""
    if p.adhesion_J_per_m2 and p.adhesion_J_per_m2 > 0:
        raise AdhesiveSimulationError("with adhesion the force is not a function of the indentation; "
                                      "use adhesive_branch()/simulate_curve()")
    sc = Scales(p.tip_radius_m, p.bending_rigidity_J)
    sigma, pore = sc.sigma(p.tension_N_per_m), sc.length(p.pore_radius_m)
    hmax = 0.5 * pore**2
    if p.theory == "linear":
        prob = LinearProblem(sigma, 0.0, pore)
        top = prob.log_pore - 1e-7
        lc = np.unique(np.concatenate([-np.geomspace(max(14.0 - prob.log_pore, 1.0), 1e8, 80)[::-1],
                                       np.linspace(top - 14.0, top, 700)]))
        h0, f = prob.h0_f_of_logc(lc)
        ok = np.isfinite(h0) & np.isfinite(f) & (h0 > 0) & (f > 0) & (h0 < hmax)
        h0, f = h0[ok], f[ok]
        keep = np.concatenate([[True], np.diff(h0) > 1e-12 * h0[1:]])
        h0, f = h0[keep], f[keep]
        ip = PchipInterpolator(np.log(h0), np.log(f / h0), extrapolate=False)
        g_lo, h_lo, h_hi = math.log(f[0] / h0[0]), h0[0], h0[-1]

        def scaled(hs):
            hs = np.asarray(hs, float)
            out = np.zeros_like(hs)
            pos = hs > 0
            g = np.where(hs[pos] <= h_lo, g_lo, ip(np.log(np.clip(hs[pos], h_lo, h_hi))))
            out[pos] = hs[pos] * np.exp(g)
            return out
        x_hi = h_hi
    elif p.theory in ("collocation", "fast", "mesh"):
        from .fitting.models import theory_cache
        x_top = _max_indentation(p)
        t = theory_cache(sigma, pore, p.theory, min(1.05 * x_top / p.tip_radius_m, 0.98 * hmax), 32)
        if t.n_failed:
            raise PipelineError(f"simulation: the nonlinear theory failed at {t.n_failed} grid points: "
                                f"{'; '.join(t.messages[:3])}")
        scaled, x_hi = t.force, t.h_hi
    else:
        raise PipelineError(f"simulation theory must be linear, collocation, fast or mesh, got {p.theory!r}")
    return (lambda x: scaled(np.asarray(x, float) / p.tip_radius_m) * sc.force_unit_N), x_hi * p.tip_radius_m


def _max_indentation(p):
    hmax_m = p.pore_radius_m**2 / (2.0 * p.tip_radius_m)
    return p.max_indentation_m if p.max_indentation_m is not None else 0.2 * hmax_m


def _raw_signal(p: SimulationParameters, h, F):
    """Deflection (m), its noise (m), photodiode signal (V), segment labels and time for forces F at heights h."""
    k = p.spring_constant_N_per_m
    d = F / k
    noise = p.deflection_noise_m if p.deflection_noise_m is not None else math.sqrt(
        BOLTZMANN_J_PER_K * p.temperature_K / k)
    rng = np.random.default_rng(p.seed)
    d_meas = d + rng.normal(0.0, noise, h.size)
    V = d_meas / p.sensitivity_m_per_V + p.baseline_offset_V + p.baseline_tilt_V_per_m * h
    seg = np.array(["approach"] * p.n_approach + ["retract"] * p.n_retract)
    t = np.arange(h.size) / p.sampling_rate_Hz
    return d, noise, V, seg, t


def adhesive_branch(p: SimulationParameters, x_max_m: float):
    """The origin branch for p (scaled) reaching at least the indentation ``x_max_m`` on its stable end."""
    from nanodrum.origin import origin_branch
    sc = Scales(p.tip_radius_m, p.bending_rigidity_J)
    sigma, w, pore = sc.sigma(p.tension_N_per_m), sc.w(p.adhesion_J_per_m2), sc.length(p.pore_radius_m)
    hs = x_max_m / p.tip_radius_m
    K0 = linear_spring_constant(sigma, pore)
    f_max = 1.5 * K0 * hs + 5.0
    for _ in range(6):
        br = origin_branch(sigma, w, pore, f_max)
        if not br.success:
            raise AdhesiveSimulationError(f"adhesive simulation (sigma~={sigma:.4g}, w~={w:.4g}, "
                                          f"pore~={pore:.4g}): {br.message}")
        if br.h0[-1] >= 1.02 * hs:
            return br, sc
        f_max *= 2.0
    raise AdhesiveSimulationError(f"adhesive simulation: the branch does not reach the indentation "
                                  f"{x_max_m:.3g} m below f~ = {f_max:.3g}")


def _simulate_adhesive(p: SimulationParameters) -> dict:
    from nanodrum.origin import instrument_path
    x_max = _max_indentation(p)
    br, sc = adhesive_branch(p, x_max)
    R, k = p.tip_radius_m, p.spring_constant_N_per_m
    kc = k / sc.spring_constant_unit_N_per_m
    hs = x_max / R
    # the base position where the approaching tip reaches x_max
    Zg = np.linspace(0.0, float(br.h0[-1] + br.f[-1] / kc), 20001)
    pa = instrument_path(br, kc, Zg)
    if p.max_force_N is not None:
        reach = np.flatnonzero(pa.f_approach * sc.force_unit_N >= p.max_force_N)
        what = f"the force {p.max_force_N:.3g} N"
    else:
        reach = np.flatnonzero(pa.h0_approach >= hs)
        what = f"the indentation {x_max:.3g} m"
    if not reach.size:
        raise AdhesiveSimulationError(f"adhesive simulation: the approach does not reach {what} inside the "
                                      "branch (max_indentation_m bounds the branch)")
    Z_top = float(Zg[reach[0]])
    hc = p.contact_height_m
    ha = np.linspace(hc + p.approach_distance_m, hc - Z_top * R, p.n_approach)
    hr = np.linspace(hc - Z_top * R, hc + p.approach_distance_m, p.n_retract)
    path = instrument_path(br, kc, (hc - ha) / R, (hc - hr) / R)
    if path.contact_retract[-1]:
        raise AdhesiveSimulationError(
            "adhesive simulation: the tip is still attached at the end of the retraction; increase "
            f"approach_distance_m (now {p.approach_distance_m:.3g} m)")
    h = np.concatenate([ha, hr])
    F = np.concatenate([path.f_approach, path.f_retract]) * sc.force_unit_N
    x = np.concatenate([path.h0_approach, path.h0_retract]) * R
    d, noise, V, seg, t = _raw_signal(p, h, F)
    fu = sc.force_unit_N

    def jumps(js):
        return [{"base_height_m": hc - j[0] * R, "indentation_from_m": j[1] * R, "force_from_N": j[2] * fu,
                 "indentation_to_m": j[3] * R, "force_to_N": j[4] * fu} for j in js]
    return {"height_m": h, "deflection_V": V, "segment": seg, "time_s": t,
            "truth": {"force_N": F, "indentation_m": x, "deflection_m": d, "deflection_noise_m": noise,
                      "force_noise_N": noise * k, "max_indentation_m": float(np.max(x)),
                      "pull_off_force_N": float(path.pull_off_force * fu),
                      "snap_on": jumps(path.snap_on), "snap_off": jumps(path.snap_off),
                      "branch": br.to_dict(points=False), "spring_constant_scaled": kc}}


def simulate_curve(p: SimulationParameters) -> dict:
    """Arrays ``height_m, deflection_V, segment, time_s`` plus the noise-free truth (SI)."""
    if p.adhesion_J_per_m2 and p.adhesion_J_per_m2 > 0:
        return _simulate_adhesive(p)
    Fm, x_grid_max = membrane_force_function(p)
    k = p.spring_constant_N_per_m
    x_max = _max_indentation(p)
    if p.max_force_N is not None:
        xs = np.linspace(0, x_grid_max, 4000)
        fx = Fm(xs)
        if not fx[-1] >= p.max_force_N:
            raise PipelineError(f"simulation: max_force_N={p.max_force_N} not reached inside the domain")
        x_max = float(np.interp(p.max_force_N, fx, xs))
    if not x_max < x_grid_max * (1 + 1e-9):
        raise PipelineError(f"simulation: max indentation {x_max:.3g} m beyond the theory grid {x_grid_max:.3g} m")
    xs = np.concatenate([[0.0], np.geomspace(x_max * 1e-6, x_max, 3000)])
    us = xs + Fm(xs) / k                       # piezo push for each indentation (monotone)
    u_max = float(us[-1])
    hc = p.contact_height_m
    ha = np.linspace(hc + p.approach_distance_m, hc - u_max, p.n_approach)
    hr = ha[::-1].copy()
    h = np.concatenate([ha, hr])
    u = hc - h
    x = np.where(u > 0, np.interp(u, us, xs), 0.0)
    F = np.where(u > 0, Fm(x), 0.0)
    d, noise, V, seg, t = _raw_signal(p, h, F)
    return {"height_m": h, "deflection_V": V, "segment": seg, "time_s": t,
            "truth": {"force_N": F, "indentation_m": x, "deflection_m": d, "deflection_noise_m": noise,
                      "force_noise_N": noise * k, "max_indentation_m": x_max}}


def _reader_config(p: SimulationParameters) -> dict:
    return {"height_column": "height_nm", "height_unit": "nm", "signal_column": "deflection_V", "signal_unit": "V",
            "segment_column": "segment", "time_column": "time_s", "time_unit": "s",
            "spring_constant_N_per_m": p.spring_constant_N_per_m, "sensitivity_m_per_V": p.sensitivity_m_per_V,
            "pore_radius_m": p.pore_radius_m, "tip_radius_m": p.tip_radius_m, "delimiter": ","}


def write_simulated(path, p: SimulationParameters, sim: dict | None = None) -> tuple[Path, Path]:
    """Write ``path`` (.csv) and the JSON sidecar (same stem); return both paths.  ``sim``: the
    :func:`simulate_curve` result of ``p`` to write (computed when None; a caller may pass one whose
    ``deflection_V`` it changed, e.g. the importance-sampling benchmark's shifted noise)."""
    path = Path(path)
    if path.suffix.lower() != ".csv":
        path = path.with_suffix(".csv")
    sim = simulate_curve(p) if sim is None else sim
    lines = ["# nanodrum simulated force-distance curve; true parameters in " + path.with_suffix(".json").name,
             "height_nm,deflection_V,segment,time_s"]
    lines += [f"{h * 1e9:.6f},{v:.9e},{s},{t:.6f}" for h, v, s, t in
              zip(sim["height_m"], sim["deflection_V"], sim["segment"], sim["time_s"])]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    sc = Scales(p.tip_radius_m, p.bending_rigidity_J)
    from .fitting.models import apparent_spring_constant_N_per_m
    lam = math.sqrt(p.bending_rigidity_J / p.tension_N_per_m) if p.tension_N_per_m > 0 else math.inf
    side = {"parameters": p.to_dict(), "reader_config": _reader_config(p),
            "derived": {"sigma_scaled": sc.sigma(p.tension_N_per_m), "pore_scaled": sc.length(p.pore_radius_m),
                        "lambda_m": lam, "pore_over_lambda": p.pore_radius_m / lam,
                        "apparent_spring_constant_N_per_m": apparent_spring_constant_N_per_m(
                            p.tension_N_per_m, p.bending_rigidity_J, p.tip_radius_m, p.pore_radius_m),
                        "deflection_noise_m": sim["truth"]["deflection_noise_m"],
                        "force_noise_N": sim["truth"]["force_noise_N"],
                        "max_indentation_m": sim["truth"]["max_indentation_m"],
                        "max_force_N": float(np.max(sim["truth"]["force_N"])),
                        "adhesion_scaled": sc.w(p.adhesion_J_per_m2)}}
    if p.adhesion_J_per_m2 > 0:
        tr = sim["truth"]
        side["derived"].update(truth_theory="nonlinear origin branch (nanodrum.origin)",
                               pull_off_force_N=tr["pull_off_force_N"], snap_on=tr["snap_on"],
                               snap_off=tr["snap_off"], branch=tr["branch"],
                               spring_constant_scaled=tr["spring_constant_scaled"])
    jpath = path.with_suffix(".json")
    jpath.write_text(json.dumps(side, indent=1, sort_keys=True), encoding="utf-8")
    return path, jpath


def read_simulated(path):
    """(Curve, sidecar dict) of a simulated file, read with the generic text reader."""
    from .io_text import read_text
    path = Path(path)
    side = json.loads(path.with_suffix(".json").read_text(encoding="utf-8"))
    return read_text(path, side["reader_config"]), side


def process_simulated(path, options=None):
    """(ProcessedCurve, sidecar) through the full pipeline (read -> calibrate -> ... -> separation)."""
    from .process import process_curve
    curve, side = read_simulated(path)
    return process_curve(curve, options), side


def simulate_main(argv=None) -> int:
    """``nanodrum simulate``: write simulated curves; exit 0 ok, 1 simulation error, 2 usage error."""
    ap = argparse.ArgumentParser(prog="nanodrum simulate", description=__doc__.split("\n")[0])
    d = SimulationParameters()
    ap.add_argument("--out", required=True, help="output .csv path (with --n > 1: a folder)")
    ap.add_argument("--n", type=int, default=1, help="number of curves (seeds seed, seed+1, ...)")
    for f in dataclasses.fields(SimulationParameters):
        if f.name in ("theory",):
            ap.add_argument("--theory", choices=("linear", "collocation", "fast", "mesh"), default=d.theory)
            continue
        typ = int if f.type in ("int",) or isinstance(getattr(d, f.name), int) and f.name != "max_force_N" else float
        ap.add_argument("--" + f.name.replace("_", "-"), type=typ, default=getattr(d, f.name))
    try:
        a = ap.parse_args(argv)
    except SystemExit as exc:
        return 0 if exc.code == 0 else 2
    kw = {f.name: getattr(a, f.name) for f in dataclasses.fields(SimulationParameters)}
    try:
        if a.n <= 1:
            csv, js = write_simulated(a.out, SimulationParameters(**kw))
            print(csv)
        else:
            out = Path(a.out)
            for i in range(a.n):
                kw["seed"] = a.seed + i
                csv, _ = write_simulated(out / f"sim_{i:04d}.csv", SimulationParameters(**kw))
                print(csv)
    except AdhesiveSimulationError as exc:
        print(f"error: {exc}")
        return 1
    except (PipelineError, ValueError) as exc:
        print(f"error: {exc}")
        return 1
    return 0
