"""``rig render`` and ``rig illuminance`` as a user runs them (docs/scenes.md)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rig.cli import main
from rig.io.photos import read_xyz_exr

ROOT = Path(__file__).resolve().parents[2]
CHANNELS = str(ROOT / "fixtures" / "spectra" / "rgby-channels-synthetic.csv")


@pytest.fixture()
def small_cornell(tmp_path) -> Path:
    text = (ROOT / "fixtures" / "scenes" / "cornell-box.toml").read_text()
    path = tmp_path / "cornell-box.toml"
    path.write_text(text.replace("width = 256", "width = 24").replace("height = 256",
                                                                       "height = 16"))
    return path


def rig(*argv) -> int:
    return main([str(a) for a in argv])


def test_illuminance_json_and_the_cache(small_cornell, tmp_path, capsys):
    args = ["illuminance", small_cornell, "--pattern", "R=600,G=1000,B=1000,Y=1000",
            "--channels", CHANNELS, "--quality", "draft", "--cache", tmp_path / "cache", "--json"]
    assert rig(*args) == 0
    first = json.loads(capsys.readouterr().out)
    assert rig(*args) == 0
    second = json.loads(capsys.readouterr().out)
    assert not first["from_cache"] and second["from_cache"]
    (sensor,) = first["sensors"]
    assert sensor["name"] == "floor-centre"
    assert sensor["illuminance_lx"] == second["sensors"][0]["illuminance_lx"]
    assert 0 < sensor["direct_lx"] < sensor["illuminance_lx"] == sensor["Y"]
    assert sensor["x"] == pytest.approx(sensor["X"] / (sensor["X"] + sensor["Y"] + sensor["Z"]))
    # another pattern from the same transport: no new solve, other numbers
    args[3] = "R=0,G=0,B=1000,Y=0"
    assert rig(*args) == 0
    blue = json.loads(capsys.readouterr().out)
    assert blue["from_cache"] and blue["sensors"][0]["y"] < sensor["y"]


def test_render_writes_png_and_exr(small_cornell, tmp_path, capsys):
    from PIL import Image

    png, exr = tmp_path / "img.png", tmp_path / "img.exr"
    assert rig("render", small_cornell, "--pattern", "R=600,G=1000,B=1000,Y=1000",
               "--channels", CHANNELS, "--quality", "draft", "--no-cache",
               "--out", png, "--xyz", exr) == 0
    image = Image.open(png)
    assert image.size == (24, 16)
    exposure = float(image.text["exposure_cd_m2"])
    assert exposure > 0 and "D65" in image.text["white"]
    XYZ, header, _ = read_xyz_exr(exr)
    assert XYZ.shape == (16, 24, 3) and np.isfinite(XYZ).all()
    assert header["exposure_cd_m2"] == image.text["exposure_cd_m2"]
    # the luminaire is seen at its luminance: 5000 cd/m^2 at full, less for this pattern
    assert 0 < XYZ[..., 1].max() <= 5000.0


def test_channels_scene_without_channels_is_refused(small_cornell, tmp_path, capsys):
    assert rig("render", small_cornell, "--pattern", "R=1", "--out", tmp_path / "x.png") == 2
    err = capsys.readouterr().err
    assert 'spectrum = "channels"' in err and "--channels CSV" in err
    assert rig("illuminance", small_cornell, "--pattern", "Q=1", "--channels", CHANNELS) == 2
    assert "expected CHANNEL=LEVEL" in capsys.readouterr().err


def test_a_fixed_spectrum_scene_needs_no_pattern(tmp_path, capsys):
    scene = ROOT / "fixtures" / "scenes" / "point-over-plane.toml"
    assert rig("illuminance", scene, "--quality", "draft", "--no-cache", "--json") == 0
    below = json.loads(capsys.readouterr().out)["sensors"][0]
    assert below["illuminance_lx"] == pytest.approx(150.0 / 4.0, rel=0.005)
