"""The glossy and specular transport (sim.render.glossy) against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from sim.colour.datasets import cmfs_on
from sim.colour.grid import CANONICAL_GRID
from sim.render import meshing
from sim.render.light_transport import solve_transport, transport_settings
from sim.render.scene import AreaLuminaire, Emission, Material, PinholeCamera, Scene, Sensor
from tests.render.scenes import flat_spectrum

try:  # the contract's fields on Material itself (branch i24-bsdf)
    Material("probe", flat_spectrum(0.5), model="mirror")

    def glossy_material(name, reflectance=1.0, **fields):
        return Material(name, np.broadcast_to(reflectance, (401,)).copy(), **fields)
except TypeError:  # until that branch is merged: the interim stand-in
    from sim.render._interim_bsdf import InterimMaterial

    def glossy_material(name, reflectance=1.0, **fields):
        return InterimMaterial(name, np.broadcast_to(reflectance, (401,)).copy(), **fields)

L_CD = 1000.0


def _lamp(z=4.0, half=0.5, name="lamp", spectrum=None):
    corners = np.array([[-half, -half, z], [-half, half, z], [half, half, z],
                        [half, -half, z]])
    return AreaLuminaire(name, corners, [0, 0, -1],
                         Emission(flat_spectrum() if spectrum is None else spectrum,
                                  ("luminance_cd_m2", L_CD)))


def _mirror_scene(material, size=24):
    """A mirror quad at z = 0 facing +z; a lamp quad at z = 4 facing it, behind the camera
    at z = 3 (a pinhole is no occluder): the camera sees the lamp's image at z = -4."""
    mirror = meshing.quad("mirror", [[-3, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0]], 0)
    camera = PinholeCamera([0, 0, 3], [0, 0, 0], [0, 1, 0], 30.0, size, size)
    return Scene("mirror", (material,), (mirror,), (_lamp(),), camera, ())


def _Y(solved):
    S = solved.component_spectra()
    return solved.image_XYZ(S)[..., 1]


def test_a_mirror_shows_the_quad_where_its_image_is_with_reflectance_times_radiance():
    rho = 0.8
    scene = _mirror_scene(glossy_material("m", rho, model="mirror"))
    solved = solve_transport(scene, transport_settings("draft", threads=1, spp=4))
    Y = _Y(solved)
    # the image of the lamp's quad (half-width 0.5 at z = -4) from z = 3: 0.5 / 7 of the
    # focal distance; a pixel is tan(15 deg) / 12 of it
    half_pixels = (0.5 / 7.0) / (np.tan(np.radians(15.0)) / 12.0)
    c = (np.arange(24) + 0.5 - 12.0)
    inside = (np.abs(c)[:, None] < half_pixels - 0.75) & (np.abs(c)[None, :] < half_pixels - 0.75)
    outside = (np.abs(c)[:, None] > half_pixels + 0.75) | (np.abs(c)[None, :] > half_pixels + 0.75)
    assert inside.sum() >= 4 and outside.sum() > 400
    np.testing.assert_allclose(Y[inside], rho * L_CD, rtol=1e-5)
    assert np.all(Y[outside] == 0.0)


def test_a_coloured_mirror_colours_the_image_band_wise():
    wl = CANONICAL_GRID.wavelengths_nm
    rho = 0.1 + 0.8 / (1 + np.exp(-(wl - 600) / 15))  # a red metal-like mirror
    scene = _mirror_scene(glossy_material("m", rho, model="mirror"))
    solved = solve_transport(scene, transport_settings("draft", threads=1, spp=1))
    XYZ = solved.image_XYZ(solved.component_spectra())[12, 12]
    cmf = cmfs_on(CANONICAL_GRID)
    expected = (rho @ cmf) / cmf[:, 1].sum() * L_CD  # flat lamp: Y of the lamp = L_CD
    np.testing.assert_allclose(XYZ, expected, rtol=5e-3)  # 40 bands' rounding of rho


def _pane_scene(thin, ior=1.5):
    """The lamp seen straight through a glass pane at z = 1."""
    pane = meshing.quad("pane", [[-3, -3, 1], [3, -3, 1], [3, 3, 1], [-3, 3, 1]], 0)
    camera = PinholeCamera([0, 0, -2], [0, 0, 4], [0, 1, 0], 10.0, 8, 8)
    glass = glossy_material("glass", 1.0, model="glass", ior=ior, thin=thin)
    lamp = AreaLuminaire("lamp", np.array([[-2, -2, 4], [2, -2, 4], [2, 2, 4], [-2, 2, 4]]),
                         [0, 0, -1], Emission(flat_spectrum(), ("luminance_cd_m2", L_CD)))
    return Scene("pane", (glass,), (pane,), (lamp,), camera, ())


def test_a_thin_pane_passes_the_fresnel_share_at_normal_incidence():
    n = 1.5
    R = ((n - 1) / (n + 1)) ** 2
    T_thin = (1 - R) / (1 + R)  # both faces, all inner reflections: 2n / (n^2 + 1)
    assert T_thin == pytest.approx(2 * n / (n * n + 1))
    solved = solve_transport(_pane_scene(True), transport_settings(
        "draft", threads=1, spp=4, glossy_rays=64))
    Y = _Y(solved)
    # each camera sample's rays choose reflection or transmission by R: the mean is T
    assert Y.mean() == pytest.approx(T_thin * L_CD, rel=0.006)
