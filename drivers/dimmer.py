"""Modbus LED dimmer (R, G, B, Y by default; any number of channels), over RTU (serial)
or TCP, with pymodbus; several dimmers may share one link (an RS-485 bus).

Register map: configurable, default as in docs/protocols.md section 3.
``set_levels`` writes the channels with one request (function 16) per run of
contiguous registers (one request for the default map, so the colour changes in
one step), reads them back (function 3) and applies them again if the device
reset. After connecting, the dimmer is asked once for its identification
(function 43 / MEI 14); a dimmer without it keeps the declared identity. Every
request goes through the dimmer's :class:`drivers.modbus_link.ModbusLink`: its own
(``Dimmer(port)``, ``Dimmer(tcp=...)``) or one shared with other dimmers on the same
port (``Dimmer(link=link, device_id=3)``), whose lock keeps one exchange on the line
at a time.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from pymodbus.constants import DeviceInformation
from pymodbus.exceptions import ConnectionException, ModbusException, ModbusIOException

from drivers.errors import (
    ConfigError,
    ConnectionLost,
    DeviceTimeout,
    DimmerError,
    DimmerVerifyError,
    ProtocolError,
)
from drivers.modbus_link import (
    DEFAULT_BAUDRATE,
    DEFAULT_PARITY,
    DEFAULT_RETRIES,
    DEFAULT_TIMEOUT_S,
    MAX_BAUDRATE,
    PARITIES,
    STOPBITS,
    ModbusLink,
    RtuClient,
    check_serial,
    default_stopbits,
    parse_tcp,
)
from drivers.serial_link import check_link, with_retries

__all__ = [
    "CHANNELS", "DEFAULT_BAUDRATE", "DEFAULT_MAP", "DEFAULT_MAX_LEVEL", "DEFAULT_PARITY",
    "MAX_BAUDRATE", "MAX_LEVEL", "MAX_WRITE_REGISTERS", "PARITIES", "STOPBITS", "Dimmer",
    "ModbusLink", "RegisterMap", "RtuClient", "check_serial", "default_stopbits",
    "identity_from", "parse_tcp", "register_runs",
]

log = logging.getLogger("drivers.dimmer")
CHANNELS = ("R", "G", "B", "Y")
"""The channel names of the default (4-channel) map."""
VENDOR_NAME, PRODUCT_CODE, PRODUCT_NAME = 0x00, 0x01, 0x04
"""Object ids of Read Device Identification (function 43 / MEI 14) answers."""
MAX_REGISTER = 0xFFFF
MAX_WRITE_REGISTERS = 123
"""Registers one function 16 may write (Modbus Application Protocol V1.1b3)."""


@dataclass(frozen=True)
class RegisterMap:
    """Holding-register addresses. ``channels``: one register per channel (1 or more,
    distinct, in the order ``set_levels`` takes the levels; contiguous registers are
    written in one request); ``names``: the channels' names (empty: R, G, B, Y for four
    channels, W for one, else C1, C2, ...; :attr:`channel_names`). The fade, PWM-cycle
    and reset registers must not be channel registers."""

    channels: tuple[int, ...] = (0, 1, 2, 3)
    fade_ms: int = 4
    pwm_cycle: int = 6
    reset: int = 100
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        channels = tuple(self.channels)
        object.__setattr__(self, "channels", channels)
        where = f"register map channels={channels}"
        if not channels:
            raise ConfigError(f"{where}: give at least one channel register")
        for register in (*channels, self.fade_ms, self.pwm_cycle, self.reset):
            if not isinstance(register, int) or isinstance(register, bool) or \
                    not 0 <= register <= MAX_REGISTER:
                raise ConfigError(f"{where}: register {register!r}: allowed whole numbers "
                                  f"0..{MAX_REGISTER}")
        twice = sorted({r for r in channels if channels.count(r) > 1})
        if twice:
            raise ConfigError(f"{where}: register {twice[0]} is given to two channels; each "
                              f"channel needs its own register")
        for role in ("fade_ms", "pwm_cycle", "reset"):
            if getattr(self, role) in channels:
                raise ConfigError(f"{where}: register {getattr(self, role)} is also the "
                                  f"{role} register; give {role}= another register")
        names = tuple(self.names)
        object.__setattr__(self, "names", names)
        if names and (len(names) != len(channels) or len(set(names)) != len(names)):
            raise ConfigError(f"{where}: names={names}: give one distinct name per channel "
                              f"({len(channels)})")

    @property
    def channel_names(self) -> tuple[str, ...]:
        """``names``, or the default names for this many channels (R, G, B, Y; W; C1..)."""
        return self.names or default_names(len(self.channels))

    def runs(self) -> tuple[tuple[int, tuple[int, ...]], ...]:
        """The channel registers as runs of contiguous addresses: (first register,
        channel indices in address order), each run at most MAX_WRITE_REGISTERS long."""
        return register_runs(self.channels)


def default_names(count: int) -> tuple[str, ...]:
    """R, G, B, Y for four channels, W for one, else C1..Cn.

    >>> default_names(4), default_names(1), default_names(2)
    (('R', 'G', 'B', 'Y'), ('W',), ('C1', 'C2'))
    """
    if count == len(CHANNELS):
        return CHANNELS
    return ("W",) if count == 1 else tuple(f"C{i + 1}" for i in range(count))


def register_runs(channels: tuple[int, ...]) -> tuple[tuple[int, tuple[int, ...]], ...]:
    """Channel registers grouped into runs of contiguous addresses, for one request each.

    >>> register_runs((0, 1, 2, 3))
    ((0, (0, 1, 2, 3)),)
    >>> register_runs((10, 0, 1, 11))  # channel indices, by address
    ((0, (1, 2)), (10, (0, 3)))
    """
    order = sorted(range(len(channels)), key=lambda index: channels[index])
    runs: list[tuple[int, list[int]]] = []
    for index in order:
        register = channels[index]
        if runs and register == runs[-1][0] + len(runs[-1][1]) and \
                len(runs[-1][1]) < MAX_WRITE_REGISTERS:
            runs[-1][1].append(index)
        else:
            runs.append((register, [index]))
    return tuple((first, tuple(indices)) for first, indices in runs)


DEFAULT_MAP = RegisterMap()
DEFAULT_MAX_LEVEL = 1000
MAX_LEVEL = 65535
"""The highest level a holding register (16 bits) can hold."""


def identity_from(information: dict[int, bytes | list[bytes]]) -> str | None:
    """Vendor name + product name (else product code) from a function 43 answer.

    >>> identity_from({0: b"Acme", 1: b"D4", 4: b"LED dimmer"})
    'Acme LED dimmer'
    >>> identity_from({0: b"Acme", 1: b"D4"})
    'Acme D4'
    >>> identity_from({2: b"1.0"}) is None
    True
    """
    def text(object_id: int) -> str:
        value = information.get(object_id, b"")
        value = b" ".join(value) if isinstance(value, list) else value
        return value.decode("latin-1").strip()

    parts = (text(VENDOR_NAME), text(PRODUCT_NAME) or text(PRODUCT_CODE))
    return " ".join(part for part in parts if part) or None


class Dimmer:
    """A Modbus dimmer (unit ``device_id``) on a serial ``port`` URL (RTU), a ``tcp``
    HOST:PORT, or a shared ``link`` (:class:`drivers.modbus_link.ModbusLink`).

    With ``port`` or ``tcp`` the dimmer makes a link of its own from ``baudrate``,
    ``parity``, ``stopbits`` (RTU), ``timeout_s`` and ``retries``; with ``link`` those
    are the link's (giving them too is refused) and ``retries`` defaults to the link's.
    ``identity`` is the declared one until the dimmer names itself: if it answers Read
    Device Identification, ``identity`` becomes its vendor and product name (the
    emulator's says EMULATED).
    """

    def __init__(self, port: str | None = None, *, tcp: str | None = None,
                 link: ModbusLink | None = None, device_id: int = 1,
                 register_map: RegisterMap = DEFAULT_MAP, max_level: int = DEFAULT_MAX_LEVEL,
                 timeout_s: float | None = None, retries: int | None = None,
                 baudrate: int | None = None, parity: str | None = None,
                 stopbits: int | None = None, identity: str | None = None) -> None:
        if sum(where is not None for where in (port, tcp, link)) != 1:
            raise ConfigError("dimmer: give exactly one of port (Modbus RTU URL), tcp "
                              "HOST:PORT or link (a shared ModbusLink)")
        if not 1 <= device_id <= 247:
            raise ConfigError(f"device_id={device_id}: allowed 1..247")
        if not 1 <= max_level <= MAX_LEVEL:
            raise ConfigError(f"max_level={max_level}: allowed 1..{MAX_LEVEL}")
        self.map, self.max_level, self.device_id = register_map, max_level, device_id
        self.channels = register_map.channel_names
        identity = identity or f"Modbus {len(self.channels)}-channel LED dimmer"
        if link is not None:
            given = [name for name, value in (("timeout_s", timeout_s), ("baudrate", baudrate),
                                              ("parity", parity), ("stopbits", stopbits))
                     if value is not None]
            if given:
                raise ConfigError(f"dimmer (id {device_id}): {', '.join(given)}: settings of "
                                  f"the shared link; give them to its ModbusLink")
            retries = link.retries if retries is None else retries
            check_link("dimmer", link.timeout_s, retries)
            self._own_link = False
        else:
            retries = DEFAULT_RETRIES if retries is None else retries
            timeout_s = DEFAULT_TIMEOUT_S if timeout_s is None else timeout_s
            check_link("dimmer", timeout_s, retries)
            if port is not None:
                line = check_serial(DEFAULT_BAUDRATE if baudrate is None else baudrate,
                                    DEFAULT_PARITY if parity is None else parity, stopbits)
                link = ModbusLink(port, baudrate=line[0], parity=line[1], stopbits=line[2],
                                  timeout_s=timeout_s, retries=retries, connect=False)
            else:
                link = ModbusLink(tcp=tcp, timeout_s=timeout_s, retries=retries,
                                  connect=False)
            self._own_link = True
        self.link, self.retries, self.identity = link, retries, identity
        self.serial_settings = link.serial_settings
        self._where = link.where
        self.name = f"{identity} (id {device_id}) on {self._where}"
        self._check_registers_free()
        link.attach(self, self.name)
        self._rename(identity)
        self._identify()

    @property
    def _client(self):
        """The link's pymodbus client (for a request past the driver's checks, in tests)."""
        return self.link.client

    def _check_registers_free(self) -> None:
        """Refuse a channel register another dimmer on the link already drives."""
        mine = set(self.map.channels)
        for other in self.link.devices:
            if isinstance(other, Dimmer) and other.device_id == self.device_id and \
                    mine & set(other.map.channels):
                shared = sorted(mine & set(other.map.channels))
                raise ConfigError(f"{self.name}: unit {self.device_id} register "
                                  f"{shared[0]} is already a channel of {other.name}; two "
                                  f"dimmers on one unit need different registers")

    def _rename(self, identity: str) -> None:
        self.identity = identity
        self.name = f"{identity} (id {self.device_id}) on {self._where}"
        self.link.declare(self.device_id, identity)

    def _identify(self) -> None:
        """Ask function 43 / MEI 14 once, no retry: many cheap dimmers lack it.

        An answer renames the dimmer; an exception reply, a garbled reply or
        none within one timeout keeps the declared identity (logged at debug).
        """
        command = "identify (function 43 / MEI 14)"
        try:
            response = self.link.exchange(self.name, lambda client: (
                client.read_device_information(read_code=DeviceInformation.REGULAR,
                                               device_id=self.device_id)))
        except ConnectionException as error:
            self.close()
            raise ConnectionLost(f"{self.name}: connection lost during {command} ({error}); "
                                 f"reconnect the dimmer and run again") from error
        except ModbusException as error:
            log.debug("%s: no answer to %s (%s): keeping the declared identity",
                      self.name, command, error)
            return
        if response.isError():
            log.debug("%s: %s answered Modbus exception %s: keeping the declared identity",
                      self.name, command, getattr(response, "exception_code", None))
            return
        identity = identity_from(response.information)
        if identity is None:
            log.debug("%s: %s named neither vendor nor product: keeping the declared identity",
                      self.name, command)
            return
        log.info("%s: identifies itself as %r", self.name, identity)
        self._rename(identity)

    def _call(self, command: str, request):
        """One Modbus request with bounded, logged retries on timeouts and garbled frames;
        each attempt is one exchange on the link, under its lock."""
        return with_retries(self.name, command, self.retries, lambda: self._request_once(
            command, lambda: self.link.exchange(self.name, lambda client: request())))

    def _request_once(self, command: str, request):
        """Map pymodbus's outcomes onto the driver errors: library failures apart from the
        device's own exception replies (``isError()``)."""
        try:
            response = request()
        except ConnectionException as error:
            raise ConnectionLost(f"{self.name}: connection lost during {command} ({error}); "
                                 f"reconnect the dimmer and run again") from error
        except ModbusIOException as error:
            raise DeviceTimeout(f"{self.name}: no valid reply to {command} ({error})") from error
        except ModbusException as error:
            raise ProtocolError(f"{self.name}: bad reply to {command} ({error})") from error
        if response.isError():
            code = getattr(response, "exception_code", None)
            raise DimmerError(f"{self.name}: {command} answered Modbus exception {code}; "
                              f"check the register map and device id", code=code)
        return response

    def check_levels(self, levels: tuple[int, ...]) -> tuple[int, ...]:
        if len(levels) != len(self.channels):
            raise ConfigError(f"levels: give {len(self.channels)} ({', '.join(self.channels)})"
                              f", got {len(levels)}")
        for name, level in zip(self.channels, levels, strict=True):
            if not isinstance(level, int) or isinstance(level, bool) or \
                    not 0 <= level <= self.max_level:
                raise ConfigError(f"level {name}={level!r}: allowed whole numbers "
                                  f"0..{self.max_level}")
        return tuple(levels)

    def get_levels(self) -> tuple[int, ...]:
        """Read the channel levels (in the map's channel order; R, G, B, Y by default),
        one function 3 per run of contiguous registers; a level above ``max_level`` is
        logged (a dimmer whose PWM cycle differs from the configured maximum)."""
        levels = [0] * len(self.channels)
        with self.link.lock:  # the runs of one reading back to back, no other unit between
            for first, indices in self.map.runs():
                count = len(indices)
                response = self._call("read levels (function 3)",
                                      lambda first=first, count=count:
                                      self.link.client.read_holding_registers(
                                          first, count=count, device_id=self.device_id))
                if len(response.registers) < count:
                    raise ProtocolError(f"{self.name}: read levels (function 3) answered "
                                        f"{len(response.registers)} registers, asked {count}")
                for index, value in zip(indices, response.registers, strict=False):
                    levels[index] = value
        above = self.above_max_level(tuple(levels))
        if above:
            log.warning("%s: levels %s read above the maximum %d: check max_level against "
                        "the dimmer's PWM cycle (register %d)", self.name,
                        ", ".join(f"{c}={v}" for c, v in above.items()), self.max_level,
                        self.map.pwm_cycle)
        return tuple(levels)

    def above_max_level(self, levels: tuple[int, ...]) -> dict[str, int]:
        """The channels of ``levels`` above ``max_level``, by name."""
        return {c: v for c, v in zip(self.channels, levels, strict=True) if v > self.max_level}

    def set_levels(self, *levels: int) -> tuple[int, ...]:
        """Write the levels (one per channel, in the map's order: ``set_levels(r, g, b, y)``
        for the default map), one function 16 per run of contiguous registers, verify by
        reading back; return them. The link is held from the first write to the last
        read: another dimmer's request waits, so the channels change as one step."""
        levels = self.check_levels(levels)
        # a reset is always applied again at least once: that is recovery, not a retry
        attempts = 1 + max(self.retries, 1)
        with self.link.lock:  # writes and read-back as one step: no other unit between
            for attempt in range(1, attempts + 1):
                for first, indices in self.map.runs():
                    values = [levels[index] for index in indices]
                    self._call("write levels (function 16)",
                               lambda first=first, values=values:
                               self.link.client.write_registers(first, values,
                                                                device_id=self.device_id))
                back = self.get_levels()
                if back == levels:
                    return levels
                log.warning("%s: read back %s after writing %s: the dimmer reset? applying "
                            "the levels again (%d)", self.name, back, levels, attempt)
        raise DimmerVerifyError(
            f"{self.name}: levels read back {back} after writing {levels}, "
            f"{attempts} times; check the power supply and the register map")

    def close(self) -> None:
        """Stop using the link; the last dimmer on it closes the port."""
        self.link.detach(self)

    def __enter__(self) -> Dimmer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
