"""The luminous intensity table I(C, gamma) that every photometric reader returns.

A table holds the intensities of type C photometry in cd on a full grid:
C from 0 to 360 degrees inclusive (the 360 row repeats the 0 row unless the
file had its own 360 plane) and gamma from 0 to 180 degrees inclusive. A
file that stops at gamma = 90 (a downlight) gets zero rows beyond; its data
range is kept in ``gamma_range_deg`` and outside it the intensity is
exactly 0 (so a file with light at gamma = 90 has a step there, as the
file says, instead of a ramp into the upper hemisphere).

Between the file's angles the table is interpolated by a monotone cubic
(Fritsch-Carlson PCHIP, periodic in C; see :mod:`sim.photometry.interpolation`),
so it can be sampled in any direction: :meth:`IntensityTable.interpolate` by
angles, :meth:`IntensityTable.intensity_cd` by local direction vectors.

The luminous flux is the integral of the interpolant over the sphere,

    Phi = int_0^{2 pi} int_0^{pi} I(C, gamma) sin(gamma) d(gamma) dC,

by Gauss-Legendre quadrature on every cell of the grid (4 x 4 points), so
the 360 plane, being the end of the last C interval, is counted once.

References
----------
IES (2019). ANSI/IES LM-63-19, Approved Method: IES Standard File Format for
the Electronic Transfer of Photometric Data and Related Information.
Illuminating Engineering Society.

Stockmar, A. W. (1990). EULUMDAT - ein Leuchtendatenformat fuer den
europaeischen Beleuchtungsplaner. Tagungsband Licht '90, 641-644.

Stockmar, A. W. (1998). EULUMDAT/2 - Extended version of a well established
luminaire data format. CIBSE National Lighting Conference, 353-362.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType

import numpy as np

from sim.errors import PhotometryError
from sim.photometry._text import MAX_CANDELA, MIN_ANGLE_STEP_DEG
from sim.photometry.geometry import direction_to_c_gamma
from sim.photometry.interpolation import TABLE_INTERPOLATION_METHODS, table_interpolator

__all__ = ["SYMMETRIES", "IntensityTable", "expand_symmetry"]

SYMMETRIES = ("none", "rotational", "C0-C180", "C90-C270", "quadrant")
"""Symmetry names: none; about the vertical axis; about the C0-C180 plane
(I(C) = I(360 - C)); about the C90-C270 plane (I(C) = I(180 - C)); about both."""

_MIRRORS = {
    "none": (),
    "rotational": (),
    "C0-C180": (lambda c: 360.0 - c,),
    "C90-C270": (lambda c: 180.0 - c,),
    "quadrant": (lambda c: 180.0 - c, lambda c: 180.0 + c, lambda c: 360.0 - c),
}

_GAUSS_POINTS = 4
_CHUNK = 1 << 17


def expand_symmetry(c_deg, candela, symmetry: str) -> tuple[np.ndarray, np.ndarray]:
    """The full C grid 0..360 (inclusive) from the planes a symmetric file stores.

    Parameters
    ----------
    c_deg : array_like, (K,)
        The stored planes' C angles in degrees, each in [0, 360], any order
        (EULUMDAT Isym 3 stores C270 .. C360=C0 .. C90).
    candela : array_like, (K, N)
        Their intensities, one row per plane.
    symmetry : str
        One of :data:`SYMMETRIES`. ``"rotational"`` takes the one stored plane
        for every C.

    Returns
    -------
    c_full : ndarray, (M,)
        Sorted C angles from 0 to 360 inclusive; the mirror images of the
        stored planes are added, and a 360 row repeating the 0 row unless a
        360 plane was stored.
    candela_full : ndarray, (M, N)

    Examples
    --------
    >>> c, i = expand_symmetry([0, 45, 90], [[1.0], [2.0], [3.0]], "quadrant")
    >>> c.tolist()
    [0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0, 360.0]
    >>> i[:, 0].tolist()
    [1.0, 2.0, 3.0, 2.0, 1.0, 2.0, 3.0, 2.0, 1.0]
    """
    c = np.asarray(c_deg, dtype=np.float64).ravel()
    rows = np.asarray(candela, dtype=np.float64)
    if symmetry == "rotational":
        return np.array([0.0, 360.0]), np.stack([rows[0], rows[0]])
    has_360 = symmetry == "none" and bool(np.any(np.isclose(c, 360.0, rtol=0, atol=1e-9)))
    angles = [c] + [f(c) for f in _MIRRORS[symmetry]]
    sources = [np.arange(c.size)] * len(angles)
    all_c = np.mod(np.concatenate(angles), 360.0)
    all_c = np.where(np.isclose(all_c, 360.0, rtol=0, atol=1e-9), 0.0, all_c)
    src = np.concatenate(sources)
    key = np.round(all_c, 9)
    _, first = np.unique(key, return_index=True)  # sorted by angle, first image wins
    c_full = np.append(all_c[first], 360.0)
    rows_full = rows[src[first]]
    if has_360:
        last = rows[int(np.argmin(np.abs(c - 360.0)))]
    else:
        last = rows_full[0]
    return c_full, np.vstack([rows_full, last[np.newaxis]])


def _frozen(array) -> np.ndarray:
    out = np.array(array, dtype=np.float64)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class IntensityTable:
    """Luminous intensity I(C, gamma) of type C photometry, in cd, on a full grid.

    Parameters
    ----------
    c_deg : array_like, (M,)
        C angles in degrees, strictly increasing from 0 to 360 inclusive.
    gamma_deg : array_like, (N,)
        gamma angles in degrees, strictly increasing from 0 to 180 inclusive.
    candela : array_like, (M, N)
        Intensities in cd, finite and >= 0.
    gamma_range_deg : (float, float)
        The gamma range where the file has data; the intensity is 0 outside
        it. Defaults to the whole grid.
    symmetry : str
        The file's symmetry, one of :data:`SYMMETRIES` (informative: the grid
        is already full).
    source : str
        Where the table came from (a file name), used in messages.
    file_format : str
        e.g. ``"IES:LM-63-2019"`` or ``"EULUMDAT"``.
    header : Mapping[str, object]
        The file's descriptive fields (keywords, lamp data), read-only.
    method : str
        Interpolation method, a key of
        :data:`~sim.photometry.interpolation.TABLE_INTERPOLATION_METHODS`.

    Notes
    -----
    The renderer's view of the table is an angular distribution:
    :meth:`relative_intensity` (I / I_axis, 1 on the nadir axis),
    :attr:`relative_flux_sr` (Phi / I_axis) and :meth:`angular_density`
    (I / Phi, per steradian, integrating to 1 over the sphere).

    Examples
    --------
    A Lambertian downlight of 100 cd on its axis, sampled every 5 degrees:

    >>> g = np.arange(0, 181, 5.0)
    >>> I = np.where(g < 90, 100 * np.cos(np.radians(g)), 0.0)
    >>> table = IntensityTable([0, 360], g, [I, I])
    >>> round(table.flux_lm / np.pi, 2)          # analytic: pi * 100 lm
    100.0
    >>> round(float(table.intensity_cd([0.0, 0.6, -0.8])), 2)  # cos(gamma) = 0.8
    80.0
    """

    c_deg: np.ndarray
    gamma_deg: np.ndarray
    candela: np.ndarray
    gamma_range_deg: tuple[float, float] | None = None
    symmetry: str = "none"
    source: str = "<table>"
    file_format: str = ""
    header: Mapping[str, object] = field(default_factory=dict)
    method: str = "Fritsch-Carlson"

    def __post_init__(self):
        c, g, cd = _frozen(self.c_deg), _frozen(self.gamma_deg), _frozen(self.candela)
        fail = self._fail
        step = MIN_ANGLE_STEP_DEG
        if c.ndim != 1 or c.size < 2 or c[0] != 0.0 or c[-1] != 360.0 or \
                np.any(np.diff(c) < step):
            fail(f"C angles increasing (by {step:g} at least) from 0 to 360 inclusive", _short(c))
        if g.ndim != 1 or g.size < 2 or g[0] != 0.0 or g[-1] != 180.0 or \
                np.any(np.diff(g) < step):
            fail(f"gamma angles increasing (by {step:g} at least) from 0 to 180 inclusive",
                 _short(g))
        if cd.shape != (c.size, g.size):
            fail(f"candela of shape ({c.size}, {g.size}) (C, gamma)", str(cd.shape))
        bad = ~np.isfinite(cd) | (cd < 0) | (cd > MAX_CANDELA)
        if np.any(bad):
            fail(f"intensities from 0 to {MAX_CANDELA:g} cd", _short(cd[bad]))
        lo, hi = (0.0, 180.0) if self.gamma_range_deg is None else map(float, self.gamma_range_deg)
        inside = (g >= lo) & (g <= hi)
        if not (0.0 <= lo < hi <= 180.0) or np.count_nonzero(inside) < 2 or \
                g[inside][0] != lo or g[inside][-1] != hi:
            fail("a gamma range between two of the table's gamma angles",
                 repr(self.gamma_range_deg))
        if np.any(cd[:, ~inside] != 0):
            fail("zero intensity outside the gamma range", repr((lo, hi)))
        if self.symmetry not in SYMMETRIES:
            fail(f"a symmetry among {SYMMETRIES}", repr(self.symmetry))
        if self.method not in TABLE_INTERPOLATION_METHODS:
            fail(f"an interpolation method among {sorted(TABLE_INTERPOLATION_METHODS)}",
                 repr(self.method))
        for name, value in (("c_deg", c), ("gamma_deg", g), ("candela", cd),
                            ("gamma_range_deg", (lo, hi)),
                            ("header", MappingProxyType(dict(self.header)))):
            object.__setattr__(self, name, value)

    def _fail(self, expected, found):
        raise PhotometryError(self.source, None, expected, found)

    # -- sampling ---------------------------------------------------------------------------

    @cached_property
    def lit_range_deg(self) -> tuple[float, float]:
        """The gamma range that has light: ``gamma_range_deg`` less its all-zero ends.

        A downlight's file often lists zeros up to 180; the range then ends
        at the first all-zero row after the last lit one, and beyond it the
        intensity is exactly 0. Interpolating up to that row with the
        three-point end slope keeps the fall to zero as steep as the data
        (the zero rows beyond would force a flat slope onto the last lit
        interval, which costs 0.13 % of a Lambertian's flux at 5 degrees).
        """
        lo, hi = self.gamma_range_deg
        inside = np.flatnonzero((self.gamma_deg >= lo) & (self.gamma_deg <= hi))
        lit = inside[np.any(self.candela[:, inside] > 0, axis=0)]
        if lit.size == 0:
            return lo, hi
        first = max(int(lit[0]) - 1, int(inside[0]))
        last = min(int(lit[-1]) + 1, int(inside[-1]))
        if last - first < 1:
            return lo, hi
        return float(self.gamma_deg[first]), float(self.gamma_deg[last])

    @cached_property
    def _interpolator(self):
        lo, hi = self.lit_range_deg
        inside = (self.gamma_deg >= lo) & (self.gamma_deg <= hi)
        return table_interpolator(self.c_deg, self.gamma_deg[inside], self.candela[:, inside],
                                  self.method)

    def interpolate(self, c_deg, gamma_deg) -> np.ndarray:
        """Intensity in cd at photometric angles, interpolated between the file's angles.

        Parameters
        ----------
        c_deg : array_like
            C in degrees, any real value (taken modulo 360).
        gamma_deg : array_like
            gamma in degrees; outside ``gamma_range_deg`` (or outside
            [0, 180]) the intensity is 0.

        Returns
        -------
        ndarray
            cd, of the broadcast shape of the inputs; NaN where an input is NaN
            or infinite.

        Examples
        --------
        >>> t = IntensityTable([0, 360], [0, 90, 180], [[10, 5, 0], [10, 5, 0]])
        >>> t.interpolate([0, 123], [90, 200]).tolist()
        [5.0, 0.0]
        """
        c, g = np.broadcast_arrays(np.asarray(c_deg, dtype=np.float64),
                                   np.asarray(gamma_deg, dtype=np.float64))
        shape = c.shape
        c, g = c.ravel(), g.ravel()
        lo, hi = self.lit_range_deg
        nan = ~(np.isfinite(c) & np.isfinite(g))
        inside = (g >= lo) & (g <= hi) & ~nan
        out = np.zeros(c.size)
        if np.any(inside):
            c_in = np.mod(c[inside], 360.0)
            out[inside] = np.maximum(self._interpolator(c_in, g[inside]), 0.0)
        out[nan] = np.nan
        return out.reshape(shape)

    def intensity_cd(self, directions) -> np.ndarray:
        """Intensity in cd towards local direction vectors.

        Parameters
        ----------
        directions : array_like, (..., 3)
            Directions in the luminaire's local frame (any non-zero length):
            gamma = 0 along -Z, C = 0 along +X, C = 90 along +Y (see
            :mod:`sim.photometry.geometry`).

        Returns
        -------
        ndarray, (...)
            cd; NaN for a zero-length or non-finite direction.
        """
        c, g = direction_to_c_gamma(directions)
        return self.interpolate(c, g)

    # -- the distribution as a whole ---------------------------------------------------------

    @cached_property
    def flux_lm(self) -> float:
        """Luminous flux in lm, the integral of the interpolated table over the sphere.

        Gauss-Legendre with 4 x 4 points on each (C, gamma) cell of the grid,
        within ``gamma_range_deg``; the 360 plane ends the last C cell and so
        is counted once.
        """
        lo, hi = self.lit_range_deg
        g_nodes = self.gamma_deg[(self.gamma_deg >= lo) & (self.gamma_deg <= hi)]
        x, w = np.polynomial.legendre.leggauss(_GAUSS_POINTS)
        x, w = (x + 1.0) / 2.0, w / 2.0
        c_pts = (self.c_deg[:-1, None] + np.diff(self.c_deg)[:, None] * x).ravel()
        c_wts = (np.diff(self.c_deg)[:, None] * w).ravel()
        g_pts = (g_nodes[:-1, None] + np.diff(g_nodes)[:, None] * x).ravel()
        g_wts = (np.diff(g_nodes)[:, None] * w).ravel() * np.sin(np.radians(g_pts))
        rows_per_chunk = max(1, _CHUNK // g_pts.size)
        total = 0.0
        for start in range(0, c_pts.size, rows_per_chunk):  # chunks bound the memory
            cc = c_pts[start:start + rows_per_chunk]
            values = self._interpolator(np.repeat(cc, g_pts.size), np.tile(g_pts, cc.size))
            values = np.maximum(values, 0.0).reshape(cc.size, g_pts.size)
            total += float(c_wts[start:start + rows_per_chunk] @ values @ g_wts)
        return float(total * np.radians(1.0) ** 2)

    @cached_property
    def axis_intensity_cd(self) -> float:
        """Intensity on the nadir axis (gamma = 0) in cd: its mean over C.

        Files measure gamma = 0 once per C plane; the planes' values are
        averaged over C (trapezoid, the 360 row counted once).
        """
        if self.gamma_range_deg[0] > 0.0:
            return 0.0
        c = self.c_deg
        return float(np.sum(np.diff(c) * (self.candela[1:, 0] + self.candela[:-1, 0]) / 2) / 360)

    @property
    def peak_intensity_cd(self) -> float:
        """The largest intensity of the table in cd."""
        return float(self.candela.max())

    def _axis(self) -> float:
        axis = self.axis_intensity_cd
        if not axis > 0:
            raise PhotometryError(self.source, None, "a positive intensity on the nadir axis "
                                  "(gamma = 0) to normalise by", f"{axis} cd")
        return axis

    def relative_intensity(self, directions) -> np.ndarray:
        """I / I_axis towards local directions (1 on the nadir axis).

        With the spectral intensity measured on the axis, ``I_axis(lambda)``,
        this gives the spectral intensity in every direction:
        ``I(C, gamma, lambda) = I_axis(lambda) * relative_intensity``.

        Parameters
        ----------
        directions : array_like, (..., 3)
            Local directions (see :meth:`intensity_cd`).

        Returns
        -------
        ndarray, (...)
            Dimensionless.

        Raises
        ------
        PhotometryError
            If the table has no light on its axis.
        """
        return self.intensity_cd(directions) / self._axis()

    @property
    def relative_flux_sr(self) -> float:
        """Phi / I_axis in sr: the flux of :meth:`relative_intensity` (pi for a Lambertian)."""
        return self.flux_lm / self._axis()

    def angular_density(self, directions) -> np.ndarray:
        """I / Phi towards local directions, in 1/sr: integrates to 1 over the sphere."""
        if not self.flux_lm > 0:
            raise PhotometryError(self.source, None, "a positive luminous flux",
                                  f"{self.flux_lm} lm")
        return self.intensity_cd(directions) / self.flux_lm

    def with_method(self, method: str) -> IntensityTable:
        """The same table interpolated by another method (a key of the registry)."""
        return IntensityTable(self.c_deg, self.gamma_deg, self.candela, self.gamma_range_deg,
                              self.symmetry, self.source, self.file_format, self.header, method)


def _short(values) -> str:
    flat = np.asarray(values).ravel()
    text = np.array2string(flat[:6], separator=", ", precision=6)
    return text[:-1] + ", ...]" if flat.size > 6 else text
