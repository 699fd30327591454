"""Spectral bands whose colour weights are exact.

The transport carries ``n`` contiguous bands of the 1 nm grid. Reflectance is
band-averaged inside the transport (the interreflected light), but each
band's colour weight is the exact 1 nm integral of the emitted spectrum, the
last reflectance and the colour-matching functions over the band:

    W_{m,b} = sum_{l in b} rho_m(l) S(l) cmf(l) dl

never the product of band averages of S, rho and cmf taken apart (that costs
several ΔE00 at 16-40 bands; docs/benchmarks.md has the bands measured against 1 nm). The direct
term uses the whole 1 nm sum ``A_m = sum_l rho_m(l) S(l) cmf(l) dl``.

References
----------
CIE 015:2018 Colorimetry, 4th ed., 7.1 (the tristimulus sums).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from sim.colour.datasets import cmfs_on
from sim.colour.grid import CANONICAL_GRID, SpectralGrid
from sim.errors import RenderError


@dataclass(frozen=True)
class SpectralBands:
    """``count`` contiguous bands over ``grid``, as equal in width as the samples allow."""

    count: int
    grid: SpectralGrid = CANONICAL_GRID

    def __post_init__(self):
        if int(self.count) != self.count or not 1 <= self.count <= self.grid.size:
            raise RenderError(
                f"bands = {self.count!r}: expected a whole number 1..{self.grid.size}")

    @cached_property
    def starts(self) -> np.ndarray:
        """(n,) index of each band's first sample (for ``np.add.reduceat``)."""
        return np.round(np.linspace(0, self.grid.size, self.count + 1)[:-1]).astype(np.int64)

    @cached_property
    def widths(self) -> np.ndarray:
        return np.diff(np.append(self.starts, self.grid.size))

    @cached_property
    def band_of_sample(self) -> np.ndarray:
        """(W,) band index of each grid sample."""
        return np.repeat(np.arange(self.count), self.widths)

    @property
    def edges_nm(self) -> np.ndarray:
        """(n, 2) first and last wavelength of each band."""
        wl = self.grid.wavelengths_nm
        return np.stack([wl[self.starts], wl[self.starts + self.widths - 1]], axis=1)

    def average(self, values) -> np.ndarray:
        """(..., n) band means of (..., W) values (a reflectance inside the transport)."""
        values = np.asarray(values, dtype=np.float64)
        return np.add.reduceat(values, self.starts, axis=-1) / self.widths

    def sums(self, values) -> np.ndarray:
        """(..., n) band sums of (..., W) values."""
        return np.add.reduceat(np.asarray(values, dtype=np.float64), self.starts, axis=-1)


def observer_functions(grid, observer=None) -> np.ndarray:
    """(W, 3) the weighting functions of an observer on ``grid``: the CIE 1931 CMFs when
    ``observer`` is None, else ``observer.functions`` (a :class:`sim.camera.sensor.Observer`:
    a camera's sensitivities render the camera signal instead of XYZ)."""
    if observer is None:
        return cmfs_on(grid)
    if observer.grid != grid:
        raise RenderError(f"observer {observer.name!r} is on {observer.grid}, the transport "
                          f"on {grid}: resample it onto the transport's grid")
    return np.asarray(observer.functions, dtype=np.float64)


def observer_constant(observer=None) -> float:
    """The constant of an observer's sums: K_m = 683 lm/W for the CIE observer (None)."""
    from sim.colour.datasets import K_M_LM_PER_W

    return K_M_LM_PER_W if observer is None else float(observer.constant)


def spectrum_to_weights(spectrum, reflectances, bands: SpectralBands,
                        observer=None) -> np.ndarray:
    """Colour weights of an emitted spectrum seen after each material.

    Parameters
    ----------
    spectrum : (..., W) emitted spectrum S (its unit times nm gives the weight's unit).
    reflectances : (M, W) last-bounce reflectance of each material (a row of
        ones for an irradiance sensor).
    bands : the transport's bands.
    observer : None for the CIE 1931 CMFs, or a :class:`sim.camera.sensor.Observer` whose
        ``functions`` take their place (a camera's sensitivities).

    Returns
    -------
    (..., M, 1 + n, 3): ``[..., m, 0]`` is ``A_m`` (the whole grid), ``[..., m, 1 + b]``
    is ``W_{m,b}``; multiply by K_m (the observer's constant) for lm units.

    Examples
    --------
    >>> w = spectrum_to_weights(np.ones(401), np.ones((1, 401)), SpectralBands(4))
    >>> w.shape, bool(np.allclose(w[0, 0], w[0, 1:].sum(axis=0)))
    ((1, 5, 3), True)
    """
    cmf = observer_functions(bands.grid, observer) * bands.grid.step_nm
    S = np.asarray(spectrum, dtype=np.float64)
    rho = np.asarray(reflectances, dtype=np.float64)
    weighted = (S[..., np.newaxis, :] * rho)[..., np.newaxis] * cmf  # (..., M, W, 3)
    per_band = np.add.reduceat(weighted, bands.starts, axis=-2)  # (..., M, n, 3)
    return np.concatenate([per_band.sum(axis=-2, keepdims=True), per_band], axis=-2)


def negligible_bands(spectra, bands: SpectralBands, rho_max: float, tolerance: float):
    """Bands the spectra barely reach, and the relative error bound of dropping them.

    A band is dropped when, for every spectrum in ``spectra`` (K, W) and each of
    X, Y, Z, its share of the spectrum's tristimulus sum is at most ``tolerance``.
    Light interreflected in dropped bands is lost; it is at most
    ``rho_max / (1 - rho_max)`` times their share of the direct light, so the
    relative error of any tristimulus value is at most
    ``bound = (sum of dropped shares) * rho_max / (1 - rho_max)``.

    Returns
    -------
    (keep (n,) bool, bound float)
    """
    S = np.atleast_2d(np.asarray(spectra, dtype=np.float64))
    cmf = cmfs_on(bands.grid)
    per_band = np.add.reduceat(S[..., np.newaxis] * cmf, bands.starts, axis=-2)  # (K, n, 3)
    total = per_band.sum(axis=-2, keepdims=True)
    share = np.where(total > 0, per_band / np.where(total > 0, total, 1.0), 0.0)
    keep = (share > tolerance).any(axis=(0, 2))
    if not keep.any():
        keep[:] = True
    dropped = np.where(keep[np.newaxis, :, np.newaxis], 0.0, share).sum(axis=-2).max()
    rho_max = min(float(rho_max), 0.999)
    return keep, float(dropped * rho_max / (1.0 - rho_max))
