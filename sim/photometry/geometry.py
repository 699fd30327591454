"""Photometric angles (C, gamma) of type C photometry, and a luminaire's orientation.

Conventions (type C, IES LM-63-2019 section 4 and the EULUMDAT C-planes):

- the luminaire's local frame is right-handed; its photometric axis is the
  local **-Z** axis: gamma = 0 points to nadir (straight down out of a
  ceiling luminaire), gamma = 90 is horizontal, gamma = 180 the zenith;
- C is the azimuth about that axis, counterclockwise seen from above
  (from +Z): C = 0 along local **+X**, C = 90 along local **+Y**, C = 180
  along -X, C = 270 along -Y. For a linear luminaire C0-C180 is its length;
- a local direction is ``(sin g cos C, sin g sin C, -cos g)``.

A luminaire in a scene is oriented by ``aim`` (the world direction its nadir
points to) and ``rotate_deg`` (a turn about that axis). The rotation matrix
``R`` maps local to world, ``world = R @ local``:

- ``R = R_aim @ R_z(rotate_deg)``: first the turn about the local axis,
  counterclockwise seen from behind the luminaire (from +Z local, looking
  along its aim), then the smallest rotation taking local -Z to ``aim``;
- so ``aim = (0, 0, -1)`` (the default: a ceiling luminaire in a Z-up world)
  and ``rotate_deg = 0`` give the identity: C0 along world +X, C90 along +Y;
  ``rotate_deg = 90`` puts C0 along world +Y;
- ``aim = (0, 0, 1)`` (pointing straight up) has no smallest rotation; it is
  taken as the half turn about X, so C0 stays along +X and C90 goes to -Y.

References
----------
IES (2019). ANSI/IES LM-63-19, Approved Method: IES Standard File Format for
the Electronic Transfer of Photometric Data and Related Information.
Illuminating Engineering Society.

IES (2020). IES LM-72-20, Directional Positioning of Photometric Data.
Illuminating Engineering Society.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.errors import PhotometryError

__all__ = ["Orientation", "aim_to_rotation", "c_gamma_to_direction", "direction_to_c_gamma"]


def direction_to_c_gamma(directions) -> tuple[np.ndarray, np.ndarray]:
    """Photometric angles (C, gamma) of local direction vectors.

    Parameters
    ----------
    directions : array_like, (..., 3)
        Directions in the luminaire's local frame; any length but zero.

    Returns
    -------
    c_deg : ndarray, (...)
        C in degrees, in [0, 360); 0 on the axis, where C has no value.
    gamma_deg : ndarray, (...)
        gamma in degrees, in [0, 180]: 0 towards local -Z (nadir).

    Zero-length or non-finite directions give NaN in both.

    References
    ----------
    IES LM-63-2019, type C photometry.

    Examples
    --------
    >>> c, g = direction_to_c_gamma([[0, 0, -1], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> c.tolist(), g.tolist()
    ([0.0, 0.0, 90.0, 0.0], [0.0, 90.0, 90.0, 180.0])
    """
    d = np.asarray(directions, dtype=np.float64)
    if d.shape[-1:] != (3,):
        raise PhotometryError("directions", None, "an array of shape (..., 3)", str(d.shape))
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    horizontal = np.hypot(x, y)
    with np.errstate(invalid="ignore"):
        gamma = np.degrees(np.arctan2(horizontal, -z))
        c = np.mod(np.degrees(np.arctan2(y, x)), 360.0)
        c = np.where(c >= 360.0, 0.0, c)  # mod of a tiny negative angle rounds to 360
        bad = ~(np.isfinite(d).all(axis=-1)) | ((horizontal == 0) & (z == 0))
    return np.where(bad, np.nan, c), np.where(bad, np.nan, gamma)


def c_gamma_to_direction(c_deg, gamma_deg) -> np.ndarray:
    """Unit local direction of photometric angles (C, gamma).

    Parameters
    ----------
    c_deg, gamma_deg : array_like
        Angles in degrees; broadcast together.

    Returns
    -------
    ndarray, (..., 3)
        ``(sin g cos C, sin g sin C, -cos g)``, unit length.

    Examples
    --------
    >>> np.round(c_gamma_to_direction(90.0, 90.0), 12).tolist()
    [0.0, 1.0, -0.0]
    """
    c = np.radians(np.asarray(c_deg, dtype=np.float64))
    g = np.radians(np.asarray(gamma_deg, dtype=np.float64))
    c, g = np.broadcast_arrays(c, g)
    s = np.sin(g)
    return np.stack([s * np.cos(c), s * np.sin(c), -np.cos(g)], axis=-1)


def _rotation_z(angle_deg: float) -> np.ndarray:
    a = np.radians(angle_deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def aim_to_rotation(aim=(0.0, 0.0, -1.0), rotate_deg: float = 0.0) -> np.ndarray:
    """Rotation matrix (local to world) of a luminaire aimed along ``aim``.

    Parameters
    ----------
    aim : array_like, (3,)
        World direction the luminaire's nadir (gamma = 0) points to; any
        non-zero length.
    rotate_deg : float
        Turn about the aim axis in degrees, counterclockwise seen from
        behind the luminaire (a right-handed turn about local +Z).

    Returns
    -------
    ndarray, (3, 3)
        ``R`` with ``world = R @ local``; ``R.T`` maps world to local.

    Examples
    --------
    >>> np.allclose(aim_to_rotation(), np.eye(3))
    True
    >>> R = aim_to_rotation((1, 0, 0), 0.0)   # aimed along world +X
    >>> np.round(R @ [0, 0, -1], 12).tolist()
    [1.0, 0.0, 0.0]
    >>> np.round(aim_to_rotation((0, 0, -1), 90.0) @ [1, 0, 0], 12).tolist()
    [0.0, 1.0, 0.0]
    """
    b = np.asarray(aim, dtype=np.float64)
    if b.shape != (3,) or not np.all(np.isfinite(b)) or not np.any(b):
        raise PhotometryError("aim", None, "a finite, non-zero 3-vector", repr(aim))
    if not np.isfinite(rotate_deg):
        raise PhotometryError("rotate_deg", None, "a finite angle in degrees", repr(rotate_deg))
    b = b / np.linalg.norm(b)
    a = np.array([0.0, 0.0, -1.0])
    v = np.cross(a, b)
    cos = float(a @ b)
    if cos < -1.0 + 1e-12:
        r_aim = np.diag([1.0, -1.0, -1.0])  # aimed straight up: half turn about X
    else:
        vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
        r_aim = np.eye(3) + vx + vx @ vx / (1.0 + cos)
    return r_aim @ _rotation_z(float(rotate_deg))


@dataclass(frozen=True)
class Orientation:
    """How a luminaire sits in a scene: ``aim`` (nadir direction) and ``rotate_deg``.

    See the module docstring for the conventions. ``matrix`` maps local to
    world.

    Examples
    --------
    >>> o = Orientation(aim=(0, 0, -1), rotate_deg=90)
    >>> np.round(o.world_to_local([[0, 1, 0]]), 12).tolist()   # world +Y is local C0
    [[1.0, 0.0, 0.0]]
    """

    aim: tuple[float, float, float] = (0.0, 0.0, -1.0)
    rotate_deg: float = 0.0
    matrix: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        matrix = aim_to_rotation(self.aim, self.rotate_deg)
        matrix.setflags(write=False)
        object.__setattr__(self, "matrix", matrix)

    def local_to_world(self, directions) -> np.ndarray:
        """(..., 3) local directions turned into the world frame."""
        return np.asarray(directions, dtype=np.float64) @ self.matrix.T

    def world_to_local(self, directions) -> np.ndarray:
        """(..., 3) world directions turned into the luminaire's local frame."""
        return np.asarray(directions, dtype=np.float64) @ self.matrix
