"""``replay://PATH[?timing=recorded]``: play a cassette back, strictly.

Each write must equal the recorded bytes, or :class:`ReplayMismatch` shows
expected against actual and the byte offset. After a recorded write is
complete, the reads recorded after it become readable. A read finds no more
than was recorded: a reply that never came reads as a timeout (returned at
once, or after the port timeout with ``timing=recorded``). Recorded bytes or
writes left unused at close are an error. ``timing=recorded`` also delays each
reply by its recorded delay after its write.
"""

from __future__ import annotations

import time
from collections import deque
from pathlib import Path

from serial.serialutil import PortNotOpenError, SerialBase, SerialException

from drivers.cassette import SETTINGS_KEYS, Event, load_cassette, show_bytes
from drivers.errors import ConfigError, ReplayMismatch
from drivers.urlhandlers._url import split_url
from drivers.urlhandlers.protocol_record import UNDECLARED

FORM = "replay://PATH[?timing=recorded|none]"
OPTIONS = ("timing",)
TIMINGS = ("none", "recorded")


class Serial(SerialBase):
    """A port whose device is a cassette."""

    _events: list[Event] = []

    def open(self) -> None:
        if self._port is None:
            raise SerialException("Port must be configured before it can be used.")
        if self.is_open:
            raise SerialException("Port is already open.")
        path, options = split_url(self.portstr, "replay", FORM, OPTIONS)
        timing = options.get("timing", "none")
        if timing not in TIMINGS:
            raise ConfigError(f"URL {self.portstr!r}: timing={timing!r}; allowed: {TIMINGS}")
        self._path = Path(path)
        self._keep_timing = timing == "recorded"
        cassette = load_cassette(self._path)
        self.header = cassette.header
        device = self.header.get("device")
        self.recorded_device = device if device != UNDECLARED else None
        """The identity the recording named (drivers.serial_link.recorded_identity)."""
        self._check_settings()
        self._events = cassette.events
        self._next = 0
        self._write_offset = 0
        self._writes_done = 0
        self._failed = False
        self._ready: deque[tuple[float, bytearray]] = deque()
        self._release_reads(anchor_t_s=0.0)
        self.is_open = True

    def _check_settings(self) -> None:
        recorded = self.header.get("settings", {})
        actual = {
            "baudrate": self._baudrate,
            "bytesize": self._bytesize,
            "parity": self._parity,
            "stopbits": self._stopbits,
        }
        differ = [key for key in SETTINGS_KEYS if key in recorded and recorded[key] != actual[key]]
        if differ:
            raise ReplayMismatch(
                f"replay {self._path}: port settings differ from the recording: "
                + ", ".join(f"{key} recorded {recorded[key]!r}, opened {actual[key]!r}"
                            for key in differ)
                + "; open the port with the recorded settings"
            )

    def _fail(self, message: str) -> None:
        self._failed = True
        raise ReplayMismatch(f"replay {self._path}: {message}")

    def _release_reads(self, anchor_t_s: float) -> None:
        now = time.monotonic()
        while self._next < len(self._events) and self._events[self._next].direction == "read":
            event = self._events[self._next]
            due = now + (event.t_s - anchor_t_s if self._keep_timing else 0.0)
            self._ready.append((due, bytearray(event.data)))
            self._next += 1

    def _reconfigure_port(self) -> None:
        """Nothing to reconfigure: the cassette has no line settings."""

    def _live(self) -> None:
        if not self.is_open:
            raise PortNotOpenError()

    @property
    def in_waiting(self) -> int:
        self._live()
        now = time.monotonic()
        return sum(len(data) for due, data in self._ready if due <= now)

    def read(self, size: int = 1) -> bytes:
        self._live()
        timeout = self._timeout
        deadline = None if timeout is None else time.monotonic() + timeout
        out = bytearray()
        while len(out) < size:
            now = time.monotonic()
            if self._ready and self._ready[0][0] <= now:
                due, data = self._ready[0]
                take = data[: size - len(out)]
                out.extend(take)
                del data[: len(take)]
                if not data:
                    self._ready.popleft()
                continue
            if not self._keep_timing:
                break
            if deadline is None and not self._ready:
                self._fail(f"a read with no recorded reply left and timeout=None would block "
                           f"forever (after write #{self._writes_done})")
            wake = self._ready[0][0] if self._ready else deadline
            if deadline is not None:
                wake = min(wake, deadline)
            if wake <= now:
                break
            time.sleep(wake - now)
        return bytes(out)

    def write(self, data: bytes) -> int:
        self._live()
        data = bytes(data)
        position = 0
        while position < len(data):
            if self._next >= len(self._events):
                self._fail(
                    f"unexpected write #{self._writes_done + 1} {show_bytes(data[position:])}: "
                    f"the cassette has no more recorded writes"
                )
            event = self._events[self._next]
            expected = event.data[self._write_offset:]
            chunk = data[position: position + len(expected)]
            if chunk != expected[: len(chunk)]:
                offset = next(i for i, (a, b) in enumerate(zip(chunk, expected, strict=False))
                              if a != b)
                self._fail(
                    f"write #{self._writes_done + 1} differs at byte offset "
                    f"{self._write_offset + offset}: expected {show_bytes(event.data)}, "
                    f"actual {show_bytes(data)}"
                )
            position += len(chunk)
            self._write_offset += len(chunk)
            if self._write_offset == len(event.data):
                self._next += 1
                self._write_offset = 0
                self._writes_done += 1
                self._release_reads(anchor_t_s=event.t_s)
        return len(data)

    def flush(self) -> None:
        self._live()

    def reset_input_buffer(self) -> None:
        """A no-op: the cassette holds only bytes the driver read, so none are stale."""
        self._live()

    def reset_output_buffer(self) -> None:
        self._live()

    def close(self) -> None:
        if not self.is_open:
            return
        self.is_open = False
        if self._failed:
            return
        unread = sum(len(data) for _, data in self._ready)
        writes_left = sum(1 for e in self._events[self._next:] if e.direction == "write")
        if unread or writes_left or self._write_offset:
            following = next((e for e in self._events[self._next:]), None)
            hint = f"; next recorded: {following.direction} {show_bytes(following.data)}" \
                if following else ""
            self._fail(
                f"closed with {writes_left} recorded write(s) and {unread} recorded reply "
                f"byte(s) unused after write #{self._writes_done}{hint}: the driver stopped "
                f"early or the cassette is from a longer session"
            )
