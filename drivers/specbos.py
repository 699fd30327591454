"""JETI specbos 1211-style spectroradiometer: reply parsing and driver.

Protocol facts in docs/protocols.md section 2: commands end in CR; a
query reply ends in CR; a setting answers ACK or NAK; a measurement answers
ACK, then BEL when done, or NAK; after a NAK ``*stat:err?`` gives the code.
ENQ bytes carry no meaning and are dropped. The driver drives the instrument
as public clients do: it waits for BEL as long as a measurement can take and
sends nothing while one may still be running, reads ``*fetch:XYZ`` as three
lines and the spectrum's closing empty line, leaves automatic integration
before setting a fixed time, reads back the time automatic mode chose, and
finds the baud rate with ``*idn?`` when none is given.
"""

from __future__ import annotations

import logging
import re
import time
from dataclasses import dataclass, field

import numpy as np

from drivers.errors import (
    ConfigError,
    DeviceTimeout,
    ProtocolError,
    SpectrometerError,
    SpectrometerOverexposed,
)
from drivers.serial_link import (
    check_link,
    declare_identity,
    guarded,
    open_port,
    read_until,
    with_retries,
    write_command,
)
from drivers.waits import POLL_S, StopCheck, check

log = logging.getLogger("drivers.specbos")

CR, ACK, BEL, NAK, ENQ = b"\r", b"\x06", b"\x07", b"\x15", b"\x05"
BAUDRATES = (921600, 115200, 38400)
"""The rates a specbos talks at, in the order :meth:`Specbos.identify` probes them."""
HEADER_LINES = 2
MEASURE_OVERHEAD_S = 3.6
"""What a measurement takes beyond its integrations, as ArgyllCMS allows for a 1211."""
TINT_QUERY = "*para:tint?"
"""Asked after an automatic measurement for the integration time the instrument chose.
Whether a real 1211 answers it so is not publicly documented: a refusal (NAK), no reply
or an unparsable one leaves the time None, with a logged note, and it is not asked again."""
SPECTRUM_VALUE_BYTES, SPECTRUM_HEADER_BYTES = 16, 200
"""Upper bounds of one ``*fetch:sprad`` value line and of its two header lines, in bytes,
for the fetch's time on the wire."""
CLOSING_LINE_WAIT_S = 0.05
"""How long to wait for the empty line that public clients expect after the spectrum."""
MODELS = {"JETI_SB1211": "specbos 1211", "SB05": "specbos 1201"}
"""``*idn?`` prefixes of the models the driver knows by name; others keep their reply."""
_NUMBER = r"([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)"
_XYZ_LINE = re.compile(rf"^\s*(?:([XYZ])\s*[:=]?\s*)?{_NUMBER}\s*$")
_FIRST_NUMBER = re.compile(_NUMBER)
_ERROR = re.compile(r"^\s*Error Code:\s*(\d+)\s*$")
OVEREXPOSED, UNDEREXPOSED, ADAPTATION = 120, 121, 123
"""The instrument's own error codes for a measurement its light does not suit, as
ArgyllCMS's specbos driver names them (spectro/specbos.h: 120 overexposure, 121
underexposure, 123 adaptation of the integration time; specbos.c reads them with
``*stat:err?`` after ``*init`` answers NAK, and takes them for a misread): the specbos
says saturation by refusing the measurement, not in the spectrum's header lines."""
OVEREXPOSED_HINT = ("the light saturates the detector (in automatic mode even at the "
                    "shortest integration time): move the spectroradiometer further from "
                    "the luminaire or put a neutral-density filter before it")


def wavelength_grid(start_nm: int, end_nm: int, step_nm: int) -> np.ndarray:
    """The instrument's wavelength grid, shape (n,) float, in nm, ends included."""
    return np.arange(start_nm, end_nm + step_nm / 2, step_nm, dtype=float)


def parse_spectrum(reply: bytes, n_values: int) -> tuple[tuple[str, ...], np.ndarray]:
    """Split a ``*fetch:sprad`` reply into its 2 header lines and ``n_values`` floats.

    A closing empty line (public clients expect one) may end the reply. Raises
    ProtocolError if a value does not parse or the count is wrong.

    >>> parse_spectrum(b"h1\\rh2\\r1.5e-3\\r2\\r\\r", 2)[1].tolist()
    [0.0015, 2.0]
    """
    lines = reply.decode("latin-1").split("\r")
    if lines and lines[-1] == "":
        lines.pop()
    if len(lines) == HEADER_LINES + n_values + 1 and lines[-1] == "":
        lines.pop()  # the closing empty line
    header, body = lines[:HEADER_LINES], lines[HEADER_LINES:]
    if len(body) != n_values:
        raise ProtocolError(f"spectrum has {len(body)} values, expected {n_values}")
    try:
        values = np.array([float(line) for line in body])
    except ValueError as error:
        raise ProtocolError(f"spectrum value does not parse: {error}") from error
    if not np.all(np.isfinite(values)):
        bad = int(np.flatnonzero(~np.isfinite(values))[0])
        raise ProtocolError(f"spectrum value {bad + 1} of {n_values} is {body[bad]!r}: "
                            f"not a finite number")
    return tuple(header), values


def finite(value: float, what: str) -> float:
    """``value``, or a ProtocolError when it is nan or infinite (``1e999`` parses to inf).

    >>> finite(2.5, "X")
    2.5
    """
    if not np.isfinite(value):
        raise ProtocolError(f"{what} is {value!r}: not a finite number")
    return value


def parse_xyz(reply: bytes) -> tuple[float, float, float]:
    """The three CR-terminated lines of ``*fetch:XYZ`` -> (X, Y, Z).

    Each line holds one number, optionally labelled ``X``/``Y``/``Z`` (with ``:``
    or ``=``), in that order.

    >>> parse_xyz(b"109.8\\r100\\r35.58\\r"), parse_xyz(b"X: 1\\rY: 2\\rZ: 3e-1\\r")
    ((109.8, 100.0, 35.58), (1.0, 2.0, 0.3))
    """
    lines = [line for line in reply.decode("latin-1").split("\r") if line.strip()]
    matches = [_XYZ_LINE.match(line) for line in lines]
    if len(lines) != 3 or not all(matches) or \
            any(m.group(1) not in (None, label) for m, label in zip(matches, "XYZ", strict=True)):
        raise ProtocolError(f"not an XYZ reply (three lines: X, Y, Z, each + CR): {reply!r}")
    return tuple(finite(float(m.group(2)), f"XYZ value {label}")  # type: ignore[return-value]
                 for m, label in zip(matches, "XYZ", strict=True))


def parse_error_code(reply: bytes) -> int:
    """``'Error Code: 4'`` -> 4."""
    match = _ERROR.match(reply.decode("latin-1").strip("\r"))
    if not match:
        raise ProtocolError(f"not an error-code reply ('Error Code: <n>'): {reply!r}")
    return int(match.group(1))


def parse_model(reply: str) -> str:
    """The model an ``*idn?`` reply names: ``JETI_SB1211`` -> ``specbos 1211``,
    ``SB05...`` (a 1201) -> ``specbos 1201``; another ``JETI_SB<n>`` keeps its text.

    >>> parse_model("JETI_SB1211"), parse_model("SB05_12345"), parse_model("JETI_SB1511")
    ('specbos 1211', 'specbos 1201', 'JETI_SB1511')
    """
    text = reply.strip()
    for prefix, model in MODELS.items():
        if text.startswith(prefix):
            return model
    if text.startswith("JETI_SB"):
        return text
    raise ProtocolError(f"'*idn?' answered {reply!r}, expected 'JETI_SB<model>' or 'SB05...' "
                        f"(a specbos 1201): is this a specbos, at the right baud rate?")


def measurement_window_s(integration_ms: float | None, max_integration_ms: float,
                         averages: int, margin_s: float) -> float:
    """How long one ``*init`` may take: the overhead, twice the longest integration per
    average (dark and light), one more in automatic mode (adaptation), and a margin.

    The longest integration is the fixed time, else the automatic ceiling.

    >>> round(measurement_window_s(None, 5000.0, 1, 2.0), 1)  # a rig run's 5 s ceiling
    20.6
    >>> measurement_window_s(5.0, 1000.0, 2, 2.0)  # a fixed 5 ms, 2 averages
    5.62
    """
    ceiling_s = (integration_ms if integration_ms is not None else max_integration_ms) / 1000
    adaptation_s = ceiling_s if integration_ms is None else 0.0
    return MEASURE_OVERHEAD_S + adaptation_s + 2 * ceiling_s * averages + margin_s


def spectrum_fetch_s(n_values: int, baudrate: int, margin_s: float) -> float:
    """The time ``*fetch:sprad`` may take: twice its largest size on the wire (8N1, 10 bits
    a byte) at ``baudrate``, plus a margin.

    >>> round(spectrum_fetch_s(401, 38400, 0.0), 2)  # 401 values at the slowest rate
    3.45
    """
    size = SPECTRUM_HEADER_BYTES + n_values * SPECTRUM_VALUE_BYTES + 1
    return margin_s + 2 * size * 10 / baudrate


@dataclass(frozen=True)
class SpectrumReading:
    """One measurement: ``values`` (n,) in W/(m^2 nm) on ``wavelength_nm`` (n,).

    ``integration_ms`` is the time the instrument integrated: the fixed time set, or in
    automatic mode the one it reports when asked (None when it does not say).
    ``saturated`` is False for every reading the driver returns: the specbos refuses an
    overexposed measurement (error code 120, :class:`SpectrometerOverexposed`) rather
    than sending its spectrum; None is kept for stored readings of older versions.
    """

    wavelength_nm: np.ndarray
    values: np.ndarray
    integration_ms: float | None
    averages: int
    XYZ: tuple[float, float, float]
    identity: str
    header: tuple[str, ...] = ()
    raw: tuple[bytes, ...] = field(default=(), repr=False)
    saturated: bool | None = None

    def as_dict(self) -> dict:
        X, Y, Z = self.XYZ
        return {
            "device": self.identity, "X": X, "Y": Y, "Z": Z,
            "integration_ms": self.integration_ms, "averages": self.averages,
            "saturated": self.saturated,
            "wavelength_nm": {"start": float(self.wavelength_nm[0]),
                              "end": float(self.wavelength_nm[-1]),
                              "count": int(self.wavelength_nm.size)},
            "values": [float(v) for v in self.values],
        }


class Specbos:
    """A specbos on ``url``, 8N1 at ``baudrate`` (one of BAUDRATES; None: probed by
    :meth:`identify` with ``*idn?``, fastest first)."""

    def __init__(self, url: str, *, timeout_s: float = 2.0, retries: int = 2,
                 baudrate: int | None = None) -> None:
        check_link("spectroradiometer", timeout_s, retries)
        if baudrate is not None and baudrate not in BAUDRATES:
            raise ConfigError(f"baudrate={baudrate!r}: allowed {BAUDRATES}, or none to probe "
                              f"them in turn")
        self.url, self.timeout_s, self.retries = url, timeout_s, retries
        self.baudrate = baudrate
        self.name = f"spectroradiometer on {url}"
        self.identity = "unidentified specbos"
        self.model: str | None = None
        self.grid = wavelength_grid(380, 780, 1)
        self.integration_ms: float | None = None
        self.max_integration_ms = 1000.0
        self.averages = 1
        self._busy_until = 0.0
        self.stop_check: StopCheck | None = None
        """Polled while a measurement runs (:mod:`drivers.waits`): a caller's stop ends the
        wait; the next command still waits the measurement out."""
        self._tint_query_refused = False
        self._port = open_port(url, self.name, baudrate=baudrate or BAUDRATES[0], bytesize=8,
                               parity="N", stopbits=1, timeout=timeout_s)

    # --- exchanges -------------------------------------------------------
    def _write(self, command: str) -> None:
        self._wait_out_measurement(command)
        write_command(self._port, command.encode("ascii") + CR, self.name, repr(command))

    def _read(self, command: str, count: int = 1, timeout_s: float | None = None,
              rest: bytearray | None = None) -> bytes:
        return read_until(self._port, CR, timeout_s or self.timeout_s, self.name,
                          repr(command), drop=ENQ, count=count, rest=rest)

    def query(self, command: str, retries: int | None = None) -> str:
        """Send a query; return its reply text without the CR (retried on timeout)."""
        def attempt() -> str:
            self._write(command)
            return self._read(command).decode("latin-1").rstrip("\r")
        return with_retries(self.name, repr(command),
                            self.retries if retries is None else retries, attempt)

    def _read_byte(self, command: str) -> bytes:
        return guarded(self.name, command, lambda: self._port.read(1))

    def _expect(self, command: str, wanted: bytes, timeout_s: float) -> None:
        """Read one status byte (ENQ dropped); NAK queries the error code."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            byte = self._read_byte(command)
            if not byte or byte == ENQ:
                continue
            if byte == wanted:
                return
            if byte == NAK:
                self._raise_nak(command)
            raise ProtocolError(f"{self.name}: {command!r} answered {byte!r}, "
                                f"expected {wanted!r} or NAK")
        raise DeviceTimeout(f"{self.name}: no {wanted!r} for {command!r} within {timeout_s:g} s")

    def _raise_nak(self, command: str) -> None:
        code = parse_error_code(self.query("*stat:err?").encode("latin-1"))
        if code == OVEREXPOSED:
            raise SpectrometerOverexposed(
                f"{self.name}: {command!r} answered NAK, error code {code} (overexposure): "
                f"{OVEREXPOSED_HINT}", code=code)
        raise SpectrometerError(
            f"{self.name}: {command!r} answered NAK, error code {code}; check the setting "
            f"against the instrument manual, or power-cycle it", code=code)

    def setting(self, command: str) -> None:
        """Send a setting command and wait for ACK (retried on timeout / stray reply)."""
        def attempt() -> None:
            self._write(command)
            self._expect(command, ACK, self.timeout_s)
        with_retries(self.name, repr(command), self.retries, attempt)

    # --- interface -------------------------------------------------------
    def connect(self) -> str:
        """Identify the instrument; return its identity text."""
        return self.identify()

    def _probe(self) -> str:
        """Find the baud rate: ``*idn?`` at each of BAUDRATES until a specbos answers.

        A rate at which nothing comes back is left after one timeout; one at which
        bytes come back (a garbled or cut reply) is asked again with the retries.
        """
        tried = []
        for rate in BAUDRATES:
            guarded(self.name, "baud-rate probe", lambda rate=rate: setattr(
                self._port, "baudrate", rate))
            self._write("*idn?")
            try:
                reply = self._read("*idn?").decode("latin-1").rstrip("\r")
            except DeviceTimeout as error:
                if not getattr(error, "received", b""):
                    tried.append(f"{rate}: nothing")
                    log.info("%s: no answer at %d baud", self.name, rate)
                    continue
                log.warning("%s: a garbled answer at %d baud (%s): asking again", self.name,
                            rate, error)
                try:
                    reply = self.query("*idn?")
                except (DeviceTimeout, ProtocolError) as again:
                    tried.append(f"{rate}: {again}")
                    continue
            self.baudrate = rate
            log.info("%s: answers at %d baud", self.name, rate)
            return reply
        raise DeviceTimeout(f"{self.name}: no specbos answered '*idn?' at "
                            f"{', '.join(map(str, BAUDRATES))} baud ({'; '.join(tried)}); "
                            f"check the cable, the port and that the instrument is on")

    def identify(self) -> str:
        """``*idn?`` (probing the baud rate if none was given), ``*vers?``, ``*para:serno?``."""
        reply = self._probe() if self.baudrate is None else self.query("*idn?")
        self.model = parse_model(reply)
        firmware = self.query("*vers?")
        serial_number = self.query("*para:serno?").removeprefix("serial number:").strip()
        self.identity = f"{reply.strip()} serial {serial_number} firmware {firmware}"
        self.name = f"{self.model} on {self.url}"
        declare_identity(self._port, self.identity)
        return self.identity

    def _require_rate(self) -> None:
        if self.baudrate is None:
            self.identify()

    def configure(self, *, start_nm: int = 380, end_nm: int = 780, step_nm: int = 1,
                  integration_ms: float | None = None, max_integration_ms: float = 1000.0,
                  averages: int = 1) -> None:
        """Radiometric spectrum, ASCII, the range/step, averaging, integration time.

        ``integration_ms=None`` selects automatic integration up to ``max_integration_ms``;
        a fixed time leaves automatic mode first (``*conf:expo 2``, then ``*conf:tint``).
        """
        if not (isinstance(step_nm, int) and step_nm >= 1):
            raise ConfigError(f"step_nm={step_nm!r}: a whole number of nm, 1 or more")
        if not (isinstance(start_nm, int) and isinstance(end_nm, int) and
                200 <= start_nm < end_nm <= 1100 and (end_nm - start_nm) % step_nm == 0):
            raise ConfigError(f"start_nm={start_nm!r}, end_nm={end_nm!r}: whole nm, "
                              f"200 <= start < end <= 1100, end - start a multiple of step_nm")
        if not (isinstance(averages, int) and 1 <= averages <= 1000):
            raise ConfigError(f"averages={averages!r}: a whole number 1..1000")
        for name, value in (("integration_ms", integration_ms),
                            ("max_integration_ms", max_integration_ms)):
            if value is not None and not 1.0 <= value <= 60000:
                raise ConfigError(f"{name}={value!r}: allowed 1..60000 ms (or None: auto)")
        self._require_rate()
        self.setting("*conf:func 6")
        self.setting("*conf:form 4")
        self.setting(f"*conf:wran {start_nm} {end_nm} {step_nm}")
        self.setting(f"*conf:aver {averages}")
        if integration_ms is None:
            self.setting("*para:expo 1")
            self.setting(f"*conf:maxtin {max_integration_ms:g}")
        else:
            self.setting("*conf:expo 2")
            self.setting(f"*conf:tint {integration_ms:g}")
        self.grid = wavelength_grid(start_nm, end_nm, step_nm)
        self.integration_ms, self.max_integration_ms = integration_ms, max_integration_ms
        self.averages = averages

    # --- one measurement --------------------------------------------------
    def measurement_window_s(self) -> float:
        """How long the configured measurement may take (see :func:`measurement_window_s`)."""
        return measurement_window_s(self.integration_ms, self.max_integration_ms,
                                    self.averages, self.timeout_s)

    def _wait_out_measurement(self, command: str) -> None:
        """Before sending ``command``, let a measurement that may still run end: its late
        BEL would be taken for the answer to what is sent now. What comes is discarded."""
        wait_s = self._busy_until - time.monotonic()
        if wait_s <= 0:
            return
        log.warning("%s: a measurement may still be running: waiting %.1f s before %s",
                    self.name, wait_s, command)
        came = bytearray()
        while time.monotonic() < self._busy_until:
            came.extend(self._read_byte(command))
        self._busy_until = 0.0
        if came:
            log.info("%s: discarded %r while waiting", self.name, bytes(came))

    def _run_measurement(self) -> None:
        """``*init``: ACK, then BEL within the measurement window; with a stop check, the
        port is read in :data:`drivers.waits.POLL_S` slices, so a stop lands promptly."""
        if self.stop_check is None:
            self._measurement()
            return
        timeout = self._port.timeout
        self._port.timeout = min(timeout, POLL_S) if timeout is not None else POLL_S
        try:
            self._measurement()
        finally:
            try:
                self._port.timeout = timeout
            except Exception as error:  # noqa: BLE001 - the port failed: its error is raised
                log.info("%s: the read timeout could not be restored: %s", self.name, error)

    def _measurement(self) -> None:
        window_s = self.measurement_window_s()
        self._write("*init")
        self._busy_until = time.monotonic() + window_s
        acknowledged = False
        while time.monotonic() < self._busy_until:
            check(self.stop_check, "the spectroradiometer's measurement")
            byte = self._read_byte("'*init'")
            if not byte or byte == ENQ:
                continue
            if byte == ACK and not acknowledged:
                acknowledged = True
            elif byte == BEL:
                self._busy_until = 0.0
                if not acknowledged:
                    log.warning("%s: '*init' answered BEL without ACK", self.name)
                return
            elif byte == NAK:
                self._busy_until = 0.0  # refused: no measurement runs
                self._raise_nak("*init")
            else:
                raise ProtocolError(f"{self.name}: '*init' answered {byte!r}, expected ACK, "
                                    f"BEL or NAK")
        self._busy_until = 0.0
        raise DeviceTimeout(f"{self.name}: no BEL for '*init' within {window_s:g} s (ACK "
                            f"{'came' if acknowledged else 'did not come'}); the measurement "
                            f"window follows from the integration time, averages and timeout")

    def _fetch_spectrum(self) -> tuple[tuple[str, ...], np.ndarray, bytes]:
        command = "*fetch:sprad"
        self._write(command)
        rest = bytearray()
        timeout_s = spectrum_fetch_s(self.grid.size, int(self._port.baudrate), self.timeout_s)
        raw = self._read(command, count=HEADER_LINES + self.grid.size, timeout_s=timeout_s,
                         rest=rest)
        raw += self._closing_line(rest)
        try:
            header, values = parse_spectrum(raw, self.grid.size)
        except ProtocolError as error:
            raise ProtocolError(f"{self.name}: {command!r}: {error}") from error
        return header, values, raw

    def _closing_line(self, rest: bytearray) -> bytes:
        """The empty line public clients expect after the values, if it comes soon."""
        deadline = time.monotonic() + CLOSING_LINE_WAIT_S
        while CR not in rest and time.monotonic() < deadline:
            waiting = guarded(self.name, "'*fetch:sprad'", lambda: self._port.in_waiting)
            if waiting:
                came = guarded(self.name, "'*fetch:sprad'",
                               lambda count=waiting: self._port.read(count))
                rest.extend(b for b in came if b not in ENQ)
            else:
                time.sleep(0.002)
        if not rest.startswith(CR):
            if rest:
                log.info("%s: discarded stray bytes after the spectrum: %r", self.name,
                         bytes(rest))
            return b""
        if len(rest) > 1:
            log.info("%s: discarded stray bytes after the spectrum: %r", self.name,
                     bytes(rest[1:]))
        return CR

    def _fetch_xyz(self) -> tuple[tuple[float, float, float], bytes]:
        self._write("*fetch:XYZ")
        reply = self._read("*fetch:XYZ", count=3)
        try:
            return parse_xyz(reply), reply
        except ProtocolError as error:
            raise ProtocolError(f"{self.name}: '*fetch:XYZ': {error}") from error

    def _chosen_integration_ms(self) -> float | None:
        """The integration time automatic mode chose, by :data:`TINT_QUERY`; None (noted
        once) when the instrument does not tell."""
        if self._tint_query_refused:
            return None
        try:
            reply = self.query(TINT_QUERY, retries=0)
            number = _FIRST_NUMBER.search(reply)
            if number is None:
                raise ProtocolError(f"no number in {reply!r}")
            return finite(float(number.group(1)), f"{TINT_QUERY} answer {reply!r}")
        except (SpectrometerError, DeviceTimeout, ProtocolError) as error:
            self._tint_query_refused = True
            log.info("%s: %r gave no integration time (%s): automatic measurements are "
                     "stored without one", self.name, TINT_QUERY, error)
            return None

    def measure(self) -> SpectrumReading:
        """Run one measurement (``*init``: ACK ... BEL), fetch the spectrum and XYZ.

        A failed ``*init`` is tried again only after its measurement window has passed,
        so a late BEL is never taken for the second one's answer.
        """
        self._require_rate()
        with_retries(self.name, "'*init'", self.retries, self._run_measurement)
        header, values, raw = with_retries(self.name, "'*fetch:sprad'", self.retries,
                                           self._fetch_spectrum)
        xyz, xyz_raw = with_retries(self.name, "'*fetch:XYZ'", self.retries, self._fetch_xyz)
        integration_ms = self.integration_ms
        if integration_ms is None:
            integration_ms = self._chosen_integration_ms()
        return SpectrumReading(self.grid.copy(), values, integration_ms, self.averages,
                               xyz, self.identity, header, (raw, xyz_raw), saturated=False)

    def close(self) -> None:
        self._port.close()

    def __enter__(self) -> Specbos:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

