"""A rig's luminaires: ``[[luminaires]]`` on dimmers, ``[[buses]]`` they share, their power.

Each luminaire has a ``name``, its ``channels`` (any of R, G, B, Y, W, in the order its
levels are given; default R, G, B, Y), a ``[luminaires.dimmer]`` (a ``bus`` from
``[[buses]]``, or a ``driver`` and ``port`` of its own, a Modbus ``device_id`` 1..247, a
``max_level`` and the holding ``registers`` of its channels), and optionally its electrical
``watts`` per channel at full level and a ``power_curve`` (the power fraction at each level;
linear when absent). Dimmers on one port share one link: the drivers open one Modbus client
per port and address each request by unit id.

The one-luminaire form (``[dimmer]``) is read by :mod:`rig.config.rigs` into the same
:class:`LuminaireConfig`, named :data:`SINGLE_LUMINAIRE`. Every key:
``docs/intelligent-lighting.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

from drivers.dimmer import MAX_BAUDRATE, MAX_LEVEL, PARITIES, STOPBITS, parse_tcp
from drivers.errors import ConfigError
from drivers.serial_link import MAX_RETRIES, MAX_TIMEOUT_S
from rig.config.toml import TomlSection
from rig.errors import InputError

VIRTUAL_PORT = "virtual"
"""The port value meaning "made by the virtual lab at run time"."""
LUMINAIRE_CHANNELS = ("R", "G", "B", "Y", "W")
"""Channel names a luminaire may have (W: a white channel); R, G, B, Y are the study's."""
SINGLE_LUMINAIRE = "luminaire"
"""The name of the one luminaire of a rig written in the ``[dimmer]`` form."""
DIMMER_DRIVERS = ("modbus-rtu", "modbus-tcp")
MODBUS_DEVICE_IDS = (1, 247)  # Modbus unit addresses: 0 is broadcast, 248..255 reserved
REGISTER_ADDRESSES = (0, 65535)
LINK_KEYS = ("driver", "port", "baudrate", "parity", "stopbits", "timeout_s", "retries")
SERIAL_ONLY = ("baudrate", "parity", "stopbits")


@dataclass(frozen=True)
class DimmerConfig:
    driver: str
    """``modbus-rtu`` (serial line) or ``modbus-tcp``."""
    port: str
    """A pyserial URL or device path (rtu), ``host:port`` (tcp), or ``virtual``."""
    device_id: int
    max_level: int
    baudrate: int | None
    """Serial rate for modbus-rtu; ``None`` leaves the driver's default (19200)."""
    timeout_s: float | None
    retries: int
    registers: tuple[tuple[str, int], ...]
    """Overrides of the default register map, (channel, holding register address)."""
    parity: str | None = None
    """modbus-rtu parity, ``E``, ``O`` or ``N``; ``None``: the driver's (Modbus's 8E1)."""
    stopbits: int | None = None
    """modbus-rtu stop bits; ``None``: 1 with parity, 2 without."""
    channels: tuple[str, ...] = ("R", "G", "B", "Y")
    """The channels it drives, in order; the default register of the i-th is i."""
    bus: str | None = None
    """The ``[[buses]]`` entry whose link it shares, if any."""
    owner: str = ""
    """The luminaire it dims (a private virtual link is named after it)."""

    def link_key(self) -> tuple[str, ...]:
        """Dimmers with the same key share one link (one Modbus client): the same port, or,
        where the virtual lab makes the ports, the same bus."""
        if self.port == "virtual":
            return (self.driver, self.port, self.bus or f"{self.owner}.dimmer")
        return (self.driver, self.port)

    def register_addresses(self) -> tuple[int, ...]:
        """The holding register of each channel, in channel order."""
        overrides = dict(self.registers)
        return tuple(overrides.get(c, i) for i, c in enumerate(self.channels))


@dataclass(frozen=True)
class PowerCurve:
    """Electrical power as a fraction of full power at each tabulated level, joined linearly."""

    levels: tuple[int, ...]
    fractions: tuple[float, ...]

    def fraction(self, level: float) -> float:
        import numpy as np

        return float(np.interp(level, self.levels, self.fractions))


@dataclass(frozen=True)
class LuminaireConfig:
    name: str
    channels: tuple[str, ...]
    dimmer: DimmerConfig
    watts: tuple[float, ...] | None = None
    """Electrical W of each channel at full level; None: not stated (no power objective)."""
    power_curve: PowerCurve | None = None
    """None: power is linear in level."""

    @property
    def max_level(self) -> int:
        return self.dimmer.max_level

    def power_w(self, levels) -> float:
        """Electrical power (W) at ``levels`` (one per channel)."""
        if self.watts is None:
            raise InputError(f"luminaire {self.name!r}: no watts stated; the power objective "
                             "needs each channel's electrical watts at full level")
        share = [self.power_curve.fraction(v) if self.power_curve else v / self.max_level
                 for v in levels]
        return float(sum(w * s for w, s in zip(self.watts, share, strict=True)))


def read_buses(top: TomlSection) -> dict[str, dict]:
    """``[[buses]]`` by name, each a dict of its link keys (validated by :func:`link_options`)."""
    raw = top.data.get("buses", [])
    if not isinstance(raw, list):
        raise top.error("buses", "expected [[buses]] tables, one per shared link")
    buses: dict[str, dict] = {}
    for i, entry in enumerate(raw):
        section = _section(top, "buses", i, entry)
        section.only(("name", *LINK_KEYS))
        name = section.string("name")
        if name in buses:
            raise section.error("name", f"{name!r} names a second bus; bus names are unique")
        link_options(section)  # validated here, so a bus nobody uses is still checked
        buses[name] = {k: v for k, v in entry.items() if k != "name"}
    return buses


def link_options(section: TomlSection) -> dict:
    """driver, port, baudrate, parity, stopbits, timeout_s, retries of a link, validated."""
    driver = section.choice("driver", DIMMER_DRIVERS)
    port = section.string("port")
    if driver == "modbus-tcp":
        if port != VIRTUAL_PORT:
            check_host_port(section, port)
        for key in SERIAL_ONLY:
            if section.has(key):
                raise section.error(key, "only a modbus-rtu (serial) dimmer has a baud rate, "
                                    "parity and stopbits")
    return {
        "driver": driver, "port": port,
        "baudrate": section.integer("baudrate", 1, MAX_BAUDRATE, default=None),
        "parity": section.choice("parity", PARITIES, default=None),
        "stopbits": section.choice("stopbits", STOPBITS, default=None),
        "timeout_s": section.number("timeout_s", 0.0, default=None, low_open=True, unit="s",
                                    high=MAX_TIMEOUT_S),
        "retries": section.integer("retries", 0, MAX_RETRIES, default=0),
    }


def read_dimmer(section: TomlSection, channels: tuple[str, ...],
                buses: dict[str, dict] | None = None, owner: str = "") -> DimmerConfig:
    """A dimmer table: the one-luminaire ``[dimmer]`` or a ``[luminaires.dimmer]``."""
    bus = None
    if buses is not None and section.has("bus"):
        section.only(("bus", "device_id", "max_level", "registers"))
        bus = section.string("bus")
        if bus not in buses:
            raise section.error("bus", f"{bus!r} is not a bus of this rig; its [[buses]]: "
                                f"{', '.join(buses) or 'none'}")
        link = link_options(TomlSection(section.source, buses[bus], f"buses.{bus}"))
    else:
        section.only((*LINK_KEYS, "device_id", "max_level", "registers")
                     + (("bus",) if buses is not None else ()))
        link = link_options(section)
    registers: list[tuple[str, int]] = []
    if section.has("registers"):
        table = section.table("registers")
        table.only(channels)
        registers = [(c, table.integer(c, *REGISTER_ADDRESSES)) for c in channels
                     if table.has(c)]
    dimmer = DimmerConfig(
        link["driver"], link["port"], section.integer("device_id", *MODBUS_DEVICE_IDS, default=1),
        section.integer("max_level", 1, MAX_LEVEL, default=1000), link["baudrate"],
        link["timeout_s"], link["retries"], tuple(registers), link["parity"], link["stopbits"],
        channels, bus, owner)
    addresses = dimmer.register_addresses()
    if len(set(addresses)) != len(addresses):
        raise section.error("registers", f"{dict(zip(channels, addresses, strict=True))}: two "
                            "channels on one register; each channel needs its own")
    return dimmer


def read_luminaires(top: TomlSection) -> tuple[LuminaireConfig, ...]:
    """Every ``[[luminaires]]`` entry, validated, and checked against each other."""
    buses = read_buses(top)
    raw = top.data.get("luminaires")
    if not isinstance(raw, list) or not raw:
        raise top.error("luminaires", "expected one [[luminaires]] table per luminaire")
    luminaires = []
    for i, entry in enumerate(raw):
        section = _section(top, "luminaires", i, entry)
        section.only(("name", "channels", "dimmer", "watts", "power_curve"))
        name = section.string("name")
        channels = _channels(section)
        dimmer = read_dimmer(section.table("dimmer"), channels, buses, name)
        luminaires.append(LuminaireConfig(name, channels, dimmer, _watts(section, channels),
                                          _power_curve(section, dimmer.max_level)))
    _check_unique(top, luminaires)
    unused = sorted(set(buses) - {lum.dimmer.bus for lum in luminaires})
    if unused:
        raise top.error("buses", f"{', '.join(unused)}: no luminaire's dimmer is on it; "
                        "remove it or name it in a [luminaires.dimmer] bus")
    return tuple(luminaires)


def _section(top: TomlSection, key: str, index: int, entry) -> TomlSection:
    if not isinstance(entry, dict):
        raise top.error(f"{key}[{index}]", f"{entry!r} is not allowed; expected a table")
    return TomlSection(top.source, entry, f"{key}[{index}]")


def _channels(section: TomlSection) -> tuple[str, ...]:
    value = section.data.get("channels", ["R", "G", "B", "Y"])
    allowed = ", ".join(map(repr, LUMINAIRE_CHANNELS))
    if (not isinstance(value, list) or not value or any(c not in LUMINAIRE_CHANNELS for c in value)
            or len(set(value)) != len(value)):
        raise section.error("channels", f"{value!r} is not allowed; expected a list of distinct "
                            f"channels of {allowed}")
    return tuple(value)


def _watts(section: TomlSection, channels: tuple[str, ...]) -> tuple[float, ...] | None:
    if not section.has("watts"):
        return None
    table = section.table("watts")
    table.only(channels)
    missing = [c for c in channels if not table.has(c)]
    if missing:
        raise table.error(missing[0], f"missing; watts gives every channel's electrical W at "
                          f"full level ({', '.join(channels)})")
    return tuple(table.number(c, 0.0, unit="W") for c in channels)


def _power_curve(section: TomlSection, max_level: int) -> PowerCurve | None:
    if not section.has("power_curve"):
        return None
    table = section.table("power_curve")
    table.only(("level", "fraction"))
    levels, fractions = table.data.get("level"), table.data.get("fraction")
    expected = (f"level: integers rising strictly from 0 to {max_level}; fraction: as many "
                "numbers, never falling, ending at 1 (the power at full level)")
    if (not isinstance(levels, list) or not isinstance(fractions, list)
            or len(levels) < 2 or len(levels) != len(fractions)
            or not all(isinstance(v, int) and not isinstance(v, bool) for v in levels)
            or not all(isinstance(v, int | float) and not isinstance(v, bool)
                       and v == v for v in fractions)):
        raise section.error("power_curve", f"{table.data!r} is not allowed; expected {expected}")
    if levels[0] != 0 or levels[-1] != max_level or any(
            b <= a for a, b in zip(levels, levels[1:], strict=False)):
        raise table.error("level", f"{levels!r} is not allowed; expected {expected}")
    falls = [i for i in range(1, len(fractions)) if fractions[i] < fractions[i - 1]]
    if falls:
        i = falls[0]
        raise table.error("fraction", f"{fractions!r} is not monotone: it falls from "
                          f"{fractions[i - 1]:g} at level {levels[i - 1]} to {fractions[i]:g} "
                          f"at level {levels[i]}; power never falls as a level rises "
                          f"(expected {expected})")
    if fractions[0] < 0 or fractions[-1] != 1:
        raise table.error("fraction", f"{fractions!r} is not allowed; expected {expected}")
    return PowerCurve(tuple(levels), tuple(float(v) for v in fractions))


def _check_unique(top: TomlSection, luminaires: list[LuminaireConfig]) -> None:
    names: dict[str, int] = {}
    for i, lum in enumerate(luminaires):
        if lum.name in names:
            raise top.error(f"luminaires[{i}].name", f"{lum.name!r} names a second luminaire "
                            f"(luminaires[{names[lum.name]}]); names are unique")
        names[lum.name] = i
    links: dict[tuple[str, str], DimmerConfig] = {}
    seats: dict[tuple, str] = {}
    for i, lum in enumerate(luminaires):
        d = lum.dimmer
        first = links.setdefault(d.link_key(), d)
        options = ("baudrate", "parity", "stopbits", "timeout_s", "retries")
        differs = [k for k in options if getattr(first, k) != getattr(d, k)]
        if differs:
            raise top.error(f"luminaires[{i}].dimmer", f"port {d.port!r} is shared with another "
                            f"luminaire but its {', '.join(differs)} differ; one port is one "
                            "link: declare it once as a [[buses]] entry")
        for channel, register in zip(lum.channels, d.register_addresses(), strict=True):
            seat = (*d.link_key(), d.device_id, register)
            if seat in seats:
                raise top.error(f"luminaires[{i}].dimmer", f"{lum.name} {channel} is on unit id "
                                f"{d.device_id} register {register} of port {d.port!r}, as "
                                f"{seats[seat]} is; each channel needs its own unit id and "
                                "register")
            seats[seat] = f"{lum.name} {channel}"


def check_host_port(section: TomlSection, port: str) -> None:
    # the driver's own parser decides what a host:port is; a config must also name the port
    try:
        parse_tcp(port)
        valid = ":" in port
    except ConfigError:
        valid = False
    if not valid:
        raise section.error("port", f"{port!r} is not allowed; a modbus-tcp port is "
                            f"'host:port' with port 1..65535 (e.g. '192.168.0.20:502'), "
                            f"or {VIRTUAL_PORT!r}")
