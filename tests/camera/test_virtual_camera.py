"""``rig photograph`` (issue 11, item 5): the virtual camera photographs the virtual room lit
by the virtual lab's own luminaire, as a 16-bit TIFF that says VIRTUAL; set against a render
from the characterisation it shows what the characterisation cannot see."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import tifffile

from rig.analysis.rendering import channels_from_store
from rig.analysis.virtual_camera import lab_axis_intensity
from rig.config.virtual_lab import load_virtual_lab
from rig.io.photos import read_photo
from sim.render.lights import photometric_sum

SCENE = Path(__file__).resolve().parents[2] / "fixtures" / "scenes" / "virtual-lab-room.toml"
PATTERN = "R=500,G=1000,B=750,Y=1000"


@pytest.fixture(scope="module")
def cache(transport_cache):
    return transport_cache  # the session's (tests/conftest.py)


def photograph(rig, cache, out, *extra):
    return rig("photograph", SCENE, "--out", out, "--quality", "draft", "--cache", cache,
               *extra)


def test_a_photograph_is_a_16_bit_tiff_marked_virtual_and_repeatable(rig, cache, tmp_path):
    status, out, err = photograph(rig, cache, tmp_path / "a.tif", "--pattern", PATTERN)
    assert status == 0, err
    assert "VIRTUAL" in out and "VIRTUAL camera" in err
    status, _, err = photograph(rig, cache, tmp_path / "b.tif", "--pattern", PATTERN)
    status_c, _, _ = photograph(rig, cache, tmp_path / "c.tif", "--pattern", PATTERN,
                                "--seed", "2")
    assert status == status_c == 0, err
    a, b, c = (tifffile.imread(tmp_path / f"{n}.tif") for n in "abc")
    assert a.dtype == np.uint16 and a.shape == (192, 256, 3)
    assert np.array_equal(a, b) and not np.array_equal(a, c)  # the seed draws the noise
    with tifffile.TiffFile(tmp_path / "a.tif") as tif:
        page = tif.pages[0]
        assert page.tags["Make"].value == "VIRTUAL"
        description = json.loads(page.description)
    assert description["VIRTUAL"] is True and description["pattern"] == PATTERN
    assert description["scene"] == "virtual-lab-room" and description["seed"] == 1
    photo = read_photo(tmp_path / "a.tif")
    assert photo.virtual and photo.absolute and photo.camera == "nikon-5100"
    assert not photo.clipped.any()  # metered: the 99th percentile at 80 % of saturation
    # the meter's target in DN: the black level plus 80 % of the full well at the DN per
    # electron of ISO 100 (1024 + 0.8 * 40000 * 1.5 = 49024 DN); the shot noise there (about
    # 270 DN a pixel) moves the 99th percentile of the brightest channel by some 30 DN
    from sim.camera.sensor import CameraModel

    camera = CameraModel()
    target_dn = camera.black_level_dn + 0.8 * camera.full_well_e * camera.dn_per_e
    assert np.percentile(a.max(axis=-1), 99) == pytest.approx(target_dn, abs=0.002 * 65535)


# a hang guard, not a speed bound: the glossy lab room's `normal` solve takes 40 s alone and
# passed the suite's 120 s with two suites of two workers on 2 cores
@pytest.mark.timeout(600)
def test_against_a_render_the_brightness_ratio_is_the_lights_own(rig, cache, lab_store,
                                                                  tmp_path):
    """The photograph is lit by the lab's luminaire with every channel on (their shared heat
    sink dims each), the render by the characterisation's sum of channels measured alone:
    compare-image's brightness ratio is the ratio of their luminous intensities, to the
    chart fit's and the noise's error."""
    path, _, char = lab_store
    status, _, err = photograph(rig, cache, tmp_path / "photo.tif", "--pattern", PATTERN,
                                "--quality", "normal")
    assert status == 0, err
    status, _, err = rig("render", SCENE, "--db", path, "--characterization", char,
                         "--pattern", PATTERN, "--out", tmp_path / "render.png", "--xyz",
                         tmp_path / "render.exr", "--quality", "normal", "--cache", cache)
    assert status == 0, err
    status, out, err = rig("compare-image", tmp_path / "render.exr", tmp_path / "photo.tif",
                           "--camera", "nikon-5100", "--out", tmp_path / "cmp", "--json")
    assert status == 0, err
    summary = json.loads(out)
    assert summary["virtual"] is True
    levels = np.array([500, 1000, 750, 1000])
    channels = channels_from_store(path, char)
    expected = (photometric_sum(lab_axis_intensity(load_virtual_lab(), levels))
                / photometric_sum(channels.model.pattern_spectra(levels)[0]
                                  * channels.distance_m ** 2))
    assert expected < 0.97  # the heat sink's share is visible, not lost in noise
    assert summary["brightness_ratio"] == pytest.approx(expected, rel=0.01)
    assert summary["delta_e00"]["region"]["median"] < 5


def test_each_pattern_of_a_render_folder(rig, cache, lab_store, tmp_path):
    path, grid, char = lab_store
    status, _, err = rig("render", SCENE, "--db", path, "--run", grid, "--characterization",
                         char, "--out", tmp_path / "renders", "--quality", "draft", "--cache",
                         cache, "--patterns", "study;R=100,G=100,B=100,Y=100")
    assert status == 0, err
    status, out, err = photograph(rig, cache, tmp_path / "photos", "--index",
                                  tmp_path / "renders" / "index.json")
    assert status == 0, err
    assert sorted(p.name for p in (tmp_path / "photos").iterdir()) == [
        "R0100_G0100_B0100_Y0100.tif", "R0100_G1000_B0100_Y1000.tif",
        "R0600_G1000_B1000_Y1000.tif"]
    assert out.count("VIRTUAL") == 3


@pytest.mark.parametrize("extra, message", [
    (("--pattern", PATTERN, "--exposure-time", "-1"), "--exposure-time -1.0: expected seconds"),
    (("--pattern", "R=1001"), "expected 4 levels, 0 to R 1000"),
    (("--pattern", PATTERN, "--camera", "leica"), "--camera/--iso:"),
    (("--index", "missing.json"), "--index missing.json: cannot read missing.json"),
])
def test_bad_input_is_one_line_and_status_2(rig, cache, tmp_path, extra, message):
    status, _, err = photograph(rig, cache, tmp_path / "x.tif", *extra)
    assert status == 2 and err.count("\n") == 1 and message in err, err


def test_a_folder_that_is_no_render_index(rig, cache, tmp_path):
    (tmp_path / "index.json").write_text('{"images": [{"pattern": "x"}]}')
    status, _, err = photograph(rig, cache, tmp_path / "out", "--index",
                                tmp_path / "index.json")
    assert status == 2 and "not the index.json of rig render --run" in err, err
