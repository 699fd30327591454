"""The compiled ray kernel (sim.render.kernel) against embreex and numpy on the same rays.

The kernel must give the rays embreex traces the same hits, and the work it took from
numpy (directions in a frame, sides and patches, shadow segments, the direct light of a
quad, sparse tallies) the same values; a whole solve with it and without it agrees.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import replace

import numpy as np
import pytest
from scipy import sparse

from sim.render import kernel as K
from sim.render import solve_transport, transport_settings
from sim.render.geometry import compile_scene
from sim.render.lights import components_of, direct_irradiance, quad_samples
from sim.render.raytrace import RayTracer
from sim.render.sampling import SampleSets, frames_f32, stratified
from sim.render.sparse import csr_times_dense

from .scenes import cornell_box

pytestmark = pytest.mark.skipif(
    K.SWITCH in os.environ or not (os.environ.get("CC") or shutil.which("cc")
                                   or shutil.which("gcc")),
    reason="no C compiler to build the kernel with the package (or SPECTRAL_RIG_KERNEL set): "
           "the tracer uses embreex alone")


@pytest.fixture(scope="module")
def scene():
    return cornell_box(32, 32)


@pytest.fixture(scope="module")
def geometry(scene):
    return compile_scene(scene, None, 2, 16)


@pytest.fixture(scope="module")
def plain(geometry):
    """The same triangles through embreex and numpy."""
    return RayTracer(geometry.triangles, 2, use_kernel=False)


def rays_in_the_box(n, seed=1):
    rng = np.random.default_rng(seed)
    origins = rng.uniform(-0.95, 0.95, (n, 3)).astype(np.float32)
    directions = rng.normal(size=(n, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return origins, directions.astype(np.float32)


def test_the_kernel_is_built_on_the_embree_embreex_bundles(geometry):
    kernel = K.load_kernel()
    assert kernel is not None, K.kernel_status()
    assert kernel.embree_version.startswith("4.")
    assert geometry.tracer.executor == "kernel"
    assert "compiled kernel on Embree 4." in K.kernel_status()


def test_closest_hits_are_embreex_hits(geometry, plain):
    o, d = rays_in_the_box(50_000)  # above MIN_BATCH: split over both threads
    tmax = np.random.default_rng(2).uniform(0.1, 3.0, o.shape[0]).astype(np.float32)
    for far in (None, tmax):
        prim, t, u, v, ng = geometry.tracer.intersect(o, d, far, geometric_normal=True)
        prim0, t0, u0, v0, ng0 = plain.intersect(o, d, far, geometric_normal=True)
        # the block's bottom lies on the floor: a ray to there meets two triangles at the
        # same t, and packets and single rays may name either
        tie = prim != prim0
        assert tie.mean() < 2e-3
        np.testing.assert_allclose(t[tie], t0[tie], rtol=1e-6)
        assert np.all(np.abs(geometry.triangles[prim[tie], :, 1] + 1) < 1e-6)
        hit = (prim >= 0) & ~tie
        np.testing.assert_array_equal(prim >= 0, prim0 >= 0)
        assert 0.2 < hit.mean() <= 1.0
        np.testing.assert_allclose(t[hit], t0[hit], rtol=1e-5)
        np.testing.assert_allclose(u[hit], u0[hit], atol=1e-5)
        np.testing.assert_allclose(v[hit], v0[hit], atol=1e-5)
        np.testing.assert_allclose(ng[hit], ng0[hit], rtol=1e-5, atol=1e-7)
        assert np.all(np.isinf(t[prim < 0]))


def test_occlusion_and_shadow_segments_are_embreex_answers(geometry, plain):
    rng = np.random.default_rng(3)
    o, d = rays_in_the_box(20_003)
    tmax = rng.uniform(-0.5, 2.5, o.shape[0]).astype(np.float32)  # some of no length
    blocked = geometry.tracer.occluded(o, d, tmax)
    np.testing.assert_array_equal(blocked, plain.occluded(o, d, tmax))
    assert 0.1 < blocked.mean() < 0.9 and not blocked[tmax <= 0].any()
    targets = rng.uniform(-0.99, 0.99, (4001, 7, 3)).astype(np.float32)
    targets[0, 0] = o[0]  # a segment of no length: never blocked, no NaN
    shadow = geometry.tracer.shadow(o[:4001], targets, 1e-3)
    np.testing.assert_array_equal(shadow, plain.shadow(o[:4001], targets, 1e-3))
    assert not shadow[0, 0] and 0.05 < shadow.mean() < 0.95


@pytest.mark.parametrize("per_ray,with_pick", [(False, True), (False, False), (True, True)])
def test_gathered_sides_are_the_numpy_sides(geometry, plain, per_ray, with_pick):
    rng = np.random.default_rng(4)
    P = geometry.patch_count
    tri = geometry.triangles[geometry.patch_triangle]
    which = rng.integers(0, P, 3000)
    normals = geometry.patch_normals()[which]
    points = tri[which].mean(axis=1) + geometry.eps * normals
    rays = 16
    sets = SampleSets(1, rays, rng, count=64)
    local = sets.cosine_directions().reshape(-1, rays, 3)
    pick = rng.integers(0, 64, which.size) if with_pick else None
    if not with_pick:
        local = local[rng.integers(0, 64, which.size)]
    origins = points.astype(np.float32)
    if per_ray:
        origins = np.repeat(origins[:, None], rays, axis=1)
    frames = frames_f32(normals)
    got = geometry.tracer.gather(origins, frames, local, pick, geometry.side_patches, P)
    want = plain.gather(origins, frames, local, pick, geometry.side_patches, P)
    assert got.shape == (which.size, rays)
    np.testing.assert_array_equal(got, want)
    assert (got < P).mean() > 0.5  # most rays land on a patch; the open front is a miss


def test_direct_light_of_a_quad_is_the_numpy_estimate(scene, geometry, plain):
    """Points that see the whole luminaire, its penumbra behind the block, the quad across
    their horizon (the walls just below the ceiling) and behind it (the ceiling itself)."""
    rng = np.random.default_rng(5)
    floor = np.column_stack([rng.uniform(-0.99, 0.99, 3000), np.full(3000, -0.999),
                             rng.uniform(-0.99, 0.99, 3000)])
    wall = np.column_stack([np.full(1000, -0.999), rng.uniform(0.9, 0.985, 1000),
                            rng.uniform(-0.9, 0.9, 1000)])
    ceiling = np.column_stack([rng.uniform(-0.9, 0.9, 500), np.full(500, 0.995),
                               rng.uniform(-0.9, 0.9, 500)])
    points = np.vstack([floor, wall, ceiling])
    normals = np.vstack([np.tile([0, 1.0, 0], (3000, 1)), np.tile([1.0, 0, 0], (1000, 1)),
                         np.tile([0, -1.0, 0], (500, 1))])
    component = components_of(scene)[0]
    lum = scene.luminaires[component.luminaires[0]]
    y, J = quad_samples(lum.corners, stratified(points.shape[0], 16, rng))
    samples = {component.luminaires[0]: (y.astype(np.float32), J)}
    with_kernel = direct_irradiance(geometry, scene, component, points, normals, 16, None,
                                    light_samples=samples)
    without = direct_irradiance(replace(geometry, tracer=plain), scene, component, points,
                                normals, 16, None, light_samples=samples)
    assert np.all(np.isfinite(with_kernel))
    np.testing.assert_allclose(with_kernel, without, rtol=2e-5, atol=1e-9 * without.max())
    shaded = (without[:3000] > 0) & (without[:3000] < 0.99 * with_kernel[:3000].max())
    assert shaded.any() and (without[3000:4000] > 0).any() and not without[4000:].any()


def test_sparse_tallies_are_scipy_products():
    rng = np.random.default_rng(6)
    A = sparse.random(700, 900, density=0.03, format="csr", random_state=7, dtype=np.float32)
    X = rng.random((900, 40), dtype=np.float32)
    np.testing.assert_allclose(csr_times_dense(A, X), A @ X, rtol=1e-6)
    np.testing.assert_array_equal(csr_times_dense(A, X.astype(np.float64)),
                                  A @ X.astype(np.float64))  # float64: scipy's own


def test_a_solve_is_the_same_with_and_without_the_kernel(scene, monkeypatch):
    settings = transport_settings("draft", threads=2)
    solved = solve_transport(scene, settings)
    monkeypatch.setenv(K.SWITCH, "off")
    plain_solved = solve_transport(scene, settings)
    assert solved.stats["rays"] > 0 and plain_solved.stats["rays"] > 0
    for a, b in zip(solved.components, plain_solved.components, strict=True):
        np.testing.assert_array_equal(a.fragment_pixel, b.fragment_pixel)
        # float32 rounding apart, rays that graze an edge (shadow rays along the luminaire's
        # plane) or meet two triangles at once may go either way: a few fragments differ
        scale = np.abs(b.fragment_coef).max()
        close = np.isclose(a.fragment_coef, b.fragment_coef, rtol=1e-4, atol=1e-6 * scale)
        assert close.all(axis=1).mean() > 0.995
        np.testing.assert_allclose(a.fragment_coef.sum(axis=0), b.fragment_coef.sum(axis=0),
                                   rtol=1e-4)
        np.testing.assert_allclose(a.sensor_coef, b.sensor_coef, rtol=1e-4)


def test_switched_off_the_tracer_uses_embreex(monkeypatch):
    monkeypatch.setenv(K.SWITCH, "off")
    assert K.load_kernel() is None
    o, d = rays_in_the_box(10)
    tracer = RayTracer(np.array([[[0, 0, 1], [1, 0, 1], [0, 1, 1]]], np.float32), 1)
    assert tracer.executor == "embreex"
    assert "SPECTRAL_RIG_KERNEL is off" in K.kernel_status()


def test_a_kernel_not_built_with_the_package_leaves_embreex_and_says_why(monkeypatch,
                                                                         tmp_path):
    """A source install without a compiler has no library beside kernel.py; nothing is built
    at run time (tests/render/test_kernel_trust.py: what is found elsewhere is not loaded)."""
    monkeypatch.setattr(K, "_loaded", {})
    monkeypatch.setattr(K, "LIBRARY", tmp_path / K.LIBRARY.name)
    assert K.load_kernel() is None
    assert f"{tmp_path / K.LIBRARY.name} was not built with the package" in K.kernel_status()
    tracer = RayTracer(np.array([[[0, 0, 1], [1, 0, 1], [0, 1, 1]]], np.float32), 1)
    assert tracer.executor == "embreex"
    assert not list(tmp_path.iterdir())
