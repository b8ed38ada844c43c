"""Tip position, tip-sample separation and indentation.

Scope: geometry only.  Sign conventions (SI units, metres and newtons):

* ``height_m`` -- piezo height of the cantilever base; it grows when the base
  moves away from the sample (afmformats' convention; the approach has
  decreasing height).
* ``deflection_m`` -- cantilever deflection, positive when the cantilever bends
  away from the sample (repulsive force ``F = k * deflection > 0``); the
  baseline-corrected deflection ``deflection_corrected_m`` is zero off contact.
* ``tip_position_m = height_m + deflection_corrected_m`` -- pressing on a hard
  surface lowers the base by ``dh`` and bends the lever up by ``dh``: the tip
  stays put.
* ``separation_m = tip_position_m - h_c`` with ``h_c`` the contact height
  (where the corrected deflection is zero, so the tip position there equals
  ``h_c``): positive off contact, negative when the tip pushes into the sample.
* ``indentation_m = -separation_m``: positive in contact (depth of the
  membrane deflection under the tip).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from nanodrum.errors import check_finite

from .curve import Curve
from .errors import MissingMetadataError

__all__ = ["tip_position", "SeparationRecord", "add_separation"]


def tip_position(height_m, deflection_m) -> np.ndarray:
    """Tip position (m) from piezo height and cantilever deflection (see module docstring)."""
    return np.asarray(height_m, dtype=float) + np.asarray(deflection_m, dtype=float)


@dataclass(frozen=True)
class SeparationRecord:
    stage: str
    contact_height_m: float | None
    columns_added: tuple

    def to_dict(self) -> dict:
        d = asdict(self)
        d["columns_added"] = list(self.columns_added)
        return d


def add_separation(curve: Curve, contact_height_m: float | None = None) -> tuple[Curve, SeparationRecord]:
    """Add ``tip_position_m`` and, when the contact height is known, ``separation_m`` and ``indentation_m``.

    Needs ``deflection_corrected_m`` (i.e. a known spring constant): raises
    :class:`MissingMetadataError` naming ``spring_constant_N_per_m`` otherwise.
    """
    if "deflection_corrected_m" not in curve.derived:
        raise MissingMetadataError("spring_constant_N_per_m", curve.metadata.source_path,
                                   "the tip position needs the cantilever deflection; supply the spring constant")
    tip = tip_position(curve["height_m"], curve.derived["deflection_corrected_m"])
    cols = {"tip_position_m": tip}
    if contact_height_m is not None:
        hc = check_finite("contact_height_m", contact_height_m)
        cols["separation_m"] = tip - hc
        cols["indentation_m"] = hc - tip
    rec = SeparationRecord(stage="separation", contact_height_m=contact_height_m, columns_added=tuple(cols))
    return curve.with_derived(rec.to_dict(), **cols), rec
