"""Test helper: simulated raw file -> pipeline -> FitData."""

from pipeline.fitting.data import fit_data_from_processed
from pipeline.simulate import SimulationParameters, process_simulated, write_simulated


def simulate_data(folder, name, **params):
    """Write a simulated raw file, read and process it with the pipeline; return (FitData, sidecar, processed)."""
    p = SimulationParameters(**params)
    csv, _ = write_simulated(folder / f"{name}.csv", p)
    pc, side = process_simulated(csv)
    return fit_data_from_processed(pc), side, pc
