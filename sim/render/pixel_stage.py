"""The pixel stage every integrator shares: camera rays in jobs of rows, and per visible sample
the direct light (shadow rays), the integrator's interreflected light (its gather) and the
glossy part (:mod:`sim.render.glossy`), summed straight into (pixel, material) fragments.

:func:`sim.render.light_transport.solve_transport` runs it after the integrator's own stage
(patches and their radiosity, or nothing for the path tracer).
"""

from __future__ import annotations

import numpy as np

from sim.render.camera import camera_rays
from sim.render.glossy import merge_fragments
from sim.render.lights import direct_irradiance, emitted_radiance, quad_samples
from sim.render.sampling import SampleSets
from sim.render.scene import AreaLuminaire

SAMPLES_PER_CHUNK = 8192
"""Camera samples per job of the pixel stage (a few hundred thousand rays)."""


def pixel_chunks(scene, settings, geometry, components, method, columns, keep, rng, report,
                  glossy=None):
    """The pixel stage in jobs of whole rows, run on the tracer's threads.

    Each job traces its camera rays, then for the samples that see a reflecting
    side: the direct light (shadow rays) and the interreflected light (gather
    rays), both summed straight into (pixel, material) fragments. A pixel's
    samples draw their shadow and gather rays from one precomputed set
    (:class:`~sim.render.sampling.SampleSets`), stratified across the samples.
    Each job has its own generator, seeded from the solve's seed and the job's
    index, so the result does not depend on which thread ran it.
    """
    camera, spp = scene.camera, settings.spp
    width, height = camera.width, camera.height
    gather_sets = SampleSets(spp, settings.gather_rays, rng)
    gather_local = gather_sets.cosine_directions().reshape(-1, settings.gather_rays, 3)
    light_sets = SampleSets(spp, settings.shadow_rays, rng)
    light_uv = light_sets.uv.reshape(-1, settings.shadow_rays, 2)
    light_points = {}
    for i, lum in enumerate(scene.luminaires):
        if isinstance(lum, AreaLuminaire):
            y, J = quad_samples(lum.corners, light_uv)
            light_points[i] = (y.astype(np.float32), J)
    seed = int(rng.integers(1 << 62))
    rows_per_chunk = int(max(1, min(height, SAMPLES_PER_CHUNK // max(1, width * spp))))
    chunks = [slice(a, min(height, a + rows_per_chunk)) for a in range(0, height, rows_per_chunk)]
    has_emitters = emitter_components(scene, components)
    sample_in_pixel = np.tile(np.arange(spp), width * rows_per_chunk)
    done = [0]

    def job(item):
        index, rows = item
        crng = np.random.default_rng([seed, index])
        origins, directions, pixel = camera_rays(camera, spp, rows, crng)
        first = rows.start * width
        n_pixels = (rows.stop - rows.start) * width
        prim, _, u, v = geometry.tracer.intersect(origins, directions)
        patch, material, emitter, facing = geometry.resolve(prim, directions)
        seen = [None] * len(components)
        for k, comp in enumerate(components):
            if has_emitters[k]:
                radiance = emitted_radiance(scene, comp, emitter, directions)
                seen[k] = (np.bincount(pixel - first, weights=radiance, minlength=n_pixels)
                           / spp).astype(np.float32)
        live = material != geometry.black
        if glossy is not None:  # non-diffuse hits: their own stage (sim.render.glossy)
            idx = np.flatnonzero(live & ~glossy.ctx.glossy[material])
        else:
            idx = np.flatnonzero(live)
        key = material[idx].astype(np.int64) * (1 << 32) + pixel[idx]
        keys, fragment = np.unique(key, return_inverse=True)
        fragment = fragment.reshape(-1)
        points = geometry.hit_points(prim[idx], u[idx], v[idx])
        normals = facing[idx]
        local_pixel = pixel[idx] - first
        sub = sample_in_pixel[idx]
        gather_pick = gather_sets.pick(n_pixels, 0, crng)[local_pixel] + sub
        light_pick = light_sets.pick(n_pixels, 0, crng)[local_pixel] + sub
        indirect = method(points, normals, settings.gather_rays, crng, owner=fragment,
                          owners=keys.size, local=gather_local, pick=gather_pick)
        coefs = []
        for k, comp in enumerate(components):
            samples = {i: (light_points[i][0][light_pick], light_points[i][1][light_pick])
                       for i in comp.luminaires if i in light_points}
            direct = direct_irradiance(geometry, scene, comp, points, normals,
                                       settings.shadow_rays, crng, light_samples=samples)
            c = np.empty((keys.size, columns.size), np.float32)
            c[:, 0] = np.bincount(fragment, weights=direct, minlength=keys.size) / spp
            np.multiply(indirect[k][:, kept_columns(indirect[k], keep)], np.float32(1 / spp),
                        out=c[:, 1:])
            coefs.append(c)
        if glossy is not None:
            extra = glossy.fragments(camera.position, directions, pixel, prim, material,
                                     patch, crng)
            keys, coefs = merge_fragments([(keys, coefs), extra], len(components),
                                          columns.size)
        counts = {"samples": int(prim.size), "background": int((prim < 0).sum()),
                  "black": int((~live).sum() - (prim < 0).sum())}
        done[0] += rows.stop - rows.start
        report("pixels", done[0], height)
        return keys, coefs, seen, counts, slice(first, first + n_pixels)

    return geometry.tracer.map_parallel(job, enumerate(chunks))


def emitter_components(scene, components):
    return [any(isinstance(scene.luminaires[i], AreaLuminaire) for i in c.luminaires)
            for c in components]




def kept_columns(values: np.ndarray, keep: np.ndarray):
    """Columns of an indirect result to keep: all if it was computed for kept bands only."""
    return slice(None) if values.shape[1] == int(keep.sum()) else np.flatnonzero(keep)
