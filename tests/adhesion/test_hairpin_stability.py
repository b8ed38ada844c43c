"""Stability labels on the arms of the followed hairpins (nanodrum.stability.classify on the branches of
tests/adhesion/test_hairpins.py), checked against the energy itself and against the traced curve.

Force ensemble, one degree of freedom u = ln c (the constrained family: k free, fixed by psi_rim(u, k, f) = 0):
E^F(u; f) is stationary at a regular solution; it is a local minimum iff E^F_uu > 0.  Along the branch
E^F_uu du/df + E^F_uf = 0, so the label can change only where df/du = 0 (an f-fold) or where E^F_uf is singular
(dpsi_rim/dk = 0: a crossing of the cusp branch); and dh0/df = (E^F_uf)^2 / E^F_uu + dh0/df|_u, so a minimum has
dh0/df > 0 along the branch (a maximum may have either sign: it changes at h0-folds).  Checked here:
  1. sign of E^F_uu from energies of the constrained family at u0 +- 1e-4 (second difference; an energy
     computation, not the index S_F of classify) = the label stable_force;
  2. between consecutive f-folds and cusp crossings the label is constant;
  3. stable_force => dh0/df > 0 from the traced points (centred differences along the branch), and the sign of
     classify's K = df/dh0 (from partial derivatives) = the sign of the traced chords.
Measured: every resolved point of both hairpin branches is a force maximum (E^F_uu ~ -93 at sigma = 4, ~ -37..-49
at sigma = 1; the stable sliver next to the sigma = 1 fold at f = -0.0996 is not resolved by the family), so 1
compares maxima there and 3's first part is empty; the origin branch of sigma = 1, w = 2 is added for minima.
"""
import numpy as np
import pytest

from nanodrum.batchshoot import shoot_batch
from nanodrum.branches import trace_branches, probe
from nanodrum.constrained import family_energy
from nanodrum.stability import classify

CASES = {
    # the sigma = 4, w = 25 hairpin at f = -4.0044 (both arms leave the window at f_min)
    "s4w25": ((4.0, 25.0, 3.0), [[0.417381, -4.083734]], (-5.0, -3.0)),
    # the sigma = 1, w = 10 turn missed by the tangent test, followed to the axis
    "s1w10": ((1.0, 10.0, 3.0), [[0.304411, 0.676708]], (-0.5, 2.0)),
    # no hairpin: the origin branch of sigma = 1, w = 2 (stable and unstable pieces; the hairpin arms above are
    # all maxima, so this case is where a minimum's label and dh0/df > 0 are checked)
    "s1w2": ((1.0, 2.0, 3.0), None, (None, None)),
}


@pytest.fixture(scope="module", params=sorted(CASES))
def arm(request):
    case, seed, (f_min, f_max) = CASES[request.param]
    bs = classify(trace_branches(*case, seeds=seed, f_min=f_min, f_max=f_max))
    assert bs.success and bs.complete
    if seed is None:
        return request.param, case, [b for b in bs.branches if b.connects_to_origin][0]
    assert len(bs.branches) == 1
    return request.param, case, bs.branches[0]


def _second_variation(case, b, du=1e-4):
    """E^F_uu at every point by the second difference of the constrained family's energy at fixed f (k at
    u0 +- du by Newton on psi_rim = 0 from the tangent guess), and the largest |psi_rim| of the three profiles."""
    sigma, w, pore = case
    n = b.u.size
    p = probe(sigma, w, pore, b.u, b.k, b.f)
    dkdu = -p["G_u"] / p["G_k"]
    U = np.concatenate([b.u - du, b.u, b.u + du])
    F = np.tile(b.f, 3)
    K = np.concatenate([b.k - dkdu * du, b.k, b.k + dkdu * du])
    for _ in range(30):
        g = shoot_batch(np.r_[U, U], np.r_[K, K + 1e-9], np.r_[F, F], sigma, pore).psi_rim
        d = (g[3 * n:] - g[:3 * n]) / 1e-9
        K = K - g[:3 * n] / d
    E, _, res = family_energy(sigma, w, pore, U, K, F)
    E = E.reshape(3, n)
    res = np.abs(res).reshape(3, n).max(axis=0)
    return (E[0] - 2 * E[1] + E[2]) / du ** 2, res, p


def _events(b, p):
    """Fractional point indices of the f-folds and of the cusp crossings (sign changes of dpsi_rim/dk)."""
    ev = [fo.index for fo in b.folds if fo.kind == "f"]
    gk = p["G_k"]
    ev += [i + 0.5 for i in range(gk.size - 1) if np.isfinite(gk[i]) and np.isfinite(gk[i + 1]) and gk[i] * gk[i + 1] < 0]
    return sorted(ev)


def test_force_label_is_the_sign_of_the_energy_second_variation(arm):
    name, case, b = arm
    E2, res, _ = _second_variation(case, b)
    st = b.labels["stable_force"]
    # where the constrained family is resolved (Newton in k converged: near the apex of the turn dpsi_rim/dk
    # is small and the family's ribbon in (u, k) narrower than the difference step) and the sign is clear (the
    # second difference of energies good to ~1e-12 has noise ~1e-4; near the origin E_uu ~ c^2 is below it)
    ok = (res < 1e-10) & np.isfinite(E2) & (np.abs(E2) > 1e-3)
    if name != "s1w2":  # points on both arms of the followed turn are checked
        j = int(np.argmax(b.f)) if name == "s4w25" else int(round([fo.index for fo in b.folds if fo.kind == "f"][0]))
        assert ok[:j].sum() >= 20 and ok[j:].sum() >= 20, (ok[:j].sum(), ok[j:].sum())
    assert np.array_equal(st[ok], E2[ok] > 0)
    if name == "s1w2":
        assert st[ok].sum() >= 10 and (~st[ok]).sum() >= 5  # minima and maxima (between the two f-folds) checked


def test_force_label_changes_only_at_folds_and_cusp_crossings(arm):
    _, case, b = arm
    p = probe(*case, b.u, b.k, b.f)
    st = b.labels["stable_force"]
    ev = _events(b, p)
    idx = np.arange(b.u.size)
    near = np.zeros(b.u.size, bool)
    for x in ev:
        near |= np.abs(idx - x) <= 1.5
    piece = np.searchsorted(np.asarray(ev), idx)  # piece number between consecutive events
    for q in np.unique(piece):
        sel = (piece == q) & ~near & np.isfinite(b.labels["S_F"])
        if sel.any():
            assert st[sel].all() or not st[sel].any(), f"label changes inside piece {q}"


def test_stable_points_have_positive_dh0_df_along_the_traced_branch(arm):
    name, case, b = arm
    st = b.labels["stable_force"]
    folds = [fo.index for fo in b.folds]
    idx = np.arange(1, b.u.size - 1)
    far = np.ones(idx.size, bool)
    for x in folds:
        far &= np.abs(idx - x) > 2.0
    dh = b.h0[idx + 1] - b.h0[idx - 1]
    df = b.f[idx + 1] - b.f[idx - 1]
    sel = st[idx] & far
    assert np.all(dh[sel] * df[sel] > 0)
    if name == "s1w2":
        assert sel.sum() >= 10
    # and the probe's K = df/dh0 has the sign of the traced chords wherever both are clear
    K = b.labels["K"][idx]
    clear = far & np.isfinite(K) & (np.abs(dh) > 1e-9) & (np.abs(df) > 1e-9)
    assert clear.sum() > 50
    assert np.all(np.sign(K[clear]) == np.sign(dh[clear] * df[clear]))
