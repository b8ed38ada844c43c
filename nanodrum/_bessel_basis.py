"""Well-conditioned basis functions for the linear (Monge-gauge) membrane.

Scope: the axisymmetric solutions of  ∇²(∇² − λ⁻²) h = 0  on c ≤ ρ ≤ R_pore,
written in the reduced radius ``r = ρ / R_pore`` and ``xp = R_pore / λ``:

    h = h1 + h2 ln r + a3 B3(r) + a4 B4(r).

The textbook basis {1, ln, I0(ρ/λ), K0(ρ/λ)} is useless numerically at both ends
of the physical range: for ``xp`` ≫ 1 the Bessel functions over/underflow like
exp(±ρ/λ); for ``xp`` ≪ 1 (and for σ = 0) I0 and K0 degenerate into the constant
and the logarithm.  Here the basis is chosen per regime so that each function is
O(1) on the interval and the four stay linearly independent:

* ``xp ≤ 2`` (bending-dominated, includes σ = 0): power series
  B3 = Σ Q^{k-1} r^{2k}/(k!)²  → r²,
  B4 = Σ Q^{k-1} r^{2k}(H_k − 1 − ln r)/(k!)²  → −r² ln r,   Q = xp²/4,
  which are (I0 − 1) and a combination of K0, ln, 1 and I0 divided by Q, i.e.
  the biharmonic basis r², r² ln r at σ = 0 exactly.
* ``xp > 2``: B3 = I0(x)/I0(xp) (exponentially scaled, ≤ 1); B4 = K0(x) + ln x
  when the contact point lies within ~2λ of the axis (x_c ≤ 2: the logarithmic
  singularity of K0 is cancelled, so the basis stays regular for exponentially
  small contact radii), otherwise B4 = K0(x)/K0(x_c).

Every function is evaluated together with its radial derivatives in ``r``:
value ``v``, ``d1`` = f', ``d1r`` = f'/r, ``d2`` = f'', ``lap`` = ∇²f and
``lap1`` = (∇²f)'.  Points may be given by ``log_r`` (= ln r) so that contact
radii far below the smallest double (c = e^{-10⁶}) are handled exactly.
"""

from __future__ import annotations

import numpy as np
from scipy import special

__all__ = ["Basis", "make_basis"]

_NTERMS = 16
_K = np.arange(1, _NTERMS + 1, dtype=float)
_INV_FACT2 = 1.0 / special.factorial(_K) ** 2
_HARM = np.cumsum(1.0 / _K)
_EULER = np.euler_gamma
_SMALL = 2.0  # series / scipy switch in x


class Basis:
    """Four basis functions (indices 0..3 = 1, ln r, B3, B4) for one (xp, x_c)."""

    def __init__(self, xp: float, log_rc):
        """``log_rc``: one contact point, or an array of them evaluated elementwise (one contact point
        per evaluated point; all on the same side of x_c = 2, so that one K-basis serves them)."""
        self.xp = float(xp)
        self.log_rc = np.asarray(log_rc, dtype=float) if np.ndim(log_rc) else float(log_rc)
        if self.xp <= _SMALL:
            self.kind = "series"
            self.Q = self.xp**2 / 4.0
        else:
            self.kind = "bessel"
            xc = self.xp * np.exp(self.log_rc)
            small = np.asarray(xc <= _SMALL)
            if small.any() and not small.all():
                raise ValueError("Basis: contact points on both sides of x_c = 2; split them (one K-basis each)")
            self.k_kind = "log-regular" if small.all() else "scaled"
            self.xc = xc
            if self.k_kind == "scaled":
                self._k0c = special.kve(0, xc)  # K0(xc) e^{xc}
            self._i0p = special.ive(0, self.xp)  # I0(xp) e^{-xp}

    # ---------------------------------------------------------------- helpers
    def eval(self, log_r):
        """Return dict of arrays with shape (..., 4) for the four basis functions."""
        log_r = np.asarray(log_r, dtype=float)
        out = {k: np.zeros(log_r.shape + (4,)) for k in ("v", "d1", "d1r", "d2", "lap", "lap1")}
        # constant
        out["v"][..., 0] = 1.0
        # ln r
        r = np.exp(log_r)
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            inv_r = np.exp(-log_r)
            inv_r2 = np.exp(-2.0 * log_r)
        out["v"][..., 1] = log_r
        out["d1"][..., 1] = inv_r
        out["d1r"][..., 1] = inv_r2
        out["d2"][..., 1] = -inv_r2
        if self.kind == "series":
            self._series(log_r, out)
        else:
            self._bessel(log_r, r, out)
        return out

    def _series(self, log_r, out):
        Q = self.Q
        ck = _INV_FACT2 * Q ** (_K - 1.0)  # (n,)
        m = 2.0 * _K
        L = log_r[..., None]
        rm = np.exp(m * L)  # r^m
        rm2 = np.exp((m - 2.0) * L)  # r^(m-2): exactly 1 for k = 1
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            rm3 = np.exp((m - 3.0) * L)  # r^(m-3): only used at the rim (r = 1)
            rm3 = np.where(np.isfinite(rm3), rm3, 0.0)
        # B3 = sum ck r^m
        out["v"][..., 2] = np.sum(ck * rm, -1)
        out["d1"][..., 2] = np.sum(ck * m * rm2, -1) * np.exp(log_r)
        out["d1r"][..., 2] = np.sum(ck * m * rm2, -1)
        out["d2"][..., 2] = np.sum(ck * m * (m - 1) * rm2, -1)
        out["lap"][..., 2] = np.sum(ck * m * m * rm2, -1)
        out["lap1"][..., 2] = np.sum(np.where(m > 2, ck * m * m * (m - 2) * rm3, 0.0), -1)
        # B4 = sum ck r^m (H_k - 1) - sum ck r^m ln r
        a = ck * (_HARM - 1.0)
        # polynomial part
        v = np.sum(a * rm, -1)
        d1r = np.sum(a * m * rm2, -1)
        d2 = np.sum(a * m * (m - 1) * rm2, -1)
        lap = np.sum(a * m * m * rm2, -1)
        lap1 = np.sum(np.where(m > 2, a * m * m * (m - 2) * rm3, 0.0), -1)
        # log part g = r^m ln r (subtracted)
        v -= np.sum(ck * rm * L, -1)
        d1r -= np.sum(ck * rm2 * (m * L + 1.0), -1)
        d2 -= np.sum(ck * rm2 * (m * (m - 1) * L + 2 * m - 1), -1)
        lap -= np.sum(ck * rm2 * (m * m * L + 2 * m), -1)
        lap1 -= np.sum(ck * rm3 * ((m - 2) * (m * m * L + 2 * m) + m * m), -1)
        out["v"][..., 3] = v
        out["d1r"][..., 3] = d1r
        out["d1"][..., 3] = d1r * np.exp(log_r)
        out["d2"][..., 3] = d2
        out["lap"][..., 3] = lap
        out["lap1"][..., 3] = lap1

    def _bessel(self, log_r, r, out):
        xp = self.xp
        x = xp * r
        # B3 = I0(x)/I0(xp)
        scale = np.exp(x - xp) / self._i0p
        i0 = special.ive(0, x) * scale
        i1 = special.ive(1, x) * scale
        with np.errstate(invalid="ignore", divide="ignore"):
            i1_over_x = np.where(x > 1e-150, i1 / np.where(x > 1e-150, x, 1.0), 0.5 * scale * np.exp(-x))
        out["v"][..., 2] = i0
        out["d1"][..., 2] = xp * i1
        out["d1r"][..., 2] = xp**2 * i1_over_x
        out["d2"][..., 2] = xp**2 * (i0 - i1_over_x)
        out["lap"][..., 2] = xp**2 * i0
        out["lap1"][..., 2] = xp**3 * i1
        if self.k_kind == "scaled":
            s = np.exp(-(x - self.xc)) / self._k0c
            k0 = special.kve(0, x) * s
            k1 = special.kve(1, x) * s
            out["v"][..., 3] = k0
            out["d1"][..., 3] = -xp * k1
            out["d1r"][..., 3] = -xp**2 * k1 / x
            out["d2"][..., 3] = xp**2 * (k0 + k1 / x)
            out["lap"][..., 3] = xp**2 * k0
            out["lap1"][..., 3] = -xp**3 * k1
        else:
            g, gpx, k0, k1 = _k0_plus_log(x, log_r + np.log(xp))
            out["v"][..., 3] = g
            out["d1r"][..., 3] = xp**2 * gpx
            out["d1"][..., 3] = xp * x * gpx
            out["d2"][..., 3] = xp**2 * (k0 - gpx)
            out["lap"][..., 3] = xp**2 * k0
            out["lap1"][..., 3] = -xp**3 * k1


def _k0_plus_log(x, log_x):
    """g = K0(x) + ln x, g'(x)/x, K0(x), K1(x); series for x ≤ 2 (regular at x → 0).

    K1 is only needed at the rim (x = xp > 2); for small x it is returned as
    1/x-limited value computed from scipy (inf at x = 0), never used there.
    """
    x = np.asarray(x, dtype=float)
    log_x = np.asarray(log_x, dtype=float)
    small = x <= _SMALL
    g = np.empty_like(x)
    gpx = np.empty_like(x)
    k0 = np.empty_like(x)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        k1 = special.k1(x)
    if np.any(small):
        L = log_x[small]
        log_q = 2.0 * L[..., None] - np.log(4.0)  # ln (x/2)^2
        kk = _K
        qk = np.exp(kk * log_q)
        qk1 = np.exp((kk - 1.0) * log_q)  # q^(k-1), exactly 1 for k = 1
        ell = (L - np.log(2.0) + _EULER)
        S1 = np.sum(qk * _INV_FACT2, -1)
        S2 = np.sum(qk * _INV_FACT2 * _HARM, -1)
        S1_x2 = 0.25 * np.sum(qk1 * _INV_FACT2, -1)          # S1/x²
        S1p_x = 0.5 * np.sum(kk * qk1 * _INV_FACT2, -1)       # S1'/x
        S2p_x = 0.5 * np.sum(kk * _HARM * qk1 * _INV_FACT2, -1)  # S2'/x
        gs = np.log(2.0) - _EULER - ell * S1 + S2
        g[small] = gs
        gpx[small] = -S1_x2 - ell * S1p_x + S2p_x
        k0[small] = gs - L
    big = ~small
    if np.any(big):
        xb = x[big]
        k0b = special.k0(xb)
        k1b = special.k1(xb)
        g[big] = k0b + log_x[big]
        gpx[big] = (1.0 / xb - k1b) / xb
        k0[big] = k0b
    return g, gpx, k0, k1


def make_basis(xp: float, log_rc: float) -> Basis:
    return Basis(xp, log_rc)
