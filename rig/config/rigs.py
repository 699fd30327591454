"""Rig configurations: which driver and port each device of a lab uses.

A rig is a TOML file with a ``[dimmer]`` table (required) and ``[meter]`` and
``[spectrometer]`` tables (each optional: a rig may lack an instrument). The
built-in rig ``virtual`` (``rig/builtin/rigs/virtual.toml``) gives every port as
``virtual``: the virtual lab makes its ptys and loopback sockets at run time.
Every key is documented in ``docs/campaigns.md``.

Files are read through :mod:`rig.config.toml`, so a mistake names the file,
the dotted key and what is allowed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from drivers.cl200a import SETTINGS as CL200A_SETTINGS
from drivers.dimmer import MAX_BAUDRATE
from drivers.serial_link import MAX_RETRIES, MAX_TIMEOUT_S
from drivers.specbos import BAUDRATES as SPECBOS_BAUDRATES
from rig.builtin import builtin_file
from rig.config.luminaires import (
    SINGLE_LUMINAIRE,
    VIRTUAL_PORT,
    DimmerConfig,
    LuminaireConfig,
    read_dimmer,
    read_luminaires,
)
from rig.config.toml import TomlSection, parse_toml, read_toml
from rig.errors import InputError
from sim.instruments.channels import CHANNELS

METER_DRIVERS = ("cl200a",)
SPECTROMETER_DRIVERS = ("specbos",)
DRIVER_TIMINGS = {
    "cl200a": ("pc_mode_gap_s", "hold_settle_s", "integration_s"),
    "specbos": (),
}
"""Per driver, the waits (s) a rig may set: a CL-200A waits between its PC-mode commands,
after hold, and for the integration after a trigger (defaults 0.5 s each in the driver)."""
DRIVER_BAUDRATES = {"cl200a": (CL200A_SETTINGS["baudrate"],), "specbos": SPECBOS_BAUDRATES}
"""The rates each instrument talks at: the CL-200A 9600 only; a specbos one of three (no
``baudrate``: the driver finds it with ``*idn?``)."""
HEAD_NUMBERS = (0, 29)
"""The CL-200A's receptor heads, 00..29 (99 addresses them all)."""
SINGLE_HEAD = ""
"""The name of the one head of a meter without ``[[meter.heads]]`` (the store's default)."""


@dataclass(frozen=True)
class HeadConfig:
    head: int
    """The receptor head number, 0..29."""
    name: str
    """Unique over the rig's heads; the store's ``head`` column."""
    sensor: str
    """The scene sensor it stands at."""


@dataclass(frozen=True)
class InstrumentConfig:
    driver: str
    port: str
    timeout_s: float | None
    """``None`` leaves the driver's default."""
    retries: int
    baudrate: int | None
    timings: tuple[tuple[str, float], ...] = ()
    """Driver timing overrides in s, from :data:`DRIVER_TIMINGS` (e.g. the meter's integration)."""
    name: str = "meter"
    heads: tuple[HeadConfig, ...] = ()
    """A meter's receptor heads; empty: head 0 alone, named :data:`SINGLE_HEAD`."""

    def head_numbers(self) -> tuple[int, ...]:
        return tuple(h.head for h in self.heads) or (0,)


@dataclass(frozen=True)
class RigConfig:
    source: str
    """The file it came from; a built-in rig gives ``rig/builtin/rigs/<name>.toml``."""
    name: str
    description: str
    luminaires: tuple[LuminaireConfig, ...]
    meters: tuple[InstrumentConfig, ...]
    spectrometer: InstrumentConfig | None
    toml_text: str
    """The file as written, for the run record."""
    scene: str | None = None
    """The room the rig stands in (a built-in scene or a path relative to the rig file)."""
    single: bool = True
    """Written in the one-luminaire ``[dimmer]`` form."""
    spectrometer_distance_m: float | None = None
    """The spectroradiometer's distance from the luminaire's photometric centre on its axis
    (m): the rig's geometry, so it belongs here; a campaign may state it too, and then the
    two must agree (:func:`rig.config.campaigns.check_campaign_rig`)."""
    safe_levels: tuple[tuple[str, tuple[int, ...]], ...] = ()
    """(luminaire, levels) that every ending of a run or a tune leaves each luminaire at
    (``safe_levels`` in the TOML; default all 0): :meth:`safe_setting`."""

    def safe_setting(self) -> tuple[tuple[str, tuple[int, ...]], ...]:
        """Every luminaire's safe levels, in the rig's order (all 0 where none are given)."""
        given = dict(self.safe_levels)
        return tuple((lum.name, given.get(lum.name, (0,) * len(lum.channels)))
                     for lum in self.luminaires)

    @property
    def dimmer(self) -> DimmerConfig:
        """The dimmer of a one-luminaire rig."""
        if len(self.luminaires) != 1:
            raise InputError(f"{self.source}: this rig has {len(self.luminaires)} luminaires "
                             f"({', '.join(self.luminaire_names())}); this needs one dimmer")
        return self.luminaires[0].dimmer

    @property
    def meter(self) -> InstrumentConfig | None:
        """The (first) colour meter, if any."""
        return self.meters[0] if self.meters else None

    @property
    def many(self) -> bool:
        """True for a rig of several luminaires or several meter heads: its steps carry a
        setting and its readings a head."""
        return not self.single or len(self.heads()) > 1

    def luminaire_names(self) -> tuple[str, ...]:
        return tuple(lum.name for lum in self.luminaires)

    def luminaire(self, name: str) -> LuminaireConfig:
        for lum in self.luminaires:
            if lum.name == name:
                return lum
        raise InputError(f"{self.source}: no luminaire {name!r}; its luminaires: "
                         f"{', '.join(self.luminaire_names())}")

    def heads(self) -> tuple[tuple[InstrumentConfig, HeadConfig], ...]:
        """Every (meter, head) of the rig; a meter without heads has one, named ''."""
        return tuple((m, h) for m in self.meters
                     for h in (m.heads or (HeadConfig(0, SINGLE_HEAD, SINGLE_HEAD),)))

    @property
    def virtual(self) -> bool:
        """True when every device is made by the virtual lab (data is simulated)."""
        return self.luminaires[0].dimmer.port == VIRTUAL_PORT

    def instruments(self) -> tuple[str, ...]:
        """The instruments this rig has, of ``meter`` and ``spectrometer``."""
        return tuple(n for n in ("meter", "spectrometer") if getattr(self, n) is not None)


def builtin_rigs() -> tuple[str, ...]:
    return tuple(sorted(p.name.removesuffix(".toml") for p in builtin_file("rigs").iterdir()
                        if p.name.endswith(".toml")))


def load_rig(name_or_path: str | Path) -> RigConfig:
    """The rig config named (a built-in, e.g. ``virtual``) or at a path, validated."""
    candidate = str(name_or_path)
    if candidate in builtin_rigs():
        resource = builtin_file("rigs", f"{candidate}.toml")
        return rig_from_toml(resource.read_text(encoding="utf-8"),
                             f"rig/builtin/rigs/{candidate}.toml")
    path = Path(name_or_path)
    if not path.exists():
        raise InputError(f"{path}: no such rig config file, and not a built-in rig "
                         f"(built-in: {', '.join(builtin_rigs())})")
    text, data = read_toml(path)
    return rig_from_toml(text, path, data)


def rig_from_toml(text: str, source: Path | str, data: dict | None = None) -> RigConfig:
    """Validate a rig config given as text (e.g. the copy kept in a run record); ``data`` is
    the text already parsed, when the caller has it."""
    top = TomlSection(source, parse_toml(text, source) if data is None else data)
    top.only(("name", "description", "scene", "dimmer", "buses", "luminaires", "meter",
              "spectrometer", "spectrometer_distance_m", "safe_levels"))
    single = top.has("dimmer")
    if not single and not top.has("luminaires"):
        raise InputError(f"{source}: missing key 'dimmer'; expected a table [dimmer] (one "
                         "luminaire) or [[luminaires]] tables (several)")
    if single and top.has("luminaires"):
        raise top.error("luminaires", "give either [dimmer] (one luminaire) or [[luminaires]] "
                        "(several), not both")
    if single:
        if top.has("buses"):
            raise top.error("buses", "only with [[luminaires]]: a [dimmer] has a port of its own")
        luminaires = (LuminaireConfig(SINGLE_LUMINAIRE, CHANNELS, read_dimmer(
            top.table("dimmer"), CHANNELS, owner=SINGLE_LUMINAIRE)),)
    else:
        luminaires = read_luminaires(top)
    meters = _meters(top)
    spectrometer = (_instrument(top.table("spectrometer"), SPECTROMETER_DRIVERS)
                    if top.has("spectrometer") else None)
    scene = top.string("scene") if top.has("scene") else None
    distance_m = None
    if top.has("spectrometer_distance_m"):
        if spectrometer is None:
            raise top.error("spectrometer_distance_m", "only with a [spectrometer] table")
        distance_m = top.number("spectrometer_distance_m", 0.0, low_open=True, unit="m")
    rig = RigConfig(str(source), top.string("name"), top.string("description", "", non_empty=False),
                    luminaires, meters, spectrometer, text, scene, single, distance_m,
                    _safe_levels(top, luminaires))
    ports = {f"luminaires[{i}].dimmer" if not single else "dimmer": lum.dimmer.port
             for i, lum in enumerate(luminaires)}
    ports.update({("meter" if len(meters) == 1 else f"meter[{i}]"): m.port
                  for i, m in enumerate(meters)})
    ports["spectrometer"] = spectrometer and spectrometer.port
    virtual = sorted(k for k, p in ports.items() if p == VIRTUAL_PORT)
    real = sorted(k for k, p in ports.items() if p and p != VIRTUAL_PORT)
    if virtual and real:
        # The virtual lab links the instruments' readings to the dimmer's levels
        # through simulated light: a real meter cannot see a virtual luminaire.
        raise InputError(
            f"{source}: key '{real[0]}.port': real ports ({', '.join(real)}) mixed with "
            f"{VIRTUAL_PORT!r} ports ({', '.join(virtual)}); allowed: all devices "
            f"{VIRTUAL_PORT!r} or none"
        )
    return rig


def _safe_levels(top: TomlSection, luminaires: tuple[LuminaireConfig, ...]
                 ) -> tuple[tuple[str, tuple[int, ...]], ...]:
    """``[safe_levels]``: one table of channel levels for every luminaire (``R = 0, ...``;
    a luminaire takes the channels it has), or one table per luminaire
    (``[safe_levels.<luminaire>]``); a channel not given is 0."""
    if not top.has("safe_levels"):
        return ()
    section = top.table("safe_levels")
    names = tuple(lum.name for lum in luminaires)
    if section.data and all(isinstance(v, dict) for v in section.data.values()):
        section.only(names)
        return tuple((lum.name, _channel_levels(section.table(lum.name), lum))
                     for lum in luminaires if section.has(lum.name))
    channels = tuple(dict.fromkeys(c for lum in luminaires for c in lum.channels))
    section.only(channels)
    return tuple((lum.name, _channel_levels(section, lum, only=False)) for lum in luminaires)


def _channel_levels(section: TomlSection, lum: LuminaireConfig, only: bool = True
                    ) -> tuple[int, ...]:
    if only:
        section.only(lum.channels)
    return tuple(section.integer(c, 0, lum.max_level, default=0) for c in lum.channels)


def _meters(top: TomlSection) -> tuple[InstrumentConfig, ...]:
    """``[meter]`` (one) or ``[[meter]]`` (several, each with a ``name``), with their heads."""
    if not top.has("meter"):
        return ()
    raw = top.data["meter"]
    several = isinstance(raw, list)
    entries = raw if several else [raw]
    meters, head_names, ports = [], {}, {}
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict):
            raise top.error(f"meter[{i}]" if several else "meter", "expected a table")
        section = TomlSection(top.source, entry, f"meter[{i}]" if several else "meter")
        meter = _instrument(section, METER_DRIVERS, several)
        if meter.port != VIRTUAL_PORT and meter.port in ports:
            raise section.error("port", f"{meter.port!r} is the port of {ports[meter.port]} too; "
                                "one meter per port (a meter's heads share its port)")
        ports[meter.port] = meter.name
        for head in meter.heads:
            if head.name in head_names:
                raise section.error("heads", f"head name {head.name!r} is used twice ("
                                    f"{head_names[head.name]}); head names are unique")
            head_names[head.name] = f"{meter.name} head {head.head:02d}"
        meters.append(meter)
    names = [m.name for m in meters]
    if len(set(names)) != len(names):
        raise top.error("meter", f"meter names {names!r}: each [[meter]] needs its own name")
    return tuple(meters)


def _heads(section: TomlSection) -> tuple[HeadConfig, ...]:
    raw = section.data.get("heads", [])
    if not isinstance(raw, list):
        raise section.error("heads", "expected [[meter.heads]] tables, one per receptor head")
    heads, numbers = [], set()
    for i, entry in enumerate(raw):
        if not isinstance(entry, dict):
            raise section.error(f"heads[{i}]", "expected a table")
        head = TomlSection(section.source, entry, section.dotted(f"heads[{i}]"))
        head.only(("head", "name", "sensor"))
        number = head.integer("head", *HEAD_NUMBERS)
        if number in numbers:
            raise head.error("head", f"head {number:02d} is listed twice")
        numbers.add(number)
        name = head.string("name")
        heads.append(HeadConfig(number, name, head.string("sensor", name)))
    return tuple(heads)


def _serial_options(section: TomlSection, baudrates: tuple[int, ...] | None = None
                    ) -> tuple[int | None, float | None, int]:
    if baudrates is None:
        baudrate = section.integer("baudrate", 1, MAX_BAUDRATE, default=None)
    else:
        baudrate = section.choice("baudrate", baudrates, default=None)
    timeout_s = section.number("timeout_s", 0.0, default=None, low_open=True, unit="s",
                               high=MAX_TIMEOUT_S)
    retries = section.integer("retries", 0, MAX_RETRIES, default=0)
    return baudrate, timeout_s, retries


def _instrument(section: TomlSection, drivers: tuple[str, ...],
                named: bool = False) -> InstrumentConfig:
    driver = section.choice("driver", drivers)
    timing_keys = DRIVER_TIMINGS[driver]
    extra = ("name", "heads") if drivers == METER_DRIVERS else ()
    section.only(("driver", "port", "timeout_s", "retries", "baudrate", *timing_keys, *extra))
    port = section.string("port")
    baudrate, timeout_s, retries = _serial_options(section, DRIVER_BAUDRATES[driver])
    timings = tuple((key, section.number(key, 0.0, unit="s")) for key in timing_keys
                    if section.has(key))
    if not extra:
        return InstrumentConfig(driver, port, timeout_s, retries, baudrate, timings)
    name = section.string("name") if named else section.string("name", "meter")
    return InstrumentConfig(driver, port, timeout_s, retries, baudrate, timings, name,
                            _heads(section))
