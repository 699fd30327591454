"""A refinement of the final gather where radiosity varies: near concave contacts.

Radiosity holds one exitance ``B`` per patch. The final gather at a pixel's point ``x``
reads, for each of its rays, the ``B`` of the patch the ray lands on: good where that patch
is small as seen from ``x``, wrong where ``x`` stands next to it, as on the floor where a
block stands on it or on a wall where it meets the floor. There the patch's ``B`` averages
a darkening (the corner's own shadow, the block's, the hemisphere half filled by the other
surface) over a patch as large as the distance to it, and the gather sees the corner too
bright (the block's foot in the Cornell box up to 18 % in Y at ``normal``,
docs/benchmarks.md).

So the patches by a contact (a surface within :data:`NEAR_PATCHES` patch sizes of one of
their probe points, :func:`probe_contacts`) get cells: the patch's triangle split ``k x k``
(:data:`CELLS_PER_SIDE`), each cell with its own direct light (shadow rays from a few
stratified points, each component's, per unit spectrum as the patches' own) and a gather
from the same points over the patches' ``B`` and the cells' own, iterated a few times: a
finer radiosity, local to the contacts (discontinuity-driven subdivision, Cohen and Wallace
1993, ch. 8, with the cells solved against the coarse solution, not in it). A cell under a
block is dark and never seen, so a floor patch the block stands on no longer lends its
hidden part to the visible one. In the final gather, a ray that lands within that distance
on a contact patch reads the cell it landed in instead of the patch's constant ``B``; the
test needs each ray's hit distance and barycentrics, which the gather's kernel does not
return, so the rays of the points in a voxel near a contact (:attr:`ContactRefinement.voxels`)
are traced once more, to that distance only. It is linear in each component's spectrum
(``rho`` band-averaged as in the solve) and deterministic: its draws come from a child of
the solve's generator (:func:`child`), so every other draw is what it is without the
refinement; the gather's lookups draw nothing.

References
----------
Cohen, M. F., Wallace, J. R. (1993). Radiosity and Realistic Image Synthesis. Academic
Press.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse

from sim.render.geometry import Geometry
from sim.render.lights import direct_irradiance
from sim.render.raytrace import gather_rays
from sim.render.sampling import cosine_hemisphere, frames_f32, stratified
from sim.render.sparse import csr_times_dense

NEAR_PATCHES = 1.0
"""A gather ray is near when it lands within this many patch sizes of its origin: where its
patch is larger than its distance, the patch's constant ``B`` stands for a region that the
point sees at very different angles (one patch: the two rows of patches along a contact's
edge; half a patch left the Cornell box's block foot at ΔE00 1.3)."""
CELLS_PER_SIDE = 3
"""A contact patch's cells: its triangle split ``k x k`` (``k`` this), ``k^2`` cells."""
CELL_POINTS = 3
"""Stratified points per cell, each with its shadow and gather rays."""
CELL_GATHER_RAYS = 16
"""Cosine-weighted gather rays per cell point."""
CELL_SHADOW_RAYS = 4
"""Shadow rays per area luminaire per cell point."""
CELL_BOUNCES = 4
"""Jacobi iterations of the cells' exitance, from the patches' ``B`` (a cell's rays reach
other cells with about a third of their weight, times ``rho``: 4 leave some 0.3 % of the
first correction)."""
VOXEL_SHARE = 0.25
"""The side of the voxels that mark where a pixel's gather can land near, as a share of the
near distance: smaller voxels mark a narrower band around each contact."""
PROBE_POINTS = 8
"""Stratified points per patch whose short probe rays find the patches near a contact."""
PROBE_RAYS = 8
"""Cosine-weighted probe directions per probe point."""


def probe_contacts(geometry: Geometry, reach: float, rng: np.random.Generator):
    """``(points (P * PROBE_POINTS, 3), distance (P * PROBE_POINTS,))``: points of every patch
    and the nearest surface a short probe ray from each finds (``inf``: none within
    ``reach``)."""
    P = geometry.patch_count
    uv = stratified(P, PROBE_POINTS, rng)
    points, normals, _ = geometry.sample_patches(np.arange(P), uv)
    points = points.reshape(-1, 3)
    normals = np.ascontiguousarray(normals.reshape(-1, 3))
    local = cosine_hemisphere(stratified(1, PROBE_RAYS, rng)).astype(np.float32)
    origins = (points + geometry.eps * normals).astype(np.float32)
    ray_o, ray_d = gather_rays(origins, frames_f32(normals), local,
                               np.zeros(points.shape[0], np.int64))
    prim, t, _, _ = geometry.tracer.intersect(ray_o, ray_d, np.float32(reach))
    distance = np.where(prim >= 0, t, np.inf).reshape(-1, PROBE_RAYS).min(axis=1)
    return points, distance


def voxel_keys(points: np.ndarray, geometry: Geometry, cell: float) -> np.ndarray:
    """(n,) int64 key of the voxel of side ``cell`` each point (n, 3) lies in."""
    low = -geometry.extent - cell  # every point lies within the extent of the origin's box
    index = np.floor((np.asarray(points, np.float64) - low) / cell).astype(np.int64)
    span = int(np.ceil(2 * (geometry.extent + cell) / cell)) + 2
    return (index[:, 0] * span + index[:, 1]) * span + index[:, 2]


def cell_of(u: np.ndarray, v: np.ndarray, k: int) -> np.ndarray:
    """(n,) the cell of barycentrics ``u, v`` on a triangle split ``k x k``: ``2 (i k + j) +
    upper``, ``i, j`` the grid square and ``upper`` the half beyond its diagonal."""
    su = np.clip(np.asarray(u, np.float64) * k, 0.0, k - 1e-9)
    sv = np.clip(np.asarray(v, np.float64) * k, 0.0, k - 1e-9)
    i, j = np.floor(su).astype(np.int64), np.floor(sv).astype(np.int64)
    upper = ((su - i) + (sv - j) > 1.0) & (i + j <= k - 2)
    return 2 * (i * k + j) + upper


def cell_corners(k: int) -> tuple[np.ndarray, np.ndarray]:
    """``(cells (k^2,) indices as :func:`cell_of` numbers them, corners (k^2, 3, 2) in
    barycentrics u, v)``: the cells of a triangle split ``k x k``."""
    cells, corners = [], []
    for i in range(k):
        for j in range(k - i):
            cells.append(2 * (i * k + j))
            corners.append([(i, j), (i + 1, j), (i, j + 1)])
            if i + j <= k - 2:
                cells.append(2 * (i * k + j) + 1)
                corners.append([(i + 1, j), (i + 1, j + 1), (i, j + 1)])
    return np.asarray(cells), np.asarray(corners, np.float64) / k


class ContactRefinement:
    """The exitance of cells of the patches near a contact, and the near rays that see them.

    ``rho`` (P, nb) are the patches' band-averaged reflectances, ``B_ext`` (P + 1, K nb) the
    gather's table (each component's ``B`` side by side, a zero row for a miss), ``size``
    the patch size the scene was compiled with.
    """

    def __init__(self, geometry: Geometry, scene, components, rho: np.ndarray,
                 B_ext: np.ndarray, size: float, rng: np.random.Generator):
        self.geometry = geometry
        self.reach = NEAR_PATCHES * size
        self.k = CELLS_PER_SIDE
        # a pixel's point lies within a voxel diagonal of the probe points of its voxel
        self.cell = VOXEL_SHARE * self.reach
        rng = child(rng)
        P = geometry.patch_count
        points, distance = probe_contacts(geometry, self.reach + np.sqrt(3.0) * self.cell,
                                          rng)
        self.voxels = np.unique(voxel_keys(points[np.isfinite(distance)], geometry,
                                           self.cell))
        contact = (distance < self.reach).reshape(P, PROBE_POINTS).any(axis=1) \
            & (geometry.patch_members == 1)
        self.contact = np.flatnonzero(contact)
        # each contact patch's place among them, -1 for the others
        self.slot = np.full(P + 1, -1, np.int64)
        self.slot[self.contact] = np.arange(self.contact.size)
        self.B_cells = self._solve_cells(scene, components, np.asarray(rho, np.float32),
                                         B_ext, rng)
        self.stats = {"contact_patches": int(self.contact.size),
                      "cells": int(self.B_cells.shape[0]), "near_rays": 0,
                      "candidate_points": 0}

    def _solve_cells(self, scene, components, rho, B_ext, rng) -> np.ndarray:
        """(contact patches * 2 k^2, K nb) float32: each cell's exitance, from its own direct
        light and a gather over the patches' ``B`` and the cells' own (rows of the numbers
        :func:`cell_of` gives no cell stay zero)."""
        g = self.geometry
        k, C = self.k, self.contact.size
        slots = 2 * k * k
        K_nb = B_ext.shape[1]
        nb = rho.shape[1]
        if C == 0:
            return np.zeros((0, K_nb), np.float32)
        cells, corners = cell_corners(k)
        tri = g.patch_triangle[self.contact]  # each contact patch is one triangle
        sign = g.patch_sign[self.contact]
        n_cells = cells.size
        # CELL_POINTS stratified points in each cell, in the patch triangle's barycentrics
        uv = stratified(C * n_cells, CELL_POINTS, rng).reshape(C, n_cells, CELL_POINTS, 2)
        su = np.sqrt(uv[..., 0])
        b1, b2 = su * (1.0 - uv[..., 1]), su * uv[..., 1]
        c = corners[None, :, None]  # (1, n_cells, 1, 3, 2)
        bary = c[..., 0, :] + b1[..., None] * (c[..., 1, :] - c[..., 0, :]) \
            + b2[..., None] * (c[..., 2, :] - c[..., 0, :])  # (C, n_cells, M, 2)
        t = g.triangles[tri][:, None, None]  # (C, 1, 1, 3, 3)
        u, v = bary[..., 0:1], bary[..., 1:2]
        points = ((1.0 - u - v) * t[..., 0, :] + u * t[..., 1, :] + v * t[..., 2, :])
        points = points.reshape(-1, 3)
        normals = np.broadcast_to((g.normals[tri] * sign[:, None])[:, None, None],
                                  (C, n_cells, CELL_POINTS, 3)).reshape(-1, 3)
        normals = np.ascontiguousarray(normals)
        owner = (np.arange(C)[:, None] * slots + cells[None, :]).repeat(CELL_POINTS, axis=1)
        owner = owner.reshape(-1)
        # direct light per point, each component's, then each cell's mean
        direct = np.stack([direct_irradiance(g, scene, comp, points, normals,
                                             CELL_SHADOW_RAYS, rng)
                           for comp in components], axis=1)  # (n, K)
        E = np.stack([np.bincount(owner, weights=d, minlength=C * slots)
                      for d in direct.T], axis=1) / CELL_POINTS
        # the gather's rays: a hit on a contact patch reads its cell, any other its patch
        origins = (points + g.eps * normals).astype(np.float32)
        local = cosine_hemisphere(stratified(points.shape[0], CELL_GATHER_RAYS, rng))
        ray_o, ray_d = gather_rays(origins, frames_f32(normals), local.astype(np.float32),
                                   None)
        prim, _, hu, hv = g.tracer.intersect(ray_o, ray_d)
        patch, _, _, _ = g.resolve(prim, ray_d)
        P = g.patch_count
        column = np.where(patch >= 0, patch, P).astype(np.int64)
        on_cell = self.slot[column] >= 0
        column[on_cell] = (P + 1 + self.slot[column[on_cell]] * slots
                           + cell_of(hu[on_cell], hv[on_cell], k))
        rows = np.repeat(owner, CELL_GATHER_RAYS)
        H = sparse.csr_matrix((np.full(rows.size, 1.0 / (CELL_POINTS * CELL_GATHER_RAYS),
                                       np.float32), (rows, column)),
                              shape=(C * slots, P + 1 + C * slots))
        rho_cells = np.tile(rho[np.repeat(self.contact, slots)], (1, K_nb // nb))
        E_bands = np.repeat(E, nb, axis=1).astype(np.float32)
        B = np.repeat(B_ext[self.contact], slots, axis=0)  # start from the patches' B
        table = np.vstack([B_ext, B])
        for _ in range(CELL_BOUNCES):
            table[P + 1:] = rho_cells * (E_bands + csr_times_dense(H, table))
        return table[P + 1:]

    def candidates(self, points: np.ndarray) -> np.ndarray:
        """Indices of the points (n, 3) in a contact voxel."""
        if self.voxels.size == 0 or self.contact.size == 0:
            return np.zeros(0, np.int64)
        keys = voxel_keys(points, self.geometry, self.cell)
        found = np.minimum(np.searchsorted(self.voxels, keys), self.voxels.size - 1)
        return np.flatnonzero(self.voxels[found] == keys)

    def near_rays(self, origins, frames, local, pick):
        """The near rays of the gather from ``origins`` (n, 3) float32 in ``frames`` (n, 3, 3)
        along ``local[pick]`` (or ``local`` (n, rays, 3) with ``pick`` None) that land on a
        contact patch: ``(ray (m,) flat index point * rays + j, B (m, K nb) float32)``, ``B``
        the exitance of the cell each landed in."""
        rays = local.shape[1]
        empty = (np.zeros(0, np.int64), np.zeros((0, self.B_cells.shape[1]), np.float32))
        points = self.candidates(origins)
        if points.size == 0:
            return empty
        self.stats["candidate_points"] += int(points.size)
        chosen = local[pick[points]] if pick is not None else local[points]
        ray_o, ray_d = gather_rays(origins[points], frames[points], chosen, None)
        prim, _, u, v = self.geometry.tracer.intersect(ray_o, ray_d, np.float32(self.reach))
        patch, _, _, _ = self.geometry.resolve(prim, ray_d)
        slot = self.slot[np.where(patch >= 0, patch, self.geometry.patch_count)]
        hit = np.flatnonzero(slot >= 0)
        if hit.size == 0:
            return empty
        self.stats["near_rays"] += int(hit.size)
        ray = (points[hit // rays] * rays + hit % rays).astype(np.int64)
        cell = slot[hit] * 2 * self.k * self.k + cell_of(u[hit], v[hit], self.k)
        return ray, self.B_cells[cell]


def child(rng: np.random.Generator) -> np.random.Generator:
    """A generator of its own, spawned from ``rng``'s seed sequence (which leaves ``rng``'s
    stream as it is), or seeded by one draw of ``rng`` where it has none."""
    seeds = getattr(rng.bit_generator, "seed_seq", None)
    if isinstance(seeds, np.random.SeedSequence):
        return np.random.default_rng(seeds.spawn(1)[0])
    return np.random.default_rng(int(rng.integers(1 << 62)))


def near_sums(ray: np.ndarray, B: np.ndarray, rays: int, rows: int, owner=None) -> np.ndarray:
    """(rows, K * nb) the near rays' ``B`` (m, K * nb) summed per point (``ray // rays``) or
    per owner of the point, each weighted ``1 / rays`` as the gather weighs a ray."""
    point = ray // rays
    row = point if owner is None else np.asarray(owner)[point]
    weights = sparse.csr_matrix((np.full(ray.size, 1.0 / rays, np.float32),
                                 (row, np.arange(ray.size))), shape=(rows, ray.size))
    return np.asarray(weights @ B, np.float32)
