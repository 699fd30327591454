"""A photometric table placed in a scene, and the photometry of its direct light.

:class:`PlacedLuminaire` is a table with a position and an
:class:`~sim.photometry.geometry.Orientation` (``aim``, ``rotate_deg``). Its
direct illuminance on a surface follows the inverse-square cosine law of a
point source,

    E = I(C, gamma) cos(theta) / d^2,

with (C, gamma) the direction from the luminaire to the point in the
luminaire's frame, theta the angle of incidence at the surface and d the
distance. It holds in the far field, where d is large against the
luminous opening (the usual rule: five times its largest dimension).

A spectral irradiance measured on the axis at distance d gives the axis
spectral intensity ``I_axis(lambda) = E(lambda) d^2`` (the same law with
cos(theta) = 1), and with the table's shape the spectral intensity in every
direction: ``I(C, gamma, lambda) = I_axis(lambda) I(C, gamma) / I(0, 0)``.

References
----------
CIE (2020). CIE S 017:2020 ILV: International Lighting Vocabulary, 17-21-052
(inverse-square law).

IES (2019). ANSI/IES LM-63-19 (type C photometry).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.errors import PhotometryError
from sim.photometry.geometry import Orientation
from sim.photometry.table import IntensityTable

__all__ = ["PlacedLuminaire", "axis_irradiance_to_intensity"]


def axis_irradiance_to_intensity(irradiance, distance_m: float) -> np.ndarray:
    """Intensity on the axis from an irradiance measured on it at ``distance_m``.

    Parameters
    ----------
    irradiance : array_like, (..., W)
        Spectral irradiance on the axis, facing the luminaire, e.g. in
        W/(m^2 nm); or illuminance in lx.
    distance_m : float
        Distance from the luminaire's photometric centre in m, > 0.

    Returns
    -------
    ndarray, (..., W)
        ``irradiance * distance_m ** 2``: W/(sr nm) for W/(m^2 nm), cd for lx.

    Examples
    --------
    >>> axis_irradiance_to_intensity([0.5, 1.0], 2.0).tolist()
    [2.0, 4.0]
    """
    if not (np.isfinite(distance_m) and distance_m > 0):
        raise PhotometryError("distance_m", None, "a finite distance > 0 m", repr(distance_m))
    return np.asarray(irradiance, dtype=np.float64) * float(distance_m) ** 2


@dataclass(frozen=True, eq=False)
class PlacedLuminaire:
    """An intensity table at a position in a scene, oriented by ``aim`` and ``rotate_deg``.

    Parameters
    ----------
    table : IntensityTable
        The luminaire's intensities in its local frame.
    position_m : (3,) array_like
        Photometric centre in world coordinates, m.
    orientation : Orientation
        ``aim`` (world direction of its nadir) and ``rotate_deg``.

    Examples
    --------
    A Lambertian downlight of 100 cd at 2 m above the floor, lighting a floor
    point 1 m off to the side:

    >>> g = np.arange(0, 181, 5.0)
    >>> I = np.where(g < 90, 100 * np.cos(np.radians(g)), 0.0)
    >>> lum = PlacedLuminaire(IntensityTable([0, 360], g, [I, I]), (0, 0, 2.0))
    >>> E = lum.illuminance_lx([[1.0, 0, 0]], [[0, 0, 1.0]])  # 100 cos^2 / d^2
    >>> round(float(E[0]), 2), round(100 * (2 / 5 ** 0.5) ** 2 / 5, 2)
    (16.0, 16.0)
    """

    table: IntensityTable
    position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: Orientation = field(default_factory=Orientation)

    def __post_init__(self):
        p = np.array(self.position_m, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise PhotometryError("position_m", None, "a finite 3-vector in m",
                                  repr(self.position_m))
        p.setflags(write=False)
        object.__setattr__(self, "position_m", p)

    def intensity_cd(self, world_directions) -> np.ndarray:
        """(...) intensity in cd towards (..., 3) world directions leaving the luminaire."""
        return self.table.intensity_cd(self.orientation.world_to_local(world_directions))

    def relative_intensity(self, world_directions) -> np.ndarray:
        """(...) I / I_axis towards (..., 3) world directions (1 along ``aim``)."""
        return self.table.relative_intensity(self.orientation.world_to_local(world_directions))

    def illuminance_lx(self, points_m, normals) -> np.ndarray:
        """Direct illuminance in lx at surface points, by the inverse-square cosine law.

        Parameters
        ----------
        points_m : array_like, (..., 3)
            Points in world coordinates, m.
        normals : array_like, (..., 3)
            Surface normals there (any non-zero length); a surface facing
            away from the luminaire gets 0.

        Returns
        -------
        ndarray, (...)
            lx, with no shadowing (a point source in empty space); NaN at the
            luminaire's own position.
        """
        offset = np.asarray(points_m, dtype=np.float64) - self.position_m
        n = np.asarray(normals, dtype=np.float64)
        d2 = np.sum(offset * offset, axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            cos = -np.sum(offset * n, axis=-1) / np.sqrt(d2 * np.sum(n * n, axis=-1))
            return self.intensity_cd(offset) * np.clip(cos, 0.0, None) / d2
