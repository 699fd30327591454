"""Konica Minolta CL-200A colour illuminance meter: framing, decoding, driver.

Protocol facts in docs/protocols.md section 1. Frames are
``STX body ETX BCC CR LF``; BCC is the XOR of body and ETX as two upper-case
hex digits. A measured value is 6 chars: sign, 4-char mantissa (space
padded), exponent digit; value = mantissa x 10**(exponent - 4).

Every body starts with a receptor head number, ``00`` to ``29``, or ``99`` for all
heads; only commands that get no reply (hold, the EXT-mode trigger) go to ``99``.
With several heads fitted, the driver sets each one into EXT mode, triggers all of
them with one ``994021  `` and then reads each head in turn (docs/drivers.md, "Heads").
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from functools import reduce
from operator import xor

from drivers.errors import (
    ConfigError,
    DeviceError,
    DeviceTimeout,
    MeterNeedsPowerCycle,
    MeterOverRange,
    ProtocolError,
)
from drivers.serial_link import (
    check_link,
    declare_identity,
    open_port,
    read_until,
    recorded_identity,
    with_retries,
    write_command,
)
from drivers.waits import StopCheck, pause

log = logging.getLogger("drivers.cl200a")

STX, ETX, CRLF = b"\x02", b"\x03", b"\r\n"
SETTINGS = {"baudrate": 9600, "bytesize": 7, "parity": "E", "stopbits": 1}

PC_MODE = b"00541   "
HOLD = b"99551  0"
EXT_MODE = b"004010  "
TRIGGER = b"994021  "
READ_XYZ = b"00011200"
READ_EVXY = b"00021200"
HEAD_NUMBERS = range(30)
"""Receptor head numbers 00..29 (a head's number is set on the head)."""
ALL_HEADS = 99
"""The head number that addresses every head at once (commands without a reply only)."""

EMULATED_IDENTITY = "CL-200A EMULATED (spectral-rig drivers.cl200a_emulator)"
"""The identity the emulator's server declares (the protocol has no identity query)."""
EMULATOR_STATUS = "E"
"""The status char at offset 6 of the emulator's readings. Its meaning is not publicly
documented (the verified example has ``1``); a letter there is not expected from a real
meter, so a reading that carries it renames the meter EMULATED_IDENTITY: emulated data
says so even when nobody declared the identity."""

ERROR_MEANINGS = {
    " ": "none", "0": "none",
    "1": "needs power cycle", "2": "needs power cycle", "3": "needs power cycle",
    "4": "EXT/hold error", "5": "over range", "6": "low luminance",
    "7": "TCP/delta-uv out of range",
}
LOW_LUMINANCE, EXT_ERROR, OVER_RANGE = "6", "4", "5"
POWER_CYCLE = ("1", "2", "3")


def bcc(body: bytes) -> bytes:
    """The block check: XOR of ``body`` and ETX, as two upper-case hex digits.

    >>> bcc(b"00541   "), bcc(b"00021200")
    (b'13', b'02')
    """
    return b"%02X" % reduce(xor, body + ETX, 0)


def head_code(head: int) -> bytes:
    """A head number as the two digits that start a body.

    >>> head_code(7), head_code(ALL_HEADS)
    (b'07', b'99')
    """
    return b"%02d" % head


def addressed(body: bytes, head: int) -> bytes:
    """``body`` sent to receptor head ``head`` instead of the head it names.

    >>> addressed(READ_XYZ, 7), addressed(EXT_MODE, 29)
    (b'07011200', b'294010  ')
    """
    return head_code(head) + body[2:]


def check_heads(heads: object, device: str) -> tuple[int, ...]:
    """``heads`` as a tuple of distinct head numbers 0..29 (at least one); else ConfigError
    naming the allowed values."""
    allowed = (f"allowed: head numbers {HEAD_NUMBERS.start}..{HEAD_NUMBERS.stop - 1}, "
               f"each at most once ({ALL_HEADS} addresses all heads and is no head)")
    if isinstance(heads, str | bytes) or not hasattr(heads, "__iter__"):
        raise ConfigError(f"{device}: heads={heads!r}: expected a tuple of head numbers; "
                          f"{allowed}")
    heads = tuple(heads)
    bad = [h for h in heads if not isinstance(h, int) or isinstance(h, bool)
           or h not in HEAD_NUMBERS]
    if bad or not heads:
        what = f"head {bad[0]!r}" if bad else "no head"
        raise ConfigError(f"{device}: heads={heads!r}: {what}; {allowed}")
    twice = sorted({h for h in heads if heads.count(h) > 1})
    if twice:
        raise ConfigError(f"{device}: heads={heads!r}: head {twice[0]:02d} given twice; "
                          f"{allowed}")
    return heads


def frame(body: bytes) -> bytes:
    """``STX body ETX BCC CR LF``.

    >>> frame(b"00021200")
    b'\\x0200021200\\x0302\\r\\n'
    """
    return STX + body + ETX + bcc(body) + CRLF


def unframe(data: bytes) -> bytes:
    """The body of a frame, after checking STX, ETX, BCC and CR LF.

    Bytes before the STX (line noise) are ignored. Raises ProtocolError.
    """
    start = data.find(STX)
    end = data.rfind(ETX)
    if start < 0 or end < start or not data.endswith(CRLF) or len(data) - end != 5:
        raise ProtocolError(f"not a CL-200A frame (STX body ETX BCC CR LF): {data!r}")
    body, check = data[start + 1: end], data[end + 1: end + 3]
    if check != bcc(body):
        raise ProtocolError(f"bad BCC in {data!r}: expected {bcc(body)!r}, got {check!r}")
    return body


def decode_value(field6: bytes) -> float:
    """Decode one 6-char value: ``+ 2733`` -> 27.3, ``+45450`` -> 0.4545.

    >>> decode_value(b"+ 2733"), decode_value(b"+45450"), decode_value(b"-12342")
    (27.3, 0.4545, -12.34)
    """
    text = field6.decode("ascii", errors="replace")
    sign, mantissa, exponent = text[:1], text[1:5].strip(), text[5:]
    if len(text) != 6 or sign not in "+-" or not mantissa.isdigit() or not exponent.isdigit():
        raise ProtocolError(f"not a CL-200A value (sign, 4-char mantissa, exponent): {text!r}")
    power = int(exponent) - 4
    value = int(mantissa) * 10**power if power >= 0 else int(mantissa) / 10**-power
    return -value if sign == "-" else float(value)


def encode_value(value: float) -> bytes:
    """The inverse of :func:`decode_value`, with the most digits that fit.

    >>> encode_value(27.3), encode_value(0.4545)
    (b'+27302', b'+45450')
    """
    magnitude = abs(value)
    for exponent in range(10):
        mantissa = round(magnitude * 10 ** (4 - exponent))
        if mantissa <= 9999:
            return b"%s%4d%d" % (b"-" if value < 0 else b"+", mantissa, exponent)
    raise ValueError(f"{value!r} is above the largest CL-200A value (9999e5)")


@dataclass(frozen=True)
class MeasurementBody:
    """A decoded reply to a read command (01, 02, 03, 08)."""

    head: str
    command: str
    status: str
    error: str
    status2: str
    battery_low: bool
    values: tuple[float, float, float]


def parse_measurement(body: bytes) -> MeasurementBody:
    """Decode the body of a reply to a read command (offsets as in protocols.md).

    >>> parse_measurement(b"00021 10+ 2733+45450+44990").values
    (27.3, 0.4545, 0.4499)
    """
    if len(body) != 26:
        raise ProtocolError(f"a CL-200A reading body has 26 chars, got {len(body)}: {body!r}")
    text = body.decode("ascii", errors="replace")
    values = tuple(decode_value(body[8 + 6 * i: 14 + 6 * i]) for i in range(3))
    return MeasurementBody(text[0:2], text[2:4], text[4], text[5], text[6], text[7] == "1",
                           values)  # type: ignore[arg-type]


def error_code(body: bytes) -> str:
    """The error char (offset 5) of a reply body, ``' '`` when the body is short."""
    return body[5:6].decode("ascii", errors="replace") or " "


@dataclass(frozen=True)
class MeterReading:
    """One CL-200A reading. X, Y, Z and Ev in lx; x, y chromaticity; 4 significant digits.

    ``error`` is the meter's error char (``' '`` none); ``low_luminance``
    flags code 6 (chromaticity unreliable); ``raw`` holds the reply frames; ``head``
    is the receptor head (00..29) that measured it.
    """

    X: float
    Y: float
    Z: float
    Ev: float
    x: float
    y: float
    error: str
    low_luminance: bool
    battery_low: bool
    identity: str
    raw: tuple[bytes, ...] = field(repr=False)
    head: int = 0

    def as_dict(self) -> dict:
        return {
            "head": self.head,
            "X": self.X, "Y": self.Y, "Z": self.Z, "Ev": self.Ev, "x": self.x, "y": self.y,
            "error": self.error.strip() or None,
            "error_meaning": ERROR_MEANINGS.get(self.error, "unknown"),
            "low_luminance": self.low_luminance, "battery_low": self.battery_low,
            "device": self.identity,
            "raw": [frame.decode("latin-1") for frame in self.raw],
        }


class CL200A:
    """A CL-200A on ``url`` (anything ``serial.serial_for_url`` opens) with receptor
    ``heads`` fitted (head numbers 0..29; default head 00 alone).

    The protocol has no identity query, so ``identity`` is what the caller
    declares (the virtual lab declares its emulator's, EMULATED_IDENTITY), except
    that a replayed cassette names the device it recorded: its identity replaces
    the declared one (docs/drivers.md, "Identity").
    """

    def __init__(
        self, url: str, *, timeout_s: float = 2.0, retries: int = 2,
        identity: str = "Konica Minolta CL-200A", pc_mode_gap_s: float = 0.5,
        hold_settle_s: float = 0.5, integration_s: float = 0.5,
        baudrate: int = SETTINGS["baudrate"], heads: tuple[int, ...] = (0,),
    ) -> None:
        check_link("CL-200A", timeout_s, retries)
        self.url, self.timeout_s, self.retries, self.identity = url, timeout_s, retries, identity
        self.pc_mode_gap_s, self.hold_settle_s = pc_mode_gap_s, hold_settle_s
        self.integration_s = integration_s
        self.stop_check: StopCheck | None = None
        """Polled in the waits (:mod:`drivers.waits`): a caller's stop cuts them short."""
        self.name = f"{identity} on {url}"
        self.heads = check_heads(heads, self.name)
        if baudrate != SETTINGS["baudrate"]:
            raise ConfigError(f"{self.name}: baudrate={baudrate!r}: the CL-200A talks at "
                              f"{SETTINGS['baudrate']} baud 7E1 only; allowed: "
                              f"{SETTINGS['baudrate']}")
        self._port = open_port(url, self.name, timeout=timeout_s,
                               **{**SETTINGS, "baudrate": baudrate})
        recorded = recorded_identity(self._port)
        if recorded is not None and recorded != identity:
            log.info("%s: the cassette names the device %r", self.name, recorded)
            self.identity, self.name = recorded, f"{recorded} on {url}"
        declare_identity(self._port, self.identity)

    def _send(self, body: bytes) -> None:
        write_command(self._port, frame(body), self.name, f"command {body[2:4].decode()}")

    def _ask(self, body: bytes) -> tuple[bytes, bytes]:
        """Send a command to the head its body names and return (reply body, raw frame),
        with retries. A reply from another head is garbled (retried); no reply at all
        raises DeviceTimeout naming the head."""
        head = body[:2]
        command = f"command {body[2:4].decode()} ({body.decode()!r})"

        def attempt() -> tuple[bytes, bytes]:
            self._send(body)
            raw = read_until(self._port, CRLF, self.timeout_s, self.name, command)
            try:
                reply = unframe(raw)
            except ProtocolError as error:
                raise ProtocolError(f"{self.name}: reply to {command}: {error}") from error
            if reply[:2] != head:
                raise ProtocolError(f"{self.name}: reply to {command} came from head "
                                    f"{reply[:2].decode('latin-1')!r}: {raw!r}")
            return reply, raw

        try:
            return with_retries(self.name, command, self.retries, attempt)
        except DeviceTimeout as error:
            detail = str(error).removeprefix(f"{self.name}: ")
            raise DeviceTimeout(f"{self.name}: head {head.decode()} did not answer: is it "
                                f"fitted and wired? ({detail})") from error

    def connect(self) -> None:
        """PC mode (sent twice, as after power-on, to the first head; the replies are read
        and not interpreted, their form being undocumented), hold on all heads, then EXT
        mode on each head."""
        pc_mode = addressed(PC_MODE, self.heads[0])
        self._ask(pc_mode)
        pause(self.pc_mode_gap_s, self.stop_check, "the PC-mode gap")
        self._ask(pc_mode)
        self._hold_and_ext()

    def _hold_and_ext(self) -> None:
        """Hold (to all heads, no reply), then EXT mode head by head; a head refusing EXT
        mode (code 4) means hold did not take: hold all again, then EXT on every head."""
        for attempt in range(1, self.retries + 2):
            self._send(HOLD)
            pause(self.hold_settle_s, self.stop_check, "the hold settle")
            refused = []
            for head in self.heads:
                body, _ = self._ask(addressed(EXT_MODE, head))
                code = error_code(body)
                if code == EXT_ERROR:
                    refused.append(head)
                else:
                    self._raise_for(code, f"command 40 (EXT mode) to head {head:02d}", body)
            if not refused:
                return
            log.warning("%s: EXT mode refused (code 4) by head(s) %s, hold again (%d)",
                        self.name, _heads_text(refused), attempt)
        raise DeviceError(
            f"{self.name}: command 40 (EXT mode) answered error 4 (EXT/hold error) "
            f"{self.retries + 1} times (head(s) {_heads_text(refused)}); switch the meter "
            f"off and on, then connect again"
        )

    def _raise_for(self, code: str, command: str, body: bytes) -> None:
        if code in POWER_CYCLE:
            raise MeterNeedsPowerCycle(
                f"{self.name}: {command} answered error {code} ({body!r}): the meter needs a "
                f"power cycle; switch it off and on, then connect again"
            )
        if code == OVER_RANGE:
            raise MeterOverRange(
                f"{self.name}: {command} answered error 5, over range ({body!r}): the light "
                f"is above the meter's range; dim it or add a filter"
            )

    def measure(self) -> MeterReading:
        """Trigger one measurement (all heads) and read X, Y, Z then Ev, x, y of the
        first head."""
        first = self.heads[0]
        return self._measure((first,))[first]

    def measure_heads(self) -> dict[int, MeterReading]:
        """One trigger on all heads, one integration wait, then X, Y, Z and Ev, x, y of
        each head in turn: every head's reading of the same moment, by head number."""
        return self._measure(self.heads)

    def _measure(self, heads: tuple[int, ...]) -> dict[int, MeterReading]:
        for attempt in range(1, self.retries + 2):
            self._send(TRIGGER)
            pause(self.integration_s, self.stop_check, "the meter's integration")
            replies = {head: (self._read_values(addressed(READ_XYZ, head)),
                              self._read_values(addressed(READ_EVXY, head)))
                       for head in heads}
            refused = [head for head, ((xyz, _), (ev, _)) in replies.items()
                       if EXT_ERROR in (xyz.error, ev.error)]
            if not refused:
                break
            log.warning("%s: reading answered code 4 (EXT/hold) on head(s) %s, hold+EXT "
                        "again (%d)", self.name, _heads_text(refused), attempt)
            self._hold_and_ext()
        else:
            raise DeviceError(f"{self.name}: readings answered error 4 (EXT/hold error) "
                              f"{self.retries + 1} times (head(s) {_heads_text(refused)}); "
                              f"power-cycle the meter")
        return {head: self._reading(head, *replies[head]) for head in heads}

    def _reading(self, head: int, xyz: tuple[MeasurementBody, bytes],
                 ev: tuple[MeasurementBody, bytes]) -> MeterReading:
        (xyz_body, xyz_raw), (ev_body, ev_raw) = xyz, ev
        for body, raw, name in ((xyz_body, xyz_raw, "01"), (ev_body, ev_raw, "02")):
            self._raise_for(body.error, f"command {name} (head {head:02d})", raw)
        codes = (xyz_body.error, ev_body.error)
        error = next((code for code in codes if code.strip() not in ("", "0")), " ")
        if error == LOW_LUMINANCE:
            log.warning("%s: head %02d: low luminance (code 6): chromaticity unreliable",
                        self.name, head)
        battery_low = xyz_body.battery_low or ev_body.battery_low
        if battery_low:
            log.warning("%s: low battery flag set: replace the battery", self.name)
        if EMULATOR_STATUS in (xyz_body.status2, ev_body.status2) and \
                self.identity != EMULATED_IDENTITY:
            log.info("%s: the readings carry the emulator's status char: identity %r",
                     self.name, EMULATED_IDENTITY)
            self.identity, self.name = EMULATED_IDENTITY, f"{EMULATED_IDENTITY} on {self.url}"
            declare_identity(self._port, self.identity)
        (X, Y, Z), (Ev, x, y) = xyz_body.values, ev_body.values
        return MeterReading(X, Y, Z, Ev, x, y, error, error == LOW_LUMINANCE, battery_low,
                            self.identity, (xyz_raw, ev_raw), head)

    def _read_values(self, body: bytes) -> tuple[MeasurementBody, bytes]:
        reply, raw = self._ask(body)
        try:
            return parse_measurement(reply), raw
        except ProtocolError as error:
            raise ProtocolError(f"{self.name}: reply to command {body[2:4].decode()} "
                                f"(head {body[:2].decode()}): {error}") from error

    def close(self) -> None:
        self._port.close()

    def __enter__(self) -> CL200A:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _heads_text(heads: list[int]) -> str:
    return ", ".join(f"{head:02d}" for head in heads)
