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
from drivers.dimmer import MAX_BAUDRATE, MAX_LEVEL, PARITIES, STOPBITS, parse_tcp
from drivers.errors import ConfigError
from drivers.serial_link import MAX_RETRIES, MAX_TIMEOUT_S
from drivers.specbos import BAUDRATES as SPECBOS_BAUDRATES
from rig.builtin import builtin_file
from rig.config.toml import TomlSection, parse_toml, read_toml
from rig.errors import InputError
from sim.instruments.channels import CHANNELS

VIRTUAL_PORT = "virtual"
"""The port value meaning "made by the virtual lab at run time"."""

DIMMER_DRIVERS = ("modbus-rtu", "modbus-tcp")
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
MODBUS_DEVICE_IDS = (1, 247)  # Modbus unit addresses: 0 is broadcast, 248..255 reserved
REGISTER_ADDRESSES = (0, 65535)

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
    """Overrides of the driver's register map, (channel, holding register address)."""
    parity: str | None = None
    """modbus-rtu parity, ``E``, ``O`` or ``N``; ``None``: the driver's (Modbus's 8E1)."""
    stopbits: int | None = None
    """modbus-rtu stop bits; ``None``: 1 with parity, 2 without."""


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


@dataclass(frozen=True)
class RigConfig:
    source: str
    """The file it came from; a built-in rig gives ``rig/builtin/rigs/<name>.toml``."""
    name: str
    description: str
    dimmer: DimmerConfig
    meter: InstrumentConfig | None
    spectrometer: InstrumentConfig | None
    toml_text: str
    """The file as written, for the run record."""

    @property
    def virtual(self) -> bool:
        """True when every device is made by the virtual lab (data is simulated)."""
        return self.dimmer.port == VIRTUAL_PORT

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
    top.only(("name", "description", "dimmer", "meter", "spectrometer"))
    dimmer = _dimmer(top.table("dimmer"))
    meter = _instrument(top.table("meter"), METER_DRIVERS) if top.has("meter") else None
    spectrometer = (_instrument(top.table("spectrometer"), SPECTROMETER_DRIVERS)
                    if top.has("spectrometer") else None)
    rig = RigConfig(str(source), top.string("name"), top.string("description", "", non_empty=False),
                    dimmer, meter, spectrometer, text)
    ports = {"dimmer": dimmer.port, "meter": meter and meter.port,
             "spectrometer": spectrometer and spectrometer.port}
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


def _dimmer(section: TomlSection) -> DimmerConfig:
    section.only(("driver", "port", "device_id", "max_level", "baudrate", "parity",
                  "stopbits", "timeout_s", "retries", "registers"))
    driver = section.choice("driver", DIMMER_DRIVERS)
    port = section.string("port")
    if driver == "modbus-tcp" and port != VIRTUAL_PORT:
        _check_host_port(section, port)
    for key in ("baudrate", "parity", "stopbits"):
        if driver == "modbus-tcp" and section.has(key):
            raise section.error(key, "only a modbus-rtu (serial) dimmer has a baud rate, "
                                "parity and stop bits")
    baudrate, timeout_s, retries = _serial_options(section)
    parity = section.choice("parity", PARITIES, default=None)
    stopbits = section.choice("stopbits", STOPBITS, default=None)
    registers: list[tuple[str, int]] = []
    if section.has("registers"):
        table = section.table("registers")
        table.only(CHANNELS)
        registers = [(c, table.integer(c, *REGISTER_ADDRESSES)) for c in CHANNELS if table.has(c)]
    return DimmerConfig(driver, port, section.integer("device_id", *MODBUS_DEVICE_IDS, default=1),
                        section.integer("max_level", 1, MAX_LEVEL, default=1000), baudrate,
                        timeout_s, retries, tuple(registers), parity, stopbits)


def _instrument(section: TomlSection, drivers: tuple[str, ...]) -> InstrumentConfig:
    driver = section.choice("driver", drivers)
    timing_keys = DRIVER_TIMINGS[driver]
    section.only(("driver", "port", "timeout_s", "retries", "baudrate", *timing_keys))
    port = section.string("port")
    baudrate, timeout_s, retries = _serial_options(section, DRIVER_BAUDRATES[driver])
    timings = tuple((key, section.number(key, 0.0, unit="s")) for key in timing_keys
                    if section.has(key))
    return InstrumentConfig(driver, port, timeout_s, retries, baudrate, timings)


def _check_host_port(section: TomlSection, port: str) -> None:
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
