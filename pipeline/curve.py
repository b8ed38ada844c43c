"""The curve model: immutable raw data + metadata, derived columns beside them.

Scope: data containers only (no I/O, no algorithms).

A :class:`Curve` holds

* ``raw``: the columns as read from the file, in SI units, read-only:
  ``height_m`` (piezo height; larger = farther from the sample),
  exactly one deflection signal -- ``deflection_V`` (photodiode, V),
  ``deflection_m`` (cantilever deflection, m) or ``force_N`` (already
  calibrated by the instrument software / afmformats, N) --,
  ``segment_file`` (integer segment number stored in the file, 0 when the file
  has none) and optionally ``time_s``;
* ``metadata``: a frozen :class:`CurveMetadata`;
* ``derived``: columns computed by the stages (``force_N``, ``deflection_m``,
  ``segment``, ``force_corrected_N``, ``separation_m``, ...), read-only too;
* ``history``: the plain-dict records of the stages applied so far.

Stages never modify a curve: they return a new one (``with_derived``) plus a
record.  All arrays are stored as read-only numpy arrays that own their data, so
neither the stage nor the caller can change the raw data by accident.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from .errors import CurveDataError

__all__ = ["SIGNAL_COLUMNS", "CurveMetadata", "Curve", "readonly"]

#: the deflection signals a raw curve may carry (exactly one of them)
SIGNAL_COLUMNS = ("deflection_V", "deflection_m", "force_N")


def readonly(values, dtype=None) -> np.ndarray:
    """Return a read-only 1-D array that owns its data (copied unless it already is one)."""
    arr = np.asarray(values, dtype=dtype)
    if arr.ndim != 1:
        arr = arr.reshape(-1)
    if arr.flags.owndata and not arr.flags.writeable:
        return arr
    arr = np.array(arr, copy=True)
    arr.setflags(write=False)
    return arr


def _json_scalar(value):
    """Convert numpy scalars to Python ones; keep only JSON-able values."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, (bool, int, str)) or value is None:
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    return str(value)


@dataclass(frozen=True)
class CurveMetadata:
    """Metadata of one curve (SI units; ``None`` = unknown).

    ``provenance`` says where each calibration value came from (``"file"``,
    ``"override"``); ``instrument`` keeps the remaining instrument metadata as
    JSON-able scalars (afmformats keys such as ``"speed approach"``).
    """

    source_path: str
    curve_index: int = 0
    spring_constant_N_per_m: float | None = None
    sensitivity_m_per_V: float | None = None
    pore_radius_m: float | None = None
    tip_radius_m: float | None = None
    format: str = ""
    height_channel: str = ""
    provenance: Mapping[str, str] = field(default_factory=dict)
    instrument: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "source_path", str(self.source_path))
        object.__setattr__(self, "curve_index", int(self.curve_index))
        for name in ("spring_constant_N_per_m", "sensitivity_m_per_V", "pore_radius_m", "tip_radius_m"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, float(v))
        object.__setattr__(self, "provenance", MappingProxyType(dict(self.provenance)))
        inst = {str(k): _json_scalar(v) for k, v in dict(self.instrument).items()}
        object.__setattr__(self, "instrument", MappingProxyType(inst))

    def replace(self, **changes) -> "CurveMetadata":
        """Return a copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["provenance"] = dict(self.provenance)
        d["instrument"] = dict(self.instrument)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "CurveMetadata":
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


@dataclass(frozen=True, eq=False)
class Curve:
    """One force-distance curve: read-only raw columns, metadata, derived columns."""

    raw: Mapping[str, np.ndarray]
    metadata: CurveMetadata
    derived: Mapping[str, np.ndarray] = field(default_factory=dict)
    history: tuple = ()

    def __post_init__(self):
        raw = {str(k): readonly(v) for k, v in dict(self.raw).items()}
        derived = {str(k): readonly(v) for k, v in dict(self.derived).items()}
        if "height_m" not in raw:
            raise CurveDataError(f"{self.metadata.source_path}: raw column 'height_m' is missing")
        signals = [c for c in SIGNAL_COLUMNS if c in raw]
        if len(signals) != 1:
            raise CurveDataError(
                f"{self.metadata.source_path}: expected exactly one raw signal of {SIGNAL_COLUMNS}, got {signals}"
            )
        n = raw["height_m"].size
        if "segment_file" not in raw:
            raw["segment_file"] = readonly(np.zeros(n, dtype=np.int64))
        for name, arr in list(raw.items()) + list(derived.items()):
            if arr.size != n:
                raise CurveDataError(
                    f"{self.metadata.source_path}: column {name!r} has {arr.size} points, 'height_m' has {n}"
                )
        if n == 0:
            raise CurveDataError(f"{self.metadata.source_path}: the curve has no points")
        object.__setattr__(self, "raw", MappingProxyType(raw))
        object.__setattr__(self, "derived", MappingProxyType(derived))
        object.__setattr__(self, "history", tuple(dict(r) for r in self.history))

    # -- access -------------------------------------------------------------
    @property
    def n_points(self) -> int:
        return int(self.raw["height_m"].size)

    @property
    def signal_column(self) -> str:
        """Name of the raw deflection signal: one of :data:`SIGNAL_COLUMNS`."""
        return next(c for c in SIGNAL_COLUMNS if c in self.raw)

    @property
    def columns(self) -> tuple[str, ...]:
        return tuple(self.raw) + tuple(c for c in self.derived if c not in self.raw)

    def __contains__(self, name: str) -> bool:
        return name in self.derived or name in self.raw

    def __getitem__(self, name: str) -> np.ndarray:
        """A derived column if present, else the raw one (KeyError otherwise)."""
        if name in self.derived:
            return self.derived[name]
        if name in self.raw:
            return self.raw[name]
        raise KeyError(f"{name!r} is not a column of this curve (columns: {', '.join(self.columns)})")

    @property
    def label(self) -> str:
        """``path#index``, for messages."""
        return f"{self.metadata.source_path}#{self.metadata.curve_index}"

    # -- new curves ---------------------------------------------------------
    def with_derived(self, record: Mapping[str, Any] | None = None, metadata: CurveMetadata | None = None,
                     **columns) -> "Curve":
        """Return a new curve with derived ``columns`` added/replaced and ``record`` appended."""
        derived = dict(self.derived)
        derived.update(columns)
        history = self.history + ((dict(record),) if record is not None else ())
        return Curve(raw=self.raw, metadata=metadata or self.metadata, derived=derived, history=history)
