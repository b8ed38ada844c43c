"""nanodrum's own export of a (processed) curve, and its reader.

Scope: one curve per file, lossless.  Format (UTF-8 text)::

    # nanodrum-curve 1
    # {"metadata": {...}, "columns": [...], "dtypes": {...}, "history": [...]}
    raw:height_m,raw:force_N,raw:segment_file,derived:force_corrected_N,...
    2.6091745305056630e-05,-4.8e-10,0,...

* line 1: magic and format version;
* line 2: ``# `` + one line of JSON: the :class:`CurveMetadata` fields,
  the column names in file order, their numpy dtypes (e.g. ``"<f8"``) and the
  stage records;
* line 3: CSV header; ``raw:`` columns are the raw data, ``derived:`` the
  derived ones (SI units, named with their unit);
* then one row per point; floats written with 17 significant digits, so that
  :func:`read_curve` returns bit-identical arrays.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .curve import Curve, CurveMetadata
from .errors import ReadError

__all__ = ["MAGIC", "write_curve", "read_curve", "is_export"]

MAGIC = "# nanodrum-curve 1"


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_jsonable(v) for v in obj.tolist()]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_curve(curve: Curve, path) -> Path:
    """Write ``curve`` (raw + derived columns, metadata, history) to ``path``."""
    path = Path(path)
    cols = [("raw", k, v) for k, v in curve.raw.items()] + [("derived", k, v) for k, v in curve.derived.items()]
    names = [f"{kind}:{k}" for kind, k, _ in cols]
    dtypes = {n: np.asarray(v).dtype.str for n, (_, _, v) in zip(names, cols)}
    head = {
        "metadata": _jsonable(curve.metadata.to_dict()),
        "columns": names,
        "dtypes": dtypes,
        "history": _jsonable(list(curve.history)),
    }
    fmts = ["%d" if np.dtype(dtypes[n]).kind in "iub" else "%.17g" for n in names]
    data = [np.asarray(v) for _, _, v in cols]
    lines = [MAGIC, "# " + json.dumps(head, sort_keys=True, allow_nan=False), ",".join(names)]
    for i in range(curve.n_points):
        lines.append(",".join(f % (int(d[i]) if f == "%d" else float(d[i])) for f, d in zip(fmts, data)))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def is_export(path) -> bool:
    """True when ``path`` starts with the export magic line."""
    try:
        with open(path, "rb") as fh:
            return fh.read(len(MAGIC)).decode("ascii", errors="replace") == MAGIC
    except OSError:
        return False


def read_curve(path) -> Curve:
    """Read a file written by :func:`write_curve`."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ReadError(path, str(exc)) from None
    if len(lines) < 4 or lines[0] != MAGIC or not lines[1].startswith("# "):
        raise ReadError(path, "not a nanodrum curve export (magic line or JSON header missing)")
    try:
        head = json.loads(lines[1][2:])
        names = head["columns"]
        dtypes = head["dtypes"]
    except (ValueError, KeyError) as exc:
        raise ReadError(path, f"bad JSON header: {exc}") from None
    if lines[2].split(",") != names:
        raise ReadError(path, "CSV header does not match the JSON header")
    rows = [ln.split(",") for ln in lines[3:] if ln]
    if any(len(r) != len(names) for r in rows):
        raise ReadError(path, "a data row has the wrong number of fields")
    raw, derived = {}, {}
    try:
        for j, name in enumerate(names):
            kind, _, col = name.partition(":")
            dt = np.dtype(dtypes[name])
            if dt.kind not in "iubf":
                raise ValueError(f"unsupported dtype {dt} of column {name}")
            conv = int if dt.kind in "iub" else float
            arr = np.array([conv(r[j]) for r in rows], dtype=dt)
            (raw if kind == "raw" else derived)[col] = arr
    except (ValueError, KeyError, TypeError, OverflowError) as exc:
        raise ReadError(path, f"bad value: {exc}") from None
    meta = CurveMetadata.from_dict(head["metadata"])
    return Curve(raw=raw, metadata=meta, derived=derived, history=tuple(head.get("history", ())))
