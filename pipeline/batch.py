"""Batch processing of a folder, a glob pattern, a file (force map) or a list of them.

Scope: expand the inputs, read every file, process every curve with
:func:`pipeline.process.process_curve`, and return one :class:`CurveReport` per
curve -- or one per file when the file cannot be read.  A failure of one file
or curve is recorded (status ``"error"``, the exception's type and message) and
the batch goes on; a curve without contact has status ``"no_contact"``.  Input
files are only read, never written.

Streaming (force maps of 10 000 curves): :func:`run_batch` returns every report
in a list and :func:`pipeline.reading.read_curves` materialises every curve of a
file.  :func:`stream_batch` instead reads one curve at a time
(:func:`iter_file_curves`; afmformats datasets are converted one by one, so only
the current curve's columns are held), processes and optionally fits it
(:class:`FitSpec`), writes its report as one JSON line to ``sink`` and drops
it: memory does not grow with the number of curves.  :func:`stream_curves` does
the same for any iterable of :class:`pipeline.curve.Curve`.
"""

from __future__ import annotations

import gc
import glob as _glob
import json
import math
import time
from collections import deque
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np

from .reading import read_curves, supported_suffixes
from .process import ProcessOptions, process_curve

__all__ = ["process_file", "CurveReport", "collect_inputs", "run_batch", "FitSpec", "iter_file_curves",
           "process_one", "stream_curves", "stream_batch", "StreamSummary"]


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


@dataclass(frozen=True)
class FitSpec:
    """The per-curve fit of a batch (picklable): :func:`pipeline.fitting.strategies.fit_processed`
    with ``strategy`` (``"tension"``: σ with κ = ``bending_rigidity_J`` fixed; ``"kappa"``: κ with
    σ = ``tension_N_per_m`` fixed; ``"slope"``: apparent spring constant) and ``theory``."""

    strategy: str = "tension"
    theory: str = "linear"
    bending_rigidity_J: float | None = 1e-19
    tension_N_per_m: float | None = None
    profile: str = "never"

    def kwargs(self) -> dict:
        kw: dict = {"profile": self.profile}
        if self.strategy == "tension":
            kw["bending_rigidity_J"] = self.bending_rigidity_J
        elif self.strategy == "kappa":
            kw["tension_N_per_m"] = self.tension_N_per_m
        if self.strategy == "slope":
            kw.pop("profile")
        return kw


def _fit_summary(rec) -> dict:
    keys = ("strategy", "model", "status", "message", "tension_N_per_m", "tension_N_per_m_stderr",
            "bending_rigidity_J", "bending_rigidity_J_stderr", "apparent_spring_constant_N_per_m",
            "apparent_spring_constant_N_per_m_stderr", "redchi", "nfev", "elapsed_s")
    d = rec.to_dict()
    return {k: d.get(k) for k in keys}


def process_one(curve, options: ProcessOptions | None = None, fit: FitSpec | None = None,
                path=None) -> CurveReport:
    """The report of one curve (processing, then the optional fit); never raises for an ``Exception``."""
    opt = options or ProcessOptions()
    src = path if path is not None else curve.metadata.source_path
    try:
        pc = process_curve(curve, opt)
    except Exception as exc:  # recorded, the batch goes on
        return _err(src, curve.metadata.curve_index, exc)
    status = "ok" if pc.contact.ok else pc.contact.status
    result = pc.to_dict()
    if fit is not None and pc.contact.ok:
        try:
            from .fitting.strategies import fit_processed
            rec = fit_processed(pc, fit.strategy, fit.theory, **fit.kwargs())
            result["fit"] = _fit_summary(rec)
        except Exception as exc:  # the fit failed: recorded in the report, the batch goes on
            result["fit"] = {"status": "error", "message": f"{type(exc).__name__}: {exc}"}
    return CurveReport(str(src), curve.metadata.curve_index, status, message=pc.contact.message, result=result)


def process_file(path, options: ProcessOptions | None = None, text_config: Any = None,
                 fit: FitSpec | None = None) -> list[CurveReport]:
    """Reports for every curve of one file; never raises for an ``Exception`` of the file or a curve.

    A module-level function of picklable arguments, so that it can run in another
    process or on a distributed worker.  ``fit``: optional per-curve fit
    (the report's ``result["fit"]``)."""
    opt = options or ProcessOptions()
    reports: list[CurveReport] = []
    try:
        curves = read_curves(path, opt.overrides, text_config)
    except Exception as exc:  # recorded, the batch goes on
        return [_err(path, None, exc)]
    for curve in curves:
        reports.append(process_one(curve, opt, fit, path))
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


# ------------------------------------------------------------------ streaming
_PASS_THROUGH = (KeyboardInterrupt, SystemExit, GeneratorExit)


def _afmformats_guard(path: Path):
    """The guard of :func:`pipeline.io_afm._load` (afmformats quiet, its errors as ReadError)."""
    from .io_afm import afmformats_guard
    return afmformats_guard(path)


def _afm_columns(path: Path, fd) -> dict:
    """One dataset materialised (the same dict :func:`pipeline.io_afm._load` builds per dataset)."""
    with _afmformats_guard(path):
        return {"columns": {c: np.asarray(fd[c]) for c in fd.columns}, "metadata": dict(fd.metadata)}


def _iter_afm(path: Path, overrides) -> Iterator:
    """:func:`pipeline.io_afm.read_afm`, one curve at a time (same curves, same errors).

    The calibration probe (which values the file lacks) reads only the first
    dataset; then the datasets are materialised and converted one by one (columns
    stay lazy where the format allows, e.g. JPK maps)."""
    import afmformats

    from .errors import ReadError, UnsupportedFormatError
    from .io_afm import _is_missing_meta, _to_curve, missing_metadata_override, normalize_overrides

    ov = normalize_overrides(overrides)
    if path.suffix not in afmformats.formats.formats_by_suffix:
        raise UnsupportedFormatError(path, f"afmformats has no reader for suffix {path.suffix!r}")

    def opened(meta_override):
        with _afmformats_guard(path):
            ds = afmformats.load_data(path, meta_override=dict(meta_override), modality="force-distance")
            return ds, (_afm_columns(path, ds[0]) if len(ds) else None)

    provenance: dict[str, str] = {}
    try:
        datasets, first = opened({})
    except _PASS_THROUGH + (ReadError,):
        raise
    except BaseException as exc:  # afmformats MissingMetaDataError (as in read_afm)
        if not _is_missing_meta(exc):
            raise
        meta_override, provenance = missing_metadata_override(path, exc, ov)
        datasets, first = opened(meta_override)
    if first is None:
        raise ReadError(path, "afmformats found no force-distance curve in the file")
    yield _to_curve(path, 0, first, ov, provenance)
    del first
    for index in range(1, len(datasets)):
        yield _to_curve(path, index, _afm_columns(path, datasets[index]), ov, provenance)


def iter_file_curves(path, overrides=None, text_config: Any = None) -> Iterator:
    """The curves of one file, one at a time (the dispatch of :func:`pipeline.reading.read_curves`).

    Errors of the file are raised when iteration starts (or, for a damaged
    dataset of a force map, when that dataset is reached)."""
    from .errors import ReadError
    from .io_afm import normalize_overrides
    from .io_export import is_export
    from .reading import TEXT_SUFFIXES

    path = Path(path)
    normalize_overrides(overrides)
    if not path.is_file():
        raise ReadError(path, "no such file")
    if is_export(path) or (text_config is not None and path.suffix.lower() in TEXT_SUFFIXES):
        yield from read_curves(path, overrides, text_config)  # one curve per file
        return
    yield from _iter_afm(path, overrides)


@dataclass
class StreamSummary:
    """What a streaming batch did (the reports themselves are in the sink)."""

    n_reports: int = 0
    by_status: dict = field(default_factory=dict)
    fit_by_status: dict = field(default_factory=dict)
    elapsed_s: float = 0.0
    sink: str | None = None

    @property
    def curves_per_s(self) -> float:
        return self.n_reports / self.elapsed_s if self.elapsed_s > 0 else math.nan

    def to_dict(self) -> dict:
        d = asdict(self)
        d["curves_per_s"] = self.curves_per_s
        return d


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


#: a full garbage collection after this many reports: the per-curve fit leaves reference cycles
#: (lmfit parameters and their asteval interpreter), which would otherwise pile up between the
#: interpreter's rare full collections and make the peak memory depend on N
GC_EVERY = 100


class _Sink:
    """JSON Lines file (one report a line, flushed per line) or a callable taking a CurveReport."""

    def __init__(self, sink, gc_every: int | None = GC_EVERY):
        self.gc_every = gc_every
        self.fn, self.fh, self.name = None, None, None
        if callable(sink):
            self.fn = sink
        elif sink is not None:
            self.name = str(sink)
            Path(sink).parent.mkdir(parents=True, exist_ok=True)
            self.fh = open(sink, "w", encoding="utf-8")

    def __call__(self, rep: CurveReport, summary: StreamSummary):
        summary.n_reports += 1
        summary.by_status[rep.status] = summary.by_status.get(rep.status, 0) + 1
        fs = (rep.result or {}).get("fit", {}).get("status") if rep.result else None
        if fs is not None:
            summary.fit_by_status[fs] = summary.fit_by_status.get(fs, 0) + 1
        if self.fn is not None:
            self.fn(rep)
        elif self.fh is not None:
            self.fh.write(json.dumps(rep.to_dict(), default=_json_default) + "\n")
            self.fh.flush()
        if self.gc_every and summary.n_reports % self.gc_every == 0:
            gc.collect()

    def close(self):
        if self.fh is not None:
            self.fh.close()


def stream_curves(curves: Iterable, sink=None, options: ProcessOptions | None = None,
                  fit: FitSpec | None = None) -> StreamSummary:
    """Process (and fit) each curve of ``curves`` (any iterable, e.g. a generator) and write its
    report to ``sink`` at once (a JSON Lines path, a callable, or None to count only); nothing is
    kept per curve, so memory stays flat however many curves the iterable yields."""
    opt = options or ProcessOptions()
    out = _Sink(sink)
    summary = StreamSummary(sink=out.name)
    t0 = time.perf_counter()
    try:
        for curve in curves:
            out(process_one(curve, opt, fit), summary)
            del curve
    finally:
        out.close()
        summary.elapsed_s = time.perf_counter() - t0
    return summary


def _file_reports(path, opt, text_config, fit) -> Iterator[CurveReport]:
    try:
        for curve in iter_file_curves(path, opt.overrides, text_config):
            yield process_one(curve, opt, fit, path)
    except Exception as exc:  # the file (or a later dataset of it) could not be read
        yield _err(path, None, exc)


def stream_batch(source, sink=None, options: ProcessOptions | None = None, text_config: Any = None,
                 recursive: bool = False, fit: FitSpec | None = None, executor=None,
                 max_in_flight: int | None = None) -> StreamSummary:
    """:func:`run_batch` streamed: reports written to ``sink`` (see :func:`stream_curves`) in input
    order, one curve read at a time.

    With an ``executor`` (``submit(fn, *args)``: concurrent.futures or a Dask
    client) files are the unit of work (:func:`process_file`, with ``fit``) and at
    most ``max_in_flight`` (default 4 × the executor's workers, else 8) files are
    submitted ahead of the one being written, so memory is bounded by that window,
    not by the number of files."""
    opt = options or ProcessOptions()
    paths = collect_inputs(source, recursive=recursive)
    out = _Sink(sink)
    summary = StreamSummary(sink=out.name)
    t0 = time.perf_counter()
    try:
        if executor is None:
            for p in paths:
                for rep in _file_reports(p, opt, text_config, fit):
                    out(rep, summary)
        else:
            window = max_in_flight or 4 * int(getattr(executor, "_max_workers", 2) or 2)
            pending: deque = deque()
            it = iter(paths)

            def top_up():
                while len(pending) < window:
                    p = next(it, None)
                    if p is None:
                        return
                    pending.append((p, executor.submit(process_file, p, opt, text_config, fit)))

            top_up()
            while pending:
                p, fut = pending.popleft()
                try:
                    reps = fut.result()
                except Exception as exc:  # a worker lost: recorded, the batch goes on
                    reps = [_err(p, None, exc)]
                del fut
                top_up()
                for rep in reps:
                    out(rep, summary)
    finally:
        out.close()
        summary.elapsed_s = time.perf_counter() - t0
    return summary
