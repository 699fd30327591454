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
    """The channel model of a characterisation run of one luminaire."""
    levels, values = _char_spectra(store, char_run_id)
    return _model_from(levels, values, f"run {char_run_id}")


def luminaire_channel_models(store: Store, char_run_id: int) -> dict[str, ChannelModel] | None:
    """Each luminaire's channel model from a characterisation run on a rig of several
    (each luminaire's channels measured alone, the dark with every light off); None for a
    run of one luminaire. A luminaire with a channel outside R, G, B, Y is left out."""
    from rig.campaign.luminaires import active_column
    from rig.store.settings import decode_setting

    levels, values = _char_spectra(store, char_run_id)
    _, rows = store.rows("SELECT setting FROM spectra WHERE run_id = ? AND kind IN "
                         "('pattern', 'dark') ORDER BY step_index, repeat", (char_run_id,))
    settings = [decode_setting(r[0]) for r in rows]
    if all(s is None for s in settings):
        return None
    lit = [active_column(s) for s in settings]
    names = [n for n in settings[0] if all(c in CHANNELS for c in settings[0][n])]
    models = {}
    for name in names:
        mine = np.array([a is None or a[0] == name for a in lit])
        models[name] = _model_from(levels[mine], values[mine],
                                   f"run {char_run_id} luminaire {name}")
    return models


def _char_spectra(store: Store, char_run_id: int) -> tuple[np.ndarray, np.ndarray]:
    refuse_saturated(store, char_run_id)
    try:
        levels, wavelength_nm, values = store.spectra_array(char_run_id,
                                                            kinds=("pattern", "dark"))
    except StoreError as error:
        raise InputError(f"run {char_run_id} is no characterisation: {error}") from None
    return levels, resample_spectra(wavelength_nm, values).values


def refuse_saturated(store: Store, char_run_id: int) -> None:
    """An InputError (exit 2) naming the channels and levels where the characterisation
    saturated the spectroradiometer. The rule is to refuse, not to leave them out: the
    saturated steps are a channel's highest levels, and a model without them would put
    the luminaire's top below what it gives (``rig tune`` then calls its own light
    beyond it)."""
    from rig.analysis.saturation import WHAT_TO_DO, saturated_channels, saturation_summary

    channels = saturated_channels(store, char_run_id)
    if channels:
        raise InputError(f"run {char_run_id}: the characterisation saturated the "
                         f"spectroradiometer: {saturation_summary(channels)}; the channel "
                         f"model refuses saturated spectra: {WHAT_TO_DO}")


def _model_from(levels: np.ndarray, values: np.ndarray, what: str) -> ChannelModel:
    on = levels > 0
    if np.any(on.sum(axis=1) > 1):
        row = int(np.flatnonzero(on.sum(axis=1) > 1)[0])
        raise InputError(f"{what}: spectrum of levels {tuple(levels[row])} has more "
                         "than one channel on; a characterisation measures each channel alone")
    dark_rows = ~on.any(axis=1)
    dark = values[dark_rows].mean(axis=0) if dark_rows.any() else None
    measurements = {}
    for c, name in enumerate(CHANNELS):
        rows = on[:, c]
        if not rows.any():
            raise InputError(f"{what}: channel {name} was never measured alone")
        unique, inverse = np.unique(levels[rows, c], return_inverse=True)
        mean = np.zeros((unique.size, values.shape[1]))
        np.add.at(mean, inverse, values[rows])
        mean /= np.bincount(inverse)[:, np.newaxis]
        measurements[name] = (unique, mean)
    return ChannelModel.from_measurements(measurements, dark)


def simulate_run(store: Store, grid_run_id: int, char_run_id: int) -> int:
    """Store the simulated XYZ of every meter reading's pattern; return how many."""
    refuse_saturated(store, char_run_id)  # the characterisation's fault first: it says most
    readings = meter_frame(store, grid_run_id)
    if readings.empty:
        raise InputError(f"run {grid_run_id}: no meter readings to simulate")
    steps = readings.drop_duplicates("step_index")
    model = channel_model_from_run(store, char_run_id)
    levels = steps[list(LEVEL_COLUMNS)].to_numpy()
    return store.store_simulated(grid_run_id, char_run_id, steps["step_index"].to_numpy(),
                                 model.pattern_XYZ(levels))
