"""A scene compiled for transport: traced triangles, patches, sides, materials, the tracer.

A radiosity patch follows the room's surface area, not its tessellation:

- a surface triangle longer than ``patch_size_m`` on a side is split into
  triangles no longer than that (a regular barycentric grid), each its own patch;
- triangles shorter than half of it on every side (a CAD or scanned mesh) are
  *clustered*: those of one material and sidedness whose centroids share a
  voxel of the patch size and whose normals share a cell of a cube map
  (:data:`NORMAL_CELLS` per face, so a cluster is nearly coplanar) form one
  patch (Smits, Arvo and Greenberg 1994 cluster for the same reason);
- any other triangle is one patch.

Embree traces the true triangles; a hit is mapped to its side's patch
(:attr:`Geometry.side_patches`), so a cluster costs nothing in the tracer. A
side of a triangle that can reflect (a non-black material, and for one-sided
surfaces the front only) belongs to a radiosity patch; the other side is black.
Luminaire quads are black occluders that emit from their front. A patch's
sample points are drawn area-weighted over its member triangles
(:meth:`Geometry.sample_patches`), each on a real triangle with that
triangle's normal.

References
----------
Smits, B., Arvo, J., Greenberg, D. (1994). A clustering algorithm for
radiosity in complex environments. SIGGRAPH '94, 435-442.

Material indices: ``0..M-1`` the scene's, ``M`` black (luminaires, the
backs of one-sided surfaces), ``M + 1`` a unit reflectance that turns a
sensor's irradiance weights into the same form as a surface's.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from sim.errors import SceneError
from sim.render.raytrace import RayTracer
from sim.render.scene import AreaLuminaire, Scene

MAX_SPLIT = 64
NORMAL_CELLS = 3
"""Cells per face of the cube map of normals that clusters are keyed on (:func:`normal_cells`):
54 cells, some 30 degrees across, so a cluster is nearly coplanar."""
CLUSTER_BELOW = 0.5
"""Triangles whose longest side is below this share of the patch size are clustered (a
split triangle's sides are above it, so a split is never merged back)."""


def _split_template(k: int) -> np.ndarray:
    """(k*k, 3, 2) barycentric (b1, b2) corners of the sub-triangles of a k-split."""
    out = []
    for i in range(k):
        for j in range(k - i):
            out.append([(i, j), (i + 1, j), (i, j + 1)])
            if i + j <= k - 2:
                out.append([(i + 1, j), (i + 1, j + 1), (i, j + 1)])
    return np.asarray(out, dtype=np.float64) / k


def longest_edges(triangles: np.ndarray) -> np.ndarray:
    """(T,) the longest side of each triangle (T, 3, 3)."""
    longest = np.zeros(triangles.shape[0])
    for i, j in ((1, 0), (2, 1), (0, 2)):
        e = triangles[:, i] - triangles[:, j]
        np.maximum(longest, np.sqrt(np.einsum("ij,ij->i", e, e)), out=longest)
    return longest


def subdivide(triangles: np.ndarray, patch_size_m: float, longest: np.ndarray | None = None):
    """Split triangles (T, 3, 3) into patches; returns (patches (P, 3, 3), parent (P,)),
    each triangle's pieces together and in order (a triangle that needs no split as it
    is)."""
    longest = longest_edges(triangles) if longest is None else longest
    k = np.clip(np.ceil(longest / patch_size_m), 1, MAX_SPLIT).astype(np.int64)
    pieces = k * k
    offset = np.concatenate([[0], np.cumsum(pieces)])
    out = np.empty((int(offset[-1]), 3, 3))
    whole = np.flatnonzero(k == 1)
    out[offset[whole]] = triangles[whole]
    for split in np.unique(k[k > 1]):
        index = np.flatnonzero(k == split)
        template = _split_template(int(split))  # (s, 3, 2)
        v0 = triangles[index, 0][:, None, None]
        e1 = (triangles[index, 1] - triangles[index, 0])[:, None, None]
        e2 = (triangles[index, 2] - triangles[index, 0])[:, None, None]
        sub = v0 + template[None, ..., 0:1] * e1 + template[None, ..., 1:2] * e2
        out[(offset[index][:, None] + np.arange(template.shape[0])).reshape(-1)] = \
            sub.reshape(-1, 3, 3)
    return out, np.repeat(np.arange(triangles.shape[0]), pieces)


def _on_triangles(t: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Uniform points (..., 3) on triangles ``t`` (..., 3, 3) (broadcast) from unit-square
    points ``uv`` (..., 2)."""
    su = np.sqrt(uv[..., 0])
    b1, b2 = su * (1.0 - uv[..., 1]), su * uv[..., 1]
    return (t[..., 0, :] + b1[..., None] * (t[..., 1, :] - t[..., 0, :])
            + b2[..., None] * (t[..., 2, :] - t[..., 0, :]))


def normal_cells(normals: np.ndarray, cells: int = NORMAL_CELLS) -> np.ndarray:
    """(n,) int cell of unit ``normals`` (n, 3) on a cube map of ``cells x cells`` per face.

    The face is the normal's largest component (and its sign), the cell the other two
    divided by it; ``cells`` odd puts the axes at cell centres, so the normals of a
    wall, a floor or a desk top, however noisy, stay in one cell.
    """
    axis = np.argmax(np.abs(normals), axis=1)
    rows = np.arange(normals.shape[0])
    major = normals[rows, axis]
    u = normals[rows, (axis + 1) % 3] / np.abs(major)
    v = normals[rows, (axis + 2) % 3] / np.abs(major)
    i = np.clip(((u + 1.0) * 0.5 * cells).astype(np.int64), 0, cells - 1)
    j = np.clip(((v + 1.0) * 0.5 * cells).astype(np.int64), 0, cells - 1)
    face = 2 * axis + (major > 0)
    return (face * cells + i) * cells + j


def _pack_keys(columns: list) -> np.ndarray:
    """One int64 per row of non-negative int columns, or (n, k) rows where they do not fit
    in 63 bits (then np.unique sorts rows)."""
    bits = [max(1, int(c.max()).bit_length()) if c.size else 1 for c in columns]
    if sum(bits) > 63:
        return np.stack(columns, axis=1)
    key = np.zeros(columns[0].shape, np.int64)
    for c, b in zip(columns, bits, strict=True):
        key = (key << b) | c
    return key


def cluster_triangles(triangles, normals, material, one_sided, candidate, size: float):
    """(T,) int32 group of each triangle, groups numbered in the order of their first
    triangle: a candidate (T,) bool joins the others of its material, sidedness, voxel of
    side ``size`` (its centroid's) and normal cell (:func:`normal_cells`); any other
    triangle is a group of its own. With no two candidates together the groups are the
    triangles, in order."""
    T = triangles.shape[0]
    index = np.flatnonzero(candidate)
    group = np.arange(T, dtype=np.int64)
    if index.size > 1:
        chosen = triangles if index.size == T else triangles[index]
        centroid = chosen[:, 0] + chosen[:, 1]
        centroid += chosen[:, 2]
        centroid /= 3.0
        del chosen
        voxel = np.floor((centroid - centroid.min(axis=0)) / size).astype(np.int64)
        key = _pack_keys([material[index].astype(np.int64), one_sided[index].astype(np.int64),
                          normal_cells(normals[index]), voxel[:, 0], voxel[:, 1],
                          voxel[:, 2]])
        _, first, inverse = np.unique(key, axis=0 if key.ndim == 2 else None,
                                      return_index=True, return_inverse=True)
        group[index] = index[first][inverse.reshape(-1)]  # each candidate's first member
    # renumber the groups 0..G-1 by their first triangle
    is_first = group == np.arange(T)
    rank = np.cumsum(is_first) - 1
    return rank[group].astype(np.int32)


@dataclass
class Geometry:
    """Triangles as traced, with what each side of each one is (see the module docstring).

    Patches: ``patch_group`` (P,) names each patch's group of triangles (a front and a
    back patch of a two-sided group share it); a group's members are
    ``member_triangle[group_start[g]:group_start[g + 1]]``, with ``member_cdf`` their
    cumulative share of the group's area (the last is 1). ``patch_triangle`` is each
    patch's first member.
    """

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
    patch_group: np.ndarray
    patch_area: np.ndarray
    group_start: np.ndarray
    member_triangle: np.ndarray
    member_cdf: np.ndarray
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

    @property
    def patch_members(self) -> np.ndarray:
        """(P,) the number of triangles in each patch."""
        return np.diff(self.group_start)[self.patch_group]

    def patch_normals(self) -> np.ndarray:
        """(P, 3) unit normals of the patches' sides: a cluster's area-weighted mean."""
        normals = self.normals[self.patch_triangle] * self.patch_sign[:, None]
        many = np.flatnonzero(self.patch_members > 1)
        if many.size:
            groups = self.patch_group[many]
            starts, ends = self.group_start[groups], self.group_start[groups + 1]
            owner = np.repeat(np.arange(many.size), ends - starts)
            members = self.member_triangle[np.concatenate(
                [np.arange(a, b) for a, b in zip(starts, ends, strict=True)])]
            mean = np.zeros((many.size, 3))
            for axis in range(3):
                mean[:, axis] = np.bincount(owner, weights=self.normals[members, axis]
                                            * self.areas[members], minlength=many.size)
            mean *= self.patch_sign[many, None]
            normals[many] = mean / np.linalg.norm(mean, axis=1, keepdims=True)
        return normals

    def sample_patches(self, patches: np.ndarray, uv: np.ndarray):
        """Points on ``patches`` (m,) from unit-square points ``uv`` (m, k, 2), uniform in
        area over each patch's triangles: ``(points (m, k, 3), normals (m, k, 3), single
        (m,) bool)``, each point on one member triangle, with that triangle's normal (of
        the patch's side); ``single`` marks patches of one triangle, whose normals are all
        the same.

        The member is chosen by ``u`` against the members' cumulative area and ``u``
        rescaled within it, so stratified points stay stratified (and a patch of one
        triangle takes ``uv`` as it is).
        """
        groups = self.patch_group[patches]
        start = self.group_start[groups]
        count = self.group_start[groups + 1] - start
        single = count == 1
        sign = self.patch_sign[patches]
        m, k = uv.shape[:2]
        if single.all():  # one triangle a patch (a room of large triangles): no copy per point
            tri = self.member_triangle[start]
            normals = (self.normals[tri] * sign[:, None])[:, None]
            return (_on_triangles(self.triangles[tri][:, None], uv),
                    np.broadcast_to(normals, (m, k, 3)), single)
        points = np.empty((m, k, 3))
        normals = np.empty((m, k, 3))
        one = np.flatnonzero(single)
        if one.size:  # one triangle: the patch's corners, broadcast over its points
            tri = self.member_triangle[start[one]]
            points[one] = _on_triangles(self.triangles[tri][:, None], uv[one])
            normals[one] = (self.normals[tri] * sign[one, None])[:, None]
        many = np.flatnonzero(~single)
        if many.size:
            u = uv[many, :, 0]
            lo = start[many, None]
            hi = lo + count[many, None] - 1
            member = np.clip(np.searchsorted(self.member_keys, groups[many, None] + u,
                                             side="right"), lo, hi)
            below = np.where(member > lo, self.member_cdf[np.maximum(member - 1, 0)], 0.0)
            width = self.member_cdf[member] - below
            u = np.clip((u - below) / np.where(width > 0, width, 1.0), 0.0,
                        np.nextafter(1.0, 0.0))
            tri = self.member_triangle[member]  # (many, k)
            points[many] = _on_triangles(self.triangles[tri],
                                         np.stack([u, uv[many, :, 1]], axis=-1))
            normals[many] = self.normals[tri] * sign[many, None, None]
        return points, normals, single

    @cached_property
    def member_keys(self) -> np.ndarray:
        """(members,) float64 ``group + member_cdf``, sorted: a group's member is found by
        searching ``group + u``."""
        owner = np.repeat(np.arange(self.group_start.size - 1), np.diff(self.group_start))
        return owner + self.member_cdf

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
    M = len(scene.materials)
    # (triangles, material, one-sided, emitter) of each surface, then each area luminaire
    items = [(s.triangles, s.material, s.one_sided, -1) for s in scene.surfaces] + \
        [(lum.triangles(), np.full(2, M), True, index)
         for index, lum in enumerate(scene.luminaires) if isinstance(lum, AreaLuminaire)]
    items = [item for item in items if item[0].shape[0]]
    if not items:
        raise SceneError(f"scene {scene.name!r}: no surface and no area luminaire to trace")
    points = [item[0].reshape(-1, 3) for item in items]
    low = np.array([min(float(p[:, k].min()) for p in points) for k in range(3)])
    high = np.array([max(float(p[:, k].max()) for p in points) for k in range(3)])
    extent = float(np.linalg.norm(high - low))
    reach = max(extent, float(np.abs(np.concatenate([low, high])).max()))
    if not extent > 0:
        raise SceneError(f"scene {scene.name!r}: all vertices coincide")
    # float32 rays: offset origins well above the coordinates' rounding
    eps = 2e-5 * reach
    size = extent / patches_per_extent if patch_size_m is None else float(patch_size_m)
    if not size > 0:
        raise SceneError(f"patch size {patch_size_m!r}: expected a length > 0")
    reflectances = np.vstack([np.stack([m.reflectance for m in scene.materials]) if M else
                              np.zeros((0, 401)), np.zeros(401), np.ones(401)])

    # the surfaces' triangles in the scene's order, a split one's pieces in its place (so
    # patches keep their order when a surface is added), then the luminaires: the columns
    # are gathered as views and copied once, at the end
    ordered, lights = [], []
    for tris, material, one_sided, emitter in items:
        cross = _cross(tris)
        double_area = np.linalg.norm(cross, axis=1)
        usable = double_area > (1e-7 * extent) ** 2  # zero-area triangles carry nothing
        if not usable.all():
            tris, cross, double_area = tris[usable], cross[usable], double_area[usable]
            material = material[usable]
        n = tris.shape[0]
        if emitter >= 0:
            lights.append((tris, cross, double_area, material, np.ones(n, bool),
                           np.full(n, emitter), np.zeros(n, bool)))
            continue
        longest = longest_edges(tris)
        split = longest > size
        small = longest < CLUSTER_BELOW * size  # unsplit and short: clustered
        whole = (tris, cross, double_area, material, np.full(n, one_sided), np.full(n, -1),
                 small)
        if not split.any():
            ordered.append(whole)
            continue
        index = np.flatnonzero(split)
        cut, parent = subdivide(tris[index], size, longest[index])
        cut_cross = _cross(cut)
        cut_area = np.linalg.norm(cut_cross, axis=1)
        ok = cut_area > 0
        parent = parent[ok]
        m = parent.size
        pieces = (cut[ok], cut_cross[ok], cut_area[ok], material[index][parent],
                  np.full(m, one_sided), np.full(m, -1), np.zeros(m, bool))
        first_piece = np.searchsorted(parent, np.arange(index.size + 1))
        change = np.flatnonzero(split[1:] != split[:-1]) + 1
        bounds = np.concatenate([[0], change, [n]]).tolist()
        for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
            if split[lo]:  # a run of split triangles: their pieces, in order
                a, b = first_piece[np.searchsorted(index, [lo, hi])]
                ordered.append(tuple(column[a:b] for column in pieces))
            else:
                ordered.append(tuple(column[lo:hi] for column in whole))
    columns = [np.concatenate(column) for column in zip(*(ordered + lights), strict=True)]
    triangles, cross, double_area, material, one_sided, emitter, small = columns
    del columns, ordered, lights, items, points
    if triangles.shape[0] == 0:
        raise SceneError(f"scene {scene.name!r}: every triangle has zero area")
    # Embree builds its BVH (in C, the GIL released) while numpy forms the patches
    with ThreadPoolExecutor(1) as builder:
        tracer = builder.submit(RayTracer, triangles, threads)
        cross /= double_area[:, None]
        normals = cross
        areas = 0.5 * double_area
        reflects = (reflectances.max(axis=1) > 0)[material]
        group = cluster_triangles(triangles, normals, material, one_sided, small & reflects,
                                  size)
        patches = _patches(group, areas, reflects, one_sided)
        tracer = tracer.result()
    return Geometry(
        triangles=triangles, normals=normals, areas=areas, material=material,
        one_sided=one_sided, emitter=emitter, **patches, reflectances=reflectances,
        material_names=tuple(m.name for m in scene.materials), eps=eps, extent=extent,
        tracer=tracer)


def _cross(triangles: np.ndarray) -> np.ndarray:
    """(T, 3) ``(v1 - v0) x (v2 - v0)`` (as ``np.cross`` gives it, with fewer temporaries)."""
    a = triangles[:, 1] - triangles[:, 0]
    b = triangles[:, 2] - triangles[:, 0]
    out = np.empty_like(a)
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        np.subtract(a[:, j] * b[:, k], a[:, k] * b[:, j], out=out[:, i])
    return out


def _patches(group, areas, reflects, one_sided) -> dict:
    """The patch fields of :class:`Geometry` from each triangle's group (T,): a group's
    front is a patch where it reflects, its back too where it is two-sided; fronts first,
    each in group order (so with one triangle a group, patches follow triangles)."""
    G = int(group.max()) + 1 if group.size else 0
    member = np.argsort(group, kind="stable").astype(np.int32)
    count = np.bincount(group, minlength=G)
    start = np.concatenate([[0], np.cumsum(count)])
    first = member[start[:-1]]
    group_area = np.bincount(group, weights=areas, minlength=G)
    running = np.cumsum(areas[member])
    before = np.concatenate([[0.0], running[start[1:-1] - 1]])
    owner = np.repeat(np.arange(G), count)
    cdf = (running - before[owner]) / group_area[owner]
    cdf[start[1:] - 1] = 1.0
    has_front = reflects[first]
    has_back = has_front & ~one_sided[first]
    count_front = int(has_front.sum())
    front_of = np.where(has_front, np.cumsum(has_front) - 1, -1).astype(np.int32)
    back_of = np.where(has_back, count_front + np.cumsum(has_back) - 1, -1).astype(np.int32)
    patch_group = np.concatenate([np.flatnonzero(has_front), np.flatnonzero(has_back)])
    return {"front_patch": front_of[group], "back_patch": back_of[group],
            "patch_triangle": first[patch_group].astype(np.int64),
            "patch_sign": np.concatenate([np.ones(count_front), -np.ones(int(has_back.sum()))]),
            "patch_group": patch_group.astype(np.int32), "patch_area": group_area[patch_group],
            "group_start": start.astype(np.int64), "member_triangle": member,
            "member_cdf": cdf}
