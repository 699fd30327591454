"""Scenes built in code for the renderer's tests (the TOML fixtures read into the same)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.colour.grid import CANONICAL_GRID
from sim.colour.tables import table_to_grid
from sim.render import meshing
from sim.render.camera import PinholeCamera
from sim.render.scene import (
    AreaLuminaire,
    Emission,
    Material,
    Scene,
    Sensor,
)

CORNELL_WL = [400, 440, 480, 520, 560, 600, 640, 680, 700]
CORNELL = {
    "white": [0.343, 0.745, 0.745, 0.725, 0.733, 0.740, 0.712, 0.751, 0.737],
    "red": [0.040, 0.059, 0.060, 0.057, 0.067, 0.287, 0.609, 0.642, 0.642],
    "green": [0.092, 0.097, 0.125, 0.472, 0.337, 0.160, 0.114, 0.144, 0.159],
}


def cornell_materials():
    """The published points joined linearly, as the scene file's default joins them."""
    return tuple(Material(name, table_to_grid(CORNELL_WL, v, "linear", 1.0).values)
                 for name, v in CORNELL.items())


def cornell_box(width=256, height=256, emission=None, sensors=None) -> Scene:
    materials = cornell_materials()
    room = meshing.box("room", [-1, -1, -1], [1, 1, 1], 0, {"left": 1, "right": 2,
                                                          "front": None})
    block = meshing.cube("block", [0.33, -0.7, 0.38], 0.6, 0, rotate_y_deg=-17)
    light = AreaLuminaire(
        "ceiling", np.array([[-0.25, 0.99, -0.25], [0.25, 0.99, -0.25], [0.25, 0.99, 0.25],
                             [-0.25, 0.99, 0.25]]), [0, -1, 0],
        emission or Emission("channels", ("luminance_cd_m2", 5000.0)))
    camera = PinholeCamera([0, 0, 3.9], [0, 0, 0], [0, 1, 0], 39.3, width, height)
    if sensors is None:
        sensors = (Sensor("floor-centre", [0, -0.999, 0], [0, 1, 0]),
                   Sensor("back-wall", [0, 0, -0.999], [0, 0, 1]),
                   Sensor("left-wall", [-0.999, 0.2, 0.3], [1, 0, 0]))
    return Scene("cornell-box", materials, (room, block), (light,), camera, sensors)


def flat_spectrum(value=1.0):
    return np.full(CANONICAL_GRID.size, float(value))


FIXTURES = Path(__file__).resolve().parents[2] / "fixtures" / "scenes"


def lab_room(width=64, height=48, emission=None) -> Scene:
    """The lab room fixture (``fixtures/scenes/lab-room.toml``) at another image size and,
    optionally, another emission."""
    from dataclasses import replace

    from rig.config.scenes import load_scene

    scene = load_scene(FIXTURES / "lab-room.toml")
    camera = replace(scene.camera, width=width, height=height)
    luminaires = scene.luminaires
    if emission is not None:
        luminaires = tuple(replace(lum, emission=emission) for lum in luminaires)
    return replace(scene, camera=camera, luminaires=luminaires)


FIXTURE_ROOM_LAMPS = ([0.3, 2.6, -0.6], [-1.0, 2.6, 1.2], [1.2, 2.6, 1.5])
"""Where :func:`fixture_room` hangs its downlights (the first is the lab room's own)."""


def fixture_room(fixtures=("A", "B"), width=32, height=24, extra=(), places=None) -> Scene:
    """The virtual lab's room (``fixtures/scenes/virtual-lab-room.toml``: its photometric
    downlight, absolute ``"channels"``) with a downlight per entry of ``fixtures`` (the
    fixture it names, None for none) at :data:`FIXTURE_ROOM_LAMPS` (``places``: which of
    them; default the first ones), and the luminaires ``extra`` besides."""
    from dataclasses import replace

    from rig.config.scenes import load_scene

    scene = load_scene(FIXTURES / "virtual-lab-room.toml")
    (lamp,) = scene.luminaires
    places = range(len(fixtures)) if places is None else places
    lamps = tuple(replace(lamp, name=f"lamp-{i}", position=np.array(FIXTURE_ROOM_LAMPS[i]),
                          emission=replace(lamp.emission, fixture=fixture))
                  for i, fixture in zip(places, fixtures, strict=True))
    return replace(scene, camera=replace(scene.camera, width=width, height=height),
                   luminaires=lamps + tuple(extra))
