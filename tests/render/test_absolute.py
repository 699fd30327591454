"""Absolute brightness end to end (issue 11, item 2): a characterisation's spectral
irradiance on the axis at its recorded distance d, and the luminaire's photometric file,
give the render's illuminance in lx and luminance in cd/m^2 with no free factor:

    I(C, gamma, lambda) = E(lambda) d^2 I(C, gamma) / I_axis.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from rig.analysis.rendering import (
    channels_from_csv,
    channels_from_store,
    characterisation_distance,
    scene_channel_model,
)
from rig.config.campaigns import campaign_from_toml
from rig.config.rigs import load_rig
from rig.config.scenes import load_scene
from rig.errors import InputError
from rig.run.session import start
from rig.store.store import Store
from sim.photometry import read_photometry
from sim.render import solve_transport, transport_settings
from sim.synthesis.channels import ChannelSynthesis

ROOT = Path(__file__).resolve().parents[2]
DOWNLIGHT = ROOT / "fixtures" / "photometry" / "virtual-lab-downlight.ies"
CHARACTERISATION = """name = "char-tiny"
instruments = ["spectrometer"]
settle_s = 0.1
{distance}
[patterns.single_channel]
levels = [500, 1000]
dark = true
"""
HEIGHT = 5.0
OFFSETS = [0.0, 1.5, 3.0, 5.0, 8.0]  # gamma 0 to 58 degrees
FULL = np.array([1000, 1000, 1000, 1000])


def scene_file(tmp_path: Path, scale: str = "") -> Path:
    """The virtual lab's downlight 5 m over a grey floor (one plane: no interreflection),
    sensors on the floor at several angles, a camera looking straight down at the axis."""
    shutil.copy(DOWNLIGHT, tmp_path / DOWNLIGHT.name)
    sensors = "".join(f'[[sensors]]\nname = "x{x:g}"\nposition = [{x}, 0.0, 0.0]\n'
                      "normal = [0, 1, 0]\n" for x in OFFSETS)
    path = tmp_path / "downlight-over-floor.toml"
    path.write_text(f"""[scene]
name = "downlight-over-floor"
[materials.grey]
reflectance = 0.5
[[surfaces]]
name = "floor"
shape = "quad"
corners = [[-40, 0, -40], [-40, 0, 40], [40, 0, 40], [40, 0, -40]]
material = "grey"
[[luminaires]]
name = "downlight"
kind = "point"
position = [0, {HEIGHT}, 0]
photometry = "{DOWNLIGHT.name}"
spectrum = "channels"
{scale}
[camera]
position = [0.0, 2.0, 0.0]
look_at = [0.0, 0.0, 0.0]
up = [0, 0, -1]
fov_deg = 10
width = 8
height = 8
{sensors}""")
    return path


@pytest.fixture(scope="module")
def characterised(tmp_path_factory):
    """A tiny virtual characterisation whose campaign states the lab's distance (5 m)."""
    path = tmp_path_factory.mktemp("absolute") / "lab.sqlite"
    campaign = campaign_from_toml(CHARACTERISATION.format(
        distance="spectrometer_distance_m = 5.0"), "char-tiny.toml")
    outcome = start(path, campaign, load_rig("virtual"), progress=None)
    assert outcome.status == "completed"
    return path, outcome.run_id


def test_the_render_is_absolute_from_the_characterisation_and_the_file(characterised,
                                                                        tmp_path):
    db, run = characterised
    channels = channels_from_store(db, run)
    assert channels.distance_m == 5.0 and "spectrometer_distance_m" in channels.distance_source
    scene = load_scene(scene_file(tmp_path))
    model = scene_channel_model(scene, channels)
    solved = solve_transport(scene, transport_settings("draft"))
    synthesis = ChannelSynthesis(solved, model)
    E = synthesis.sensor_XYZ(FULL)[0, :, 1]
    # the characterisation's own illuminance at 5 m, spread by the file's shape
    E_axis = channels.model.pattern_XYZ(FULL)[0, 1]
    table = read_photometry(DOWNLIGHT)
    r = np.hypot(HEIGHT, OFFSETS)
    gamma = np.degrees(np.arctan2(OFFSETS, HEIGHT))
    relative = table.interpolate(0.0, gamma) / table.axis_intensity_cd
    expected = E_axis * 5.0**2 * relative * (HEIGHT / r) / r**2
    np.testing.assert_allclose(E, expected, rtol=0.005)
    # luminance of the floor on the axis: rho E / pi, cd/m^2
    image = synthesis.image_XYZ(FULL)
    assert float(np.median(image[..., 1])) == pytest.approx(0.5 * E[0] / np.pi, rel=0.01)


def test_a_scale_key_needs_no_distance_and_an_absolute_scene_is_refused_without(tmp_path):
    csv = ROOT / "fixtures" / "spectra" / "rgby-channels-synthetic.csv"
    absolute = load_scene(scene_file(tmp_path))
    with pytest.raises(InputError, match="luminaire 'downlight' has spectrum = \"channels\" and "
                                         "no scale key.*records no spectroradiometer distance"):
        scene_channel_model(absolute, channels_from_csv(csv))
    scaled = load_scene(scene_file(tmp_path, "intensity_cd = 1200"))
    plain = channels_from_csv(csv)
    assert scene_channel_model(scaled, plain) is plain.model  # the scale sets the level
    # with the distance stated, the same CSV is the axis intensity E d^2
    model = scene_channel_model(absolute, channels_from_csv(csv, 2.0))
    np.testing.assert_allclose(model.pattern_XYZ(FULL),
                               4.0 * channels_from_csv(csv).model.pattern_XYZ(FULL))


def test_a_run_without_a_stated_distance_takes_the_virtual_labs(tmp_path):
    path = tmp_path / "lab.sqlite"
    campaign = campaign_from_toml(CHARACTERISATION.format(distance=""), "char-tiny.toml")
    outcome = start(path, campaign, load_rig("virtual"), progress=None)
    with Store.existing(path) as store:
        record = store.run(outcome.run_id)
    assert characterisation_distance(record) == (5.0, "the virtual lab's instruments.distance_m")
    # a record of before issue 11 (its lab file had no [instruments]): no distance
    old_lab = record.lab_toml.split("[instruments]")[0] + "[luminaire]" + \
        record.lab_toml.split("[luminaire]", 1)[1]
    from dataclasses import replace

    assert characterisation_distance(replace(record, lab_toml=old_lab)) == (None, "")


def test_a_virtual_run_refuses_a_distance_that_contradicts_the_lab(tmp_path):
    campaign = campaign_from_toml(CHARACTERISATION.format(
        distance="spectrometer_distance_m = 2.5"), "char-tiny.toml")
    with pytest.raises(InputError, match=r"char-tiny.toml: key 'spectrometer_distance_m': 2.5 m "
                                         r"contradicts the virtual lab, whose spectroradiometer "
                                         r"is at 5 m \(rig/builtin/virtual_lab.toml, key "
                                         r"'instruments.distance_m'\)"):
        start(tmp_path / "lab.sqlite", campaign, load_rig("virtual"), progress=None)
    if (tmp_path / "lab.sqlite").exists():  # refused before any run began
        with Store.existing(tmp_path / "lab.sqlite") as store:
            assert not store.runs()
