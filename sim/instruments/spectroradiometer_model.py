"""What an array spectroradiometer (specbos 1211 type) reports for a spectrum.

The instrument, step by step, each a physical effect:

1. a grating and slit with a Gaussian line spread of ``bandwidth_nm`` FWHM
   (about 4.5 nm): narrow lines come out wider and lower;
2. a wavelength scale off by ``wavelength_offset_nm`` (about +/-0.5 nm): the
   pixel labelled l sees light at l + offset;
3. a detector: ``counts = E * responsivity * t`` with automatic integration
   time ``t`` aiming the highest pixel at ``target_fraction`` of full scale,
   between ``min_integration_ms`` and ``max_integration_ms``;
4. shot noise (Poisson in electrons, ``electrons_per_count`` of them to a
   count), read noise (``read_noise_counts``) and a dark level that drifts
   between the dark reference and the measurement (``dark_drift_counts``);
5. saturation at ``full_scale_counts``, flagged;
6. dark subtraction and calibration back to W/(m^2 nm): noisy, and negative
   where the light is weaker than the noise.

At the dimmest levels the integration time hits its ceiling and the noise
dominates: the measurement noise that makes the study's dimmest patterns
differ most.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np

from sim.colour.grid import CANONICAL_GRID, SpectralGrid


class SpectrumMeasurement(NamedTuple):
    values: np.ndarray
    """(W,) calibrated spectral irradiance, W/(m^2 nm)."""
    integration_ms: float
    saturated: bool
    peak_counts: float


@dataclass(frozen=True)
class SpectroradiometerModel:
    bandwidth_nm: float = 4.5
    wavelength_offset_nm: float = 0.3
    full_scale_counts: float = 65535.0
    responsivity_counts_per_unit_ms: float = 2.0e6
    """Counts per ms for 1 W/(m^2 nm) at the detector's most sensitive wavelength."""
    responsivity_peak_nm: float = 600.0
    responsivity_width_nm: float = 260.0
    min_integration_ms: float = 2.0
    max_integration_ms: float = 5000.0
    target_fraction: float = 0.8
    electrons_per_count: float = 2.0
    read_noise_counts: float = 6.0
    dark_counts: float = 800.0
    dark_drift_counts: float = 3.0
    grid: SpectralGrid = CANONICAL_GRID

    @cached_property
    def line_spread(self) -> np.ndarray:
        """(W, W) matrix: row i weights the true spectrum seen by pixel i (unit area)."""
        wl = self.grid.wavelengths_nm
        sigma = self.bandwidth_nm / (2.0 * np.sqrt(2.0 * np.log(2.0)))
        seen = wl[:, np.newaxis] + self.wavelength_offset_nm
        weights = np.exp(-0.5 * ((wl[np.newaxis, :] - seen) / sigma) ** 2)
        return weights / weights.sum(axis=1, keepdims=True)

    @cached_property
    def responsivity(self) -> np.ndarray:
        """(W,) counts per ms per W/(m^2 nm): a silicon detector behind a grating."""
        wl = self.grid.wavelengths_nm
        shape = np.exp(-(((wl - self.responsivity_peak_nm) / self.responsivity_width_nm) ** 2))
        return self.responsivity_counts_per_unit_ms * shape

    def auto_integration_ms(self, seen: np.ndarray) -> float:
        peak_rate = float(np.max(seen * self.responsivity))
        if peak_rate <= 0:
            return self.max_integration_ms
        wanted = self.target_fraction * self.full_scale_counts / peak_rate
        return float(np.clip(wanted, self.min_integration_ms, self.max_integration_ms))

    def measure(self, spectrum, rng: np.random.Generator, integration_ms: float | None = None):
        """One measurement of a true spectral irradiance (W,) on :attr:`grid`."""
        seen = self.line_spread @ np.asarray(spectrum, dtype=np.float64)
        t_ms = self.auto_integration_ms(seen) if integration_ms is None else integration_ms
        signal = np.clip(seen, 0.0, None) * self.responsivity * t_ms
        electrons = rng.poisson(signal * self.electrons_per_count)
        raw = (electrons / self.electrons_per_count + self.dark_counts
               + rng.normal(0.0, self.read_noise_counts, signal.shape)
               + rng.normal(0.0, self.dark_drift_counts))
        saturated = bool(np.any(raw >= self.full_scale_counts))
        raw = np.minimum(raw, self.full_scale_counts)
        values = (raw - self.dark_counts) / (self.responsivity * t_ms)
        return SpectrumMeasurement(values, t_ms, saturated, float(raw.max()))
