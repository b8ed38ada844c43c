"""Before/after check of trace_branches on the cases of reports/adhesion_timing.md.

Two steps, run against two source trees (e.g. a worktree of an earlier commit and the working tree):

    PYTHONPATH=/tmp/wt-old python benchmarks/trace_branches_ab.py dump /tmp/old.pkl
    PYTHONPATH=/work/main  python benchmarks/trace_branches_ab.py dump /tmp/new.pkl
    python benchmarks/trace_branches_ab.py compare /tmp/old.pkl /tmp/new.pkl

``dump`` traces sigma = 1, w = 0, 1, 2, 3, 4, 5, 10, 15, 20 and sigma = 4, w = 5, 5.3, 10, 25 (R_pore = 3, default
domain; or the cases given as ``sigma,w`` arguments) and stores per case the wall and CPU time and every branch's
points, ends and folds.  ``compare`` prints per case the times of both and whether the branches are the same: count,
end reasons, end points, points bitwise, folds (count, kind, convergence, largest difference in u, f, h0).  Timings
on a shared machine: run the two dumps one after the other (or interleaved, twice) and quote the load.
"""

from __future__ import annotations

import pickle
import sys
import time

import numpy as np

CASES = [(1.0, w) for w in (0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 10.0, 15.0, 20.0)] + [(4.0, w) for w in (5.0, 5.3, 10.0, 25.0)]
FIELDS = ("u", "f", "h0", "energy", "psi_rim", "max_abs_psi", "tip_penetration")


def _load():
    import os
    return ", ".join(f"{v:.1f}" for v in os.getloadavg())


def dump(path, cases=CASES):
    from nanodrum.branches import trace_branches
    trace_branches(1.0, 2.0, 3.0)  # imports and first-call costs outside the timings
    res = {"source": trace_branches.__code__.co_filename, "load_start": _load()}
    for sigma, w in cases:
        t, c = time.perf_counter(), time.process_time()
        bs = trace_branches(sigma, w, 3.0)
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        res[(sigma, w)] = {"wall": wall, "cpu": cpu, "n_lanes": bs.n_lanes, "complete": bs.complete,
                           "branches": [dict({k: getattr(b, k) for k in FIELDS}, ends=b.ends,
                                             folds=[fo.to_dict() for fo in b.folds]) for b in bs.branches]}
        print(f"sigma={sigma:g} w={w:g}: wall {wall:.2f} s, CPU {cpu:.2f} s, {len(bs.branches)} branches", flush=True)
    res["load_end"] = _load()
    with open(path, "wb") as fh:
        pickle.dump(res, fh)


def compare_case(a, b):
    """(text, same): the comparison of two dumped cases."""
    notes = []
    if len(a["branches"]) != len(b["branches"]):
        notes.append(f"branch count {len(a['branches'])} vs {len(b['branches'])}")
    bitwise, d_end, d_fold, n_fold = True, 0.0, 0.0, 0
    for ba, bb in zip(a["branches"], b["branches"]):
        if ba["ends"] != bb["ends"]:
            notes.append(f"ends {ba['ends']} vs {bb['ends']}")
        if not (ba["u"].shape == bb["u"].shape
                and all(np.array_equal(ba[k], bb[k], equal_nan=True) for k in FIELDS)):
            bitwise = False
        for i in (0, -1):
            d_end = max(d_end, abs(ba["u"][i] - bb["u"][i]), abs(ba["f"][i] - bb["f"][i]))
        if len(ba["folds"]) != len(bb["folds"]):
            notes.append(f"fold count {len(ba['folds'])} vs {len(bb['folds'])}")
        for fa, fb in zip(ba["folds"], bb["folds"]):
            n_fold += 1
            if fa["kind"] != fb["kind"] or fa["converged"] != fb["converged"]:
                notes.append(f"fold {fa['kind']}/{fa['converged']} vs {fb['kind']}/{fb['converged']}")
            d_fold = max(d_fold, abs(fa["u"] - fb["u"]), abs(fa["f"] - fb["f"]), abs(fa["h0"] - fb["h0"]))
    text = (f"{len(b['branches'])} branches, {n_fold} folds, points {'bitwise equal' if bitwise else 'differ'}, "
            f"end points max diff {d_end:.1e}, folds max diff {d_fold:.1e}" + ("; " + "; ".join(notes) if notes else ""))
    return text, bitwise and not notes


def compare(path_a, path_b):
    with open(path_a, "rb") as fh:
        A = pickle.load(fh)
    with open(path_b, "rb") as fh:
        B = pickle.load(fh)
    print(f"A: {A.get('source')}, load {A.get('load_start')} -> {A.get('load_end')}")
    print(f"B: {B.get('source')}, load {B.get('load_start')} -> {B.get('load_end')}")
    print("| case | wall A | wall B | CPU A | CPU B | CPU A/B | comparison |")
    print("|---|---|---|---|---|---|---|")
    same = True
    for key in [k for k in A if isinstance(k, tuple) and k in B]:
        a, b = A[key], B[key]
        text, ok = compare_case(a, b)
        same &= ok
        print(f"| sigma={key[0]:g} w={key[1]:g} | {a['wall']:.2f} | {b['wall']:.2f} | {a['cpu']:.2f} | {b['cpu']:.2f} "
              f"| {a['cpu'] / b['cpu']:.2f} | {text} |")
    return same


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[1] == "dump":
        cases = [tuple(float(x) for x in c.split(",")) for c in sys.argv[3:]] or CASES
        dump(sys.argv[2], cases)
    elif len(sys.argv) == 4 and sys.argv[1] == "compare":
        sys.exit(0 if compare(sys.argv[2], sys.argv[3]) else 1)
    else:
        print(__doc__)
        sys.exit(2)
