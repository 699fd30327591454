"""The room a rig stands in: its ``scene`` found, and checked against the rig.

A rig of several luminaires names its room (``scene = "virtual-office"``, a built-in scene,
or a path relative to the rig file); the scene's ``"channels"`` luminaires name the rig
luminaire each is (``fixture = "L3"``) and the rig's meter heads name the scene sensor
each stands at. :func:`check_rig_scene` lists every mismatch in one line.
"""

from __future__ import annotations

from pathlib import Path

from rig.config.rigs import RigConfig
from rig.errors import InputError


def scene_path(rig: RigConfig) -> Path:
    """The rig's ``scene``: a built-in scene's name, or a path relative to the rig file."""
    from rig.builtin import builtin_file

    if rig.scene is None:
        raise InputError(f"{rig.source}: no key 'scene': a virtual rig of several luminaires or "
                         "heads needs the room its heads stand in (a scene)")
    builtin = builtin_file("scenes", f"{rig.scene}.toml")
    if builtin.is_file():
        return Path(str(builtin))
    path = Path(rig.scene)
    if not path.is_absolute() and not rig.source.startswith("rig/builtin") \
            and not rig.source.startswith("run "):
        path = Path(rig.source).parent / path
    if not path.is_file():
        raise InputError(f"{rig.source}: key 'scene': {rig.scene!r} is neither a built-in scene "
                         f"nor a file ({path})")
    return path


def check_rig_scene(rig: RigConfig, scene, where: str) -> None:
    """The scene's fixtures are the rig's luminaires and the heads' sensors are its sensors;
    every mismatch listed in one line."""
    fixtures = {lum.emission.fixture for lum in scene.luminaires if lum.emission.is_channels}
    names = set(rig.luminaire_names())
    problems = []
    without = sorted(f for f in fixtures if f is not None and f not in names)
    if without:
        problems.append(f"scene fixtures with no rig luminaire: {', '.join(without)}")
    unlit = sorted(names - fixtures)
    if unlit:
        problems.append(f"rig luminaires with no scene fixture: {', '.join(unlit)}")
    if None in fixtures:
        problems.append("a \"channels\" luminaire without 'fixture' (each must name its rig "
                        "luminaire)")
    sensors = {s.name for s in scene.sensors}
    missing = [f"{h.name} (sensor {h.sensor!r})" for _, h in rig.heads() if h.sensor not in sensors]
    if missing:
        problems.append(f"heads at no sensor of the scene: {', '.join(missing)} (its sensors: "
                        f"{', '.join(sorted(sensors)) or 'none'})")
    if problems:
        raise InputError(f"{rig.source} against {where}: {'; '.join(problems)}")
