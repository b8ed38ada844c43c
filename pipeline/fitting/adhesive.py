"""Adhesive tip: σ, κ and w from approach and retraction of one curve; w from a pull-off force.

Scope
* Data (:func:`adhesive_data_from_processed`): the approach and retraction points of a processed
  curve as (piezo height, baseline-corrected force), the baseline noise, spring constant, tip and
  pore radius, and a start for the contact height: the first approach height (in time order) where
  the 7-point moving average of the force leaves the band ±5·noise/√7 — with an adhesive tip the
  force turns negative at contact, which the pipeline's contact point (built for repulsive curves)
  misses; the fit's ``contact`` parameter refines it.
  Window: heights below ``h_c + pre`` on approach and below ``h_c + pre + lift`` on retraction, where
  ``lift`` is how far above h_c the retraction still shows force (|F| > 5 noise: the tip held by
  adhesion), so the snap-off and a stretch of free cantilever after it are always fitted.
* Model (:func:`path_force_N`, a pure function): the cantilever base position Z = h_c − height (SI)
  drives the tip along the nonlinear branch connected to the flat membrane
  (:func:`nanodrum.origin.origin_branch`, :func:`nanodrum.origin.instrument_path`): free before
  contact, snap-on where the branch's dF/dh0 < −k_c, the retraction along the branch through the
  adhesion peak, snap-off to the free cantilever.  The force is a function of the base position even
  where it is not one of the indentation — which is why the fit is done against height, not
  indentation; jumps, pull-off force and detachment height all enter the residual.
* Jumps: the hard path is a step function of the jump position, so finite-difference Jacobians
  across a jump are meaningless (measured: a soft-cantilever curve, k_c = 0.002 N/m, snap-on and
  snap-off of ~150 pN, fitted to σ, w 60 stderr off with status ok before this was handled).  Two
  measures: (1) :func:`soften_jumps` spreads each model jump over ± one sample spacing (continuous in
  the parameters); (2) every *observed* jump above JUMP_MIN_NOISE noise (:attr:`AdhesiveData.jumps`)
  enters as a position — the points within ``exclude_m`` of it leave the force residual and one term
  (model jump height − observed) / position_stderr_m joins it (:func:`residual`), the stderr being
  the sample spacing and the tip's thermal excursion noise/k_c.
* Fit (:func:`fit_adhesive`): weighted least squares (weights 1/noise) with lmfit; free parameters
  ``adhesion`` (mJ/m²), ``contact`` (nm, height of the flat membrane) and any of ``tension``
  (mN/m), ``kappa`` (zJ) — the paper's experiment fixes κ.  Warm starts: every evaluation starts from
  the last branch computed (Newton at fixed contact radii), so a Jacobian costs a few batched
  integrations.  A branch the solver refuses (status, message of nanodrum.origin) makes the residual
  fail and the record says so; it is never replaced by another model.
  Restarts (:func:`_restart_loop`, one loop for both fits): after a run, probes 3 stderr away along each free
  parameter and the major axis of their covariance (contact profiled); a probe lower by more than PROBE_MIN_DROP
  starts a new run, the lowest χ² is reported, every run and probe is in settings (a softened jump next to a noisy point
  makes local minima one data point deep; measured at R_pore/λ = 30).
  Poor fits (:func:`pipeline.fitting.strategies.redchi_check`: redchi > max(1 + 10·sqrt(2/dof), 3)) are status
  ``poor_fit``, never ``ok``.  When the start search's grid has several local minima they are raced
  (:func:`_raced_starts`: RACE_NFEV evaluations from each, then the restart loop from the lowest until one is not
  poor; at most MAX_SEARCH_STARTS besides the best grid point): at R_pore/λ = 30 (issue 5,
  benchmarks/adhesive_fit_speed's large-pore case) χ² changes by 10³ over the grid's σ spacing, the best grid point
  (σ̃ 1.2, w̃ 4.5) lies in a wrong valley that runs into the branch splitting (redchi 78 at its end) and the grid
  minimum σ̃ 6.1, w̃ 11.2 leads to the truth's (redchi 1.4).  Branches that turn back (the splitting) are
  remembered (:class:`RefusalMemo`): a point with no more tension and no less adhesion is refused at once; a race
  start's first round also ends after RACE_MAX_REFUSED refused evaluations (a valley that runs into the splitting),
  every raced start but the gated best one begins cold at its grid point and each start's later rounds continue from
  its own last branch (so its fit does not depend on the race order; settings["race"]).
  The joint fit (:func:`fit_adhesive_joint`) runs the same loop with its probes (:func:`_joint_probes`).
* Baseline nuisance: the subtracted baseline line has an error the fit window cannot pin (the line is fitted
  on the far approach); its offset part is the free force offset ``f0``, its slope part a tilt ``t`` of the
  model force about the contact start with the Gaussian prior residual t / stderr(slope) of the baseline fit
  (``fit_baseline_tilt``), so σ, κ, w stderrs include it (measured without: σ coverage 75 % with the fitted
  baseline vs 100 % with the true one on 20 w = 0 seeds).
* Adhesion choice (``adhesion="auto"`` of the joint fit): w fitted when the pooled pull-off statistic exceeds
  ADHESION_Z_MIN; else both theories are fitted and w kept when Δχ²/s² (Δχ² = χ²(w = 0) − χ²(w free), s² the
  w-free fit's residual variance in units of the baseline noise: :func:`residual_variance_ratio`) exceeds the
  1 − ADHESION_ALPHA quantile of the linearised null law of this fit (:func:`w_direction_rotation`,
  :func:`linearised_null_law`): w sits on its bound and the direction of its effect on the data (orthogonal to
  σ, contact, offset, tilt) turns by ~3 rad before the effect reaches 8 noise, so Δχ² is a sup over a curve of
  directions, not ½χ²₀ + ½χ²₁ (which it exceeded ~1.5–2× on w = 0 simulations; the threshold is ~10.3 instead of 9).
  When it rejects w, σ of the w = 0 theory is biased if the truth has a w the data cannot tell from 0 (pulls −9.5
  at w̃ 0.5, −11 at w̃ 1.0): the record's ``tension_model_lower_N_per_m`` / ``tension_model_upper_N_per_m`` give σ
  over the w not excluded at the same threshold, up to ``adhesion_upper_J_per_m2`` (:func:`tension_model_interval`:
  the rotation's linearised projections, then an exact profile walk along w, ± MODEL_INTERVAL_K stderr).
  The rotation uses the w = 0 fit's own least-squares Jacobian and warm model (no Jacobian evaluation).
* Pull-off inversion (:func:`adhesion_from_pull_off`): w from a measured pull-off force given σ, κ,
  the geometry, the cantilever and the deepest indentation reached (the lowest force on
  retraction can sit at the deepest point for strong adhesion), root of the model's pull-off force
  in w; statistical stderr from the force's stderr, and the contributions of σ and κ uncertainties
  (first-order propagation, finite differences in the model), reported separately.
Limits (from nanodrum.origin): σ is bounded by R_pore/λ ≤ MAX_FIT_PORE_OVER_LAMBDA (the branch solver's
multiple-shooting range; a fit that reaches the bound says so), adhesion below the branch splitting (the
branch must grow monotonically in contact radius).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import functools
import math
import time

import numpy as np
import lmfit
from scipy import linalg, optimize

from nanodrum.origin import MAX_PORE_OVER_LAMBDA, origin_branch, instrument_path, refine_grid
from nanodrum.scaling import Scales

from ..errors import MissingMetadataError, PipelineError
from ..events import detect_jumps
from ..pulloff import PullOffEstimate, estimate_pull_off, refine_split
from ..segments import segment_mask
from .records import FitRecord, correlations
from .strategies import DEGENERACY_CORRELATION, initial_tension, poor_fit_redchi, redchi_check

__all__ = ["AdhesiveData", "adhesive_data_from_processed", "AdhesiveModel", "BranchRefused", "path_force_N",
           "soften_jumps",
           "fit_adhesive", "fit_adhesive_joint", "JointAdhesiveModel", "adhesion_decision", "ADHESION_Z_MIN", "ADHESION_LR_MIN",
           "ADHESION_MODES", "PullOffResult", "adhesion_from_pull_off", "UNITS"]

# σ bound of the fit: the branch solver's range (multiple shooting, nanodrum.origin; checked against collocation
# up to R_pore/λ = 100, refused beyond 150)
MAX_FIT_PORE_OVER_LAMBDA = MAX_PORE_OVER_LAMBDA
# RK4 step of the fit's branches (nanodrum.batchshoot; error ∝ dt⁴): 0.2 puts the path force within
# 3e-5 noise (σ̃ 1, w̃ 3.4) to 7e-4 noise (σ̃ 0.24, w̃ 7.8) of dt = 0.05 at 2–3× less cost; every fit
# measures its own error against reference_dt(dt) at the result (record settings "solver")
FIT_DT = 0.2
REFERENCE_DT = 0.05


def reference_dt(dt: float) -> float:
    """The step a fit's solver error is measured against: REFERENCE_DT, or a quarter of ``dt`` when that is larger
    (RK4: the reference's own error is then ≤ 1/256 of the fit's, so the measured error is the fit's to 0.4 %; the
    coarse stage's check at dt 0.8 against 0.2 instead of 0.05 costs a quarter)."""
    return max(REFERENCE_DT, 0.25 * float(dt))


#: fits called with dt=None are staged (:func:`_staged`): the whole fit (start search, race, restarts) at COARSE_DT,
#: then its numerical error at the result — against :func:`reference_dt` and against its branch's spline grid refined
#: (:func:`_solver_check`) — carried to the parameters by the fit's own Jacobian (:func:`solver_shift`); when that moves
#: no free σ, κ, w by more than SOLVER_SHIFT_MAX of its stderr the coarse result is the fit's, else one least-squares
#: run from it ("polish": no search, no probes; its first branch a cold start, on a grid made there) is — at COARSE_DT
#: when the dt part alone is within the bound (a new grid suffices), else, or when that is still above it, at FIT_DT.
#: Why the spline part: at σ̃ 100, R_pore/λ 30 a branch warm-chained from its search row's first w̃ had a spline
#: path error of 0.045 noise (below the 0.05 message limit) that moved σ by 0.27 stderr (benchmarks/adhesive_recovery,
#: seed 5: the dt part 0.007).  A coarse branch costs 0.3–0.6× a FIT_DT one at R_pore/λ 30 (cold 0.47 vs 0.98 s,
#: warm 0.06 vs 0.15 s: the per-point overhead of the march, not the RK4 steps, bounds it below); its path error
#: there is 0.04 noise (dt⁴: 2e-4 at 0.2)
COARSE_DT = 0.8
SOLVER_SHIFT_MAX = 0.05
UNITS = {"tension": 1e-3, "kappa": 1e-21, "adhesion": 1e-3, "contact": 1e-9}  # mN/m, zJ, mJ/m², nm
_SI = {"tension": "tension_N_per_m", "kappa": "bending_rigidity_J", "adhesion": "adhesion_J_per_m2"}


_W = 7  # moving-average width (points) for the contact start
_JUMP_W = 5  # step-detector window (points) for the observed jumps
JUMP_MIN_NOISE = 8.0  # an observed jump enters the fit as a position when its step exceeds this many noise


def first_deviation_height(height_m, force_N, noise_N, k_sigma=5.0):
    """Height of the first point (in the given order) where the _W-point moving average of the force
    leaves ±k_sigma·noise/√_W; None when it never does."""
    F = np.asarray(force_N, float)
    if F.size < _W:
        return None
    avg = np.convolve(F, np.ones(_W) / _W, mode="valid")
    hit = np.flatnonzero(np.abs(avg) > k_sigma * noise_N / math.sqrt(_W))
    if not hit.size:
        return None
    return float(np.asarray(height_m, float)[int(hit[0]) + _W // 2])


class BranchRefused(PipelineError):
    """The branch solver refused or failed for these parameters (message from nanodrum.origin)."""


@dataclass(frozen=True, eq=False)
class AdhesiveData:
    curve_id: str
    height_approach_m: np.ndarray
    force_approach_N: np.ndarray
    height_retract_m: np.ndarray
    force_retract_N: np.ndarray
    noise_N: float
    spring_constant_N_per_m: float
    tip_radius_m: float
    pore_radius_m: float
    contact_height_m: float
    info: dict = field(default_factory=dict)
    # the baseline line's uncertainty, shared by every corrected force: (reference height m,
    # var(offset) N², cov(offset, slope) N²/m, var(slope) N²/m²); None when unknown
    baseline_covariance: tuple | None = None

    @functools.cached_property
    def jumps(self) -> tuple:
        """Observed cantilever jumps larger than JUMP_MIN_NOISE noise: snap-on on the approach (force
        down), snap-off on the retraction (force up).  Each: segment, height_m (between the last point
        before and the first after), step_N, position_stderr_m = hypot(spacing/√12, noise/k_c) (the
        sample spacing and the tip's thermal excursion, which triggers a jump near a fold early or late)
        and exclude_m (the half-width of the window of points left out of the force residual)."""
        out = []
        for seg, h, F, direction in (("approach", self.height_approach_m, self.force_approach_N, -1),
                                     ("retract", self.height_retract_m, self.force_retract_N, +1)):
            for p_, _ in detect_jumps(F, self.noise_N, _JUMP_W, 5.0, direction=direction):
                p_ = refine_split(F, p_, _JUMP_W)
                if not 1 <= p_ < F.size:
                    continue
                step = float(np.mean(F[p_:p_ + _JUMP_W]) - np.mean(F[max(p_ - _JUMP_W, 0):p_]))
                if abs(step) < JUMP_MIN_NOISE * self.noise_N:
                    continue
                spacing = abs(float(h[p_] - h[p_ - 1]))
                se = math.hypot(spacing / math.sqrt(12.0), self.noise_N / self.spring_constant_N_per_m)
                out.append({"segment": seg, "height_m": 0.5 * float(h[p_] + h[p_ - 1]), "step_N": step,
                            "position_stderr_m": se, "exclude_m": max(4.0 * se, 2.0 * spacing)})
        return tuple(out)

    @functools.cached_property
    def _jump_masks(self):
        ma = np.ones(self.height_approach_m.size, bool)
        mr = np.ones(self.height_retract_m.size, bool)
        for j in self.jumps:
            h, m = (self.height_approach_m, ma) if j["segment"] == "approach" else (self.height_retract_m, mr)
            m &= np.abs(h - j["height_m"]) > j["exclude_m"]
        return ma, mr

    def jump_masks(self):
        """Boolean masks (approach, retraction) of the points the force residual uses: all but those
        within ``exclude_m`` of an observed jump (their side of the jump is what the jump-position
        residual fits)."""
        return self._jump_masks

    def baseline_stderr_N(self, height_m: float) -> float:
        """Standard error of the subtracted baseline at ``height_m`` (0 when unknown)."""
        if self.baseline_covariance is None:
            return 0.0
        h_ref, v_a, c_ab, v_b = self.baseline_covariance
        x = float(height_m) - h_ref
        return math.sqrt(max(v_a + 2.0 * x * c_ab + x * x * v_b, 0.0))

    @property
    def n_points(self) -> int:
        return int(self.height_approach_m.size + self.height_retract_m.size)

    @functools.cached_property
    def pull_off(self) -> PullOffEstimate:
        """The adhesion minimum of the retraction by a local polynomial fit (:mod:`pipeline.pulloff`;
        the lowest moving average would be biased low by about one noise/√width)."""
        return estimate_pull_off(self.height_retract_m, self.force_retract_N, self.noise_N)

    @property
    def pull_off_force_N(self) -> float:
        """:attr:`pull_off` force (NaN when it failed; its status and message say why)."""
        return self.pull_off.force_N

    @property
    def pull_off_force_stderr_N(self) -> float:
        """The local fit's stderr combined with the baseline's at the pull-off height (the corrected
        force there carries the error of the subtracted line, which the local fit cannot see)."""
        po = self.pull_off
        return math.hypot(po.stderr_N, self.baseline_stderr_N(po.height_m)) if po.success else math.nan


def adhesive_data_from_processed(pc, tip_radius_m=None, pore_radius_m=None, pre_contact_m=None,
                                 curve_id=None) -> AdhesiveData:
    """Approach and retraction of a processed curve for :func:`fit_adhesive` (see module doc)."""
    c = pc.curve
    md = c.metadata
    cid = curve_id or c.label
    tip = tip_radius_m if tip_radius_m is not None else md.tip_radius_m
    pore = pore_radius_m if pore_radius_m is not None else md.pore_radius_m
    for name, v in (("tip_radius_m", tip), ("pore_radius_m", pore),
                    ("spring_constant_N_per_m", md.spring_constant_N_per_m)):
        if v is None:
            raise MissingMetadataError(name, md.source_path, "the adhesive-tip fit needs it")
    if "force_corrected_N" not in c.derived:
        raise PipelineError(f"{cid}: no baseline-corrected force ({pc.baseline.status if hasattr(pc.baseline, 'status') else 'baseline failed'})")
    h = np.asarray(c["height_m"], float)
    F = np.asarray(c.derived["force_corrected_N"], float)
    ma, mr = segment_mask(c, "approach"), segment_mask(c, "retract")
    if not mr.any():
        raise PipelineError(f"{cid}: the adhesive-tip fit needs a retraction segment")
    noise = float(pc.baseline.noise_N)
    hc = first_deviation_height(h[ma], F[ma], noise)
    if hc is None:
        raise PipelineError(f"{cid}: no contact (the approach force never leaves the noise band)")
    span = float(hc - h[ma].min())
    if not span > 0:
        raise PipelineError(f"{cid}: no indentation below the contact height")
    pre = pre_contact_m if pre_contact_m is not None else 0.3 * span
    hr, Fr = h[mr], F[mr]
    held = hr[np.abs(Fr) > 5.0 * noise]
    lift = max(0.0, float(held.max() - hc)) if held.size else 0.0
    sa = ma & (h <= hc + pre)
    sr = mr & (h <= hc + pre + lift)
    bl = pc.baseline
    cov = None
    if math.isfinite(getattr(bl, "offset_stderr_N", math.nan)):
        cov = (bl.reference_height_m, bl.offset_stderr_N ** 2, bl.offset_slope_covariance_N2_per_m,
               bl.slope_stderr_N_per_m ** 2)
    return AdhesiveData(cid, h[sa], F[sa], h[sr], F[sr], noise, float(md.spring_constant_N_per_m), float(tip),
                        float(pore), hc, info={"source_path": md.source_path, "pre_contact_m": pre,
                                               "retract_lift_m": lift, "contact_start": "first_deviation",
                                               "pipeline_contact_height_m": pc.contact.height_m},
                        baseline_covariance=cov)


def path_force_N(height_approach_m, height_retract_m, branch, contact_height_m, tip_radius_m, kappa_J,
                 spring_constant_N_per_m):
    """Forces (approach, retraction) [N] at the given piezo heights along the cantilever path on ``branch``
    (scaled :class:`nanodrum.origin.OriginBranch` for the same tip radius and κ)."""
    sc = Scales(tip_radius_m, kappa_J)
    kc = spring_constant_N_per_m / sc.spring_constant_unit_N_per_m
    Za = (contact_height_m - np.asarray(height_approach_m, float)) / tip_radius_m
    Zr = (contact_height_m - np.asarray(height_retract_m, float)) / tip_radius_m
    path = instrument_path(branch, kc, Za, Zr)
    if not path.covered:
        raise BranchRefused(f"the branch ends at base position {path.Z_top * tip_radius_m:.3g} m below the "
                            f"deepest data point {max(Za.max(initial=0), Zr.max(initial=0)) * tip_radius_m:.3g} m")
    fa = soften_jumps(Za, path.f_approach, path.snap_on, rising=True)
    fr = soften_jumps(Zr, path.f_retract, path.snap_off, rising=False)
    return fa * sc.force_unit_N, fr * sc.force_unit_N, path


def soften_jumps(Z, F, jumps, rising: bool):
    """The path force with each jump spread over ±δ (δ = the median spacing of Z): within that window
    F = (1 − S)·F_before + S·F_after, S ramping 0 → 1 across the jump, F_before/F_after the path's own
    values on their side and the jump's end values beyond it.  The hard path is discontinuous in the
    jump position, so a least-squares Jacobian across a jump is meaningless (finite differences of a
    step); spread over one sample spacing the force is continuous in every parameter and the jump
    position is resolved to about a sample, which is what the data resolve.  ``rising``: Z increases
    through the jumps (approach); else it decreases (retraction).  Jumps = (Z, h0_from, f_from,
    h0_to, f_to) as in nanodrum.origin.InstrumentPath."""
    Z = np.asarray(Z, float)
    F = np.asarray(F, float)
    if not jumps or Z.size < 2:
        return F
    delta = float(np.median(np.abs(np.diff(Z))))
    if not delta > 0:
        return F
    out = F.copy()
    for Zj, _, f_from, _, f_to in jumps:
        near = np.abs(Z - Zj) < delta
        if not near.any():
            continue
        z, f = Z[near], F[near]
        ahead = (z - Zj) if rising else (Zj - z)  # > 0: past the jump
        S = np.clip(ahead / (2.0 * delta) + 0.5, 0.0, 1.0)
        f_before = np.where(ahead <= 0, f, f_from)
        f_after = np.where(ahead > 0, f, f_to)
        out[near] = (1.0 - S) * f_before + S * f_after
    return out


#: homotopy steps a warm start of the fit's branches tries before the cold start (nanodrum.origin.origin_branch):
#: measured at R_pore/λ 30, a 16-step homotopy took 4× the cold start (9.6 vs 2.2 s, loaded machine) and the failed
#: attempts before a refusal twice the cold start that then refused.  No 16-step attempt since the cold grids meet
#: SPLINE_TOL_NOISE (before, a cold start instead of a 16-step warm one moved the large-pore fit's χ² 2835.09 ->
#: 2866.14 through its grid): adhesive_fit_speed's large-pore search fit 37.2 -> 30.7 s CPU (same period, load 3.1),
#: 64 evaluations both, σ and w 0.005 stderr apart, χ² +0.056 (both 2835.054 on an 8x finer grid); adhesive_recovery
#: seeds 0-2 of its four cases: same statuses, |Δσ|, |Δw| <= 0.029 stderr, |Δχ²| <= 0.0022 (8 of 12 unchanged)
FIT_HOMOTOPY = (1, 4)
#: a branch is solved to this factor above the force it needs, so that the Jacobian's contact-height step (a
#: slightly deeper path, same σ, w) reuses it
BRANCH_HEADROOM = 1.1
#: branches kept for reuse at the same (σ̃, w̃) (a Jacobian visits the centre again after each σ, w column)
BRANCH_CACHE_SIZE = 4
#: a cold branch's grid is refined until its cubic splines miss no measured mid-point by more than this fraction of
#: the data noise (nanodrum.origin.refine_grid; the fit's warm starts inherit the grid).  Why: the march spaces its
#: nodes by a relative predictor error; at R_pore/λ 30 (adhesive_fit_speed's large-pore case, seed 1) the cold grid
#: at the fit's result missed the adhesive plateau (f̃ ≈ −35) by 0.67 noise and its χ² was 2883.45 against 2835.05 on
#: a 15x finer grid, while the warm chain the fit inherited gave 2835.09: the result depended on the grid's history.
#: At 0.02 the cold grid there gets 6 points more (178 -> 184) and its forces are within 0.005 noise of the fine grid's.
SPLINE_TOL_NOISE = 0.02


def spline_tolerance(noise_N: float, tip_radius_m: float, kappa_J: float) -> float:
    """SPLINE_TOL_NOISE of the noise ``noise_N`` in scaled force (the ``interp_tol`` of the fit's branches)."""
    return SPLINE_TOL_NOISE * noise_N / Scales(tip_radius_m, kappa_J).force_unit_N


#: status of nanodrum.origin's refusal "the branch turns back in contact radius" (strong adhesion beyond the branch
#: splitting)
TURNS_BACK_STATUS = 2


class RefusalMemo:
    """Branches refused because they turn back in contact radius (status TURNS_BACK_STATUS: w̃ beyond the branch
    splitting), and what they imply: at the same R̃_pore a branch with σ̃ ≤ σ̃_r and w̃ ≥ w̃_r of a refused (σ̃_r,
    w̃_r) turns back too (more adhesion or less tension only deepens the fold: the splitting w̃ grows with σ̃; checked
    on cold branches by tests/fitting/test_adhesive_speedpath.py and on every refusal of the large-pore fit,
    benchmarks/adhesive_fit_speed.py), at any f_max above the force where it turned (the turns lie at negative
    force, f_max ≥ 2).  A fit evaluates the boundary of the solver's range again and again (a wrong valley that
    runs into the splitting: ~45 refused evaluations of 2–5 s each, measured at R_pore/λ 30); with the memo each
    dominated one is refused at once, with the message of the refusal that implies it."""

    def __init__(self):
        self._refused: dict = {}  # R̃_pore -> [(σ̃, w̃, f̃ at the turn, message)]
        self.n_hits = 0

    def add(self, br, pore):
        if br.status == TURNS_BACK_STATUS and br.f.size:
            self._refused.setdefault(pore, []).append((br.sigma, br.w, float(np.max(br.f)), br.message))

    def entries(self) -> list:
        """Every refusal as (R̃_pore, σ̃, w̃, f̃ at the turn, message) (picklable: :func:`_search_rows`)."""
        return [(pore, *x) for pore, v in self._refused.items() for x in v]

    def merge(self, entries) -> None:
        """Add refusals from :meth:`entries` of another memo."""
        for pore, *x in entries:
            self._refused.setdefault(pore, []).append(tuple(x))

    def implied(self, sigma, w, pore, f_max):
        """The refusal (σ̃_r, w̃_r, message) that implies (σ̃, w̃) turns back, or None."""
        for s_r, w_r, f_r, msg in self._refused.get(pore, ()):
            if sigma <= s_r and w >= w_r and f_max >= f_r:
                self.n_hits += 1
                return s_r, w_r, msg
        return None

    @staticmethod
    def message(sigma, w, pore, hit):
        s_r, w_r, msg = hit
        return (f"branch solver (sigma~={sigma:.4g}, w~={w:.4g}, pore~={pore:.4g}): {msg} — implied by the refused "
                f"sigma~={s_r:.4g}, w~={w_r:.4g} (no more tension, no less adhesion: not solved again)")


class AdhesiveModel:
    """Branch cache + evaluation of the path forces for one curve's geometry."""

    def __init__(self, data: AdhesiveData, dt: float | None = None):
        self.data = data
        self.dt = FIT_DT if dt is None else float(dt)
        self.guess = None
        self.n_branches = 0
        self.n_cold = 0
        self.n_reused = 0
        self.last_message = ""
        self._cache = {}  # (σ̃, w̃, R̃_pore) -> (f̃_max, branch): the last BRANCH_CACHE_SIZE solved
        self.refusals = RefusalMemo()

    def branch(self, tension_N_per_m, kappa_J, adhesion_J_per_m2, depth_m):
        """The branch at (σ, κ, w) reaching the force the deepest base position ``depth_m`` below the contact can
        need; the last branch is reused when (σ̃, w̃, R̃_pore) are the same and it reaches at least as far (a
        Jacobian column of the contact height or the force offset changes only the path, not the branch)."""
        d = self.data
        sc = Scales(d.tip_radius_m, kappa_J)
        sigma, w, pore = sc.sigma(max(tension_N_per_m, 0.0)), sc.w(max(adhesion_J_per_m2, 0.0)), sc.length(d.pore_radius_m)
        kc = d.spring_constant_N_per_m / sc.spring_constant_unit_N_per_m
        # the branch must reach the deepest base position: f at most k_c·Z there
        f_need = max(float(np.max(d.force_approach_N)) / sc.force_unit_N, 0.0)
        f_max = 1.3 * f_need + 0.1 * kc * depth_m / d.tip_radius_m + 2.0
        hit = self._cache.get((sigma, w, pore))
        if hit is not None and hit[0] >= f_max:
            self.n_reused += 1
            self.guess = hit[1]
            return hit[1]
        g = self.guess if (self.guess is not None and self.guess.pore == pore) else None
        f_max *= BRANCH_HEADROOM
        hit = self.refusals.implied(sigma, w, pore, f_max)
        if hit is not None:
            self.last_message = RefusalMemo.message(sigma, w, pore, hit)
            raise BranchRefused(self.last_message)
        br = origin_branch(sigma, w, pore, f_max, guess=g, refine=False, dt=self.dt, homotopy=FIT_HOMOTOPY,
                           interp_tol=self.interp_tol(kappa_J))
        self.n_branches += 1
        self.n_cold += br.start == "cold"
        self.last_message = br.message
        if not br.success:
            self.refusals.add(br, pore)
            raise BranchRefused(f"branch solver (sigma~={sigma:.4g}, w~={w:.4g}, pore~={pore:.4g}): {br.message}")
        self.guess = br
        self._remember(sigma, w, pore, f_max, br)
        return br

    def interp_tol(self, kappa_J):
        """The spline tolerance of this curve's cold branches (scaled force, :func:`spline_tolerance`)."""
        return spline_tolerance(self.data.noise_N, self.data.tip_radius_m, kappa_J)

    def warm_state(self):
        """What the next evaluation starts from: the warm-start branch and the reusable branches (a race keeps one
        per start, :func:`_raced_starts`)."""
        return self.guess, dict(self._cache)

    def set_warm_state(self, state):
        """``state`` from :meth:`warm_state`; None: the next evaluation starts cold."""
        self.guess, self._cache = (None, {}) if state is None else (state[0], dict(state[1]))

    def _remember(self, sigma, w, pore, f_max, br):
        self._cache[(sigma, w, pore)] = (f_max, br)
        while len(self._cache) > BRANCH_CACHE_SIZE:
            self._cache.pop(next(iter(self._cache)))

    def forces(self, tension_N_per_m, kappa_J, adhesion_J_per_m2, contact_height_m):
        d = self.data
        depth = contact_height_m - min(d.height_approach_m.min(), d.height_retract_m.min())
        br = self.branch(tension_N_per_m, kappa_J, adhesion_J_per_m2, depth)
        try:
            return path_force_N(d.height_approach_m, d.height_retract_m, br, contact_height_m, d.tip_radius_m,
                                kappa_J, d.spring_constant_N_per_m)
        except BranchRefused:
            # deeper than f_max: one retry with a branch to twice the force
            self.guess = None
            key, f_max = (br.sigma, br.w, br.pore), 2.0 * float(br.f[-1]) + 5.0
            br = origin_branch(br.sigma, br.w, br.pore, f_max, refine=False, dt=self.dt, homotopy=FIT_HOMOTOPY,
                               interp_tol=self.interp_tol(kappa_J))
            self.n_branches += 1
            self.n_cold += br.start == "cold"
            if not br.success:
                self.refusals.add(br, key[2])
                raise BranchRefused(br.message)
            self.guess = br
            self._remember(*key, f_max, br)
            return path_force_N(d.height_approach_m, d.height_retract_m, br, contact_height_m, d.tip_radius_m,
                                kappa_J, d.spring_constant_N_per_m)


def residual(data: AdhesiveData, Fa, Fr, path, contact_height_m, kappa_J, force_offset_N=0.0, tilt_N_per_m=None):
    """The fit's residual (noise units): the forces at the points outside the observed-jump windows,
    then (with ``tilt_N_per_m``, the baseline-tilt nuisance) its prior term tilt / baseline slope stderr,
    then one term per observed jump, (model jump height − observed) / position_stderr_m.  The model jump
    matched to an observed one is the nearest of the path's jumps on that segment whose size is at least
    a quarter of the observed step; with none, the term is JUMP_MISSING (a model without that jump).
    The model force is the path force + ``force_offset_N`` (+ ``tilt_N_per_m`` · (height − the data's contact
    start height): the error of the subtracted baseline's slope, :func:`baseline_tilt_prior_N_per_m`)."""
    ma, mr = data.jump_masks()
    oa, orr = force_offset_N, force_offset_N
    if tilt_N_per_m is not None:
        oa = force_offset_N + tilt_N_per_m * (data.height_approach_m[ma] - data.contact_height_m)
        orr = force_offset_N + tilt_N_per_m * (data.height_retract_m[mr] - data.contact_height_m)
    r = [(Fa[ma] + oa - data.force_approach_N[ma]) / data.noise_N,
         (Fr[mr] + orr - data.force_retract_N[mr]) / data.noise_N]
    if tilt_N_per_m is not None:
        r.append(np.array([tilt_N_per_m / baseline_tilt_prior_N_per_m(data)]))
    if data.jumps:
        fu = Scales(data.tip_radius_m, kappa_J).force_unit_N
        jr = []
        for j in data.jumps:
            model_j = path.snap_on if j["segment"] == "approach" else path.snap_off
            hs = [contact_height_m - z * data.tip_radius_m for z, _, f_from, _, f_to in model_j
                  if abs(f_to - f_from) * fu >= 0.25 * abs(j["step_N"])]
            if not hs:
                jr.append(JUMP_MISSING)
                continue
            hm = min(hs, key=lambda x: abs(x - j["height_m"]))
            jr.append((hm - j["height_m"]) / j["position_stderr_m"])
        r.append(np.array(jr))
    return np.concatenate(r)


JUMP_MISSING = 30.0  # residual (noise units) of an observed jump the model does not make


def baseline_tilt_prior_N_per_m(data: AdhesiveData):
    """Prior stderr of the baseline-tilt nuisance: the baseline fit's slope stderr (its marginal: the offset part
    of the line's error is the free force offset ``f0``); None when the baseline covariance is unknown or
    zero (no tilt nuisance then)."""
    cov = data.baseline_covariance
    if cov is None or not (math.isfinite(cov[3]) and cov[3] > 0):
        return None
    return math.sqrt(cov[3])


def _initial_tension(d: AdhesiveData, kappa_J):
    """σ from the secant of the approach over the deepest half of the contact part (w = 0 linear theory)."""
    ins = d.height_approach_m < d.contact_height_m
    if np.count_nonzero(ins) < 4:
        return 1e-4
    x = d.contact_height_m - d.height_approach_m[ins] - d.force_approach_N[ins] / d.spring_constant_N_per_m
    F = d.force_approach_N[ins]
    top = x > 0.5 * x.max()
    K = float(np.polyfit(x[top], F[top], 1)[0]) if np.count_nonzero(top) >= 3 else 0.0
    return max(initial_tension(max(K, 1e-6), kappa_J, d.tip_radius_m, d.pore_radius_m), 1e-5)


def _initial_adhesion(d: AdhesiveData, kappa_J):
    """w from the pull-off force with the large-w law f_det ≈ −w̃ √(1 + R̃p²)/2 (a start value only; the
    lowest retraction force where the pull-off estimate failed)."""
    sc = Scales(d.tip_radius_m, kappa_J)
    po = d.pull_off_force_N if math.isfinite(d.pull_off_force_N) else float(np.min(d.force_retract_N, initial=0.0))
    fp = min(po, 0.0) / sc.force_unit_N
    pore = sc.length(d.pore_radius_m)
    w_t = max(1.0, -2.0 * fp / math.sqrt(1.0 + pore * pore))
    return sc.adhesion_J_per_m2(w_t)


def _chi2_profile_contact(model, br, kappa_J, n_grid=41, force_offset_N=0.0, tilt_N_per_m=None):
    """min over the contact height of χ² for a fixed branch (grid, then bounded Brent): (χ², h_c);
    ``force_offset_N`` is added to the model force (the fit's ``f0``), ``tilt_N_per_m`` as in :func:`residual`."""
    d = model.data
    depth = d.contact_height_m - min(d.height_approach_m.min(), d.height_retract_m.min())

    def chi2(hc):
        try:
            Fa, Fr, path = path_force_N(d.height_approach_m, d.height_retract_m, br, hc, d.tip_radius_m, kappa_J,
                                        d.spring_constant_N_per_m)
        except BranchRefused:
            return math.inf
        return float(np.sum(residual(d, Fa, Fr, path, hc, kappa_J, force_offset_N, tilt_N_per_m) ** 2))
    # from 0.3·depth below the contact start up to the top of the pre-contact window (a contact hidden in the
    # noise — attraction and repulsion cancelling, w̃ ≈ 2 at σ̃ = 1 — lies far above the first deviation)
    up = max(0.3 * depth, float(d.info.get("pre_contact_m") or 0.0))
    n = int(min(4 * n_grid, max(n_grid, round(n_grid * (0.3 * depth + up) / (0.6 * depth)))))
    grid = d.contact_height_m + np.linspace(-0.3 * depth, up, n)
    vals = np.array([chi2(h) for h in grid])
    i = int(np.argmin(vals))
    if not np.isfinite(vals[i]):
        return math.inf, d.contact_height_m
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    r = optimize.minimize_scalar(chi2, bounds=(lo, hi), method="bounded", options={"xatol": 1e-4 * depth})
    return (float(r.fun), float(r.x)) if r.fun < vals[i] else (float(vals[i]), float(grid[i]))


def start_search(data: AdhesiveData, kappa_J: float, sigma_grid=None, w_grid=None, refine=False, dt=None,
                 workers: int = 1):
    """Coarse search for start values: χ² (contact height profiled out) on a (σ̃, w̃) grid at fixed κ.
    Rows of increasing σ̃, each row on its own (:func:`_search_rows`): its first w̃ a cold start, every further one a
    warm start from its w̃ neighbour (a one-column grid, the w = 0 search, is one chain: each σ̃ warm from the one
    below); a w̃ above one whose branch turned back (the branch splitting) is refused at
    once (:class:`RefusalMemo`: measured at R_pore/λ 30, 12 of the default grid's 15 refusals, 2–5 s each).
    ``workers`` > 1: the rows on that many forked processes (the rows do not depend on each other, so the table, the
    branches and the refusals are the same as with one; no pool where fork is unavailable).
    Returns the table (list of dicts, rows in σ̃ then w̃ order), the best entry and the model (its ``grid_branches``:
    the branch of every grid point that is the lowest of its row's w̃ neighbours, the race's starts begin there;
    its refusal memo holds every refusal of the search).

    Default grids: σ̃ from 0.05 to 30 (5 points) and w̃ 0.5–6, each extended upwards when the curve's own
    rough estimates lie beyond — σ̃ from the approach's stiffness (:func:`_initial_tension`, w = 0 linear
    theory) and w̃ from the pull-off force with the large-w̃ law (:func:`_initial_adhesion`) — so that a
    high-tension, strongly adhesive curve (σ̃ ~ 100, w̃ ~ 60 at R_pore/λ = 30) is searched where it is."""
    sc = Scales(data.tip_radius_m, kappa_J)
    pore = sc.length(data.pore_radius_m)
    if sigma_grid is None:
        s_cap = (0.95 * MAX_FIT_PORE_OVER_LAMBDA / pore) ** 2
        s_top = min(30.0, s_cap)
        sigma_grid = np.geomspace(min(0.05, s_top / 10), s_top, 5)
        s_est = sc.sigma(_initial_tension(data, kappa_J))
        if s_est > s_top:
            hi = min(3.0 * s_est, s_cap)
            sigma_grid = np.unique(np.concatenate([sigma_grid, np.geomspace(s_top, hi, max(2, int(np.ceil(
                np.log(hi / s_top) / np.log(3.0))) + 1))]))
    if w_grid is None:
        w_grid = np.array([0.5, 1.0, 2.0, 3.0, 4.5, 6.0])
        w_est = sc.w(_initial_adhesion(data, kappa_J))
        if w_est > w_grid[-1]:
            w_grid = np.unique(np.concatenate([w_grid, np.geomspace(w_grid[-1], 3.0 * w_est, max(2, int(np.ceil(
                np.log(3.0 * w_est / w_grid[-1]) / np.log(2.0))) + 1))]))
    model = AdhesiveModel(data, dt=dt)
    rows = [float(x) for x in np.sort(np.asarray(sigma_grid, float))]
    ws = [float(x) for x in np.sort(np.asarray(w_grid, float))]
    task = functools.partial(_search_rows, data, kappa_J, ws, dt)
    # one task per σ̃ row; a grid of one w̃ column (the w = 0 search) is one task, each point warm from the one below
    outs = _map_rows(task, [[r] for r in rows] if len(ws) > 1 else [rows], workers)
    table, model.grid_branches = [], {}
    for part, grid, refused, counts in outs:
        table += part
        model.grid_branches.update(grid)
        model.refusals.merge(refused)
        model.n_branches += counts[0]
        model.n_cold += counts[1]
        model.n_reused += counts[2]
    best = min(table, key=lambda r: r["chi2"])
    return table, best, model


def _search_rows(data: AdhesiveData, kappa_J: float, w_grid, dt, sigmas):
    """σ̃ rows of :func:`start_search` in turn on one model (picklable: a pool's task), each row in increasing w̃,
    every point warm from its w̃ neighbour, a row's first from the previous row's first: (table rows, {(σ̃, w̃):
    warm state} of the grid points whose χ² is not above a w̃ neighbour's (every point of a one-column grid),
    refusals (:meth:`RefusalMemo.entries`), (branch solves, cold starts, reused))."""
    sc = Scales(data.tip_radius_m, kappa_J)
    model = AdhesiveModel(data, dt=dt)
    depth = data.contact_height_m - min(data.height_approach_m.min(), data.height_retract_m.min())
    out, grid, row_start = [], {}, None
    for sigma_t in sigmas:
        if row_start is not None:
            model.guess = row_start
        row_start = None
        rows, states = [], []
        for wt in w_grid:
            row = {"sigma": sigma_t, "w": wt, "chi2": math.inf, "contact_height_m": None, "message": ""}
            state = None
            try:
                br = model.branch(sc.tension_N_per_m(sigma_t), kappa_J, sc.adhesion_J_per_m2(wt), 1.3 * depth)
                row_start = br if row_start is None else row_start
                state = (br, {})
                row["chi2"], row["contact_height_m"] = _chi2_profile_contact(model, br, kappa_J)
            except BranchRefused as exc:
                row["message"] = str(exc)
            rows.append(row)
            states.append(state)
        for k, (row, state) in enumerate(zip(rows, states)):
            nb = [rows[q]["chi2"] for q in (k - 1, k + 1) if 0 <= q < len(rows)]
            if state is not None and math.isfinite(row["chi2"]) and all(not c < row["chi2"] for c in nb):
                grid[(sigma_t, row["w"])] = state
        out += rows
    return out, grid, model.refusals.entries(), (model.n_branches, model.n_cold, model.n_reused)


def _map_rows(fn, items, workers: int):
    """[fn(x) for x in items], on ``workers`` forked processes when > 1 (in order; serial without fork)."""
    import multiprocessing as mp
    n = max(1, min(int(workers), len(items)))
    if n <= 1 or "fork" not in mp.get_all_start_methods():
        return [fn(x) for x in items]
    from concurrent.futures import ProcessPoolExecutor
    with ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("fork")) as ex:
        return list(ex.map(fn, items))


#: unit of the baseline-tilt nuisance parameters (pN/nm)
TILT_UNIT = 1e-3


def _uses_tilt(data: AdhesiveData, fit_force_offset: bool, fit_baseline_tilt: bool) -> bool:
    """The baseline-tilt nuisance is fitted when asked for, with the force offset free and a known slope stderr."""
    return bool(fit_baseline_tilt and fit_force_offset and baseline_tilt_prior_N_per_m(data) is not None)


def _tilt_settings(datas, fit_force_offset, fit_baseline_tilt) -> dict:
    used = [_uses_tilt(d, fit_force_offset, fit_baseline_tilt) for d in datas]
    why = ("fitted: per curve a tilt t (pN/nm) of the model force about the contact start height, with the "
           "Gaussian prior residual t / (the baseline fit's slope stderr); the offset part of the baseline's "
           "error is the free force offset f0" if all(used) else
           "not fitted: " + ("fit_baseline_tilt=False" if not fit_baseline_tilt else
                             "the force offset is not fitted" if not fit_force_offset else
                             "no baseline covariance for " + ", ".join(d.curve_id for d, u in zip(datas, used) if not u)
                             + " (the baseline line's slope error is not propagated there)"))
    return {"fit_baseline_tilt": bool(fit_baseline_tilt), "fitted_for": [d.curve_id for d, u in zip(datas, used) if u],
            "prior_stderr_N_per_m": [baseline_tilt_prior_N_per_m(d) for d in datas], "message": why}


def _start_parameters(data: AdhesiveData, free, kappa0, sigma0, w0, hc0, fit_force_offset,
                      fit_baseline_tilt=True) -> lmfit.Parameters:
    """The fit's parameters at a start (σ0, w0 in SI, contact height hc0 in m)."""
    p = lmfit.Parameters()
    # σ bounded by the branch solver's range R_pore/λ <= MAX_FIT_PORE_OVER_LAMBDA (a fit there says at_bound)
    s_max = MAX_FIT_PORE_OVER_LAMBDA ** 2 * kappa0 / data.pore_radius_m ** 2
    p.add("tension", min(sigma0, 0.9 * s_max) / UNITS["tension"], min=0.0, max=s_max / UNITS["tension"],
          vary="tension" in free)
    p.add("kappa", kappa0 / UNITS["kappa"], min=1.0, max=1e4, vary="kappa" in free)
    p.add("adhesion", w0 / UNITS["adhesion"], min=0.0, max=1e3, vary="adhesion" in free)
    off0 = (hc0 - data.contact_height_m) / 1e-9
    p.add("contact", off0, min=off0 - 200.0, max=off0 + 200.0)  # nm relative to the data's contact start
    p.add("f0", 0.0, vary=fit_force_offset)  # pN added to the model force
    # pN/nm: the baseline slope's error (prior residual in :func:`residual`); fixed at 0 when not used
    p.add("tilt", 0.0, vary=_uses_tilt(data, fit_force_offset, fit_baseline_tilt))
    return p


def _start_nuisances(p: lmfit.Parameters, f0_name: str, tilt_name: str, nuisance: dict) -> None:
    """Start the free force offset (pN) and baseline tilt (pN/nm) parameters at a record's nuisance entry (the
    polish of :func:`_staged`); a fixed one, or one the entry lacks, keeps its value."""
    for name, key, unit in ((f0_name, "force_offset_N", 1e-12), (tilt_name, "baseline_tilt_N_per_m", TILT_UNIT)):
        if p[name].vary and nuisance.get(key) is not None:
            p[name].set(value=nuisance[key] / unit)


def _least_squares(data: AdhesiveData, model: AdhesiveModel, params: lmfit.Parameters, max_nfev: int,
                   jac: str = "2-point", keep_lowest: bool = False, gate=None, max_refused: int | None = None):
    """One weighted least-squares run of the path model from ``params``: (lmfit result, refusal messages).
    ``keep_lowest`` (a run cut short by ``max_nfev``: the race of :func:`_raced_starts`): the result's params and
    chisqr are those of the lowest evaluation of the run (an aborted run ends at its last evaluation: a trial step,
    a Jacobian column or a refused branch).  ``gate`` = (n, redchi): the run stops after n evaluations when its lowest
    χ²/dof is still above redchi (:func:`_race_gate`; the result then has ``gated`` True and its lowest evaluation
    kept); a run the gate lets pass is the same as without it.  ``max_refused`` (the race's first round): the run also
    ends after that many refused evaluations (:func:`_tracked_minimize`; with ``gate`` only when the gate would stop
    it)."""
    ma, mr = data.jump_masks()
    tilt = params["tilt"].vary
    n_res = int(ma.sum() + mr.sum()) + len(data.jumps) + int(tilt)
    failures = []

    def resid(pp):
        v = pp.valuesdict()
        hc = data.contact_height_m + v["contact"] * 1e-9
        try:
            Fa, Fr, path = model.forces(v["tension"] * UNITS["tension"], v["kappa"] * UNITS["kappa"],
                                        v["adhesion"] * UNITS["adhesion"], hc)
        except BranchRefused as exc:
            failures.append(str(exc))
            return np.full(n_res, 1e3)
        r = residual(data, Fa, Fr, path, hc, v["kappa"] * UNITS["kappa"], v["f0"] * 1e-12,
                     v["tilt"] * TILT_UNIT if tilt else None)
        if keep_lowest or gate is not None:
            c2 = float(np.sum(r * r))
            if c2 < lowest[0]:
                lowest[:] = [c2, dict(v)]
        return r

    lowest = [math.inf, None]
    return _tracked_minimize(resid, params, lowest, max_nfev, keep_lowest, gate, jac, failures, max_refused), failures


def _tracked_minimize(resid, params, lowest, max_nfev, keep_lowest, gate, jac="2-point", refused=None,
                      max_refused=None):
    """lmfit least squares of ``resid`` from ``params`` with the race's gate and lowest-evaluation bookkeeping of
    :func:`_least_squares` (``lowest`` = [χ², values, ...], filled by ``resid``); the result has ``gated`` and
    ``stopped_by`` ("gate", "refusals" or None: ended by lmfit itself).  ``refused``: the list ``resid`` appends
    a refused evaluation's message to; with ``max_refused`` the run stops once it holds that many (its lowest
    evaluation kept) — with ``gate``, only when the run is above the gate then (a start below it runs on)."""
    n_vary = sum(1 for n in params if params[n].vary)
    gated, stop = [False], [None]

    def cb(pp, nfev, out, *a, **k):
        if stop[0] is None:
            capped = max_refused is not None and refused is not None and len(refused) >= max_refused
            above = gate is not None and lowest[0] > gate[1] * max(np.size(out) - n_vary, 1)
            if gate is not None and above and (nfev >= gate[0] or capped):
                gated[0], stop[0] = True, ("gate" if nfev >= gate[0] else "refusals")
            elif gate is None and capped:
                stop[0] = "refusals"
            if stop[0] is not None:
                # lmfit re-evaluates an aborted run's last point when it stopped within 5 evaluations of max_nfev, and
                # that evaluation aborts again (raising): as for a run stopped far from its budget, no re-evaluation
                mini.max_nfev = max(int(mini.max_nfev or 0), nfev + 10)
        return stop[0] is not None

    use_cb = gate is not None or max_refused is not None
    mini = lmfit.Minimizer(resid, params, iter_cb=cb if use_cb else None)
    res = mini.minimize(method="least_squares", max_nfev=max_nfev, diff_step=1e-5, x_scale="jac", jac=jac)
    res.gated, res.stopped_by = gated[0], stop[0]
    if (keep_lowest or stop[0] is not None) and lowest[1] is not None and lowest[0] < res.chisqr:
        p = res.params.copy()
        for n, x in lowest[1].items():
            if p[n].vary:
                p[n].set(value=x)
        res.params, res.chisqr = p, lowest[0]
        res.message = f"{res.message} (its lowest evaluation kept: chi-square {lowest[0]:.6g})"
    return res


#: restarts after a least-squares run (:func:`_probes`): from its result each free physical parameter is moved by
#: ±PROBE_STEP_STDERR stderr (the contact height profiled at the moved values, the force offset kept); the lowest
#: probe starts a new run when its χ² is below the run's by more than PROBE_MIN_DROP; at most MAX_RESTARTS
#: rounds.  Why: a softened model jump (:func:`soften_jumps`) that passes a noisy data point just outside an
#: observed jump's window makes a local minimum one point deep (χ² drop ≲ r² of that point); measured at
#: R_pore/λ = 30 (issue 5, seed 5): the run stopped there 12.5 above the minimum the straight line to it
#: descends to without a barrier
PROBE_STEP_STDERR = 3.0
PROBE_MIN_DROP = 0.5
MAX_RESTARTS = 3


def _probes(data: AdhesiveData, model: AdhesiveModel, res, free, kappa0: float) -> list:
    """χ² around an lmfit result: for every free physical parameter and sign, the value moved by
    PROBE_STEP_STDERR stderr (10 % of the value, or 0.1 of its scaled unit at 0, when there is no stderr), the
    contact height profiled (:func:`_chi2_profile_contact`, the fitted force offset and baseline tilt kept); with two
    or more free, also ±PROBE_STEP_STDERR standard deviations along the major axis of their covariance.  Rows:
    parameter (or "major axis"), sign, step and value ({parameter: in its fit unit}), chi2 (inf when the
    branch was refused), contact_height_m."""
    p = res.params
    f0 = p["f0"].value * 1e-12
    tilt = p["tilt"].value * TILT_UNIT if p["tilt"].vary else None
    depth = data.contact_height_m - min(data.height_approach_m.min(), data.height_retract_m.min())

    centre = model.guess  # the branch at (or a Jacobian step from) the result

    def chi2_at(v):
        # every probe warm from the result's branch (3 stderr away), not from the previous probe (6 stderr)
        model.guess = centre if centre is not None else model.guess
        br = model.branch(v["tension"] * UNITS["tension"], v["kappa"] * UNITS["kappa"],
                          v["adhesion"] * UNITS["adhesion"], 1.3 * depth)
        return _chi2_profile_contact(model, br, v["kappa"] * UNITS["kappa"], force_offset_N=f0, tilt_N_per_m=tilt)
    return _probe_rows(res, free, kappa0, data.tip_radius_m, chi2_at)


def _probe_rows(res, free, kappa0: float, tip_radius_m: float, chi2_at) -> list:
    """The probes of :func:`_probes` (one curve) and :func:`_joint_probes` (several): ``chi2_at(values in fit
    units)`` gives (χ², contact height(s) profiled) or raises BranchRefused."""
    p = res.params
    vals = {n: p[n].value for n in ("tension", "kappa", "adhesion")}
    sc = Scales(tip_radius_m, vals["kappa"] * UNITS["kappa"])
    unit = {"tension": sc.tension_N_per_m(1.0) / UNITS["tension"], "kappa": 0.1 * kappa0 / UNITS["kappa"],
            "adhesion": sc.adhesion_J_per_m2(1.0) / UNITS["adhesion"]}
    names = [n for n in ("tension", "kappa", "adhesion") if n in free]
    moves = []  # (label, {parameter: step})
    for n in names:
        e = p[n].stderr
        step = PROBE_STEP_STDERR * float(e) if e is not None and np.isfinite(e) and e > 0 else \
            max(0.1 * abs(vals[n]), 0.1 * unit[n])
        moves.append((n, {n: step}))
    # with two or more free: also along the major axis of their covariance (the valley of correlated parameters)
    cov = getattr(res, "covar", None)
    if len(names) >= 2 and cov is not None and all(n in res.var_names for n in names):
        ix = [res.var_names.index(n) for n in names]
        sub = np.asarray(cov, float)[np.ix_(ix, ix)]
        if np.all(np.isfinite(sub)):
            ev, vec = np.linalg.eigh(sub)
            if ev[-1] > 0:
                axis = vec[:, -1] * math.sqrt(ev[-1]) * PROBE_STEP_STDERR
                moves.append(("major axis", {n: float(a) for n, a in zip(names, axis)}))
    rows = []
    for label, mv in moves:
        for sign in (-1, 1):
            v = dict(vals)
            for n, step in mv.items():
                v[n] = float(np.clip(vals[n] + sign * step, p[n].min, p[n].max))
            if v == vals:
                continue
            row = {"parameter": label, "sign": sign, "step": mv, "value": {n: v[n] for n in mv}, "chi2": math.inf,
                   "contact_height_m": None}
            try:
                row["chi2"], row["contact_height_m"] = chi2_at(v)
            except BranchRefused as exc:
                row["message"] = str(exc)
            rows.append(row)
    return rows


def _run_row(origin, res, data: AdhesiveData) -> dict:
    v = res.params
    return {"from": origin, "tension_N_per_m": v["tension"].init_value * UNITS["tension"],
            "adhesion_J_per_m2": v["adhesion"].init_value * UNITS["adhesion"],
            "bending_rigidity_J": v["kappa"].init_value * UNITS["kappa"],
            "contact_height_m": data.contact_height_m + v["contact"].init_value * 1e-9,
            "chisqr": float(res.chisqr), "nfev": int(res.nfev), "success": bool(res.success),
            "message": str(res.message),
            "result": {"tension_N_per_m": v["tension"].value * UNITS["tension"],
                       "adhesion_J_per_m2": v["adhesion"].value * UNITS["adhesion"],
                       "bending_rigidity_J": v["kappa"].value * UNITS["kappa"],
                       "contact_height_m": data.contact_height_m + v["contact"].value * 1e-9}}


def _exhausted(res, max_nfev) -> bool:
    """A least-squares run that stopped at its evaluation budget, not converged.  It is continued once from its
    end (measured: R_pore/λ = 30, seed 0, with the baseline-tilt nuisance a fifth column: stopped at 200
    evaluations at χ² 787.6, status not_converged, where the fit without the tilt converged in 95 to 564.5)."""
    return (not res.success) and int(res.nfev) >= int(max_nfev)


def _continued(res) -> lmfit.Parameters:
    p = res.params.copy()
    for n in p:
        p[n].init_value = p[n].value
    return p


def _restart_loop(run, run_row, probes, set_contacts, params, origin, max_nfev, restarts=MAX_RESTARTS, first=None):
    """The restart loop of :func:`fit_adhesive` and :func:`fit_adhesive_joint`: a least-squares run from ``params``
    (continued once from its end when it stopped at ``max_nfev``: :func:`_exhausted`), then up to ``restarts``
    rounds of probes and a new run from the lowest probe when it is below the current χ² by more than
    PROBE_MIN_DROP; the lowest-χ² run wins.  ``run(params)`` -> (lmfit result, refusal messages);
    ``run_row(origin, result)`` -> the run's row; ``probes(result)`` -> probe rows (:func:`_probe_rows`);
    ``set_contacts(params, contact_height_m)`` puts a probe's profiled contact height(s) into ``params``.
    ``first``: the (result, refusals) of the first run from ``params`` when it was already done.
    Returns (lmfit result, its refusals, runs, probe rounds, index of the chosen run, total least-squares
    evaluations, probe branches)."""
    res, failures = run(params) if first is None else first
    runs, rounds, chosen, nfev, n_probe = [run_row(origin, res)], [], 0, int(res.nfev), 0
    if _exhausted(res, max_nfev):   # once more from where it stopped (see _exhausted)
        res2, f2 = run(_continued(res))
        nfev += int(res2.nfev)
        runs.append(run_row(f"continued from run 0 (max_nfev={max_nfev} reached)", res2))
        if res2.chisqr <= res.chisqr:
            res, failures, chosen = res2, f2, 1
    for _ in range(max(int(restarts), 0)):
        pr = probes(res)
        n_probe += len(pr)
        best = min(pr, key=lambda r: r["chi2"], default=None)
        drop = res.chisqr - best["chi2"] if best is not None else -math.inf
        rounds.append({"from_run": chosen, "chisqr": float(res.chisqr), "probes": pr,
                       "restart": bool(drop > PROBE_MIN_DROP)})
        if not drop > PROBE_MIN_DROP:
            break
        p2 = res.params.copy()
        for n, x in best["value"].items():
            p2[n].set(value=x)
        set_contacts(p2, best["contact_height_m"])
        for n in p2:
            p2[n].init_value = p2[n].value
        res2, f2 = run(p2)
        nfev += int(res2.nfev)
        runs.append(run_row(f"probe {best['parameter']} {'+' if best['sign'] > 0 else '-'}"
                            f"{PROBE_STEP_STDERR:g} stderr from run {chosen}", res2))
        if not res2.chisqr < res.chisqr:
            break
        res, failures, chosen = res2, f2, len(runs) - 1
    return res, failures, runs, rounds, chosen, nfev, n_probe


def _fit_with_restarts(data: AdhesiveData, model: AdhesiveModel, params, free, kappa0, max_nfev, origin,
                       restarts=MAX_RESTARTS, first=None):
    """:func:`_restart_loop` of one curve: runs of :func:`_least_squares`, probes of :func:`_probes`."""
    def set_contact(p2, hc):
        c = (hc - data.contact_height_m) / 1e-9
        p2["contact"].set(value=float(np.clip(c, p2["contact"].min, p2["contact"].max)))
    return _restart_loop(lambda p_: _least_squares(data, model, p_, max_nfev),
                         lambda o, r_: _run_row(o, r_, data),
                         lambda r_: _probes(data, model, r_, free, kappa0), set_contact, params, origin, max_nfev,
                         restarts, first)


def fit_adhesive(data: AdhesiveData, bending_rigidity_J: float | None = None, tension_N_per_m: float | None = None,
                 adhesion_J_per_m2: float | None = None, free=("tension", "adhesion"), max_nfev: int = 200,
                 strategy: str = "adhesive", search: bool | None = None, fit_force_offset: bool = True,
                 dt: float | None = None, restarts: int = MAX_RESTARTS, fit_baseline_tilt: bool = True,
                 workers: int = 1) -> FitRecord:
    """Fit the adhesive-tip path model; ``free`` ⊆ {tension, kappa, adhesion} (contact is always free).

    Start values: κ = ``bending_rigidity_J`` (required when κ is fixed; default 20 k_BT when free);
    σ and w as given, else from :func:`start_search` (``search`` defaults to True when either is
    missing); the contact height from the search or the first deviation of the approach.
    ``fit_force_offset``: a constant force offset (pN) as a nuisance parameter — the baseline line is
    extrapolated from the far approach into the contact region, and its error (≈ the noise over
    √N times the lever arm) is otherwise fitted as membrane force; the free parts before contact and
    after snap-off pin the offset.
    ``fit_baseline_tilt`` (with ``fit_force_offset`` and a known baseline covariance): the error of the baseline
    line's slope as a nuisance too — a tilt t of the model force about the contact start height with the Gaussian
    prior residual t / stderr(slope) of the baseline fit (its offset error is in f0), so that the stderrs of σ, κ,
    w include the baseline's uncertainty (measured without it: σ coverage 75 % with the fitted baseline vs 100 %
    with the true one, reports/adhesion_choice.md); settings["baseline_tilt"] says whether and why.
    ``dt``: the RK4 step of the branch solves; the record's settings["solver"] gives the path error it caused at
    the result, measured against :func:`reference_dt`, and (``shift_over_stderr``) how far that error moves each free σ, κ,
    w in units of its stderr (:func:`solver_shift`).  None (default): staged (:func:`_staged`) — the fit at
    COARSE_DT, then a polish when the coarse numerical error moves a parameter by more than SOLVER_SHIFT_MAX
    stderr; settings["stages"] lists the stages, settings["solver"] is the reported stage's.
    ``workers``: processes for the start search's rows (:func:`start_search`; the same numbers with any count).
    ``restarts``: rounds of probes around the result and restarts from a lower probe (:func:`_fit_with_restarts`;
    0: one least-squares run).  settings["runs"] lists every run (start, χ², evaluations, result),
    settings["chosen_run"] the one reported (lowest χ²), settings["probe_rounds"] the probes' χ²; the record's
    ``nfev`` counts the evaluations of all runs.
    With the start search for both σ and w and more than one local minimum on its grid: the best grid point and up
    to MAX_SEARCH_STARTS other local minima are raced (:func:`_raced_starts`: RACE_NFEV evaluations each, then the
    restart loop from the lowest until one is not poor (redchi_check)), the lowest χ² is reported;
    settings["search_starts"] lists the starts (grid σ̃, w̃, contact, race χ² and evaluations, final χ², redchi,
    continued, chosen).  With one local minimum the fit runs from it as without the race."""
    kw = dict(bending_rigidity_J=bending_rigidity_J, tension_N_per_m=tension_N_per_m,
              adhesion_J_per_m2=adhesion_J_per_m2, free=free, max_nfev=max_nfev, strategy=strategy,
              fit_force_offset=fit_force_offset, fit_baseline_tilt=fit_baseline_tilt)
    if dt is not None:
        return _fit_adhesive_at(data, search=search, dt=dt, restarts=restarts, workers=workers, **kw)
    t0 = time.perf_counter()
    coarse = _fit_adhesive_at(data, search=search, dt=COARSE_DT, restarts=restarts, workers=workers, **kw)

    def polish(rec, dt_):
        nu = rec.nuisance.get(data.curve_id, {})
        start = dict(kw, bending_rigidity_J=rec.bending_rigidity_J, tension_N_per_m=rec.tension_N_per_m,
                     adhesion_J_per_m2=rec.adhesion_J_per_m2)
        return _fit_adhesive_at(data, search=False, dt=dt_, restarts=0, _nuisance=nu, **start)
    return _staged(coarse, polish, t0)


def _fit_adhesive_at(data: AdhesiveData, bending_rigidity_J: float | None = None, tension_N_per_m: float | None = None,
                 adhesion_J_per_m2: float | None = None, free=("tension", "adhesion"), max_nfev: int = 200,
                 strategy: str = "adhesive", search: bool | None = None, fit_force_offset: bool = True,
                 dt: float | None = None, restarts: int = MAX_RESTARTS, fit_baseline_tilt: bool = True,
                 workers: int = 1, _nuisance: dict | None = None) -> FitRecord:
    """:func:`fit_adhesive` at one RK4 step ``dt`` (not None).  ``_nuisance`` (the polish of :func:`_staged`): the
    contact height, force offset and baseline tilt to start from (a record's nuisance entry) instead of profiling the
    contact height at the start values."""
    t0 = time.perf_counter()
    free = tuple(free)
    bad = set(free) - {"tension", "kappa", "adhesion"}
    if bad:
        raise ValueError(f"free: expected a subset of tension, kappa, adhesion, got {sorted(bad)}")
    if "kappa" not in free and bending_rigidity_J is None:
        raise ValueError("bending_rigidity_J: required when kappa is fixed")
    kappa0 = bending_rigidity_J if bending_rigidity_J is not None else 20 * 4.11e-21
    if search is None:
        search = tension_N_per_m is None or adhesion_J_per_m2 is None
    sc = Scales(data.tip_radius_m, kappa0)
    hc0, table = data.contact_height_m, []
    model = None
    if search:
        table, best, model = start_search(data, kappa0, dt=dt, workers=workers)
        if not math.isfinite(best["chi2"]):
            rec = FitRecord(strategy=strategy, model="nonlinear-origin-branch", n_curves=1, curve_ids=[data.curve_id],
                            status="failed", message="no start value: the branch solver refused every grid point, "
                            f"e.g. {table[-1]['message']}", n_points=data.n_points)
            rec.elapsed_s = time.perf_counter() - t0
            return rec
        sigma0 = tension_N_per_m if tension_N_per_m is not None else sc.tension_N_per_m(best["sigma"])
        w0 = adhesion_J_per_m2 if adhesion_J_per_m2 is not None else sc.adhesion_J_per_m2(best["w"])
        hc0 = best["contact_height_m"]
    else:
        sigma0, w0 = tension_N_per_m, adhesion_J_per_m2
    model = model or AdhesiveModel(data, dt=dt)
    contact_start = "start search" if search else "profiled at the start values"
    if not search and _nuisance is not None and _nuisance.get("contact_height_m") is not None:
        hc0, contact_start = _nuisance["contact_height_m"], "the coarse stage's result"
    elif not search:  # the contact height at the start values, profiled (a branch is cheap to reuse)
        depth = data.contact_height_m - min(data.height_approach_m.min(), data.height_retract_m.min())
        try:
            _, hc0 = _chi2_profile_contact(model, model.branch(sigma0, kappa0, w0, 1.3 * depth), kappa0)
        except BranchRefused as exc:  # said in the record's settings; the fit starts from the first deviation
            contact_start = f"first deviation of the approach (the start branch was refused: {exc})"
    p = _start_parameters(data, free, kappa0, sigma0, w0, hc0, fit_force_offset, fit_baseline_tilt)
    if _nuisance is not None:  # the coarse stage's force offset and tilt
        _start_nuisances(p, "f0", "tilt", _nuisance)
    others = ([r for r in _grid_local_minima(table) if r is not best][:MAX_SEARCH_STARTS]
              if search and tension_N_per_m is None and adhesion_J_per_m2 is None else [])
    grid = getattr(model, "grid_branches", {})
    grid_state = lambda row: grid.get((row["sigma"], row["w"]))  # a grid point's branch(es) of the start search
    if not others:
        if search and tension_N_per_m is None and adhesion_J_per_m2 is None:
            model.set_warm_state(grid_state(best))  # from the best grid point's own branch (else the search's last)
        res, failures, runs, rounds, chosen, nfev, n_probe = _fit_with_restarts(
            data, model, p, free, kappa0, max_nfev, "start search" if search else "given start values", restarts)
        starts = [_start_entry(best, hc0, res, chosen=True)] if search else []
    else:
        cands = [(best, hc0, p)] + [(r, r["contact_height_m"], _start_parameters(
            data, free, kappa0, sc.tension_N_per_m(r["sigma"]), sc.adhesion_J_per_m2(r["w"]), r["contact_height_m"],
            fit_force_offset, fit_baseline_tilt)) for r in others]
        n_data = int(sum(m.sum() for m in data.jump_masks())) + len(data.jumps)
        model.set_warm_state(grid_state(best))
        out, starts, nfev, n_probe = _searched_fit(
            cands, lambda p_, n_, cap=None: _least_squares(data, model, p_, n_, keep_lowest=True, max_refused=cap),
            lambda p_, origin, first: _fit_with_restarts(data, model, p_, free, kappa0, max_nfev, origin, restarts,
                                                         first),
            lambda o, r_: _run_row(o, r_, data),
            lambda p_: _least_squares(data, model, p_, max_nfev, gate=(RACE_FIRST_NFEV, _race_gate(n_data)),
                                      max_refused=RACE_MAX_REFUSED),
            state=(model.warm_state, model.set_warm_state, grid_state))
        res, failures, runs, rounds, chosen = out
        row = next(st for st in starts if st["chosen"])
        sigma0, w0, hc0 = sc.tension_N_per_m(row["sigma"]), sc.adhesion_J_per_m2(row["w"]), row["contact_height_m"]
    rec = FitRecord(strategy=strategy, model="nonlinear-origin-branch", n_curves=1, curve_ids=[data.curve_id])
    _fill_record(rec, res, data, failures, [(data, "contact", "f0", "tilt")])
    rec.nfev = nfev
    if rec.status == "poor_fit":
        rec.message += "; " + _tried(table, runs, rounds, starts)
    at = _at_result(model, rec, data)
    solver = _solver_check(model, rec, data, at, res)
    jumps = [dict(j) for j in data.jumps]
    if jumps:
        terms = [None] * len(jumps)
        if isinstance(at, tuple):
            hc, Fa, Fr, path = at
            terms = [float(t) for t in residual(data, Fa, Fr, path, hc, rec.bending_rigidity_J)[-len(jumps):]]
        for j, t in zip(jumps, terms):
            j["model_offset_over_stderr"] = t
    rec.settings = {"free": list(free), "max_nfev": max_nfev, "fit_force_offset": fit_force_offset,
                    "baseline_tilt": _tilt_settings([data], fit_force_offset, fit_baseline_tilt),
                    "solver": solver, "observed_jumps": jumps, "n_branches": model.n_branches,
                    "n_cold_starts": model.n_cold, "n_reused_branches": model.n_reused, "start": {"tension_N_per_m": sigma0, "bending_rigidity_J": kappa0,
                                                            "adhesion_J_per_m2": w0, "contact_height_m": hc0,
                                                            "contact_from": contact_start},
                    "start_search": table, "search_starts": starts, "race": _race_settings(), "runs": runs,
                    "chosen_run": chosen,
                    "probe_rounds": rounds, "n_probe_branches": n_probe,
                    "restarts": {"max_restarts": restarts, "probe_step_stderr": PROBE_STEP_STDERR,
                                 "min_chi2_drop": PROBE_MIN_DROP,
                                 "chisqr_of_runs": [r["chisqr"] for r in runs],
                                 "nfev_of_the_chosen_run": int(res.nfev)}}
    rec.elapsed_s = time.perf_counter() - t0
    return rec


def _tried(table, runs, rounds, starts=()) -> str:
    """What a fit tried before it ended (the poor_fit message): start search, its starts, runs, probe rounds."""
    ok = [r for r in table if math.isfinite(r["chi2"])]
    srch = (f"the start search ({len(table)} grid points, {len(table) - len(ok)} refused, best χ² "
            f"{min(r['chi2'] for r in ok):.4g})" if ok else "given start values")
    if len(starts) > 1:
        srch += ", " + str(len(starts)) + " of its local minima as starts (" + ", ".join(
            f"sigma~={st['sigma']:.3g} w~={st['w']:.3g}: "
            + (f"race χ² {st['race_chisqr']:.4g} after {st['race_nfev']} evaluations" if st.get("race_nfev") else
               "not raced")
            + (f", final χ² {st['chisqr']:.4g}" if st["continued"] else ", not continued") for st in starts) + ")"
    return (f"tried: {srch}; reported start: {len(runs)} least-squares run(s) (χ² "
            + ", ".join(f"{r['chisqr']:.4g}" for r in runs)
            + f"), {len(rounds)} probe round(s), none lower at the end")


#: further starts of the start search: besides its best grid point, at most this many other local minima of the grid
#: (:func:`_grid_local_minima`, lowest χ² first) take part in the race of :func:`_raced_starts`
MAX_SEARCH_STARTS = 3
#: least-squares evaluations of each start in the race (:func:`_raced_starts`): about six Gauss–Newton iterations
#: with five free parameters — the large-pore case's right start (grid σ̃ 6.06, w̃ 11.2) is within 1 % of its minimum
#: in σ̃ after ten evaluations, where the best grid point's (σ̃ 1.22, w̃ 4.5) ends 55× higher in χ² after 200
RACE_NFEV = 36
#: the race's first round: RACE_FIRST_NFEV evaluations from every start; only those whose χ² is then within
#: RACE_KEEP_FACTOR of the lowest run on to RACE_NFEV, the others are continued only when every kept one ends poor
#: (a start in a valley that runs into the branch splitting spends most of its evaluations on refused branches:
#: measured at R_pore/λ 30, ten refusals of ~2 s in 36 evaluations)
RACE_FIRST_NFEV = 12
RACE_KEEP_FACTOR = 10.0
#: the race's first round (and the best grid point's gated run, when above the gate) also ends after this many refused
#: evaluations: a refused branch (the branch splitting) costs 5–10 converged evaluations at R_pore/λ 30 (failed
#: homotopies, then the cold trace up to the turn), and a start whose first steps run into the splitting twice is in a
#: valley that runs into it (measured at R_pore/λ 30, benchmarks/adhesive_fit_speed: the two wrong starts' first rounds
#: had 3 and 4 refusals, the right start's none).  It is ranked by its lowest χ² so far and, like every start not
#: kept, continued when every kept one ends poor (settings["search_starts"]: race_stopped_by)
RACE_MAX_REFUSED = 2
#: the race's gate (:func:`_race_gate`): a fit from the best grid point still this many times above the poor-fit
#: limit after RACE_FIRST_NFEV evaluations races the other local minima at once (measured at R_pore/λ 30: redchi ~90
#: there, in the wrong valley); below it the fit runs on undisturbed, the others only raced if it ends poor
RACE_GATE_FACTOR = 10.0


def _race_settings() -> dict:
    """The race's rules, as recorded in a fit's settings (its starts' rounds and stops are in "search_starts")."""
    return {"first_round_nfev": RACE_FIRST_NFEV, "nfev": RACE_NFEV, "keep_factor": RACE_KEEP_FACTOR,
            "gate_factor": RACE_GATE_FACTOR, "first_round_max_refused": RACE_MAX_REFUSED,
            "starts": "every start but a gated best grid point begins cold at its grid point; a start's later rounds "
                      "begin from its own last branch"}


def _race_gate(data_size: int) -> float:
    """redchi above which the fit from the start search's best grid point, after RACE_FIRST_NFEV evaluations, makes
    the grid's other local minima race (:func:`_searched_fit`): RACE_GATE_FACTOR times the poor-fit limit."""
    return RACE_GATE_FACTOR * poor_fit_redchi(data_size)


def _searched_fit(cands, short_run, full_run, run_row, gated_run, state=None):
    """The fit from the start search (one helper for :func:`fit_adhesive` and :func:`fit_adhesive_joint`).
    ``cands``: [(grid row, contact height(s), lmfit parameters)], the best grid point first, then up to
    MAX_SEARCH_STARTS other local minima of the grid.  The best grid point's first least-squares run goes through
    the gate (``gated_run(params)`` -> (result, refusals); its ``gated``: still above :func:`_race_gate` after
    RACE_FIRST_NFEV evaluations or RACE_MAX_REFUSED refused ones, so stopped there):
    * passed: the restart loop from it (``full_run(params, origin, first)``), as without the other minima; when it
      ends poor (:func:`redchi_check`) the others are raced (:func:`_raced_starts`), the lowest χ² is reported;
    * stopped: every start is raced, its stopped run being the best grid point's first round.
    Returns ((result, refusals, runs, probe rounds, chosen run), starts, evaluations, probe branches); starts as
    :func:`_raced_starts`' (chosen: the lowest final χ², derived at the end, not carried along)."""
    row, hc, params = cands[0]
    first = gated_run(params)
    if first[0].gated:
        return _raced_starts(cands, short_run, lambda p_, origin: full_run(p_, origin, None), run_row, first=first,
                             state=state)
    out = full_run(params, "start search", first)
    starts = [_start_entry(row, hc, out[0])]
    result, nfev, n_probe = out[:5], out[5], out[6]
    if len(cands) > 1 and redchi_check(out[0].redchi, out[0].nfree)[2]:
        raced, rest, n2, p2 = _raced_starts(cands[1:], short_run, lambda p_, origin: full_run(p_, origin, None),
                                            run_row, state=state)
        nfev, n_probe = nfev + n2, n_probe + p2
        starts += rest
        if raced[0].chisqr < result[0].chisqr:
            result = raced
    _mark_chosen(starts)
    return result, starts, nfev, n_probe


def _start_entry(row, hc, final=None, race=None, chosen=False) -> dict:
    """One entry of settings["search_starts"]: the grid row's σ̃, w̃, the contact height(s), the race's χ² and
    evaluations (``race``: its least-squares result; None: not raced), the final χ² and redchi (``final``: the
    result of the continued fit; None: not continued), and whether it is the reported one."""
    return {"sigma": row["sigma"], "w": row["w"], "contact_height_m": hc,
            "race_chisqr": None if race is None else float(race.chisqr),
            "race_nfev": None if race is None else int(race.nfev), "race_rounds": 0 if race is None else 1,
            "race_stopped_by": None if race is None else getattr(race, "stopped_by", None),
            "kept": race is None, "chisqr": None if final is None else float(final.chisqr),
            "redchi": None if final is None else float(final.redchi), "continued": final is not None,
            "chosen": chosen}


def _mark_chosen(starts) -> None:
    """chosen = the continued start with the lowest final χ² (the one whose fit is reported)."""
    low = min((st for st in starts if st["continued"]), key=lambda st: st["chisqr"])
    for st in starts:
        st["chosen"] = st is low


def _raced_starts(cands, short_run, full_run, run_row, first=None, state=None):
    """The start search's local minima as starts, raced: from every start (``cands``: [(grid row, contact height(s),
    lmfit parameters)], the best grid point first) a least-squares run of RACE_FIRST_NFEV evaluations
    (``short_run(params, max_nfev, max_refused)`` -> (result, refusals), its lowest evaluation kept; it also ends
    after RACE_MAX_REFUSED refused evaluations), those within
    RACE_KEEP_FACTOR of the lowest χ² on to RACE_NFEV in all; then, lowest χ² first (the kept ones before the
    others), the full restart loop (``full_run(params, origin)`` -> the 7-tuple of :func:`_restart_loop`) continued
    from where its race ended, until one is not poor (:func:`redchi_check`).  The grid's χ² ranks its minima badly
    where χ² changes by 10³ between grid neighbours (R_pore/λ 30: the best grid point lies in a valley that runs
    into the branch splitting, redchi 78 at its end, the third in the truth's); a few iterations rank them by the
    valleys they lead to, at a fraction of a full fit each.  Returns ((result, refusals, runs, probe rounds, chosen
    run), starts, evaluations, probe branches); starts: per start the grid σ̃, w̃, contact height(s), the race's χ²,
    evaluations and rounds, the final χ² and redchi (None when it was not continued), continued, and chosen — the
    lowest final χ² (the one reported).  The chosen start's runs begin with its race runs.  ``first``: the (result,
    refusals) of the first start's first round when it was already run.  A start's parameters may be a function
    returning (contact height(s), parameters), called when the start is raced.  ``state`` = (get, put[, at_grid]):
    the model's warm-start branch(es); every round after a start's first (its continuation, its full run) begins from
    the branch that start's previous round ended on, not from another start's, and the first round of every start
    but the first when ``first`` is given (its gated run) begins from its grid point's own branch of the start search
    (``at_grid(row)``; without it, or None there, a cold start at its grid point) — warm from another start's
    branch, several grid steps away in σ̃ and w̃, the homotopies mostly fail and cost up to the cold start once more
    before it (measured at R_pore/λ 30) — so a start's fit does not depend on which starts were raced before it."""
    get, put = (state[0], state[1]) if state is not None else (lambda: None, lambda g: None)
    at_grid = state[2] if state is not None and len(state) > 2 else (lambda row: None)
    starts, races, saved, nfev, n_probe = [], [], [], 0, 0
    for k, (row, hc, params) in enumerate(cands):
        if k or first is None:
            put(at_grid(row))   # its grid point's branch, else cold there (see above)
        if callable(params):   # made when needed (the joint fit profiles every curve's contact for it)
            hc, params = params()
        r_ = short_run(params, RACE_FIRST_NFEV, RACE_MAX_REFUSED)[0] if (k or first is None) else first[0]
        nfev += int(r_.nfev)
        races.append([run_row(f"start search, race from grid point sigma~={row['sigma']:.4g} w~={row['w']:.4g}", r_),
                      r_])
        starts.append(_start_entry(row, hc, race=r_))
        saved.append(get())
    low = min(st["race_chisqr"] for st in starts)
    for i, (st, race) in enumerate(zip(starts, races)):
        st["kept"] = bool(st["race_chisqr"] <= RACE_KEEP_FACTOR * low)
        if st["kept"] and not race[-1].success and RACE_NFEV > st["race_nfev"]:
            put(saved[i])
            r_, _ = short_run(_continued(race[-1]), RACE_NFEV - st["race_nfev"])
            saved[i] = get()
            nfev += int(r_.nfev)
            race.insert(-1, run_row("start search, race continued", r_))
            st.update(race_nfev=st["race_nfev"] + int(r_.nfev), race_rounds=2)
            if r_.chisqr <= race[-1].chisqr:
                race[-1] = r_
                st["race_chisqr"] = float(r_.chisqr)
    best_out = None
    for k in sorted(range(len(cands)), key=lambda i: (not starts[i]["kept"], starts[i]["race_chisqr"])):
        st, r0 = starts[k], races[k][-1]
        origin = (f"start search, grid point sigma~={st['sigma']:.4g} w~={st['w']:.4g} ("
                  + ("its best" if k == 0 else "a local minimum") + f"; continued after {st['race_nfev']} "
                  f"evaluations of the race of {len(cands)} starts)")
        put(saved[k])
        out = full_run(_continued(r0), origin)
        nfev, n_probe = nfev + out[5], n_probe + out[6]
        st.update(chisqr=float(out[0].chisqr), redchi=float(out[0].redchi), continued=True)
        runs = races[k][:-1] + out[2]
        out = (out[0], out[1], runs, out[3], out[4] + len(races[k]) - 1)
        if best_out is None or out[0].chisqr < best_out[0].chisqr:
            best_out = out
        if not redchi_check(out[0].redchi, out[0].nfree)[2]:
            break
    _mark_chosen(starts)
    return best_out, starts, nfev, n_probe


def _grid_local_minima(table) -> list:
    """The start search's rows whose finite χ² is not above any grid neighbour's (σ̃ and w̃ neighbours; a refused
    neighbour counts as higher), lowest χ² first."""
    sig = sorted({r["sigma"] for r in table})
    ws = sorted({r["w"] for r in table})
    at = {(r["sigma"], r["w"]): r for r in table}
    out = []
    for r in table:
        if not math.isfinite(r["chi2"]):
            continue
        i, j = sig.index(r["sigma"]), ws.index(r["w"])
        nb = [at.get((sig[a], ws[b])) for a, b in ((i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1))
              if 0 <= a < len(sig) and 0 <= b < len(ws)]
        if all(q is None or not q["chi2"] < r["chi2"] for q in nb):
            out.append(r)
    return sorted(out, key=lambda r: r["chi2"])


def _at_result(model: AdhesiveModel, rec: FitRecord, data: AdhesiveData):
    """(contact height, approach and retraction forces, path) of the model at the fit's result, or a
    message (str) saying why there is none."""
    if rec.tension_N_per_m is None or rec.adhesion_J_per_m2 is None or model.guess is None:
        return "no fitted values"
    hc = rec.nuisance.get(data.curve_id, {}).get("contact_height_m")
    if hc is None:
        return "no fitted contact height"
    try:
        return (hc, *model.forces(rec.tension_N_per_m, rec.bending_rigidity_J, rec.adhesion_J_per_m2, hc))
    except BranchRefused as exc:
        return f"model at the result refused: {exc}"


def _solver_check(model: AdhesiveModel, rec: FitRecord, data: AdhesiveData, at, res=None) -> dict:
    """The fit's solver error at its result (``at`` from :func:`_at_result`): the path forces at
    ``model.dt`` against a branch at :func:`reference_dt` (warm from the result's branch), and the branch
    spline's error, both in noise units.
    With ``res`` (the reported least-squares run): ``shift_over_stderr``, the move of each free σ, κ, w, in its
    stderr, that the numerical error makes — the residual change from dt to the reference step plus that from the
    branch's spline grid to the grid refined to a quarter of the fit's tolerance (:func:`solver_shift`; None when it
    cannot be computed); ``shift_parts`` the two alone ("dt", "spline").  In the record's message: a shift above
    SOLVER_SHIFT_MAX, or without a shift a path error above 0.05 noise."""
    out = {"dt": model.dt, "reference_dt": reference_dt(model.dt), "max_path_error_over_noise": None,
           "spline_error_over_noise": None, "shift_over_stderr": None, "shift_parts": None}
    if not isinstance(at, tuple):
        out["message"] = at
        return out
    hc, Fa, Fr, _ = at
    kappa = rec.bending_rigidity_J
    try:
        ref = AdhesiveModel(data, dt=out["reference_dt"])
        ref.guess = model.guess
        Ra, Rr, ref_path = ref.forces(rec.tension_N_per_m, kappa, rec.adhesion_J_per_m2, hc)
    except BranchRefused as exc:
        out["message"] = f"reference solve refused: {exc}"
        return out
    err = float(np.max(np.abs(np.concatenate([Fa - Ra, Fr - Rr])))) / data.noise_N
    spl, (spl_path,), (fine,) = _spline_check(model.guess, [(data, hc, Fa, Fr)], kappa)
    out.update(max_path_error_over_noise=err, spline_error_over_noise=spl, spline_path_error_over_noise=spl_path)
    if res is not None:
        v = res.params.valuesdict()
        f0, tilt = v["f0"] * 1e-12, (v["tilt"] * TILT_UNIT if res.params["tilt"].vary else None)
        r0 = residual(data, Fa, Fr, at[3], hc, kappa, f0, tilt)
        d_dt = residual(data, Ra, Rr, ref_path, hc, kappa, f0, tilt) - r0
        d_spl = np.zeros_like(r0) if fine is None else residual(data, *fine, hc, kappa, f0, tilt) - r0
        _set_shifts(out, res, d_dt, d_spl)
    _solver_message(rec, out, model.dt)
    return out


def _set_shifts(out: dict, res, d_dt, d_spl) -> None:
    """out["shift_over_stderr"] (the dt and spline residual changes together) and out["shift_parts"] from the
    reported run ``res``'s Jacobian (:func:`solver_shift`)."""
    jac, names = getattr(res, "jac", None), list(res.var_names)
    out["shift_over_stderr"] = solver_shift(jac, names, d_dt + d_spl)
    out["shift_parts"] = {"dt": solver_shift(jac, names, d_dt), "spline": solver_shift(jac, names, d_spl)}


def _solver_message(rec: FitRecord, out: dict, dt: float) -> None:
    """Say in the record's message when the numerical error matters: a shift above SOLVER_SHIFT_MAX stderr, or
    (no shift known) a path or spline error above 0.05 noise."""
    sh = out.get("shift_over_stderr")
    add = None
    if sh:
        k = max(sh, key=lambda q: abs(sh[q]))
        if abs(sh[k]) > SOLVER_SHIFT_MAX:
            add = (f"numerical error at the result (dt={dt:g}, spline grid) moves {k} by {sh[k]:+.2g} stderr; "
                   "the fit's numbers carry it")
    else:
        worst = max(out.get("max_path_error_over_noise") or 0.0, out.get("spline_path_error_over_noise")
                    if out.get("spline_path_error_over_noise") is not None else math.inf)
        if worst > 0.05:
            add = f"solver error {worst:.2g} noise at the result (dt={dt:g}, spline); the fit's numbers carry it"
    if add:
        rec.message = (rec.message + "; " if rec.message and rec.message != "ok" else "") + add


def solver_shift(jac, var_names, delta, names=("tension", "kappa", "adhesion")) -> dict | None:
    """How far a change ``delta`` of the residual vector (the solver error: the residuals at the reference step minus those
    at the fit's dt, same parameters) moves the least-squares minimum, per parameter in ``names`` among
    ``var_names``, in units of its stderr: the Gauss–Newton step δ = −(JᵀJ)⁻¹Jᵀ·delta over sqrt((JᵀJ)⁻¹_kk), with
    ``jac`` the fit's Jacobian J of the residuals at its solution (columns: ``var_names``, fit units; the stderr is
    the unscaled one, ≤ the reported one when redchi > 1).  Linear in delta: exact for a small solver error on a
    locally linear model.  None when there is no Jacobian, its shape does not match or it is rank deficient."""
    if jac is None:
        return None
    J, d = np.asarray(jac, float), np.asarray(delta, float)
    if J.ndim != 2 or J.shape != (d.size, len(var_names)) or not (np.all(np.isfinite(J)) and np.all(np.isfinite(d))):
        return None
    Q, R = np.linalg.qr(J)
    diag = np.abs(np.diag(R))
    if diag.size == 0 or not diag.min() > 1e-12 * diag.max():
        return None
    step = -linalg.solve_triangular(R, Q.T @ d)
    se = np.sqrt(np.sum(linalg.solve_triangular(R, np.eye(R.shape[0])) ** 2, axis=1))
    return {n: float(step[k] / se[k]) for k, n in enumerate(var_names) if n in names}


def _stage_row(rec: FitRecord, dt: float) -> dict:
    """One entry of settings["stages"]: the stage's dt, status, χ², evaluations, branch solves, time, values and
    its solver check (path error, shift of the parameters in stderr)."""
    sol = (rec.settings or {}).get("solver") or {}
    return {"dt": dt, "status": rec.status, "chisqr": rec.chisqr, "nfev": rec.nfev, "elapsed_s": rec.elapsed_s,
            "n_branches": (rec.settings or {}).get("n_branches"), "tension_N_per_m": rec.tension_N_per_m,
            "bending_rigidity_J": rec.bending_rigidity_J, "adhesion_J_per_m2": rec.adhesion_J_per_m2,
            "max_path_error_over_noise": sol.get("max_path_error_over_noise"),
            "shift_over_stderr": sol.get("shift_over_stderr")}


def _small_shift(sh) -> bool:
    return sh is not None and all(abs(x) <= SOLVER_SHIFT_MAX for x in sh.values())


def _staged(coarse: FitRecord, polish, t0: float) -> FitRecord:
    """The staged fit (dt=None, see COARSE_DT): ``coarse`` is the fit at COARSE_DT; it is the result when its numerical
    error moves every free σ, κ, w by at most SOLVER_SHIFT_MAX stderr (settings["solver"]["shift_over_stderr"]).
    Else a polish, ``polish(record, dt)`` (one least-squares run from the record's values, its first branch a cold
    start on a grid made there): at COARSE_DT when the dt part of the shift alone is within the bound (the spline grid
    was the problem: a new grid suffices), and at FIT_DT when that is not, or when the polish at COARSE_DT is still
    above the bound (or a shift could not be computed).  A coarse fit without values (status failed) is returned as
    it is.  The reported record's settings["stages"] lists every stage (:func:`_stage_row`, with "kept" and why), its
    settings["start_search"], ["search_starts"], ["runs"] and ["probe_rounds"] hold the coarse stage's search and
    runs, then the polishes' (every run and probe round says its "dt"; a χ² compares only with those of the same dt
    and grid); nfev and the branch counts are totals; elapsed_s is the whole time."""
    def sol(rec):
        return (rec.settings or {}).get("solver") or {}
    stages = [(coarse, COARSE_DT)]
    whys = []
    while coarse.tension_N_per_m is not None and coarse.status != "failed":
        rec, dt = stages[-1]
        sh = sol(rec).get("shift_over_stderr")
        if _small_shift(sh) or dt == FIT_DT:
            whys.append(f"its numerical error moves no free parameter by more than {SOLVER_SHIFT_MAX:g} stderr"
                        if _small_shift(sh) else "the finest stage (its shift is in settings['solver'])")
            break
        dt_part = (sol(rec).get("shift_parts") or {}).get("dt")
        nxt = COARSE_DT if len(stages) == 1 and _small_shift(dt_part) else FIT_DT
        whys.append("the shift could not be computed" if sh is None else
                    f"its numerical error moves {max(sh, key=lambda k: abs(sh[k]))} by "
                    f"{max(abs(x) for x in sh.values()):.3g} stderr (> {SOLVER_SHIFT_MAX:g}); polished at dt {nxt:g}"
                    + (" on a new grid (the dt part alone is within the bound)" if nxt == COARSE_DT else ""))
        stages.append((polish(rec, nxt), nxt))
    rows = [dict(_stage_row(r, dt), kept=(k == len(stages) - 1), why=(whys[k] if k < len(whys) else "no values to polish"))
            for k, (r, dt) in enumerate(stages)]
    final, fdt = stages[-1]
    cs, fs = coarse.settings or {}, dict(final.settings or {})
    fs["stages"] = rows
    if len(stages) > 1:
        for k in ("start_search", "search_starts", "race"):
            if k in cs:
                fs[k] = cs[k]
        fs["start"] = dict(cs.get("start") or {}, polish_start="the previous stage's result")
    runs, rounds, off = [], [], 0
    for r, dt in stages:
        st = r.settings or {}
        runs += [dict(x, dt=dt) for x in st.get("runs", [])]
        rounds += [dict(x, dt=dt) for x in st.get("probe_rounds", [])]
        if r is not final:
            off += len(st.get("runs", []))
    fs["runs"], fs["probe_rounds"] = runs, rounds
    fs["chosen_run"] = off + ((final.settings or {}).get("chosen_run") or 0)
    for k in ("n_branches", "n_cold_starts", "n_reused_branches", "n_probe_branches"):
        if all(k in (r.settings or {}) for r, _ in stages):
            fs[k] = sum((r.settings or {})[k] for r, _ in stages)
    final.settings = fs
    final.nfev = sum((r.nfev or 0) for r, _ in stages)
    if len(stages) > 1 and final.status == "poor_fit":
        final.message += f"; the coarse stage (dt={COARSE_DT:g}) before it: {coarse.message}"
    final.elapsed_s = time.perf_counter() - t0
    return final


def _spline_check(g, curves, kappa_J):
    """The spline error of a result's branch ``g`` (shared by ``curves`` = [(data, contact height, F_approach,
    F_retract at the result)]), measured at the result's parameters — a warm branch's own ``interpolation_error``
    is the one measured where its grid was made, elsewhere.  Returns (the largest mid-point miss of g's splines in
    f̃ over the whole branch, in units of the strictest noise; per curve, its effect on the path forces at the data:
    max |F on g − F on g refined to a quarter of the fit's tolerance| / noise, or the mid-point miss itself when no
    interval needed refining — a bound; None when a mid-point did not converge); per curve the path on the refined
    grid (forces approach, retraction, path; None where no interval needed refining or it was refused)."""
    if g is None:
        return None, [None] * len(curves), [None] * len(curves)
    noise = min(d.noise_N for d, *_ in curves)
    fu = Scales(curves[0][0].tip_radius_m, kappa_J).force_unit_N
    grid = float(refine_grid(g, math.inf, max_rounds=1).interpolation_error) * fu / noise
    if not math.isfinite(grid):
        return None, [None] * len(curves), [None] * len(curves)
    fine = refine_grid(g, 0.25 * spline_tolerance(noise, curves[0][0].tip_radius_m, kappa_J))
    if fine.u.size == g.u.size:
        return grid, [grid * noise / d.noise_N for d, *_ in curves], [None] * len(curves)
    paths, fines = [], []
    for d, hc, Fa, Fr in curves:
        try:
            Ga, Gr, gp = path_force_N(d.height_approach_m, d.height_retract_m, fine, hc, d.tip_radius_m, kappa_J,
                                      d.spring_constant_N_per_m)
            paths.append(float(np.max(np.abs(np.concatenate([Fa - Ga, Fr - Gr])))) / d.noise_N)
            fines.append((Ga, Gr, gp))
        except BranchRefused:
            paths.append(None)
            fines.append(None)
    return grid, paths, fines


def _pull_off_fields(data: AdhesiveData) -> dict:
    po = data.pull_off
    return {"pull_off_force_N": po.force_N if po.success else None,
            "pull_off_force_stderr_N": data.pull_off_force_stderr_N if po.success else None,
            "pull_off_fit_stderr_N": po.stderr_N if po.success else None,
            "pull_off_status": po.status, "pull_off_message": po.message}


def _fill_record(rec, res, data, failures, curves=None):
    """Fill ``rec`` from an lmfit result.  ``curves``: [(data, contact parameter, force-offset parameter,
    baseline-tilt parameter)] of the fit's curves (default: the one curve ``data`` with parameters ``contact``,
    ``f0`` and ``tilt``)."""
    curves = curves or [(data, "contact", "f0", "tilt")]
    p = res.params
    rec.n_points, rec.n_free, rec.nfev = int(res.ndata), int(res.nvarys), int(res.nfev)
    rec.chisqr, rec.redchi, rec.aic, rec.bic = float(res.chisqr), float(res.redchi), float(res.aic), float(res.bic)
    problems, status = [], "ok"
    scale, redchi_msg, poor = redchi_check(res.redchi, res.nfree)  # the rule shared with strategies' records
    if redchi_msg:
        problems.append(redchi_msg)
    for short, name in _SI.items():
        setattr(rec, name, p[short].value * UNITS[short])
        setattr(rec, name + "_fixed", not p[short].vary)
        e = p[short].stderr
        ok = p[short].vary and e is not None and np.isfinite(e)
        setattr(rec, name + "_stderr", float(e) * scale * UNITS[short] if ok else None)
    for d, cn, fn, tn in curves:
        e = p[cn].stderr
        rec.nuisance[d.curve_id] = {"contact_height_m": d.contact_height_m + p[cn].value * 1e-9,
                                    "contact_height_m_stderr": None if e is None else float(e) * scale * 1e-9,
                                    **_pull_off_fields(d)}
        if p[fn].vary:
            e0 = p[fn].stderr
            rec.nuisance[d.curve_id].update(force_offset_N=p[fn].value * 1e-12,
                                            force_offset_N_stderr=None if e0 is None else float(e0) * scale * 1e-12)
        if tn in p and p[tn].vary:
            e1 = p[tn].stderr
            rec.nuisance[d.curve_id].update(
                baseline_tilt_N_per_m=p[tn].value * TILT_UNIT,
                baseline_tilt_N_per_m_stderr=None if e1 is None else float(e1) * scale * TILT_UNIT,
                baseline_tilt_prior_stderr_N_per_m=baseline_tilt_prior_N_per_m(d))
    rec.correlations = correlations(res)
    if failures:
        problems.append(f"{len(failures)} model evaluation(s) refused by the branch solver, e.g.: {failures[-1]}")
    if not res.success:
        status = "not_converged"
        problems.insert(0, f"lmfit did not succeed: {res.message} (nfev={res.nfev})")
    rec.at_bound = [n for n in p if p[n].vary and any(
        np.isfinite(b) and abs(p[n].value - b) <= 1e-6 * max(abs(p[n].value), 1.0) for b in (p[n].min, p[n].max))]
    if rec.at_bound:
        status = "at_bound" if status == "ok" else status
        problems.append("parameter(s) at a bound: " + ", ".join(rec.at_bound))
    if not res.errorbars:
        status = "no_uncertainty" if status == "ok" else status
        at_init = [n for n in p if p[n].vary and p[n].value == p[n].init_value]
        problems.append("uncertainties could not be estimated (" + (
            "at bound" if rec.at_bound else ("at initial value: " + ", ".join(at_init)) if at_init
            else "singular covariance") + ")")
    elif failures and res.chisqr >= 1e5 * max(res.ndata, 1):
        status = "failed"
    nuis = {n for _, cn, fn, tn in curves for n in (cn, fn, tn)}
    big = {k: v for k, v in rec.correlations.items() if abs(v) > DEGENERACY_CORRELATION
           and not any(n in nuis for n in k.split(":"))}
    rel = {n: getattr(rec, _SI[n] + "_stderr") / abs(getattr(rec, _SI[n]))
           for n in _SI if p[n].vary and getattr(rec, _SI[n] + "_stderr") and getattr(rec, _SI[n])}
    loose = [n for n, r in rel.items() if r > 0.5]
    if (loose or any(abs(v) > 0.999 for v in big.values())) and status in ("ok", "no_uncertainty"):
        status = "degenerate"
        problems.append("parameters not separately determined: " + ", ".join(
            [f"{_SI[n]} relative stderr {rel[n]:.3g}" for n in loose] + [f"{k}={v:.4f}" for k, v in big.items()]))
    elif big:
        problems.append("strongly correlated (the stderrs include it; use the correlations for combinations): "
                        + ", ".join(f"{k}={v:.4f}" for k, v in big.items()))
    rec.determined = ", ".join(_SI[n] for n in _SI if p[n].vary) if status != "degenerate" else "see message"
    if poor and status in ("ok", "no_uncertainty", "degenerate"):
        status = "poor_fit"
    rec.status = status
    rec.success = status == "ok"
    rec.message = "; ".join(problems) if problems else "ok"


# ----------------------------------------------------------------------------- joint fit of several curves
#: the adhesion choice (``adhesion="auto"``): adhesion is fitted when the pooled pull-off statistic
#: Z = Σ z_i / √n (Stouffer), z_i = −F_pull-off,i / stderr_i (0 where the retraction has no minimum below
#: the noise band), exceeds this threshold; else the w = 0 theory is fitted
ADHESION_Z_MIN = 5.0
ADHESION_MODES = ("auto", "fit", "none")
#: without a significant pull-off, ``auto`` fits both theories and keeps w when χ²(w = 0) − χ²(w free) exceeds
#: a threshold: this one if w acted as one regular parameter on its bound (null law ½χ²₀ + ½χ²₁: a spurious w in
#: 0.135 % of w = 0 data sets, ADHESION_ALPHA); it does not — the direction of its effect on the data turns as w
#: grows, Δχ² exceeded that law about twice — so the threshold used is likelihood_ratio_threshold(rotation) ≥ this
#: at the same level (_auto_by_likelihood_ratio; measured rates: reports/adhesion_choice.md)
ADHESION_LR_MIN = 9.0


def adhesion_decision(datas, threshold: float = ADHESION_Z_MIN) -> dict:
    """Is there adhesion above the noise?  Per curve z_i = −F_po/stderr(F_po) of the retraction's pull-off
    force (:attr:`AdhesiveData.pull_off`, baseline error included); z_i = 0 where no pull-off minimum was
    found (status and message kept).  Pooled Z = Σ z_i / √n; ``include`` = Z > ``threshold``."""
    per = []
    for d in datas:
        po = d.pull_off
        se = d.pull_off_force_stderr_N
        if po.success and math.isfinite(po.force_N) and se and math.isfinite(se) and se > 0:
            z = -po.force_N / se
        else:
            z = 0.0
        per.append({"curve_id": d.curve_id, "pull_off_force_N": po.force_N if po.success else None,
                    "pull_off_force_stderr_N": se if po.success else None, "z": float(z),
                    "pull_off_status": po.status, "pull_off_message": po.message,
                    "pull_off_over_noise": float(-po.force_N / d.noise_N) if po.success else None})
    Z = float(sum(r["z"] for r in per) / math.sqrt(len(per))) if per else 0.0
    include = Z > threshold
    reason = (f"pooled pull-off statistic Z = {Z:.3g} {'>' if include else '<='} {threshold:g} (Z = sum of "
              f"-F_pull-off/stderr over {len(per)} curve(s) / sqrt(n)): "
              + ("adhesion above the noise, w fitted" if include else
                 "no pull-off above the noise (fit_adhesive_joint then compares the w = 0 and the adhesive "
                 "theory by their likelihood ratio)"))
    return {"statistic": "stouffer_pull_off_z", "Z": Z, "threshold": float(threshold), "include": bool(include),
            "per_curve": per, "reason": reason}


def _geometry_key(d: AdhesiveData):
    return (float(d.tip_radius_m), float(d.pore_radius_m))


class JointAdhesiveModel:
    """Path forces of several curves sharing σ, κ, w: one branch per geometry (tip radius, pore radius) per
    evaluation, warm-started from that geometry's last branch, reaching the deepest base position of its
    curves; every curve then follows its own cantilever path (own k_c, contact height)."""

    def __init__(self, datas, dt: float | None = None):
        self.datas = list(datas)
        self.dt = FIT_DT if dt is None else float(dt)
        self.groups: dict = {}
        for i, d in enumerate(self.datas):
            self.groups.setdefault(_geometry_key(d), []).append(i)
        self.guess: dict = {}
        self.n_branches = 0
        self.n_cold = 0
        self.n_reused = 0
        self._cache: dict = {}  # (geometry, σ̃, w̃) -> (f̃_max, branch), as AdhesiveModel's
        self.refusals = RefusalMemo()  # keyed by R̃_pore (the tip radius and κ are in the scaled values)

    def _f_max(self, key, kappa_J, contacts):
        tip = key[0]
        sc = Scales(tip, kappa_J)
        top = 2.0
        for i in self.groups[key]:
            d = self.datas[i]
            kc = d.spring_constant_N_per_m / sc.spring_constant_unit_N_per_m
            depth = contacts[i] - min(d.height_approach_m.min(), d.height_retract_m.min())
            f_need = max(float(np.max(d.force_approach_N)) / sc.force_unit_N, 0.0)
            top = max(top, 1.3 * f_need + 0.1 * kc * depth / tip + 2.0)
        return top

    def branch(self, key, tension_N_per_m, kappa_J, adhesion_J_per_m2, f_max, warm=True):
        tip, pore_m = key
        sc = Scales(tip, kappa_J)
        sigma, w, pore = sc.sigma(max(tension_N_per_m, 0.0)), sc.w(max(adhesion_J_per_m2, 0.0)), sc.length(pore_m)
        hit = self._cache.get((key, sigma, w)) if warm else None
        if hit is not None and hit[0] >= f_max:  # same σ̃, w̃ (a contact-height or force-offset column): reused
            self.n_reused += 1
            self.guess[key] = hit[1]
            return hit[1]
        g = self.guess.get(key) if warm else None
        g = g if (g is not None and g.pore == pore) else None
        f_max = f_max * BRANCH_HEADROOM if warm else f_max
        hit = self.refusals.implied(sigma, w, pore, f_max)
        if hit is not None:
            raise BranchRefused(RefusalMemo.message(sigma, w, pore, hit))
        noise = min(self.datas[i].noise_N for i in self.groups[key])  # the group's strictest tolerance
        br = origin_branch(sigma, w, pore, f_max, guess=g, refine=False, dt=self.dt, homotopy=FIT_HOMOTOPY,
                           interp_tol=spline_tolerance(noise, tip, kappa_J))
        self.n_branches += 1
        self.n_cold += br.start == "cold"
        if not br.success:
            self.refusals.add(br, pore)
            raise BranchRefused(f"branch solver (sigma~={sigma:.4g}, w~={w:.4g}, pore~={pore:.4g}): {br.message}")
        self.guess[key] = br
        self._cache[(key, sigma, w)] = (f_max, br)
        while len(self._cache) > BRANCH_CACHE_SIZE * len(self.groups):
            self._cache.pop(next(iter(self._cache)))
        return br

    def warm_state(self):
        """As :meth:`AdhesiveModel.warm_state`: the per-geometry warm-start branches and the reusable branches."""
        return dict(self.guess), dict(self._cache)

    def set_warm_state(self, state):
        self.guess, self._cache = ({}, {}) if state is None else (dict(state[0]), dict(state[1]))

    def forces(self, tension_N_per_m, kappa_J, adhesion_J_per_m2, contacts):
        """[(F_approach, F_retract, path)] per curve (contacts: contact heights in m, one per curve)."""
        out = [None] * len(self.datas)
        for key, idx in self.groups.items():
            f_max = self._f_max(key, kappa_J, contacts)
            br = self.branch(key, tension_N_per_m, kappa_J, adhesion_J_per_m2, f_max)
            for attempt in range(2):
                try:
                    for i in idx:
                        d = self.datas[i]
                        out[i] = path_force_N(d.height_approach_m, d.height_retract_m, br, contacts[i], key[0],
                                              kappa_J, d.spring_constant_N_per_m)
                    break
                except BranchRefused:
                    if attempt:
                        raise
                    # deeper than f_max: one retry with a branch to twice the force
                    br = self.branch(key, tension_N_per_m, kappa_J, adhesion_J_per_m2, 2.0 * float(br.f[-1]) + 5.0,
                                     warm=False)
        return out


def _informative_index(datas) -> int:
    """The curve with the largest force range in noise units (max approach force − min retraction force):
    the start search runs on it."""
    return int(np.argmax([(float(np.max(d.force_approach_N)) - float(np.min(d.force_retract_N))) / d.noise_N
                          for d in datas]))


def fit_adhesive_joint(datas, bending_rigidity_J: float | None = None, tension_N_per_m: float | None = None,
                       adhesion_J_per_m2: float | None = None, free=("tension", "adhesion"), max_nfev: int = 300,
                       strategy: str = "adhesive_joint", search: bool | None = None, fit_force_offset: bool = True,
                       dt: float | None = None, adhesion: str = "fit",
                       adhesion_threshold: float = ADHESION_Z_MIN, fit_baseline_tilt: bool = True,
                       restarts: int = MAX_RESTARTS, _state: dict | None = None, workers: int = 1) -> FitRecord:
    """One least-squares fit of several adhesive curves (possibly of different pore and tip radii) sharing
    σ, w and κ (each shared parameter free when in ``free``), each curve with its own contact height
    ``contact_i`` (nm), force offset ``f0_i`` (pN, with ``fit_force_offset``) and baseline tilt ``tilt_i`` (pN/nm, with
    ``fit_baseline_tilt``, as in :func:`fit_adhesive`: the baseline slope's error, Gaussian prior): the residuals of
    :func:`residual` (forces outside the observed-jump windows, one term per observed jump) stacked.

    Start values: σ, w as given; else :func:`start_search` (at the start κ) on the curve with the largest
    force range in noise units; then every curve's contact height profiled at the start values.
    ``adhesion``: ``fit`` (w free if in ``free``), ``none`` (w fixed at 0: the non-adhesive theory on the same
    branch), ``auto`` (:func:`adhesion_decision` with ``adhesion_threshold``: w fitted when the pooled
    pull-off statistic exceeds it; else both theories are fitted and w kept when the likelihood ratio
    exceeds ADHESION_LR_MIN — weak adhesion shapes a curve without any pull-off); the record's
    ``model_selection`` states the decision, the statistics and the fits tried.
    The record: shared values with stderr, per-curve nuisances (contact height, force offset, pull-off) in
    ``nuisance``, settings["per_curve"] (points, χ², observed jumps and their model offsets),
    settings["solver"] (path error at the result against reference_dt(dt), worst over the curves, and the shift of σ, κ, w
    it makes).  ``dt`` None (default): staged as :func:`fit_adhesive` (COARSE_DT, a polish when the shift
    exceeds SOLVER_SHIFT_MAX stderr; settings["stages"]) — except ``adhesion="auto"`` without a significant pull-off,
    whose likelihood-ratio choice (two fits, the w-direction rotation, the model interval) runs at FIT_DT, where its
    false-inclusion level was measured (reports/adhesion_level.md).  ``workers``: processes for the start search's
    rows (:func:`start_search`; the same numbers with any count).
    ``restarts``: as :func:`fit_adhesive`'s — rounds of probes ±PROBE_STEP_STDERR stderr around the result (one
    branch per geometry, every curve's contact height profiled: :func:`_joint_probes`) and a new run from a probe
    lower by more than PROBE_MIN_DROP; settings["runs"], ["chosen_run"], ["probe_rounds"]; ``nfev`` counts all runs.
    ``_state`` (internal, for ``auto``): a dict that receives the fit's model, the chosen run's lmfit result (its
    Jacobian at the solution: :func:`w_direction_rotation`), the residual function and its refusal list
    (:func:`_profile_point`)."""
    kw = dict(bending_rigidity_J=bending_rigidity_J, tension_N_per_m=tension_N_per_m,
              adhesion_J_per_m2=adhesion_J_per_m2, free=free, max_nfev=max_nfev, strategy=strategy,
              fit_force_offset=fit_force_offset, adhesion=adhesion, adhesion_threshold=adhesion_threshold,
              fit_baseline_tilt=fit_baseline_tilt, workers=workers)
    if dt is not None or _state is not None:
        return _fit_adhesive_joint_at(datas, search=search, dt=dt, restarts=restarts, _state=_state, **kw)
    datas = list(datas)
    if adhesion == "auto" and datas and not adhesion_decision(datas, adhesion_threshold)["include"]:
        return _fit_adhesive_joint_at(datas, search=search, dt=FIT_DT, restarts=restarts, **kw)
    t0 = time.perf_counter()
    coarse = _fit_adhesive_joint_at(datas, search=search, dt=COARSE_DT, restarts=restarts, **kw)

    def polish(rec, dt_):
        start = dict(kw, bending_rigidity_J=rec.bending_rigidity_J, tension_N_per_m=rec.tension_N_per_m,
                     adhesion_J_per_m2=rec.adhesion_J_per_m2)
        return _fit_adhesive_joint_at(datas, search=False, dt=dt_, restarts=0, _nuisance=rec.nuisance, **start)
    return _staged(coarse, polish, t0)


def _fit_adhesive_joint_at(datas, bending_rigidity_J: float | None = None, tension_N_per_m: float | None = None,
                       adhesion_J_per_m2: float | None = None, free=("tension", "adhesion"), max_nfev: int = 300,
                       strategy: str = "adhesive_joint", search: bool | None = None, fit_force_offset: bool = True,
                       dt: float | None = None, adhesion: str = "fit",
                       adhesion_threshold: float = ADHESION_Z_MIN, fit_baseline_tilt: bool = True,
                       restarts: int = MAX_RESTARTS, _state: dict | None = None, workers: int = 1,
                           _nuisance: dict | None = None) -> FitRecord:
    """:func:`fit_adhesive_joint` at one RK4 step ``dt`` (None: FIT_DT).  ``_nuisance`` (the polish of
    :func:`_staged`): per curve id the contact height, force offset and baseline tilt to start from (a record's
    nuisance) instead of profiling every curve's contact height at the start values."""
    t0 = time.perf_counter()
    datas = list(datas)
    if not datas:
        raise ValueError("datas: expected at least one AdhesiveData")
    ids = [d.curve_id for d in datas]
    if len(set(ids)) != len(ids):
        raise ValueError(f"datas: curve ids must be unique, got {ids}")
    free = tuple(free)
    bad = set(free) - {"tension", "kappa", "adhesion"}
    if bad:
        raise ValueError(f"free: expected a subset of tension, kappa, adhesion, got {sorted(bad)}")
    if adhesion not in ADHESION_MODES:
        raise ValueError(f"adhesion: expected one of {', '.join(ADHESION_MODES)}, got {adhesion!r}")
    if "kappa" not in free and bending_rigidity_J is None:
        raise ValueError("bending_rigidity_J: required when kappa is fixed")
    decision = {"adhesion": adhesion}
    if adhesion == "auto":
        decision.update(adhesion_decision(datas, adhesion_threshold))
        with_w = decision["include"]
        if not with_w:  # no pull-off: adhesion may still shape the curves (w below the pull-off threshold)
            return _auto_by_likelihood_ratio(
                decision, datas, bending_rigidity_J=bending_rigidity_J, tension_N_per_m=tension_N_per_m,
                adhesion_J_per_m2=adhesion_J_per_m2, free=free, max_nfev=max_nfev, strategy=strategy, search=search,
                fit_force_offset=fit_force_offset, dt=dt, t0=t0, fit_baseline_tilt=fit_baseline_tilt,
                restarts=restarts, workers=workers)
    else:
        with_w = adhesion == "fit"
        decision["reason"] = ("adhesion fitted (set in the config)" if with_w else
                              "w = 0 theory (adhesion: none in the config)")
        decision["include"] = with_w
    if not with_w:
        free = tuple(n for n in free if n != "adhesion")
        adhesion_J_per_m2 = 0.0
    kappa0 = bending_rigidity_J if bending_rigidity_J is not None else 20 * 4.11e-21
    n_geom = len({_geometry_key(d) for d in datas})
    rec0 = dict(strategy=strategy, model="nonlinear-origin-branch", n_curves=len(datas), curve_ids=ids)
    if search is None:
        search = tension_N_per_m is None or adhesion_J_per_m2 is None
    model = JointAdhesiveModel(datas, dt=dt)
    table, i0 = [], _informative_index(datas)
    contacts0 = [d.contact_height_m for d in datas]
    if search:
        sc = Scales(datas[i0].tip_radius_m, kappa0)
        w_grid = None if with_w else np.array([0.0])
        table, best, search_model = start_search(datas[i0], kappa0, w_grid=w_grid, dt=dt, workers=workers)
        if not math.isfinite(best["chi2"]):
            rec = FitRecord(**rec0, status="failed", message="no start value: the branch solver refused every grid "
                            f"point of the start search on {ids[i0]}, e.g. {table[-1]['message']}",
                            n_points=sum(d.n_points for d in datas))
            rec.model_selection = decision
            rec.elapsed_s = time.perf_counter() - t0
            return rec
        sigma0 = tension_N_per_m if tension_N_per_m is not None else sc.tension_N_per_m(best["sigma"])
        w0 = adhesion_J_per_m2 if adhesion_J_per_m2 is not None else sc.adhesion_J_per_m2(best["w"])
    else:
        sigma0, w0 = tension_N_per_m, adhesion_J_per_m2
    # a start begins from its grid point's branch of the search (on the searched curve's geometry) when that
    # geometry's spline tolerance is the search's (its strictest noise is the searched curve's), else cold
    key0 = _geometry_key(datas[i0])
    same_tol = search and min(datas[i].noise_N for i in model.groups[key0]) == datas[i0].noise_N
    grid = getattr(search_model, "grid_branches", {}) if same_tol else {}

    def grid_state(row):
        st = grid.get((row["sigma"], row["w"]))
        return None if st is None else ({key0: st[0]}, {})
    if search and tension_N_per_m is None and adhesion_J_per_m2 is None:
        model.set_warm_state(grid_state(best))

    def profile_contacts(sigma, w):
        """Every curve's contact height profiled at (σ, w) (one branch per geometry): (heights, where from)."""
        heights, why = [d.contact_height_m for d in datas], []
        for key, idx in model.groups.items():
            try:
                br = model.branch(key, sigma, kappa0, w, 1.3 * model._f_max(key, kappa0, heights))
            except BranchRefused as exc:
                why += [(i, f"first deviation of the approach (the start branch was refused: {exc})") for i in idx]
                continue
            for i in idx:
                chi, hc = _chi2_profile_contact(AdhesiveModel(datas[i]), br, kappa0)
                if math.isfinite(chi):
                    heights[i] = hc
                    why.append((i, "profiled at the start values"))
                else:
                    why.append((i, "first deviation of the approach (no finite chi2 in the profile)"))
        return heights, [m for _, m in sorted(why)]

    # σ bounded by the branch solver's range R_pore/λ <= MAX_FIT_PORE_OVER_LAMBDA at the largest pore
    s_max = MAX_FIT_PORE_OVER_LAMBDA ** 2 * kappa0 / max(d.pore_radius_m for d in datas) ** 2

    def make_params(sigma, w, heights):
        q = lmfit.Parameters()
        q.add("tension", min(sigma, 0.9 * s_max) / UNITS["tension"], min=0.0, max=s_max / UNITS["tension"],
              vary="tension" in free)
        q.add("kappa", kappa0 / UNITS["kappa"], min=1.0, max=1e4, vary="kappa" in free)
        q.add("adhesion", w / UNITS["adhesion"], min=0.0, max=1e3, vary="adhesion" in free)
        for i, d in enumerate(datas):
            off0 = (heights[i] - d.contact_height_m) / 1e-9
            q.add(f"contact_{i}", off0, min=off0 - 200.0, max=off0 + 200.0)
            q.add(f"f0_{i}", 0.0, vary=fit_force_offset)
            q.add(f"tilt_{i}", 0.0, vary=_uses_tilt(d, fit_force_offset, fit_baseline_tilt))
        return q

    # every curve's contact height profiled at the start values (one branch per geometry)
    nus = [(_nuisance or {}).get(d.curve_id) or {} for d in datas]
    if _nuisance is not None and all(nu.get("contact_height_m") is not None for nu in nus):
        contacts0, contact_from = [nu["contact_height_m"] for nu in nus], ["the coarse stage's result"] * len(datas)
    else:
        contacts0, contact_from = profile_contacts(sigma0, w0)
    p = make_params(sigma0, w0, contacts0)
    for i, nu in enumerate(nus):  # the coarse stage's force offsets and tilts
        _start_nuisances(p, f"f0_{i}", f"tilt_{i}", nu)
    curves = [(d, f"contact_{i}", f"f0_{i}", f"tilt_{i}") for i, d in enumerate(datas)]
    masks = [d.jump_masks() for d in datas]
    tilts = [p[f"tilt_{i}"].vary for i in range(len(datas))]
    sizes = [int(ma.sum() + mr.sum()) + len(d.jumps) + int(t) for d, (ma, mr), t in zip(datas, masks, tilts)]

    def tilt_of(v, i):
        return v[f"tilt_{i}"] * TILT_UNIT if tilts[i] else None
    n_res = sum(sizes)
    failures = []

    def hcs(v):
        return [d.contact_height_m + v[f"contact_{i}"] * 1e-9 for i, d in enumerate(datas)]

    lowest = [math.inf, None, False]  # (χ², values, tracking) of the race's short runs (_least_squares' keep_lowest)

    def resid(pp):
        v = pp.valuesdict()
        hc = hcs(v)
        kappa = v["kappa"] * UNITS["kappa"]
        try:
            outs = model.forces(v["tension"] * UNITS["tension"], kappa, v["adhesion"] * UNITS["adhesion"], hc)
        except BranchRefused as exc:
            failures.append(str(exc))
            return np.full(n_res, 1e3)
        r_ = np.concatenate([residual(d, Fa, Fr, path, hc[i], kappa, v[f"f0_{i}"] * 1e-12, tilt_of(v, i))
                             for i, (d, (Fa, Fr, path)) in enumerate(zip(datas, outs))])
        if lowest[2]:
            c2 = float(np.sum(r_ * r_))
            if c2 < lowest[0]:
                lowest[:2] = [c2, dict(v)]
        return r_

    def run(params, n_max=None, keep_lowest=False, gate=None, max_refused=None):
        """A least-squares run; ``keep_lowest``, ``gate`` and ``max_refused`` as in :func:`_least_squares`."""
        failures.clear()
        lowest[:] = [math.inf, None, keep_lowest or gate is not None]
        try:
            r_ = _tracked_minimize(resid, params, lowest, n_max or max_nfev, keep_lowest, gate, refused=failures,
                                   max_refused=max_refused)
        finally:
            lowest[2] = False
        return r_, list(failures)

    def joint_run_row(origin, r_):
        q = r_.params
        row = {"from": origin, "chisqr": float(r_.chisqr), "nfev": int(r_.nfev), "success": bool(r_.success),
               "message": str(r_.message)}
        for key, short in (("start", "init_value"), ("result", "value")):
            row[key] = {"tension_N_per_m": getattr(q["tension"], short) * UNITS["tension"],
                        "adhesion_J_per_m2": getattr(q["adhesion"], short) * UNITS["adhesion"],
                        "bending_rigidity_J": getattr(q["kappa"], short) * UNITS["kappa"],
                        "contact_height_m": [d.contact_height_m + getattr(q[f"contact_{i}"], short) * 1e-9
                                             for i, d in enumerate(datas)]}
        return row

    def set_contacts(p2, heights):
        for i, (d, h) in enumerate(zip(datas, heights)):
            c = p2[f"contact_{i}"]
            c.set(value=float(np.clip((h - d.contact_height_m) / 1e-9, c.min, c.max)))

    rec = FitRecord(**rec0)
    probes = lambda r_: _joint_probes(datas, model, r_, free, kappa0, tilts)
    # the start search's other local minima (on the informative curve's grid) raced with its best point, as in
    # fit_adhesive (:func:`_raced_starts`); with one local minimum the fit runs from it
    others = ([r for r in _grid_local_minima(table) if r is not best][:MAX_SEARCH_STARTS]
              if search and tension_N_per_m is None and adhesion_J_per_m2 is None else [])
    starts = []
    if not others:
        res, run_failures, runs, rounds, chosen, nfev, n_probe = _restart_loop(
            run, joint_run_row, probes, set_contacts, p, "start", max_nfev, restarts)
        starts = [_start_entry(best, contacts0, res, chosen=True)] if search else []
    else:
        def start_of(r):
            def make():
                s_r, w_r = sc.tension_N_per_m(r["sigma"]), sc.adhesion_J_per_m2(r["w"])
                h_r, _ = profile_contacts(s_r, w_r)
                return h_r, make_params(s_r, w_r, h_r)
            return make
        cands = [(best, contacts0, p)] + [(r, None, start_of(r)) for r in others]
        n_data = sum(int(ma.sum() + mr.sum()) + len(d.jumps) for d, (ma, mr) in zip(datas, masks))
        out, starts, nfev, n_probe = _searched_fit(
            cands, lambda p_, n_, cap=None: run(p_, n_, keep_lowest=True, max_refused=cap),
            lambda p_, origin, first: _restart_loop(run, joint_run_row, probes, set_contacts, p_, origin, max_nfev,
                                                    restarts, first), joint_run_row,
            lambda p_: run(p_, gate=(RACE_FIRST_NFEV, _race_gate(n_data)), max_refused=RACE_MAX_REFUSED),
            state=(model.warm_state, model.set_warm_state, grid_state))
        res, run_failures, runs, rounds, chosen = out
        row = next(st for st in starts if st["chosen"])
        sigma0, w0, contacts0 = sc.tension_N_per_m(row["sigma"]), sc.adhesion_J_per_m2(row["w"]), row["contact_height_m"]
    if _state is not None:
        _state.update(model=model, result=res, residual=resid, failures=failures)
    _fill_record(rec, res, None, run_failures, curves)
    rec.nfev = nfev
    if rec.status == "poor_fit":
        rec.message += "; " + _tried(table, runs, rounds, starts)
    if "kappa" in free and n_geom < 2 and rec.status == "ok":
        rec.message = (rec.message + "; " if rec.message != "ok" else "") + (
            "κ free with one geometry (pore and tip radius): σ, κ, w are separated only by the curve's shape")
    # the model at the result: per-curve χ², jump offsets, solver check
    v = res.params.valuesdict()
    hc = hcs(v)
    per_curve = []
    at = None
    try:
        at = model.forces(rec.tension_N_per_m, rec.bending_rigidity_J, rec.adhesion_J_per_m2, hc)
    except BranchRefused as exc:
        at = f"model at the result refused: {exc}"
    for i, d in enumerate(datas):
        row = {"curve_id": d.curve_id, "n_points": d.n_points, "n_residuals": sizes[i],
               "pore_radius_m": d.pore_radius_m, "tip_radius_m": d.tip_radius_m,
               "spring_constant_N_per_m": d.spring_constant_N_per_m, "noise_N": d.noise_N,
               "contact_from": contact_from[i], "chisqr": None, "observed_jumps": [dict(j) for j in d.jumps]}
        if isinstance(at, list):
            Fa, Fr, path = at[i]
            r = residual(d, Fa, Fr, path, hc[i], rec.bending_rigidity_J, v[f"f0_{i}"] * 1e-12, tilt_of(v, i))
            row["chisqr"] = float(np.sum(r ** 2))
            if d.jumps:
                for j, t in zip(row["observed_jumps"], r[-len(d.jumps):]):
                    j["model_offset_over_stderr"] = float(t)
        per_curve.append(row)
    solver = _joint_solver_check(model, rec, datas, hc, at, res, tilts)
    rec.model_selection = decision
    rec.settings = {"free": list(free), "max_nfev": max_nfev, "fit_force_offset": fit_force_offset,
                    "baseline_tilt": _tilt_settings(datas, fit_force_offset, fit_baseline_tilt),
                    "solver": solver, "per_curve": per_curve, "n_branches": model.n_branches,
                    "n_cold_starts": model.n_cold, "n_reused_branches": model.n_reused, "n_geometries": n_geom,
                    "geometries": [{"tip_radius_m": k[0], "pore_radius_m": k[1], "curves": [ids[i] for i in idx]}
                                   for k, idx in model.groups.items()],
                    "start": {"tension_N_per_m": sigma0, "bending_rigidity_J": kappa0, "adhesion_J_per_m2": w0,
                              "contact_height_m": contacts0, "search_curve": ids[i0] if search else None},
                    "start_search": table, "search_starts": starts, "race": _race_settings(), "runs": runs,
                    "chosen_run": chosen,
                    "probe_rounds": rounds, "n_probe_branches": n_probe,
                    "restarts": {"max_restarts": restarts, "probe_step_stderr": PROBE_STEP_STDERR,
                                 "min_chi2_drop": PROBE_MIN_DROP, "chisqr_of_runs": [r_["chisqr"] for r_ in runs],
                                 "nfev_of_the_chosen_run": int(res.nfev)}}
    rec.elapsed_s = time.perf_counter() - t0
    return rec


def _joint_probes(datas, model: JointAdhesiveModel, res, free, kappa0: float, tilts) -> list:
    """:func:`_probes` for a joint fit: at each probe one branch per geometry, every curve's contact height profiled
    (its force offset and tilt kept); chi2 the sum over the curves, contact_height_m the list of the curves'."""
    p = res.params

    def chi2_at(v):
        kappa = v["kappa"] * UNITS["kappa"]
        contacts = [d.contact_height_m + p[f"contact_{i}"].value * 1e-9 for i, d in enumerate(datas)]
        total, hcs = 0.0, list(contacts)
        for key, idx in model.groups.items():
            br = model.branch(key, v["tension"] * UNITS["tension"], kappa, v["adhesion"] * UNITS["adhesion"],
                              1.3 * model._f_max(key, kappa, contacts))
            for i in idx:
                t = p[f"tilt_{i}"].value * TILT_UNIT if tilts[i] else None
                chi, hcs[i] = _chi2_profile_contact(AdhesiveModel(datas[i]), br, kappa,
                                                    force_offset_N=p[f"f0_{i}"].value * 1e-12, tilt_N_per_m=t)
                total += chi
        return total, hcs
    return _probe_rows(res, free, kappa0, datas[_informative_index(datas)].tip_radius_m, chi2_at)


#: w̃ below which a w-free fit counts as ended on its bound w = 0 (:func:`_auto_by_likelihood_ratio`)
NESTED_W0_BOUND = 1e-6
#: χ² slack of the nested comparison: a w-free fit ending above χ²(w = 0) − this is restarted from the w = 0 fit
NESTED_CHI2_SLACK = 0.01
#: χ² differences below this are the least-squares runs' tolerance (measured: a restarted w-free fit ends up to
#: 0.035 above the w = 0 minimum); larger negative likelihood ratios are said in the reason
NESTED_CHI2_TOL = 0.1
#: w̃ of that restart (small: the w = 0 fit's neighbourhood on the adhesive branch)
NESTED_RESTART_W = 0.05

#: level of the likelihood-ratio test of ``auto``: ½·P(χ²₁ > ADHESION_LR_MIN) = 0.135 %, the false-inclusion rate
#: the threshold 9 would have if w acted as one regular parameter on its bound (½χ²₀ + ½χ²₁)
ADHESION_ALPHA = 0.5 * math.erfc(math.sqrt(ADHESION_LR_MIN / 2.0))
#: w̃ grid of the rotation measurement (:func:`w_direction_rotation`), up to where the w effect (orthogonal to the
#: other parameters) exceeds ROTATION_Q_MAX noise: a larger effect cannot lower χ² under w = 0 data (the drop at
#: fixed w is at most 2·|q|·z − |q|², negative for |q| > 2z, and z ≲ 4)
ROTATION_W_GRID = tuple(float(x) for x in np.geomspace(0.02, 20.0, 25))
ROTATION_Q_MAX = 8.0
#: rotation assumed when it cannot be measured (a branch refused at the w = 0 fit): the Davies bound
#: (:func:`likelihood_ratio_p_value`) with a whole half turn more than the measured ~3 rad
ROTATION_FALLBACK_RAD = 2.0 * math.pi
#: draws of the linearised null law (:func:`linearised_null_law`; seeded: the same data give the same threshold)
NULL_LAW_DRAWS = 200_000
NULL_LAW_SEED = 0


def likelihood_ratio_p_value(lr: float, rotation_rad: float) -> float:
    """Upper bound of P(Δχ² > lr) under w = 0 when the w effect on the data (orthogonal to the other parameters)
    turns by ``rotation_rad`` in data space as w grows (Davies 1987, the sup of a unit Gaussian process along a
    curve of length V: P(sup z > u) ≤ Φ̄(u) + V/(2π)·exp(−u²/2), with Δχ² ≤ sup_w max(z(w), 0)²); V = 0 is the
    regular one-parameter law ½χ²₀ + ½χ²₁."""
    if not lr > 0:
        return 1.0
    return min(1.0, 0.5 * math.erfc(math.sqrt(lr / 2.0)) + rotation_rad / (2.0 * math.pi) * math.exp(-lr / 2.0))


def likelihood_ratio_threshold(rotation_rad: float, alpha: float = ADHESION_ALPHA) -> float:
    """The Δχ² whose :func:`likelihood_ratio_p_value` is ``alpha`` (ADHESION_LR_MIN at rotation 0)."""
    return float(optimize.brentq(lambda c: likelihood_ratio_p_value(c, rotation_rad) - alpha, 1e-9, 200.0,
                                 xtol=1e-10))


def _stacked_residual(model, datas, tension, kappa, w, contacts, f0s, tilts):
    outs = model.forces(tension, kappa, w, contacts)
    return np.concatenate([residual(d, Fa, Fr, path, contacts[i], kappa, f0s[i], tilts[i])
                           for i, (d, (Fa, Fr, path)) in enumerate(zip(datas, outs))])


def w_direction_rotation(datas, flat: FitRecord, dt: float | None = None, fit_state: dict | None = None) -> dict:
    """How far the direction of the w effect turns in data space, at the w = 0 fit ``flat`` (of
    :func:`fit_adhesive_joint` on ``datas``): the residual change g(w) = r(w) − r(0) at fixed other parameters on
    the w̃ grid ROTATION_W_GRID, made orthogonal to the columns of the w = 0 fit's Jacobian (its free σ, κ and every
    curve's contact height, force offset, tilt), q(w); rotation V = the sum of the angles between consecutive
    q(w)/|q(w)|, up to the first w where |q| > ROTATION_Q_MAX.  Under w = 0 data Δχ² is about
    sup_w max(0, −r·q(w)/|q(w)|)²: one regular parameter when q keeps its direction (V = 0), a sup over a curve of
    directions (larger exceedances, :func:`likelihood_ratio_p_value`) when it turns (measured ~1.3 rad from w̃ 0.02
    to 1 at σ̃ 1, issue 5).

    The Jacobian: with ``fit_state`` (``{"model": JointAdhesiveModel, "result": lmfit result}`` of that fit, as
    :func:`fit_adhesive_joint` fills ``_state``) the least-squares run's own Jacobian at its solution (forward
    differences, in fit units; no model evaluation) and the fit's model, warm at the solution (r(0) from its branch
    cache); without it (or without a Jacobian there) central differences on a new model (a cold branch and two
    branches per σ, κ column).  ``jacobian`` in the result says which, ``n_branch_solves`` what the rotation cost.
    The private key ``"_linear"`` (popped before the record keeps the dict) holds what :func:`tension_model_interval`
    needs: the Jacobian, r(0), the g(w) and the residual function."""
    out = {"rotation_rad": None, "w_tilde": [], "q_norm": [], "angle_rad": [], "n_evaluations": 0,
           "n_branch_solves": 0, "q_max": ROTATION_Q_MAX, "success": False, "message": "", "jacobian": None}
    free = (flat.settings or {}).get("free", [])
    kappa = flat.bending_rigidity_J
    if flat.tension_N_per_m is None or kappa is None:
        out["message"] = "no w = 0 fit values"
        return out
    nus = [flat.nuisance.get(d.curve_id, {}) for d in datas]
    contacts = [nu.get("contact_height_m") for nu in nus]
    if any(c is None for c in contacts):
        out["message"] = "no fitted contact heights"
        return out
    f0s = [nu.get("force_offset_N", 0.0) for nu in nus]
    tilts = [nu.get("baseline_tilt_N_per_m") for nu in nus]
    res = (fit_state or {}).get("result")
    jac = getattr(res, "jac", None) if res is not None else None
    model = (fit_state or {}).get("model")
    sc0 = Scales(datas[_informative_index(datas)].tip_radius_m, kappa)
    sigma_step = 1e-3 * max(flat.tension_N_per_m, sc0.tension_N_per_m(1.0))
    # the fit's Jacobian, except with σ at (or within one step of) its bound 0, where its forward-difference σ column
    # (step 1e-5 of the fit unit) is ~0 (measured: singular on 3 of 12 w~ 1.0 seeds whose w = 0 fit ends at σ = 0)
    near_bound = "tension" in free and flat.tension_N_per_m < sigma_step
    use_fit = (jac is not None and model is not None and not near_bound and
               np.shape(jac) == (np.size(res.residual), len(res.var_names)))
    # near the bound the rotation as before this reuse (central differences on a new model): measured on a w~ 1.0
    # seed whose w = 0 fit ends at σ = 0, the same columns on the fit's warm model moved the threshold by 0.053
    # (9.633 -> 9.580), against <= 0.011 with the fit's Jacobian on four interior seeds
    model = model if use_fit else None
    out["model"] = "the w = 0 fit's (warm at its solution)" if model is not None else "new (cold start)"
    model = model if model is not None else JointAdhesiveModel(datas, dt=dt)
    n_branches0 = model.n_branches
    base = dict(tension=flat.tension_N_per_m, kappa=kappa, w=0.0, contacts=contacts, f0s=f0s, tilts=tilts)

    def r_uncounted(**change):
        a = {**base, **change}
        return _stacked_residual(model, datas, a["tension"], a["kappa"], a["w"], a["contacts"], a["f0s"], a["tilts"])

    def r(**change):
        out["n_evaluations"] += 1
        return r_uncounted(**change)

    def moved(key, i, h):
        v = list(base[key])
        v[i] = v[i] + h
        return {key: v}
    # columns: per column of X the fit parameter and its change (fit units) per unit of the column's coefficient
    columns = []
    try:
        r0 = r()
        if use_fit:
            X = np.asarray(jac, float)
            if X.shape != (r0.size, len(res.var_names)):
                raise ValueError(f"the fit's Jacobian has shape {X.shape}, expected ({r0.size}, {len(res.var_names)})")
            columns = [(n, 1.0) for n in res.var_names]
            out["jacobian"] = ("the w = 0 fit's least-squares Jacobian at its solution (forward differences, "
                               "diff_step 1e-5)")
        else:
            steps = []
            if "tension" in free:   # at its bound σ = 0 (or near it) a one-sided column (the fit can only raise σ)
                steps.append(("tension", sigma_step, "tension", sigma_step / UNITS["tension"]))
            if "kappa" in free:
                steps.append(("kappa", 1e-3 * kappa, "kappa", 1e-3 * kappa / UNITS["kappa"]))
            cols = []
            for k, h, name, per in steps:
                lo = base[k] - h
                cols.append((r(**{k: base[k] + h}) - r(**{k: lo})) / 2.0 if lo >= 0 else r(**{k: base[k] + h}) - r0)
                columns.append((name, per))
            if near_bound:
                out["one_sided"] = "tension at (or within one step of) its bound 0: one-sided Jacobian column"
            for i, d in enumerate(datas):
                h_t = 0.1 * (nus[i].get("baseline_tilt_prior_stderr_N_per_m") or 0.0)
                for key, h, used, name, per in (
                        ("contacts", 0.05e-9, True, f"contact_{i}", 0.05),
                        ("f0s", 0.05 * d.noise_N, "force_offset_N" in nus[i], f"f0_{i}", 0.05 * d.noise_N / 1e-12),
                        ("tilts", h_t, tilts[i] is not None, f"tilt_{i}", h_t / TILT_UNIT)):
                    if used and h > 0:
                        cols.append((r(**moved(key, i, h)) - r(**moved(key, i, -h))) / 2.0)
                        columns.append((name, per))
            X = np.array(cols).T
            out["jacobian"] = ("central differences at the w = 0 fit (" + (
                "its sigma at the bound 0, where the fit's forward-difference column vanishes" if near_bound and
                jac is not None else "no least-squares Jacobian given") + ")")
    except BranchRefused as exc:
        out["message"] = f"the w = 0 fit's Jacobian: branch refused ({exc})"
        out["n_branch_solves"] = model.n_branches - n_branches0
        return out
    sc = Scales(datas[_informative_index(datas)].tip_radius_m, kappa)
    prev, V, units, gs, k_next = None, 0.0, [], [], 0
    for k, wt in enumerate(ROTATION_W_GRID):
        k_next = k + 1
        try:
            g = r(w=sc.adhesion_J_per_m2(wt)) - r0
        except BranchRefused as exc:
            out["message"] = f"stopped at w~ {wt:.3g}: branch refused ({exc})"
            k_next = len(ROTATION_W_GRID)   # no further w (the interval's extension stops here too)
            break
        gs.append((wt, g))
        beta, *_ = np.linalg.lstsq(X, g, rcond=None)
        q = g - X @ beta
        qn = float(np.linalg.norm(q))
        if not qn > 0:
            continue
        u = q / qn
        ang = 0.0 if prev is None else float(np.arccos(np.clip(prev @ u, -1.0, 1.0)))
        V += ang
        prev = u
        out["w_tilde"].append(wt)
        out["q_norm"].append(qn)
        out["angle_rad"].append(ang)
        units.append(u)
        if qn > ROTATION_Q_MAX:
            break
    else:
        out["message"] = f"|q| stayed below {ROTATION_Q_MAX:g} up to w~ {ROTATION_W_GRID[-1]:g}"
    out["n_branch_solves"] = model.n_branches - n_branches0
    out["_linear"] = {"X": X, "r0": r0, "g": gs, "r": r_uncounted, "scales": sc, "k_next": k_next,
                      "columns": columns, "model": model,
                      "values": res.params.valuesdict() if res is not None else {}}
    if len(out["w_tilde"]) < 2:
        out["message"] = out["message"] or "fewer than two directions"
        return out
    # ζ_k = −r·u_k under white noise r: ζ = Rᵀ ξ, ξ ~ N(0, 1), Uᵀ = Q R (the Gram matrix of the directions is RᵀR)
    R = np.linalg.qr(np.array(units).T, mode="r")
    out.update(rotation_rad=V, success=True, message=out["message"] or
               f"up to w~ {out['w_tilde'][-1]:.3g} (|q| = {out['q_norm'][-1]:.3g} > {ROTATION_Q_MAX:g})",
               gram_factor=R.tolist())
    return out


def linearised_null_law(rotation: dict, draws: int = NULL_LAW_DRAWS, seed: int = NULL_LAW_SEED,
                        free_amplitude: bool = False) -> np.ndarray:
    """Sorted draws of Δχ² under w = 0 in the linearised model of :func:`w_direction_rotation`: ζ_k = −r·q_k/|q_k|
    for white noise r (jointly Gaussian, covariance the Gram matrix of the directions q(w_k), which are orthogonal
    to the other parameters' Jacobian).  Default (the law the choice uses): the drop at w_k with its own amplitude,
    2·|q_k|·ζ_k − |q_k|², Δχ² = max(0, max_k drop_k) (the other parameters linear).  ``free_amplitude``:
    Δχ² = max(0, max_k ζ_k)², the sup of the unit process over the directions as if each could be reached with any
    amplitude (what the Davies bound bounds).  Measured on 120 w = 0 seeds (reports/adhesion_choice.md): observed
    exceedances of 1 / 2.71 / 5.41 / 9: 29 / 12 / 2 / 0; the sum over the seeds of this law: 24.3 ± 4.4 / 9.2 ± 2.9 /
    2.2 ± 1.5 / 0.3 (consistent); the free-amplitude law (Davies): 52 ± 5 / 20 ± 4 / 4.9 / 0.8 (too many); the
    regular law ½χ²₀ + ½χ²₁: 19.0 / 6.0 / 1.2 / 0.16 (too few, p ≈ 0.02 at 1 and 2.71)."""
    R = np.asarray(rotation["gram_factor"], float)
    qn = np.asarray(rotation["q_norm"], float)
    rng = np.random.default_rng(seed)
    out = np.empty(draws)
    for a in range(0, draws, 20_000):
        b = min(a + 20_000, draws)
        zeta = rng.standard_normal((b - a, R.shape[0])) @ R
        if free_amplitude:
            out[a:b] = np.maximum(np.max(zeta, axis=1), 0.0) ** 2
        else:
            out[a:b] = np.maximum(np.max(2.0 * qn * zeta - qn * qn, axis=1), 0.0)
    return np.sort(out)


#: σ's model interval when ``auto`` rejects w (:func:`tension_model_interval`): this many σ stderr around every σ(w)
#: of the w the data do not exclude (issue 5's acceptance counts 2-stderr intervals)
MODEL_INTERVAL_K = 2.0
#: the exact profile's walk along w (:func:`tension_model_interval`): from the linearised edge by this factor per
#: point, at most PROFILE_MAX_POINTS points of at most PROFILE_MAX_NFEV evaluations each.  Why exact: the
#: linearisation in the other parameters misjudges Δχ²(w) where σ(w) moves far (measured on a w = 0 seed: Δχ² 8.2
#: linearised, −0.85 exact at w̃ 1.5, where the profile's σ is 2.4 times the w = 0 fit's)
PROFILE_W_FACTOR = 1.5
PROFILE_MAX_FACTOR = 4.0
PROFILE_MAX_POINTS = 5
PROFILE_MAX_NFEV = 100
#: relative χ² tolerance of a profile point (the fits' 1e-8 ground on for ~40 more evaluations at w̃ 2.3 of a w = 0
#: seed); 1e-5 of χ² ≈ 500 is 0.005, far below what the threshold comparison resolves
PROFILE_FTOL = 1e-5


def _bounded_lstsq(X, y, j, lo):
    """(c, bound active) minimising |y + X c| subject to c_j >= lo (no bound when j is None): the unconstrained
    least squares, or, when it violates the bound, c_j = lo and the others refitted (a convex quadratic with one
    bound has its minimum there).  Columns scaled to unit norm for the solve."""
    norms = np.linalg.norm(X, axis=0)
    norms[norms == 0] = 1.0
    Xs = X / norms
    c = np.linalg.lstsq(Xs, -y, rcond=None)[0] / norms
    if j is None or c[j] >= lo:
        return c, False
    c = np.zeros(X.shape[1])
    c[j] = lo
    rest = [k for k in range(X.shape[1]) if k != j]
    if rest:
        c[rest] = np.linalg.lstsq(Xs[:, rest], -(y + X[:, j] * lo), rcond=None)[0] / norms[rest]
    return c, True


def _crossing(a, b, level):
    """The point between a = (w, Δχ², σ) (allowed) and b (excluded) where Δχ² reaches ``level``: interpolated in
    log w (in w when a is at w = 0), σ with it."""
    (w_a, D_a, s_a), (w_b, D_b, s_b) = a, b
    t = float(np.clip((level - D_a) / (D_b - D_a), 0.0, 1.0)) if D_b > D_a else 0.0
    w = math.exp(math.log(w_a) + t * (math.log(w_b) - math.log(w_a))) if w_a > 0 else t * w_b
    return w, s_a + t * (s_b - s_a)


def tension_model_interval(rotation: dict, flat: FitRecord, threshold: float, likelihood_ratio: float,
                           sticky: FitRecord | None = None, profile=None) -> dict:
    """σ's interval over the w the data do not exclude, for ``auto`` when it rejects w (the w = 0 fit ``flat``'s σ
    is biased when the truth has a small w: pulls −9.5 at w̃ 0.5, −11 at w̃ 1.0 in reports/adhesion_choice.md).

    Allowed w: χ²(w) − χ²_min ≤ ``threshold`` (the one the choice used; χ²(w) profiled over the other parameters,
    χ²_min the lowest known: the w = 0 fit, the w-free fit ``sticky`` (``likelihood_ratio`` below it), the profile
    points) — the inversion of the choice's test, so w = 0 is allowed whenever w was rejected.
    1. Linearised (no model evaluation beyond the rotation's): per w̃ of the rotation's grid (the private
       ``_linear`` of :func:`w_direction_rotation`: the w = 0 fit's Jacobian X, residual r0, the exact effects g(w)
       of w at fixed other parameters) min |r0 + g(w) + X c| with σ ≥ 0 (:func:`_bounded_lstsq`) gives Δχ²(w)
       (|q|² + 2 r0·q for an interior stationary fit) and σ(w); the grid goes on past the rotation's last w while
       its last point is allowed; the edge is interpolated (:func:`_crossing`).
    2. Exact (with ``profile(w J/m², start {parameter: fit-unit value} or None) -> dict`` of chisqr, tension_N_per_m,
       values, status, message, nfev, tension_stderr_N_per_m): the profile at the linearised edge, then up while it
       is allowed (down while it is not) until the edge is bracketed (at most PROFILE_MAX_POINTS), each step where
       the secant of Δχ² reaches the edge, by a factor PROFILE_W_FACTOR to PROFILE_MAX_FACTOR; the edge interpolated
       between the bracketing points.  A profile point that fails or does not converge ends the walk (said in the
       message); with no usable point the linearised edge is kept.
    Interval: [min (σ − K·se), max (σ + K·se)] (lower end ≥ 0) over σ at w = 0, the w-free fit, the allowed points
    (the exact ones, and the linearised ones below the first exact point) and the edge; K = MODEL_INTERVAL_K, se
    each exact point's own σ stderr (at fixed w), else the w = 0 fit's (the linearised one when it has none or its
    σ is at the bound 0).  ``open``: the allowed set reached the last w
    computed (grid end, a refused branch or the walk's end): the upper w and the far end of σ are then bounds of
    what was computed, not of what the data allow."""
    out = {"method": "", "threshold": threshold, "k_stderr": MODEL_INTERVAL_K,
           "linearised": {"w_tilde": [], "adhesion_J_per_m2": [], "delta_chi2": [], "tension_N_per_m": [],
                          "allowed": [], "sigma_at_bound": [], "n_extra_evaluations": 0},
           "profile": [], "tension_stderr_N_per_m": None, "stderr_from": None, "tension_range_N_per_m": None,
           "tension_model_lower_N_per_m": None, "tension_model_upper_N_per_m": None, "adhesion_upper_J_per_m2": None,
           "open": False, "success": False, "message": ""}
    lin = rotation.get("_linear")
    if lin is None:
        out["message"] = f"not computed: no linearised projections ({rotation.get('message') or 'no rotation'})"
        return out
    columns = lin["columns"]   # [(fit parameter, its fit-unit change per unit of the column's coefficient)]
    j = next((i for i, (n, _) in enumerate(columns) if n == "tension"), None)
    if j is None or flat.tension_N_per_m is None or flat.chisqr is None:
        out["message"] = "not computed: sigma is not free in the w = 0 fit"
        return out
    unit = columns[j][1] * UNITS["tension"]   # σ change (N/m) per unit of its coefficient
    X, r0, sc, r = lin["X"], lin["r0"], lin["scales"], lin["r"]
    sigma0 = float(flat.tension_N_per_m)
    lo_c = -sigma0 / unit
    c0, _ = _bounded_lstsq(X, r0, j, lo_c)
    chi0 = float(np.sum((r0 + X @ c0) ** 2))
    se = flat.tension_N_per_m_stderr
    out["stderr_from"] = "the w = 0 fit"
    if not (se and math.isfinite(se) and se > 0) or "tension" in (flat.at_bound or []):
        # at the bound σ = 0 the fit's covariance (if any) is that of a vanishing column: the linearised one instead
        try:
            se = float(math.sqrt(np.linalg.inv(X.T @ X)[j, j])) * unit
        except np.linalg.LinAlgError:
            se = math.nan
        if not (math.isfinite(se) and se > 0):
            out["message"] = "not computed: singular Jacobian of the w = 0 fit"
            return out
        out["stderr_from"] = "linearised (the w = 0 fit's sigma is at its bound 0)"
    out["tension_stderr_N_per_m"] = se
    L = out["linearised"]
    starts = []   # per linearised point: the refitted parameters (fit units) as a profile start

    def add(wt, g):
        c, bound = _bounded_lstsq(X, r0 + g, j, lo_c)
        L["w_tilde"].append(wt)
        L["adhesion_J_per_m2"].append(sc.adhesion_J_per_m2(wt))
        L["delta_chi2"].append(float(np.sum((r0 + g + X @ c) ** 2)) - chi0)
        s = max(sigma0 + (c[j] - c0[j]) * unit, 0.0)
        L["tension_N_per_m"].append(s)
        L["sigma_at_bound"].append(bool(bound))
        starts.append({n: lin["values"][n] + (c[i] - c0[i]) * per for i, (n, per) in enumerate(columns)
                       if n in lin["values"]} or {"tension": s / UNITS["tension"]})
    for wt, g in lin["g"]:
        add(wt, g)
    lr = likelihood_ratio if likelihood_ratio is not None and math.isfinite(likelihood_ratio) else 0.0
    exact_D = []

    def dmin():
        known = exact_D if profile is not None else L["delta_chi2"]
        return min([0.0, -max(lr, 0.0)] + known)

    def allowed(D):
        return D - dmin() <= threshold
    k, stop = lin["k_next"], None
    while L["w_tilde"] and allowed(L["delta_chi2"][-1]):   # past the rotation's last w while allowed
        if k >= len(ROTATION_W_GRID):
            stop = rotation["message"] if rotation.get("message", "").startswith("stopped") else \
                f"the grid ends at w~ {ROTATION_W_GRID[-1]:g}"
            break
        wt = ROTATION_W_GRID[k]
        try:
            L["n_extra_evaluations"] += 1
            g = r(w=sc.adhesion_J_per_m2(wt)) - r0
        except BranchRefused as exc:
            stop = f"branch refused at w~ {wt:.3g} ({exc})"
            break
        add(wt, g)
        k += 1
    L["allowed"] = [bool(allowed(D)) for D in L["delta_chi2"]]
    ia = max((i for i, a in enumerate(L["allowed"]) if a), default=-1)
    pa = (L["adhesion_J_per_m2"][ia], L["delta_chi2"][ia], L["tension_N_per_m"][ia]) if ia >= 0 else \
        (0.0, 0.0, sigma0)
    if ia + 1 < len(L["w_tilde"]):
        pb = (L["adhesion_J_per_m2"][ia + 1], L["delta_chi2"][ia + 1], L["tension_N_per_m"][ia + 1])
        w_lin, s_lin = _crossing(pa, pb, threshold + dmin())
        t = 0.0 if pb[0] == pa[0] else (w_lin - pa[0]) / (pb[0] - pa[0])
        start_lin = {n: (starts[ia][n] if ia >= 0 else lin["values"].get(n, 0.0)) * (1 - t) + starts[ia + 1][n] * t
                     for n in starts[ia + 1]}
    else:
        w_lin, s_lin, start_lin = pa[0], pa[2], (starts[ia] if ia >= 0 else None)
        out["open"] = True
    L.update(adhesion_upper_J_per_m2=w_lin, tension_at_edge_N_per_m=s_lin, open=out["open"], stop=stop)
    points = [(sigma0, se)]   # (σ, its stderr) of every allowed point
    if sticky is not None and sticky.tension_N_per_m is not None and sticky.status not in ("failed", "not_converged"):
        points.append((float(sticky.tension_N_per_m), se))
    w_edge, s_edge, se_edge, how = w_lin, s_lin, se, "linearised"
    walk_note = ""
    if profile is not None:
        w = w_lin if w_lin > 0 else sc.adhesion_J_per_m2(ROTATION_W_GRID[0])
        start, up = start_lin, None
        prev = (0.0, 0.0, dict(lin["values"]))   # (w, Δχ², values) of the previous point: the w = 0 fit first
        for _ in range(PROFILE_MAX_POINTS):
            try:
                pt = profile(w, start)
            except BranchRefused as exc:
                pt = {"status": "failed", "message": str(exc), "chisqr": None, "tension_N_per_m": None}
            pt = {"adhesion_J_per_m2": w, **pt}
            pt["delta_chi2"] = pt["chisqr"] - flat.chisqr if pt.get("chisqr") is not None else None
            ok = pt["status"] == "ok" and pt["delta_chi2"] is not None
            out["profile"].append(pt)
            if not ok:
                walk_note = f"; the exact profile stopped at w {w:.3g} J/m2 ({pt['status']}: {pt['message']})"
                break
            exact_D.append(pt["delta_chi2"])
            a = allowed(pt["delta_chi2"])
            if up is None:
                up = a
            elif a != up:
                break
            # the next w: where the secant of Δχ² through the previous point reaches the edge, PROFILE_W_FACTOR to
            # PROFILE_MAX_FACTOR times further (the whole factor when Δχ² does not move towards the edge)
            w_p, D_p, v_p = prev
            D, level = pt["delta_chi2"], threshold + dmin()
            guess = w + (level - D) * (w - w_p) / (D - D_p) if (D - D_p) * (level - D) > 0 else math.inf
            f = min(max(guess / w if up else w / max(guess, 1e-300), PROFILE_W_FACTOR), PROFILE_MAX_FACTOR)
            w_next = w * f if up else w / f
            # start: the fitted values extrapolated linearly in w from the previous point (σ(w) is near linear in w)
            start = {n: v + (v - v_p.get(n, v)) * (w_next - w) / (w - w_p) for n, v in pt["values"].items()
                     if n in v_p} or pt["values"]
            prev = (w, D, pt["values"])
            w = w_next
        for pt in out["profile"]:
            pt["allowed"] = bool(pt["delta_chi2"] is not None and pt["status"] == "ok" and allowed(pt["delta_chi2"]))
            pt.pop("values", None)
        good = [p_ for p_ in out["profile"] if p_["status"] == "ok" and p_["delta_chi2"] is not None]
        if good:
            how = "exact profile"
            out["open"] = False
            se_of = lambda p_: p_.get("tension_stderr_N_per_m") or se
            pts = sorted([(0.0, 0.0, sigma0, True, se)] + [(p_["adhesion_J_per_m2"], p_["delta_chi2"],
                                                             p_["tension_N_per_m"], p_["allowed"], se_of(p_))
                                                            for p_ in good])
            points += [(p_[2], p_[4]) for p_ in pts if p_[3]]
            # below the first exact point: the linearised allowed points
            points += [(s, se) for w_, s, a in zip(L["adhesion_J_per_m2"], L["tension_N_per_m"], L["allowed"])
                       if a and w_ < pts[1][0]]
            iA = max(i for i, p_ in enumerate(pts) if p_[3])
            if iA + 1 < len(pts):
                w_edge, s_edge = _crossing(pts[iA][:3], pts[iA + 1][:3], threshold + dmin())
                t = (w_edge - pts[iA][0]) / (pts[iA + 1][0] - pts[iA][0])
                se_edge = pts[iA][4] + t * (pts[iA + 1][4] - pts[iA][4])
            else:
                w_edge, s_edge, se_edge = pts[iA][0], pts[iA][2], pts[iA][4]
                out["open"] = True
                stop = (walk_note[2:] if walk_note else
                        f"the walk ended after {PROFILE_MAX_POINTS} points, the last allowed")
        else:
            walk_note += "; no usable exact profile point: the linearised edge kept"
    if how == "linearised":
        points += [(s, se) for s, a in zip(L["tension_N_per_m"], L["allowed"]) if a]
    points.append((s_edge, se_edge))
    sigmas = [p_[0] for p_ in points]
    lower = max(min(s - MODEL_INTERVAL_K * e for s, e in points), 0.0)
    upper = max(s + MODEL_INTERVAL_K * e for s, e in points)
    out.update(method=how, tension_range_N_per_m=[min(sigmas), max(sigmas)], tension_model_lower_N_per_m=lower,
               tension_model_upper_N_per_m=upper, adhesion_upper_J_per_m2=w_edge, success=True)
    out["message"] = (
        f"sigma over the w not excluded (chi2 within {threshold:.3g} of the lowest, the choice's threshold; {how}): "
        f"w from 0 to {w_edge:.3g} J/m2{' or more' if out['open'] else ''}, sigma {min(sigmas):.4g} to "
        f"{max(sigmas):.4g} N/m; with +-{MODEL_INTERVAL_K:g} stderr (at w = 0 {se:.3g} N/m, {out['stderr_from']}; "
        f"each exact point its own): [{lower:.4g}, {upper:.4g}] N/m" + walk_note
        + (f"; open: {stop or 'the last w computed is allowed'}: the w range and sigma's far end are bounds of what "
           "was computed" if out["open"] else ""))
    return out


def _profile_point(state: dict, w_J_per_m2: float, start: dict | None) -> dict:
    """The w = 0 fit's least squares (its residual function and model, warm: ``state`` of
    :func:`fit_adhesive_joint`) with w fixed at ``w_J_per_m2``, from the w = 0 fit's values updated by ``start``
    ({parameter: fit-unit value}); one run of at most PROFILE_MAX_NFEV evaluations.  Returns chisqr,
    tension_N_per_m, values (fit units), status (ok, not_converged, failed), message, nfev, n_branch_solves."""
    p = state["result"].params.copy()
    p["adhesion"].set(value=w_J_per_m2 / UNITS["adhesion"], vary=False)
    for n, v in (start or {}).items():
        if n in p and p[n].vary:
            p[n].set(value=float(np.clip(v, p[n].min, p[n].max)))
    for n in p:
        p[n].init_value = p[n].value
    failures, model = state["failures"], state["model"]
    failures.clear()
    b0 = model.n_branches
    r_ = lmfit.Minimizer(state["residual"], p).minimize(method="least_squares", max_nfev=PROFILE_MAX_NFEV,
                                                        diff_step=1e-5, x_scale="jac", ftol=PROFILE_FTOL)
    status = "ok" if r_.success else "not_converged"
    msg = str(r_.message)
    if failures:
        msg += f"; {len(failures)} evaluation(s) refused by the branch solver, e.g.: {failures[-1]}"
        if r_.chisqr >= 1e5 * max(r_.ndata, 1):
            status = "failed"
    e = r_.params["tension"].stderr
    scale = redchi_check(r_.redchi, r_.nfree)[0]  # as _fill_record
    return {"chisqr": float(r_.chisqr), "tension_N_per_m": float(r_.params["tension"].value * UNITS["tension"]),
            "tension_stderr_N_per_m": float(e) * scale * UNITS["tension"] if e is not None and np.isfinite(e) else None,
            "values": r_.params.valuesdict(), "status": status, "message": msg, "nfev": int(r_.nfev),
            "n_branch_solves": model.n_branches - b0}


def _set_model_interval(rec: FitRecord, interval: dict) -> None:
    """The record's plain fields of :func:`tension_model_interval` (None when it was not computed)."""
    for name in ("tension_model_lower_N_per_m", "tension_model_upper_N_per_m", "adhesion_upper_J_per_m2"):
        setattr(rec, name, interval.get(name) if interval.get("success") else None)
    rec.model_interval_message = interval["message"]


def residual_variance_ratio(flat: FitRecord, sticky: FitRecord) -> float:
    """s² of the adhesion choice's F form: the w-free model's residual variance in units of the baseline noise,
    min(χ²(w = 0), χ²(w free)) / (dof of the w-free fit) (the w-free model contains the w = 0 one, so its minimum
    is at most χ²(w = 0); dof = χ²/redchi of the w-free fit).  Why: the baseline's robust noise estimate (MAD of its
    points) scatters by ~8 % in sd from curve to curve, so Δχ² in its units has a fatter tail than the null law of
    Δχ² in true-noise units; measured by importance sampling on w = 0 curves (reports/adhesion_level.md): s² has
    sd 0.17 over curves where white noise alone gives √(2/dof) = 0.06, and Δχ² compared unscaled kept w on
    0.23 ± 0.05 % of them at the 0.135 % threshold, Δχ²/s² on 0.13 ± 0.03 %.  1.0 where either χ² is missing."""
    vals = [flat.chisqr, sticky.chisqr, sticky.redchi]
    if not all(v is not None and math.isfinite(v) for v in vals) or not sticky.redchi > 0 or not sticky.chisqr > 0:
        return 1.0
    dof = sticky.chisqr / sticky.redchi
    s2 = min(flat.chisqr, sticky.chisqr) / dof
    return float(s2) if s2 > 0 else 1.0


def _auto_by_likelihood_ratio(decision, datas, *, bending_rigidity_J, tension_N_per_m, adhesion_J_per_m2, free,
                              t0, **kw) -> FitRecord:
    """``adhesion="auto"`` without a significant pull-off: fit the w = 0 theory and the adhesive one (w free,
    started at the given w or at w̃ = 1, below where the branch first reaches negative force), keep w when
    the likelihood ratio Δχ² = χ²(w = 0) − χ²(w free), divided by the w-free fit's residual variance s²
    (:func:`residual_variance_ratio`: the F form, so that the baseline noise estimate's scatter does not fatten its
    tail), exceeds the 1 − ADHESION_ALPHA quantile of the fit's
    linearised null law (:func:`w_direction_rotation`, :func:`linearised_null_law`; at least 9, the regular
    parameter's; the Davies bound :func:`likelihood_ratio_threshold` when the rotation cannot be measured).
    ``model_selection``: ``likelihood_ratio`` (Δχ²), ``residual_variance_ratio`` (s²), ``likelihood_ratio_scaled``
    (Δχ²/s², the compared statistic), its threshold and p-value; σ's model interval uses threshold·s² in χ².
    Why: on w = 0 simulations Δχ² exceeded the regular law ½χ²₀ + ½χ²₁ about twice (13 of 40 above 1, 6 above
    2.71); the noise scale is right (the projection z on the w direction at w̃ 0.02 has sd 0.98 over 40 seeds;
    Δχ²/redchi exceeds as often as Δχ²; model + white noise data without the pipeline exceed too: 6 / 3 of 20);
    Δχ² tracks sup_w z(w)² of the projections (correlation 0.87) and the w direction turns by ~2.8 rad before
    its effect reaches 8 noise (cos 0.28 between w̃ 0.02 and 1).  Both fits' χ², AIC, BIC, status
    and σ go into ``model_selection["tried"]``, the rotation into ``model_selection["w_direction_rotation"]``."""
    kappa0 = bending_rigidity_J if bending_rigidity_J is not None else 20 * 4.11e-21
    d0 = datas[_informative_index(datas)]
    w_start = adhesion_J_per_m2 if adhesion_J_per_m2 else Scales(d0.tip_radius_m, kappa0).adhesion_J_per_m2(1.0)
    common = dict(bending_rigidity_J=bending_rigidity_J, tension_N_per_m=tension_N_per_m, free=free, **kw)
    flat_state = {}   # the w = 0 fit's model and least-squares result (its Jacobian: w_direction_rotation)
    flat = fit_adhesive_joint(datas, adhesion="none", _state=flat_state, **common)
    sticky = fit_adhesive_joint(datas, adhesion="fit", adhesion_J_per_m2=w_start, **common) \
        if "adhesion" in free else None
    usable = lambda r: r is not None and r.chisqr is not None and r.status not in ("failed", "not_converged")
    fits = [("w = 0", flat), ("w free", sticky)]
    if usable(flat) and usable(sticky) and sticky.chisqr > flat.chisqr - NESTED_CHI2_SLACK:
        # the w-free model contains the w = 0 one, so its minimum cannot lie above it: the fit from w_start
        # ended in another valley (sigma and w trade off along the branch); restart it from the w = 0 fit
        restart = dict(common, tension_N_per_m=flat.tension_N_per_m, search=False,
                       bending_rigidity_J=flat.bending_rigidity_J if "kappa" in free else bending_rigidity_J)
        w_small = Scales(d0.tip_radius_m, flat.bending_rigidity_J or kappa0).adhesion_J_per_m2(NESTED_RESTART_W)
        again = fit_adhesive_joint(datas, adhesion="fit", adhesion_J_per_m2=w_small, **restart)
        fits.append(("w free, restarted from the w = 0 fit", again))
        if usable(again) and again.chisqr < sticky.chisqr:
            sticky = again
    # the w-free fit ended on its bound w = 0, where it IS the w = 0 model, above the w = 0 fit: the optimizer stopped
    # short at the bound (the bounded parameter's gradient vanishes there), not another minimum; the w-free model's
    # minimum is then the w = 0 fit itself (Δχ² is a sup over w >= 0, w = 0 included), so Δχ² = 0
    stalled = (usable(flat) and usable(sticky) and sticky.chisqr > flat.chisqr and sticky.adhesion_J_per_m2 is not None
               and Scales(d0.tip_radius_m, sticky.bending_rigidity_J or kappa0).w(sticky.adhesion_J_per_m2)
               < NESTED_W0_BOUND)
    stalled_by = sticky.chisqr - flat.chisqr if stalled else None
    if stalled:
        fits.append(("w free, at its bound w = 0: the w = 0 fit", flat))
    kept_free = flat if stalled else sticky
    tried = [{"theory": name, "status": r.status, "chisqr": r.chisqr, "aic": r.aic, "bic": r.bic, "n_free": r.n_free,
              "tension_N_per_m": r.tension_N_per_m, "adhesion_J_per_m2": r.adhesion_J_per_m2, "message": r.message,
              "kept": r is (kept_free if name.startswith("w free") else flat)}
             for name, r in fits if r is not None]
    interval = None
    head = (f"pooled pull-off statistic Z = {decision['Z']:.3g} <= {decision['threshold']:g}: no pull-off above the "
            f"noise; ")
    if sticky is None:
        lr, include, why = None, False, "w is not free in this fit: the w = 0 theory fitted (w fixed at 0)"
    elif not usable(sticky) or not usable(flat):
        include = usable(sticky) and not usable(flat)
        lr = None
        why = (f"the {'w = 0' if include else 'adhesive'} fit is not usable "
               f"({(flat if include else sticky).status}), so the other is kept: "
               + ("adhesion fitted" if include else "the w = 0 theory fitted (w fixed at 0)"))
    else:
        lr = 0.0 if stalled else float(flat.chisqr - sticky.chisqr)
        s2 = residual_variance_ratio(flat, sticky)
        lr_s = lr / s2   # the statistic compared with the null law (the F form: noise from the fit's residuals)
        rotation = w_direction_rotation(datas, flat, dt=kw.get("dt"), fit_state=flat_state)
        if rotation["success"]:
            law = linearised_null_law(rotation)
            # at least the regular law's 9: a continuous w reaches every amplitude along a fixed direction, which the
            # w grid's discrete amplitudes can miss by a few per cent
            threshold = max(float(np.quantile(law, 1.0 - ADHESION_ALPHA)), ADHESION_LR_MIN)
            p_value = float((1 + np.count_nonzero(law >= lr_s)) / (law.size + 1))
            rotation["null_law"] = (f"linearised, {law.size} seeded draws (linearised_null_law); Davies bound at the "
                                    f"same rotation: threshold {likelihood_ratio_threshold(rotation['rotation_rad']):.3g}")
            # P(Δχ² > c) of this law and of the free-amplitude one (c: the regular law's 15.9, 5, 1, 0.135 % points),
            # to compare with observed rates
            rotation["null_law_exceedance"] = {f"{c:g}": float(np.mean(law > c)) for c in (1.0, 2.71, 5.41, 9.0)}
            free_law = linearised_null_law(rotation, free_amplitude=True)
            rotation["free_amplitude_law_exceedance"] = {f"{c:g}": float(np.mean(free_law > c))
                                                        for c in (1.0, 2.71, 5.41, 9.0)}
            rotation["free_amplitude_law_threshold"] = float(np.quantile(free_law, 1.0 - ADHESION_ALPHA))
            how = (f"the level-{100 * ADHESION_ALPHA:.3g} % threshold of its null law with w >= 0 on its bound and the "
                   f"w effect turning by {rotation['rotation_rad']:.2f} rad in data space as w grows (linearised "
                   f"null law; {ADHESION_LR_MIN:g} for a regular parameter), p = {p_value:.3g}")
        else:
            threshold = likelihood_ratio_threshold(ROTATION_FALLBACK_RAD)
            p_value = likelihood_ratio_p_value(lr_s, ROTATION_FALLBACK_RAD)
            rotation["null_law"] = f"Davies bound at the assumed rotation {ROTATION_FALLBACK_RAD:.3g} rad"
            how = (f"the level-{100 * ADHESION_ALPHA:.3g} % threshold of the Davies bound at an assumed rotation "
                   f"{ROTATION_FALLBACK_RAD:.2f} rad (the rotation of the w effect was not measured: "
                   f"{rotation['message']}), p <= {p_value:.3g}")
        rotation.pop("gram_factor", None)
        include = lr_s > threshold
        why = (f"both theories fitted, likelihood ratio [chi2(w = 0) - chi2(w free)] / s2 = {lr:.3g} / {s2:.3g} = "
               f"{lr_s:.3g} {'>' if include else '<='} {threshold:.3g} (s2: the w-free fit's residual variance in "
               f"units of the baseline noise), {how}: "
               + ("adhesion fitted" if include else "the w = 0 theory fitted (w fixed at 0)"))
        if stalled:
            why += (f"; the w-free fit ended on its bound w = 0 (the w = 0 model) {stalled_by:.3g} above the w = 0 "
                    f"fit: its minimum there is the w = 0 fit, so the likelihood ratio is 0")
        if lr < -NESTED_CHI2_TOL:
            why += (f"; the w-free fit stayed {-lr:.3g} above the w = 0 minimum it contains even after a restart "
                    f"from it (a local minimum of the w-free fit)")
        se = flat.tension_N_per_m_stderr
        if not include and se and sticky.tension_N_per_m is not None and flat.tension_N_per_m is not None:
            shift = (sticky.tension_N_per_m - flat.tension_N_per_m) / se
            if abs(shift) > 3.0:
                why += (f"; caution: the w-free fit's sigma differs from this one by {shift:+.1f} stderr (weak "
                        f"adhesion below the likelihood-ratio threshold can bias sigma of the w = 0 theory)")
        if not include:   # σ over the w the data do not exclude (the w = 0 fit's σ alone is biased by a small w)
            # χ²(w) within threshold·s2 of the minimum: the same rule as the choice's, in χ² units
            interval = tension_model_interval(rotation, flat, threshold * s2, lr, sticky,
                                              profile=functools.partial(_profile_point, flat_state)
                                              if flat_state.get("result") is not None else None)
            _set_model_interval(flat, interval)
            why += "; " + interval["message"]
        rotation.pop("_linear", None)
    rec = sticky if include else flat
    if lr is None:
        rotation, threshold, p_value, s2, lr_s = None, None, None, None, None
    if interval is None:
        rec.model_interval_message = ("not computed: " + ("w is fitted (its uncertainty is in sigma's stderr)"
                                                          if include else "no likelihood ratio (" + why + ")"))
    rec.model_selection = {**decision, "include": bool(include), "likelihood_ratio": lr,
                           "residual_variance_ratio": s2, "likelihood_ratio_scaled": lr_s,
                           "likelihood_ratio_threshold": threshold, "likelihood_ratio_p_value": p_value,
                           "level": ADHESION_ALPHA, "w_direction_rotation": rotation, "tried": tried,
                           "tension_model_interval": interval, "reason": head + why}
    rec.elapsed_s = time.perf_counter() - t0
    return rec


def _joint_solver_check(model: JointAdhesiveModel, rec: FitRecord, datas, hc, at, res=None, tilts=None) -> dict:
    """As :func:`_solver_check`, over every curve of a joint fit: the path forces at ``model.dt`` against
    branches at reference_dt(dt) (warm from the result's), and the branch splines' errors, in noise units
    (worst over the curves; per curve in ``per_curve``); with ``res`` (the reported run) and ``tilts`` (per curve:
    is its tilt free) the parameters' shift from the stacked residual change (:func:`solver_shift`)."""
    out = {"dt": model.dt, "reference_dt": reference_dt(model.dt), "max_path_error_over_noise": None,
           "spline_error_over_noise": None, "shift_over_stderr": None, "shift_parts": None, "per_curve": []}
    if not isinstance(at, list):
        out["message"] = at if isinstance(at, str) else "no model at the result"
        return out
    kappa = rec.bending_rigidity_J
    ref = JointAdhesiveModel(datas, dt=out["reference_dt"])
    ref.guess = dict(model.guess)
    try:
        R = ref.forces(rec.tension_N_per_m, kappa, rec.adhesion_J_per_m2, hc)
    except BranchRefused as exc:
        out["message"] = f"reference solve refused: {exc}"
        return out
    worst_path, worst_spl, worst_spl_path = 0.0, 0.0, 0.0
    fines = [None] * len(datas)
    for key, idx in model.groups.items():
        g = model.guess.get(key)
        spl, spl_paths, fine = _spline_check(g, [(datas[i], hc[i], at[i][0], at[i][1]) for i in idx], kappa)
        for i, fi in zip(idx, fine):
            fines[i] = fi
        for i, spl_path in zip(idx, spl_paths):
            d = datas[i]
            Fa, Fr, _ = at[i]
            Ra, Rr, _ = R[i]
            err = float(np.max(np.abs(np.concatenate([Fa - Ra, Fr - Rr])))) / d.noise_N
            out["per_curve"].append({"curve_id": d.curve_id, "path_error_over_noise": err,
                                     "spline_error_over_noise": spl, "spline_path_error_over_noise": spl_path})
            worst_path = max(worst_path, err)
            worst_spl = max(worst_spl, spl if spl is not None else math.inf)
            worst_spl_path = max(worst_spl_path, spl_path if spl_path is not None else math.inf)
    out.update(max_path_error_over_noise=worst_path, spline_error_over_noise=worst_spl,
               spline_path_error_over_noise=worst_spl_path)
    if res is not None and tilts is not None:
        v = res.params.valuesdict()
        d_dt, d_spl = [], []
        for i, d in enumerate(datas):
            f0, tilt = v[f"f0_{i}"] * 1e-12, (v[f"tilt_{i}"] * TILT_UNIT if tilts[i] else None)
            r0 = residual(d, at[i][0], at[i][1], at[i][2], hc[i], kappa, f0, tilt)
            d_dt.append(residual(d, R[i][0], R[i][1], R[i][2], hc[i], kappa, f0, tilt) - r0)
            d_spl.append(np.zeros_like(r0) if fines[i] is None else
                         residual(d, *fines[i], hc[i], kappa, f0, tilt) - r0)
        _set_shifts(out, res, np.concatenate(d_dt), np.concatenate(d_spl))
    _solver_message(rec, out, model.dt)
    return out


# ----------------------------------------------------------------------------- pull-off inversion
@dataclass
class PullOffResult:
    adhesion_J_per_m2: float | None
    adhesion_J_per_m2_stderr: float | None  # from the pull-off force's stderr (statistical)
    adhesion_J_per_m2_stderr_from_tension: float | None
    adhesion_J_per_m2_stderr_from_kappa: float | None
    pull_off_force_N: float
    model_pull_off_force_N: float | None
    dF_dw_m: float | None  # d(pull-off force)/dw [N per J/m²]
    success: bool
    status: str
    message: str
    n_branches: int
    elapsed_s: float

    def to_dict(self):
        import dataclasses
        return dataclasses.asdict(self)


def _model_pull_off(tension, kappa, w, tip, pore_m, k_c, depth_m, cache):
    sc = Scales(tip, kappa)
    sigma, wt, pore = sc.sigma(tension), sc.w(max(w, 0.0)), sc.length(pore_m)
    kc = k_c / sc.spring_constant_unit_N_per_m
    Ztop = depth_m / tip
    g = cache.get("guess")
    f_max = max(0.2 * kc * Ztop + 10.0, cache.get("f_max", 0.0))
    for _ in range(5):  # the branch must reach the deepest indentation: raise f_max until it does
        br = origin_branch(sigma, wt, pore, f_max, guess=g if g is not None and g.pore == pore else None)
        cache["n"] = cache.get("n", 0) + 1
        if not br.success:
            raise BranchRefused(br.message)
        if float(np.max(br.h0)) >= Ztop:
            break
        f_max, g = 2.0 * f_max, None
    cache["guess"], cache["f_max"] = br, f_max
    # approach to the deepest indentation, then retraction to free
    Zg = np.linspace(-0.5, float(br.h0[-1] + br.f[-1] / kc), 4001)
    pa = instrument_path(br, kc, Zg)
    reach = np.flatnonzero(pa.h0_approach >= Ztop)
    if not reach.size:
        raise BranchRefused(f"the branch does not reach the indentation {depth_m:.3g} m")
    Z_top = float(Zg[reach[0]])
    Zr = np.linspace(Z_top, -0.5 - 2.0 * abs(float(br.f.min())) / kc, 4001)
    path = instrument_path(br, kc, np.array([Z_top]), Zr)
    return path.pull_off_force * sc.force_unit_N


def adhesion_from_pull_off(pull_off_force_N: float, tension_N_per_m: float, bending_rigidity_J: float,
                           tip_radius_m: float, pore_radius_m: float, spring_constant_N_per_m: float,
                           max_indentation_m: float, pull_off_force_stderr_N: float = 0.0,
                           tension_stderr_N_per_m: float = 0.0, bending_rigidity_stderr_J: float = 0.0,
                           w_max_J_per_m2: float = 5e-3) -> PullOffResult:
    """w whose modelled pull-off force (lowest retraction force after indenting to ``max_indentation_m``,
    cantilever ``spring_constant_N_per_m``) equals the measured one; see the module doc."""
    t0 = time.perf_counter()
    for name, v in (("tension_N_per_m", tension_N_per_m), ("bending_rigidity_J", bending_rigidity_J),
                    ("tip_radius_m", tip_radius_m), ("pore_radius_m", pore_radius_m),
                    ("spring_constant_N_per_m", spring_constant_N_per_m), ("max_indentation_m", max_indentation_m)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name}: expected a positive finite number, got {v!r}")
    if not math.isfinite(pull_off_force_N):
        raise ValueError(f"pull_off_force_N: expected a finite force, got {pull_off_force_N!r}")
    cache = {}
    model = lambda w, s=tension_N_per_m, k=bending_rigidity_J: _model_pull_off(
        s, k, w, tip_radius_m, pore_radius_m, spring_constant_N_per_m, max_indentation_m, cache)

    def out(w, se, ss, sk, Fm, dF, ok, status, msg):
        return PullOffResult(w, se, ss, sk, pull_off_force_N, Fm, dF, ok, status, msg, cache.get("n", 0),
                             time.perf_counter() - t0)
    try:
        F0 = model(0.0)
    except BranchRefused as exc:
        return out(None, None, None, None, None, None, False, "failed", f"branch solver: {exc}")
    if not pull_off_force_N < F0 - max(3.0 * pull_off_force_stderr_N, 1e-15):
        return out(0.0, None, None, None, F0, None, False, "undetermined",
                   f"pull-off force {pull_off_force_N:.3g} N is not below the non-adhesive value {F0:.3g} N "
                   "by 3 stderr: no adhesion detectable (below the adhesion at which the branch first reaches "
                   "negative force the pull-off force is zero whatever w is)")
    # bracket: pull-off decreases with w
    lo, hi = 0.0, 1e-4
    try:
        Fh = model(hi)
        while Fh > pull_off_force_N and hi < w_max_J_per_m2:
            lo, hi = hi, hi * 2.0
            Fh = model(hi)
        if Fh > pull_off_force_N:
            return out(None, None, None, None, Fh, None, False, "out_of_range",
                       f"pull-off force {pull_off_force_N:.3g} N needs w above w_max_J_per_m2 = {w_max_J_per_m2:g}")
        w = optimize.brentq(lambda x: model(x) - pull_off_force_N, lo, hi, xtol=1e-9 * hi, rtol=1e-6)
        Fm = model(w)
        h = max(1e-3 * w, 1e-9)
        dF = (model(w + h) - model(w - h)) / (2 * h) if w > h else (model(w + h) - Fm) / h
        def dw_dp(ds, dk):
            Fp = _model_pull_off(tension_N_per_m + ds, bending_rigidity_J + dk, w, tip_radius_m, pore_radius_m,
                                 spring_constant_N_per_m, max_indentation_m, cache)
            return -(Fp - Fm) / dF
        ss = abs(dw_dp(1e-3 * tension_N_per_m, 0.0)) / 1e-3 / tension_N_per_m * tension_stderr_N_per_m \
            if tension_stderr_N_per_m else 0.0
        sk = abs(dw_dp(0.0, 1e-3 * bending_rigidity_J)) / 1e-3 / bending_rigidity_J * bending_rigidity_stderr_J \
            if bending_rigidity_stderr_J else 0.0
    except BranchRefused as exc:
        return out(None, None, None, None, None, None, False, "failed", f"branch solver: {exc}")
    if not dF < 0:
        return out(w, None, ss, sk, Fm, dF, False, "no_uncertainty",
                   f"the pull-off force does not decrease with w here (dF/dw = {dF:.3g})")
    se = abs(pull_off_force_stderr_N / dF)
    return out(w, se, ss, sk, Fm, dF, True, "ok", f"root in w; |model - measured| = {abs(Fm - pull_off_force_N):.2e} N")
