"""Tabulated spectra of a scene and the rule that joins their points.

A scene gives a reflectance or an emitted spectrum as a table of points
(:class:`SpectralTable`); the renderer needs it on the canonical 1 nm grid.
How the points are joined is the scene's choice, stated per table
(:data:`TABLE_INTERPOLATIONS`), and defaults to ``linear``: pbrt-v4's
``PiecewiseLinearSpectrum``, Mitsuba 3's ``IrregularSpectrum`` and Radiance's
spectral primitives all join tabulated spectra linearly, so a scene moved
between renderers keeps its colour only under that rule. ``sprague`` (CIE
167:2005's rule for uniformly spaced measured data, needing equal steps and at
least 6 points) and ``cubic`` (a cubic spline, at least 4 points) are the
alternatives, both colour-science's interpolators through
:func:`sim.colour.grid.resample_spectra`. Measured spectra of the lab (the
``auto`` rule of :mod:`sim.colour.grid`) are not scene tables and keep their
own rule.

Outside its range a table holds its nearest point (CIE 015:2018, 7.2.2), as
measured spectra do. A higher-order rule can overshoot between sparse points;
the overshoot is clipped to the allowed range (0..1 for a reflectance, >= 0 for
an emitted spectrum) and stated (:attr:`OnGrid.clipped`), never silently.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from sim.colour.difference import delta_E_XYZ
from sim.colour.grid import CANONICAL_GRID, check_wavelengths, is_uniform, resample_spectra
from sim.colour.tristimulus import XYZ_to_xy, spectra_to_XYZ_relative
from sim.errors import SpectrumError

TABLE_INTERPOLATIONS = ("linear", "sprague", "cubic")
DEFAULT_TABLE_INTERPOLATION = "linear"
COARSE_STEP_NM = 10.0
"""A table with a step wider than this is coarse: its rule can move its colour."""


class Clipped(NamedTuple):
    """An interpolated overshoot clipped back to the allowed range: how many 1 nm samples,
    the farthest value and where it lay."""

    samples: int
    worst_value: float
    worst_nm: float


class OnGrid(NamedTuple):
    """A table on the canonical grid: (W,) ``values`` (clipped) and the clipping, if any."""

    values: np.ndarray
    clipped: Clipped | None


@dataclass(frozen=True, eq=False)
class SpectralTable:
    """A spectrum as a scene tabulates it: (M,) ``wavelength_nm`` strictly increasing, (M,)
    ``values``, the ``interpolation`` joining them (one of :data:`TABLE_INTERPOLATIONS`) and
    the ``upper`` bound of its values (1 for a reflectance, inf for an emitted spectrum)."""

    wavelength_nm: np.ndarray
    values: np.ndarray
    interpolation: str = DEFAULT_TABLE_INTERPOLATION
    upper: float = np.inf

    def __post_init__(self):
        wl = check_wavelengths(self.wavelength_nm)
        values = np.asarray(self.values, dtype=np.float64)
        if values.shape != wl.shape:
            raise SpectrumError(f"a table of {wl.size} wavelengths and {values.size} values; "
                                "give one value per wavelength")
        if not np.all(np.isfinite(values)) or values.min() < 0 or values.max() > self.upper:
            bad = values[~((values >= 0) & (values <= self.upper))][0]
            allowed = "values in 0..1" if self.upper == 1 else "values >= 0"
            raise SpectrumError(f"value {bad!r} is outside the allowed range; allowed are "
                                f"{allowed}")
        check_rule(wl, self.interpolation)
        object.__setattr__(self, "wavelength_nm", wl)
        object.__setattr__(self, "values", values)

    @property
    def largest_step_nm(self) -> float:
        return float(np.max(np.diff(self.wavelength_nm)))

    @property
    def coarse(self) -> bool:
        return self.largest_step_nm > COARSE_STEP_NM + 1e-9

    def on_grid(self, interpolation: str | None = None) -> OnGrid:
        """The table on :data:`~sim.colour.grid.CANONICAL_GRID`, joined by
        ``interpolation`` (default its own), overshoot clipped and reported."""
        return table_to_grid(self.wavelength_nm, self.values,
                             interpolation or self.interpolation, self.upper)

    def applicable(self) -> tuple[str, ...]:
        return applicable_rules(self.wavelength_nm)


def rule_problem(wavelength_nm: np.ndarray, interpolation: str) -> str | None:
    """Why ``interpolation`` cannot join points at ``wavelength_nm``, or None if it can."""
    if interpolation not in TABLE_INTERPOLATIONS:
        return (f"{interpolation!r} is not allowed; allowed values: "
                f"{', '.join(map(repr, TABLE_INTERPOLATIONS))}")
    n = np.asarray(wavelength_nm).size
    if interpolation == "sprague":
        if n < 6:
            return f"'sprague' needs at least 6 points, the table has {n}"
        if not is_uniform(np.asarray(wavelength_nm, dtype=np.float64)):
            steps = np.diff(wavelength_nm)
            return (f"'sprague' needs equally spaced wavelengths, the table's steps are "
                    f"{steps.min():g}-{steps.max():g} nm")
    if interpolation == "cubic" and n < 4:
        return f"'cubic' needs at least 4 points, the table has {n}"
    return None


def applicable_rules(wavelength_nm) -> tuple[str, ...]:
    """The rules points at ``wavelength_nm`` allow (Sprague needs equal steps and 6 points,
    the cubic spline 4)."""
    return tuple(r for r in TABLE_INTERPOLATIONS if rule_problem(wavelength_nm, r) is None)


def check_rule(wavelength_nm: np.ndarray, interpolation: str) -> None:
    problem = rule_problem(wavelength_nm, interpolation)
    if problem is not None:
        raise SpectrumError(f"interpolation {problem}")


def table_to_grid(wavelength_nm, values, interpolation: str = DEFAULT_TABLE_INTERPOLATION,
                  upper: float = np.inf) -> OnGrid:
    """(M,) points joined by ``interpolation`` onto the canonical 1 nm grid, the nearest
    point held outside their range, clipped to 0..``upper``.

    Examples
    --------
    >>> on = table_to_grid([400, 500, 600], [0.2, 0.6, 0.4], "linear", upper=1.0)
    >>> float(on.values[420 - 380]), on.clipped  # 420 nm, a fifth of the way to 500
    (0.28, None)
    """
    check_rule(np.asarray(wavelength_nm, dtype=np.float64), interpolation)
    joined = resample_spectra(wavelength_nm, values, method=interpolation).values[0]
    out = np.clip(joined, 0.0, upper)
    clipped = None
    moved = np.flatnonzero(out != joined)
    if moved.size:
        worst = int(moved[np.argmax(np.abs(joined[moved] - out[moved]))])
        clipped = Clipped(int(moved.size), float(joined[worst]),
                          float(CANONICAL_GRID.wavelengths_nm[worst]))
    return OnGrid(out, clipped)


def reflectance_shift_delta_E00(table: SpectralTable, light: np.ndarray) -> dict[str, float]:
    """How far each other applicable rule moves a reflectance's colour under ``light``
    ((W,) spectrum on the canonical grid): ΔE00 between the object colours (CIE 015
    relative XYZ, the light as the white) of ``table`` joined by its own rule and by each
    other rule."""
    rules = [r for r in table.applicable() if r != table.interpolation]
    rho = np.stack([table.on_grid(r).values for r in (table.interpolation, *rules)])
    XYZ = spectra_to_XYZ_relative(np.asarray(light, dtype=np.float64)[None, :], reflectance=rho)
    white = XYZ_to_xy(spectra_to_XYZ_relative(light)[0])
    shift = delta_E_XYZ(XYZ[0], XYZ[1:], tuple(white), 100.0, "ciede2000")
    return {r: float(d) for r, d in zip(rules, np.atleast_1d(shift), strict=True)}


def emission_shift_delta_E00(table: SpectralTable) -> dict[str, float]:
    """How far each other applicable rule moves an emitted spectrum's colour: ΔE00 of the
    light joined by each other rule (at the same luminance) against the light joined by its
    own rule, taken as the white."""
    rules = [r for r in table.applicable() if r != table.interpolation]
    S = np.stack([table.on_grid(r).values for r in (table.interpolation, *rules)])
    XYZ = spectra_to_XYZ_relative(S)
    shift = delta_E_XYZ(XYZ[0], XYZ[1:], tuple(XYZ_to_xy(XYZ[0])), 100.0, "ciede2000")
    return {r: float(d) for r, d in zip(rules, np.atleast_1d(shift), strict=True)}
