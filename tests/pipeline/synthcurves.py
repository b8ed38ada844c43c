"""Synthetic force-distance curves with known answers (test helper, SI units).

Approach: piezo height from ``h_far`` down to 0; force 0 above the contact
height ``h_c`` and ``slope * (h_c - h)`` below (linear membrane-like contact),
or ``hertz * (h_c - h)**1.5`` when ``hertz`` is given.  Retraction: back up;
the force follows the contact line into adhesion down to ``-peak1_N`` at
``h1 = h_c + peak1_N/slope``, snaps to a tether plateau ``-tether_N`` until
``h2``, then snaps back to 0.  A raw line ``offset + tilt*h`` (N) and Gaussian
noise are added; the raw signal is a photodiode voltage.
"""

from __future__ import annotations

import numpy as np

from pipeline.curve import Curve, CurveMetadata

K = 0.05          # N/m
SENS = 50e-9      # m/V


def make_curve(n=1000, h_far=1.0e-6, h_c=0.3e-6, slope=0.02, hertz=None, noise=5e-12,
               offset=3e-10, tilt=-2e-4, peak1_N=3e-10, tether_N=1e-10, h2=0.6e-6,
               snap_on_N=0.0, contact=True, seed=0, single_segment=False, k=K, sens=SENS):
    rng = np.random.default_rng(seed)
    ha = np.linspace(h_far, 0.0, n)
    hr = np.linspace(0.0, h_far, n)

    def contact_force(h):
        d = np.clip(h_c - h, 0, None)
        return hertz * d**1.5 if hertz is not None else slope * d

    fa = contact_force(ha) if contact else np.zeros(n)
    if snap_on_N and contact:
        # short attractive dip just before contact (jump to contact)
        dip = (ha > h_c) & (ha < h_c + 10e-9)
        fa = np.where(dip, -snap_on_N, fa)
    if contact:
        fr = slope * (h_c - hr)
        h1 = h_c + peak1_N / slope if peak1_N else h_c
        fr = np.where(hr > h1, 0.0, fr)
        if peak1_N and tether_N:
            fr = np.where((hr > h1) & (hr <= h2), -tether_N, fr)
        if hertz is not None:
            fr = np.where(hr < h_c, contact_force(hr), np.where(hr > h1, fr, 0.0))
    else:
        fr = np.zeros(n)
    h = np.concatenate([ha, hr])
    f = np.concatenate([fa, fr])
    f_noisy = f + offset + tilt * h + rng.normal(0, noise, h.size)
    seg = np.zeros(h.size, dtype=int) if single_segment else np.repeat([0, 1], n)
    raw = {"height_m": h, "deflection_V": f_noisy / (k * sens), "segment_file": seg,
           "time_s": np.arange(h.size) * 1e-3}
    md = CurveMetadata(source_path="synthetic", spring_constant_N_per_m=k, sensitivity_m_per_V=sens,
                       format="synthetic")
    truth = {"h_c": h_c, "force_N": f, "noise": noise, "h1": h_c + peak1_N / slope, "h2": h2,
             "peak1_N": peak1_N, "tether_N": tether_N}
    return Curve(raw=raw, metadata=md), truth
