"""Reader for every force-distance format afmformats knows (I/O module).

Scope: JPK (.jpk-force, .jpk-force-map, .jpk-qi-data, .jpk-qi-series), Asylum
Igor binary waves (.ibw), AFM Workshop CSV (.csv), NT-MDT Nova text exports
(.txt) and afmformats' own TSV (.tab) / HDF5 (.h5) exports, all through
``afmformats.load_data``.  Each curve of a file (a force map holds several)
becomes one :class:`pipeline.curve.Curve`.

What a curve gets from afmformats
---------------------------------
* ``height_m``: ``"height (piezo)"`` when the file has it, else
  ``"height (measured)"`` (AFM Workshop, NT-MDT); the choice is stored in
  ``metadata.height_channel``.  afmformats' convention, kept here: the height
  grows when the cantilever base moves away from the sample.
* ``force_N``: afmformats' calibrated ``"force"`` column (raw signal), computed
  with the file's spring constant and sensitivity.  Re-calibration with other
  values is done by :func:`pipeline.calibration.calibrate`.
* ``segment_file``: afmformats' ``"segment"`` column (0 = approach, 1 = retract,
  more for dwell segments); ``time_s`` when present.
* metadata: ``spring constant`` and ``sensitivity`` (``None`` when the file has
  none, e.g. AFM Workshop force exports) and the other scalar metadata.

Missing calibration
-------------------
Some loaders refuse to compute a force without spring constant and/or
sensitivity (JPK files without them, AFM Workshop deflection-in-volt exports,
NT-MDT text).  Then the values named by afmformats must be given in
``overrides`` (keys ``spring_constant_N_per_m``, ``sensitivity_m_per_V``);
otherwise :class:`MissingMetadataError` names the first missing key and the
file.  NT-MDT Nova exports the deflection in nA and displays the sensitivity
in nm/V; afmformats multiplies the exported number by 1e-9 and expects m/A.
Here the sensitivity is given per exported unit (m/V, e.g. 61 nm/V), i.e. it is
passed to afmformats multiplied by 1e9.

afmformats' exceptions derive from ``BaseException``: they are caught at this
boundary (``KeyboardInterrupt``, ``SystemExit`` and ``GeneratorExit`` are
re-raised) and turned into :class:`ReadError` / :class:`MissingMetadataError`.
"""

from __future__ import annotations

import logging
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .curve import Curve, CurveMetadata
from .errors import MissingMetadataError, ReadError, UnsupportedFormatError

__all__ = ["AFMFORMATS_KEYS", "afmformats_suffixes", "read_afm", "normalize_overrides"]

#: pipeline metadata name -> afmformats metadata key
AFMFORMATS_KEYS = {
    "spring_constant_N_per_m": "spring constant",
    "sensitivity_m_per_V": "sensitivity",
}
_OVERRIDE_KEYS = ("spring_constant_N_per_m", "sensitivity_m_per_V", "pore_radius_m", "tip_radius_m")
_PASS_THROUGH = (KeyboardInterrupt, SystemExit, GeneratorExit)


def normalize_overrides(overrides: Mapping[str, Any] | None) -> dict[str, float]:
    """Check caller overrides: known keys only, positive finite floats; ``None`` values dropped."""
    from nanodrum.errors import InputError, check_positive

    from .errors import MetadataOverrideError

    out: dict[str, float] = {}
    for key, value in dict(overrides or {}).items():
        if key not in _OVERRIDE_KEYS:
            raise MetadataOverrideError(f"unknown metadata override {key!r}; known: {', '.join(_OVERRIDE_KEYS)}")
        if value is None:
            continue
        try:
            out[key] = check_positive(key, value)
        except InputError as exc:
            raise MetadataOverrideError(str(exc)) from None
    return out


def afmformats_suffixes() -> tuple[str, ...]:
    """File suffixes afmformats has a reader for (e.g. ``'.jpk-force'``)."""
    import afmformats

    return tuple(sorted(afmformats.formats.formats_by_suffix))


def _is_missing_meta(exc: BaseException) -> bool:
    import afmformats

    return isinstance(exc, afmformats.errors.MissingMetaDataError)


def _is_ntmdt(path: Path) -> bool:
    """True when afmformats reads ``path`` with its NT-MDT Nova text recipe."""
    import afmformats

    if path.suffix != ".txt":
        return False
    try:
        return afmformats.formats.get_recipe(path).descr == "exported by NT-MDT Nova"
    except _PASS_THROUGH:
        raise
    except BaseException:  # afmformats errors derive from BaseException
        return False


@contextmanager
def afmformats_guard(path: Path):
    """afmformats quietly (no logged tracebacks — it logs one for every failure it re-raises — no
    warnings) and its errors as :class:`ReadError`; a missing-metadata error (handled by the caller with
    the overrides) and interrupts pass through."""
    log = logging.getLogger("afmformats")
    old_level = log.level
    try:
        log.setLevel(logging.CRITICAL)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    except _PASS_THROUGH + (ReadError,):
        raise
    except BaseException as exc:  # afmformats errors derive from BaseException
        if _is_missing_meta(exc):
            raise
        raise ReadError(path, f"{type(exc).__name__}: {exc}") from None
    finally:
        log.setLevel(old_level)


def _load(path: Path, meta_override: dict) -> list[dict]:
    """afmformats.load_data, fully materialised (lazy columns read inside the guard)."""
    import afmformats

    with afmformats_guard(path):
        datasets = afmformats.load_data(path, meta_override=dict(meta_override), modality="force-distance")
        out = [{"columns": {c: np.asarray(fd[c]) for c in fd.columns}, "metadata": dict(fd.metadata)}
               for fd in datasets]
    if not out:
        raise ReadError(path, "afmformats found no force-distance curve in the file")
    return out


def missing_metadata_override(path: Path, exc: BaseException, ov: dict) -> tuple[dict, dict]:
    """From afmformats' MissingMetaDataError: (afmformats meta override, provenance) built from the
    overrides ``ov``; raises :class:`MissingMetadataError` naming the keys that no override supplies."""
    inverse = {v: k for k, v in AFMFORMATS_KEYS.items()}
    missing = [inverse.get(str(k), str(k)) for k in getattr(exc, "meta_keys", [])]
    absent = [key for key in missing if key not in ov]
    if absent:
        names = " and ".join(repr(AFMFORMATS_KEYS.get(k, k)) for k in absent)
        raise MissingMetadataError(
            absent[0], path, f"the file has no {names}; supply {' and '.join(absent)} as override(s)", keys=absent
        ) from None
    meta_override = {AFMFORMATS_KEYS[k]: ov[k] for k in missing}
    if "sensitivity" in meta_override and _is_ntmdt(path):  # see module docstring
        meta_override["sensitivity"] = meta_override["sensitivity"] * 1e9
    return meta_override, {k: "override" for k in missing}


def read_afm(path, overrides: Mapping[str, Any] | None = None) -> list[Curve]:
    """Read all force-distance curves of an instrument file.

    ``overrides`` (pipeline names, SI) supply calibration values the file lacks
    (only those are passed to afmformats; values the file has are re-applied by
    :func:`pipeline.calibration.calibrate`) and ``pore_radius_m`` /
    ``tip_radius_m``.  Raises :class:`ReadError`, :class:`UnsupportedFormatError`
    or :class:`MissingMetadataError`.
    """
    import afmformats

    path = Path(path)
    ov = normalize_overrides(overrides)
    if not path.is_file():
        raise ReadError(path, "no such file")
    if path.suffix not in afmformats.formats.formats_by_suffix:
        raise UnsupportedFormatError(path, f"afmformats has no reader for suffix {path.suffix!r}")
    provenance: dict[str, str] = {}
    try:
        datasets = _load(path, {})
    except _PASS_THROUGH:
        raise
    except ReadError:
        raise
    except BaseException as exc:  # afmformats MissingMetaDataError
        meta_override, provenance = missing_metadata_override(path, exc, ov)
        datasets = _load(path, meta_override)
    curves = []
    for index, ds in enumerate(datasets):
        curves.append(_to_curve(path, index, ds, ov, provenance))
    return curves


def _to_curve(path: Path, index: int, ds: dict, ov: dict, provenance: dict) -> Curve:
    cols, md = ds["columns"], ds["metadata"]
    if "force" not in cols:
        raise ReadError(path, f"curve {index}: afmformats returned no 'force' column")
    if "height (piezo)" in cols:
        hchan = "height (piezo)"
    elif "height (measured)" in cols:
        hchan = "height (measured)"
    else:
        raise ReadError(path, f"curve {index}: no height column (got {sorted(cols)})")
    raw = {
        "height_m": np.asarray(cols[hchan], dtype=float),
        "force_N": np.asarray(cols["force"], dtype=float),
        "segment_file": np.asarray(cols.get("segment", np.zeros(len(cols["force"]))), dtype=np.int64),
    }
    if "time" in cols:
        raw["time_s"] = np.asarray(cols["time"], dtype=float)
    for name, arr in raw.items():
        if name != "segment_file" and not np.all(np.isfinite(arr)):
            raise ReadError(path, f"curve {index}: column {name} has non-finite values")
    k = md.get("spring constant")
    s = md.get("sensitivity")
    if s is not None and provenance.get("sensitivity_m_per_V") == "override" and _is_ntmdt(path):
        s = s * 1e-9
    prov = {
        "spring_constant_N_per_m": provenance.get("spring_constant_N_per_m", "file" if k is not None else "unknown"),
        "sensitivity_m_per_V": provenance.get("sensitivity_m_per_V", "file" if s is not None else "unknown"),
    }
    instrument = {k_: v for k_, v in md.items() if k_ not in ("path", "spring constant", "sensitivity")}
    meta = CurveMetadata(
        source_path=str(path),
        curve_index=index,
        spring_constant_N_per_m=k,
        sensitivity_m_per_V=s,
        pore_radius_m=ov.get("pore_radius_m"),
        tip_radius_m=ov.get("tip_radius_m"),
        format=str(md.get("format", "afmformats")),
        height_channel=hchan,
        provenance=prov,
        instrument=instrument,
    )
    return Curve(raw=raw, metadata=meta)
