"""Fit data from processed curves: indentation, force, noise, geometry (SI).

Scope: from a :class:`pipeline.process.ProcessedCurve` take the approach points
(``indentation_m``, ``force_corrected_N``), the baseline noise ``noise_N``, the
spring constant and the tip and pore radii (metadata, or arguments that win),
and select the fit window: from ``pre_contact_m`` before the pipeline's contact
point (default: the largest of 5 contact uncertainties, the contact part's
length and 10 % of the approach height range — the pipeline's contact can be
late on weak curves; the fit's contact offset then recovers it) up to
``max_indentation_m`` (default: all contact points below 90 % of the theory's
domain limit R_pore²/(2R_tip); the parabolic-tip model is best at small
indentation, so a smaller window is often wise).  Points beyond the domain are
counted in ``n_excluded_domain``, never silently fitted.

``push_m`` is the piezo push ``h_c - h`` of the same points (the fits' default
abscissa: unlike the indentation it carries no deflection noise; see
:mod:`pipeline.fitting.strategies`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import MissingMetadataError
from ..segments import segment_mask
from .models import max_indentation_m as _domain_limit

__all__ = ["FitData", "fit_data_from_processed", "NoContactError"]


class NoContactError(Exception):
    """The curve has no contact (does not indent); carries the pipeline's message."""


@dataclass(frozen=True, eq=False)
class FitData:
    curve_id: str
    indentation_m: np.ndarray
    force_N: np.ndarray
    noise_N: float
    spring_constant_N_per_m: float | None
    tip_radius_m: float | None
    pore_radius_m: float | None
    contact_uncertainty_m: float = 0.0
    n_excluded_domain: int = 0
    info: dict = field(default_factory=dict)
    push_m: np.ndarray | None = None      # piezo push h_c - h [m]; None: x + F/k_c
    # covariance of the subtracted baseline's error (offset at the contact height h_c, tilt):
    # (var offset N², cov N²/m, var tilt N²/m²); its error adds offset − tilt·push to every force.
    # The fits carry it as nuisance parameters with this Gaussian prior; None: not known, not carried
    baseline_covariance: tuple | None = None

    @property
    def piezo_push_m(self) -> np.ndarray:
        """The piezo push u = h_c - h = x + F/k_c [m] (``push_m``, else from the indentation and force)."""
        if self.push_m is not None:
            return self.push_m
        if not self.spring_constant_N_per_m:
            raise ValueError(f"{self.curve_id}: the piezo push needs the spring constant")
        return self.indentation_m + self.force_N / self.spring_constant_N_per_m

    @property
    def n_points(self) -> int:
        return int(self.indentation_m.size)

    def with_geometry(self, **kw) -> "FitData":
        import dataclasses
        return dataclasses.replace(self, **kw)

    def scaled_force(self, factor: float) -> "FitData":
        """Forces and noise times ``factor`` (a different spring constant; indentation unchanged)."""
        import dataclasses
        k = None if self.spring_constant_N_per_m is None else self.spring_constant_N_per_m * factor
        b = None if self.baseline_covariance is None else tuple(c * factor**2 for c in self.baseline_covariance)
        return dataclasses.replace(self, force_N=self.force_N * factor, noise_N=self.noise_N * factor,
                                   spring_constant_N_per_m=k, baseline_covariance=b)


def fit_data_from_processed(pc, tip_radius_m: float | None = None, pore_radius_m: float | None = None,
                            max_indentation_m: float | None = None, pre_contact_m: float | None = None,
                            include_retract: bool = False, curve_id: str | None = None) -> FitData:
    """Build :class:`FitData` from a processed curve (raises :class:`NoContactError` without contact)."""
    c = pc.curve
    md = c.metadata
    cid = curve_id or c.label
    if not pc.contact.ok or "indentation_m" not in c.derived:
        raise NoContactError(f"{cid}: no contact ({pc.contact.status}: {pc.contact.message or 'no indentation'})")
    tip = tip_radius_m if tip_radius_m is not None else md.tip_radius_m
    pore = pore_radius_m if pore_radius_m is not None else md.pore_radius_m
    for name, v in (("tip_radius_m", tip), ("pore_radius_m", pore)):
        if v is None:
            raise MissingMetadataError(name, md.source_path, "the theory needs the tip and pore radii")
    mask = segment_mask(c, "approach")
    if include_retract:
        mask = mask | segment_mask(c, "retract")
    x = np.asarray(c.derived["indentation_m"], dtype=float)[mask]
    f = np.asarray(c.derived["force_corrected_N"], dtype=float)[mask]
    push = float(pc.contact.height_m) - np.asarray(c["height_m"], dtype=float)[mask]
    u = float(pc.contact.uncertainty_m or 0.0)
    x_top = float(np.max(x))
    if x_top <= 0:
        raise NoContactError(f"{cid}: no indentation (max indentation {x_top:.3g} m)")
    limit = 0.9 * _domain_limit(tip, pore)
    top = min(max_indentation_m if max_indentation_m is not None else np.inf, limit)
    span = float(np.ptp(np.asarray(c["height_m"], dtype=float)[segment_mask(c, "approach")]))
    pre = pre_contact_m if pre_contact_m is not None else max(5.0 * u, min(x_top, top), 0.1 * span)
    sel = (x > -pre) & (x <= top)
    n_dom = int(np.count_nonzero(x > limit))
    return FitData(curve_id=cid, indentation_m=x[sel], force_N=f[sel], noise_N=float(pc.baseline.noise_N),
                   spring_constant_N_per_m=md.spring_constant_N_per_m, tip_radius_m=float(tip),
                   pore_radius_m=float(pore), contact_uncertainty_m=u, n_excluded_domain=n_dom, push_m=push[sel],
                   info={"source_path": md.source_path, "pre_contact_m": pre, "max_indentation_m": top,
                         "n_contact_points": int(np.count_nonzero(x[sel] > 0))},
                   baseline_covariance=_baseline_covariance(pc.baseline, float(pc.contact.height_m)))


def _baseline_covariance(bl, contact_height_m):
    """(var offset at the contact height, cov, var tilt) of the baseline record; None when unknown."""
    try:
        va, vb = float(bl.offset_stderr_N) ** 2, float(bl.slope_stderr_N_per_m) ** 2
        cab = float(bl.offset_slope_covariance_N2_per_m)
        lever = contact_height_m - float(bl.reference_height_m)
    except (AttributeError, TypeError, ValueError):
        return None
    if not all(np.isfinite(v) for v in (va, vb, cab, lever)) or not (va > 0 and vb > 0):
        return None
    # offset at h_c: a + b (h_c - h_ref); the error along the curve is offset(h_c) + b (h - h_c) = offset - b·push
    return (va + 2.0 * lever * cab + lever * lever * vb, cab + lever * vb, vb)
