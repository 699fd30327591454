"""A Modbus dimmer emulator: a pymodbus server on loopback TCP, or RTU on a pty, serving
one dimmer or several on one line (an RS-485 bus, or a TCP gateway), one unit id each.

Registers as in :class:`drivers.dimmer.RegisterMap` (channels, fade time,
PWM cycle = max level, reset register: write 1 to reset; address/baud/parity
at 1000-1002), each unit its own. Level changes go to the unit's ``on_levels``
callback. ``DimmerEmulator(on_levels, ...)`` is one dimmer;
``DimmerEmulator.bus({1: DimmerUnit(...), 2: DimmerUnit(...)})`` several, each with its
own register map, maximum level, callback and identity. Faults (one plan for the line,
counting every request whatever its unit) are
applied through pymodbus's ``trace_pdu`` / ``trace_packet`` hooks: ``error``
answers Modbus exception VALUE (default 4, device failure), ``nak`` exception
7, ``reset`` puts the channels back to their power-on levels before the
request is served. Each unit answers Read Device Identification (function 43 /
MEI 14, fault-plan name ``identify``) with its own objects
(:func:`drivers.dimmer_units.device_identification`: VENDOR, a product code and name
that say its channel count and EMULATED, REVISION, and ``unit N``); ``error`` and ``nak`` on
``identify`` answer its exception as a dimmer without function 43 would.

As strict as a standard Modbus device (docs/protocols.md section 3):

- it supports functions 3, 6, 16 and 43 only; any other gets exception 1
  (illegal function) and changes nothing;
- a channel level above the maximum (the PWM cycle register) gets exception 3
  (illegal data value) and changes nothing;
- a read of 0 or more than 125 registers (a write of more than 123) gets
  exception 3, answered for that function;
- over RTU it answers only its own unit ids: another id gets no reply, the
  broadcast id 0 is served (by every unit) without a reply; and it hears only its line
  speed (``serve_rtu(baudrate=...)``): a client at another speed gets nothing. Over
  TCP a unit id it does not serve gets exception 11 (gateway target failed to
  respond), as a Modbus TCP gateway answers for a device that is not there.
"""

from __future__ import annotations

import asyncio
import logging
import struct
import threading
from collections.abc import Callable, Mapping

from pymodbus.constants import ExcCodes
from pymodbus.framer.rtu import FramerRTU
from pymodbus.pdu import ExceptionResponse, ModbusPDU
from pymodbus.pdu.mei_message import ReadDeviceInformationResponse
from pymodbus.server import ModbusSerialServer, ModbusTcpServer

from drivers.dimmer import DEFAULT_BAUDRATE, DEFAULT_MAP, DEFAULT_MAX_LEVEL, RegisterMap
from drivers.dimmer_units import (
    REGISTER_COUNT,
    VENDOR,
    DimmerUnit,
    EmulatedUnit,
    device_identification,
    identity_of,
    product_code,
    product_name,
)
from drivers.errors import ConfigError, ConnectionLost
from drivers.faults import Fault, FaultPlan
from drivers.pty_server import PtyBridge

log = logging.getLogger("drivers.dimmer_emulator")
COMMAND_NAMES = {3: "read", 6: "write1", 16: "write", 43: "identify"}
SUPPORTED = tuple(COMMAND_NAMES)
"""The functions the dimmer has; any other is an illegal function (exception 1)."""
STANDARD_FUNCTIONS = (1, 2, 3, 4, 5, 6, 7, 8, 11, 12, 15, 16, 17, 20, 21, 22, 23, 24, 43)
"""Function codes pymodbus can frame over RTU (Modbus Application Protocol V1.1b3)."""
REPORT_SERVER_ID = 17
MAX_READ, MAX_WRITE = 125, 123
"""Register counts per request, Modbus Application Protocol V1.1b3, functions 3 and 16."""
COMMANDS = tuple(COMMAND_NAMES.values())
FAULTS = ("no-reply", "bad-bcc", "truncated", "extra-bytes", "error", "nak", "disconnect",
          "reset")
IDENTIFY = 43
PRODUCT_CODE = product_code(DEFAULT_MAP, DEFAULT_MAX_LEVEL)
"""``RGBY-4x1000-EMU``: the default dimmer's product code."""
PRODUCT_NAME = product_name(DEFAULT_MAP)
"""``Modbus 4-channel LED dimmer EMULATED (drivers.dimmer_emulator)``."""
IDENTITY = identity_of(DEFAULT_MAP)
"""What Dimmer names a default (4-channel) emulated dimmer, from its answer to
function 43; :func:`drivers.dimmer_units.identity_of` for another map."""
__all__ = ["IDENTITY", "PRODUCT_CODE", "PRODUCT_NAME", "REGISTER_COUNT", "VENDOR",
           "DimmerEmulator", "DimmerUnit", "device_identification", "identity_of"]


def exception_code(fault: Fault) -> ExcCodes:
    """The Modbus exception an ``error`` (VALUE, default 4) or ``nak`` (7) fault answers."""
    if fault.kind == "nak":
        return ExcCodes.NEGATIVE_ACKNOWLEDGE
    return ExcCodes(fault.value or ExcCodes.DEVICE_FAILURE)


def _function_and_count(request: bytes, rtu: bool) -> tuple[int | None, int | None]:
    """The function code and register count of a raw request (RTU or TCP framing).

    >>> _function_and_count(bytes.fromhex("01 03 00 00 00 7e 45 ea"), rtu=True)
    (3, 126)
    """
    start = 1 if rtu else 7
    if len(request) < start + 1:
        return None, None
    function = request[start]
    count = int.from_bytes(request[start + 3: start + 5], "big") \
        if len(request) >= start + 5 else None
    return function, count


class DimmerEmulator:
    """Dimmers on one emulated Modbus line: one (the arguments here) or several
    (:meth:`bus`). ``on_levels(levels)`` hears every level change of its unit, in the
    map's channel order (``(r, g, b, y)`` for the default map).

    ``requests``: the fault-plan name of every request on the line; ``traffic``:
    ``("request" | "reply", unit id, name)`` in the order they crossed the line;
    ``units``: the served units by id (``units[3].levels``, ``units[3].requests``).
    """

    def __init__(self, on_levels: Callable[[tuple[int, ...]], None] | None = None,
                 faults: FaultPlan | None = None, register_map: RegisterMap = DEFAULT_MAP,
                 max_level: int = DEFAULT_MAX_LEVEL, device_id: int = 1,
                 power_on_levels: tuple[int, ...] | None = None, *,
                 units: Mapping[int, DimmerUnit] | None = None) -> None:
        if units is None:
            units = {device_id: DimmerUnit(on_levels, register_map, max_level,
                                           power_on_levels)}
        elif on_levels is not None or power_on_levels is not None or device_id != 1 or \
                register_map is not DEFAULT_MAP or max_level != DEFAULT_MAX_LEVEL:
            raise ConfigError("dimmer emulator: with units=..., give each unit's settings "
                              "in its DimmerUnit")
        if not units:
            raise ConfigError("dimmer emulator: units: give at least one unit")
        self.units = {unit_id: EmulatedUnit(unit_id, unit, self._action)
                      for unit_id, unit in sorted(units.items())}
        self.faults = faults or FaultPlan()
        first = next(iter(self.units.values()))
        self.map, self.device_id, self.power_on = first.map, first.device_id, first.power_on
        self.on_levels = first.on_levels
        self._pending: Fault | None = None
        self._identify_fault: Fault | None = None
        self._identify_request: ModbusPDU | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server = None
        self._bridge: PtyBridge | None = None
        self.requests: list[str] = []
        self.traffic: list[tuple[str, int, str]] = []

    @classmethod
    def bus(cls, units: Mapping[int, DimmerUnit],
            faults: FaultPlan | None = None) -> DimmerEmulator:
        """Several dimmers on one line, by unit id (1..247):
        ``DimmerEmulator.bus({1: DimmerUnit(on_l1), 2: DimmerUnit(on_w, RegisterMap(
        channels=(0,)), max_level=255)})``."""
        return cls(faults=faults, units=units)

    @staticmethod
    def parse_faults(spec: str | None) -> FaultPlan:
        return FaultPlan.parse(spec, FAULTS, COMMANDS)

    @property
    def levels(self) -> tuple[int, ...]:
        """The first (or only) unit's levels; ``units[id].levels`` for another."""
        return next(iter(self.units.values())).levels

    def unit_levels(self, device_id: int) -> tuple[int, ...]:
        return self.units[device_id].levels

    @property
    def _devices(self) -> list:
        return [unit.device for unit in self.units.values()]

    async def _action(self, unit: EmulatedUnit, function_code, address, count, registers,
                      set_values):
        """pymodbus calls this on every register access of ``unit``: reset, errors,
        level reports."""
        fault, self._pending = self._pending, None
        if function_code not in SUPPORTED:
            return ExcCodes.ILLEGAL_FUNCTION  # a coil or input access: nothing changes
        if fault and fault.kind == "reset":
            unit.reset(registers)
        if fault and fault.kind in ("error", "nak"):
            return exception_code(fault)
        if set_values and self._above_maximum(unit, registers, address, set_values):
            return ExcCodes.ILLEGAL_VALUE
        if set_values:
            written = dict(zip(range(address, address + count), set_values, strict=False))
            if written.get(unit.map.reset) == 1:
                unit.reset(registers)
                written.pop(unit.map.reset)
                set_values[unit.map.reset - address] = 0
            if any(r in written for r in unit.map.channels):
                new = tuple(written.get(r, registers[r]) for r in unit.map.channels)
                unit.on_levels(new)
        return None

    @staticmethod
    def _above_maximum(unit: EmulatedUnit, registers: list[int], address: int,
                       values: list[int]) -> bool:
        """Whether a write puts a channel above the maximum level (the PWM cycle)."""
        maximum = registers[unit.map.pwm_cycle]
        if unit.map.pwm_cycle in range(address, address + len(values)):
            maximum = values[unit.map.pwm_cycle - address]
        written = dict(zip(range(address, address + len(values)), values, strict=True))
        over = {r: v for r, v in written.items() if r in unit.map.channels and v > maximum}
        if over:
            log.info("dimmer emulator: unit %d: levels %s above the maximum %d: exception 3",
                     unit.device_id, over, maximum)
        return bool(over)

    def _refusal(self, pdu: ModbusPDU) -> ModbusPDU | None:
        """The exception a standard device answers instead of ``pdu``, if any."""
        function = self._request_function
        if function is not None and function not in SUPPORTED:
            return ExceptionResponse(function, ExcCodes.ILLEGAL_FUNCTION, device_id=pdu.dev_id,
                                     transaction=pdu.transaction_id)
        if isinstance(pdu, ExceptionResponse) and pdu.function_code == 0x80:
            # pymodbus could not decode the request (e.g. a read of 126 registers): answer
            # for the function it named, as the standard says
            function, count = _function_and_count(self._last_request, self._rtu)
            if function in SUPPORTED:
                log.info("dimmer emulator: function %d for %s registers: exception 3",
                         function, count)
                return ExceptionResponse(function, ExcCodes.ILLEGAL_VALUE,
                                         device_id=pdu.dev_id, transaction=pdu.transaction_id)
            if function is not None:
                return ExceptionResponse(function, ExcCodes.ILLEGAL_FUNCTION,
                                         device_id=pdu.dev_id, transaction=pdu.transaction_id)
        return None

    def _trace_pdu(self, sending: bool, pdu: ModbusPDU) -> ModbusPDU:
        if sending:
            return self._reply(pdu)
        self._request_function = self._masked_function or pdu.function_code
        self._request_unit = pdu.dev_id
        self._masked_function = None
        name = COMMAND_NAMES.get(self._request_function, str(self._request_function))
        fault = self.faults.on_command(name)
        self.requests.append(name)
        self.traffic.append(("request", pdu.dev_id, name))
        unit = self.units.get(pdu.dev_id)
        if unit is not None:
            unit.requests.append(name)
        self._identify_request = pdu if pdu.function_code == IDENTIFY else None
        self._pending = fault
        if pdu.function_code == IDENTIFY and fault and fault.kind in ("error", "nak", "reset"):
            self._pending = None  # no register access follows to apply it: do it here
            if fault.kind == "reset" and unit is not None:
                unit.reset(unit.registers)
            elif fault.kind != "reset":
                self._identify_fault = fault
        if fault and fault.kind == "disconnect":
            self._pending = None
            self._loop.call_soon(self._disconnect)  # type: ignore[union-attr]
        elif fault and fault.kind in ("no-reply", "bad-bcc", "truncated", "extra-bytes"):
            self._packet_fault = fault
            self._pending = None
        return pdu

    def _reply(self, pdu: ModbusPDU) -> ModbusPDU:
        """The reply to send for ``pdu`` (pymodbus's): a refusal, an identify fault, or the
        addressed unit's own identification."""
        absent = self._request_unit not in (*self.units, 0, None)
        if absent and self._rtu:
            self._silent = True  # another unit's request: an RTU device says nothing
        if not self._silent:
            self.traffic.append(("reply", pdu.dev_id, COMMAND_NAMES.get(
                pdu.function_code & 0x7F, str(pdu.function_code & 0x7F))))
        refusal = self._refusal(pdu)
        self._request_function = self._request_unit = None
        request, self._identify_request = self._identify_request, None
        if refusal is not None:
            return refusal
        if absent:  # over TCP, as a gateway whose target is not there (function 43 too)
            return ExceptionResponse(pdu.function_code & 0x7F, ExcCodes.GATEWAY_NO_RESPONSE,
                                     device_id=pdu.dev_id, transaction=pdu.transaction_id)
        fault, self._identify_fault = self._identify_fault, None
        if fault is not None and pdu.function_code == IDENTIFY:
            return ExceptionResponse(IDENTIFY, exception_code(fault), device_id=pdu.dev_id,
                                     transaction=pdu.transaction_id)
        unit = self.units.get(pdu.dev_id)
        if isinstance(pdu, ReadDeviceInformationResponse) and request is not None and \
                unit is not None:
            pdu.information = unit.information(request.read_code, request.object_id)
        return pdu

    _packet_fault: Fault | None = None
    _request_function: int | None = None
    _request_unit: int | None = None
    _masked_function: int | None = None
    _silent = False
    _last_request = b""
    _rtu = False

    def _unframeable(self, packet: bytes) -> bytes:
        """An RTU request for a function code pymodbus cannot frame (it finds an RTU
        frame's end by its function): stands in a Report Server ID request for it, so
        that it is answered exception 1 for its own code, as a standard device does."""
        if (self._rtu and len(packet) >= 4 and packet[0] in self.units
                and packet[1] not in STANDARD_FUNCTIONS and packet[1] < 0x80
                and struct.pack(">H", FramerRTU.compute_CRC(packet[:-2])) == packet[-2:]):
            self._masked_function = packet[1]
            body = bytes([packet[0], REPORT_SERVER_ID])
            return body + struct.pack(">H", FramerRTU.compute_CRC(body))
        return packet

    def _trace_packet(self, sending: bool, packet: bytes) -> bytes:
        if not sending:
            self._last_request = packet
            return self._unframeable(packet)
        if self._silent:
            self._silent = False
            return b""
        if self._packet_fault is None:
            return packet
        kind, self._packet_fault = self._packet_fault.kind, None
        if kind == "no-reply":
            return b""
        if kind == "bad-bcc":
            return packet[:-1] + bytes([packet[-1] ^ 0xFF])
        if kind == "truncated":
            return packet[: len(packet) // 2]
        return packet + b"\x00\xff\x55"

    def _disconnect(self) -> None:
        if self._bridge is not None:
            self._bridge.disconnect()
        if self._server is not None:
            self._server.close()

    # --- serving ---------------------------------------------------------
    def _run(self, make_server: Callable[[], object], ready: threading.Event) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        asyncio.set_event_loop(loop)

        async def start() -> None:
            self._server = make_server()
            await self._server.serve_forever(background=True)
        try:
            try:
                loop.run_until_complete(start())
            except (OSError, RuntimeError) as error:  # pymodbus: "Could not start listen"
                self._start_error = error
                return
            finally:
                ready.set()
            loop.run_forever()
        finally:
            loop.close()

    _start_error: Exception | None = None

    def _start(self, make_server: Callable[[], object], where: str) -> None:
        ready = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(make_server, ready),
                                        name="dimmer emulator", daemon=True)
        self._thread.start()
        if not ready.wait(5):
            raise ConnectionLost(f"dimmer emulator: the Modbus server on {where} did not start "
                                 "within 5 s")
        if self._start_error is not None:
            why = getattr(self._start_error, "strerror", None) or self._start_error
            self._thread.join(timeout=2)
            if self._bridge is not None:
                self._bridge.stop()
            self._loop = self._server = None
            raise ConnectionLost(f"dimmer emulator: cannot serve on {where} ({why}); is the "
                                 "port in use by another program? choose another with --port")

    def serve_tcp(self, host: str = "127.0.0.1", port: int = 0) -> str:
        """Serve Modbus TCP; return ``HOST:PORT`` (port 0 picks a free one)."""
        if not 0 <= port <= 65535:
            raise ConfigError(f"dimmer emulator: port={port}: allowed 0..65535 (0: a free one)")
        self._start(lambda: ModbusTcpServer(self._devices, address=(host, port),
                                            identity=device_identification(),
                                            trace_pdu=self._trace_pdu,
                                            trace_packet=self._trace_packet), f"{host}:{port}")
        bound = self._server.transport.sockets[0].getsockname()  # type: ignore[union-attr]
        return f"{bound[0]}:{bound[1]}"

    def serve_rtu(self, baudrate: int = DEFAULT_BAUDRATE) -> str:
        """Serve Modbus RTU on one end of a pty pair; return the other end's path.

        The dimmer hears ``baudrate`` only. A pty carries no parity (Linux keeps it 8N1
        whatever is asked), so the client may open it 8E1, 8O1 or 8N2 alike; the server
        side opens it 8N1 (asking a pty for parity again at an unchanged speed fails).
        """
        self._rtu = True
        self._bridge = PtyBridge(baudrate=baudrate)
        self._start(lambda: ModbusSerialServer(self._devices, port=self._bridge.port_b,
                                               baudrate=baudrate, parity="N", stopbits=1,
                                               ignore_missing_devices=True,
                                               broadcast_enable=True,
                                               identity=device_identification(),
                                               trace_pdu=self._trace_pdu,
                                               trace_packet=self._trace_packet),
                    self._bridge.port_b)
        return self._bridge.port_a

    def stop(self) -> None:
        if self._loop is not None and self._server is not None:
            future = asyncio.run_coroutine_threadsafe(self._server.shutdown(), self._loop)
            try:
                future.result(timeout=2)
            except (TimeoutError, RuntimeError, OSError) as error:
                log.debug("dimmer emulator: shutdown: %s", error)
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(timeout=2)
        if self._bridge is not None:
            self._bridge.stop()

    def __enter__(self) -> DimmerEmulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
