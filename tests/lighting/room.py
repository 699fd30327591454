"""A small room of three luminaires and two meter heads on the virtual lab, for the tests of
rigs of several luminaires: its scene, rig and campaigns written into a folder."""

from pathlib import Path

PHOTOMETRY = Path(__file__).resolve().parents[2] / "fixtures" / "photometry" / \
    "virtual-lab-downlight.ies"

SCENE = """
[scene]
name = "three-downlights"
[materials.paint]
reflectance = 0.7
[materials.carpet]
reflectance = 0.2
[materials.ceiling]
reflectance = 0.85
[materials.oak]
reflectance = {{ wavelength_nm = [380, 500, 600, 780], value = [0.25, 0.32, 0.52, 0.60] }}

[[surfaces]]
name = "room"
shape = "box"
min = [0, 0, 0]
max = [6, 2.8, 4]
material = "paint"
faces = {{ floor = "carpet", ceiling = "ceiling"{wall} }}

[[surfaces]]
name = "desk"
shape = "box"
min = [2.2, 0, 1.6]
max = [3.8, 0.75, 2.4]
material = "oak"
{luminaires}
[[sensors]]
name = "desk"
position = [3.0, 0.7501, 2.0]
normal = [0, 1, 0]
[[sensors]]
name = "by-the-wall"
position = [5.4, 0.7501, 2.0]
normal = [0, 1, 0]
"""

LUMINAIRE = """
[[luminaires]]
name = "{name}"
kind = "point"
position = [{x}, 2.7, 2.0]
photometry = "{photometry}"
spectrum = "channels"
fixture = "{name}"
"""

RIG = """
name = "three-downlights"
description = "SIMULATED: three emulated luminaires on one emulated RS-485 bus, two heads"
scene = "{scene}"
[[buses]]
name = "bus"
driver = "modbus-rtu"
port = "virtual"
[[luminaires]]
name = "A"
watts = {{ R = 11.5, G = 17, B = 8, Y = 23 }}
dimmer = {{ bus = "bus", device_id = 1 }}
[[luminaires]]
name = "B"
watts = {{ R = 11.5, G = 17, B = 8, Y = 23 }}
power_curve = {{ level = [0, 250, 1000], fraction = [0, 0.3, 1.0] }}
dimmer = {{ bus = "bus", device_id = 2 }}
[[luminaires]]
name = "C"
watts = {{ R = 11.5, G = 17, B = 8, Y = 23 }}
dimmer = {{ bus = "bus", device_id = 3 }}
[meter]
driver = "cl200a"
port = "virtual"
pc_mode_gap_s = 0.0
hold_settle_s = 0.0
integration_s = 0.0
[[meter.heads]]
head = 0
name = "head-desk"
sensor = "desk"
[[meter.heads]]
head = 4
name = "head-wall"
sensor = "by-the-wall"
[spectrometer]
driver = "specbos"
port = "virtual"
"""

CHARACTERIZE = """
name = "characterize-three"
instruments = ["spectrometer"]
spectrometer_distance_m = 5.0
settle_s = 0.0
warmup_s = 1800.0
warmup_levels = [1000, 1000, 1000, 1000]
[patterns.single_channel]
channels = ["R", "G", "B", "Y"]
levels = [250, 500, 750, 1000]
dark = true
"""

GAINS = """
name = "gains-three"
instruments = ["meter"]
settle_s = 0.0
repeats = 3
warmup_s = 1800.0
warmup_levels = [1000, 1000, 1000, 1000]
[patterns.gains]
levels = [500, 1000]
"""

POSITIONS = {"A": 1.0, "B": 3.0, "C": 5.0}


def write_room(folder: Path, wall: str = "", names=("A", "B", "C")) -> dict[str, Path]:
    """scene.toml, rig.toml and the two campaigns in ``folder``; ``wall``: extra box faces
    (e.g. ', right = "dark-paint"' with that material appended)."""
    folder.mkdir(parents=True, exist_ok=True)
    luminaires = "".join(LUMINAIRE.format(name=n, x=POSITIONS[n], photometry=PHOTOMETRY)
                         for n in names)
    scene = SCENE.format(wall=wall, luminaires=luminaires)
    if "dark-paint" in wall:
        scene += '\n[materials.dark-paint]\nreflectance = 0.6\n'
    paths = {"scene": folder / "scene.toml", "rig": folder / "rig.toml",
             "characterize": folder / "characterize.toml", "gains": folder / "gains.toml"}
    paths["scene"].write_text(scene)
    paths["rig"].write_text(RIG.format(scene=paths["scene"]))
    paths["characterize"].write_text(CHARACTERIZE)
    paths["gains"].write_text(GAINS)
    return paths
