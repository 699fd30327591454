"""The dimmers one emulated Modbus line serves: each unit's registers, levels and identity.

:class:`DimmerUnit` is what a caller says of one dimmer on the bus (its callback, register
map, maximum level, power-on levels); :class:`EmulatedUnit` is its state while served by
:class:`drivers.dimmer_emulator.DimmerEmulator`: a pymodbus ``SimDevice`` of its own, so
each unit id has its own registers, and its own answer to Read Device Identification.
"""

from __future__ import annotations

import logging
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from types import SimpleNamespace

from pymodbus import ModbusDeviceIdentification
from pymodbus.pdu.device import DeviceInformationFactory
from pymodbus.simulator import DataType, SimData, SimDevice

from drivers.dimmer import DEFAULT_MAP, DEFAULT_MAX_LEVEL, MAX_LEVEL, RegisterMap
from drivers.errors import ConfigError

log = logging.getLogger("drivers.dimmer_emulator")
REGISTER_COUNT = 1003
"""Holding registers 0..1002 (the default map's address, baud and parity at 1000-1002);
more when a map names a higher register."""
VENDOR, REVISION = "spectral-rig", "1.0"
UNIT_IDS = range(1, 248)
Levels = tuple[int, ...]


def product_code(register_map: RegisterMap, max_level: int) -> str:
    """``RGBY-4x1000-EMU`` for the default map: channel names, count, maximum level."""
    return f"{''.join(register_map.channel_names)}-{len(register_map.channels)}x{max_level}-EMU"


def product_name(register_map: RegisterMap) -> str:
    return (f"Modbus {len(register_map.channels)}-channel LED dimmer EMULATED "
            f"(drivers.dimmer_emulator)")


def identity_of(register_map: RegisterMap = DEFAULT_MAP) -> str:
    """What :class:`drivers.dimmer.Dimmer` names an emulated unit with this map (vendor
    and product name, from its answer to function 43)."""
    return f"{VENDOR} {product_name(register_map)}"


def device_identification(register_map: RegisterMap = DEFAULT_MAP,
                          max_level: int = DEFAULT_MAX_LEVEL,
                          device_id: int = 1) -> ModbusDeviceIdentification:
    """A unit's answer to Read Device Identification: vendor, product code and name (its
    channel count says it), revision, and its unit id as the user application name."""
    return ModbusDeviceIdentification(info_name={
        "VendorName": VENDOR, "ProductCode": product_code(register_map, max_level),
        "ProductName": product_name(register_map), "MajorMinorRevision": REVISION,
        "UserApplicationName": f"unit {device_id}"})


@dataclass(frozen=True)
class DimmerUnit:
    """One dimmer on an emulated bus: ``on_levels(levels)`` hears its level changes (in
    its map's channel order), ``power_on_levels`` (default all 0) are its levels at
    power-on and after a reset."""

    on_levels: Callable[[Levels], None] | None = None
    register_map: RegisterMap = DEFAULT_MAP
    max_level: int = DEFAULT_MAX_LEVEL
    power_on_levels: Levels | None = None


class EmulatedUnit:
    """The state of one served unit. ``action`` is called by pymodbus on every register
    access of this unit (``action(unit, function_code, address, count, registers,
    set_values)``, the emulator's rules)."""

    def __init__(self, device_id: int, unit: DimmerUnit,
                 action: Callable[..., Awaitable[object]]) -> None:
        if device_id not in UNIT_IDS:
            raise ConfigError(f"dimmer emulator: unit id {device_id!r}: allowed "
                              f"{UNIT_IDS.start}..{UNIT_IDS.stop - 1}")
        if not 1 <= unit.max_level <= MAX_LEVEL:
            raise ConfigError(f"dimmer emulator: unit {device_id}: max_level="
                              f"{unit.max_level}: allowed 1..{MAX_LEVEL}")
        self.device_id, self.map, self.max_level = device_id, unit.register_map, unit.max_level
        self.on_levels = unit.on_levels or (lambda levels: None)
        channels = self.map.channels
        power_on = tuple(unit.power_on_levels or (0,) * len(channels))
        if len(power_on) != len(channels):
            raise ConfigError(f"dimmer emulator: unit {device_id}: power_on_levels="
                              f"{power_on}: give one per channel ({len(channels)})")
        self.power_on = power_on
        size = max(REGISTER_COUNT, max(*channels, self.map.fade_ms, self.map.pwm_cycle,
                                       self.map.reset) + 1)
        values = [0] * size
        values[self.map.pwm_cycle] = unit.max_level
        for register, level in zip(channels, power_on, strict=True):
            values[register] = level
        self.identification = device_identification(self.map, unit.max_level, device_id)
        self._action = action
        self.device = SimDevice(device_id, simdata=[SimData(
            0, values=values, datatype=DataType.REGISTERS)], action=self.action)
        self.registers: list[int] | None = None
        """The served registers, once pymodbus has accessed them."""
        self.requests: list[str] = []

    async def action(self, function_code, start_address, address, count, registers,
                     set_values):
        self.registers = registers
        return await self._action(self, function_code, address, count, registers,
                                  set_values)

    @property
    def levels(self) -> Levels:
        if self.registers is None:
            return self.power_on
        return tuple(self.registers[r] for r in self.map.channels)

    def reset(self, registers: list[int] | None) -> None:
        """Channels back to power-on levels (``None``: no register served yet, already
        there)."""
        if registers is not None:
            for register, level in zip(self.map.channels, self.power_on, strict=True):
                registers[register] = level
        log.info("dimmer emulator: unit %d reset to power-on levels %s", self.device_id,
                 self.power_on)
        self.on_levels(self.power_on)

    def information(self, read_code: int, object_id: int) -> dict:
        """This unit's objects for a Read Device Identification request."""
        return DeviceInformationFactory.get(SimpleNamespace(Identity=self.identification),
                                            read_code, object_id)
