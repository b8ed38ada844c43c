"""Calibration: deflection signal -> cantilever deflection (m) -> force (N).

Scope: the linear conversions ``deflection_m = sensitivity_m_per_V *
deflection_V`` and ``force_N = spring_constant_N_per_m * deflection_m`` (and
their inverses), and the stage :func:`calibrate` that applies them to a curve,
with caller overrides taking precedence over the file's metadata.

Sign convention: a positive deflection / force is repulsive (the cantilever
bends away from the sample, as when pressing on it); adhesion is negative.

Raw signal ``force_N`` (afmformats output, calibrated with the file's values
``k_file``, ``s_file``): an override rescales it, ``force = force_file *
(k / k_file) * (s / s_file)`` -- the same result as re-calibrating the
photodiode voltage -- for each factor whose file value is known; when the file
value is unknown (e.g. an AFM Workshop export in nN) the instrument's force is
kept and the override only serves to compute the deflection.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Mapping

import numpy as np

from nanodrum.errors import check_positive

from .curve import Curve
from .errors import MissingMetadataError
from .io_afm import normalize_overrides

__all__ = [
    "volts_to_meters",
    "meters_to_volts",
    "meters_to_newtons",
    "newtons_to_meters",
    "CalibrationRecord",
    "calibrate",
]


def volts_to_meters(deflection_V, sensitivity_m_per_V: float) -> np.ndarray:
    """Photodiode signal (V) -> cantilever deflection (m)."""
    return np.asarray(deflection_V, dtype=float) * check_positive("sensitivity_m_per_V", sensitivity_m_per_V)


def meters_to_volts(deflection_m, sensitivity_m_per_V: float) -> np.ndarray:
    """Cantilever deflection (m) -> photodiode signal (V)."""
    return np.asarray(deflection_m, dtype=float) / check_positive("sensitivity_m_per_V", sensitivity_m_per_V)


def meters_to_newtons(deflection_m, spring_constant_N_per_m: float) -> np.ndarray:
    """Cantilever deflection (m) -> force (N), Hooke's law."""
    return np.asarray(deflection_m, dtype=float) * check_positive("spring_constant_N_per_m", spring_constant_N_per_m)


def newtons_to_meters(force_N, spring_constant_N_per_m: float) -> np.ndarray:
    """Force (N) -> cantilever deflection (m)."""
    return np.asarray(force_N, dtype=float) / check_positive("spring_constant_N_per_m", spring_constant_N_per_m)


@dataclass(frozen=True)
class CalibrationRecord:
    """What :func:`calibrate` did."""

    stage: str
    signal_column: str
    spring_constant_N_per_m: float | None
    sensitivity_m_per_V: float | None
    sources: dict = field(default_factory=dict)
    force_rescale_factor: float = 1.0
    columns_added: tuple = ()

    def to_dict(self) -> dict:
        d = asdict(self)
        d["columns_added"] = list(self.columns_added)
        return d


def _need(value, key, curve: Curve):
    if value is None:
        raise MissingMetadataError(key, curve.metadata.source_path,
                                   f"curve {curve.metadata.curve_index} has no {key}; supply it as an override")
    return value


def calibrate(curve: Curve, overrides: Mapping[str, Any] | None = None) -> tuple[Curve, CalibrationRecord]:
    """Add derived ``force_N`` and, when computable, ``deflection_m`` and ``deflection_V``.

    ``overrides`` may hold ``spring_constant_N_per_m`` and ``sensitivity_m_per_V``
    (they win over the file's metadata).  Raises :class:`MissingMetadataError`
    (naming the key and the file) when the force cannot be computed.
    """
    ov = normalize_overrides(overrides)
    md = curve.metadata
    k_file, s_file = md.spring_constant_N_per_m, md.sensitivity_m_per_V
    k = ov.get("spring_constant_N_per_m", k_file)
    s = ov.get("sensitivity_m_per_V", s_file)
    sources = {
        "spring_constant_N_per_m": "override" if "spring_constant_N_per_m" in ov else md.provenance.get(
            "spring_constant_N_per_m", "file" if k_file is not None else "unknown"),
        "sensitivity_m_per_V": "override" if "sensitivity_m_per_V" in ov else md.provenance.get(
            "sensitivity_m_per_V", "file" if s_file is not None else "unknown"),
    }
    sig = curve.signal_column
    raw = curve.raw[sig]
    factor = 1.0
    cols: dict[str, np.ndarray] = {}
    if sig == "deflection_V":
        s = _need(s, "sensitivity_m_per_V", curve)
        k = _need(k, "spring_constant_N_per_m", curve)
        d_m = volts_to_meters(raw, s)
        cols = {"deflection_m": d_m, "force_N": meters_to_newtons(d_m, k)}
    elif sig == "deflection_m":
        k = _need(k, "spring_constant_N_per_m", curve)
        cols = {"deflection_m": raw.astype(float), "force_N": meters_to_newtons(raw, k)}
        if s is not None:
            cols["deflection_V"] = meters_to_volts(raw, s)
    else:  # force_N
        if k is not None and k_file is not None:
            factor *= k / k_file
        if s is not None and s_file is not None:
            factor *= s / s_file
        force = raw * factor if factor != 1.0 else raw.astype(float)
        cols = {"force_N": force}
        if k is not None:
            cols["deflection_m"] = newtons_to_meters(force, k)
            if s is not None:
                cols["deflection_V"] = meters_to_volts(cols["deflection_m"], s)
    prov = dict(md.provenance)
    prov.update(sources)
    new_md = md.replace(spring_constant_N_per_m=k, sensitivity_m_per_V=s, provenance=prov)
    rec = CalibrationRecord(
        stage="calibration",
        signal_column=sig,
        spring_constant_N_per_m=k,
        sensitivity_m_per_V=s,
        sources=sources,
        force_rescale_factor=float(factor),
        columns_added=tuple(cols),
    )
    return curve.with_derived(rec.to_dict(), metadata=new_md, **cols), rec
