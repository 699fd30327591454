"""Sample patterns: stratified points, cosine-weighted directions, tangent frames.

All take explicit ``numpy.random.Generator``s, so a transport is reproducible
from its seed.
"""

from __future__ import annotations

import numpy as np


def grid_shape(n: int) -> tuple[int, int]:
    """(nx, ny) with nx * ny == n and nx, ny as close as the divisors of n allow."""
    nx = int(np.sqrt(n))
    while n % nx:
        nx -= 1
    return n // nx, nx


def stratified(count: int, per_item: int, rng: np.random.Generator) -> np.ndarray:
    """(count, per_item, 2) jittered points in the unit square, stratified within each item.

    Each item's ``per_item`` points fall one in each cell of an ``nx x ny`` grid,
    and the cells are visited in a random order per item (so that a subset
    of consecutive points is itself spread out).
    """
    nx, ny = grid_shape(per_item)
    cells = np.arange(per_item)
    order = rng.permuted(np.broadcast_to(cells, (count, per_item)), axis=1)
    jitter = rng.random((count, per_item, 2))
    x = (order % nx + jitter[..., 0]) / nx
    y = (order // nx + jitter[..., 1]) / ny
    return np.stack([x, y], axis=-1)


def cosine_hemisphere(uv: np.ndarray) -> np.ndarray:
    """(..., 3) directions about +z with pdf cos(theta) / pi from (..., 2) uniform points.

    Malley's method: a uniform point on the unit disc, lifted to the hemisphere.
    """
    r = np.sqrt(uv[..., 0])
    phi = 2.0 * np.pi * uv[..., 1]
    z = np.sqrt(np.clip(1.0 - uv[..., 0], 0.0, None))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


def tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangents (n, 3), bitangents (n, 3) orthogonal to unit ``normals`` (n, 3).

    References
    ----------
    Duff, T. et al. (2017). Building an orthonormal basis, revisited. Journal
    of Computer Graphics Techniques, 6(1), 1-8.
    """
    x, y, z = normals[..., 0], normals[..., 1], normals[..., 2]
    sign = np.where(z >= 0, 1.0, -1.0)
    a = -1.0 / (sign + z)
    b = x * y * a
    t = np.stack([1.0 + sign * x * x * a, sign * b, -sign * x], axis=-1)
    s = np.stack([b, sign + y * y * a, -y], axis=-1)
    return t, s


def to_world(local: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Directions (n, k, 3) or (n, 3) about +z turned into the frames of ``normals`` (n, 3)."""
    t, s = tangent_frames(normals)
    if local.ndim == 3:
        t, s, normals = t[:, None], s[:, None], normals[:, None]
    return local[..., :1] * t + local[..., 1:2] * s + local[..., 2:3] * normals


def triangle_points(triangles: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Uniform points on triangles (n, 3, 3) from (n, k, 2) unit-square points: (n, k, 3)."""
    su = np.sqrt(uv[..., 0])
    b1 = su * (1.0 - uv[..., 1])
    b2 = su * uv[..., 1]
    v0, v1, v2 = triangles[:, None, 0], triangles[:, None, 1], triangles[:, None, 2]
    return v0 + b1[..., None] * (v1 - v0) + b2[..., None] * (v2 - v0)


class SampleSets:
    """Precomputed stratified sample sets, drawn once per solve and reused per point.

    ``count`` sets of ``groups x per_group`` unit-square points: each set is
    stratified over all ``groups * per_group`` cells (a ``grid_shape`` grid,
    one jittered point per cell) and split into ``groups`` random subsets, so
    the ``spp`` samples of one pixel (group ``s`` of the pixel's set) together
    cover every stratum once. A point picks a set at random: no sample is
    computed per point, and a pixel's rays are stratified across its samples.

    Attributes
    ----------
    uv : (count, groups, per_group, 2) float64 points in the unit square.
    """

    def __init__(self, groups: int, per_group: int, rng: np.random.Generator,
                 count: int = 1024):
        flat = stratified(count, groups * per_group, rng)
        self.uv = flat.reshape(count, groups, per_group, 2)
        self.count, self.groups, self.per_group = count, groups, per_group

    def cosine_directions(self) -> np.ndarray:
        """(count, groups, per_group, 3) float32 cosine-weighted directions about +z."""
        return cosine_hemisphere(self.uv.astype(np.float32))  # float32 throughout: as traced

    def pick(self, n_points: int, group, rng: np.random.Generator) -> np.ndarray:
        """(n,) flat indices into ``count * groups`` of a random set per point, its
        subset ``group`` (n,) (or an int)."""
        return rng.integers(0, self.count, n_points) * self.groups + group


def frames_f32(normals: np.ndarray) -> np.ndarray:
    """(n, 3, 3) float32 frames of unit ``normals`` (n, 3), rows tangent, bitangent,
    normal: ``local @ frames[i]`` turns directions about +z into point ``i``'s frame."""
    normals = np.asarray(normals, dtype=np.float64)
    t, s = tangent_frames(normals)
    return np.stack([t, s, normals], axis=1).astype(np.float32)
