"""Runs of a rig of two luminaires (one RGBY, one white) and three meter heads, written
through the store's API with known readings: a gains run and a tune of several
luminaires, for the reports of issue 23 without a room to solve."""

from __future__ import annotations

import numpy as np

from rig.builtin import builtin_file
from rig.campaign.plan import Step
from rig.config.rigs import rig_from_toml
from rig.store.settings import encode_setting
from rig.store.store import Store
from rig.tune.targets import TargetsRequest

RIG_TOML = """name = "test-three-heads"
[[buses]]
name = "bus-A"
driver = "modbus-rtu"
port = "virtual"

[[luminaires]]
name = "L10"
channels = ["W"]
watts = { W = 30.0 }
power_curve = { level = [0, 500, 1000], fraction = [0, 0.4, 1.0] }
dimmer = { bus = "bus-A", device_id = 2 }

[[luminaires]]
name = "L1"
watts = { R = 10.0, G = 12.0, B = 8.0, Y = 20.0 }
dimmer = { bus = "bus-A", device_id = 1 }

[meter]
driver = "cl200a"
port = "virtual"
[[meter.heads]]
head = 2
name = "window"
sensor = "desk-3"
[[meter.heads]]
head = 0
name = "desk-1"
[[meter.heads]]
head = 1
name = "desk-2"
"""
RIG = rig_from_toml(RIG_TOML, "test rig")
HEADS = ("window", "desk-1", "desk-2")
"""In the rig's order (not the alphabetical one the store sorts by)."""
SENSORS = ("desk-3", "desk-1", "desk-2")
COLUMNS = (("L10", "W"), ("L1", "R"), ("L1", "G"), ("L1", "B"), ("L1", "Y"))
LEVELS = (500, 1000)
DARK = np.array([[1.0, 1.1, 1.2], [0.5, 0.6, 0.7], [2.0, 2.1, 2.2]])
"""(heads, 3) the dark's XYZ (lx) at each head."""
SPREAD = 0.05
"""Each step is read twice, Y (and X, Z) at mean ± SPREAD: the standard error of its mean
is SPREAD (std with ddof=1 is SPREAD * sqrt(2), over sqrt(2))."""
DARK_SPREAD = 0.02


def gain_XYZ(luminaire: str, channel: str, level: int, k: int) -> np.ndarray:
    """The fabricated net XYZ (lx) of one channel alone at ``level`` at head ``k``."""
    base = {"W": (95.0, 100.0, 90.0), "R": (40.0, 20.0, 1.0), "G": (30.0, 60.0, 10.0),
            "B": (15.0, 8.0, 80.0), "Y": (55.0, 50.0, 4.0)}[channel]
    factor = (1.0 + 0.5 * k) * (1.3 if luminaire == "L10" else 1.0)
    return np.array(base) * factor * level / 1000


def meter_data(XYZ) -> dict:
    X, Y, Z = (float(v) for v in XYZ)
    return {"X": X, "Y": Y, "Z": Z, "Ev_lx": Y, "cie_x": X / (X + Y + Z),
            "cie_y": Y / (X + Y + Z), "error_code": None, "low_luminance": False,
            "battery_low": False, "raw_frames": ""}


def setting_of(lit: dict[tuple[str, str], int] | None = None) -> str:
    lit = lit or {}
    return encode_setting({lum.name: {c: lit.get((lum.name, c), 0) for c in lum.channels}
                           for lum in RIG.luminaires})


def _read_twice(store, run_id, index, kind, setting, XYZ_by_head, spread):
    for repeat, sign in enumerate((1.0, -1.0)):
        store.record_events(run_id, "meter", Step(index, kind, (0, 0, 0, 0), repeat),
                            [(h, meter_data(XYZ_by_head[k] + sign * spread))
                             for k, h in enumerate(HEADS)], setting=setting)


def characterization_run(store) -> int:
    text = builtin_file("campaigns", "characterize-quick.toml").read_text(encoding="utf-8")
    run_id = store.start_run(campaign_name="characterize-quick", campaign_toml=text,
                             rig_toml=RIG_TOML, streams=["spectrometer"], virtual=True)
    store.finish_run(run_id, "completed")
    return run_id


def gains_run(store, virtual: bool = True, reference: bool = True) -> int:
    """A gains run: the dark, then each column alone at 500 and 1000 (each read twice by
    every head), and (``reference``) a reference step lighting every channel at once."""
    text = builtin_file("campaigns", "gains.toml").read_text(encoding="utf-8")
    run_id = store.start_run(campaign_name="gains", campaign_toml=text, rig_toml=RIG_TOML,
                             streams=["meter"], virtual=virtual)
    _read_twice(store, run_id, 0, "dark", setting_of(), DARK, DARK_SPREAD)
    index = 1
    for luminaire, channel in COLUMNS:
        for level in LEVELS:
            XYZ = np.array([DARK[k] + gain_XYZ(luminaire, channel, level, k)
                            for k in range(len(HEADS))])
            _read_twice(store, run_id, index, "pattern",
                        setting_of({(luminaire, channel): level}), XYZ, SPREAD)
            index += 1
    if reference:
        every = {(lum, c): 700 for lum, c in COLUMNS}
        _read_twice(store, run_id, index, "reference", setting_of(every), DARK + 500.0, SPREAD)
    store.finish_run(run_id, "completed")
    return run_id


TARGETS_TOML = """[[targets]]
sensor = "desk-1"
E = 500
cct = 4000

[[targets]]
sensor = "desk-2"
E = 300
E_min = true

[[targets]]
sensor = "desk-3"
E = 400
x = 0.38
y = 0.38
"""
TUNE_SETTINGS = ({("L10", "W"): 600, ("L1", "R"): 300, ("L1", "G"): 400, ("L1", "B"): 100,
                  ("L1", "Y"): 200},
                 {("L10", "W"): 640, ("L1", "R"): 310, ("L1", "G"): 410, ("L1", "B"): 120,
                  ("L1", "Y"): 190},
                 {("L10", "W"): 650, ("L1", "R"): 312, ("L1", "G"): 405, ("L1", "B"): 118,
                  ("L1", "Y"): 192})
TUNE_XYZ = np.array([  # (steps, heads, 3): window (desk-3), desk-1, desk-2; the last meets all
    [[381.1, 370.0, 226.67], [471.39, 481.25, 319.46], [260.0, 280.0, 250.0]],
    [[398.38, 396.0, 248.6], [499.36, 497.5, 322.56], [300.0, 305.0, 280.0]],
    [[400.96, 400.8, 253.04], [505.2, 500.5, 322.69], [310.0, 320.0, 290.0]],
])


def tune_run(store, char_run: int, virtual: bool = True, steps: int = 3,
             killed_step: bool = False) -> int:
    """A tune of both luminaires to three sensor targets: ``steps`` whole steps of
    TUNE_SETTINGS (each head read twice, at TUNE_XYZ ± SPREAD; the third meets every
    target), then (``killed_step``) one whose readings were stored but not its tune event
    (the process killed): not a step of the run."""
    request = TargetsRequest(TARGETS_TOML, char_run, readings=2, max_steps=5)
    run_id = store.start_run(campaign_name=f"tune {request.label}",
                             campaign_toml=request.to_toml(), rig_toml=RIG_TOML,
                             streams=("meter", "tune"), virtual=virtual, run_kind="tune")
    for index in range(steps):
        setting, XYZ = setting_of(TUNE_SETTINGS[index]), TUNE_XYZ[index]
        _read_twice(store, run_id, index, "pattern", setting, XYZ, SPREAD)
        summary = {**{f"predicted_{c}": float(XYZ[1, k]) for k, c in enumerate("XYZ")},
                   **{f"measured_{c}": float(XYZ[1, k]) for k, c in enumerate("XYZ")},
                   "delta_e": 0.0, "e_error": 0.0,
                   "phase": "model" if index == 0 else "correction"}
        store.record_event(run_id, "tune", Step(index, "pattern", (0, 0, 0, 0), 0), summary,
                           setting=setting)
    if killed_step:
        _read_twice(store, run_id, steps, "pattern", setting_of(TUNE_SETTINGS[steps]),
                    TUNE_XYZ[steps], SPREAD)
        store.finish_run(run_id, "interrupted", f"stopped by the user before step {steps}")
    else:
        store.finish_run(run_id, "completed")
    return run_id


def new_store(path) -> Store:
    return Store(path)


KNOWN = ("L1", "G", 1000, "desk-2")
"""An entry given a known error, KNOWN_ERROR."""
KNOWN_ERROR = 0.042
L10_ERROR = 0.05
"""Every entry of luminaire L10 (its one channel W) is off by this: a luminaire finding."""
TINT = 0.01
"""The simulated X is this much higher than the measured (times the error): a Δu'v'."""


def entry_error(luminaire: str, channel: str, level: int, head: str) -> float:
    if (luminaire, channel, level, head) == KNOWN:
        return KNOWN_ERROR
    if luminaire == "L10":
        return L10_ERROR
    return 0.003 * ((len(channel) + level // 500 + HEADS.index(head)) % 3 - 1)


def fabricated_comparison(measured):
    """A :class:`GainComparison` of measured gains against 'simulated' ones made from them
    with :func:`entry_error` (no room solved)."""
    from rig.analysis.gains import GainComparison, GainEntry, diagnose

    sensor_of = dict(zip(HEADS, SENSORS, strict=True))
    entries = []
    for i, (luminaire, channel, level) in enumerate(measured.columns):
        for k, head in enumerate(measured.heads):
            m = measured.XYZ[i, k]
            simulated = m * (1 + entry_error(luminaire, channel, level, head)) \
                * np.array([1 + TINT, 1.0, 1.0])
            entries.append(GainEntry(luminaire, channel, level, sensor_of[head], head, m,
                                     simulated, float(measured.sem[i, k]), 0.2 + 0.1 * k))
    return GainComparison(tuple(entries), measured, "test-room",
                          "VIRTUAL fabricated channels", diagnose(entries))
