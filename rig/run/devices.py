"""Open a rig's drivers from its config: the one place that maps config onto drivers.

Ports come from the rig config, except ``virtual`` ones, which the virtual lab
supplies. Only the instruments a campaign reads are opened (a characterisation
run never lists the meter it did not use). ``record_dir`` wraps every serial
port in ``record://`` so the traffic lands in ``<record_dir>/<device>.jsonl``
(docs/cassettes.md); a Modbus TCP dimmer does not go through pyserial and
cannot be recorded. When opening fails, the devices already open are closed
quietly, so the error shown is the one that stopped the opening.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from pathlib import Path
from urllib.parse import quote

from drivers.cl200a import CL200A
from drivers.dimmer import DEFAULT_MAP, Dimmer, RegisterMap
from drivers.errors import ConfigError, DriverError
from drivers.specbos import Specbos
from rig.config.rigs import VIRTUAL_PORT, RigConfig
from rig.errors import InputError
from rig.io.output import prepare_output_dir
from sim.instruments.channels import CHANNELS

SPECTRAL_RANGE_NM = (380, 780, 1)
MAX_INTEGRATION_MS = 5000.0
"""The automatic-integration ceiling a run sets on the spectroradiometer: long enough for
the dimmest patterns (the virtual lab's model integrates up to 5 s too); the driver's
measurement window follows from it (3.6 s + 3 x 5 s + the timeout)."""
log = logging.getLogger(__name__)


@dataclass
class Devices:
    dimmer: Dimmer | None
    """The dimmer of a one-luminaire rig (None on a rig of several: :attr:`dimmers`)."""
    meter: CL200A | None
    spectrometer: Specbos | None
    dimmers: dict[str, Dimmer] = field(default_factory=dict)
    """Every luminaire's dimmer, by luminaire name (several may share one link)."""
    meters: dict[str, CL200A] = field(default_factory=dict)
    """Every colour meter, by its name in the rig."""
    heads: dict[str, tuple[tuple[int, str], ...]] = field(default_factory=dict)
    """Per meter, its heads (number, name); one unnamed head 0 where the rig names none."""
    links: list = field(default_factory=list)
    """The shared Modbus links the dimmers talk through (closed after them)."""

    def instrument(self, name: str):
        """The opened ``meter`` or ``spectrometer``."""
        device = getattr(self, name)
        if device is None:
            raise InputError(f"the {name} was not opened: the campaign does not read it")
        return device

    def identities(self) -> dict[str, str]:
        if self.dimmer is not None:
            found = {"dimmer": self.dimmer.identity}
        else:
            found = {f"dimmer {name}": d.identity for name, d in self.dimmers.items()}
        if len(self.meters) > 1:
            found.update({f"meter {name}": m.identity for name, m in self.meters.items()})
        elif self.meter is not None:
            found["meter"] = self.meter.identity
        if self.spectrometer is not None:
            found["spectrometer"] = self.spectrometer.identity
        return found

    def set_setting(self, setting) -> None:
        """Every luminaire at its levels (``setting``: (name, levels) pairs), each verified
        by reading it back."""
        for name, levels in setting:
            self.dimmers[name].set_levels(*levels)

    def read_heads(self) -> list[tuple[str, object]]:
        """(head name, reading) of every head of every meter: one trigger per meter on all
        its heads, then one read per head."""
        out = []
        for name, meter in self.meters.items():
            heads = self.heads[name]
            if len(heads) == 1 and heads[0][0] == 0:
                out.append((heads[0][1], meter.measure()))
                continue
            readings = meter.measure_heads()
            out += [(head_name, readings[number]) for number, head_name in heads]
        return out

    def close(self, strict: bool = True) -> None:
        """Close every device. ``strict=False`` (after a run that did not complete) logs a
        device's complaint at close, e.g. a replay's unused exchanges, instead of raising."""
        first_error = None
        meters = list(self.meters.values()) or [self.meter]
        dimmers = list(self.dimmers.values()) if self.dimmer is None else [self.dimmer]
        for device in (self.spectrometer, *meters, *dimmers, *self.links):
            if device is None:
                continue
            try:
                device.close()
            except DriverError as error:
                log.warning("closing %s: %s", getattr(device, "name", device), error)
                first_error = first_error or error
        if strict and first_error is not None:
            raise first_error


def _port(rig: RigConfig, device: str, configured: str, ports: dict[str, str]) -> str:
    if configured != VIRTUAL_PORT:
        return configured
    if device not in ports:
        raise InputError(f"{rig.source}: key '{device}.port' is 'virtual' but no virtual lab "
                         "serves it; run with the virtual lab (a built-in virtual rig)")
    return ports[device]


def record_url(url: str, cassette) -> str:
    """``url`` wrapped to record into the cassette file ``cassette`` (docs/cassettes.md)."""
    return f"record://{url}?cassette={quote(str(cassette))}"


def recorded(url: str, record_dir: Path | None, device: str) -> str:
    if record_dir is None:
        return url
    prepare_output_dir(record_dir, "--record")
    return record_url(url, record_dir / f"{device}.jsonl")


def close_quietly(devices) -> None:
    """Close ``devices`` after a failure, logging what closing says: the failure that
    brought us here is the error to show, not a complaint at close (e.g. a replay's
    unused exchanges after another cassette turned out corrupt)."""
    for device in devices:
        try:
            device.close()
        except Exception as error:  # noqa: BLE001 - any complaint at close is secondary
            log.warning("closing %s after a failure: %s", getattr(device, "name", device),
                        error)


def open_devices(rig: RigConfig, ports: dict[str, str] | None = None,
                 record_dir: Path | None = None,
                 instruments: tuple[str, ...] | None = None,
                 identities: dict[str, str] | None = None) -> Devices:
    """Open and connect the dimmer and the ``instruments`` of ``rig`` (default: every one
    it has); on failure, close what was opened and raise the failure.

    ``identities``: what the virtual lab declares of the devices it serves on ``virtual``
    ports, for a device whose protocol cannot name itself (the CL-200A's has no query).
    """
    ports = ports or {}
    declared = identities or {}
    wanted = rig.instruments() if instruments is None else instruments
    if rig.many:
        from rig.run.lights import open_many

        return open_many(rig, ports, record_dir, wanted, declared)
    opened: list = []
    try:
        d = rig.dimmer
        registers = register_map(rig)
        options = {"device_id": d.device_id, "register_map": registers,
                   "max_level": d.max_level, "retries": d.retries}
        if d.timeout_s is not None:
            options["timeout_s"] = d.timeout_s
        port = _port(rig, "dimmer", d.port, ports)
        if d.driver == "modbus-tcp":
            if record_dir is not None:
                raise InputError(f"{rig.source}: key 'dimmer.driver': a modbus-tcp dimmer "
                                 "cannot be recorded; use a modbus-rtu rig (e.g. virtual-serial)")
            dimmer = Dimmer(tcp=port, **options)
        else:
            line = {key: value for key, value in (("parity", d.parity), ("stopbits", d.stopbits))
                    if value is not None}
            dimmer = Dimmer(recorded(port, record_dir, "dimmer"), **options,
                            **_baudrate(d.baudrate), **line)
        opened.append(dimmer)
        meter = spectrometer = None
        if rig.meter is not None and "meter" in wanted:
            m = rig.meter
            identity = ({"identity": declared["meter"]}
                        if m.port == VIRTUAL_PORT and "meter" in declared else {})
            meter = CL200A(recorded(_port(rig, "meter", m.port, ports), record_dir, "meter"),
                           **_instrument_options(m), **dict(m.timings), **identity)
            opened.append(meter)
            meter.connect()
        if rig.spectrometer is not None and "spectrometer" in wanted:
            s = rig.spectrometer
            spectrometer = Specbos(
                recorded(_port(rig, "spectrometer", s.port, ports), record_dir, "spectrometer"),
                **_instrument_options(s))
            opened.append(spectrometer)
            spectrometer.identify()
            start, end, step = SPECTRAL_RANGE_NM
            spectrometer.configure(start_nm=start, end_nm=end, step_nm=step,
                                   max_integration_ms=MAX_INTEGRATION_MS)
        return Devices(dimmer, meter, spectrometer, {rig.luminaires[0].name: dimmer},
                       {rig.meter.name: meter} if meter is not None else {},
                       {rig.meter.name: ((0, ""),)} if meter is not None else {})
    except BaseException:
        close_quietly(reversed(opened))
        raise


def register_map(rig: RigConfig) -> RegisterMap:
    overrides = dict(rig.dimmer.registers)
    channels = tuple(overrides.get(name, default)
                     for name, default in zip(CHANNELS, DEFAULT_MAP.channels, strict=True))
    try:
        return replace(DEFAULT_MAP, channels=channels)
    except ConfigError as error:
        raise InputError(f"{rig.source}: key 'dimmer.registers': {error}") from None


def instrument_options(config) -> dict:
    """Options every serial instrument driver takes; unset ones keep the driver's default."""
    return _instrument_options(config)


def _baudrate(baudrate: int | None) -> dict:
    return {} if baudrate is None else {"baudrate": baudrate}


def _instrument_options(config) -> dict:
    """Options every serial instrument driver takes; unset ones keep the driver's default."""
    options = {"retries": config.retries, **_baudrate(config.baudrate)}
    if config.timeout_s is not None:
        options["timeout_s"] = config.timeout_s
    return options
