"""Meshes from CAD render as the scenes they stand for, through ``rig render`` and ``rig
illuminance`` (docs/scenes.md, "Meshes"): the lab room with its desk given as one
multi-material OBJ, as its single-material parts, as glTF 2.0, and drawn in millimetres with
z up. Every render uses the same seed (the settings' default), so where the triangles are
the same the images are the same and the tolerance can be tight; a swapped mapping is the
control that the comparison sees a wrong material."""

from __future__ import annotations

import contextlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from rig.io.photos import read_xyz_exr
from tests.render.make_mesh_fixtures import MESHES

ROOT = Path(__file__).resolve().parents[2]
CHANNELS = ROOT / "fixtures" / "spectra" / "rgby-channels-synthetic.csv"
DESK = """[[surfaces]]
name = "desk"
shape = "mesh"
file = "meshes/desk.obj"
translate = [0.4, 0, -0.8]
rotate_y_deg = 10
material = "oak"
"""
PLACE = "translate = [0.4, 0, -0.8]\nrotate_y_deg = 10\n"
PARTS = 'materials = { "Oak Veneer" = "oak", "Brushed Steel" = "steel" }\n'


def mesh(name: str, keys: str) -> str:
    return f'[[surfaces]]\nname = "{name}"\nshape = "mesh"\n{keys}{PLACE}'


VARIANTS = {
    "desk.obj": mesh("desk", 'file = "meshes/desk.obj"\nmaterial = "oak"\n'),
    "mm, z up": mesh("desk", 'file = "meshes/desk-mm-zup.obj"\nmaterial = "oak"\n'
                             'units = "mm"\nup = "z"\n'),
    "two materials": mesh("desk", 'file = "meshes/desk-parts.obj"\n' + PARTS),
    "parts": mesh("desk-top", 'file = "meshes/desk-top.obj"\nmaterial = "oak"\n')
    + mesh("desk-legs", 'file = "meshes/desk-legs.obj"\nmaterial = "steel"\n'),
    "glTF": mesh("desk", 'file = "meshes/desk-parts.glb"\n' + PARTS),
    "swapped": mesh("desk", 'file = "meshes/desk-parts.obj"\nmaterials = { "Oak Veneer" = '
                            '"steel", "Brushed Steel" = "oak" }\n'),
}


@pytest.fixture(scope="module")
def renders(tmp_path_factory):
    """Per variant: (XYZ image (36, 48, 3), sensors' XYZ (4, 3)), at draft quality."""
    from rig.cli import main

    folder = tmp_path_factory.mktemp("mesh-renders")
    shutil.copytree(MESHES, folder / "meshes")
    room = (ROOT / "fixtures" / "scenes" / "lab-room.toml").read_text()
    assert DESK in room
    room = room.replace("width = 256", "width = 48").replace("height = 192", "height = 36")
    room += "\n[materials.steel]\nreflectance = 0.6\n"
    done = {}
    for i, (variant, surfaces) in enumerate(VARIANTS.items()):
        scene = folder / f"scene{i}.toml"
        scene.write_text(room.replace(DESK, surfaces))
        common = [scene, "--quality", "draft", "--no-cache", "--pattern",
                  "R=600,G=1000,B=1000,Y=1000", "--channels", CHANNELS]
        exr, out = folder / f"scene{i}.exr", folder / "sensors.json"
        assert main([str(a) for a in ["render", *common, "--out", folder / f"scene{i}.png",
                                      "--xyz", exr]]) == 0
        with open(out, "w") as stream, contextlib.redirect_stdout(stream):
            assert main([str(a) for a in ["illuminance", *common, "--json"]]) == 0
        sensors = json.loads(out.read_text())["sensors"]
        done[variant] = (read_xyz_exr(exr)[0].astype(np.float64),
                         np.array([[s["X"], s["Y"], s["Z"]] for s in sensors]))
    return done


def differences(renders, a: str, b: str) -> tuple[float, float]:
    """(the image's L1 difference relative to its L1 norm, the largest relative difference
    of a sensor's X, Y or Z)."""
    (image_a, sensors_a), (image_b, sensors_b) = renders[a], renders[b]
    assert image_a.shape == (36, 48, 3) and sensors_a.shape == (4, 3)
    return (float(np.abs(image_a - image_b).sum() / np.abs(image_a).sum()),
            float((np.abs(sensors_a - sensors_b) / np.abs(sensors_a)).max()))


def test_a_multi_material_obj_renders_as_its_parts(renders):
    # the same triangles in the same order (the file's usemtl order) and the same seed: only
    # the grouping into surfaces differs, which the transport must not see (measured: 0)
    image, sensors = differences(renders, "two materials", "parts")
    assert image <= 1e-9 and sensors <= 1e-9
    # control: the materials swapped move the image by 2.1 % and a sensor by 8 %
    image, sensors = differences(renders, "two materials", "swapped")
    assert image > 1e-2 and sensors > 3e-2


def test_a_millimetre_z_up_file_renders_as_the_metre_y_up_one(renders):
    # 760 mm / 1000 is the double 0.76 and (x, y, z) -> (x, z, -y) is exact: the same
    # vertices, so the same image (measured: 0)
    image, sensors = differences(renders, "mm, z up", "desk.obj")
    assert image <= 1e-9 and sensors <= 1e-9


def test_the_gltf_desk_renders_as_the_obj(renders):
    # glTF keeps float32 vertices (3e-8 m off) and instances its legs in another order:
    # measured 6e-5 in the image and 7e-5 at a sensor; the swapped control moves 300x that
    image, sensors = differences(renders, "glTF", "two materials")
    assert image <= 1e-3 and sensors <= 1e-3
