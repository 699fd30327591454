"""Simulate a grid run's patterns from a characterisation run.

The characterisation's spectra (each channel alone at its levels, plus the
dark) become a :class:`sim.instruments.channel_model.ChannelModel`: repeats of a pattern are
averaged, spectra are resampled onto the canonical grid, levels that were not
measured are interpolated. Every pattern of the grid run then gets its
simulated absolute XYZ (lx, for irradiance spectra), stored in
``simulated_xyz``.
"""

from __future__ import annotations

import numpy as np

from rig.errors import InputError, StoreError
from rig.store.readers import meter_frame
from rig.store.schema import LEVEL_COLUMNS
from rig.store.store import Store
from sim.colour.grid import resample_spectra
from sim.instruments.channel_model import CHANNELS, ChannelModel


def channel_model_from_run(store: Store, char_run_id: int) -> ChannelModel:
    try:
        levels, wavelength_nm, values = store.spectra_array(char_run_id,
                                                            kinds=("pattern", "dark"))
    except StoreError as error:
        raise InputError(f"run {char_run_id} is no characterisation: {error}") from None
    values = resample_spectra(wavelength_nm, values).values
    on = levels > 0
    if np.any(on.sum(axis=1) > 1):
        row = int(np.flatnonzero(on.sum(axis=1) > 1)[0])
        raise InputError(f"run {char_run_id}: spectrum of levels {tuple(levels[row])} has more "
                         "than one channel on; a characterisation measures each channel alone")
    dark_rows = ~on.any(axis=1)
    dark = values[dark_rows].mean(axis=0) if dark_rows.any() else None
    measurements = {}
    for c, name in enumerate(CHANNELS):
        rows = on[:, c]
        if not rows.any():
            raise InputError(f"run {char_run_id}: channel {name} was never measured alone")
        unique, inverse = np.unique(levels[rows, c], return_inverse=True)
        mean = np.zeros((unique.size, values.shape[1]))
        np.add.at(mean, inverse, values[rows])
        mean /= np.bincount(inverse)[:, np.newaxis]
        measurements[name] = (unique, mean)
    return ChannelModel.from_measurements(measurements, dark)


def simulate_run(store: Store, grid_run_id: int, char_run_id: int) -> int:
    """Store the simulated XYZ of every meter reading's pattern; return how many."""
    readings = meter_frame(store, grid_run_id)
    if readings.empty:
        raise InputError(f"run {grid_run_id}: no meter readings to simulate")
    steps = readings.drop_duplicates("step_index")
    model = channel_model_from_run(store, char_run_id)
    levels = steps[list(LEVEL_COLUMNS)].to_numpy()
    return store.store_simulated(grid_run_id, char_run_id, steps["step_index"].to_numpy(),
                                 model.pattern_XYZ(levels))
