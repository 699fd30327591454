"""A grid run's meter readings against their simulation: ΔE per reading and the classes."""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from rig.errors import InputError
from rig.store.readers import meter_frame, simulated_frame
from rig.store.store import Store
from sim.colour.comparison import Comparison, compare_XYZ


@dataclass(frozen=True)
class RunComparison:
    """Measured (meter) against simulated colour of a grid run's patterns."""

    patterns: pd.DataFrame
    """One row per compared reading: step_index, repeat, levels, measured and simulated XYZ."""
    comparison: Comparison
    excluded: dict[str, int]
    """Readings left out, by reason."""


def compare_run(store: Store, grid_run_id: int, char_run_id: int, white="D65",
                Y_n: float | None = None) -> RunComparison:
    readings = meter_frame(store, grid_run_id)
    simulated = simulated_frame(store, grid_run_id, char_run_id)
    if simulated.empty:
        raise InputError(f"run {grid_run_id}: not simulated from run {char_run_id} yet; run "
                         f"rig simulate --run {grid_run_id} --characterization {char_run_id}")
    merged = readings.merge(simulated[["step_index", "X", "Y", "Z"]], on="step_index",
                            suffixes=("", "_sim"))
    excluded = {"reference readings": int((merged["kind"] == "reference").sum())}
    merged = merged[merged["kind"] == "pattern"]
    no_reading = merged[["X", "Y", "Z"]].isna().any(axis=1) | ~(merged["Y"] > 0)
    excluded["no usable reading (error or Y <= 0)"] = int(no_reading.sum())
    merged = merged[~no_reading].reset_index(drop=True)
    if merged.empty:
        raise InputError(f"run {grid_run_id}: no pattern readings to compare")
    comparison = compare_XYZ(merged[["X_sim", "Y_sim", "Z_sim"]].to_numpy(),
                             merged[["X", "Y", "Z"]].to_numpy(), white=white, Y_n=Y_n,
                             names=[f"step {i}" for i in merged["step_index"]])
    return RunComparison(merged, comparison, excluded)
