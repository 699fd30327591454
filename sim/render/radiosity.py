"""Radiosity with form factors cast through Embree, gathered at pixels and sensors.

Steps (Cohen and Wallace 1993, ch. 3-4, for the method; the form factors
here are Monte Carlo estimates, as in hemisphere ray casting):

1. each patch ``i`` casts ``n`` cosine-weighted rays from stratified points;
   the fraction landing on patch ``j`` is the form factor ``F_ij`` (rows sum
   to the fraction of the hemisphere that meets a reflecting patch);
2. direct irradiance ``E_i`` per unit spectrum, the patch mean of one
   stratified shadow ray per point (area luminaires) or per point (points);
3. per band ``b``, Jacobi iteration of ``B = rho_b (E + F B)`` (``B`` the
   reflected exitance, band-averaged ``rho_b``), stopped when the last
   bounce adds less than ``bounce_tolerance`` of the total, with the
   geometric tail of the remaining bounces added from the ratio of the last
   two increments;
4. at a pixel's or sensor's point, a final gather of cosine-weighted rays
   averages the ``B`` of the patches they hit: the interreflected
   irradiance per band, ``E_ind = mean(B_hit)`` (the cosine-weighted
   estimator of ``integral L cos domega`` with ``L = B / pi``).

The direct light never enters the band approximation: it is added at 1 nm
by the caller.

References
----------
Cohen, M. F., Wallace, J. R. (1993). Radiosity and Realistic Image
Synthesis. Academic Press.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import sparse

from sim.render.geometry import Geometry
from sim.render.glossy import ExtendedFormFactors, through_glossy
from sim.render.lights import direct_irradiance, quad_samples
from sim.render.refinement import ContactRefinement, near_sums
from sim.render.sampling import SampleSets, cosine_hemisphere, frames_f32, stratified
from sim.render.scene import AreaLuminaire
from sim.render.sparse import csr_times_dense


@dataclass
class RadiosityField:
    """The solved radiosity of one component: per patch, per kept band."""

    B: np.ndarray  # (P, nb) reflected exitance per unit spectrum
    E_direct: np.ndarray  # (P,) direct irradiance per unit spectrum
    iterations: int
    tail_fraction: float
    gather: object = field(default=None, repr=False)  # X -> F @ X

    @property
    def E_total(self) -> np.ndarray:
        """(P, nb) direct + interreflected irradiance, ``E + F B`` (formed when asked)."""
        return self.E_direct[:, None] + self.gather(self.B)


DIRECT_POINTS = 32
"""Points per patch of its direct light (each with form_factor_rays / 32 shadow rays)."""


PARTS_MULTIPLE = 8
"""Jobs come in multiples of this (the most threads a tracer uses), equal in size: no
thread is left with a remnant while the others wait, and the jobs (whose random draws
are seeded by their place) do not depend on the thread count."""


def _parts(n: int, size: int) -> list[slice]:
    """Equal slices of at most about ``size`` items, a multiple of :data:`PARTS_MULTIPLE`
    of them (fewer only when ``n`` is smaller)."""
    count = max(1, -(-n // max(1, size)))
    count = -(-count // PARTS_MULTIPLE) * PARTS_MULTIPLE
    bounds = np.linspace(0, n, count + 1).astype(int)
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]


def form_factors(geometry: Geometry, rays: int, rng: np.random.Generator,
                 keep_points: int = DIRECT_POINTS):
    """(F (P, P) CSR, points (P, keep_points, 3), normals (P, keep_points, 3)) by
    cosine-weighted rays from stratified points of each patch; ``points`` are the first
    (spread-out) origins of each patch and ``normals`` the normals of the triangles they
    lie on.

    Points and directions come from shared stratified sets
    (:class:`~sim.render.sampling.SampleSets`), one drawn at random per patch; a point of
    a cluster lies on one of its triangles (:meth:`Geometry.sample_patches
    <sim.render.geometry.Geometry.sample_patches>`) and its ray leaves in that triangle's
    frame. The patches are traced in jobs on the tracer's threads, each job building its
    CSR rows straight from its rays (a patch's rays are consecutive).
    """
    P = geometry.patch_count
    frames = frames_f32(geometry.patch_normals())
    sets = SampleSets(1, rays, rng, count=min(1024, max(P, 1)))
    uv = sets.uv[:, 0]  # (K, rays, 2)
    local = sets.cosine_directions()[:, 0]  # (K, rays, 3)
    pick = rng.integers(0, sets.count, P)
    keep = min(rays, keep_points)
    parts = _parts(P, max(1, (1 << 17) // rays))
    eps = geometry.eps
    identity = np.eye(3, dtype=np.float32)

    def job(part):
        k = pick[part]
        points, normals, single = geometry.sample_patches(np.arange(part.start, part.stop),
                                                          uv[k])
        origins = (points + eps * normals).astype(np.float32)
        if single.all():  # each patch one triangle: its frame, turned in the kernel
            hit = geometry.tracer.gather(origins, frames[part], local, k,
                                         geometry.side_patches, P)
            return _csr_rows(hit, P), points[:, :keep], normals[:, :keep]
        hit = np.empty(k.shape + (rays,), np.int32)
        one = np.flatnonzero(single)
        if one.size:  # the frame of the patch's triangle, turned in the kernel
            hit[one] = geometry.tracer.gather(origins[one], frames[part][one], local, k[one],
                                              geometry.side_patches, P)
        many = np.flatnonzero(~single)
        if many.size:  # each ray in its own triangle's frame, turned here
            turned = np.einsum("ni,nij->nj", local[k[many]].reshape(-1, 3),
                               frames_f32(normals[many].reshape(-1, 3)))
            hit[many] = geometry.tracer.gather(
                origins[many], np.broadcast_to(identity, (many.size, 3, 3)),
                turned.reshape(many.size, rays, 3), None, geometry.side_patches, P)
        return _csr_rows(hit, P), points[:, :keep], normals[:, :keep]

    results = geometry.tracer.map_parallel(job, parts)
    counts, columns, values = (np.concatenate([r[0][i] for r in results]) for i in range(3))
    F = sparse.csr_matrix((values, columns, np.concatenate([[0], np.cumsum(counts)])),
                          shape=(P, P))
    F.has_sorted_indices = True  # and no duplicates: _csr_rows made them so
    return (F, np.concatenate([r[1] for r in results]),
            np.concatenate([r[2] for r in results]))


def _csr_rows(hit: np.ndarray, P: int):
    """CSR rows of form factors from each patch's hits (m, rays), ``P`` for a miss: per row
    its entry count, then the sorted patches hit and the share of rays that hit each."""
    m, rays = hit.shape
    ordered = np.sort(hit, axis=1)
    new = np.ones(ordered.shape, bool)
    np.not_equal(ordered[:, 1:], ordered[:, :-1], out=new[:, 1:])
    starts = np.flatnonzero(new)
    lengths = np.diff(np.append(starts, ordered.size))
    columns = ordered.reshape(-1)[starts]
    kept = columns < P
    counts = np.bincount(starts[kept] // rays, minlength=m)
    return counts, columns[kept].astype(np.int32), lengths[kept] / rays


def solve_field(F, E_direct: np.ndarray, rho: np.ndarray, areas: np.ndarray,
                tolerance: float, max_iterations: int = 2000, matmul=None) -> RadiosityField:
    """Jacobi iteration of ``B = rho (E + F B)`` for every band at once (see step 3): the
    one-component case of :func:`solve_fields`."""
    return solve_fields(F, np.asarray(E_direct)[:, None], rho, areas, tolerance,
                        max_iterations, matmul)[0]


def solve_fields(F, E_direct: np.ndarray, rho: np.ndarray, areas: np.ndarray,
                 tolerance: float, max_iterations: int = 2000, matmul=None, E_bands=None
                 ) -> list[RadiosityField]:
    """Jacobi iteration of ``B_k = rho (E_k + F B_k)`` for every component ``k`` (the
    columns of ``E_direct`` (P, K)) and band at once: the components are right-hand sides
    of one solve, each bounce one product ``F @ X`` with X (P, active components x bands).

    ``matmul(X)`` computes ``F @ X`` (default: the sparse product itself). Each bounce
    is carried in float32 (relative rounding ~1e-7 per bounce, far below any tolerance
    used) and summed in float64; the sums over patches that stop the iteration use
    ``weight @ step``, one product per component and bounce. A component leaves the
    iteration at its own stop (the last bounce under ``tolerance`` of its light in every
    band), so it is what solving it alone gives, bit for bit: the product's columns do
    not depend on one another, and the others iterate on without it.

    ``E_bands`` (P, K, nb), optional: direct light per band added to ``E_direct`` (the
    light reaching a patch through glossy chains, :mod:`sim.render.glossy`).
    """
    matmul = matmul or (lambda X: F @ X)
    E_direct = np.asarray(E_direct, np.float64)
    P, K = E_direct.shape
    rho32 = np.asarray(rho, np.float32)
    nb = rho32.shape[1]
    weight = np.asarray(areas, np.float64)
    first = [(rho * E_direct[:, k:k + 1]).astype(np.float32) for k in range(K)]
    if E_bands is not None:
        first = [(rho * (E_direct[:, k:k + 1] + E_bands[:, k])).astype(np.float32)
                 for k in range(K)]
    totals = [b.astype(np.float64) for b in first]  # each component's own, (P, nb)
    references = [weight @ t for t in totals]
    previous: list = [None] * K
    tails, stopped = [0.0] * K, [0] * K
    active = list(range(K))
    X = np.ascontiguousarray(np.stack(first, axis=1)).reshape(P, K * nb)
    for iteration in range(1, max_iterations + 1):
        steps = matmul(X).reshape(P, len(active), nb)  # the next bounce of each
        steps *= rho32[:, None, :]
        going = []
        for j, k in enumerate(active):
            step = steps[:, j]
            totals[k] += step
            size = weight @ step
            references[k] = references[k] + size
            if np.all(size <= tolerance * np.where(references[k] > 0, references[k], 1.0)):
                stopped[k] = iteration
                if previous[k] is not None:
                    with np.errstate(divide="ignore", invalid="ignore"):
                        ratio = np.where(previous[k] > 0, size / previous[k], 0.0)
                    ratio = np.clip(ratio, 0.0, 0.999)
                    extra = step * (ratio / (1.0 - ratio))
                    totals[k] += extra
                    tails[k] = float((weight @ extra).sum()
                                     / max((weight @ totals[k]).sum(), 1e-300))
                continue
            previous[k] = size
            going.append(j)
        if not going:
            break
        if len(going) == len(active):
            X = steps.reshape(P, -1)
        else:
            X = np.ascontiguousarray(steps[:, going]).reshape(P, -1)
            active = [active[j] for j in going]
    for k in active:  # max_iterations reached
        stopped[k] = stopped[k] or max_iterations
    return [RadiosityField(totals[k], E_direct[:, k], stopped[k], tails[k], matmul)
            for k in range(K)]


class RadiosityIndirect:
    """The interreflected light of every component, by radiosity and final gather."""

    name = "radiosity"

    def __init__(self, geometry: Geometry, scene, components, settings, bands, keep, rng,
                 progress=None, glossy=None):
        self.geometry = geometry
        self.stats: dict = {"patches": int(geometry.patch_count)}
        P = geometry.patch_count
        nb = int(keep.sum())
        self.fields = []
        self.bands = nb
        self.refinement = None
        if P == 0:
            self.B_ext = np.zeros((1, len(components) * nb), np.float32)
            return
        rays = settings.form_factor_rays
        seed = int(rng.integers(1 << 62))
        F, points, point_normals = form_factors(geometry, rays, rng, DIRECT_POINTS)
        self.stats["form_factor_rays"] = int(P * rays)
        self.stats["clusters"] = int((geometry.patch_members > 1).sum())
        rho = bands.average(geometry.reflectances[geometry.material[geometry.patch_triangle]])
        rho = rho[:, keep]
        extended = None
        if glossy is not None:  # the diffuse base only; the rest by rays (sim.render.glossy)
            rho = rho * glossy.albedo_scale[geometry.material[geometry.patch_triangle]][:, None]
            extended = ExtendedFormFactors(glossy, components, settings.glossy_patch_rays, rng)
            self.stats["extended_form_factors"] = extended.entries
        areas = geometry.patch_area
        bounds = np.linspace(0, P, max(1, geometry.tracer.threads) + 1).astype(int)
        blocks = [F[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]
        F32 = [block.astype(np.float32) for block in blocks]
        self.stats["form_factor_bytes"] = int(sum(
            b.data.nbytes + b.indices.nbytes + b.indptr.nbytes for b in blocks + F32))

        def matmul(X):  # F @ X by row blocks on the tracer's threads (float32 for bounces)
            parts = F32 if X.dtype == np.float32 else blocks
            out = np.vstack(geometry.tracer.map_parallel(
                lambda block: csr_times_dense(block, X), parts))
            if extended is not None:  # + G X, the exitance seen through glossy chains
                out += extended.apply(X)
            return out

        # direct light per patch: the mean over the first (spread-out) points of each
        # patch's stratified set, a few stratified shadow rays each
        spots = points.shape[1]
        flat = np.ascontiguousarray(points).reshape(-1, 3)
        flat_normals = np.ascontiguousarray(point_normals).reshape(-1, 3)
        shadow = max(1, rays // spots)
        sets = SampleSets(1, shadow, rng)
        on_lights = {i: quad_samples(lum.corners, sets.uv[:, 0])
                     for i, lum in enumerate(scene.luminaires) if isinstance(lum, AreaLuminaire)}

        def direct(part, comp):
            pick = sets.pick(part.stop - part.start, 0, np.random.default_rng([seed, part.start]))
            samples = {i: (on_lights[i][0][pick], on_lights[i][1][pick])
                       for i in comp.luminaires if i in on_lights}
            return direct_irradiance(geometry, scene, comp, flat[part], flat_normals[part],
                                     shadow, None, light_samples=samples)

        # every component's direct light (the shadow rays are per luminaire), then all of
        # them as right-hand sides of one solve
        E = np.stack([np.concatenate(geometry.tracer.map_parallel(
            lambda part, comp=comp: direct(part, comp),
            _parts(flat.shape[0], 1 << 15))).reshape(P, spots).mean(axis=1)
            for comp in components], axis=1)
        E_bands = None if extended is None else extended.E_via
        self.fields = solve_fields(F, E, rho, areas, settings.bounce_tolerance, matmul=matmul,
                                   E_bands=E_bands)
        # the gather's table: each component's B and a zero row (a ray that hits no patch),
        # side by side, so that one product per gather serves every component
        self.B_ext = np.zeros((P + 1, len(components) * nb), np.float32)
        for k, f in enumerate(self.fields):
            self.B_ext[:P, k * nb:(k + 1) * nb] = f.B
        if extended is not None:
            # what reaches each patch through chains (G B + E_via): the camera's diffuse hits
            # on a patch add it to their gather; sensors trace their own chains
            self.glossy_irradiance = np.zeros_like(self.B_ext)
            self.glossy_irradiance[:P] = extended.apply(self.B_ext[:P])
            self.glossy_irradiance[:P] += extended.E_via.reshape(P, -1)
            self._glossy, self._components = glossy, components
        self.stats["iterations"] = [f.iterations for f in self.fields]
        self.stats["tail_fraction"] = [f.tail_fraction for f in self.fields]
        if getattr(settings, "refine_contacts", False):  # near concave contacts: cells' B
            size = settings.patch_size_m or geometry.extent / settings.patches_per_extent
            self.refinement = ContactRefinement(geometry, scene, components, rho, self.B_ext,
                                                size, rng)
            self.stats["refinement"] = self.refinement.stats

    def __call__(self, points, normals, rays: int, rng, owner=None, owners: int = 0,
                 local=None, pick=None):
        """Per component the interreflected irradiance per unit spectrum: (n, nb) at the
        points, or with ``owner`` (n,) ints below ``owners`` the sums over each owner's
        points (owners, nb). ``local`` (count, rays, 3) and ``pick`` (n,): the gather's
        directions about +z, set ``pick[i]`` for point ``i`` (a
        :class:`~sim.render.sampling.SampleSets` draw); else stratified ones.

        The mean of ``B`` over each point's rays is one sparse product for every component
        at once: a row per point (or owner) with ``1 / rays`` at each patch hit, times the
        components' ``B`` side by side, never a (rays, bands) array per point. With the
        contact refinement on, a ray that lands near on a patch by a contact reads the
        exitance of the cell it landed in instead (:mod:`sim.render.refinement`).
        """
        n = points.shape[0]
        rows = n if owner is None else int(owners)
        nb = self.bands
        K = self.B_ext.shape[1] // max(nb, 1)
        if n == 0 or self.geometry.patch_count == 0:
            return [np.zeros((rows, nb)) for _ in range(K)]
        if local is None:
            local, pick = cosine_hemisphere(stratified(n, rays, rng)).astype(np.float32), None
        rays = local.shape[1]
        origins = (points + self.geometry.eps * normals).astype(np.float32)
        frames = frames_f32(normals)
        patch = self.geometry.tracer.gather(origins, frames, local, pick,
                                            self.geometry.side_patches,
                                            self.geometry.patch_count).reshape(-1)
        near = None
        if self.refinement is not None:
            near = self.refinement.near_rays(origins, frames, local, pick)
            patch[near[0]] = self.geometry.patch_count  # their B comes from near_sums
        # CSR rows straight from the rays, grouped by owner: no sort of the entries
        if owner is None:
            indptr = np.arange(0, n * rays + 1, rays)
        else:
            order = np.argsort(owner, kind="stable")
            patch = patch.reshape(n, rays)[order].reshape(-1)
            indptr = np.concatenate([[0], np.cumsum(np.bincount(owner, minlength=rows) * rays)])
        hits = sparse.csr_matrix((np.full(n * rays, 1.0 / rays, np.float32), patch, indptr),
                                 shape=(rows, self.geometry.patch_count + 1))
        out = csr_times_dense(hits, self.B_ext)  # float32, as the bands' B
        if near is not None and near[0].size:
            out += near_sums(near[0], near[1], rays, rows, owner)
        return [out[:, k * nb:(k + 1) * nb] for k in range(K)]

    def through_glossy(self, points, normals, rays: int, rng):
        """Per component (n, nb): light reaching ``points`` through non-diffuse surfaces
        (:func:`sim.render.glossy.through_glossy`), for the sensors."""
        return through_glossy(self._glossy, self._components, self.B_ext, points, normals,
                              rays, rng)
