"""CLI for the adhesion theory: ``nanodrum theory branches|detach|threshold`` (JSON like ``theory curve``).

Functions return an exit code (0 ok, 1 some solve failed) and print JSON with ``--json``
(a short table otherwise).  ``add_parsers(theory_subparsers)`` registers the three
sub-commands on the ``theory`` sub-parser; each parser carries ``func``.
"""

from __future__ import annotations

import json
import math

import numpy as np

__all__ = ["branches_main", "detach_main", "threshold_main", "add_parsers", "theory_branches"]


def _default(o):
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))


def _clean(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_clean(v) for v in x]
    return x


def theory_branches(sigma, w, pore, f_min=None, f_max=None):
    """All branches with stability labels as a plain dict (what ``theory branches --json`` prints)."""
    from nanodrum.branches import trace_branches
    from nanodrum.stability import classify

    bs = classify(trace_branches(sigma, w, pore, f_min=f_min, f_max=f_max))
    d = bs.to_dict(points=True)
    sols = []
    for ib, b in enumerate(d["branches"]):
        for p in b["points"]:
            sols.append({"branch": ib, "f": p["f"], "h0": p["h0"], "alpha": p["alpha"], "energy": p["energy"],
                         "energy_force_ensemble": p["energy_force_ensemble"],
                         "stable": p["stable_force"], "stable_force": p["stable_force"],
                         "stable_indentation": p["stable_indentation"], "global_force": p["global_force"],
                         "overhang": p["overhang"], "admissible": p["admissible"], "psi_rim": p["psi_rim"]})
    return {"sigma": sigma, "w": w, "pore": pore, "model": "nonlinear-adhesion", "success": bs.success,
            "message": bs.message, "seconds": bs.seconds,
            "branches": [{k: v for k, v in b.items() if k != "points"} for b in d["branches"]], "solutions": sols}


def _emit(out, as_json, table):
    if as_json:
        print(json.dumps(_clean(out), indent=1, default=_default))
    else:
        table(out)


def branches_main(args) -> int:
    out = theory_branches(args.sigma, args.w, args.pore, args.f_min, args.f_max)

    def table(o):
        print(f"# sigma={o['sigma']:g} w={o['w']:g} pore={o['pore']:g}: {o['message']} ({o['seconds']:.1f} s)")
        for i, b in enumerate(o["branches"]):
            print(f"branch {i}: {b['n_points']} points, ends {b['ends']}, folds "
                  + ", ".join(f"{fo['kind']}(f={fo['f']:.5g}, h0={fo['h0']:.5g})" for fo in b["folds"]))
    _emit(out, args.json, table)
    return 0 if out["success"] else 1


def detach_main(args) -> int:
    from nanodrum.adhesion import detachment
    from nanodrum.branches import trace_branches

    d = detachment(args.sigma, args.w, args.pore, trace_branches(args.sigma, args.w, args.pore)).to_dict()
    out = {"sigma": args.sigma, "w": args.w, "pore": args.pore, "success": d["success"], "detachment": d,
           "solutions": [{"f": d["f_det"], "h0": d["h0_det"], "alpha": d["alpha_det"], "stable": True}]
           if d["found"] else []}
    _emit(out, args.json, lambda o: print(f"f_det={d['f_det']:.6g} h0={d['h0_det']:.6g} ({d['message']})"))
    return 0 if d["success"] else 1


def threshold_main(args) -> int:
    from nanodrum.adhesion import threshold_adhesion

    t = threshold_adhesion(args.sigma, args.pore).to_dict()
    out = {"sigma": args.sigma, "pore": args.pore, "success": t["success"], "threshold": t,
           "solutions": [{"f": t["f_at_cusp"], "h0": t["h0_at_cusp"], "alpha": math.atan(math.exp(t["u_at_cusp"]))
                          if t["success"] else None, "stable": None}]}
    _emit(out, args.json, lambda o: print(f"w_thr={t['w_thr']:.6g} ({t['message']})"))
    return 0 if t["success"] else 1


def add_parsers(theory_subparsers):
    """Register branches/detach/threshold on the ``theory`` sub-parsers (argparse)."""
    def command(name, helptext, func, with_w=True):
        sp = theory_subparsers.add_parser(name, help=helptext)
        sp.add_argument("--sigma", type=float, required=True)
        if with_w:
            sp.add_argument("--w", type=float, required=True)
        sp.add_argument("--pore", type=float, required=True)
        sp.add_argument("--json", action="store_true")
        sp.set_defaults(func=func)
        return sp

    b = command("branches", "all solution branches with stability labels", branches_main)
    b.add_argument("--f-min", type=float, default=None)
    b.add_argument("--f-max", type=float, default=None)
    command("detach", "detachment force and indentation", detach_main)
    command("threshold", "threshold adhesion w_thr (vertical tangent)", threshold_main, with_w=False)
    return theory_subparsers
