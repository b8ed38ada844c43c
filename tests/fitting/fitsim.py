"""Test helper: simulated raw file -> pipeline -> FitData."""

from pipeline.fitting.data import fit_data_from_processed
from pipeline.simulate import SimulationParameters, process_simulated, write_simulated


def simulate_data(folder, name, **params):
    """Write a simulated raw file, read and process it with the pipeline; return (FitData, sidecar, processed)."""
    p = SimulationParameters(**params)
    csv, _ = write_simulated(folder / f"{name}.csv", p)
    pc, side = process_simulated(csv)
    return fit_data_from_processed(pc), side, pc


def oracle_fit_data(pre_contact_m=None, **params):
    """FitData straight from the simulator (no file, no pipeline): the noisy deflection with the true
    contact height, the true baseline and the true noise — isolates the fitter from the pipeline's estimates."""
    import numpy as np
    from pipeline.fitting.data import FitData
    from pipeline.simulate import simulate_curve

    p = SimulationParameters(**params)
    sim = simulate_curve(p)
    app = sim["segment"] == "approach"
    h = sim["height_m"][app]
    d = (sim["deflection_V"][app] - p.baseline_offset_V - p.baseline_tilt_V_per_m * h) * p.sensitivity_m_per_V
    push = p.contact_height_m - h
    x = push - d
    limit = 0.9 * p.pore_radius_m**2 / (2 * p.tip_radius_m)
    pre = pre_contact_m if pre_contact_m is not None else float(np.max(x))
    sel = (x > -pre) & (x <= limit)
    k = p.spring_constant_N_per_m
    return FitData(f"oracle{p.seed}", x[sel], k * d[sel], sim["truth"]["force_noise_N"], k, p.tip_radius_m,
                   p.pore_radius_m, info={"pre_contact_m": pre}, push_m=push[sel])
