"""The glossy and specular transport (sim.render.glossy) against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from sim.colour.datasets import cmfs_on
from sim.colour.grid import CANONICAL_GRID
from sim.render import meshing
from sim.render.camera import PinholeCamera
from sim.render.glossy import has_glossy
from sim.render.light_transport import solve_transport, transport_settings
from sim.render.scene import AreaLuminaire, Emission, Material, Scene, Sensor
from tests.render.scenes import cornell_materials, flat_spectrum


def glossy_material(name, reflectance=1.0, **fields):
    return Material(name, np.broadcast_to(reflectance, (401,)).copy(), **fields)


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


def _furnace(material, size=8):
    """A small quad of ``material`` at the centre of a cube whose six faces are luminaires
    of one radiance, seen from 0.6 m above by a camera whose pixels all see the quad."""
    quads = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            corners = np.zeros((4, 3))
            a, b = (axis + 1) % 3, (axis + 2) % 3
            corners[:, axis] = sign
            corners[:, a] = [-1, 1, 1, -1]
            corners[:, b] = [-1, -1, 1, 1]
            normal = np.zeros(3)
            normal[axis] = -sign
            if np.cross(corners[1] - corners[0], corners[2] - corners[0]) @ normal < 0:
                corners = corners[::-1]
            quads.append(AreaLuminaire(f"wall{axis}{int(sign)}", corners, normal,
                                       Emission(flat_spectrum(), ("luminance_cd_m2", L_CD))))
    sample = meshing.quad("sample", [[-0.2, -0.2, 0], [0.2, -0.2, 0], [0.2, 0.2, 0],
                                     [-0.2, 0.2, 0]], 0)
    camera = PinholeCamera([0, 0, 0.6], [0, 0, 0], [0, 1, 0], 20.0, size, size)
    return Scene("furnace", (material,), (sample,), tuple(quads), camera, ())


def _hemisphere_integral(function, n=256):
    """Midpoint quadrature over the hemisphere of function(wi (m, 3)) dOmega."""
    mu = (np.arange(n) + 0.5) / n
    phi = (np.arange(2 * n) + 0.5) / (2 * n) * 2 * np.pi
    M, PH = np.meshgrid(mu, phi, indexing="ij")
    s = np.sqrt(1 - M ** 2)
    wi = np.stack([s * np.cos(PH), s * np.sin(PH), M], axis=-1).reshape(-1, 3)
    return function(wi).sum(axis=0) * (1.0 / n) * (2 * np.pi / (2 * n))


def _bsdf(material):
    from sim.render.glossy import bsdf_of

    return bsdf_of(material, spectral=np.full((1, 401), 1 / 401))  # one band: flat here


@pytest.mark.parametrize("material", [
    glossy_material("white-rough-conductor", model="conductor", roughness=0.3,
                    eta=np.full(401, 0.2), k=np.full(401, 10.0)),
    glossy_material("white-plastic", 0.8, model="plastic", roughness=0.2, ior=1.5),
], ids=["conductor", "plastic"])
def test_a_furnace_returns_the_radiance_times_the_models_albedo(material):
    """In a uniformly emitting enclosure the sample's radiance is L x its directional
    albedo: the glossy lobe's (a single-scattering GGX loses energy at roughness) plus, for
    plastic, its diffuse base's rho x the cosine-weighted mean of diffuse_weight."""
    b = _bsdf(material)
    wo = np.array([[0.0, 0.0, 1.0]])
    glossy = float(b.albedo(wo)[0, 0])  # the BSDF's own quadrature of its glossy lobe
    diffuse = _hemisphere_integral(lambda wi: 0.8 * b.diffuse_weight(
        np.repeat(wo, len(wi), 0), wi) * wi[:, 2] / np.pi) if material.model == "plastic" \
        else 0.0
    albedo = float(glossy + diffuse)
    assert 0.5 < albedo < 0.999  # energy is lost, not made
    solved = solve_transport(_furnace(material), transport_settings(
        "draft", threads=1, spp=4, shadow_rays=64, glossy_rays=32))
    Y = _Y(solved)
    assert Y.mean() == pytest.approx(albedo * L_CD, rel=0.01)


def _glossy_cornell(width=24, height=24, emission=None):
    from tests.render.scenes import cornell_box

    base = cornell_box(width, height, emission=emission)
    floor = glossy_material("floor", cornell_materials()[0].reflectance, model="plastic",
                            roughness=0.1, ior=1.5)
    metal = glossy_material("metal", model="conductor", roughness=0.2,
                            eta=np.full(401, 1.2), k=np.full(401, 7.0))
    mirror = glossy_material("mirror", 0.9, model="mirror")
    room = meshing.box("room", [-1, -1, -1], [1, 1, 1], 0,
                       {"left": 1, "right": 2, "front": None, "floor": 3})
    block = meshing.cube("block", [0.33, -0.7, 0.38], 0.6, 4, rotate_y_deg=-17)
    panel = meshing.quad("mirror", [[-0.99, -0.6, -0.7], [-0.99, -0.6, 0.3],
                                    [-0.99, 0.6, 0.3], [-0.99, 0.6, -0.7]], 5)
    return Scene("cornell-glossy", base.materials + (floor, metal, mirror),
                 (room, block, panel), base.luminaires, base.camera, base.sensors)


def test_a_glossy_rooms_channel_image_is_a_solve_of_that_patterns_spectrum():
    from sim.colour.datasets import cmfs_on
    from sim.instruments.channel_model import ChannelModel
    from sim.instruments.luminaire import DEFAULT_LUMINAIRE
    from sim.synthesis.channels import ChannelSynthesis

    model = ChannelModel(DEFAULT_LUMINAIRE.characterisation(np.arange(0, 11)))
    settings = transport_settings("draft", threads=1, glossy_rays=2)
    solved = solve_transport(_glossy_cornell(12, 12), settings)
    pattern = np.array([6, 10, 3, 8])  # levels of an 11-level characterisation (fast SVD)
    image = ChannelSynthesis(solved, model).image_XYZ(pattern)
    S = model.pattern_spectra(pattern)[0]
    full = model.pattern_spectra(model.highest_level)[0]
    ybar = cmfs_on()[:, 1]
    fixed = solve_transport(_glossy_cornell(12, 12, Emission(
        S, ("luminance_cd_m2", 5000.0 * (S @ ybar) / (full @ ybar)))), settings)
    np.testing.assert_allclose(image, fixed.image_XYZ(fixed.component_spectra()),
                               rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(ChannelSynthesis(solved, model).sensor_XYZ(pattern)[0],
                               fixed.sensor_XYZ(fixed.component_spectra()), rtol=1e-6)


def test_two_components_transports_are_each_their_own_solve():
    """Linearity: a room lit by two luminaires of different spectra is the sum of each
    one alone (the same rays: the per-luminaire direct light and the shared gather)."""
    wl = CANONICAL_GRID.wavelengths_nm
    warm, cool = (wl - 380) / 400.0, (780 - wl) / 400.0
    scene = _glossy_cornell(12, 12)
    lamp = scene.luminaires[0]
    from dataclasses import replace

    a = replace(lamp, name="a", emission=Emission(warm))
    b = replace(lamp, name="b", corners=lamp.corners + [0.5, 0, 0.5], emission=Emission(cool))
    settings = transport_settings("draft", threads=1, glossy_rays=2)
    both = solve_transport(replace(scene, luminaires=(a, b)), settings)
    image = both.image_XYZ(both.component_spectra())
    parts = [both.component_image(k, S).reshape(12, 12, 3)
             for k, S in enumerate(both.component_spectra())]
    np.testing.assert_allclose(image, parts[0] + parts[1], rtol=1e-6)
    # each component's coefficients hold light of its own luminaire only: its sensors read
    # what a solve of that luminaire alone reads (other rays: to their noise; the left-wall
    # sensor, in the gap behind the mirror panel's edge, sees only interreflected light)
    alone = solve_transport(replace(scene, luminaires=(a,)), settings)
    S_both = both.component_spectra()
    zero = np.zeros_like(S_both[1])
    np.testing.assert_allclose(both.sensor_XYZ([S_both[0], zero])[:2, 1],
                               alone.sensor_XYZ(alone.component_spectra())[:2, 1], rtol=0.02)


def test_a_diffuse_scene_never_builds_the_glossy_part(monkeypatch):
    """Item 3: no non-diffuse material, today's path: the glossy stage is not built and
    the key has no glossy field (so today's keys and coefficients stand)."""
    import sim.render.light_transport as lt
    from tests.render.scenes import cornell_box

    scene = cornell_box(8, 8)
    assert not has_glossy(scene)

    def refuse(*args, **kwargs):
        raise AssertionError("the glossy stage was built for a diffuse scene")

    monkeypatch.setattr(lt, "GlossyContext", refuse)
    monkeypatch.setattr(lt, "CameraGlossy", refuse)
    settings = transport_settings("draft", threads=1)
    solve_transport(scene, settings)
    assert "glossy_rays" not in settings.key_fields()
    key = lt.transport_key(scene, settings, np.ones(40, bool))
    assert key == lt.transport_key(scene, transport_settings("draft", threads=1, glossy_rays=3),
                                   np.ones(40, bool))
    glossy = _glossy_cornell(8, 8)
    assert lt.transport_key(glossy, settings, np.ones(40, bool)) != lt.transport_key(
        glossy, transport_settings("draft", threads=1, glossy_rays=3), np.ones(40, bool))


def test_a_mirror_floor_throws_a_lamps_light_onto_a_sensor_facing_it():
    """Between surfaces: a sensor facing down at the lamp's height, beside it, sees no
    direct light, only the lamp's image in the mirror floor: rho x Lambert's polygon
    irradiance of the image (the lamp reflected in y = 0), per unit radiance."""
    from sim.render.lights import polygon_irradiance

    rho = 0.9
    corners = np.array([[-1.0, 1.0, -0.5], [0.0, 1.0, -0.5], [0.0, 1.0, 0.5], [-1.0, 1.0, 0.5]])
    lamp = AreaLuminaire("lamp", corners, [0, -1, 0],
                         Emission(flat_spectrum(), ("luminance_cd_m2", L_CD)))
    floor = meshing.quad("floor", [[-6, 0, -6], [-6, 0, 6], [6, 0, 6], [6, 0, -6]], 0)
    sensor = Sensor("beside", [1.5, 1.0, 0.0], [0, -1, 0])
    scene = Scene("mirror-floor", (glossy_material("m", rho, model="mirror"),), (floor,),
                  (lamp,), None, (sensor,))
    solved = solve_transport(scene, transport_settings(
        "draft", threads=1, image=False, sensor_gather_rays=1 << 14))
    image_corners = corners * [1, -1, 1]
    E, ok, _ = polygon_irradiance(image_corners, np.array([[1.5, 1.0, 0.0]]),
                                  np.array([[0.0, -1.0, 0.0]]))
    assert ok[0]
    # the lamp's L_CD cd/m^2 through the mirror gives E_v = rho x L_CD x (E / L)
    measured = solved.sensor_XYZ(solved.component_spectra())[0, 1]
    assert measured == pytest.approx(rho * L_CD * E[0], rel=0.03)


def test_a_window_passes_a_lamps_light_with_the_thin_panes_transmittance():
    """Between surfaces: a sensor under a thin pane sees the lamp above it only through
    the pane: E / L = integral of T(theta) cos dOmega over the lamp, T the pane's
    transmittance at each angle (its BSDF's transmitted Dirac lobe)."""
    from sim.render.bsdf import bsdf_of

    corners = np.array([[-1.0, 1.0, -1.0], [1.0, 1.0, -1.0], [1.0, 1.0, 1.0], [-1.0, 1.0, 1.0]])
    lamp = AreaLuminaire("lamp", corners, [0, -1, 0],
                         Emission(flat_spectrum(), ("luminance_cd_m2", L_CD)))
    glass = glossy_material("pane", 1.0, model="glass", ior=1.5, thin=True)
    pane = meshing.quad("pane", [[-5, 0.5, -5], [-5, 0.5, 5], [5, 0.5, 5], [5, 0.5, -5]], 0)
    sensor = Sensor("under", [0.0, 0.0, 0.0], [0, 1, 0])
    scene = Scene("window", (glass,), (pane,), (lamp,), None, (sensor,))
    solved = solve_transport(scene, transport_settings(
        "draft", threads=1, image=False, sensor_gather_rays=1 << 13))
    # the closed form by quadrature over the lamp (midpoints of a 200 x 200 grid)
    g = (np.arange(200) + 0.5) / 200 * 2 - 1
    X, Z = np.meshgrid(g, g)
    y = np.stack([X.ravel(), np.ones(X.size), Z.ravel()], axis=1)
    r2 = np.einsum("ij,ij->i", y, y)
    cos = y[:, 1] / np.sqrt(r2)
    wo = np.stack([np.zeros_like(cos), np.sqrt(1 - cos ** 2), cos], axis=1)
    lobes = bsdf_of(glass, spectral=np.full((1, 401), 1 / 401)).delta_lobes(wo)
    T = sum(w[:, 0] * (wi[:, 2] < 0) for wi, w in lobes)
    E_per_L = float(np.sum(T * cos * cos / r2) * (2 / 200) ** 2)
    assert 0.8 < float(np.sum(T * cos * cos / r2) / np.sum(cos * cos / r2)) < 0.95
    measured = solved.sensor_XYZ(solved.component_spectra())[0, 1]
    assert measured == pytest.approx(L_CD * E_per_L, rel=0.01)


@pytest.mark.parametrize("metal", ["Al", "Ag", "Au", "Cu", "Cr"])
def test_the_tabulated_conductor_fresnel_is_the_bsdfs_own_to_1e_6(metal):
    from sim.render.bsdf import bsdf_of
    from sim.render.glossy import tabulate_fresnel

    m = glossy_material(metal, model="conductor", roughness=0.2, metal=metal)
    exact, table = bsdf_of(m), bsdf_of(m)
    tabulate_fresnel(table)
    cos = np.random.default_rng(3).random(2000)
    np.testing.assert_allclose(table.fresnel(cos), exact.fresnel(cos), atol=1e-6)
    wo = np.tile([[0.6, 0.0, 0.8]], (500, 1))
    u = np.random.default_rng(4).random((500, 3))
    np.testing.assert_allclose(table.sample(wo, u)[1], exact.sample(wo, u)[1], atol=1e-6)


def test_a_plastic_patchs_exitance_ratio_averages_to_one_and_peaks_at_the_normal():
    """The angular factor the form factors give a plastic patch's B: its cosine-weighted
    mean over wo is 1 (energy is the radiosity's) and it is above 1 near the normal."""
    from sim.render.bands import SpectralBands
    from sim.render.glossy import GlossyContext
    from sim.render.sampling import cosine_hemisphere, stratified

    plastic = glossy_material("p", 0.7, model="plastic", roughness=0.1, ior=1.5)
    scene = Scene("p", (plastic,), (meshing.quad("q", [[0, 0, 0], [1, 0, 0], [1, 1, 0],
                                                       [0, 1, 0]], 0),), (_lamp(),), None, ())
    ctx = GlossyContext(scene, None, SpectralBands(40), np.ones(40, bool),
                        transport_settings("draft"))
    wo = cosine_hemisphere(stratified(1, 4096, np.random.default_rng(5))[0])
    ratio = ctx.exit_ratio(np.zeros(len(wo), int), wo)
    assert ratio.mean() == pytest.approx(1.0, abs=0.01)
    normal = ctx.exit_ratio(np.zeros(1, int), np.array([[0.0, 0.0, 1.0]]))[0]
    assert 1.03 < normal < 1.07
