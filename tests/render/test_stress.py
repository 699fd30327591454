"""Numerical stress: degenerate triangles, grazing rays, rays leaving, tiny and huge
scenes, spectra with zeros. Never NaN or inf; scale changes nothing it should not."""

from __future__ import annotations

import numpy as np
import pytest

from sim.colour.datasets import illuminant_on
from sim.errors import RenderError, SceneError
from sim.render import meshing, solve_transport, transport_settings
from sim.render.camera import PinholeCamera
from sim.render.scene import (
    AreaLuminaire,
    Emission,
    Material,
    PointLuminaire,
    Scene,
    Sensor,
    Surface,
)

from .scenes import cornell_box, flat_spectrum

SMALL = transport_settings("draft", sensor_shadow_rays=2048, sensor_gather_rays=4096)


def scaled_cornell(scale: float, offset=(0.0, 0.0, 0.0)) -> Scene:
    base = cornell_box(24, 24, emission=Emission(illuminant_on("D65"),
                                                 ("luminance_cd_m2", 1000.0)))
    offset = np.asarray(offset, dtype=float)

    def move(p):
        return np.asarray(p) * scale + offset

    surfaces = tuple(Surface(s.name, move(s.triangles), s.material, s.one_sided)
                     for s in base.surfaces)
    lum = base.luminaires[0]
    luminaires = (AreaLuminaire(lum.name, move(lum.corners), lum.normal, lum.emission),)
    c = base.camera
    camera = PinholeCamera(move(c.position), move(c.look_at), c.up, c.fov_deg, c.width, c.height)
    sensors = tuple(Sensor(s.name, move(s.position), s.normal) for s in base.sensors)
    return Scene(base.name, base.materials, surfaces, luminaires, camera, sensors)


def solve(scene, settings=SMALL):
    solved = solve_transport(scene, settings)
    spectra = solved.component_spectra()
    image = solved.image_XYZ(spectra) if solved.has_image else None
    return solved.sensor_XYZ(spectra), image


def test_scale_invariance_from_1e_minus_3_to_1e3_m():
    """A room of 2 mm, 2 m or 2 km (even far from the origin) lit at one luminance has the
    same illuminance: the ray offsets follow the scene's size and position."""
    reference, image = solve(scaled_cornell(1.0))
    assert np.isfinite(image).all()
    for scale, offset in ((1e-3, (0, 0, 0)), (1e3, (0, 0, 0)), (1.0, (500.0, -300.0, 200.0))):
        XYZ, image = solve(scaled_cornell(scale, offset))
        assert np.isfinite(image).all() and np.isfinite(XYZ).all()
        np.testing.assert_allclose(XYZ, reference, rtol=0.03)


def test_degenerate_and_zero_area_triangles_are_harmless():
    room = meshing.box("room", [-1, -1, -1], [1, 1, 1], 0)
    junk = np.array([
        [[0, 0, 0], [0, 0, 0], [0, 0, 0]],  # a point
        [[0, 0, 0], [0.5, 0, 0], [1.0, 0, 0]],  # a line
        [[0, 0.2, 0], [0.5, 0.2, 0], [0.5, 0.2, 1e-12]],  # a sliver
        [[-0.3, -0.2, 0], [0.3, -0.2, 0], [0, 0.4, 0]],  # a real one, two-sided
    ], dtype=float)
    scene = Scene("junk", (Material("grey", flat_spectrum(0.5)),),
                  (room, Surface("junk", junk, 0)),
                  (PointLuminaire("lamp", [0, 0.8, 0.5], Emission(flat_spectrum(0.01))),),
                  PinholeCamera([0, 0, 0.95], [0, 0, 0], fov_deg=100, width=24, height=16),
                  (Sensor("on-the-junk", [0, 0, 0], [0, 0, 1]),))
    XYZ, image = solve(scene)
    assert np.isfinite(image).all() and np.isfinite(XYZ).all()
    assert image[..., 1].min() >= 0
    # the junk neither shadows nor lights the sensor lying on it: its direct illuminance is
    # the inverse-square law's, 683 lm/W * sum(I ybar) * cos(theta) / d^2 (ybar from
    # colour-science), and the room's grey walls add to it
    import colour

    shape = colour.SpectralShape(380, 780, 1)
    ybar = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"].copy().align(shape).values
    d2 = 0.8 ** 2 + 0.5 ** 2
    expected = 683.0 * 0.01 * ybar[:, 1].sum() * (0.5 / d2 ** 0.5) / d2
    solved = solve_transport(scene, SMALL)
    direct = solved.sensor_XYZ(solved.component_spectra(), direct_only=True)
    assert direct[0, 1] == pytest.approx(expected, rel=1e-6)
    assert XYZ[0, 1] > 1.05 * expected


def test_grazing_rays_and_rays_leaving_the_scene():
    """A sensor edge-on to the light, a camera looking along a wall and out of an open box."""
    room = meshing.box("room", [-1, -1, -1], [1, 1, 1], 0, {"front": None, "ceiling": None})
    lamp = PointLuminaire("lamp", [0, 0.0, 0], Emission(flat_spectrum(0.01)))
    sensors = (Sensor("edge-on", [0, -0.5, 0], [1, 0, 0]),
               Sensor("on-the-edge", [-1, -1, 0], [0.5 ** 0.5, 0.5 ** 0.5, 0]),
               Sensor("facing-away", [0, -0.999, 0], [0, -1, 0]))
    camera = PinholeCamera([-0.999, -0.999, 5.0], [-0.999, -0.999, -1], [0, 1, 0], 60.0, 32, 24)
    scene = Scene("grazing", (Material("grey", flat_spectrum(0.7)),), (room,), (lamp,), camera,
                  sensors)
    XYZ, image = solve(scene)
    assert np.isfinite(image).all() and np.isfinite(XYZ).all()
    assert (image >= 0).all()
    # the edge-on sensor sees the lamp at 90 degrees: no direct light, some reflected
    direct = solve_transport(scene, SMALL)
    assert direct.sensor_XYZ(direct.component_spectra(), direct_only=True)[0, 1] == 0.0
    assert XYZ[0, 1] > 0


def test_spectra_with_zeros():
    """Zero reflectance and emission in whole bands: finite results, zero where no light is."""
    rho = flat_spectrum(0.8)
    rho[:150] = 0.0  # black below 530 nm
    S = illuminant_on("D65").copy()
    S[200:] = 0.0  # no emission above 579 nm
    scene = cornell_box(16, 16, emission=Emission(S, ("luminance_cd_m2", 100.0)))
    scene = Scene(scene.name, (Material("white", rho), Material("red", flat_spectrum(0.0)),
                               Material("green", rho)), scene.surfaces, scene.luminaires,
                  scene.camera, scene.sensors)
    XYZ, image = solve(scene, transport_settings("draft", band_tolerance=1e-4))
    assert np.isfinite(image).all() and np.isfinite(XYZ).all()
    assert (image >= -1e-6).all()


def test_bad_input_is_refused_with_the_reason():
    with pytest.raises(SceneError, match="0..1"):
        Material("shiny", flat_spectrum(1.2))
    with pytest.raises(SceneError, match="not perpendicular"):
        AreaLuminaire("tilted", [[0, 0, 0], [1, 0, 0], [1, 0, 1], [0, 0, 1]], [1, 0, 0],
                      Emission("channels"))
    with pytest.raises(SceneError, match="intensity_cd or flux_lm"):
        PointLuminaire("p", [0, 0, 0], Emission("channels", ("luminance_cd_m2", 10)))
    with pytest.raises(RenderError, match="allowed are radiosity, pathtrace"):
        transport_settings("normal", method="photon")
    with pytest.raises(RenderError, match="allowed are draft, normal, high"):
        transport_settings("ultra")
    scene = cornell_box(8, 8)  # spectrum = "channels"
    solved = solve_transport(scene, transport_settings("draft", image=False))
    with pytest.raises(SceneError, match="characterisation"):
        solved.component_spectra()
