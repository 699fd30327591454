"""Ray queries through Embree, batched and on two threads.

Two executors give the same rays the same hits:

- the compiled kernel (:mod:`sim.render.kernel`), which does the work around
  each ray (its direction in a point's frame, the side and label of a hit, a
  shadow ray's length) in Embree's tracing loop; the default wherever a C
  compiler is found;
- embreex's ``run()`` with that work in numpy (``SPECTRAL_RIG_KERNEL=off``, or
  no compiler).

Both loop one ``rtcIntersect1``/``rtcOccluded1`` per ray with the GIL released,
so a pool of threads over pre-split contiguous batches uses every core.
embreex's pitfalls are handled here:

- inputs are made contiguous float32;
- ``tnear`` is fixed at 0: callers offset origins off the surface
  (:meth:`RayTracer.offset` gives the scene's offset);
- a ``dists`` array is overwritten by embreex: a copy is passed;
- ``OCCLUDED`` is never asked with ``output=1`` (its fields are uninitialised).
"""

from __future__ import annotations

import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from embreex import mesh_construction, rtcore_scene

from sim.errors import RenderError
from sim.render.kernel import load_kernel

MIN_BATCH = 8192
"""Below this many rays, one thread traces them (thread hand-off costs more)."""


def default_threads() -> int:
    return max(1, min(os.cpu_count() or 1, 8))


class RayTracer:
    """Closest-hit and occlusion queries on triangles (T, 3, 3) in m."""

    def __init__(self, triangles: np.ndarray, threads: int | None = None,
                 use_kernel: bool = True):
        triangles = np.ascontiguousarray(triangles, dtype=np.float32).reshape(-1, 3, 3)
        if triangles.shape[0] == 0:
            raise RenderError("no triangles to trace: the scene has no surface")
        self.threads = default_threads() if threads is None else int(threads)
        if self.threads < 1:
            raise RenderError(f"threads = {threads}: expected at least 1")
        self.kernel = load_kernel() if use_kernel else None
        self.scene = None
        self._handle = None
        if self.kernel is not None:
            self._handle = self.kernel.scene(triangles)
        else:
            self.scene = rtcore_scene.EmbreeScene()
            mesh_construction.TriangleMesh(self.scene, triangles)
            # commit the scene (done on the first run) before any thread shares it
            self.scene.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32))
        self.executor = "kernel" if self.kernel is not None else "embreex"
        self.rays_traced = 0
        self.seconds_tracing = 0.0
        self.record: list | None = None
        """Set to a list to keep the queries (kind, origins, directions, tmax, seconds), up to
        :attr:`record_limit` rays: the benchmark replays them through embreex alone."""
        self.record_limit = 4_000_000
        self._pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else None
        self._local = threading.local()
        self._lock = threading.Lock()

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(wait=False)
            self._pool = None
        if self._handle is not None:
            self.kernel.release(self._handle)
            self._handle = None

    def __del__(self):
        try:
            self.close()
        except Exception:  # interpreter shutdown: nothing left to release
            pass

    def map_parallel(self, function, items) -> list:
        """``[function(item) for item in items]`` on the tracer's threads, in order.

        The whole per-batch work (sampling, tracing, shading in numpy, which
        releases the GIL too) then runs on every core; the queries inside a job
        run in its own thread, unsplit.
        """
        items = list(items)
        if self._pool is None or len(items) < 2:
            return [function(item) for item in items]

        def job(item):
            self._local.inline = True
            try:
                return function(item)
            finally:
                self._local.inline = False

        return list(self._pool.map(job, items))

    def _split(self, n: int, rays_each: int = 1):
        """Slices of ``n`` items (of ``rays_each`` rays) for the pool, or one slice: in a
        job of :meth:`map_parallel` (already on its thread), or too few rays to share."""
        if (self._pool is None or n * rays_each < MIN_BATCH
                or getattr(self._local, "inline", False)):
            return [slice(0, n)]
        bounds = np.linspace(0, n, self.threads + 1).astype(int)
        return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]

    def _map(self, function, parts):
        if len(parts) == 1:
            return [function(parts[0])]
        return list(self._pool.map(function, parts))

    @staticmethod
    def _rays(origins, directions):
        o = np.ascontiguousarray(origins, dtype=np.float32)
        d = np.ascontiguousarray(directions, dtype=np.float32)
        if o.shape != d.shape or o.ndim != 2 or o.shape[1] != 3:
            raise RenderError(f"rays: origins {o.shape} and directions {d.shape}, expected (n, 3)")
        return o, d

    def intersect(self, origins, directions, tmax=None, geometric_normal: bool = False):
        """Closest hits of rays (n, 3): ``(prim (n,) int32, -1 on a miss; t, u, v (n,) float32)``.

        ``u, v`` are Embree's barycentrics: ``p = (1 - u - v) v0 + u v1 + v v2``. With
        ``geometric_normal`` a fifth item: Embree's unnormalised ``Ng`` (n, 3) float32,
        oriented as ``(v1 - v0) x (v2 - v0)`` (which side was hit, without a lookup).
        """
        o, d = self._rays(origins, directions)
        n = o.shape[0]
        far = None if tmax is None else np.ascontiguousarray(
            np.broadcast_to(np.asarray(tmax, np.float32), (n,)))
        prim = np.empty(n, np.int32)
        t = np.empty(n, np.float32)
        u = np.empty(n, np.float32)
        v = np.empty(n, np.float32)
        ng = np.empty((n, 3), np.float32) if geometric_normal else None

        def work(part):
            part_far = None if far is None else far[part]
            if self.kernel is not None:
                self.kernel.intersect(self._handle, o[part], d[part], part_far, prim[part],
                                      t[part], u[part], v[part],
                                      None if ng is None else ng[part])
                return
            dists = None if part_far is None else part_far.copy()  # embreex overwrites it
            result = self.scene.run(o[part], d[part], dists=dists, output=1)
            prim[part] = result["primID"]
            t[part] = result["tfar"]
            u[part] = result["u"]
            v[part] = result["v"]
            if ng is not None:
                ng[part] = result["Ng"]

        started = time.perf_counter()
        self._map(work, self._split(n))
        self._account("INTERSECT", lambda: (o, d, far), n, started)
        return (prim, t, u, v, ng) if geometric_normal else (prim, t, u, v)

    def occluded(self, origins, directions, tmax) -> np.ndarray:
        """(n,) bool: whether something lies on each ray before ``tmax`` (n,) or a number
        (never, for ``tmax <= 0``)."""
        o, d = self._rays(origins, directions)
        n = o.shape[0]
        far = np.ascontiguousarray(np.broadcast_to(np.asarray(tmax, np.float32), (n,)))
        blocked = np.empty(n, np.uint8 if self.kernel is not None else bool)

        def work(part):
            if self.kernel is not None:
                self.kernel.occluded(self._handle, o[part], d[part], far[part], blocked[part])
            else:  # embreex calls a ray of no length blocked; Embree (and the kernel) not
                blocked[part] = (self.scene.run(o[part], d[part], dists=far[part].copy(),
                                                query="OCCLUDED") >= 0) & (far[part] > 0)

        started = time.perf_counter()
        self._map(work, self._split(n))
        self._account("OCCLUDED", lambda: (o, d, far), n, started)
        return blocked.view(bool)

    def shadow(self, origins, targets, shorten: float) -> np.ndarray:
        """(n, k) bool: whether something lies between each of n ``origins`` (n, 3) and its
        k ``targets`` (n, k, 3), the segment ``shorten`` shorter at the target's end."""
        o = np.ascontiguousarray(origins, dtype=np.float32)
        y = np.ascontiguousarray(targets, dtype=np.float32)
        rays, directions, far = shadow_rays(o, y, shorten)
        return self.occluded(rays, directions, far).reshape(y.shape[:2])

    def direct_quad(self, points, normals, eps: float, corners, light_normal, targets,
                    jacobian):
        """The kernel's direct light from an isotropic Lambertian quad: the exact unoccluded
        irradiance per unit radiance at ``points`` (n, 3) (unit ``normals``) times the
        visible share of a shadow ray to each of the points' light samples ``targets``
        (n, k, 3) with area Jacobians ``jacobian`` (n, k), as
        :func:`sim.render.lights.direct_irradiance` forms it in numpy.

        Returns ``(estimate (n,), state (n,) uint8)``: state 0 where ``estimate`` is the
        answer, 1 where the quad crosses the point's horizon (sample it instead), 2 where
        no light arrives.
        """
        if self.kernel is None:
            raise RenderError("direct_quad needs the compiled kernel (sim.render.kernel)")
        p = np.ascontiguousarray(points, dtype=np.float64)
        nn = np.ascontiguousarray(normals, dtype=np.float64)
        c = np.ascontiguousarray(corners, dtype=np.float64)
        ln = np.ascontiguousarray(light_normal, dtype=np.float64)
        y = np.ascontiguousarray(targets, dtype=np.float32)
        J = np.ascontiguousarray(jacobian, dtype=np.float64)
        n, k = y.shape[:2]
        estimate = np.empty(n)
        state = np.empty(n, np.uint8)

        def work(part):
            self.kernel.direct_quad(self._handle, p[part], nn[part], float(eps), c, ln, y[part],
                                    J[part], estimate[part], state[part])

        started = time.perf_counter()
        self._map(work, self._split(n, k))
        seen = state == 0
        self._account("OCCLUDED", lambda: shadow_rays(
            (p[seen] + eps * nn[seen]).astype(np.float32), y[seen], 3 * eps),
            int(seen.sum()) * k, started)
        if (state == 3).any():
            raise RenderError(f"out of memory for {k} shadow rays per point")
        return estimate, state

    def gather(self, origins, frames, local, pick, side_labels, miss: int) -> np.ndarray:
        """(n, rays) int32: the label of the side each ray hits, ``miss`` where none.

        Ray ``j`` of point ``i`` leaves ``origins[i]`` (n, 3) (or ``origins[i, j]`` of
        (n, rays, 3)) along ``local[pick[i], j]`` (directions about +z, (count, rays, 3);
        ``pick`` None: (n, rays, 3), one set per point) turned into ``frames[i]`` (n, 3, 3),
        rows tangent, bitangent, normal. The side hit is the back of triangle ``p`` when
        the ray runs along Embree's normal ``Ng``; its label is
        ``side_labels[2 * p + back]``.
        """
        o = np.ascontiguousarray(origins, dtype=np.float32)
        f = np.ascontiguousarray(frames, dtype=np.float32)
        loc = np.ascontiguousarray(local, dtype=np.float32)
        pk = None if pick is None else np.ascontiguousarray(pick, dtype=np.int64)
        labels = np.ascontiguousarray(side_labels, dtype=np.int32)
        n, rays = f.shape[0], loc.shape[1]
        per_ray = o.ndim == 3
        if self.kernel is None:
            ray_o, ray_d = gather_rays(o, f, loc, pk)
            prim, _, _, _, ng = self.intersect(ray_o, ray_d, geometric_normal=True)
            back = np.einsum("ij,ij->i", ray_d, ng) >= 0
            out = np.where(prim >= 0, labels[2 * np.maximum(prim, 0).astype(np.intp) + back],
                           np.int32(miss))
            return out.astype(np.int32).reshape(n, rays)
        out = np.empty((n, rays), np.int32)

        def work(part):
            self.kernel.gather(self._handle, o[part], per_ray, f[part],
                               loc if pk is not None else loc[part],
                               None if pk is None else pk[part], labels, miss, out[part])

        started = time.perf_counter()
        self._map(work, self._split(n, rays))
        self._account("INTERSECT", lambda: gather_rays(o, f, loc, pk) + (None,), n * rays,
                      started)
        return out

    def _account(self, kind, rays, n, started):
        """Count ``n`` rays and their seconds; ``rays()`` gives them (origins, directions,
        tmax) for :attr:`record`."""
        seconds = time.perf_counter() - started
        if getattr(self._local, "inline", False):
            seconds /= self.threads  # thread-seconds, as a share of the wall time
        with self._lock:
            self.rays_traced += n
            self.seconds_tracing += seconds
            if self.record is None:
                return
            kept = sum(entry[1].shape[0] for entry in self.record)
            if kept + n <= self.record_limit:
                o, d, far = rays()
                tmax = None if far is None else np.array(far, np.float32)
                self.record.append((kind, np.array(o, np.float32), np.array(d, np.float32),
                                    tmax, seconds))


def gather_rays(origins, frames, local, pick):
    """The rays of :meth:`RayTracer.gather`: origins, directions (n * rays, 3) float32."""
    chosen = local if pick is None else local[pick]
    directions = np.matmul(chosen, frames).reshape(-1, 3)
    rays = chosen.shape[1]
    if origins.ndim == 3:
        return origins.reshape(-1, 3), directions
    return np.repeat(origins, rays, axis=0), directions


def shadow_rays(origins, targets, shorten: float):
    """The rays of :meth:`RayTracer.shadow`: origins, unit directions (n * k, 3) and
    lengths (n * k,) float32 (a segment of no length: a zero direction, length <= 0)."""
    d = np.subtract(targets, origins[:, None, :], dtype=np.float32)
    dist = np.sqrt(np.einsum("nsk,nsk->ns", d, d))
    d /= np.where(dist > 0, dist, np.float32(1))[..., None]
    far = dist - np.float32(shorten)
    return (np.repeat(origins, targets.shape[1], axis=0), d.reshape(-1, 3),
            far.reshape(-1))
