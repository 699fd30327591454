"""Patches as clusters of small triangles (issue 17, item 2): the patch count follows the
surface's area, not its tessellation, and the light does not depend on the tessellation.

The times and memory of 10^6 triangles are the benchmark's (``rig bench render --scale``),
not asserted here.
"""

from __future__ import annotations

import numpy as np
import pytest

from sim.render import meshing, solve_transport, transport_settings
from sim.render.bands import SpectralBands
from sim.render.geometry import compile_scene
from sim.render.lights import components_of, photometric_sum
from sim.render.radiosity import RadiosityIndirect
from sim.render.scene import (
    AreaLuminaire,
    Emission,
    Material,
    PointLuminaire,
    Scene,
    Sensor,
    Surface,
)

from .scenes import flat_spectrum


def plate(side_m: float, cells: int, height_m: float = 1.0) -> Surface:
    """A horizontal square plate of ``side_m`` as a grid of ``cells x cells`` quads (two
    triangles each): an open mesh, two-sided."""
    x = np.linspace(-side_m / 2, side_m / 2, cells + 1)
    gx, gz = np.meshgrid(x, x, indexing="ij")
    vertices = np.stack([gx.ravel(), np.full(gx.size, height_m), gz.ravel()], axis=1)
    i, j = np.meshgrid(np.arange(cells), np.arange(cells), indexing="ij")
    a = (i * (cells + 1) + j).ravel()
    b, c, d = a + cells + 1, a + cells + 2, a + 1
    faces = np.concatenate([np.stack([a, d, c], 1), np.stack([a, c, b], 1)])
    return meshing.mesh("plate", vertices, faces, 0)


def lamp() -> PointLuminaire:
    return PointLuminaire("lamp", [0.0, 3.0, 0.0], Emission(flat_spectrum(1.0)))


def plate_patches(side_m: float, cells: int, size_m: float = 0.25) -> int:
    scene = Scene("plate", (Material("grey", flat_spectrum(0.5)),), (plate(side_m, cells),),
                  (lamp(),))
    geometry = compile_scene(scene, size_m, 1)
    assert geometry.triangles.shape[0] == 2 * cells * cells  # traced as they are
    return geometry.patch_count


def test_patch_count_follows_area_not_tessellation():
    """A 2 m plate of 40 x 40, 80 x 80 or 160 x 160 quads (3,200 to 51,200 triangles) has
    the same patches; one of 4 m about four times as many; either about two sides times
    (side / patch size)^2."""
    counts = [plate_patches(2.0, cells) for cells in (40, 80, 160)]
    assert max(counts) <= 1.1 * min(counts)
    assert counts[0] == pytest.approx(2 * (2.0 / 0.25) ** 2, rel=0.3)
    larger = plate_patches(4.0, 80)
    assert larger / counts[1] == pytest.approx(4.0, rel=0.25)


def test_a_split_triangle_is_never_merged_back():
    """A large quad is split into triangles of the patch size, each its own patch, as before
    clustering: no patch has two triangles."""
    quad = meshing.quad("wall", [[-2, 0, -2], [-2, 0, 2], [2, 0, 2], [2, 0, -2]], 0)
    scene = Scene("wall", (Material("grey", flat_spectrum(0.5)),), (quad,), (lamp(),))
    geometry = compile_scene(scene, 0.25, 1)
    assert geometry.triangles.shape[0] > 100
    assert np.all(geometry.patch_members == 1)
    assert geometry.patch_count == 2 * geometry.triangles.shape[0]  # both sides


def test_cluster_points_are_uniform_over_its_triangles():
    """Points of a cluster fall on its triangles in proportion to their areas, each with
    its own triangle's normal."""
    # two coplanar triangles of areas 1 : 3 in one patch-sized square, and a bent one
    tris = np.array([[[0, 0, 0], [0, 0, 0.05], [0.05, 0, 0]],
                     [[0.05, 0, 0], [0.05, 0, 0.15], [0.1, 0, 0]],
                     [[0.1, 0, 0], [0.1, 0.0, 0.1], [0.15, 0.01, 0]]], float)
    scene = Scene("pair", (Material("grey", flat_spectrum(0.5)),),
                  (Surface("pair", tris, 0, one_sided=True),), (lamp(),))
    geometry = compile_scene(scene, 1.0, 1)
    assert geometry.patch_count == 1 and geometry.patch_members[0] == 3
    rng = np.random.default_rng(5)
    uv = rng.random((1, 40000, 2))
    points, normals, single = geometry.sample_patches(np.array([0]), uv)
    assert not single[0]
    member = np.select([points[0, :, 0] < 0.05, points[0, :, 0] < 0.1], [0, 1], 2)
    areas = geometry.areas
    share = np.bincount(member, minlength=3) / member.size
    np.testing.assert_allclose(share, areas / areas.sum(), atol=0.01)
    for m in range(3):
        np.testing.assert_allclose(normals[0, member == m], geometry.normals[m][None].repeat(
            (member == m).sum(), 0))
        # on the triangle's plane
        offset = (points[0, member == m] - geometry.triangles[m, 0]) @ geometry.normals[m]
        assert np.abs(offset).max() < 1e-12


def test_closed_sphere_of_small_triangles_conserves_energy():
    """An integrating sphere of 20,480 triangles, clustered into a tenth as many or fewer
    patches: the area-mean irradiance is Phi / (A (1 - rho)) within 0.5 %, the direct light
    carries Phi, and a wall sensor reads I cos / d^2 + rho Phi / (A (1 - rho)) within 1 %."""
    rho = 0.7
    surface = meshing.sphere("ball", [0, 0, 0], 1.0, 0, subdivisions=5, inside=True)
    tri = surface.triangles
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    A = 0.5 * np.linalg.norm(cross, axis=1).sum()
    position = np.array([0.2, -0.3, 0.1])  # off centre: the interreflected light is the same
    lum = PointLuminaire("lamp", position, Emission(flat_spectrum(1.0)))
    normal = cross[777] / np.linalg.norm(cross[777])
    sensor = Sensor("wall", tri[777].mean(axis=0) + 1e-4 * normal, normal)
    scene = Scene("sphere", (Material("wall", flat_spectrum(rho)),), (surface,), (lum,), None,
                  (sensor,))
    settings = transport_settings("normal", image=False, bands=4)
    geometry = compile_scene(scene, None, None, settings.patches_per_extent)
    assert geometry.patch_count < tri.shape[0] / 10
    bands = SpectralBands(settings.band_count)
    indirect = RadiosityIndirect(geometry, scene, components_of(scene), settings, bands,
                                 np.ones(bands.count, bool), np.random.default_rng(3))
    field = indirect.fields[0]
    areas = geometry.patch_area
    assert areas.sum() == pytest.approx(A, rel=1e-12)
    Phi = 4 * np.pi  # per unit spectrum: I = 1 W/(sr nm)
    assert (field.E_total[:, 0] * areas).sum() / A == pytest.approx(Phi / (A * (1 - rho)),
                                                                     rel=0.005)
    assert (field.E_direct * areas).sum() == pytest.approx(Phi, rel=0.005)
    solved = solve_transport(scene, settings)
    got = solved.sensor_XYZ(solved.component_spectra())[0, 1]
    d = sensor.position - position
    r = np.linalg.norm(d)
    E = (-d / r) @ sensor.normal / r**2 + rho * Phi / (A * (1 - rho))
    assert got == pytest.approx(E * photometric_sum(flat_spectrum(1.0)), rel=0.01)


def room_with_ball(subdivisions: int) -> Scene:
    """A room with a ball of furniture, a ceiling panel and sensors around the ball."""
    materials = (Material("paint", flat_spectrum(0.7)), Material("oak", flat_spectrum(0.4)))
    room = meshing.box("room", [-2, 0, -2], [2, 2.5, 2], 0)
    vertices, faces = meshing.icosphere(subdivisions)
    ball = Surface("ball", vertices[faces] * 0.5 + [0.3, 0.5, 0.0], 1, one_sided=True)
    panel = AreaLuminaire("panel", np.array([[-0.3, 2.49, -0.3], [0.3, 2.49, -0.3],
                                             [0.3, 2.49, 0.3], [-0.3, 2.49, 0.3]]),
                          [0, -1, 0], Emission(flat_spectrum(1.0)))
    sensors = (Sensor("floor-beside", [1.0, 0.001, 0.0], [0, 1, 0]),
               Sensor("floor-far", [-1.5, 0.001, 1.5], [0, 1, 0]),
               Sensor("wall-facing", [-1.999, 0.8, 0.0], [1, 0, 0]),
               Sensor("ceiling", [1.0, 2.499, 1.0], [0, -1, 0]))
    return Scene("room-ball", materials, (room, ball), (panel,), None, sensors)


def test_fine_mesh_agrees_with_its_coarse_twin():
    """The room with a ball of 81,920 triangles reads as with its 5,120-triangle twin of the
    same shape: every sensor within 1 % (both clustered, the light gathered at the sensors
    through the true triangles)."""
    settings = transport_settings("normal", image=False, bands=4)
    readings = []
    for subdivisions in (4, 6):
        solved = solve_transport(room_with_ball(subdivisions), settings)
        readings.append(solved.sensor_XYZ(solved.component_spectra())[:, 1])
        assert solved.stats["clusters"] > 0
    np.testing.assert_allclose(readings[1], readings[0], rtol=0.01)


def test_the_scale_bench_room_and_its_agreement_measure():
    """``rig bench render --scale``'s room holds one closed furniture mesh of 20 * 4^n
    triangles, and its agreement is 0 against itself and sees a region 10 % darker."""
    from rig.bench.scale import agreement, scaled_room
    from sim.render.meshing import icosphere, is_closed

    scene = scaled_room(2, 32, 24)
    assert scene.surfaces[-1].triangles.shape[0] == 320 and scene.surfaces[-1].one_sided
    assert is_closed(icosphere(2)[1])
    rng = np.random.default_rng(2)
    XYZ = rng.uniform(10, 20, (24, 32, 3))
    image = {"XYZ": XYZ, "mask": np.ones((24, 32), bool), "sensors": np.array([1.0, 2.0])}
    same = agreement(image, image)
    assert same["region_dE00_max"] == 0 and same["sensor_difference"] == 0
    darker = dict(image, XYZ=XYZ.copy(), sensors=np.array([1.0, 2.2]))
    darker["XYZ"][:8, :8] *= 0.9
    changed = agreement(darker, image)
    assert changed["region_dE00_max"] > 0.5 and changed["region_dE00_mean"] < 0.2
    assert changed["sensor_difference"] == pytest.approx(0.1)
