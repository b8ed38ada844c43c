"""Plain result records of the fits (JSON/CSV-serialisable).

One :class:`FitRecord` per fit.  Physical results in base SI units:
``tension_N_per_m``, ``bending_rigidity_J``, ``adhesion_J_per_m2`` (0 and fixed
until the adhesive branches exist), ``apparent_spring_constant_N_per_m`` (the
small-indentation slope dF/dh0, the combination a near-linear curve determines),
each with ``_stderr`` (statistical, from the fit covariance), ``_fixed``,
optional ``_lower``/``_upper`` (profile-likelihood interval at
``interval_level``) and ``_sys_stderr`` (systematic: Monte Carlo over the stated
uncertainties of spring constant, tip and pore radius; reported separately).

When the adhesive fit's adhesion choice rejects w (the w = 0 theory is reported), σ of that theory is biased if
the truth has a small w the data cannot tell from 0: ``tension_model_lower_N_per_m`` /
``tension_model_upper_N_per_m`` bound σ over every w the data do not exclude (up to ``adhesion_upper_J_per_m2``),
its stderr included; ``model_interval_message`` says how they were found, or why they were not.

``status`` is one of ``"ok"``, ``"degenerate"`` (σ and κ not separately
determined: see ``determined``), ``"at_bound"``, ``"no_uncertainty"``,
``"not_converged"``, ``"no_contact"``, ``"failed"``, ``"poor_fit"`` (redchi far above 1 —
:func:`pipeline.fitting.strategies.redchi_check` — a wrong minimum, or the model or the noise estimate
inadequate: the numbers are not a result); ``success`` is True only for
``"ok"``.  ``message`` says why in words.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from dataclasses import dataclass, field

__all__ = ["QUANTITIES", "FitRecord", "records_to_csv", "correlations", "correlation_matrix"]

QUANTITIES = ("tension_N_per_m", "bending_rigidity_J", "adhesion_J_per_m2", "apparent_spring_constant_N_per_m")


def _clean(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if hasattr(v, "item") and not isinstance(v, (list, dict, str)):
        try:
            return _clean(v.item())
        except (AttributeError, ValueError):
            pass
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


@dataclass
class FitRecord:
    strategy: str
    model: str
    success: bool = False
    status: str = "failed"
    message: str = ""
    tension_N_per_m: float | None = None
    tension_N_per_m_stderr: float | None = None
    tension_N_per_m_fixed: bool = False
    tension_N_per_m_lower: float | None = None
    tension_N_per_m_upper: float | None = None
    tension_N_per_m_sys_stderr: float | None = None
    bending_rigidity_J: float | None = None
    bending_rigidity_J_stderr: float | None = None
    bending_rigidity_J_fixed: bool = False
    bending_rigidity_J_lower: float | None = None
    bending_rigidity_J_upper: float | None = None
    bending_rigidity_J_sys_stderr: float | None = None
    adhesion_J_per_m2: float | None = 0.0
    adhesion_J_per_m2_stderr: float | None = None
    adhesion_J_per_m2_fixed: bool = True
    adhesion_J_per_m2_sys_stderr: float | None = None
    # σ's model interval when the adhesion choice (``adhesion: auto``) rejects w: σ over the w the data do not
    # exclude, ± MODEL_INTERVAL_K stderr (pipeline.fitting.adhesive.tension_model_interval); what it is in words
    tension_model_lower_N_per_m: float | None = None
    tension_model_upper_N_per_m: float | None = None
    adhesion_upper_J_per_m2: float | None = None      # the largest w not excluded (J/m²)
    model_interval_message: str = ""
    apparent_spring_constant_N_per_m: float | None = None
    apparent_spring_constant_N_per_m_stderr: float | None = None
    apparent_spring_constant_N_per_m_sys_stderr: float | None = None
    determined: str = ""            # e.g. "tension, bending_rigidity" or "apparent_spring_constant only"
    interval_level: float | None = None
    interval_method: str = ""
    chisqr: float | None = None
    redchi: float | None = None
    aic: float | None = None
    bic: float | None = None
    n_points: int = 0
    n_free: int = 0
    n_curves: int = 0
    nfev: int = 0
    curve_ids: list = field(default_factory=list)
    correlations: dict = field(default_factory=dict)
    nuisance: dict = field(default_factory=dict)      # per-curve contact/force offsets (SI) with stderr
    at_bound: list = field(default_factory=list)
    covariance_condition: float | None = None
    model_selection: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)
    elapsed_s: float | None = None

    def to_dict(self) -> dict:
        return {f.name: _clean(getattr(self, f.name)) for f in dataclasses.fields(self)}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)


def correlation_matrix(res):
    """(names, correlation matrix) of the varied parameters of an lmfit result, or None without covariance."""
    import numpy as np
    if res.covar is None:
        return None
    cov = np.asarray(res.covar)
    sd = np.sqrt(np.abs(np.diag(cov)))
    with np.errstate(divide="ignore", invalid="ignore"):
        return list(res.var_names), cov / np.outer(sd, sd)


def correlations(res) -> dict:
    """{'a:b': correlation} of the varied parameters of an lmfit result (empty without covariance)."""
    import numpy as np
    cm = correlation_matrix(res)
    if cm is None:
        return {}
    names, corr = cm
    return {f"{a}:{b}": float(corr[i, j]) for i, a in enumerate(names) for j, b in enumerate(names)
            if j > i and np.isfinite(corr[i, j])}


def records_to_csv(records) -> str:
    """Flat CSV of records (nested fields as JSON strings)."""
    rows = [r.to_dict() for r in records]
    names = [f.name for f in dataclasses.fields(FitRecord)]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=names)
    w.writeheader()
    for r in rows:
        w.writerow({k: json.dumps(v) if isinstance(v, (dict, list)) else ("" if v is None else v)
                    for k, v in r.items()})
    return buf.getvalue()
