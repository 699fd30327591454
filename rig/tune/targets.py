"""``rig tune --targets TARGETS.toml``: per-sensor targets for a rig of several luminaires.

A targets file is ``[[targets]]`` tables, one per sensor that has a target::

    [[targets]]
    sensor = "desk-1"      # a sensor of the scene, where a meter head stands
    E = 500                # illuminance, lx
    cct = 4000             # optional chromaticity: cct (K) with duv (default 0) ...
    duv = 0.0
    # x = 0.38             # ... or x and y
    # y = 0.38
    # E_min = true         # E is a floor (E >= 500), not an equality

The request (:class:`TargetsRequest`) is kept in the tune run's record as TOML, the targets
file's text within it, so ``rig resume`` continues from what the run was started with.
"""

from __future__ import annotations

from dataclasses import dataclass

from rig.config.toml import TomlSection, parse_toml, read_toml
from rig.errors import InputError
from rig.tune.request import MAX_READINGS, QUALITIES, _quoted, check_loop
from sim.instruments.lighting_control import SensorTarget

LIGHTING_OBJECTIVES = {"power": "least electrical power (the rig's watts and power curves)",
                       "flux": "least radiant flux"}
"""The objectives of a tune of several luminaires: both linear in the levels, so the model
step is a linear programme. The one-luminaire metamer objectives (Ra, Rf) score one spectrum;
with several luminaires each sensor sees another, so they are not offered here."""


def read_targets_text(text: str, source: str) -> tuple[SensorTarget, ...]:
    top = TomlSection(source, parse_toml(text, source))
    top.only(("targets",))
    raw = top.data.get("targets")
    if not isinstance(raw, list) or not raw:
        raise InputError(f"{source}: expected [[targets]] tables, one per sensor with a target "
                         "(sensor, E, and optionally cct/duv or x/y, E_min)")
    goals, seen = [], set()
    for i, entry in enumerate(raw):
        if not isinstance(entry, dict):
            raise top.error(f"targets[{i}]", "expected a table")
        t = TomlSection(source, entry, f"targets[{i}]")
        t.only(("sensor", "E", "E_min", "cct", "duv", "x", "y"))
        sensor = t.string("sensor")
        if sensor in seen:
            raise t.error("sensor", f"{sensor!r} has a second target; one per sensor")
        seen.add(sensor)
        E = t.number("E", 0.0, low_open=True, unit="lx")
        floor = t.boolean("E_min", default=False)
        if t.has("cct") and (t.has("x") or t.has("y")):
            raise t.error("cct", "give cct (with duv) or x and y, not both")
        if t.has("duv") and not t.has("cct"):
            raise t.error("duv", "only with cct")
        if t.has("cct"):
            cct = t.number("cct", 1000.0, unit="K", high=25000.0)
            duv = t.number("duv", -0.05, default=0.0, high=0.05)
            goals.append(SensorTarget.from_cct(sensor, E, cct, duv, floor))
            continue
        xy = None
        if t.has("x") or t.has("y"):
            x, y = t.number("x", 0.0, low_open=True, high=1.0), \
                t.number("y", 0.0, low_open=True, high=1.0)
            if not x + y < 1:
                raise t.error("y", f"x={x:g}, y={y:g} is no chromaticity; expected x + y < 1")
            xy = (x, y)
        goals.append(SensorTarget(sensor, E, floor, xy))
    return tuple(goals)


def read_targets(path) -> tuple[str, tuple[SensorTarget, ...]]:
    """(the file's text, its targets)."""
    text, _ = read_toml(path)
    return text, read_targets_text(text, str(path))


def check_sensors(goals, sensors: tuple[str, ...], where: str, source: str) -> None:
    unknown = [g.sensor for g in goals if g.sensor not in sensors]
    if unknown:
        raise InputError(f"{source}: target sensor(s) {', '.join(map(repr, unknown))} not in "
                         f"{where} (its sensors with a head: {', '.join(sensors) or 'none'})")


@dataclass(frozen=True)
class TargetsRequest:
    targets_toml: str
    """The targets file's text, as given."""
    characterization: int
    objective: str = "power"
    tolerance_de: float = 0.5
    tolerance_e: float = 0.01
    max_steps: int = 8
    readings: int = 16
    settle_s: float = 1.0
    warmup_s: float = 0.0
    scene: str | None = None
    """The room (a scene file); None: the rig's ``scene``."""
    quality: str = "draft"
    source: str = "TARGETS"
    meter_model: str | None = None
    """Simulate the heads through a meter's filters: ``lab`` (the virtual lab's) or a TOML
    with a ``[meter]`` table (``rig compare --gains --meter-model``); None: CIE XYZ."""
    max_readings: int | None = None
    """More readings, one at a time up to this, while a head's standard error exceeds a
    third of a tolerance or a head is within them by less than twice it; None (a run
    stored before it existed): ``readings`` exactly."""

    @property
    def reading_limit(self) -> int:
        return self.readings if self.max_readings is None else max(self.max_readings,
                                                                   self.readings)

    def __post_init__(self):
        self.goals  # noqa: B018 - refuse a bad targets text at once
        if self.max_readings is not None and \
                not self.readings <= self.max_readings <= MAX_READINGS:
            raise InputError(f"--max-readings {self.max_readings}: expected a whole number "
                             f"{self.readings} (--readings)..{MAX_READINGS}")
        if self.objective not in LIGHTING_OBJECTIVES:
            raise InputError(f"--objective {self.objective!r}: with several luminaires allowed "
                             f"values: {', '.join(LIGHTING_OBJECTIVES)}")
        check_loop(self)

    @property
    def goals(self) -> tuple[SensorTarget, ...]:
        return read_targets_text(self.targets_toml, self.source)

    @property
    def label(self) -> str:
        return f"{len(self.goals)} sensor targets"

    def to_toml(self) -> str:
        lines = ["# rig tune --targets: the request this run was started with", "[tune]",
                 f"targets_toml = {_quoted(self.targets_toml)}",
                 f"characterization = {self.characterization}",
                 f"objective = {_quoted(self.objective)}",
                 f"tolerance_de = {self.tolerance_de!r}", f"tolerance_e = {self.tolerance_e!r}",
                 f"max_steps = {self.max_steps}", f"readings = {self.readings}",
                 f"settle_s = {self.settle_s!r}", f"warmup_s = {self.warmup_s!r}",
                 f"quality = {_quoted(self.quality)}", f"source = {_quoted(self.source)}"]
        if self.scene is not None:
            lines.append(f"scene = {_quoted(self.scene)}")
        if self.meter_model is not None:
            lines.append(f"meter_model = {_quoted(self.meter_model)}")
        if self.max_readings is not None:
            lines.append(f"max_readings = {self.max_readings}")
        return "\n".join(lines) + "\n"


def is_targets_request(text: str) -> bool:
    return "targets_toml" in parse_toml(text, "tune request").get("tune", {})


def targets_request_from_toml(text: str, source: str) -> TargetsRequest:
    top = TomlSection(source, parse_toml(text, source))
    top.only(("tune",))
    tune = top.table("tune")
    tune.only(("targets_toml", "characterization", "objective", "tolerance_de", "tolerance_e",
               "max_steps", "readings", "settle_s", "warmup_s", "quality", "scene", "source",
               "meter_model", "max_readings"))
    return TargetsRequest(
        tune.string("targets_toml"), tune.integer("characterization", 1),
        tune.choice("objective", tuple(LIGHTING_OBJECTIVES)),
        tune.number("tolerance_de", 0.0, low_open=True),
        tune.number("tolerance_e", 0.0, low_open=True), tune.integer("max_steps", 1),
        tune.integer("readings", 1), tune.number("settle_s", 0.0), tune.number("warmup_s", 0.0),
        scene=tune.string("scene", None), quality=tune.choice("quality", QUALITIES),
        source=tune.string("source", "TARGETS"), meter_model=tune.string("meter_model", None),
        max_readings=tune.integer("max_readings", 1) if tune.has("max_readings") else None)
