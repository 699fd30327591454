"""The luminaire channel model: a characterisation table and the patterns it predicts.

A characterisation measures each channel alone at some levels (ideally all
1..max), plus the dark (every channel at 0). The table holds, for every
channel and every level 0..max, the spectrum with that channel alone at that
level. Its conventions:

- level 0 of every channel is the measured dark, or zero where no dark was
  measured;
- an unmeasured level between two measured ones is interpolated linearly in
  level between its neighbours (spectrum by spectrum, wavelength by
  wavelength); below the lowest measured level the lower neighbour is level 0.
  Levels above a channel's highest measured level are refused, since there is
  no neighbour to interpolate to;
- a pattern's spectrum is the dark plus each channel's contribution above the
  dark: ``S(L) = D + sum_c (S_c(L_c) - D)``. Each single-channel measurement
  holds the dark once; summing them raw would count it once per channel.

Colour is linear in the spectrum, so :meth:`ChannelModel.pattern_XYZ` sums
per-level XYZ tables and never forms a pattern's spectrum;
:meth:`ChannelModel.pattern_spectra` forms them for the renderer and the
instrument models.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from sim.colour.datasets import K_M_LM_PER_W, cmfs_on
from sim.colour.grid import CANONICAL_GRID, SpectralGrid
from sim.colour.tristimulus import check_spectra
from sim.errors import SpectrumError
from sim.instruments.channels import CHANNELS  # noqa: F401 (re-exported: the table axes)


def interpolate_levels(levels, spectra, max_level: int, dark: np.ndarray) -> np.ndarray:
    """(max_level + 1, W) table from spectra measured at ``levels`` (linear in level)."""
    levels = np.asarray(levels)
    order = np.argsort(levels)
    levels, spectra = levels[order], np.asarray(spectra, dtype=np.float64)[order]
    known_levels = np.concatenate([[0], levels[levels > 0]])
    known = np.concatenate([dark[np.newaxis, :], spectra[levels > 0]])
    wanted = np.arange(int(levels.max()) + 1)
    upper = np.searchsorted(known_levels, wanted, side="left")
    upper = np.clip(upper, 1, known_levels.size - 1)
    lower = upper - 1
    span = known_levels[upper] - known_levels[lower]
    t = ((wanted - known_levels[lower]) / span)[:, np.newaxis]
    table = (1.0 - t) * known[lower] + t * known[upper]
    if table.shape[0] < max_level + 1:  # levels above the last measured one: unusable
        table = np.concatenate([table, np.full((max_level + 1 - table.shape[0], table.shape[1]),
                                               np.nan)])
    return table


class ChannelModel:
    """Spectra and colour of every pattern a multi-channel luminaire can show.

    Parameters
    ----------
    table : (C, max_level + 1, W) spectrum of each channel alone at each level,
        with level 0 the dark; NaN rows above a channel's highest measured level.
    channels : C channel names.
    grid : the spectral grid of the table.
    dtype : precision of the XYZ tables; ``np.float32`` is the fast path whose
        error ``rig bench colour`` measures.
    """

    def __init__(self, table: np.ndarray, channels=CHANNELS, grid: SpectralGrid = CANONICAL_GRID,
                 dtype=np.float64):
        self.table = np.asarray(table, dtype=np.float64)
        self.channels = tuple(channels)
        self.grid = grid
        if self.table.ndim != 3 or self.table.shape[0] != len(self.channels):
            raise SpectrumError(
                f"table of shape {self.table.shape}: expected ({len(self.channels)}, levels, "
                f"{grid.size})"
            )
        self.dark = self.table[0, 0]
        self.max_level = self.table.shape[1] - 1
        # XYZ is linear in the spectrum: one product gives every level's XYZ, and a
        # row holding NaN (a level above the last measured one) shows as non-finite XYZ.
        flat = self.table.reshape(-1, grid.size).astype(dtype, copy=False)
        XYZ = (flat @ cmfs_on(grid).astype(dtype)).reshape(len(self.channels), -1, 3)
        XYZ *= dtype(K_M_LM_PER_W * grid.step_nm)
        usable = np.isfinite(XYZ).all(axis=2)
        if not usable[:, 0].all():
            raise SpectrumError("table: level 0 (the dark) must be finite for every channel")
        self.highest_level = np.argmin(np.c_[usable, np.zeros(len(usable), bool)], axis=1) - 1
        self.dark_XYZ = XYZ[0, 0].astype(np.float64)
        self._net_XYZ = np.where(usable[..., np.newaxis], XYZ - XYZ[0, 0], 0.0).astype(dtype)

    @classmethod
    def from_measurements(
        cls,
        measurements: Mapping[str, tuple],
        dark=None,
        max_level: int = 1000,
        grid: SpectralGrid = CANONICAL_GRID,
    ) -> ChannelModel:
        """Build the table from ``{channel: (levels (n,), spectra (n, W))}`` and a dark (W,)."""
        channels = tuple(measurements)
        dark = np.zeros(grid.size) if dark is None else check_spectra(dark, grid, what="dark")[0]
        tables = []
        for channel in channels:
            levels, spectra = measurements[channel]
            levels = np.asarray(levels)
            spectra = check_spectra(spectra, grid, names=[f"{channel}@{lv}" for lv in levels])
            if levels.shape != (spectra.shape[0],) or not np.issubdtype(levels.dtype, np.integer):
                raise SpectrumError(
                    f"channel {channel}: need one integer level per spectrum, got levels of "
                    f"shape {levels.shape} for {spectra.shape[0]} spectra"
                )
            distinct = np.unique(levels).size == levels.size
            if levels.min() < 0 or levels.max() > max_level or not distinct:
                raise SpectrumError(
                    f"channel {channel}: levels must be distinct and within 0..{max_level}"
                )
            if levels.max() == 0:
                raise SpectrumError(f"channel {channel}: no level above 0 was measured")
            tables.append(interpolate_levels(levels, spectra, max_level, dark))
        return cls(np.stack(tables), channels, grid)

    def check_levels(self, levels) -> np.ndarray:
        """Return ``levels`` as an (N, C) int array, refusing levels the table cannot give."""
        levels = np.asarray(levels)
        if levels.ndim == 1:
            levels = levels[np.newaxis, :]
        if levels.ndim != 2 or levels.shape[1] != len(self.channels):
            raise SpectrumError(
                f"levels of shape {levels.shape}: expected (N, {len(self.channels)}) for "
                f"channels {', '.join(self.channels)}"
            )
        if not np.issubdtype(levels.dtype, np.integer):
            if not np.all(np.isfinite(levels)) or np.any(levels != np.round(levels)):
                raise SpectrumError("levels must be whole dimming steps")
            levels = levels.astype(np.int64)
        over = (levels < 0) | (levels > self.highest_level)
        if over.any():
            row, col = np.argwhere(over)[0]
            raise SpectrumError(
                f"pattern #{row}: channel {self.channels[col]} level {levels[row, col]} is "
                f"outside the characterised 0..{self.highest_level[col]}"
            )
        return levels

    def pattern_XYZ(self, levels) -> np.ndarray:
        """(N, 3) absolute XYZ of patterns (N, C), in the table's photometric unit.

        For an irradiance table in W/(m^2 nm) this is lx. Relative colour:
        :func:`sim.colour.difference.normalise_to_Y100` of it.
        """
        levels = self.check_levels(levels)
        channel_index = np.arange(len(self.channels))
        return self.dark_XYZ + self._net_XYZ[channel_index, levels].sum(axis=1)

    def pattern_spectra(self, levels) -> np.ndarray:
        """(N, W) spectra of patterns (N, C): ``D + sum_c (S_c(L_c) - D)``."""
        levels = self.check_levels(levels)
        channel_index = np.arange(len(self.channels))
        net = self.table[channel_index, levels] - self.dark
        return self.dark + net.sum(axis=1)
