"""Opening ports and the reliability policy shared by the serial drivers.

Every read has a deadline; retries are bounded and logged; the final error
names the device, the command and what came back (docs/reliability.md).
"""

from __future__ import annotations

import errno
import logging
import termios
import time
from collections.abc import Callable
from typing import TypeVar

import serial

from drivers.cassette import show_bytes
from drivers.errors import ConfigError, ConnectionLost, DeviceTimeout, ProtocolError

log = logging.getLogger("drivers")
T = TypeVar("T")
RETRYABLE = (DeviceTimeout, ProtocolError)


REOPEN_PAUSES_S = (0.02, 0.05, 0.1)
"""Pauses before trying again to open a port whose line settings were refused (EINVAL)."""


def open_serial(url: str, **settings: object) -> serial.SerialBase:
    """``serial.serial_for_url``, trying again after a short pause if the line settings
    are refused with EINVAL.

    A pseudo-terminal (an emulator's port) keeps CS8 and no parity, and Linux then
    refuses a 7E1/8E1 open at the speed the last client left: the emulator's server
    unpins it as soon as it runs (drivers/pty_server.py), which an open right after a
    close can beat. A real port that refuses a setting refuses it again, at a cost of
    the pauses' total.
    """
    for pause_s in (*REOPEN_PAUSES_S, None):
        try:
            return serial.serial_for_url(url, **settings)
        except termios.error as error:
            if pause_s is None or error.args[0] != errno.EINVAL:
                raise
            time.sleep(pause_s)
    raise AssertionError("unreachable")


MAX_RETRIES = 100
"""More retries of one command than any link needs: a larger number is a typo."""
MAX_TIMEOUT_S = 3600.0
"""The longest wait for one reply, s (an hour); longer ones overflow the clocks below."""


def check_link(device: str, timeout_s: object, retries: object) -> None:
    """Refuse a reply timeout that is not a finite number of seconds in (0, an hour] and a
    retry count that is not a whole number 0..100, before any port is opened."""
    if not (isinstance(retries, int) and not isinstance(retries, bool)
            and 0 <= retries <= MAX_RETRIES):
        raise ConfigError(f"{device}: retries {retries!r}: expected a whole number "
                          f"0..{MAX_RETRIES}")
    if not (isinstance(timeout_s, int | float) and not isinstance(timeout_s, bool)
            and 0 < timeout_s <= MAX_TIMEOUT_S):
        raise ConfigError(f"{device}: timeout {timeout_s!r} s: expected seconds > 0 and "
                          f"<= {MAX_TIMEOUT_S:g}")


def open_port(url: str, device: str, **settings: object) -> serial.SerialBase:
    """Open ``url`` with ``serial.serial_for_url``; failures become driver errors."""
    try:
        return open_serial(url, **settings)
    except ConfigError:
        raise
    except ValueError as error:  # unknown scheme or bad setting, from pyserial
        raise ConfigError(
            f"{device}: port {url!r} cannot be used ({error}); give a device path or a URL "
            f"such as socket://HOST:PORT, rfc2217://HOST:PORT, record://URL?cassette=PATH, "
            f"replay://PATH"
        ) from error
    except (serial.SerialException, OSError, termios.error) as error:
        raise ConnectionLost(
            f"{device}: cannot open port {url!r} ({error}); check the path and that the "
            f"device (or emulator) is running"
        ) from error


def declare_identity(port: serial.SerialBase, identity: str) -> None:
    """Tell a recording port which device it records (no-op on other ports)."""
    hook = getattr(port, "set_device_identity", None)
    if callable(hook):
        hook(identity)


def write_command(port: serial.SerialBase, data: bytes, device: str, command: str) -> None:
    """Discard what waits unread (logged: a late reply, line noise), then write ``data``.

    The input is cleared *before* the write, never after it: a reply that comes
    quickly would be lost.
    """
    def write() -> None:
        waiting = port.in_waiting
        if waiting:
            log.info("%s: discarded stray bytes before %s: %s", device, command,
                     show_bytes(port.read(waiting)))
        port.reset_input_buffer()
        port.write(data)
    guarded(device, command, write)


def recorded_identity(port: serial.SerialBase) -> str | None:
    """The device a replayed cassette recorded (its header's ``device``), else None."""
    identity = getattr(port, "recorded_device", None)
    return identity if isinstance(identity, str) and identity else None


def read_until(
    port: serial.SerialBase, terminator: bytes, timeout_s: float, device: str, command: str,
    drop: bytes = b"", count: int = 1, rest: bytearray | None = None,
) -> bytes:
    """Read up to and including the ``count``-th ``terminator`` within ``timeout_s``.

    The port's own timeout bounds each wait for the next bytes (it is not
    changed here), so the call returns within ``timeout_s`` plus one port
    timeout at worst, and a silence of one port timeout ends it early.
    Bytes in ``drop`` (e.g. the spectrometer's ENQ) are removed as they come;
    bytes after the last terminator go to ``rest`` if given, else they are
    logged and discarded. Raises DeviceTimeout naming what came back;
    ConnectionLost if the port failed.
    """
    deadline = time.monotonic() + timeout_s
    received = bytearray()
    while received.count(terminator) < count and time.monotonic() < deadline:
        chunk = guarded(device, command, lambda: port.read(max(1, min(port.in_waiting, 4096))))
        if not chunk:
            break
        received.extend(byte for byte in chunk if byte not in drop)
    if received.count(terminator) >= count:
        end = -1
        for _ in range(count):
            end = received.index(terminator, end + 1)
        end += len(terminator)
        if rest is not None:
            rest.extend(received[end:])
        elif end < len(received):
            log.info("%s: discarded stray bytes after the reply to %s: %s",
                     device, command, show_bytes(bytes(received[end:])))
        return bytes(received[:end])
    what = f"only {show_bytes(bytes(received))}" if received else "nothing"
    error = DeviceTimeout(
        f"{device}: no complete reply to {command} within {timeout_s:g} s; got {what}"
    )
    error.received = bytes(received)  # type: ignore[attr-defined]
    raise error


def guarded(device: str, command: str, action: Callable[[], T]) -> T:
    """Run one port operation; a failing port becomes ConnectionLost."""
    try:
        return action()
    except (serial.SerialException, OSError) as error:
        raise ConnectionLost(
            f"{device}: the port failed during {command} ({error}); the device was "
            f"disconnected or switched off: reconnect it and run again"
        ) from error


def with_retries(device: str, command: str, retries: int, attempt: Callable[[], T]) -> T:
    """Call ``attempt`` up to ``retries + 1`` times on a timeout or a garbled reply.

    Each failure is logged; the last one is raised with the attempt count added.
    """
    for number in range(1, retries + 2):
        try:
            return attempt()
        except RETRYABLE as error:
            if number > retries:
                raise type(error)(
                    f"{error} (gave up after {number} attempt(s); check the cable, the port "
                    f"settings and that the device is on)"
                ) from error
            log.warning("%s: attempt %d of %s failed, retrying: %s",
                        device, number, command, error)
    raise AssertionError("unreachable")
