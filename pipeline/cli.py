"""Command line interface: a thin layer over functions that tests call directly.

``main(argv) -> int`` with exit codes 0 (ok), 1 (processing error: some solve
failed), 2 (usage or configuration error).

Commands
--------
``nanodrum analyze CONFIG.yaml [--force] [--print-config] [--out DIR] [--workers N]``
    the main job: raw files → corrected curves → fits → report folder
    (:mod:`pipeline.analyze`); ``nanodrum validate CONFIG.yaml`` checks a
    configuration without running it.
``nanodrum theory curve --sigma S --w W --pore P --h0 H [H ...] [--model linear|nonlinear] [--json]``
    force–indentation points in the paper's scaled units (σ̃, w̃, R̃_pore, h̃0).
    SI variant: ``--si --tip-radius R_m --kappa K_J`` and then ``--sigma`` in N/m,
    ``--w`` in J/m², ``--pore`` and ``--h0`` in m; the output then carries
    ``force_N`` beside the scaled ``f``.
``nanodrum theory branches|detach|threshold --sigma S --w W --pore P [--json]``
    adhesive tip: all solution branches with stability labels, the detachment
    force, the threshold adhesion (see :mod:`pipeline.cli_adhesion`).
``nanodrum adhesion-report [--out reports] [--quick]``
    the adhesion figures and tables.
``nanodrum theory-report [--out reports] [--quick]``
    the paper's figures, the table of paper numbers vs ours and the hard cases.
``nanodrum bench [--out reports] [--quick] [--batch-n N] [--memory-n N N ...] [--parts P ...]``
    speed against error: solver paths, fits per theory (σ against the exact-solver
    fit, a profile), cost against R_pore/λ, batch throughput on 1 and 2 cores and
    the memory of a streamed force map, into ``speed_vs_error.md`` and
    ``bench_results.json`` (:func:`pipeline.theory_report.write_benchmark`).
``nanodrum simulate --out PATH [--n N] [--<parameter> VALUE ...]``
    realistic raw curves from the theory (see :mod:`pipeline.simulate`).
``nanodrum inspect FILE [--plot OUT.png] [--json] [--spring-constant K] [--sensitivity S] [--text-config YAML]``
    what was read from an instrument file and how each curve was corrected
    (contact point, pull-off force, events); with ``--plot`` the raw and
    corrected curves with contact point and events marked.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from nanodrum.errors import ConfigError, NanodrumError, InputError
from nanodrum.scaling import Scales

__all__ = ["main", "theory_curve"]


def theory_curve(sigma, w, pore, h0_values, model="nonlinear", tol=1e-8):
    """Scaled force–indentation points as plain records (what ``theory curve --json`` prints)."""
    from nanodrum.linear import LinearProblem
    from nanodrum.nonlinear import NonlinearProblem

    if model not in ("linear", "nonlinear"):
        raise InputError(f"model: expected 'linear' or 'nonlinear', got {model!r}")
    points = []
    if model == "linear":
        prob = LinearProblem(sigma, w, pore)
        for h in h0_values:
            sols = prob.solutions_at_h0(h)
            points.append({"h0": h, "solutions": [s.to_dict() for s in sols],
                           "success": bool(sols) and all(s.success for s in sols)})
    else:
        prob = NonlinearProblem(sigma, w, pore)
        sols = prob.curve_h0(h0_values, tol=tol)
        for h, s in zip(h0_values, sols):
            d = s.to_dict()
            points.append({"h0": h, "solutions": [d], "success": s.success})
    # stability for a single branch (w = 0): the sign of df/dh0 along the curve
    for p in points:
        for s in p["solutions"]:
            s.setdefault("stable", None)
    if model == "nonlinear":
        _label_stability(points, prob)
    return {"sigma": sigma, "w": w, "pore": pore, "model": model, "points": points}


def _label_stability(points, prob):
    """K = df/dh0 > 0 ⇔ stable against contact-point variations (both ensembles) on a
    single branch; computed by a centred difference with two extra solves per point."""
    for p in points:
        s = p["solutions"][0]
        if not s["success"]:
            s["stable"] = None
            continue
        h = p["h0"]
        d = 1e-4 * h
        hi = prob.solve_h0(min(h + d, 0.5 * prob.pore**2 * (1 - 1e-9)))
        lo = prob.solve_h0(h - d)
        if hi.success and lo.success:
            K = (hi.f - lo.f) / (hi.h0 - lo.h0)
            s["K"] = K
            s["stable"] = bool(K > 0)
        else:
            s["stable"] = None


def _cmd_curve(args) -> int:
    sigma, w, pore, h0s = args.sigma, args.w, args.pore, list(args.h0)
    scales = None
    if args.si:
        if args.tip_radius is None or args.kappa is None:
            raise InputError("--si needs --tip-radius (m) and --kappa (J)")
        scales = Scales(args.tip_radius, args.kappa)
        sigma, w = scales.sigma(sigma), scales.w(w)
        pore = scales.length(pore)
        h0s = [scales.length(h) for h in h0s]
    out = theory_curve(sigma, w, pore, h0s, model=args.model)
    if scales is not None:
        out["si"] = {"tip_radius_m": scales.tip_radius_m, "bending_rigidity_J": scales.bending_rigidity_J}
        for p in out["points"]:
            p["h0_m"] = scales.length_m(p["h0"])
            for s in p["solutions"]:
                if s.get("success"):
                    s["force_N"] = scales.force_N(s["f"])
    ok = all(p["success"] for p in out["points"])
    if args.json:
        print(json.dumps(out, indent=1, default=_json_default))
    else:
        print(f"# sigma={out['sigma']:g} w={out['w']:g} pore={out['pore']:g} model={out['model']}")
        print(f"{'h0':>12} {'f':>14} {'alpha':>10} {'energy':>12} stable  status")
        for p in out["points"]:
            for s in p["solutions"]:
                print(f"{p['h0']:12.6g} {s['f']:14.8g} {s['alpha']:10.6g} {s['energy']:12.6g} "
                      f"{str(s.get('stable')):>6}  {s['message'][:60]}")
    return 0 if ok else 1


def _cmd_inspect(args) -> int:
    from pathlib import Path
    from .inspect import inspect_file, plot_inspection, render_text

    path = Path(args.file)
    if not path.is_file():
        raise InputError(f"FILE: no such file: {path}")
    overrides = {}
    if args.spring_constant is not None:
        overrides["spring_constant_N_per_m"] = args.spring_constant
    if args.sensitivity is not None:
        overrides["sensitivity_m_per_V"] = args.sensitivity
    text_config = None
    if args.text_config:
        from .io_text import load_text_config
        text_config = load_text_config(Path(args.text_config))
    records, processed = inspect_file(path, overrides=overrides or None, text_config=text_config)
    if args.json:
        print(json.dumps(records, indent=1, default=_json_default))
    else:
        print(render_text(records))
    if args.plot:
        plot_inspection(processed, args.plot)
        print(f"plot written to {args.plot}")
    return 0 if all(r["status"] in ("ok", "no_contact") for r in records) else 1


def _json_default(o):
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(type(o))


def _parser():
    p = argparse.ArgumentParser(prog="nanodrum", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command")
    th = sub.add_parser("theory", help="theory computations")
    ths = th.add_subparsers(dest="theory_command")
    c = ths.add_parser("curve", help="force-indentation points")
    c.add_argument("--sigma", type=float, required=True)
    c.add_argument("--w", type=float, default=0.0)
    c.add_argument("--pore", type=float, required=True)
    c.add_argument("--h0", type=float, nargs="+", required=True)
    c.add_argument("--model", choices=("linear", "nonlinear"), default="nonlinear")
    c.add_argument("--json", action="store_true")
    c.add_argument("--si", action="store_true", help="inputs in SI units (needs --tip-radius, --kappa)")
    c.add_argument("--tip-radius", type=float, help="tip radius in m (with --si)")
    c.add_argument("--kappa", type=float, help="bending rigidity in J (with --si)")
    from .cli_adhesion import add_parsers as _add_adhesion_parsers
    _add_adhesion_parsers(ths)  # theory branches | detach | threshold
    r2 = sub.add_parser("adhesion-report", help="adhesion figures and tables (branches, hysteresis, detachment)")
    r2.add_argument("--out", default="reports")
    r2.add_argument("--quick", action="store_true")
    r = sub.add_parser("theory-report", help="paper figures and accuracy tables into a folder")
    r.add_argument("--out", default="reports")
    r.add_argument("--quick", action="store_true", help="fewer points (for tests)")
    i = sub.add_parser("inspect", help="what was read from a file, and the corrected curves")
    i.add_argument("file")
    i.add_argument("--plot", metavar="OUT.png")
    i.add_argument("--json", action="store_true")
    i.add_argument("--spring-constant", type=float, help="override, N/m")
    i.add_argument("--sensitivity", type=float, help="override, m/V")
    i.add_argument("--text-config", help="YAML file describing a generic text file's columns")
    b = sub.add_parser("bench", help="speed against error of the solver options, fits, batch and memory")
    b.add_argument("--out", default="reports")
    b.add_argument("--quick", action="store_true", help="a short run (fewer points, curves and theories)")
    b.add_argument("--batch-n", type=int, help="curves of the throughput batch (default 1000, quick 40)")
    b.add_argument("--memory-n", type=int, nargs="+", help="force-map sizes of the memory run "
                   "(default 1000 10000, quick 100 1000)")
    b.add_argument("--parts", nargs="+", choices=("solver", "fits", "cost", "batch", "memory"),
                   help="run only these parts (default all)")
    return p


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["simulate"]:  # parses its own options (one per simulation parameter)
        from .simulate import simulate_main
        return simulate_main(argv[1:])
    if argv[:1] == ["analyze"]:  # the main job (pipeline.analyze parses its own options)
        from .analyze import analyze_main
        return analyze_main(argv[1:])
    if argv[:1] == ["validate"]:
        from .analyze import validate_main
        return validate_main(argv[1:])
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse exits 2 on usage errors, 0 on --help
        return int(exc.code or 0)
    try:
        if args.command == "theory" and args.theory_command == "curve":
            return _cmd_curve(args)
        if args.command == "theory" and args.theory_command in ("branches", "detach", "threshold"):
            return args.func(args)
        if args.command == "adhesion-report":
            from .adhesion_report import write_adhesion_report
            return 0 if write_adhesion_report(args.out, quick=args.quick) else 1
        if args.command == "theory-report":
            from .theory_report import write_theory_report
            ok = write_theory_report(args.out, quick=args.quick)
            return 0 if ok else 1
        if args.command == "inspect":
            return _cmd_inspect(args)
        if args.command == "bench":
            from .theory_report import BENCH_PARTS, write_benchmark
            if args.batch_n is not None and args.batch_n < 1 or args.memory_n and min(args.memory_n) < 1:
                raise InputError("--batch-n and --memory-n must be positive")
            write_benchmark(args.out, quick=args.quick, batch_n=args.batch_n, memory_n=args.memory_n,
                            parts=tuple(args.parts or BENCH_PARTS))
            return 0
        parser.print_help(sys.stderr)
        return 2
    except (InputError, ConfigError) as exc:
        print(f"nanodrum: error: {exc}", file=sys.stderr)
        return 2
    except NanodrumError as exc:
        print(f"nanodrum: processing error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
