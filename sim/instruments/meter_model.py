"""A tristimulus-filter colour meter: what it reads from a spectrum.

A colour illuminance meter (CL-200A type) does not integrate with the CIE
colour-matching functions but with three filtered photodiodes whose
responsivities only approximate them. The model here:

- each filter is its CMF shifted by ``shift_nm`` and tilted linearly by
  ``tilt`` per 100 nm about 560 nm: ``f_i(l) = cmf_i(l - d_i) (1 + t_i (l - 560) / 100)``,
  clipped at zero (a filter transmits no negative light);
- each channel's gain is calibrated on CIE illuminant A, as the makers do,
  so illuminant A reads exactly its CIE XYZ;
- each reading carries a noise floor (``noise_floor_lx`` per channel, from
  the photodiodes' dark current and amplifier) and a relative noise
  (``relative_noise``), then is rounded to four significant digits, as the
  meter's protocol carries them. At low light the floor dominates the
  chromaticity.

How far the Y filter departs from V(l) is the general V(l) mismatch index
f1' of CIE S 023/E:2013, computed by :func:`f1_prime`. The error a filter
makes is largest where the CMFs are small and steep, in the deep red and
the deep blue: the reason a red LED reads worst.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.colour.datasets import K_M_LM_PER_W, cmfs_on, illuminant_on
from sim.colour.grid import CANONICAL_GRID, SpectralGrid


def round_significant(values, digits: int = 4) -> np.ndarray:
    """Round to ``digits`` significant digits (zero stays zero)."""
    values = np.asarray(values, dtype=np.float64)
    magnitude = np.floor(np.log10(np.abs(np.where(values == 0, 1.0, values))))
    scale = 10.0 ** (digits - 1 - magnitude)
    return np.where(values == 0, 0.0, np.round(values * scale) / scale)


@dataclass(frozen=True)
class FilterMismatch:
    """Per-channel (X, Y, Z) wavelength shift in nm and tilt per 100 nm."""

    shift_nm: tuple[float, float, float] = (0.5, -0.5, 0.2)
    tilt: tuple[float, float, float] = (0.0, 0.04, 0.0)


def filter_responsivities(
    mismatch: FilterMismatch = FilterMismatch(), grid: SpectralGrid = CANONICAL_GRID
) -> np.ndarray:
    """(W, 3) responsivities of the X, Y, Z filters, calibrated on illuminant A."""
    wavelengths = grid.wavelengths_nm
    fine = CANONICAL_GRID.wavelengths_nm
    cmfs = cmfs_on(CANONICAL_GRID)
    filters = np.empty((wavelengths.size, 3))
    for i in range(3):
        shifted = np.interp(wavelengths - mismatch.shift_nm[i], fine, cmfs[:, i], 0.0, 0.0)
        filters[:, i] = np.clip(shifted * (1.0 + mismatch.tilt[i] * (wavelengths - 560) / 100),
                                0.0, None)
    A = illuminant_on("A", grid)
    gains = (A @ cmfs_on(grid)) / (A @ filters)
    return filters * gains


def f1_prime(responsivity_Y, grid: SpectralGrid = CANONICAL_GRID) -> float:
    """General V(l) mismatch index f1' (CIE S 023/E:2013, eq. 5), as a fraction.

    The responsivity is normalised so that it reads illuminant A like V(l)
    does, then ``f1' = sum |s* - V| / sum V``.
    """
    V = cmfs_on(grid)[:, 1]
    A = illuminant_on("A", grid)
    s = np.asarray(responsivity_Y, dtype=np.float64)
    s_star = s * (A @ V) / (A @ s)
    return float(np.abs(s_star - V).sum() / V.sum())


class TristimulusMeter:
    """XYZ as a filter meter reads it from spectral irradiance (W/(m^2 nm)) -> lx."""

    def __init__(self, mismatch: FilterMismatch = FilterMismatch(),
                 grid: SpectralGrid = CANONICAL_GRID, digits: int = 4,
                 noise_floor_lx: float = 0.0, relative_noise: float = 0.0):
        self.grid = grid
        self.digits = digits
        self.noise_floor_lx = noise_floor_lx
        self.relative_noise = relative_noise
        self.responsivities = filter_responsivities(mismatch, grid)

    @property
    def f1_prime(self) -> float:
        return f1_prime(self.responsivities[:, 1], self.grid)

    def observer(self):
        """The filters as a :class:`sim.camera.sensor.Observer`: a transport's sensor reading
        through them is what the meter reads standing at that sensor."""
        from sim.camera.sensor import Observer

        return Observer("colour meter filters (model)", ("X", "Y", "Z"), self.responsivities,
                        self.grid, K_M_LM_PER_W, "lx")

    def filtered_XYZ(self, spectra) -> np.ndarray:
        """(N, 3) what the calibrated filters integrate, lx, before noise and rounding."""
        return np.atleast_2d(spectra) @ self.responsivities * (K_M_LM_PER_W * self.grid.step_nm)

    def noisy_XYZ(self, spectra, rng: np.random.Generator) -> np.ndarray:
        """(N, 3) filtered XYZ plus the meter's noise, lx, before the display rounds it."""
        return self.add_noise(self.filtered_XYZ(spectra), rng)

    def add_noise(self, XYZ, rng: np.random.Generator) -> np.ndarray:
        """(N, 3) the meter's noise added to filtered XYZ (lx) it integrated, however the
        light reached it (straight from the luminaire, or through a room)."""
        XYZ = np.atleast_2d(np.asarray(XYZ, dtype=np.float64))
        sigma = np.hypot(self.noise_floor_lx, self.relative_noise * XYZ)
        return XYZ + rng.normal(0.0, 1.0, XYZ.shape) * sigma

    def read_XYZ(self, spectra, rng: np.random.Generator | None = None) -> np.ndarray:
        """(N, 3) XYZ in lx as displayed: noise (when ``rng`` is given) and four digits."""
        XYZ = self.filtered_XYZ(spectra) if rng is None else self.noisy_XYZ(spectra, rng)
        return round_significant(XYZ, self.digits)
