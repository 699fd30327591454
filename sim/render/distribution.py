"""Angular distributions of luminaires: relative intensity for local directions.

A distribution ``f`` maps unit directions in a luminaire's local frame
(z = the point source's axis or the area source's normal, x = its reference
direction) to relative intensity ``>= 0``. A point source then emits
``I(omega) = I_0 f(omega)``; an area source has radiance ``L_0 f(omega)``.

In photometric terms the local direction has the angles of the C-gamma
system (CIE 121:1996): ``gamma`` from the z axis, ``C`` about it from the x
axis. :class:`TabulatedDistribution` takes an ``I(C, gamma)`` table, as a
photometric file gives it; :class:`PhotometricDistribution` takes a photometric
file's :class:`~sim.photometry.IntensityTable`, and it is the one place where the
photometric frame (nadir along local -Z) and the renderer's (the axis along local
+z) meet (see :func:`photometric_frame`).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable

import numpy as np

from sim.errors import SceneError
from sim.photometry import IntensityTable, aim_to_rotation


def _fibonacci_sphere(n: int) -> np.ndarray:
    """(n, 3) near-uniform unit directions (a spherical Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = np.pi * (1.0 + 5.0**0.5) * i
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


_PROBE = _fibonacci_sphere(4096)
_QUADRATURE = _fibonacci_sphere(200_000)


class Distribution:
    """Base: relative intensity ``f(local_dirs (n, 3)) -> (n,)``, ``>= 0``."""

    def __call__(self, local_dirs: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def integral_sr(self) -> float:
        """``integral f domega`` over the sphere, sr (flux of a point source of I_0 = 1)."""
        return float(self(_QUADRATURE).mean() * 4.0 * np.pi)

    def cosine_integral_sr(self) -> float:
        """``integral f cos(theta) domega`` over z > 0, sr (flux per unit radiance and area)."""
        cos = np.clip(_QUADRATURE[:, 2], 0.0, None)
        return float((self(_QUADRATURE) * cos).mean() * 4.0 * np.pi)

    def key(self) -> str:
        """A digest of the distribution's values on fixed directions, for transport keys."""
        values = np.ascontiguousarray(self(_PROBE), dtype=np.float64)
        return hashlib.sha256(values.tobytes()).hexdigest()[:16]


class Isotropic(Distribution):
    """``f = 1`` everywhere: an isotropic point source, a Lambertian area source."""

    def __call__(self, local_dirs):
        return np.ones(np.shape(local_dirs)[0])

    def integral_sr(self) -> float:
        return 4.0 * np.pi

    def cosine_integral_sr(self) -> float:
        return np.pi

    def key(self) -> str:
        return "isotropic"


ISOTROPIC = Isotropic()


class FunctionDistribution(Distribution):
    """Any callable ``f(local_dirs (n, 3)) -> (n,)``."""

    def __init__(self, function: Callable[[np.ndarray], np.ndarray]):
        self.function = function

    def __call__(self, local_dirs):
        values = np.asarray(self.function(np.asarray(local_dirs)), dtype=np.float64)
        if values.shape != (np.shape(local_dirs)[0],):
            raise SceneError(f"distribution returned shape {values.shape}, expected "
                             f"({np.shape(local_dirs)[0]},)")
        if not np.all(np.isfinite(values)) or values.min(initial=0.0) < 0:
            raise SceneError("distribution returned values that are negative or not finite")
        return values


def direction_to_C_gamma(local_dirs) -> tuple[np.ndarray, np.ndarray]:
    """(C_deg (n,) in 0..360, gamma_deg (n,) in 0..180) of local unit directions (n, 3)."""
    d = np.asarray(local_dirs, dtype=np.float64)
    gamma = np.degrees(np.arccos(np.clip(d[:, 2], -1.0, 1.0)))
    C = np.degrees(np.arctan2(d[:, 1], d[:, 0])) % 360.0
    return C, gamma


class TabulatedDistribution(Distribution):
    """Relative intensity from a table ``values[i, j]`` at ``C_deg[i]``, ``gamma_deg[j]``.

    Bilinear in C and gamma; C wraps around 360. ``C_deg`` strictly increasing
    in 0..360 (a single plane: rotational symmetry); ``gamma_deg`` strictly
    increasing within 0..180, zero beyond its range.
    """

    def __init__(self, C_deg, gamma_deg, values):
        self.C_deg = np.asarray(C_deg, dtype=np.float64).reshape(-1)
        self.gamma_deg = np.asarray(gamma_deg, dtype=np.float64).reshape(-1)
        self.values = np.asarray(values, dtype=np.float64)
        if self.values.shape != (self.C_deg.size, self.gamma_deg.size):
            raise SceneError(f"intensity table of shape {self.values.shape}: expected "
                             f"({self.C_deg.size}, {self.gamma_deg.size}) for C x gamma")
        if np.any(np.diff(self.C_deg) <= 0) or np.any(np.diff(self.gamma_deg) <= 0):
            raise SceneError("intensity table: C and gamma angles must increase strictly")
        if self.C_deg.min() < 0 or self.C_deg.max() > 360 or self.gamma_deg.min() < 0 or (
                self.gamma_deg.max() > 180):
            raise SceneError("intensity table: C in 0..360 and gamma in 0..180 degrees")
        if not np.all(np.isfinite(self.values)) or self.values.min() < 0:
            raise SceneError("intensity table: values must be finite and >= 0")

    def __call__(self, local_dirs):
        C, gamma = direction_to_C_gamma(local_dirs)
        g = self.gamma_deg
        jg = np.clip(np.searchsorted(g, gamma, side="right") - 1, 0, max(g.size - 2, 0))
        if g.size == 1:
            tg = np.zeros_like(gamma)
            jg1 = jg
        else:
            tg = np.clip((gamma - g[jg]) / (g[jg + 1] - g[jg]), 0.0, 1.0)
            jg1 = jg + 1
        outside = (gamma < g[0] - 1e-9) | (gamma > g[-1] + 1e-9)
        if self.C_deg.size == 1:
            rows = self.values[0]
            out = (1 - tg) * rows[jg] + tg * rows[jg1]
        else:
            Cs = np.concatenate([self.C_deg, [self.C_deg[0] + 360.0]])
            Cq = np.where(C < Cs[0], C + 360.0, C)
            ic = np.clip(np.searchsorted(Cs, Cq, side="right") - 1, 0, Cs.size - 2)
            tc = np.clip((Cq - Cs[ic]) / (Cs[ic + 1] - Cs[ic]), 0.0, 1.0)
            ic1 = (ic + 1) % self.C_deg.size
            v = self.values
            lo = (1 - tg) * v[ic, jg] + tg * v[ic, jg1]
            hi = (1 - tg) * v[ic1, jg] + tg * v[ic1, jg1]
            out = (1 - tc) * lo + tc * hi
        return np.where(outside, 0.0, out)


PHOTOMETRIC_TO_RENDER = np.array([1.0, -1.0, -1.0])
"""Photometric local coordinates from the renderer's, and back (the map is its own
inverse): ``(x, y, z)_photometry = (x, -y, -z)_render``, a half turn about x."""


def photometric_frame(aim, rotate_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The renderer's ``(axis, reference)`` of a luminaire oriented as photometry says.

    Type C photometry (:mod:`sim.photometry.geometry`) puts a luminaire's nadir
    (gamma = 0) along local -Z, C0 along local +X and C90 along local +Y, and
    orients it in a scene by ``aim`` (the world direction of its nadir) and
    ``rotate_deg`` (a turn about it): ``world = R @ local`` with
    ``R = aim_to_rotation(aim, rotate_deg)``. The renderer's luminaire frame is
    z = ``axis`` (gamma = 0), x = ``reference`` (C0), y = z x x. Both are
    right-handed and share the axis and C0, so

    - ``axis = R @ (0, 0, -1) = aim`` and ``reference = R @ (1, 0, 0)``;
    - the renderer's y is ``-R @ (0, 1, 0)``: a direction's renderer coordinates
      are its photometric ones times (1, -1, -1) (:data:`PHOTOMETRIC_TO_RENDER`),
      which :class:`PhotometricDistribution` applies.

    So C = 90 lies along ``axis x reference`` in the renderer's frame, seen from
    behind the luminaire counterclockwise (the photometric "seen from above" for a
    downlight).

    Examples
    --------
    A ceiling downlight in a y-up room (``aim = (0, -1, 0)``): C0 along world +x,
    C90 along world -z.

    >>> axis, reference = photometric_frame([0, -1, 0])
    >>> np.round(axis, 12).tolist(), np.round(reference, 12).tolist()
    ([0.0, -1.0, 0.0], [1.0, 0.0, 0.0])
    >>> R = aim_to_rotation([0, -1, 0])
    >>> np.round(R @ [0, 1, 0], 12).tolist()
    [0.0, 0.0, -1.0]
    """
    R = aim_to_rotation(np.asarray(aim, dtype=np.float64), float(rotate_deg))
    return R @ np.array([0.0, 0.0, -1.0]), R @ np.array([1.0, 0.0, 0.0])


class PhotometricDistribution(Distribution):
    """A photometric file's shape: ``f = I(C, gamma) / I_axis`` (1 on the axis).

    Parameters
    ----------
    table : the file's :class:`~sim.photometry.IntensityTable` (``read_photometry``).
    area : for an area luminaire: its radiance follows ``I / (A cos theta)``, so ``f``
        is ``I / (I_axis cos theta)`` (the intensity per projected area, as
        Radiance's ``ies2rad`` makes a flat source), 0 behind the quad.
    source : where the table came from (a file path), for outputs and cross-checks.

    The renderer's local directions are turned into photometric ones by
    :data:`PHOTOMETRIC_TO_RENDER` (see :func:`photometric_frame`); a luminaire
    placed with that function's ``axis`` and ``reference`` then emits
    ``I(C, gamma)`` with C and gamma as the file defines them.
    """

    MIN_COS = 1e-6
    """Smallest cos(theta) an area source's ``I / cos`` is divided by (grazing rays)."""

    def __init__(self, table: IntensityTable, area: bool = False, source: str | None = None):
        if not isinstance(table, IntensityTable):
            raise SceneError(f"photometric distribution: expected an IntensityTable, got "
                             f"{type(table).__name__}")
        if not table.axis_intensity_cd > 0:
            raise SceneError(f"photometry {source or table.source}: no light on the axis "
                             "(gamma = 0); its shape cannot be normalised to the axis "
                             "intensity the characterisation measures")
        self.table, self.area = table, bool(area)
        self.source = source or table.source

    def __call__(self, local_dirs):
        d = np.asarray(local_dirs, dtype=np.float64)
        f = self.table.relative_intensity(d * PHOTOMETRIC_TO_RENDER)
        f = np.where(np.isfinite(f), f, 0.0)
        if self.area:
            cos = d[..., 2] / np.linalg.norm(d, axis=-1)
            f = np.where(cos > 0, f / np.maximum(cos, self.MIN_COS), 0.0)
        return f

    def integral_sr(self) -> float:
        if self.area:
            return super().integral_sr()
        return float(self.table.relative_flux_sr)

    def cosine_integral_sr(self) -> float:
        """For an area source ``integral f cos dtheta`` over the front = the file's relative
        flux there (its whole relative flux when it has no light behind the quad)."""
        if not self.area:
            return super().cosine_integral_sr()
        if self.table.lit_range_deg[1] <= 90.0:
            return float(self.table.relative_flux_sr)
        front = _QUADRATURE[_QUADRATURE[:, 2] > 0]
        f = self.table.relative_intensity(front * PHOTOMETRIC_TO_RENDER)
        return float(f.sum() * 4.0 * np.pi / _QUADRATURE.shape[0])

    def key(self) -> str:
        t = self.table
        h = hashlib.sha256(f"photometric {self.area} {t.method} {t.gamma_range_deg}".encode())
        for array in (t.c_deg, t.gamma_deg, t.candela):
            h.update(np.ascontiguousarray(array, dtype=np.float64).tobytes())
        return h.hexdigest()[:16]
