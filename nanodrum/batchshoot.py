"""Batched single shooting: many contact-point starts integrated at once with numpy.

Scope: for arrays of lanes (u = ln c, k = ψ̇ at the contact point, f̃) and one
(σ̃, R̃_pore), integrate the Hamilton equations of :mod:`nanodrum.shape` from the
contact point c = e^u (ψ = α = arctan c, curvature k, H̃ = 0) outward until the
first crossing ρ = R̃_pore, with one fixed-step classical Runge–Kutta scheme
advancing every lane together.  k is a free input: the regular solutions use
k = cos³α − √w̃ (the contact-curvature condition, :func:`contact_curvature`);
the constrained family and the cusp branch of :mod:`nanodrum.constrained` use
other values.

Independent variable t with ds/dt = J(ρ) = 1 / (1/(βρ) + 1/ℓ): logarithmic in ρ
near a tiny contact radius (steps of β·dt in ln ρ) and uniform in arclength
(steps ℓ·dt) elsewhere, ℓ = ½ min(1, λ).  The crossing is refined by Newton on
the length of one last RK4 step.  Accuracy is set by ``dt``; measured against
scipy's DOP853 at rtol 1e-11 (tests/adhesion/test_batchshoot.py): |Δψ_rim| and
|Δh̃0| ~ 1e-9 at dt = 0.05 (error ∝ dt⁴).

Returned per lane: reached (crossed the rim within an arclength 3 R̃_pore + 3 and with
|ψ| < 3π/2 all along), ψ_rim, h̃0 = c²/2 − z_contact
(z_rim = 0), the excess free energy, max |ψ| (overhang if > π/2), the largest
penetration of the tip surface (admissibility), |H̃| at the rim and, on request,
the sampled profiles.  Non-reaching lanes carry ``reached = False`` and NaNs.  ``full=False`` (the branch
tracer's corrector calls) integrates only what the rim condition needs (reached, ψ_rim, h̃0, |H̃|), with the same
values: no energy quadrature and no per-step maxima, ~35 % less time per step where the per-step numpy overhead
dominates (36 lanes: 57.7 → 36.1 µs per step CPU against the start of 2026-12-24, with the leaner per-step checks).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import threading

import numpy as np

__all__ = ["BatchShot", "shoot_batch", "contact_curvature", "DEFAULT_DT", "SegmentShot", "shoot_segments", "step_scale"]

DEFAULT_DT = 0.05


def contact_curvature(u, w):
    """k = cos³α − √w̃ with α = arctan(e^u)."""
    c = np.exp(u)
    return (1.0 + c * c) ** -1.5 - math.sqrt(w)


@dataclass
class BatchShot:
    u: np.ndarray
    k: np.ndarray
    f: np.ndarray
    reached: np.ndarray
    psi_rim: np.ndarray
    h0: np.ndarray
    energy_free: np.ndarray
    max_abs_psi: np.ndarray
    tip_penetration: np.ndarray  # max over the free profile of z − z_tip (≤ 0 admissible)
    hamiltonian_residual: np.ndarray
    n_steps: int
    profiles: list = field(default=None, repr=False)  # per lane (rho, z, psi) arrays, z relative to the rim


def step_scale(sigma):
    """ℓ = ½ min(1, λ): ds/dt → ℓ away from the contact point (the arclength per unit t)."""
    return 0.5 * min(1.0, 1.0 / math.sqrt(sigma)) if sigma > 0 else 0.5


class _Kernel:
    """Preallocated work arrays for the RK4 step of L lanes.  The arithmetic is that of the plain
    expressions (same operations in the same order, written into buffers: results are bitwise equal);
    what it saves is the allocation of ~40 temporaries and the stacking copy per right-hand side — the
    per-step numpy overhead that dominates at the ~100 lanes of a branch solve."""

    def __init__(self, L, rows=6):
        self.L, self.rows = L, rows
        self.k = np.empty((4, rows, L))
        self.yt = np.empty((rows, L))
        self.acc = np.empty((rows, L))
        self.t = np.empty((8, L))
        # row views of the work arrays, made once (a view costs about a quarter of a small array operation, and
        # a right-hand side took 15 of them)
        self._tv = tuple(self.t[:6])
        self._kv = [tuple(kk) for kk in self.k]
        self._ytv = _rows(self.yt)

    def rhs(self, y, F, sigma, beta, ell, out):
        return self._rhs(_rows(y), F, _consts(sigma, beta, ell), out, tuple(out))

    def _rhs(self, yv, F, cs, out, ov):
        # yv: the rows (ψ, ρ, p_ψ, p_ρ) of the state; out (rows, L) and ov its row views.
        # the six rows are formed unscaled and multiplied by J in one operation at the end (out *= J): each
        # element is the same product as J·(row) of the plain expressions (IEEE multiplication commutes), with
        # five array operations less; cos ψ and sin ψ are computed straight into out[1], out[2] (J cosψ, J sinψ).
        # The scalar operands are 0-d float64 arrays (cs, _HALF, ...): the same values and operations as with
        # Python floats, with less conversion overhead per numpy call.
        # A kernel of 5 rows (``rows=5``) leaves out the energy quadrature (row 5, read by no other row): rows
        # 0–4 are computed by the same operations as with 6 rows (bitwise equal), 8 array operations less.
        beta, iell, two_s, four_s = cs
        psi, rho, pp, pr = yv
        o0, c_, s_, o3, o4 = ov[:5]
        ir, a, J, sh, si, t2 = self._tv
        np.sin(psi, out=s_)
        np.cos(psi, out=c_)
        np.divide(_ONE, rho, out=ir)
        np.multiply(pp, ir, out=a)
        np.divide(ir, beta, out=J)
        np.add(J, iell, out=J)
        np.divide(_ONE, J, out=J)
        np.multiply(s_, ir, out=si)
        np.multiply(_HALF, a, out=o0)  # J (a/2 − sinψ/ρ)
        o0 -= si
        np.subtract(a, F, out=o3)  # J ((a − F) cosψ + p_ρ sinψ)
        o3 *= c_
        np.multiply(pr, s_, out=t2)
        o3 += t2
        np.multiply(_QUARTER, a, out=o4)  # J (a (a/4 − sinψ/ρ) + 2σ)
        o4 -= si
        o4 *= a
        np.add(o4, two_s, out=o4)
        if self.rows == 6:
            o5 = ov[5]
            np.multiply(_HALF, psi, out=sh)
            np.sin(sh, out=sh)
            np.multiply(_QUARTER, pp, out=o5)  # J (p_ψ a/4 + 4σρ sin²(ψ/2))
            o5 *= a
            np.multiply(four_s, rho, out=t2)
            t2 *= sh
            t2 *= sh
            o5 += t2
        out *= J
        return out

    def rk4(self, y, h, F, sigma, beta, ell, out=None):
        """One RK4 step of length h (a float or per-lane array); the new state in ``out`` (a fresh array by
        default; never one of the kernel's work arrays)."""
        return self.step(y, _step_consts(h), F, _consts(sigma, beta, ell), out)

    def step(self, y, hs, F, cs, out=None):
        """:meth:`rk4` with the step constants ``hs`` (:func:`_step_consts`) and the right-hand side's ``cs``
        (:func:`_consts`) made once by the caller (a loop of steps with one h)."""
        k1, k2, k3, k4 = self.k
        kv, ytv = self._kv, self._ytv
        yt, acc = self.yt, self.acc
        hh, hc, h6 = hs
        self._rhs(_rows(y), F, cs, k1, kv[0])
        np.multiply(hh, k1, out=yt)
        yt += y
        self._rhs(ytv, F, cs, k2, kv[1])
        np.multiply(hh, k2, out=yt)
        yt += y
        self._rhs(ytv, F, cs, k3, kv[2])
        np.multiply(hc, k3, out=yt)
        yt += y
        self._rhs(ytv, F, cs, k4, kv[3])
        np.multiply(_TWO, k2, out=acc)  # k1 + 2 k2 + 2 k3 + k4, summed left to right
        acc += k1
        np.multiply(_TWO, k3, out=yt)
        acc += yt
        acc += k4
        out = np.multiply(h6, acc, out=out)
        out += y
        return out


def _rows(y):
    """The rows (ψ, ρ, p_ψ, p_ρ) of a state array that the right-hand side reads."""
    return y[0], y[1], y[3], y[4]


def _step_consts(h):
    """(h/2, h, h/6) of one RK4 step: 0-d arrays for a float h (values as computed in Python floats), else arrays."""
    if type(h) is float:
        return np.array(0.5 * h), np.array(h), np.array(h / 6.0)
    return 0.5 * h, h, h / 6.0


def _const(x):
    a = np.array(float(x))
    a.flags.writeable = False
    return a


_ONE, _HALF, _QUARTER, _TWO = _const(1.0), _const(0.5), _const(0.25), _const(2.0)
_PSI_MAX, _PPSI_MAX = _const(1.5 * math.pi), _const(1e8)  # largest |ψ| and |p_ψ| of a lane still integrated


def _consts(sigma, beta, ell):
    """The scalar operands of the right-hand side as 0-d arrays (beta, 1/ℓ, 2σ, 4σ), values as in the plain
    expressions (1.0 / ell, 2.0 * sigma, 4.0 * sigma computed in Python floats, then stored)."""
    return (np.array(beta, float), np.array(1.0 / ell), np.array(2.0 * sigma), np.array(4.0 * sigma))


# work arrays by lane count, lent to one caller at a time: a kernel's buffers hold the intermediate stages of one RK4
# step, so two threads integrating at once with one shared kernel overwrite each other's stages (the branch tracer's
# end diagnostics run in tracer threads beside a batched round: with one module-level dict a label came out
# differently between runs at identical inputs).  A caller takes a kernel (_take_kernel) and gives it back when done
# (_give_kernel); every result (rk4's output, _rhs's) is a fresh array or the caller's own, never a buffer.  The free
# kernels are shared by all threads (until 2026-12 each thread had its own cache, and every tracer thread — one per
# trace direction — rebuilt its kernels for every lane count it met: ~4 % of a trace).
_FREE = {}  # (L, rows) -> free kernels
_FREE_LOCK = threading.Lock()


def _take_kernel(L, rows=6):
    with _FREE_LOCK:
        free = _FREE.get((L, rows))
        if free:
            return free.pop()
    return _Kernel(L, rows)


def _give_kernel(k):
    with _FREE_LOCK:
        if len(_FREE) > 512:  # bound the memory kept: ~(6 rows + 8) L floats per kernel
            _FREE.clear()
        free = _FREE.setdefault((k.L, k.rows), [])
        if len(free) < 4:
            free.append(k)


def _rhs(y, F, sigma, beta, ell):
    y = np.asarray(y, float)
    k = _take_kernel(y.shape[1], y.shape[0])
    out = k.rhs(y, F, sigma, beta, ell, np.empty_like(y))
    _give_kernel(k)
    return out


def _rk4(y, h, F, sigma, beta, ell):
    y = np.asarray(y, float)
    k = _take_kernel(y.shape[1], y.shape[0])
    out = k.rk4(y, h, F, sigma, beta, ell)
    _give_kernel(k)
    return out


def start_state(u, k, f, sigma):
    """State (6, L) at the contact point from (ln c, ψ̇(0), f̃) with H̃ = 0."""
    c = np.exp(u)
    alpha = np.arctan(c)
    sa, ca = np.sin(alpha), np.cos(alpha)
    ppsi = 2.0 * (c * k + sa)
    # H = pψ²/(4ρ) − pψ sinψ/ρ − 2σρ + pρ cosψ + F sinψ = 0, written without cancellation
    rest = c * k * k - sa * sa / c - 2.0 * sigma * c + f * sa
    prho = -rest / ca
    z = np.zeros_like(c)
    return np.array([alpha, c, z, ppsi, prho, z])


def shoot_batch(u, k, f, sigma, pore, dt=DEFAULT_DT, beta=3.0, t_max=None, profiles=False, full=True):
    """Integrate every lane (u, k, f broadcast to a common shape, flattened) to the rim.

    ``full`` False: only what the rim condition needs — reached, ψ_rim, h̃0 and the Hamiltonian residual, with the
    same values as the full call (lanes and rows 0–4 are integrated by the same operations); the energy quadrature
    and the per-step maxima (max |ψ|, tip penetration) are not computed (``energy_free``, ``max_abs_psi``,
    ``tip_penetration`` are None): about a quarter of the array operations per step less, for the continuation's
    corrector calls, whose cost is the per-step numpy overhead."""
    u, k, f = np.broadcast_arrays(np.asarray(u, float), np.asarray(k, float), np.asarray(f, float))
    u, k, f = u.ravel().copy(), k.ravel().copy(), f.ravel().copy()
    L = u.size
    ell = step_scale(sigma)
    c = np.exp(u)
    # per-lane limit: the logarithmic part plus an arclength of s_max = 3 R_pore + 3
    t_lane = np.log(pore / np.minimum(c, pore)) / beta + (3.0 * pore + 3.0) / ell
    if t_max is not None:
        t_lane = np.minimum(t_lane, t_max)
    n_lane = np.ceil(t_lane / dt).astype(int)
    n_max = int(n_lane.max(initial=0))
    rows = 6 if full else 5
    y = start_state(u, k, f, sigma)[:rows]
    out_prev = np.full((rows, L), np.nan)
    reached = np.zeros(L, bool)
    maxpsi = np.abs(y[0]).copy()
    pen = np.full(L, -np.inf)
    act = np.arange(L)
    ya, Fa, ca2, na = y.copy(), f.copy(), c * c, n_lane.copy()
    # per active lane: the running max |ψ| and penetration (written back when lanes finish) and the axis limit
    # 1e-3 c (the same values as computed per step; fewer array operations per step)
    mp, pa, rmin = maxpsi.copy(), pen.copy(), 1e-3 * np.sqrt(ca2)
    hist = [] if profiles else None
    if profiles:
        hist.append((act.copy(), ya[1].copy(), ya[2].copy(), ya[0].copy()))
    step = 0
    # per-step checks written into work arrays sized to the active lanes (remade when lanes finish); the RK4
    # output alternates between two buffers (ya is read while yn is written); na_min: no lane reaches its step
    # limit before it (the test step >= na is only made from there on)
    def work(n, old=None):
        # per lane: rows finite | |ψ| ≤ 3π/2, |p_ψ| ≤ 1e8 | ρ ≥ 1e-3 c | step < n_lane (the last row set from na_min)
        if old is not None:
            _give_kernel(old)
        okm = np.empty((rows + 4, n), bool)
        okm[rows + 3] = True
        return (_take_kernel(n, rows), [np.empty((rows, n)), np.empty((rows, n))], np.empty(n), np.empty(n),
                np.empty(n, bool), np.empty(n, bool), np.empty(n, bool), okm)

    ker, obuf, apsi, tpen, crossed, good, done, okm = work(act.size)
    # the constants of every step as 0-d arrays (a Python float operand costs a conversion per numpy call)
    cs, hs = _consts(sigma, beta, ell), _step_consts(dt)
    pore0, half0 = np.array(float(pore)), _HALF
    na_min = int(na.min(initial=0))
    ib = 0
    with np.errstate(all="ignore"):
        while act.size and step < n_max:
            yn = ker.step(ya, hs, Fa, cs, out=obuf[ib])
            ib ^= 1
            step += 1
            np.abs(yn[0], out=apsi)
            if full:
                np.maximum(mp, apsi, out=mp)
            if full and step > 2:  # yn[2] − 0.5 (yn[1]² − c²), the same operations in place
                np.multiply(yn[1], yn[1], out=tpen)
                tpen -= ca2
                np.multiply(half0, tpen, out=tpen)
                np.subtract(yn[2], tpen, out=tpen)
                np.maximum(pa, tpen, out=pa)
            np.greater_equal(yn[1], pore0, out=crossed)
            # good = finite(all rows) & (|ψ| ≤ 3π/2) & (|p_ψ| ≤ 1e8) & (ρ ≥ 1e-3 c) & (step < n_lane): the negation
            # of bad = ~finite | (|ψ| > 3π/2) | (|p_ψ| > 1e8) | (ρ < 1e-3 c) | (step ≥ n_lane) (a non-finite value
            # fails the first rows whatever the comparisons give), one reduction over the rows of okm
            np.isfinite(yn, out=okm[:rows])
            np.less_equal(apsi, _PSI_MAX, out=okm[rows])
            np.abs(yn[3], out=tpen)
            np.less_equal(tpen, _PPSI_MAX, out=okm[rows + 1])
            np.greater_equal(yn[1], rmin, out=okm[rows + 2])
            if step >= na_min:
                np.less(step, na, out=okm[rows + 3])
            np.logical_and.reduce(okm, axis=0, out=good)
            np.greater_equal(crossed, good, out=done)  # crossed | ~good (booleans: x ≥ y is x | ~y)
            if profiles:
                hist.append((act.copy(), yn[1].copy(), yn[2].copy(), yn[0].copy()))
            if np.count_nonzero(done):
                cb = crossed & good
                idx = act[cb]
                out_prev[:, idx] = ya[:, cb]
                reached[idx] = True
                fin = act[done]
                maxpsi[fin], pen[fin] = mp[done], pa[done]
                keep = ~done
                act, ya, Fa, ca2, na = act[keep], yn[:, keep], Fa[keep], ca2[keep], na[keep]
                mp, pa, rmin = mp[keep], pa[keep], rmin[keep]
                if act.size:
                    ker, obuf, apsi, tpen, crossed, good, done, okm = work(act.size, ker)
                    na_min = int(na.min())
                    ib = 0
            else:
                ya = yn
        maxpsi[act], pen[act] = mp, pa  # lanes still active at n_max
    _give_kernel(ker)
    # refine the crossing: Newton on the length h of one RK4 step from the last state before it
    idx = np.flatnonzero(reached)
    yr = np.full((rows, L), np.nan)
    H = np.full(L, np.nan)
    if idx.size:
        y0 = out_prev[:, idx]
        F0 = f[idx]
        ir0 = 1.0 / y0[1]
        J0 = 1.0 / (ir0 / beta + 1.0 / ell)
        with np.errstate(all="ignore"):
            h = np.clip((pore - y0[1]) / (J0 * np.maximum(np.cos(y0[0]), 1e-3)), 0.0, dt)
            for _ in range(8):
                y1 = _rk4(y0, h, F0, sigma, beta, ell)
                d = _rhs(y1, F0, sigma, beta, ell)[1]
                h = np.clip(h - (y1[1] - pore) / np.where(np.abs(d) > 1e-12, d, 1e-12), 0.0, 1.5 * dt)
            y1 = _rk4(y0, h, F0, sigma, beta, ell)
        good = np.abs(y1[1] - pore) < 1e-9 * pore
        yr[:, idx] = y1
        reached[idx[~good]] = False
        from .shape import hamiltonian
        H[idx] = np.abs(hamiltonian(y1, F0, sigma))
    ok = reached
    psi_rim = np.where(ok, yr[0], np.nan)
    zc = np.where(ok, -yr[2], np.nan)  # contact z relative to the rim
    h0 = 0.5 * c * c - zc
    E = np.where(ok, yr[5], np.nan) if full else None
    prof = None
    if profiles:
        prof = []
        # the samples of every step, grouped by lane in step order (a stable sort of the lane indices): per lane the
        # values it had at each step while active
        ids = np.concatenate([h_[0] for h_ in hist])
        order = np.argsort(ids, kind="stable")
        cuts = np.cumsum(np.bincount(ids, minlength=L))[:-1]
        cols = [np.split(np.concatenate([h_[j] for h_ in hist])[order], cuts) for j in (1, 2, 3)]
        for i in range(L):
            r_, z_, p_ = cols[0][i].copy(), cols[1][i].copy(), cols[2][i].copy()
            if ok[i]:
                # replace the overshooting last sample by the refined rim state
                r_[-1], z_[-1], p_[-1] = yr[1, i], yr[2, i], yr[0, i]
                z_ = z_ - yr[2, i]
            prof.append((r_, z_, p_))
    if not full:
        maxpsi = pen = None
    return BatchShot(u, k, f, ok, psi_rim, np.where(ok, h0, np.nan), E, maxpsi, pen, H, step, prof)


@dataclass
class SegmentShot:
    """End states of lanes integrated over a fixed number of steps (:func:`shoot_segments`)."""

    y: np.ndarray  # (6, L) state after n_steps (z and the energy counted from the segment start)
    max_abs_psi: np.ndarray
    max_rho: np.ndarray  # largest ρ at the steps before the last one
    min_rho: np.ndarray
    tip_penetration: np.ndarray  # max over the steps of z − ½(ρ² − c²) with z from the segment start
    finite: np.ndarray  # every step finite, |ψ| < 3π/2 and ρ > 0
    n_steps: int


def shoot_segments(y0, F, h, n_steps, sigma, c2=None, skip=None, beta=3.0):
    """Integrate lanes from the states ``y0`` (6, L) with per-lane step length ``h`` (t units, the
    variable of :func:`shoot_batch`) for ``n_steps`` classical RK4 steps, with no rim event: the pieces of
    multiple shooting, every lane advanced together.  ``c2`` (per lane): the squared contact radius of
    the tip surface z − ½(ρ² − c²) whose largest value is tracked (from the step after ``skip`` per lane,
    default 0); lanes whose state leaves the physical range are flagged in ``finite`` and carry NaNs."""
    y = np.array(y0, float, copy=True)
    L = y.shape[1]
    F = np.broadcast_to(np.asarray(F, float), (L,))
    h = np.broadcast_to(np.asarray(h, float), (L,))
    ell = step_scale(sigma)
    c2 = np.zeros(L) if c2 is None else np.broadcast_to(np.asarray(c2, float), (L,))
    skip = np.zeros(L, int) if skip is None else np.broadcast_to(np.asarray(skip, int), (L,))
    maxpsi = np.abs(y[0])
    maxrho = y[1].copy()
    minrho = y[1].copy()
    pen = np.full(L, -np.inf)
    with np.errstate(all="ignore"):
        for step in range(1, n_steps + 1):
            if step > 1:
                np.maximum(maxrho, y[1], out=maxrho)
            y = _rk4(y, h, F, sigma, beta, ell)
            np.maximum(maxpsi, np.abs(y[0]), out=maxpsi)
            np.minimum(minrho, y[1], out=minrho)
            pen = np.where(step > skip, np.maximum(pen, y[2] - 0.5 * (y[1] ** 2 - c2)), pen)
    finite = np.isfinite(y).all(axis=0) & np.isfinite(maxpsi) & (maxpsi < 1.5 * math.pi) & (minrho > 0)
    y[:, ~finite] = np.nan
    return SegmentShot(y, maxpsi, maxrho, minrho, pen, finite, int(n_steps))
