"""What a ``rig tune`` asks for: the target, the objective, the tolerances; kept in the run.

:class:`TuneRequest` is written into the run's record as TOML (:meth:`TuneRequest.to_toml`;
the ``campaign_toml`` column of a run of kind ``tune``), so ``rig resume`` continues from
what the run was started with, never from options typed again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rig.config.toml import MAX_DURATION_S, TomlSection, parse_toml
from rig.errors import InputError
from sim.instruments.tuning import OBJECTIVES

TARGET_FORMS = "E=LX,x=X,y=Y or E=LX,cct=K,duv=D (duv default 0)"
QUALITIES = ("draft", "normal", "high")
MAX_STEPS, MAX_READINGS = 1000, 10000
"""Bounds of --max-steps and --readings (a huge count was an endless or overflowing loop)."""
DEFAULT_MAX_READINGS = 64
"""``--max-readings``: a standard error falls as 1 / sqrt(n), so 64 readings halve the
standard error of the first 16 (the default ``--readings``); beyond, each halving costs four
times the readings."""


def parse_target(text: str) -> tuple[float, float, float]:
    """``E=500,x=0.40,y=0.39`` or ``E=500,cct=3500,duv=0`` as (E in lx, x, y)."""
    parts: dict[str, float] = {}
    for item in filter(None, (p.strip() for p in text.split(","))):
        key, sep, value = item.partition("=")
        key = key.strip()
        key = "E" if key in ("E", "e") else key.lower()
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not sep or key in parts or key not in ("E", "x", "y", "cct", "duv") \
                or not math.isfinite(number):
            raise InputError(f"--target {text!r}: expected {TARGET_FORMS}, each a number")
        parts[key] = number
    if set(parts) not in ({"E", "x", "y"}, {"E", "cct"}, {"E", "cct", "duv"}):
        raise InputError(f"--target {text!r}: expected {TARGET_FORMS}")
    if not parts["E"] > 0:
        raise InputError(f"--target {text!r}: E={parts['E']:g}: expected an illuminance > 0 "
                         "(lx)")
    if "cct" in parts:
        from sim.colour.quality import CCT_Duv_to_xy

        if not 1000 <= parts["cct"] <= 25000 or not abs(parts.get("duv", 0.0)) <= 0.05:
            raise InputError(f"--target {text!r}: expected cct 1000..25000 K and duv "
                             "-0.05..0.05")
        x, y = (float(v) for v in CCT_Duv_to_xy(parts["cct"], parts.get("duv", 0.0)))
    else:
        x, y = parts["x"], parts["y"]
        if not (0 < x < 1 and 0 < y < 1 and x + y < 1):
            raise InputError(f"--target {text!r}: x={x:g}, y={y:g} is no chromaticity; "
                             "expected 0 < x, 0 < y, x + y < 1")
    return parts["E"], x, y


@dataclass(frozen=True)
class TuneRequest:
    target: str
    """As given (``E=500,cct=3500``); :attr:`E_lx`, :attr:`x`, :attr:`y` follow from it."""
    characterization: int
    """The characterisation run (in the same store) whose channel model predicts."""
    objective: str = "ra"
    tolerance_de: float = 0.5
    tolerance_e: float = 0.01
    max_steps: int = 8
    readings: int = 16
    """Meter readings per step at least, averaged: the virtual lab's meter scatters by
    about ΔE*ab 0.5 per reading at 40 lx, 2 at 9 lx (a 0.1 lx floor and 0.2 % in each
    channel)."""
    settle_s: float = 1.0
    warmup_s: float = 0.0
    """The model step's levels are shown this long before the first reading (virtual time
    on the virtual lab): the heat sink warms as it would under the pattern."""
    scene: str | None = None
    """A scene file (absolute path): the target is at its sensor :attr:`sensor`."""
    sensor: str | None = None
    quality: str = "draft"
    """The scene transport's quality (``rig illuminance --quality``)."""
    max_readings: int = DEFAULT_MAX_READINGS
    """More readings are taken, one at a time up to this many, while the step's standard
    error exceeds a third of a tolerance (docs/tune.md, "Uncertainty")."""
    white: str = "D65"
    """The CIELAB white of ΔE*ab (``--white``)."""

    def __post_init__(self):
        self.target_xy()  # refuse a bad target at once
        check_loop(self)
        if not self.readings <= self.max_readings <= MAX_READINGS:
            raise InputError(f"--max-readings {self.max_readings}: expected a whole number "
                             f"{self.readings} (--readings)..{MAX_READINGS}")
        from sim.colour.datasets import white_xy
        from sim.errors import SimError

        try:
            white_xy(self.white)
        except SimError as error:
            raise InputError(f"--white: {error}") from None
        if self.objective not in OBJECTIVES:
            raise InputError(f"--objective {self.objective!r}: allowed values: "
                             f"{', '.join(OBJECTIVES)}")
        if (self.scene is None) != (self.sensor is None):
            raise InputError("--scene SCENE.toml and --sensor NAME go together: the target "
                             "is at that sensor of the scene")
        if self.quality not in QUALITIES:
            raise InputError(f"--quality {self.quality!r}: allowed values: "
                             f"{', '.join(QUALITIES)}")

    def target_xy(self) -> tuple[float, float, float]:
        return parse_target(self.target)

    def to_toml(self) -> str:
        lines = ["# rig tune: the request this run was started with", "[tune]",
                 f"target = {_quoted(self.target)}", f"characterization = {self.characterization}",
                 f"objective = {_quoted(self.objective)}",
                 f"tolerance_de = {self.tolerance_de!r}", f"tolerance_e = {self.tolerance_e!r}",
                 f"max_steps = {self.max_steps}", f"readings = {self.readings}",
                 f"settle_s = {self.settle_s!r}",
                 f"warmup_s = {self.warmup_s!r}", f"quality = {_quoted(self.quality)}",
                 f"max_readings = {self.max_readings}", f"white = {_quoted(self.white)}"]
        if self.scene is not None:
            lines += [f"scene = {_quoted(self.scene)}", f"sensor = {_quoted(self.sensor)}"]
        return "\n".join(lines) + "\n"


def check_loop(request) -> None:
    """The options every tune's loop takes, each refused in one line naming its flag:
    tolerances, steps, readings, waits and the transport's quality."""
    for name, value in (("--tolerance-de", request.tolerance_de),
                        ("--tolerance-e", request.tolerance_e)):
        if not (math.isfinite(value) and value > 0):
            raise InputError(f"{name} {value}: expected a number > 0")
    for name, value, high in (("--max-steps", request.max_steps, MAX_STEPS),
                              ("--readings", request.readings, MAX_READINGS)):
        if not 1 <= value <= high:
            raise InputError(f"{name} {value}: expected a whole number 1..{high}")
    for name, value in (("--settle-s", request.settle_s), ("--warmup-s", request.warmup_s)):
        if not (math.isfinite(value) and 0 <= value <= MAX_DURATION_S):
            raise InputError(f"{name} {value}: expected seconds 0..{MAX_DURATION_S:g}")
    if request.quality not in QUALITIES:
        raise InputError(f"--quality {request.quality!r}: allowed values: "
                         f"{', '.join(QUALITIES)}")


def _quoted(text: str) -> str:
    """``text`` as a TOML basic string: backslash, quote and every control character
    (a targets file's newlines) escaped, so the request reads back as written."""
    escaped = text.replace("\\", "\\\\").replace('"', '\\"')
    return '"' + "".join(_CONTROL.get(c, c) for c in escaped) + '"'


_CONTROL = {"\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}
_CONTROL.update({chr(i): f"\\u{i:04X}" for i in [*range(0x20), 0x7F] if chr(i) not in _CONTROL})


def request_from_toml(text: str, source: str) -> TuneRequest:
    """The request of a tune run's record (its ``campaign_toml``)."""
    top = TomlSection(source, parse_toml(text, source))
    top.only(("tune",))
    tune = top.table("tune")
    tune.only(("target", "characterization", "objective", "tolerance_de", "tolerance_e",
               "max_steps", "readings", "settle_s", "warmup_s", "quality", "scene", "sensor",
               "max_readings", "white"))
    return TuneRequest(
        tune.string("target"), tune.integer("characterization", 1),
        tune.choice("objective", tuple(OBJECTIVES)),
        tune.number("tolerance_de", 0.0, low_open=True),
        tune.number("tolerance_e", 0.0, low_open=True), tune.integer("max_steps", 1),
        tune.integer("readings", 1), tune.number("settle_s", 0.0), tune.number("warmup_s", 0.0),
        scene=tune.string("scene", None), sensor=tune.string("sensor", None),
        quality=tune.choice("quality", QUALITIES),
        # a run stored before these keys read every step's --readings only, against D65
        max_readings=tune.integer("max_readings", 1, default=None) or
        tune.integer("readings", 1),
        white=tune.string("white", "D65"))
