"""One Modbus client per port, shared by every device on it: never two writers on a line.

An RS-485 bus carries several Modbus RTU devices, each answering its own unit id (a
Modbus TCP gateway likewise forwards by unit id). :class:`ModbusLink` owns the one
pymodbus client of a port and a lock; every request of every device on the link, with
its reply, is one exchange under that lock, so requests sent from several threads
never interleave on the wire. The devices (:class:`drivers.dimmer.Dimmer`) attach to
the link; when the last one detaches, or the link is closed, the port is closed.
"""

from __future__ import annotations

import logging
import termios
import threading
from collections.abc import Callable
from typing import TypeVar

import serial
from pymodbus import FramerType
from pymodbus.client import ModbusSerialClient, ModbusTcpClient

from drivers.errors import ConfigError, ConnectionLost, DriverError
from drivers.serial_link import check_link, declare_identity, open_serial

log = logging.getLogger("drivers.modbus_link")
T = TypeVar("T")

DEFAULT_BAUDRATE, DEFAULT_PARITY = 19200, "E"
"""Modbus over Serial Line V1.02, 2.5.1: the default framing is 19200 baud, 8E1."""
DEFAULT_TIMEOUT_S, DEFAULT_RETRIES = 1.0, 2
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


class ModbusLink:
    """The one Modbus client of a serial ``port`` URL (RTU) or a ``tcp`` HOST:PORT.

    ``baudrate``, ``parity`` and ``stopbits`` (RTU only; ``stopbits=None`` follows the
    parity) are the line's; ``timeout_s`` bounds each reply; ``retries`` is the default
    of the devices attached. The port is opened here (``ConnectionLost`` if it cannot
    be; with ``connect=False`` when the first device attaches), closed when the last
    device detaches or by :meth:`close`, and opened again when a device attaches to a
    closed link.
    """

    def __init__(self, port: str | None = None, *, tcp: str | None = None,
                 baudrate: int = DEFAULT_BAUDRATE, parity: str = DEFAULT_PARITY,
                 stopbits: int | None = None, timeout_s: float = DEFAULT_TIMEOUT_S,
                 retries: int = DEFAULT_RETRIES, connect: bool = True) -> None:
        if (port is None) == (tcp is None):
            raise ConfigError("Modbus link: give exactly one of port (Modbus RTU URL) or "
                              "tcp HOST:PORT")
        check_link("Modbus link", timeout_s, retries)
        self.timeout_s, self.retries = timeout_s, retries
        self.where = port if port is not None else f"tcp://{tcp}"
        if port is not None:
            baudrate, parity, stopbits = check_serial(baudrate, parity, stopbits)
            self.serial_settings = {"baudrate": baudrate, "bytesize": 8, "parity": parity,
                                    "stopbits": stopbits}
            self.client: ModbusSerialClient | ModbusTcpClient = RtuClient(
                port, framer=FramerType.RTU, timeout=timeout_s, retries=0,
                **self.serial_settings)
        else:
            host, tcp_port = parse_tcp(tcp)  # type: ignore[arg-type]
            self.serial_settings = {}
            self.client = ModbusTcpClient(host, port=tcp_port, timeout=timeout_s, retries=0)
        self.lock = threading.RLock()
        """Held for each exchange (request and reply) of any device on the link."""
        self._devices: list[object] = []
        self._identities: dict[int, str] = {}
        self.closed = True
        if connect:
            self.open()

    @property
    def name(self) -> str:
        return f"Modbus link on {self.where}"

    def open(self, who: str | None = None) -> None:
        """Open the port if it is not open; ``who`` names the device in the error."""
        with self.lock:
            if not self.client.connect():
                why = getattr(self.client, "open_error", None)
                raise ConnectionLost(f"{who or self.name}: cannot connect"
                                     f"{f' ({why})' if why else ''}; check the port or "
                                     f"address and that the dimmer (or emulator) is running")
            self.closed = False

    def attach(self, device: object, who: str) -> None:
        """A device starts using the link (opening it again if it was closed)."""
        with self.lock:
            if self.closed:
                self.open(who)
            if device not in self._devices:
                self._devices.append(device)

    def detach(self, device: object) -> None:
        """A device stops using the link; the last one out closes the port."""
        with self.lock:
            if device in self._devices:
                self._devices.remove(device)
            if not self._devices:
                self.close()

    @property
    def devices(self) -> tuple[object, ...]:
        """The devices attached, in the order they attached."""
        return tuple(self._devices)

    def declare(self, device_id: int, identity: str) -> None:
        """Name a unit's device for a recording port (its cassette header): the device
        itself while it is alone on the link, else every unit with its id."""
        with self.lock:
            self._identities[device_id] = identity
            named = (identity if len(self._identities) == 1 else "; ".join(
                f"unit {unit}: {text}" for unit, text in sorted(self._identities.items())))
            port = getattr(self.client, "socket", None)
            if port is not None:
                declare_identity(port, named)

    def exchange(self, who: str, request: Callable[[ModbusSerialClient | ModbusTcpClient], T]
                 ) -> T:
        """One request and its reply, alone on the line: ``request(client)`` under the
        lock, after reconnecting a client pymodbus closed after a failure."""
        with self.lock:
            if self.closed:
                raise ConnectionLost(f"{who}: {self.name} is closed; open the device again")
            if not self.client.connected:
                self.client.connect()
            return request(self.client)

    def close(self) -> None:
        with self.lock:
            self.client.close()
            self.closed = True

    def __enter__(self) -> ModbusLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
