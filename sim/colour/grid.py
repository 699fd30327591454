"""The canonical spectral grid and resampling of measured spectra onto a grid.

Every spectrum in the project lives on a :class:`SpectralGrid`; the canonical
one is 380-780 nm at 1 nm (401 samples), the range of the study.

Resampling (:func:`resample_spectra`) uses colour-science's interpolators:

- ``sprague``: the Sprague (1880) fifth-order polynomial recommended by
  CIE 167:2005 for uniformly spaced data coarser than the target grid;
- ``cubic``: a cubic spline, for non-uniformly spaced data;
- ``linear``: linear interpolation, for data finer than or equal to the
  target grid, where a higher order would only amplify noise.

``auto`` picks in that order. Outside the measured range nothing is invented
and nothing is zero-filled: with ``outside="nearest"`` (the default) the
nearest measured value is held constant, as CIE 015:2018 (section 7.2.2)
recommends, and the filled ranges are returned so that callers can report
them; with ``outside="error"`` such a spectrum is refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import colour
import numpy as np

from sim.errors import SpectrumError, WavelengthError


@dataclass(frozen=True)
class SpectralGrid:
    """A uniform wavelength grid, ``start_nm`` to ``end_nm`` inclusive."""

    start_nm: float
    end_nm: float
    step_nm: float

    def __post_init__(self):
        span = (self.end_nm - self.start_nm) / self.step_nm
        if self.step_nm <= 0 or self.end_nm <= self.start_nm or abs(span - round(span)) > 1e-9:
            raise SpectrumError(
                f"grid {self.start_nm}-{self.end_nm} nm step {self.step_nm} nm: the step must be "
                "positive and divide the range"
            )

    @property
    def size(self) -> int:
        return int(round((self.end_nm - self.start_nm) / self.step_nm)) + 1

    @cached_property
    def wavelengths_nm(self) -> np.ndarray:
        """(W,) float64 wavelengths in nm, read-only (computed once per grid)."""
        wavelengths = self.start_nm + self.step_nm * np.arange(self.size, dtype=np.float64)
        wavelengths.setflags(write=False)
        return wavelengths

    def coarsened(self, step_nm: float) -> SpectralGrid:
        """The same range at a coarser step that is a multiple of this one."""
        return SpectralGrid(self.start_nm, self.end_nm, step_nm)

    def to_colour_shape(self) -> colour.SpectralShape:
        return colour.SpectralShape(self.start_nm, self.end_nm, self.step_nm)


CANONICAL_GRID = SpectralGrid(380.0, 780.0, 1.0)

RESAMPLE_METHODS = {
    "sprague": colour.SpragueInterpolator,
    "cubic": colour.CubicSplineInterpolator,
    "linear": colour.LinearInterpolator,
}
OUTSIDE_POLICIES = ("nearest", "error")


class Resampled(NamedTuple):
    """Result of :func:`resample_spectra`.

    ``values``: (N, W) float64 on the target grid. ``method``: the
    interpolator used. ``held_nm``: the (lo, hi) ranges of the target grid that
    lay outside the measured range and hold the nearest measured value.
    """

    values: np.ndarray
    method: str
    held_nm: tuple[tuple[float, float], ...]


def check_wavelengths(wavelength_nm: np.ndarray) -> np.ndarray:
    """Refuse wavelengths that are not finite and strictly increasing."""
    wavelength_nm = np.asarray(wavelength_nm, dtype=np.float64)
    if wavelength_nm.ndim != 1 or wavelength_nm.size < 2:
        raise SpectrumError("wavelengths: need a 1-D list of at least two values")
    if not np.all(np.isfinite(wavelength_nm)):
        bad = int(np.flatnonzero(~np.isfinite(wavelength_nm))[0])
        raise WavelengthError("not finite", bad)
    steps = np.diff(wavelength_nm)
    if np.any(steps <= 0):
        bad = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise WavelengthError(
            f"{wavelength_nm[bad]:g} nm after {wavelength_nm[bad - 1]:g} nm; wavelengths must "
            "increase strictly", bad
        )
    return wavelength_nm


def is_uniform(wavelength_nm: np.ndarray) -> bool:
    steps = np.diff(wavelength_nm)
    return bool(np.allclose(steps, steps[0], rtol=0, atol=1e-6))


def choose_method(wavelength_nm: np.ndarray, grid: SpectralGrid) -> str:
    """The ``auto`` rule of the module docstring."""
    if is_uniform(wavelength_nm):
        step = wavelength_nm[1] - wavelength_nm[0]
        if step > grid.step_nm + 1e-9 and wavelength_nm.size >= 6:
            return "sprague"
        return "linear"
    return "cubic" if wavelength_nm.size >= 4 else "linear"


def resample_spectra(
    wavelength_nm,
    values,
    grid: SpectralGrid = CANONICAL_GRID,
    *,
    method: str = "auto",
    outside: str = "nearest",
    names=None,
) -> Resampled:
    """Resample spectra measured at ``wavelength_nm`` onto ``grid``.

    Parameters
    ----------
    wavelength_nm : (M,) array, strictly increasing, in nm.
    values : (M,) or (N, M) array, any unit; wavelengths on the last axis.
    grid : the target grid.
    method : ``auto`` or one of :data:`RESAMPLE_METHODS`.
    outside : one of :data:`OUTSIDE_POLICIES`.
    names : optional N names, for error messages.

    Returns
    -------
    Resampled, with values of shape (N, W).

    Examples
    --------
    >>> r = resample_spectra([380, 580, 780], [1.0, 2.0, 3.0])
    >>> r.method, r.values.shape, float(r.values[0, 200])
    ('linear', (1, 401), 2.0)
    """
    wavelength_nm = check_wavelengths(wavelength_nm)
    values = np.atleast_2d(np.asarray(values, dtype=np.float64))
    if values.shape[-1] != wavelength_nm.size:
        raise SpectrumError(
            f"spectra have {values.shape[-1]} samples but {wavelength_nm.size} wavelengths"
        )
    finite = np.isfinite(values)
    if not finite.all():  # before interpolation spreads it, at the measured wavelength
        row, col = np.argwhere(~finite)[0]
        name = repr(names[row]) if names is not None else f"#{row}"
        raise SpectrumError(f"spectrum {name} has {values[row, col]} at "
                            f"{wavelength_nm[col]:g} nm: every sample must be finite")
    if method == "auto":
        method = choose_method(wavelength_nm, grid)
    if method not in RESAMPLE_METHODS:
        raise SpectrumError(f"method {method!r}: allowed are auto, {', '.join(RESAMPLE_METHODS)}")
    if outside not in OUTSIDE_POLICIES:
        raise SpectrumError(f"outside {outside!r}: allowed are {', '.join(OUTSIDE_POLICIES)}")

    target = grid.wavelengths_nm
    lo_nm, hi_nm = wavelength_nm[0], wavelength_nm[-1]
    if hi_nm < grid.start_nm or lo_nm > grid.end_nm:
        raise SpectrumError(
            f"measured range {lo_nm:g}-{hi_nm:g} nm lies wholly outside the grid "
            f"{grid.start_nm:g}-{grid.end_nm:g} nm: there is nothing to resample"
        )
    held = []
    if target[0] < lo_nm - 1e-9:
        held.append((float(target[0]), float(target[target < lo_nm - 1e-9][-1])))
    if target[-1] > hi_nm + 1e-9:
        held.append((float(target[target > hi_nm + 1e-9][0]), float(target[-1])))
    if held and outside == "error":
        raise SpectrumError(
            f"measured range {lo_nm:g}-{hi_nm:g} nm does not cover the grid "
            f"{grid.start_nm:g}-{grid.end_nm:g} nm"
        )

    inside = (target >= lo_nm - 1e-9) & (target <= hi_nm + 1e-9)
    if np.array_equal(wavelength_nm, target):
        out = values.copy()
    else:
        interpolator = RESAMPLE_METHODS[method]
        out = np.empty((values.shape[0], target.size))
        x = np.clip(target[inside], lo_nm, hi_nm)
        with np.errstate(over="ignore", invalid="ignore"):  # overflow is refused below
            for row, spectrum in enumerate(values):
                out[row, inside] = interpolator(wavelength_nm, spectrum)(x)
        out[:, target < lo_nm - 1e-9] = values[:, :1]
        out[:, target > hi_nm + 1e-9] = values[:, -1:]
    overflowed = np.flatnonzero(~np.isfinite(out).all(axis=1))
    if overflowed.size:  # an interpolating polynomial near float64's limit
        row = int(overflowed[0])
        name = repr(names[row]) if names is not None else f"#{row}"
        raise SpectrumError(f"spectrum {name}: resampling onto {grid.start_nm:g}-"
                            f"{grid.end_nm:g} nm overflows float64 (its values reach "
                            f"{float(np.max(np.abs(values[row]))):.3g}); give it in a larger "
                            "unit")
    return Resampled(out, method, tuple(held))
