"""A specbos 1211-style emulator, served on a pty, as strict as the instrument.

The light comes from an injected callable ``spectrum(wavelength_nm)`` sampled at
each ``*init``: it returns the values (W/(m^2 nm), shape (n,)), or an
:class:`EmulatedMeasurement` that also says the integration time it chose in
automatic mode and whether it saturated (the virtual lab's model does). A
callable that takes a keyword ``exposure`` is told the instrument's
:class:`Exposure` (fixed time, or automatic up to a ceiling), so its physics
can follow it. ``*fetch:XYZ`` gives 683 * sum(S * CMF) * step with the CIE
1931 2-degree CMFs (colour-science's table, :mod:`drivers.cie1931_cmfs`), unless a
``tristimulus(wl, values)`` callable is injected.

What it enforces (docs/protocols.md section 2; docs/drivers.md, "Emulators"):

- 8N1 at ``baudrate`` (default 921600): a client at another speed is not heard;
- commands end in CR; a command ending in CR LF is answered NAK, as real
  firmware is reported to do;
- a measurement takes its time (timed mode, the default): ``*init`` answers
  ACK at once and BEL after ``MEASURE_OVERHEAD_S`` + the dark and light
  integrations (2 x integration time x averages), plus in automatic mode one
  integration time of adaptation. A command that comes while it measures is
  refused with NAK, error 7 (busy): a client that sends ``*init`` again too
  early fails. ``fast=True`` measures at once (the virtual lab);
- automatic integration is the power-on mode: a fixed time needs ``*conf:expo
  2`` first (``*conf:tint`` in automatic mode is refused, error 4);
- ``*fetch:sprad`` needs function 6 (radiometric) and format 4 (ASCII), by
  ``*conf:func 6`` and ``*conf:form 4`` or as its argument (``*fetch:sprad 4``);
  neither is selected after power-on, ``*rst`` or ``*conf:default``. Other
  formats' layouts are not publicly documented: they are refused (error 6).

- an overexposed measurement (the light source says ``saturated``) is refused as
  the real instrument refuses it: ``*init`` answers ACK, then NAK where BEL would
  come, ``*stat:err?`` gives ``Error Code: 120`` (overexposure, the code ArgyllCMS's
  specbos driver knows), and no spectrum is kept to fetch.

Choices the public facts leave open, made here: the reply forms below; the two
spectrum header lines (range, step and averages: their real content is not publicly
documented, so they say nothing a driver may rely on); the closing empty
line after the values; ``*fetch:XYZ`` as three plain numbers; an automatic
integration time of ``AUTO_REFERENCE_MS`` x ``AUTO_REFERENCE_PEAK`` / peak
value, within ``MIN_INTEGRATION_MS`` and the ceiling, when the light source
does not choose one; ``*para:tint?`` answering the integration time of the last
measurement. Error codes: 1 unknown command, 3 parameter out of range, 4
refused (also the ``nak`` fault), 5 no data (fetch before a measurement or
without function 6), 6 format not emulated, 7 busy; 120 overexposure is the
instrument's own. The identity says EMULATED.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from drivers.cie1931_cmfs import START_NM, XYZ_BAR
from drivers.faults import FaultPlan
from drivers.pty_server import PtyServer, Reply, byte_time_s, paced
from drivers.specbos import ACK, BAUDRATES, BEL, CR, ENQ, NAK, OVEREXPOSED, wavelength_grid

MODEL = "JETI_SB1211"
SERIAL_NUMBER = "EMULATED-0001"
FIRMWARE = "spectral-rig specbos emulator 1.0 (EMULATED)"
COMMANDS = ("idn", "vers", "para:serno", "para:spnum", "para:wavbeg", "para:wavend",
            "para:tint", "contr:mhead", "stat:err", "stat:txterr", "rst", "conf:default",
            "conf:func", "conf:form", "conf:wran", "conf:aver", "conf:adap", "para:expo",
            "conf:expo", "conf:maxtin", "conf:tint", "init", "fetch:sprad", "fetch:xyz")
FAULTS = ("no-reply", "bad-bcc", "truncated", "extra-bytes", "error", "nak", "disconnect")
RANGE_NM = (350, 1000)
"""The emulated instrument's wavelength range, as ``*para:wavbeg?``/``*para:wavend?`` say."""
MEASURE_OVERHEAD_S = 0.5
"""Shutter, dark reference and readout around the integrations of one measurement."""
MIN_INTEGRATION_MS, MAX_TINT_MS = 1.0, 60000.0
AUTO_REFERENCE_MS, AUTO_REFERENCE_PEAK = 10.0, 0.01
"""Own automatic rule: 10 ms for a peak of 0.01 W/(m^2 nm), inversely with the peak."""
DEFAULT_MAX_INTEGRATION_MS = 1000.0
AUTO, FIXED = 1, 2
RADIOMETRIC, ASCII = 6, 4
UNKNOWN, OUT_OF_RANGE, REFUSED, NO_DATA, FORMAT, BUSY = 1, 3, 4, 5, 6, 7
ERROR_TEXTS = {0: "no error", UNKNOWN: "unknown command", OUT_OF_RANGE: "parameter out of range",
               REFUSED: "command refused", NO_DATA: "no data", FORMAT: "format not emulated",
               BUSY: "busy: measuring", OVEREXPOSED: "overexposure"}
SETTINGS = ("conf:default", "rst", "conf:func", "conf:form", "conf:wran", "conf:aver",
            "conf:adap", "para:expo", "conf:expo", "conf:maxtin", "conf:tint")


class EmulatedMeasurement(NamedTuple):
    """What the emulated instrument measured: values (n,), and how."""

    values: np.ndarray
    integration_ms: float | None = None
    """The integration time chosen in automatic mode; None: the emulator's own rule."""
    saturated: bool = False


@dataclass(frozen=True)
class Exposure:
    """How the instrument integrates: ``integration_ms`` fixed, or None (automatic, up
    to ``max_integration_ms``)."""

    integration_ms: float | None
    max_integration_ms: float


@dataclass(frozen=True)
class Measured:
    """One measurement the emulator made: its light, integration time and timing."""

    values: np.ndarray
    integration_ms: float
    saturated: bool
    averages: int
    automatic: bool
    busy_s: float


def command_name(request: bytes) -> str:
    """``b'*conf:wran 380 780 1\\r'`` -> ``'conf:wran'``."""
    text = request.decode("latin-1").strip().lstrip("*")
    return (text.split(" ", 1)[0] if text else "").rstrip("?").lower()


def cie1931_tristimulus() -> Callable[[np.ndarray, np.ndarray], tuple[float, ...]]:
    """XYZ of a spectral irradiance: 683 lm/W * sum(E * [x, y, z]bar) * step (Y in lx).

    Returns the function; the CMF table is the data module :mod:`drivers.cie1931_cmfs`
    (colour-science's numbers without its import).
    """
    table = np.array(XYZ_BAR)
    wavelengths = START_NM + np.arange(table.shape[0], dtype=np.float64)

    def tristimulus(wavelength_nm: np.ndarray, values: np.ndarray) -> tuple[float, ...]:
        bars = np.stack([np.interp(wavelength_nm, wavelengths, table[:, i], 0, 0)
                         for i in range(3)])
        step = float(wavelength_nm[1] - wavelength_nm[0]) if wavelength_nm.size > 1 else 1.0
        return tuple(float(v) for v in 683.0 * (bars @ values) * step)

    return tristimulus


def automatic_integration_ms(values: np.ndarray, ceiling_ms: float) -> float:
    """The emulator's own automatic integration time for ``values``, within limits.

    >>> automatic_integration_ms(np.array([0.0, 0.01]), 1000.0)
    10.0
    >>> automatic_integration_ms(np.array([1e-6]), 1000.0)  # dim light: the ceiling
    1000.0
    """
    peak = float(np.max(values)) if values.size else 0.0
    wanted = AUTO_REFERENCE_MS * AUTO_REFERENCE_PEAK / peak if peak > 0 else ceiling_ms
    return float(min(max(wanted, MIN_INTEGRATION_MS), ceiling_ms))


def split_command(buffer: bytearray) -> bytes | None:
    """One request through its CR, with an LF that follows at once (CR LF: refused)."""
    end = buffer.find(CR)
    if end < 0:
        return None
    end += 2 if buffer[end + 1: end + 2] == b"\n" else 1
    request = bytes(buffer[:end])
    del buffer[:end]
    return request


class SpecbosEmulator:
    """Answers specbos requests; the measured light is ``spectrum(wavelength_nm)``.

    ``fast=True`` measures and answers at once (the virtual lab's fast mode);
    ``baudrate`` is the instrument's line speed; ``model`` its ``*idn?`` answer
    (``SB05...`` for a 1201). ``measured`` lists the measurements made,
    ``busy_refused`` the requests that came while one was running.
    """

    def __init__(self, spectrum: Callable[..., np.ndarray | EmulatedMeasurement],
                 faults: FaultPlan | None = None,
                 tristimulus: Callable[[np.ndarray, np.ndarray], tuple[float, ...]] | None
                 = None, *, fast: bool = False, baudrate: int = BAUDRATES[0],
                 model: str = MODEL) -> None:
        self.spectrum = spectrum
        self._tells_exposure = "exposure" in inspect.signature(spectrum).parameters
        self._tristimulus = tristimulus
        self.faults = faults or FaultPlan()
        self.fast, self.baudrate, self.model = fast, baudrate, model
        self._byte_s = byte_time_s(baudrate, 10)
        self.received: list[bytes] = []
        self.measured: list[Measured] = []
        self.busy_refused: list[bytes] = []
        self._busy_until = 0.0
        self._defaults()

    @property
    def tristimulus(self) -> Callable[[np.ndarray, np.ndarray], tuple[float, ...]]:
        if self._tristimulus is None:
            self._tristimulus = cie1931_tristimulus()
        return self._tristimulus

    @staticmethod
    def parse_faults(spec: str | None) -> FaultPlan:
        return FaultPlan.parse(spec, FAULTS, COMMANDS)

    def _defaults(self) -> None:
        """Power-on, ``*rst`` and ``*conf:default`` state."""
        self.wran = (380, 780, 1)
        self.averages, self.expo = 1, AUTO
        self.integration_ms, self.max_integration_ms = 10.0, DEFAULT_MAX_INTEGRATION_MS
        self.func = self.form = 0  # none selected
        self.error_code = self.last_error = 0
        self.last: Measured | None = None

    def split_request(self, buffer: bytearray) -> bytes | None:
        return split_command(buffer)

    # --- requests --------------------------------------------------------
    def handle(self, request: bytes) -> Reply:
        self.received.append(request)
        name = command_name(request)
        fault = self.faults.on_command(name)
        kind = fault.kind if fault else None
        if kind == "disconnect":
            return Reply(disconnect=True)
        if not self.fast and time.monotonic() < self._busy_until:
            self.busy_refused.append(request)
            return self._send([(0.0, self._nak(BUSY))])
        if kind in ("error", "nak"):
            return self._send([(0.0, self._nak(fault.value if fault.value is not None
                                              else REFUSED))])
        if request.endswith(b"\r\n") or request.startswith(b"\n"):
            parts = [(0.0, self._nak(UNKNOWN))]
        else:
            parts = self._answer(name, request.decode("latin-1").strip().split()[1:])
        if kind == "no-reply":
            return Reply()
        if kind == "bad-bcc":
            parts = [(delay, _corrupt(data)) for delay, data in parts]
        elif kind == "truncated":
            parts = [(delay, data[: max(1, len(data) // 2)]) for delay, data in parts[:1]]
        elif kind == "extra-bytes":
            parts = [(delay, ENQ + data[: len(data) // 2] + ENQ + data[len(data) // 2:])
                     for delay, data in parts]
        return self._send(parts)

    def _send(self, parts: list[tuple[float, bytes]]) -> Reply:
        """Each part after its delay; in timed mode at the pace of the line."""
        if self.fast:
            return Reply(tuple(parts))
        chunks: list[tuple[float, bytes]] = []
        for delay, data in parts:
            chunks.extend(paced(data, self._byte_s, start_s=delay))
        return Reply(tuple(chunks))

    def _nak(self, code: int) -> bytes:
        self.error_code = self.last_error = code
        return NAK

    def _line(self, text: str) -> list[tuple[float, bytes]]:
        return [(0.0, text.encode("latin-1") + CR)]

    def _answer(self, name: str, args: list[str]) -> list[tuple[float, bytes]]:
        if name in SETTINGS:
            return [(0.0, self._setting(name, args))]
        queries = {
            "idn": self.model, "vers": FIRMWARE,
            "para:serno": f"serial number: {SERIAL_NUMBER}",
            "para:spnum": "spectrometer number: 1",
            "para:wavbeg": f"Predefined start wave: {RANGE_NM[0]}",
            "para:wavend": f"Predefined end wave: {RANGE_NM[1]}",
            "contr:mhead": "measuring head: irradiance (cosine diffuser)",
            "stat:txterr": ERROR_TEXTS.get(self.last_error, "error"),
        }
        if name in queries:
            return self._line(queries[name])
        if name == "stat:err":
            code, self.error_code = self.error_code, 0
            return self._line(f"Error Code: {code}")
        if name == "para:tint":
            if self.last is None:
                return [(0.0, self._nak(NO_DATA))]
            return self._line(f"{self.last.integration_ms:.6g}")
        if name == "init":
            return self._measure()
        if name == "fetch:xyz":
            if self.last is None:
                return [(0.0, self._nak(NO_DATA))]
            X, Y, Z = self.tristimulus(wavelength_grid(*self.wran), self.last.values)
            return [(0.0, f"{X:.6g}\r{Y:.6g}\r{Z:.6g}\r".encode("latin-1"))]
        if name == "fetch:sprad":
            return self._spectrum(args)
        return [(0.0, self._nak(UNKNOWN))]

    def _measure(self) -> list[tuple[float, bytes]]:
        grid = wavelength_grid(*self.wran)
        automatic = self.expo == AUTO
        exposure = Exposure(None if automatic else self.integration_ms, self.max_integration_ms)
        light = (self.spectrum(grid, exposure=exposure) if self._tells_exposure
                 else self.spectrum(grid))
        if not isinstance(light, EmulatedMeasurement):
            light = EmulatedMeasurement(np.asarray(light, dtype=float))
        if automatic:
            chosen = light.integration_ms
            if chosen is None:
                chosen = automatic_integration_ms(light.values, self.max_integration_ms)
            tint = float(min(max(chosen, MIN_INTEGRATION_MS), self.max_integration_ms))
        else:
            tint = self.integration_ms
        adaptation_ms = tint if automatic else 0.0
        busy_s = 0.0 if self.fast else \
            MEASURE_OVERHEAD_S + (adaptation_ms + 2 * tint * self.averages) / 1000
        measured = Measured(np.asarray(light.values, dtype=float), tint, bool(light.saturated),
                            self.averages, automatic, busy_s)
        self.measured.append(measured)
        self._busy_until = time.monotonic() + busy_s
        if measured.saturated:
            self.last = None  # refused: nothing to fetch
            return [(0.0, ACK), (busy_s, self._nak(OVEREXPOSED))]
        self.last = measured
        return [(0.0, ACK), (busy_s, BEL)]

    def _spectrum(self, args: list[str]) -> list[tuple[float, bytes]]:
        if self.last is None or self.func != RADIOMETRIC:
            return [(0.0, self._nak(NO_DATA))]
        try:
            form = int(args[0]) if args else self.form
        except ValueError:
            return [(0.0, self._nak(OUT_OF_RANGE))]
        if form != ASCII:
            return [(0.0, self._nak(FORMAT))]
        start, end, step = self.wran
        header = (f"Spectral radiometric data W/(m^2 nm), EMULATED {self.model}\r"
                  f"{start} {end} {step} nm, aver {self.last.averages}\r")
        values = "".join(f"{v:.6e}\r" for v in self.last.values)
        return [(0.0, (header + values + "\r").encode("latin-1"))]

    def _setting(self, name: str, args: list[str]) -> bytes:
        try:
            numbers = [float(arg) for arg in args]
        except ValueError:
            return self._nak(OUT_OF_RANGE)
        if name in ("conf:default", "rst"):
            self._defaults()
            return ACK
        if name == "conf:wran":
            if len(numbers) != 3 or not all(n.is_integer() for n in numbers):
                return self._nak(OUT_OF_RANGE)
            start, end, step = (int(n) for n in numbers)
            if not (RANGE_NM[0] <= start < end <= RANGE_NM[1] and step >= 1
                    and (end - start) % step == 0):
                return self._nak(OUT_OF_RANGE)
            self.wran = (start, end, step)
            return ACK
        if len(numbers) != 1:
            return self._nak(OUT_OF_RANGE)
        value = numbers[0]
        whole = value.is_integer()
        if name in ("conf:func", "conf:form") and whole and value >= 0:
            setattr(self, name.split(":")[1], int(value))
        elif name == "conf:aver" and whole and 1 <= value <= 1000:
            self.averages = int(value)
        elif name == "conf:adap" and value in (0, 1):
            pass
        elif name in ("para:expo", "conf:expo") and value in (AUTO, FIXED):
            self.expo = int(value)
        elif name == "conf:maxtin" and MIN_INTEGRATION_MS <= value <= MAX_TINT_MS:
            self.max_integration_ms = value
        elif name == "conf:tint" and MIN_INTEGRATION_MS <= value <= MAX_TINT_MS:
            if self.expo == AUTO:
                return self._nak(REFUSED)  # leave automatic mode first: *conf:expo 2
            self.integration_ms = value
        else:
            return self._nak(OUT_OF_RANGE)
        return ACK

    def serve(self) -> PtyServer:
        """Start serving on a new pty; the driver opens the returned server's ``port``.

        The CMF table of ``*fetch:XYZ`` is formed first, so no reply waits for it.
        """
        _ = self.tristimulus
        return PtyServer(self, baudrate=self.baudrate)


def _corrupt(data: bytes) -> bytes:
    """Make a reply unparsable: a digit in the middle becomes '#', a status byte '?'."""
    if len(data) == 1:
        return b"?"
    middle = len(data) // 2
    digits = [i for i, byte in enumerate(data) if chr(byte).isdigit()]
    spot = min(digits, key=lambda i: abs(i - middle)) if digits else middle
    return data[:spot] + b"#" + data[spot + 1:]
