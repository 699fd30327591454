"""The renderer against exact answers (issue 10, item 6), at small sizes.

Each case states its formula and tolerance; the transport runs as the CLI
runs it, with fewer rays where the case allows.
"""

from __future__ import annotations

import numpy as np
import pytest

from sim.colour.datasets import K_M_LM_PER_W, cmfs_on, illuminant_on
from sim.colour.grid import CANONICAL_GRID
from sim.colour.tristimulus import XYZ_to_xy
from sim.render import meshing, solve_transport, transport_settings
from sim.render.bands import SpectralBands
from sim.render.camera import PinholeCamera
from sim.render.distribution import TabulatedDistribution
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
)

from .scenes import flat_spectrum

WL = CANONICAL_GRID.wavelengths_nm
SENSORS_ONLY = transport_settings("normal", image=False)


def lux(spectrum) -> float:
    return photometric_sum(spectrum)


def XYZ_of(spectrum) -> np.ndarray:
    return K_M_LM_PER_W * np.asarray(spectrum) @ cmfs_on(CANONICAL_GRID)


def test_point_source_over_plane():
    """(a) E = I cos(theta) / d^2 within 0.5 %, for an isotropic and a tabulated source."""
    floor = meshing.quad("floor", [[-20, 0, -20], [-20, 0, 20], [20, 0, 20], [20, 0, -20]], 0)
    S = illuminant_on("D65")
    # a tabulated distribution: I(gamma) = I_0 (1 + cos gamma) / 2, sampled each 5 degrees
    gamma = np.arange(0.0, 181.0, 5.0)
    table = TabulatedDistribution([0.0], gamma, [(1 + np.cos(np.radians(gamma))) / 2])
    height = 2.0
    offsets = [0.0, 1.0, 2.5, 4.0]
    sensors = [Sensor(f"s{x}", [x, 0.0, 0.3 * x], [0, 1, 0]) for x in offsets]
    sensors.append(Sensor("tilted", [1.0, 0.0, 0.0], [np.sin(0.5), np.cos(0.5), 0.0]))
    for distribution in (None, table):
        kw = {} if distribution is None else {"distribution": distribution}
        lum = PointLuminaire("lamp", [0, height, 0], Emission(S, ("intensity_cd", 150.0)), **kw)
        scene = Scene("point-over-plane", (Material("grey", flat_spectrum(0.5)),), (floor,),
                      (lum,), None, sensors)
        solved = solve_transport(scene, SENSORS_ONLY)
        spectra = solved.component_spectra()
        E = solved.sensor_XYZ(spectra)[:, 1]
        # the tilted sensor also sees the lit floor: compare its direct light
        E[-1] = solved.sensor_XYZ(spectra, direct_only=True)[-1, 1]
        for sensor, value in zip(sensors, E, strict=True):
            d = np.array([0, height, 0]) - sensor.position
            r = np.linalg.norm(d)
            cos_theta = d @ sensor.normal / r
            gamma_deg = np.degrees(np.arccos(height / r))
            f = 1.0 if distribution is None else (1 + np.cos(np.radians(gamma_deg))) / 2
            expected = 150.0 * f * cos_theta / r**2
            assert value == pytest.approx(expected, rel=0.005), sensor.name


def configuration_factor_corner(a: float, b: float, c: float) -> float:
    """Differential area to a parallel rectangle a x b at distance c, normal through a corner.

    References
    ----------
    Howell, J. R. A Catalog of Radiation Heat Transfer Configuration Factors,
    case B-3 (differential planar element to a parallel rectangle).
    """
    X, Y = a / c, b / c
    return (X / np.sqrt(1 + X**2) * np.arctan(Y / np.sqrt(1 + X**2))
            + Y / np.sqrt(1 + Y**2) * np.arctan(X / np.sqrt(1 + Y**2))) / (2 * np.pi)


def test_lambertian_rectangle_over_parallel_plane():
    """(b) E = pi L F from the configuration factor within 1 %."""
    a, b, c = 1.2, 0.8, 1.5
    corners = np.array([[0, c, 0], [a, c, 0], [a, c, b], [0, c, b]], dtype=float)
    L = 2000.0
    lum = AreaLuminaire("panel", corners, [0, -1, 0],
                        Emission(illuminant_on("A"), ("luminance_cd_m2", L)))
    floor = meshing.quad("floor", [[-5, 0, -5], [-5, 0, 5], [5, 0, 5], [5, 0, -5]], 0)
    sensors = (Sensor("corner", [0, 0, 0], [0, 1, 0]),
               Sensor("centre", [a / 2, 0, b / 2], [0, 1, 0]),
               Sensor("outside", [a + 0.5, 0, b / 2], [0, 1, 0]))
    scene = Scene("rectangle", (Material("black", flat_spectrum(0.0)),), (floor,), (lum,),
                  None, sensors)
    solved = solve_transport(scene, SENSORS_ONLY)
    E = solved.sensor_XYZ(solved.component_spectra())[:, 1]
    F = configuration_factor_corner
    expected = [
        np.pi * L * F(a, b, c),
        np.pi * L * 4 * F(a / 2, b / 2, c),
        np.pi * L * (F(a + 0.5, b / 2, c) - F(0.5, b / 2, c)) * 2,
    ]
    np.testing.assert_allclose(E, expected, rtol=0.01)


def sphere_reflectance() -> np.ndarray:
    """A reflectance that varies with wavelength, from 0.2 (blue) to 0.85 (red)."""
    return 0.2 + 0.65 / (1 + np.exp(-(WL - 560.0) / 40.0))


def test_point_source_in_closed_sphere():
    """(c) E(l) = I cos / d^2 + rho Phi / (A (1 - rho)) on the wall of a closed sphere:
    illuminance within 1 %, chromaticity within 0.001, per 10 nm band within 1 %."""
    rho = sphere_reflectance()
    surface = meshing.sphere("ball", [0, 0, 0], 1.0, 0, subdivisions=3, inside=True)
    tri = surface.triangles
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    A = 0.5 * np.linalg.norm(normals, axis=1).sum()
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    picks = [0, 400, 1000]
    sensors = tuple(Sensor(f"wall{i}", tri[i].mean(axis=0) + 1e-4 * normals[i], normals[i])
                    for i in picks)
    I = illuminant_on("D65") * 0.01  # W/(sr nm), absolute
    lum = PointLuminaire("lamp", [0, 0, 0], Emission(I))
    scene = Scene("sphere", (Material("wall", rho),), (surface,), (lum,), None, sensors)
    solved = solve_transport(scene, SENSORS_ONLY)
    XYZ = solved.sensor_XYZ(solved.component_spectra())
    Phi = 4 * np.pi * I
    for sensor, got in zip(sensors, XYZ, strict=True):
        d = np.linalg.norm(sensor.position)
        E_direct = I * (-sensor.position @ sensor.normal / d) / d**2
        E = E_direct + rho * Phi / (A * (1 - rho))
        want = XYZ_of(E)
        assert got[1] == pytest.approx(want[1], rel=0.01)
        np.testing.assert_allclose(XYZ_to_xy(got), XYZ_to_xy(want), atol=0.001)
    # the sphere formula itself, for the ideal sphere of this radius: within 1 % too
    assert XYZ[:, 1].mean() == pytest.approx(lux(Phi / (4 * np.pi * (1 - rho))), rel=0.01)
    # per band: the spectrum of the interreflected light follows 1 / (1 - rho)
    bands = SpectralBands(40)
    coef = solved.components[0].sensor_coef[0, 1:]
    band_expected = bands.average(rho * 4 * np.pi / (A * (1 - rho)))
    np.testing.assert_allclose(coef, band_expected, rtol=0.01)


def test_closed_room_conserves_energy():
    """(d) Area-mean irradiance Phi / (A (1 - rho)) within 0.5 % in a closed room."""
    rho = 0.6
    room = meshing.box("room", [-2, 0, -2.5], [2, 2.7, 2.5], 0)
    desk = meshing.cube("desk", [0.5, 0.4, -0.5], 0.8, 0, rotate_y_deg=20)
    I = flat_spectrum(0.02)
    lum = PointLuminaire("lamp", [0.3, 2.2, 0.4], Emission(I))
    scene = Scene("closed-room", (Material("paint", flat_spectrum(rho)),), (room, desk), (lum,))
    settings = transport_settings("normal", image=False, bands=4)
    geometry = compile_scene(scene, None, None, settings.patches_per_extent)
    bands = SpectralBands(settings.band_count)
    keep = np.ones(bands.count, bool)
    indirect = RadiosityIndirect(geometry, scene, components_of(scene), settings, bands, keep,
                                 np.random.default_rng(3))
    field = indirect.fields[0]
    areas = geometry.patch_area
    A = areas.sum()
    mean_E = (field.E_total[:, 0] * areas).sum() / A
    Phi = 4 * np.pi  # the field is per unit spectrum: I = 1 W/(sr nm)
    assert mean_E == pytest.approx(Phi / (A * (1 - rho)), rel=0.005)
    # the direct light alone carries the whole flux
    assert (field.E_direct * areas).sum() == pytest.approx(Phi, rel=0.005)


def test_white_furnace_is_uniform():
    """(e) A camera inside a closed sphere (rho = 0.9) lit from its centre sees one
    luminance, rho Phi / (pi A (1 - rho)), in every pixel: no self-intersection speckle."""
    rho = 0.9
    surface = meshing.sphere("ball", [0, 0, 0], 1.0, 0, subdivisions=4, inside=True)
    tri = surface.triangles
    A = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]),
                             axis=1).sum()
    I = flat_spectrum(0.01)
    lum = PointLuminaire("lamp", [0, 0, 0], Emission(I))
    camera = PinholeCamera([0, 0, 0.3], [0, -0.2, -1], [0, 1, 0], 90.0, 48, 32)
    scene = Scene("furnace", (Material("white", flat_spectrum(rho)),), (surface,), (lum,),
                  camera)
    solved = solve_transport(scene, transport_settings("normal", bands=4, spp=2,
                                                       form_factor_rays=64))
    Y = solved.image_XYZ(solved.component_spectra())[..., 1]
    Phi_lm = lux(4 * np.pi * I)
    expected = Phi_lm / (np.pi * A * (1 - rho))  # direct + interreflected, times rho / pi
    expected *= rho
    assert np.isfinite(Y).all()
    assert Y.mean() == pytest.approx(expected, rel=0.01)
    assert Y.min() > 0.97 * expected and Y.max() < 1.03 * expected
