"""A full-spectrum path tracer: the interreflected light at 1 nm, for validation.

From a point ``x_0`` each path bounces diffusely (cosine-weighted, so the
Lambertian throughput of a bounce off material ``m`` is ``rho_m(l)``); at
each vertex ``x_k`` the direct light is sampled with a shadow ray (next
event estimation), and Russian roulette ends paths after the second
bounce with survival ``max_l rho_m(l)``. The interreflected irradiance at
``x_0`` per unit emitted spectrum is then

    E_ind(l) = mean over paths of sum_k w_k g_k prod_{i <= k} rho_{m_i}(l)

with ``g_k`` the direct irradiance per unit spectrum at ``x_k`` and ``w_k``
the roulette weight. No wavelength is sampled: the product of reflectances
depends only on how often each material was met, so paths are tallied by
that multiset and the spectra formed once per multiset. The result is exact
at 1 nm, with Monte Carlo noise but no band error and no colour noise.

References
----------
Pharr, M., Jakob, W., Humphreys, G. (2023). Physically Based Rendering, 4th
ed., ch. 13 (path tracing, Russian roulette).
"""

from __future__ import annotations

import numpy as np
from scipy import sparse

from sim.render.geometry import Geometry
from sim.render.lights import direct_irradiance
from sim.render.sampling import cosine_hemisphere, to_world


class PathIndirect:
    """The interreflected light of every component by path tracing, at 1 nm."""

    name = "pathtrace"

    def __init__(self, geometry: Geometry, scene, components, settings, bands, keep, rng,
                 progress=None, glossy=None):
        self.geometry, self.scene, self.components = geometry, scene, components
        self.max_depth = int(settings.max_depth)
        self.stats: dict = {"paths": 0}
        rho = geometry.reflectances
        self.rho = rho
        self.survival = np.clip(rho.max(axis=1), 0.0, 1.0)
        self.M = len(geometry.material_names)

    def __call__(self, points, normals, rays: int, rng, owner=None, owners: int = 0,
                 local=None, pick=None):
        """As :meth:`RadiosityIndirect.__call__` (``local`` and ``pick`` are not used: paths
        draw their own directions)."""
        out = self._at_points(points, normals, rays, rng)
        if owner is None:
            return out
        sums = sparse.csr_matrix((np.ones(len(owner)), (owner, np.arange(len(owner)))),
                                 shape=(int(owners), len(owner)))
        return [np.asarray(sums @ values) for values in out]

    def _at_points(self, points, normals, rays: int, rng):
        n = points.shape[0]
        K = len(self.components)
        if n == 0:
            return [np.zeros((0, self.rho.shape[1])) for _ in range(K)]
        geometry = self.geometry
        count = n * rays
        owner = np.repeat(np.arange(n), rays)
        position = np.repeat(points, rays, axis=0)
        normal = np.repeat(normals, rays, axis=0)
        weight = np.ones(count)
        counts = np.zeros((count, max(self.M, 1)), np.uint8)
        alive = np.arange(count)
        tallies_owner, tallies_counts, tallies_g = [], [], []
        for depth in range(1, self.max_depth + 1):
            if alive.size == 0:
                break
            local = cosine_hemisphere(rng.random((alive.size, 2)))
            directions = to_world(local, normal[alive])
            origins = position[alive] + geometry.eps * normal[alive]
            prim, _, u, v = geometry.tracer.intersect(origins, directions)
            patch, material, _, facing = geometry.resolve(prim, directions)
            reflects = (prim >= 0) & (material < self.M)
            alive, material, facing = alive[reflects], material[reflects], facing[reflects]
            if alive.size == 0:
                break
            hit = geometry.hit_points(prim[reflects], u[reflects], v[reflects])
            counts[alive, material] += 1
            g = np.stack([direct_irradiance(geometry, self.scene, comp, hit, facing, 1, rng,
                                            analytic=False)
                          for comp in self.components], axis=1)
            tallies_owner.append(owner[alive])
            tallies_counts.append(counts[alive].copy())
            tallies_g.append(g * weight[alive, None])
            position[alive], normal[alive] = hit, facing
            if depth >= 2:
                p = self.survival[material]
                survive = rng.random(alive.size) < p
                weight[alive[survive]] /= p[survive]
                alive = alive[survive]
        self.stats["paths"] += count
        if not tallies_owner:
            return [np.zeros((n, self.rho.shape[1])) for _ in range(K)]
        owners = np.concatenate(tallies_owner)
        multisets, which = np.unique(np.concatenate(tallies_counts), axis=0, return_inverse=True)
        which = which.reshape(-1)
        g = np.concatenate(tallies_g) / rays
        products = np.ones((multisets.shape[0], self.rho.shape[1]))
        for m in range(self.M):
            powers = multisets[:, m]
            if powers.any():
                products *= self.rho[m][None, :] ** powers[:, None]
        out = []
        for k in range(K):
            tally = sparse.csr_matrix((g[:, k], (owners, which)),
                                      shape=(n, multisets.shape[0]))
            out.append(np.asarray(tally @ products))
        return out
