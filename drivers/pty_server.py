"""Serve an emulator on a pseudo-terminal, so a driver goes through real tty I/O.

:class:`PtyServer` runs one thread that reads requests from the master side
and writes the emulator's replies; the driver opens :attr:`PtyServer.port`
(the slave, e.g. ``/dev/pts/7``). :class:`PtyBridge` joins two ptys like a
null-modem cable, for emulators that open a port themselves (pymodbus RTU).

Replies are scheduled, not slept: the server goes on reading while a reply
waits for its time (a specbos measurement, the wire time of a slow line), so
an emulator hears a request that comes while it is busy, as a device does.
:func:`paced` spreads a reply over the wire time of its bytes.

A pty has no real line speed, but it keeps the one its client set: the
server reads it (:attr:`PtyServer.client_baudrate`), and when the emulator
is given a ``baudrate``, bytes sent at another speed are lost, as a UART at
the wrong rate hears noise. A Linux pty keeps CS8 and no parity whatever a
client asks, and then refuses (EINVAL) a ``tcsetattr`` that asks for 7E1 or
8E1 again at an unchanged speed, so a client could not reopen it at once: the
server puts the speed back to :data:`IDLE_SPEED` (a rate no instrument uses)
as soon as it has read a client's, so every open changes the speed and passes.
"""

from __future__ import annotations

import heapq
import itertools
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
POLL_S = 0.01
"""How often an idle server looks at the line speed (and its stop flag)."""
IDLE_SPEED = termios.B50
"""The speed a pty is put back to between clients: 50 baud, which no instrument here uses."""
BAUD_OF_SPEED = {getattr(termios, name): int(name[1:]) for name in dir(termios)
                 if name[:1] == "B" and name[1:].isdigit()}
PACE_S = 0.002
"""Granularity of :func:`paced`: bytes due within this time are written together."""


@dataclass(frozen=True)
class Reply:
    """What an emulator sends for one request: chunks, each after a delay from the
    previous one (the first from when the emulator has handled the request), or a
    disconnect."""

    chunks: tuple[tuple[float, bytes], ...] = ()
    disconnect: bool = False

    @classmethod
    def now(cls, data: bytes) -> Reply:
        return cls(((0.0, data),)) if data else cls()


def byte_time_s(baudrate: int, bits_per_byte: int = 10) -> float:
    """Seconds one byte takes on the wire: start bit + data bits + parity + stop bits.

    8N1 and 7E1 both take 10 bits a byte; 8E1 takes 11.

    >>> round(14 * byte_time_s(9600) * 1000, 1)  # a CL-200A request at 9600 baud 7E1
    14.6
    """
    return bits_per_byte / baudrate


def paced(data: bytes, byte_s: float, start_s: float = 0.0) -> list[tuple[float, bytes]]:
    """``data`` as Reply chunks that leave at the pace of the wire, ``byte_s`` a byte.

    The first byte is complete ``start_s + byte_s`` after the request is handled; bytes due
    within :data:`PACE_S` of each other go together, so a long fast reply is not
    thousands of writes. The delays add up to ``start_s + len(data) * byte_s``.
    """
    if not data:
        return []
    per_chunk = max(1, int(PACE_S / byte_s)) if byte_s > 0 else len(data)
    chunks = []
    for offset in range(0, len(data), per_chunk):
        part = data[offset: offset + per_chunk]
        chunks.append(((start_s if offset == 0 else 0.0) + len(part) * byte_s, part))
    return chunks


class ByteEmulator(Protocol):
    """A device side of a byte protocol."""

    def split_request(self, buffer: bytearray) -> bytes | None:
        """Remove and return one complete request from ``buffer``, or None."""

    def handle(self, request: bytes) -> Reply:
        """The reply to one request."""


def take_through(buffer: bytearray, terminator: bytes) -> bytes | None:
    """Remove and return ``buffer`` up to and including the first ``terminator``, if any:
    the framing of a line protocol's requests (CL-200A: CR LF; specbos: CR)."""
    end = buffer.find(terminator)
    if end < 0:
        return None
    request = bytes(buffer[: end + len(terminator)])
    del buffer[: end + len(terminator)]
    return request


class LineSpeed:
    """The speed a client set on a pty, read and then put back to IDLE_SPEED.

    ``fd`` is the pty's master: on Linux its termios calls reach the slave's settings.
    """

    def __init__(self, fd: int) -> None:
        self._fd = fd
        self.client_baudrate: int | None = None
        self.rearm()

    def rearm(self) -> None:
        """Put the speed back to IDLE_SPEED, so the next client's open changes it."""
        attrs = termios.tcgetattr(self._fd)
        if attrs[4] != IDLE_SPEED:
            attrs[4] = attrs[5] = IDLE_SPEED
            termios.tcsetattr(self._fd, termios.TCSANOW, attrs)

    def poll(self) -> int | None:
        """The client's speed in baud (the last one it set), unpinning the pty."""
        speed = termios.tcgetattr(self._fd)[4]
        if speed != IDLE_SPEED:
            self.client_baudrate = BAUD_OF_SPEED.get(speed)
            self.rearm()
        return self.client_baudrate

    def heard(self, baudrate: int | None) -> bool:
        """Whether a device at ``baudrate`` (None: any) understands the client now."""
        client = self.poll()
        return baudrate is None or client is None or client == baudrate


def _open_raw_pty() -> tuple[int, str]:
    """A new pty: its master and the slave's path. The slave is not held open, so the
    master sees a hang-up (POLLHUP) when the client closes it."""
    master, slave = pty.openpty()
    tty.setraw(slave)
    tty.setraw(master)
    path = os.ttyname(slave)
    os.close(slave)
    return master, path


class PtyServer:
    """Serve ``emulator`` on a new pseudo-terminal until :meth:`stop`.

    ``baudrate``: the emulated device's line speed; a client that set another
    one is not heard (None: any speed is heard).
    """

    def __init__(self, emulator: ByteEmulator, baudrate: int | None = None) -> None:
        self.emulator, self.baudrate = emulator, baudrate
        self._master, self.port = _open_raw_pty()
        self._line = LineSpeed(self._master)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._outgoing: list[tuple[float, int, bytes | None]] = []
        self._order = itertools.count()
        self.unheard = 0
        """Bytes lost because the client's speed was not the device's."""
        self._thread = threading.Thread(target=self._serve, name=f"pty {self.port}", daemon=True)
        self._thread.start()

    @property
    def client_baudrate(self) -> int | None:
        """The speed the client last set on the pty (None: none set yet)."""
        return self._line.client_baudrate

    def _schedule(self, start: float, reply: Reply) -> None:
        due = start
        for delay_s, data in reply.chunks:
            due += delay_s
            heapq.heappush(self._outgoing, (due, next(self._order), data))
        if reply.disconnect:
            heapq.heappush(self._outgoing, (due, next(self._order), None))

    def _send_due(self) -> bool:
        """Write what is due; False once the pty is closed (a disconnect)."""
        now = time.monotonic()
        data = bytearray()
        while self._outgoing and self._outgoing[0][0] <= now:
            _, _, chunk = heapq.heappop(self._outgoing)
            if chunk is None:
                self._write(data)
                self.disconnect()
                return False
            data.extend(chunk)
        self._write(data)
        return True

    def _write(self, data: bytes | bytearray) -> None:
        try:
            if data:
                os.write(self._master, data)
        except OSError:  # no client has the port open: the bytes go nowhere, as on a line
            log.debug("pty %s: %d byte(s) sent with no client", self.port, len(data))

    def _serve(self) -> None:
        buffer = bytearray()
        poller = select.poll()
        poller.register(self._master, select.POLLIN)
        while not self._stop.is_set() and self._master >= 0:
            wait = POLL_S
            if self._outgoing:
                wait = min(POLL_S, max(0.0, self._outgoing[0][0] - time.monotonic()))
            try:
                events = poller.poll(wait * 1000)
                heard = self._line.heard(self.baudrate)
                flags = events[0][1] if events else 0
                if flags & select.POLLIN:
                    self._receive(buffer, heard)
                if flags & select.POLLHUP:  # the client closed the port (or none opened it):
                    self._line.poll()  # unpin it, reading the speed first if one was just set
                    time.sleep(POLL_S)  # a hung-up pty polls at once: wait for a new client
            except (OSError, ValueError, termios.error):  # closed by disconnect()/stop()
                return
            while (request := self.emulator.split_request(buffer)) is not None:
                try:
                    reply = self.emulator.handle(request)
                except Exception:  # an emulator bug must show, not kill the port silently
                    log.exception("emulator failed on request %r; no reply sent", request)
                    continue
                # timed from when the request is handled, not from when it arrived: an
                # emulator times its own state (a measurement's busy window) from inside
                # handle(), and a reply timed from earlier could end that window early
                self._schedule(time.monotonic(), reply)
            if not self._send_due():
                return

    def _receive(self, buffer: bytearray, heard: bool) -> None:
        try:
            data = os.read(self._master, 4096)
        except OSError:  # EIO: the client hung up with nothing left to read
            return
        if heard:
            buffer.extend(data)
        else:
            self.unheard += len(data)
            log.debug("pty %s: %d byte(s) at %s baud, the device is at %s: lost",
                      self.port, len(data), self.client_baudrate, self.baudrate)

    def disconnect(self) -> None:
        """Close the pty as an unplugged cable would: the driver's next I/O fails."""
        with self._lock:
            if self._master >= 0:
                os.close(self._master)
            self._master = -1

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
    :attr:`port_b` and the other way round.

    :attr:`port_a` is the client's end: its speed is read and unpinned as a
    :class:`PtyServer`'s, and with a ``baudrate`` what a client sends at another
    speed does not reach :attr:`port_b`.
    """

    def __init__(self, baudrate: int | None = None) -> None:
        self.baudrate = baudrate
        self._a, self.port_a = _open_raw_pty()
        self._b, self.port_b = _open_raw_pty()
        self._line = LineSpeed(self._a)
        self.unheard = 0
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._pump, name="pty bridge", daemon=True)
        self._thread.start()

    @property
    def client_baudrate(self) -> int | None:
        return self._line.client_baudrate

    def _pump(self) -> None:
        peer = {self._a: self._b, self._b: self._a}
        poller = select.poll()
        for fd in peer:
            poller.register(fd, select.POLLIN)
        while not self._stop.is_set() and self._a >= 0:
            try:
                events = poller.poll(POLL_S * 1000)
                heard = self._line.heard(self.baudrate)
                hung_up = False
                for fd, flags in events:
                    if flags & select.POLLIN:
                        self._carry(fd, peer[fd], heard)
                    if flags & select.POLLHUP:
                        hung_up = True
                        if fd == self._a:
                            self._line.poll()
                if hung_up:
                    time.sleep(POLL_S)  # a hung-up end polls at once: wait for its client
            except (OSError, ValueError, termios.error):
                return

    def _carry(self, source: int, target: int, heard: bool) -> None:
        try:
            data = os.read(source, 4096)
        except OSError:  # EIO: that end hung up with nothing left to read
            return
        if source == self._a and not heard:
            self.unheard += len(data)
            return
        try:
            os.write(target, data)
        except OSError:  # nobody at the other end: the bytes go nowhere, as on a line
            pass

    def disconnect(self) -> None:
        """Cut the cable: both ends see their pty closed."""
        with self._lock:
            for fd in (self._a, self._b):
                if fd >= 0:
                    os.close(fd)
            self._a = self._b = -1

    def stop(self) -> None:
        self._stop.set()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout=2)
        self.disconnect()
