"""Batch processing of a folder, a glob pattern, a file (force map) or a list of them.

Scope: expand the inputs, read every file, process every curve with
:func:`pipeline.process.process_curve`, and return one :class:`CurveReport` per
curve -- or one per file when the file cannot be read.  A failure of one file
or curve is recorded (status ``"error"``, the exception's type and message) and
the batch goes on; a curve without contact has status ``"no_contact"``.  Input
files are only read, never written.
"""

from __future__ import annotations

import glob as _glob
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable

from .reading import read_curves, supported_suffixes
from .process import ProcessOptions, process_curve

__all__ = ["process_file", "CurveReport", "collect_inputs", "run_batch"]


@dataclass(frozen=True)
class CurveReport:
    """Outcome of one curve (``curve_index`` is None when the file itself failed)."""

    source_path: str
    curve_index: int | None
    status: str
    error_type: str = ""
    message: str = ""
    result: dict | None = field(default=None)

    @property
    def ok(self) -> bool:
        return self.status != "error"

    def to_dict(self) -> dict:
        return asdict(self)


def collect_inputs(source: str | Path | Iterable[str | Path], recursive: bool = False) -> list[Path]:
    """Files named by ``source``: a folder (files with supported suffixes, sorted),
    a glob pattern, a file, or an iterable of those.  Order: as given, then sorted."""
    if isinstance(source, (str, Path)):
        sources = [source]
    else:
        sources = list(source)
    out: list[Path] = []
    suffixes = set(supported_suffixes())
    for src in sources:
        p = Path(src)
        if p.is_dir():
            it = p.rglob("*") if recursive else p.iterdir()
            out.extend(sorted(f for f in it if f.is_file() and f.suffix in suffixes))
        elif any(ch in str(src) for ch in "*?["):
            out.extend(sorted(Path(f) for f in _glob.glob(str(src), recursive=recursive) if Path(f).is_file()))
        else:
            out.append(p)
    return out


def _err(path, index, exc: BaseException) -> CurveReport:
    return CurveReport(str(path), index, "error", type(exc).__name__, str(exc))


def process_file(path, options: ProcessOptions | None = None, text_config: Any = None) -> list[CurveReport]:
    """Reports for every curve of one file; never raises for an ``Exception`` of the file or a curve.

    A module-level function of picklable arguments, so that it can run in another
    process or on a distributed worker."""
    opt = options or ProcessOptions()
    reports: list[CurveReport] = []
    try:
        curves = read_curves(path, opt.overrides, text_config)
    except Exception as exc:  # recorded, the batch goes on
        return [_err(path, None, exc)]
    for curve in curves:
        try:
            pc = process_curve(curve, opt)
        except Exception as exc:  # recorded, the batch goes on
            reports.append(_err(path, curve.metadata.curve_index, exc))
            continue
        status = "ok" if pc.contact.ok else pc.contact.status
        reports.append(CurveReport(str(path), curve.metadata.curve_index, status,
                                   message=pc.contact.message, result=pc.to_dict()))
    return reports


def run_batch(source, options: ProcessOptions | None = None, text_config: Any = None,
              recursive: bool = False, executor=None) -> list[CurveReport]:
    """Process every curve of ``source``; never stops on an ``Exception`` of one file/curve.

    ``executor``: None (in this process), or anything with ``submit(fn, *args)``
    returning futures with ``result()`` — a ``concurrent.futures`` executor or a
    ``dask.distributed.Client`` (optional dependency ``nanodrum[dask]``).  Files
    are the unit of work; reports come back in input order, identical to the
    local run.
    """
    opt = options or ProcessOptions()
    paths = collect_inputs(source, recursive=recursive)
    if executor is None:
        return [r for p in paths for r in process_file(p, opt, text_config)]
    futures = [executor.submit(process_file, p, opt, text_config) for p in paths]
    reports: list[CurveReport] = []
    for p, fut in zip(paths, futures):
        try:
            reports.extend(fut.result())
        except Exception as exc:  # a worker lost: recorded, the batch goes on
            reports.append(_err(p, None, exc))
    return reports
