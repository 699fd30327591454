"""A scene compiled for transport: patch triangles, sides, materials, emitters, the tracer.

Every surface triangle is split into patches no longer than ``patch_size_m``
on a side (a regular barycentric grid); the patches are what Embree traces,
so a hit names its patch directly. A side of a triangle that can reflect
(a non-black material, and for one-sided surfaces the front only) owns a
radiosity patch; the other side is black. Luminaire quads are black
occluders that emit from their front.

Material indices: ``0..M-1`` the scene's, ``M`` black (luminaires, the
backs of one-sided surfaces), ``M + 1`` a unit reflectance that turns a
sensor's irradiance weights into the same form as a surface's.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from sim.errors import SceneError
from sim.render.raytrace import RayTracer
from sim.render.scene import AreaLuminaire, Scene

MAX_SPLIT = 64


def _split_template(k: int) -> np.ndarray:
    """(k*k, 3, 2) barycentric (b1, b2) corners of the sub-triangles of a k-split."""
    out = []
    for i in range(k):
        for j in range(k - i):
            out.append([(i, j), (i + 1, j), (i, j + 1)])
            if i + j <= k - 2:
                out.append([(i + 1, j), (i + 1, j + 1), (i, j + 1)])
    return np.asarray(out, dtype=np.float64) / k


def subdivide(triangles: np.ndarray, patch_size_m: float):
    """Split triangles (T, 3, 3) into patches; returns (patches (P, 3, 3), parent (P,))."""
    edges = np.stack([triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 1],
                      triangles[:, 0] - triangles[:, 2]], axis=1)
    longest = np.linalg.norm(edges, axis=2).max(axis=1)
    k = np.clip(np.ceil(longest / patch_size_m), 1, MAX_SPLIT).astype(int)
    patches, parents = [], []
    for split in np.unique(k):
        index = np.flatnonzero(k == split)
        template = _split_template(int(split))  # (s, 3, 2)
        v0 = triangles[index, 0][:, None, None]
        e1 = (triangles[index, 1] - triangles[index, 0])[:, None, None]
        e2 = (triangles[index, 2] - triangles[index, 0])[:, None, None]
        sub = v0 + template[None, ..., 0:1] * e1 + template[None, ..., 1:2] * e2
        patches.append(sub.reshape(-1, 3, 3))
        parents.append(np.repeat(index, template.shape[0]))
    order = np.argsort(np.concatenate(parents), kind="stable")
    return np.concatenate(patches)[order], np.concatenate(parents)[order]


@dataclass
class Geometry:
    """Triangles as traced, with what each side of each one is (see the module docstring)."""

    triangles: np.ndarray
    normals: np.ndarray
    areas: np.ndarray
    material: np.ndarray
    one_sided: np.ndarray
    emitter: np.ndarray
    front_patch: np.ndarray
    back_patch: np.ndarray
    patch_triangle: np.ndarray
    patch_sign: np.ndarray
    reflectances: np.ndarray
    material_names: tuple
    eps: float
    extent: float
    tracer: RayTracer

    @property
    def black(self) -> int:
        return len(self.material_names)

    @property
    def unit(self) -> int:
        return len(self.material_names) + 1

    @property
    def patch_count(self) -> int:
        return self.patch_triangle.size

    def patch_normals(self) -> np.ndarray:
        return self.normals[self.patch_triangle] * self.patch_sign[:, None]

    def resolve(self, prim: np.ndarray, directions: np.ndarray):
        """What rays (prim from :meth:`RayTracer.intersect`, directions) hit.

        Returns ``(patch, material, emitter, facing)``, each (n,): the patch of
        the side hit (-1: none), its material index (black where no light is
        reflected, :attr:`black` on a miss), the luminaire whose front was hit
        (-1: none), and the unit normal of the side hit (n, 3).
        """
        hit = prim >= 0
        p = np.where(hit, prim, 0)
        normal = self.normals[p]
        front = np.einsum("ij,ij->i", directions, normal) < 0
        patch = np.where(front, self.front_patch[p], self.back_patch[p])
        patch = np.where(hit, patch, -1)
        reflects = hit & (front | ~self.one_sided[p])
        material = np.where(reflects, self.material[p], self.black)
        emitter = np.where(hit & front, self.emitter[p], -1)
        facing = np.where(front[:, None], normal, -normal)
        return patch, material, emitter, facing

    @cached_property
    def side_patches(self) -> np.ndarray:
        """(2 T,) int32: the patch of each triangle's front (``2 p``) and back (``2 p + 1``),
        :attr:`patch_count` for a side that owns none (black): the labels of
        :meth:`RayTracer.gather <sim.render.raytrace.RayTracer.gather>`, whose misses
        get :attr:`patch_count` too. Made whole before it is set (the gather's threads ask
        for it at once)."""
        table = np.stack([np.where(self.front_patch >= 0, self.front_patch, self.patch_count),
                          np.where(self.back_patch >= 0, self.back_patch, self.patch_count)],
                         axis=1)
        return np.ascontiguousarray(table.reshape(-1), dtype=np.int32)

    def hit_points(self, prim, u, v) -> np.ndarray:
        """(n, 3) float64 points from Embree's barycentrics (more precise than o + t d)."""
        tri = self.triangles[np.where(prim >= 0, prim, 0)]
        u = u.astype(np.float64)[:, None]
        v = v.astype(np.float64)[:, None]
        return (1.0 - u - v) * tri[:, 0] + u * tri[:, 1] + v * tri[:, 2]


def compile_scene(scene: Scene, patch_size_m: float | None = None, threads=None,
                  patches_per_extent: float = 20.0) -> Geometry:
    """Patches, sides and the Embree scene of ``scene``.

    ``patch_size_m`` defaults to the bounding box diagonal / ``patches_per_extent``.
    """
    surface_tris = [s.triangles for s in scene.surfaces]
    lum_tris = [lum.triangles() for lum in scene.luminaires if isinstance(lum, AreaLuminaire)]
    everything = np.concatenate(surface_tris + lum_tris) if surface_tris + lum_tris else None
    if everything is None or everything.shape[0] == 0:
        raise SceneError(f"scene {scene.name!r}: no surface and no area luminaire to trace")
    points = everything.reshape(-1, 3)
    extent = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
    reach = max(extent, float(np.abs(points).max()))
    if not extent > 0:
        raise SceneError(f"scene {scene.name!r}: all vertices coincide")
    # float32 rays: offset origins well above the coordinates' rounding
    eps = 2e-5 * reach
    size = extent / patches_per_extent if patch_size_m is None else float(patch_size_m)
    if not size > 0:
        raise SceneError(f"patch size {patch_size_m!r}: expected a length > 0")

    M = len(scene.materials)
    reflectances = np.vstack([np.stack([m.reflectance for m in scene.materials]) if M else
                              np.zeros((0, 401)), np.zeros(401), np.ones(401)])
    tris, mats, sided, emit = [], [], [], []
    for surface in scene.surfaces:
        tris.append(surface.triangles)
        mats.append(surface.material)
        sided.append(np.full(len(surface.material), surface.one_sided))
        emit.append(np.full(len(surface.material), -1))
    for index, lum in enumerate(scene.luminaires):
        if isinstance(lum, AreaLuminaire):
            tris.append(lum.triangles())
            mats.append(np.full(2, M))
            sided.append(np.ones(2, bool))
            emit.append(np.full(2, index))
    tris = np.concatenate(tris)
    mats, sided, emit = np.concatenate(mats), np.concatenate(sided), np.concatenate(emit)

    cross = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    double_area = np.linalg.norm(cross, axis=1)
    usable = double_area > (1e-7 * extent) ** 2  # zero-area and degenerate triangles carry nothing
    if not usable.any():
        raise SceneError(f"scene {scene.name!r}: every triangle has zero area")
    tris, mats, sided, emit = tris[usable], mats[usable], sided[usable], emit[usable]

    is_emitter = emit >= 0
    split, parent = subdivide(tris[~is_emitter], size)
    keep_index = np.flatnonzero(~is_emitter)[parent]
    triangles = np.concatenate([split, tris[is_emitter]])
    source = np.concatenate([keep_index, np.flatnonzero(is_emitter)])
    material, one_sided, emitter = mats[source], sided[source], emit[source]
    cross = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    double_area = np.linalg.norm(cross, axis=1)
    usable = double_area > 0
    triangles, material = triangles[usable], material[usable]
    one_sided, emitter, cross = one_sided[usable], emitter[usable], cross[usable]
    double_area = double_area[usable]
    normals = cross / double_area[:, None]

    reflects = reflectances[material].max(axis=1) > 0
    n = triangles.shape[0]
    front_patch = np.full(n, -1)
    back_patch = np.full(n, -1)
    has_front = reflects
    has_back = reflects & ~one_sided
    count_front = int(has_front.sum())
    front_patch[has_front] = np.arange(count_front)
    back_patch[has_back] = count_front + np.arange(int(has_back.sum()))
    patch_triangle = np.concatenate([np.flatnonzero(has_front), np.flatnonzero(has_back)])
    patch_sign = np.concatenate([np.ones(count_front), -np.ones(int(has_back.sum()))])

    return Geometry(
        triangles=triangles, normals=normals, areas=0.5 * double_area, material=material,
        one_sided=one_sided, emitter=emitter, front_patch=front_patch, back_patch=back_patch,
        patch_triangle=patch_triangle, patch_sign=patch_sign, reflectances=reflectances,
        material_names=tuple(m.name for m in scene.materials), eps=eps, extent=extent,
        tracer=RayTracer(triangles, threads))
