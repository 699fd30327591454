"""Cross-check with Radiance (issue 10, item 7; issue 11, item 2): sensor illuminance by
``rtrace -I`` in the Cornell box and the lab room agrees with ours within 2 %, also with
the room lit by a luminaire read from its photometric file (by ``ies2rad`` for Radiance,
by ``sim.photometry`` for us)."""

from __future__ import annotations

import os
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sim.colour.datasets import illuminant_on
from sim.photometry import read_photometry
from sim.render import solve_transport, transport_settings
from sim.render.distribution import PhotometricDistribution, photometric_frame
from sim.render.radiance import scene_to_radiance, sensor_rays
from sim.render.scene import Emission, PointLuminaire

from .scenes import cornell_box, lab_room

PHOTOMETRY = Path(__file__).resolve().parents[2] / "fixtures" / "photometry"
pyradiance = pytest.importorskip("pyradiance", reason="pyradiance is in the test extras")

# enough ambient bounces for rooms of reflectance 0.8, no irradiance cache (-aa 0),
# a low weight limit with Russian roulette past 12 bounces, fine source subdivision
RTRACE_OPTIONS = ["-h-", "-I+", "-ov", "-ab", "30", "-ad", "4096", "-aa", "0", "-lw", "1e-5",
                  "-lr", "-12", "-dj", "0.7", "-ds", "0.02", "-dt", "0", "-dc", "1"]
DIRECT_OPTIONS = ["-h-", "-I+", "-ov", "-ab", "0", "-dj", "0", "-ds", "0", "-dt", "0",
                  "-dc", "1"]
"""The direct light only: no ambient bounce, every source tested."""


def radiance_environment() -> dict:
    base = Path(pyradiance.__file__).parent
    return dict(os.environ, RAYPATH=f".:{base / 'lib'}",
                PATH=f"{base / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}")


def radiance_illuminance(scene, spectra, tmp_path: Path, ies2rad=None,
                         options=RTRACE_OPTIONS) -> np.ndarray:
    """(S,) illuminance in lx at the scene's sensors by rtrace, 9 bands in 3 runs."""
    env = radiance_environment()
    total = 0.0
    for i, text in enumerate(scene_to_radiance(scene, spectra, bands=9, ies2rad=ies2rad)):
        rad, octree = tmp_path / f"scene{i}.rad", tmp_path / f"scene{i}.oct"
        rad.write_text(text)
        with octree.open("wb") as out:
            subprocess.run(["oconv", str(rad)], stdout=out, env=env, check=True, cwd=tmp_path)
        result = subprocess.run(["rtrace", *options, str(octree)], env=env, check=True,
                                input=sensor_rays(scene).encode(), capture_output=True,
                                cwd=tmp_path)
        total = total + np.array(result.stdout.split(), float).reshape(-1, 3).sum(axis=1)
    return 683.0 * total


@pytest.mark.parametrize("name", ["cornell-box", "lab-room"])
def test_sensor_illuminance_agrees_with_radiance(name, tmp_path):
    if name == "cornell-box":
        scene = cornell_box(8, 8, Emission(illuminant_on("D65"), ("luminance_cd_m2", 5000.0)))
    else:
        scene = lab_room(8, 8, Emission(illuminant_on("A"), ("flux_lm", 3000.0)))
    solved = solve_transport(scene, transport_settings("normal", image=False))
    spectra = solved.component_spectra()
    ours = solved.sensor_XYZ(spectra)[:, 1]
    theirs = radiance_illuminance(scene, spectra, tmp_path)
    np.testing.assert_allclose(ours, theirs, rtol=0.02)


def ies2rad_text(file: Path, tmp_path: Path) -> str:
    """What ``ies2rad -dm`` makes of a photometric file (its data file left in tmp_path)."""
    shutil.copy(file, tmp_path / file.name)
    stem = f"ies_{file.stem.replace('-', '_')}"
    subprocess.run(["ies2rad", "-dm", "-o", stem, file.name], env=radiance_environment(),
                   cwd=tmp_path, check=True, capture_output=True)
    return (tmp_path / f"{stem}.rad").read_text()


@pytest.mark.parametrize("file, aim, rotate_deg", [
    ("asymmetric-full.ies", [0.25, -1.0, 0.1], 30.0),   # light all round, up to gamma 180
    ("virtual-lab-downlight.ies", [0.0, -1.0, 0.0], 0.0),
])
def test_a_room_under_a_photometric_file_agrees_with_radiance(file, aim, rotate_deg, tmp_path):
    table = read_photometry(PHOTOMETRY / file)
    axis, reference = photometric_frame(aim, rotate_deg)
    lamp = PointLuminaire("lamp", [0.3, 2.4, -0.6], Emission(illuminant_on("A"),
                          ("intensity_cd", 800.0)), PhotometricDistribution(table),
                          axis=axis, reference=reference)
    scene = replace(lab_room(8, 8), luminaires=(lamp,))
    solved = solve_transport(scene, transport_settings("normal", image=False))
    spectra = solved.component_spectra()
    ies = {0: ies2rad_text(PHOTOMETRY / file, tmp_path)}
    ours = solved.sensor_XYZ(spectra)[:, 1]
    theirs = radiance_illuminance(scene, spectra, tmp_path, ies)
    np.testing.assert_allclose(ours, theirs, rtol=0.02)
    # the direct light alone, where the file's orientation shows most: 0.5 %
    ours = solved.sensor_XYZ(spectra, direct_only=True)[:, 1]
    theirs = radiance_illuminance(scene, spectra, tmp_path, ies, DIRECT_OPTIONS)
    np.testing.assert_allclose(ours, theirs, rtol=0.005, atol=1e-9)
