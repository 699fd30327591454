"""Serve an emulator on a pseudo-terminal, so a driver goes through real tty I/O.

:class:`PtyServer` runs one thread that reads requests from the master side
and writes the emulator's replies; the driver opens :attr:`PtyServer.port`
(the slave, e.g. ``/dev/pts/7``). :class:`PtyBridge` joins two ptys like a
null-modem cable, for emulators that open a port themselves (pymodbus RTU).
"""

from __future__ import annotations

import logging
import os
import pty
import select
import termios
import threading
import time
import tty
from dataclasses import dataclass
from typing import Protocol

log = logging.getLogger(__name__)
POLL_S = 0.05


@dataclass(frozen=True)
class Reply:
    """What an emulator sends for one request: chunks after delays, or a disconnect."""

    chunks: tuple[tuple[float, bytes], ...] = ()
    disconnect: bool = False

    @classmethod
    def now(cls, data: bytes) -> Reply:
        return cls(((0.0, data),)) if data else cls()


class ByteEmulator(Protocol):
    """A device side of a byte protocol."""

    def split_request(self, buffer: bytearray) -> bytes | None:
        """Remove and return one complete request from ``buffer``, or None."""

    def handle(self, request: bytes) -> Reply:
        """The reply to one request."""


IDLE_SPEED = termios.B38400


def take_through(buffer: bytearray, terminator: bytes) -> bytes | None:
    """Remove and return ``buffer`` up to and including the first ``terminator``, if any:
    the framing of a line protocol's requests (CL-200A: CR LF; specbos: CR)."""
    end = buffer.find(terminator)
    if end < 0:
        return None
    request = bytes(buffer[: end + len(terminator)])
    del buffer[: end + len(terminator)]
    return request


def _unpin_speed(slave: int) -> None:
    """Put the pty's line speed back to IDLE_SPEED after a client set another.

    A Linux pty keeps CS8 and no parity whatever a client asks, and then
    refuses (EINVAL) a later tcsetattr that changes nothing else, so a second
    client opening with 7E1 (the CL-200A) would fail. A speed change lets it pass.
    """
    attrs = termios.tcgetattr(slave)
    if attrs[4] != IDLE_SPEED:
        attrs[4] = attrs[5] = IDLE_SPEED
        termios.tcsetattr(slave, termios.TCSANOW, attrs)


def _open_raw_pty() -> tuple[int, int, str]:
    master, slave = pty.openpty()
    tty.setraw(slave)
    tty.setraw(master)
    return master, slave, os.ttyname(slave)


class PtyServer:
    """Serve ``emulator`` on a new pseudo-terminal until :meth:`stop`."""

    def __init__(self, emulator: ByteEmulator) -> None:
        self.emulator = emulator
        self._master, self._slave, self.port = _open_raw_pty()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._serve, name=f"pty {self.port}", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        buffer = bytearray()
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._master], [], [], POLL_S)
                if not ready:
                    _unpin_speed(self._slave)
                    continue
                buffer.extend(os.read(self._master, 4096))
            except (OSError, ValueError, termios.error):  # closed by disconnect()/stop()
                return
            while (request := self.emulator.split_request(buffer)) is not None:
                try:
                    reply = self.emulator.handle(request)
                except Exception:  # an emulator bug must show, not kill the port silently
                    log.exception("emulator failed on request %r; no reply sent", request)
                    continue
                if reply.disconnect:
                    self.disconnect()
                    return
                for delay_s, data in reply.chunks:
                    if delay_s:
                        time.sleep(delay_s)
                    try:
                        os.write(self._master, data)
                    except OSError:
                        return

    def disconnect(self) -> None:
        """Close the pty as an unplugged cable would: the driver's next I/O fails."""
        with self._lock:
            for fd in (self._master, self._slave):
                if fd >= 0:
                    os.close(fd)
            self._master = self._slave = -1

    def stop(self) -> None:
        self._stop.set()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout=2)
        self.disconnect()

    def __enter__(self) -> PtyServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


class PtyBridge:
    """Two ptys joined back to back: bytes written to :attr:`port_a` come out of
    :attr:`port_b` and the other way round."""

    def __init__(self) -> None:
        self._a, self._a_slave, self.port_a = _open_raw_pty()
        self._b, self._b_slave, self.port_b = _open_raw_pty()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._pump, name="pty bridge", daemon=True)
        self._thread.start()

    def _pump(self) -> None:
        peer = {self._a: self._b, self._b: self._a}
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select(list(peer), [], [], POLL_S)
                for fd in ready:
                    os.write(peer[fd], os.read(fd, 4096))
            except (OSError, ValueError):
                return

    def disconnect(self) -> None:
        """Cut the cable: both ends see their pty closed."""
        with self._lock:
            for fd in (self._a, self._a_slave, self._b, self._b_slave):
                if fd >= 0:
                    os.close(fd)
            self._a = self._a_slave = self._b = self._b_slave = -1

    def stop(self) -> None:
        self._stop.set()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout=2)
        self.disconnect()
