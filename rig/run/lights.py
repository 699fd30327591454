"""Open a rig of several luminaires and meter heads: dimmers on shared links, heads on meters.

Dimmers whose ports are the same (or, on the virtual lab, whose bus is the same) share ONE
Modbus link: one pymodbus client per port, every request addressed by unit id and
serialised by the link, so two writers never share a port. Each meter opens its port once
and reads all its heads with one trigger. Ports given as ``virtual`` come from the virtual
lab, keyed by :func:`link_port_key` and :func:`meter_port_key`. As for one luminaire, what
was opened is closed again when a later device fails to open.
"""

from __future__ import annotations

from drivers.cl200a import CL200A
from drivers.dimmer import Dimmer, ModbusLink, RegisterMap
from drivers.specbos import Specbos
from rig.config.luminaires import DimmerConfig
from rig.config.rigs import VIRTUAL_PORT, RigConfig
from rig.errors import InputError
from rig.run.devices import (
    MAX_INTEGRATION_MS,
    SPECTRAL_RANGE_NM,
    Devices,
    close_quietly,
    instrument_options,
    recorded,
)


def link_port_key(dimmer: DimmerConfig) -> str:
    """The key of a virtual link's port in the virtual lab's ports."""
    return "link " + "/".join(dimmer.link_key())


def meter_port_key(name: str) -> str:
    return f"meter {name}"


def _port(rig: RigConfig, key: str, configured: str, ports: dict[str, str]) -> str:
    if configured != VIRTUAL_PORT:
        return configured
    if key not in ports:
        raise InputError(f"{rig.source}: {key} is 'virtual' but no virtual lab serves it; run "
                         "with the virtual lab (a built-in virtual rig)")
    return ports[key]


def _open_link(rig: RigConfig, d: DimmerConfig, ports, record_dir) -> ModbusLink:
    port = _port(rig, link_port_key(d), d.port, ports)
    options = {"retries": d.retries}
    if d.timeout_s is not None:
        options["timeout_s"] = d.timeout_s
    if d.driver == "modbus-tcp":
        if record_dir is not None:
            raise InputError(f"{rig.source}: a modbus-tcp dimmer cannot be recorded; use "
                             "modbus-rtu links")
        return ModbusLink(tcp=port, **options)
    serial = {k: v for k, v in (("baudrate", d.baudrate), ("parity", d.parity),
                                ("stopbits", d.stopbits)) if v is not None}
    name = "dimmer" if d.bus is None else f"bus-{d.bus}"
    return ModbusLink(recorded(port, record_dir, name), **options, **serial)


def open_many(rig: RigConfig, ports: dict[str, str], record_dir, wanted: tuple[str, ...],
              declared: dict[str, str]) -> Devices:
    opened: list = []
    try:
        links: dict[tuple, ModbusLink] = {}
        dimmers: dict[str, Dimmer] = {}
        for lum in rig.luminaires:
            d = lum.dimmer
            if d.link_key() not in links:
                links[d.link_key()] = _open_link(rig, d, ports, record_dir)
                opened.append(links[d.link_key()])
            dimmers[lum.name] = Dimmer(link=links[d.link_key()], device_id=d.device_id,
                                       register_map=RegisterMap(channels=d.register_addresses()),
                                       max_level=d.max_level)
            opened.append(dimmers[lum.name])
        meters: dict[str, CL200A] = {}
        heads: dict[str, tuple[tuple[int, str], ...]] = {}
        if "meter" in wanted:
            for m in rig.meters:
                identity = ({"identity": declared["meter"]}
                            if m.port == VIRTUAL_PORT and "meter" in declared else {})
                port = _port(rig, meter_port_key(m.name), m.port, ports)
                meter = CL200A(recorded(port, record_dir, f"meter-{m.name}"),
                               **instrument_options(m), **dict(m.timings), **identity,
                               heads=m.head_numbers())
                opened.append(meter)
                meter.connect()
                meters[m.name] = meter
                heads[m.name] = tuple((h.head, h.name) for h in m.heads) or ((0, ""),)
        spectrometer = None
        if rig.spectrometer is not None and "spectrometer" in wanted:
            s = rig.spectrometer
            spectrometer = Specbos(recorded(_port(rig, "spectrometer", s.port, ports),
                                            record_dir, "spectrometer"),
                                   **instrument_options(s))
            opened.append(spectrometer)
            spectrometer.identify()
            start, end, step = SPECTRAL_RANGE_NM
            spectrometer.configure(start_nm=start, end_nm=end, step_nm=step,
                                   max_integration_ms=MAX_INTEGRATION_MS)
        first_meter = next(iter(meters.values()), None)
        return Devices(None, first_meter, spectrometer, dimmers, meters, heads,
                       list(links.values()))
    except BaseException:
        close_quietly(reversed(opened))
        raise
