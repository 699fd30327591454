"""Where in a room a gain comparison's worst entries are: the surface they sit closest to.

A wrong reflectance shows in the entries whose light reaches the sensor by way of that
surface: the sensors near it, under the luminaires near it. The room's surfaces are split
into *regions*, one per surface and facing (a box's six faces, a desk's top apart from its
sides), and each region's distance to a point is measured to its triangles (sampled on a
barycentric grid: exact to a few centimetres on room-sized triangles). A region's
*closeness* to the worst entries is how much nearer it lies to their sensors and
luminaires than to those of all the entries compared: the region that the worst entries
crowd towards names their neighbourhood.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FACINGS = ("-x", "+x", "-y", "+y", "-z", "+z")
SUPPORT_M = 0.02
"""A region this close to a sensor is what it lies on: left out of that sensor's distances."""
_SAMPLES = 12
"""Samples along each edge of a triangle's barycentric grid."""


@dataclass(frozen=True)
class Region:
    surface: str
    facing: str
    points: np.ndarray
    """(n, 3) samples of its triangles."""
    area_m2: float

    def label(self) -> str:
        axis, sign = self.facing[1], self.facing[0]
        at = float(np.median(self.points[:, "xyz".index(axis)]))
        if axis == "y":
            side = "top" if sign == "+" else "underside"
            return f"{self.surface}'s {side} at y = {at:.2f} m"
        return f"{self.surface}'s face at {axis} = {at:.2f} m (facing {sign}{axis})"


def regions(scene) -> list[Region]:
    u, v = np.meshgrid(np.linspace(0, 1, _SAMPLES), np.linspace(0, 1, _SAMPLES))
    keep = u + v <= 1.0
    bary = np.stack([1 - u[keep] - v[keep], u[keep], v[keep]], axis=1)  # (k, 3)
    out = []
    for surface in scene.surfaces:
        t = surface.triangles
        normal = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        area = 0.5 * np.linalg.norm(normal, axis=1)
        axis = np.abs(normal).argmax(axis=1)
        sign = np.sign(normal[np.arange(len(t)), axis])
        cell = 2 * axis + (sign > 0)
        for c in np.unique(cell):
            mine = t[cell == c]
            points = np.einsum("kv,tvc->tkc", bary, mine).reshape(-1, 3)
            out.append(Region(surface.name, FACINGS[c], points, float(area[cell == c].sum())))
    return out


def distances(region: Region, points: np.ndarray) -> np.ndarray:
    """(P,) distance of each point to the region (NaN where the region supports it)."""
    d = np.sqrt(((points[:, None, :] - region.points[None, :, :]) ** 2).sum(axis=-1)).min(axis=1)
    return np.where(d < SUPPORT_M, np.nan, d)


def fixture_positions(scene) -> dict[str, np.ndarray]:
    """Each fixture's light centre: the mean of its luminaires' positions (a quad's centre)."""
    spots: dict[str, list] = {}
    for lum in scene.luminaires:
        fixture = lum.emission.fixture
        if fixture is None:
            continue
        where = lum.corners.mean(axis=0) if hasattr(lum, "corners") else lum.position
        spots.setdefault(fixture, []).append(np.asarray(where, dtype=np.float64))
    return {name: np.mean(p, axis=0) for name, p in spots.items()}


def closest_region(scene, worst, compared, min_area_m2: float = 0.5) -> tuple[Region, float] | None:
    """(the region the ``worst`` entries crowd towards, how much nearer it is to them than
    to all ``compared``, as a fraction) or None; entries have ``sensor`` and ``luminaire``.
    Regions under ``min_area_m2`` (a chair leg) are not named."""
    sensors = {s.name: np.asarray(s.position, dtype=np.float64) for s in scene.sensors}
    lights = fixture_positions(scene)

    def mean_distance(region, entries) -> float:
        d_s = distances(region, np.stack([sensors[e.sensor] for e in entries]))
        d_l = distances(region, np.stack([lights[e.luminaire] for e in entries]))
        return float(np.nanmean(np.concatenate([d_s, d_l])))

    best = None
    for region in regions(scene):
        if region.area_m2 < min_area_m2:
            continue
        near, everywhere = mean_distance(region, worst), mean_distance(region, compared)
        if not (np.isfinite(near) and everywhere > 0):
            continue
        closer = 1.0 - near / everywhere
        if best is None or closer > best[1]:
            best = (region, closer)
    return best
