"""4-channel (R, G, B, Y) Modbus LED dimmer, over RTU (serial) or TCP, with pymodbus.

Register map: configurable, default as in docs/protocols.md section 3.
``set_levels`` writes the four channels in one request (function 16), reads
them back (function 3) and applies them again if the device reset. After
connecting, the dimmer is asked once for its identification (function 43 /
MEI 14); a dimmer without it keeps the declared identity.
"""

from __future__ import annotations

import logging
import termios
from dataclasses import dataclass

import serial
from pymodbus import FramerType
from pymodbus.client import ModbusSerialClient, ModbusTcpClient
from pymodbus.constants import DeviceInformation
from pymodbus.exceptions import ConnectionException, ModbusException, ModbusIOException

from drivers.errors import (
    ConfigError,
    ConnectionLost,
    DeviceTimeout,
    DimmerError,
    DimmerVerifyError,
    DriverError,
    ProtocolError,
)
from drivers.serial_link import check_link, declare_identity, open_serial, with_retries

log = logging.getLogger("drivers.dimmer")
CHANNELS = ("R", "G", "B", "Y")
VENDOR_NAME, PRODUCT_CODE, PRODUCT_NAME = 0x00, 0x01, 0x04
"""Object ids of Read Device Identification (function 43 / MEI 14) answers."""


@dataclass(frozen=True)
class RegisterMap:
    """Holding-register addresses. ``channels`` must be 4 consecutive registers."""

    channels: tuple[int, int, int, int] = (0, 1, 2, 3)
    fade_ms: int = 4
    pwm_cycle: int = 6
    reset: int = 100

    def __post_init__(self) -> None:
        first = self.channels[0]
        if tuple(self.channels) != tuple(range(first, first + 4)):
            raise ConfigError(f"register map channels={self.channels}: must be 4 consecutive "
                              f"registers, so one request sets all four")


DEFAULT_MAP = RegisterMap()
DEFAULT_MAX_LEVEL = 1000
MAX_LEVEL = 65535
"""The highest level a holding register (16 bits) can hold."""
DEFAULT_BAUDRATE, DEFAULT_PARITY = 19200, "E"
"""Modbus over Serial Line V1.02, 2.5.1: the default framing is 19200 baud, 8E1."""
PARITIES = ("E", "O", "N")
STOPBITS = (1, 2)
MAX_BAUDRATE = 4_000_000


def default_stopbits(parity: str) -> int:
    """Stop bits that keep an RTU character 11 bits: 1 with parity, 2 without (8N2).

    >>> default_stopbits("E"), default_stopbits("N")
    (1, 2)
    """
    return 2 if parity == "N" else 1


def check_serial(baudrate: object, parity: object, stopbits: object) -> tuple[int, str, int]:
    """Validate RTU line settings; ``stopbits=None`` follows the parity."""
    if not (isinstance(baudrate, int) and not isinstance(baudrate, bool)
            and 0 < baudrate <= MAX_BAUDRATE):
        raise ConfigError(f"baudrate={baudrate!r}: allowed whole numbers 1..{MAX_BAUDRATE} "
                          f"(Modbus RTU commonly {DEFAULT_BAUDRATE} or 9600)")
    if parity not in PARITIES:
        raise ConfigError(f"parity={parity!r}: allowed {PARITIES} (Modbus default "
                          f"{DEFAULT_PARITY!r}: 8E1)")
    if stopbits is None:
        stopbits = default_stopbits(parity)  # type: ignore[arg-type]
    if stopbits not in STOPBITS:
        raise ConfigError(f"stopbits={stopbits!r}: allowed {STOPBITS}")
    return baudrate, parity, stopbits  # type: ignore[return-value]


def parse_tcp(target: str) -> tuple[str, int]:
    """``'HOST:PORT'`` (or ``'HOST'``, port 502) -> (host, port)."""
    host, _, port = target.rpartition(":") if ":" in target else (target, "", "502")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(f"--tcp {target!r}: expected HOST:PORT with PORT 1..65535")
    return host, int(port)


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


class RtuClient(ModbusSerialClient):
    """pymodbus's serial client, opening its port in one step.

    pymodbus opens the port, then sets ``inter_byte_timeout`` on it: a second
    ``tcsetattr`` that a pseudo-terminal (an emulator's port) refuses when the
    line has parity (Linux keeps a pty 8N1, and refuses a request that changes
    nothing it keeps). Passing every setting to ``serial_for_url`` at once, as
    :func:`drivers.serial_link.open_port` does (with its retry of a refused open),
    works on ptys and real ports alike.
    """

    open_error: Exception | None = None
    """Why the port could not be opened, for the driver's message."""

    def connect(self) -> bool:
        """Open the port; False if it cannot be opened. A bad URL or a replay's settings
        mismatch (driver errors) are raised as they are."""
        if self.socket:
            return True
        params = self.comm_params
        try:
            self.socket = open_serial(params.host, timeout=params.timeout_connect,
                                      write_timeout=params.timeout_connect,
                                      bytesize=params.bytesize, stopbits=params.stopbits,
                                      baudrate=params.baudrate, parity=params.parity,
                                      inter_byte_timeout=self.inter_byte_timeout,
                                      exclusive=True)
        except DriverError:
            raise
        except (serial.SerialException, OSError, ValueError, termios.error) as error:
            log.debug("cannot open %s: %s", params.host, error)
            self.open_error = error
            self.close()
        return self.socket is not None


class Dimmer:
    """A Modbus dimmer on a serial ``port`` URL (RTU) or a ``tcp`` HOST:PORT.

    ``identity`` is the declared one until the dimmer names itself: if it
    answers Read Device Identification, ``identity`` becomes its vendor and
    product name (the emulator's says EMULATED).
    """

    def __init__(self, port: str | None = None, *, tcp: str | None = None, device_id: int = 1,
                 register_map: RegisterMap = DEFAULT_MAP, max_level: int = DEFAULT_MAX_LEVEL,
                 timeout_s: float = 1.0, retries: int = 2,
                 baudrate: int = DEFAULT_BAUDRATE, parity: str = DEFAULT_PARITY,
                 stopbits: int | None = None,
                 identity: str = "Modbus 4-channel LED dimmer") -> None:
        if (port is None) == (tcp is None):
            raise ConfigError("dimmer: give exactly one of port (Modbus RTU URL) or tcp HOST:PORT")
        check_link("dimmer", timeout_s, retries)
        if not 1 <= device_id <= 247:
            raise ConfigError(f"device_id={device_id}: allowed 1..247")
        if not 1 <= max_level <= MAX_LEVEL:
            raise ConfigError(f"max_level={max_level}: allowed 1..{MAX_LEVEL}")
        self.map, self.max_level, self.device_id = register_map, max_level, device_id
        self.retries, self.identity = retries, identity
        self._where = port if port is not None else f"tcp://{tcp}"
        self.name = f"{identity} (id {device_id}) on {self._where}"
        if port is not None:
            baudrate, parity, stopbits = check_serial(baudrate, parity, stopbits)
            self.serial_settings = {"baudrate": baudrate, "bytesize": 8, "parity": parity,
                                    "stopbits": stopbits}
            self._client = RtuClient(port, framer=FramerType.RTU, timeout=timeout_s,
                                     retries=0, **self.serial_settings)
        else:
            host, tcp_port = parse_tcp(tcp)  # type: ignore[arg-type]
            self.serial_settings = {}
            self._client = ModbusTcpClient(host, port=tcp_port, timeout=timeout_s, retries=0)
        if not self._client.connect():
            why = getattr(self._client, "open_error", None)
            raise ConnectionLost(f"{self.name}: cannot connect{f' ({why})' if why else ''}; "
                                 f"check the port or address and that the dimmer (or "
                                 f"emulator) is running")
        self._rename(identity)
        self._identify()

    def _rename(self, identity: str) -> None:
        self.identity = identity
        self.name = f"{identity} (id {self.device_id}) on {self._where}"
        socket = getattr(self._client, "socket", None)
        if socket is not None:
            declare_identity(socket, identity)

    def _identify(self) -> None:
        """Ask function 43 / MEI 14 once, no retry: many cheap dimmers lack it.

        An answer renames the dimmer; an exception reply, a garbled reply or
        none within one timeout keeps the declared identity (logged at debug).
        """
        command = "identify (function 43 / MEI 14)"
        try:
            response = self._client.read_device_information(
                read_code=DeviceInformation.REGULAR, device_id=self.device_id)
        except ConnectionException as error:
            self._client.close()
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
        """One Modbus request with bounded, logged retries on timeouts and garbled frames."""
        def attempt():
            if not self._client.connected:  # pymodbus closes the link after some failures
                self._client.connect()
            return self._request_once(command, request)
        return with_retries(self.name, command, self.retries, attempt)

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

    def check_levels(self, levels: tuple[int, ...]) -> tuple[int, int, int, int]:
        if len(levels) != 4:
            raise ConfigError(f"levels: give 4 (R, G, B, Y), got {len(levels)}")
        for name, level in zip(CHANNELS, levels, strict=True):
            if not isinstance(level, int) or isinstance(level, bool) or \
                    not 0 <= level <= self.max_level:
                raise ConfigError(f"level {name}={level!r}: allowed whole numbers "
                                  f"0..{self.max_level}")
        return tuple(levels)  # type: ignore[return-value]

    def get_levels(self) -> tuple[int, int, int, int]:
        """Read the four channel levels (R, G, B, Y); a level above ``max_level`` is
        logged (a dimmer whose PWM cycle differs from the configured maximum)."""
        response = self._call("read levels (function 3)", lambda: (
            self._client.read_holding_registers(
                self.map.channels[0], count=4, device_id=self.device_id)))
        levels = tuple(response.registers)
        above = self.above_max_level(levels)
        if above:
            log.warning("%s: levels %s read above the maximum %d: check max_level against "
                        "the dimmer's PWM cycle (register %d)", self.name,
                        ", ".join(f"{c}={v}" for c, v in above.items()), self.max_level,
                        self.map.pwm_cycle)
        return levels  # type: ignore[return-value]

    def above_max_level(self, levels: tuple[int, ...]) -> dict[str, int]:
        """The channels of ``levels`` above ``max_level``, by name."""
        return {c: v for c, v in zip(CHANNELS, levels, strict=True) if v > self.max_level}

    def set_levels(self, r: int, g: int, b: int, y: int) -> tuple[int, int, int, int]:
        """Write all four levels in one request, verify by reading back; return them."""
        levels = self.check_levels((r, g, b, y))
        # a reset is always applied again at least once: that is recovery, not a retry
        attempts = 1 + max(self.retries, 1)
        for attempt in range(1, attempts + 1):
            self._call("write levels (function 16)", lambda: self._client.write_registers(
                self.map.channels[0], list(levels), device_id=self.device_id))
            back = self.get_levels()
            if back == levels:
                return levels
            log.warning("%s: read back %s after writing %s: the dimmer reset? applying the "
                        "levels again (%d)", self.name, back, levels, attempt)
        raise DimmerVerifyError(
            f"{self.name}: levels read back {back} after writing {levels}, "
            f"{attempts} times; check the power supply and the register map")

    def close(self) -> None:
        self._client.close()

    def __enter__(self) -> Dimmer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
