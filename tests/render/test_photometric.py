"""Luminaires read from photometric files (issue 11, items 1 and 2): the renderer's
illuminance under a file's I(C, gamma), oriented by aim and rotate_deg, is
I(C, gamma) cos(theta) / d^2 within 0.5 %, the file's table placed by
sim.photometry (an oracle that does not go through the renderer's frames)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from rig.config.scenes import load_scene
from rig.errors import InputError
from sim.photometry import Orientation, PlacedLuminaire, read_photometry
from sim.render import solve_transport, transport_settings
from sim.render.distribution import PhotometricDistribution, photometric_frame

PHOTOMETRY = Path(__file__).resolve().parents[2] / "fixtures" / "photometry"
SENSORS = [  # (position on the floor or a tilted plane, normal): several C and gamma
    ([0.0, 0.0, 0.0], [0, 1, 0]), ([1.0, 0.0, 0.0], [0, 1, 0]), ([0.0, 0.0, 1.5], [0, 1, 0]),
    ([-1.2, 0.0, 0.4], [0, 1, 0]), ([0.7, 0.0, -2.0], [0, 1, 0]), ([2.5, 0.0, 2.5], [0, 1, 0]),
    ([-0.5, 0.0, -0.8], [0.5, 0.8660254, 0.0]), ([1.0, 1.0, 0.3], [-0.6, 0.0, 0.8]),
]


def scene_text(luminaire: str, file: str, floor_material: str = "0.0") -> str:
    sensors = "".join(f"[[sensors]]\nname = \"s{i}\"\nposition = {list(p)}\nnormal = {list(n)}\n"
                      for i, (p, n) in enumerate(SENSORS))
    return f"""[scene]
name = "photometric-over-plane"
[materials.floor]
reflectance = {floor_material}
[[surfaces]]
name = "floor"
shape = "quad"
corners = [[-30, -0.01, -30], [-30, -0.01, 30], [30, -0.01, 30], [30, -0.01, -30]]
material = "floor"
[[luminaires]]
name = "lamp"
spectrum = "D65"
photometry = "{file}"
{luminaire}
{sensors}"""


def write_scene(tmp_path: Path, file: str, luminaire: str) -> Path:
    shutil.copy(PHOTOMETRY / file, tmp_path / file)
    path = tmp_path / "scene.toml"
    path.write_text(scene_text(luminaire, file))
    return path


def oracle(table, position, aim, rotate_deg) -> np.ndarray:
    placed = PlacedLuminaire(table, tuple(position), Orientation(tuple(aim), rotate_deg))
    points = np.array([p for p, _ in SENSORS], float)
    normals = np.array([n for _, n in SENSORS], float)
    return placed.illuminance_lx(points, normals)


@pytest.mark.parametrize("file, aim, rotate_deg", [
    ("asymmetric-full.ies", [0, -1, 0], 30.0),
    ("c90-c270-isym3.ldt", [0, -1, 0], -65.0),
    ("bilateral-c0-c180.ies", [0.3, -1, 0.2], 0.0),
])
def test_point_luminaire_from_its_file_gives_I_cos_over_d2(tmp_path, file, aim, rotate_deg):
    table = read_photometry(PHOTOMETRY / file)
    position = [0.2, 2.5, -0.1]
    path = write_scene(tmp_path, file, f'kind = "point"\nposition = {position}\naim = {aim}\n'
                       f"rotate_deg = {rotate_deg}\nintensity_cd = {table.axis_intensity_cd}")
    scene = load_scene(path)
    solved = solve_transport(scene, transport_settings("draft", image=False))
    E = solved.sensor_XYZ(solved.component_spectra(), direct_only=True)[:, 1]
    expected = oracle(table, position, aim, rotate_deg)
    assert expected.min() > 0.01 * expected.max()  # every sensor is lit
    np.testing.assert_allclose(E, expected, rtol=0.005)


def test_a_small_area_luminaire_from_its_file_is_the_point_source_far_off(tmp_path):
    """An area source of 2 cm, radiance I / (A cos theta): from 2.5 m the same I cos / d^2."""
    file = "asymmetric-full.ies"
    table = read_photometry(PHOTOMETRY / file)
    y, h = 2.5, 0.01
    corners = [[-h, y, -h], [h, y, -h], [h, y, h], [-h, y, h]]
    path = write_scene(tmp_path, file, f'kind = "area"\ncorners = {corners}\nnormal = [0, -1, 0]'
                       f"\nrotate_deg = 30\nluminance_cd_m2 = {table.axis_intensity_cd / 4e-4}")
    solved = solve_transport(load_scene(path), transport_settings("draft", image=False))
    E = solved.sensor_XYZ(solved.component_spectra(), direct_only=True)[:, 1]
    np.testing.assert_allclose(E, oracle(table, [0, y, 0], [0, -1, 0], 30.0), rtol=0.005)


def test_the_frames_meet_in_one_place():
    """The renderer's f of a direction is the file's I / I_axis of the same world direction
    placed by sim.photometry's Orientation."""
    table = read_photometry(PHOTOMETRY / "asymmetric-full.ies")
    aim, rotate_deg = np.array([0.2, -1.0, 0.4]), 47.0
    axis, reference = photometric_frame(aim, rotate_deg)
    from sim.render.scene import Emission, PointLuminaire

    lum = PointLuminaire("l", [0, 0, 0], Emission("channels"), PhotometricDistribution(table),
                         axis=axis, reference=reference)
    world = np.random.default_rng(3).normal(size=(500, 3))
    world /= np.linalg.norm(world, axis=1, keepdims=True)
    ours = lum.distribution(world @ lum.frame().T)
    theirs = PlacedLuminaire(table, (0, 0, 0), Orientation(tuple(aim), rotate_deg)) \
        .relative_intensity(world)
    np.testing.assert_allclose(ours, theirs, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("luminaire, message", [
    ('kind = "point"\nposition = [0, 2, 0]\naxis = [0, -1, 0]', "'luminaires[0].axis': not "
     "allowed with 'photometry'"),
    ('kind = "area"\ncorners = [[0,2,0],[1,2,0],[1,2,1],[0,2,1]]\nnormal = [0,-1,0]\n'
     'aim = [0, -1, 0]', "unknown key 'luminaires[0].aim'; allowed keys in [luminaires[0]]: "
     "name, kind, spectrum, interpolation, photometry, rotate_deg, corners, normal, "
         "luminance_cd_m2, intensity_cd, flux_lm"),
])
def test_photometric_keys_that_cannot_apply_are_refused(tmp_path, luminaire, message):
    path = write_scene(tmp_path, "quadrant.ies", luminaire)
    with pytest.raises(InputError, match=re.escape(message)):
        load_scene(path)


def test_a_missing_or_broken_photometric_file_names_the_key(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_text(scene_text('kind = "point"\nposition = [0, 2, 0]', "nope.ies"))
    with pytest.raises(InputError, match=r"scene.toml: key 'luminaires\[0\].photometry': "
                                         "'nope.ies': no such file"):
        load_scene(path)
    (tmp_path / "bad.ies").write_text("IES:LM-63-2019\nTILT=INCLUDE\n")
    path.write_text(scene_text('kind = "point"\nposition = [0, 2, 0]', "bad.ies"))
    with pytest.raises(InputError, match=r"'bad.ies' does not load: .*bad.ies: line 2: "):
        load_scene(path)
    path.write_text(scene_text('kind = "point"\nposition = [0, 2, 0]', "lamp.txt"))
    with pytest.raises(InputError, match=r"expected an IES \(.ies\) or EULUMDAT \(.ldt\) file"):
        load_scene(path)
    path.write_text(scene_text('kind = "point"\nposition = [0, 2, 0]\nrotate_deg = 5', "x.ies")
                    .replace('photometry = "x.ies"\n', ""))
    with pytest.raises(InputError, match="'luminaires\\[0\\].rotate_deg': only allowed with "
                                         "'photometry'"):
        load_scene(path)
