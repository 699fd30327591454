"""``rig meter``, ``rig spectro``, ``rig dimmer`` and ``rig emulate``: the instrument drivers.

Usage and the ``--json`` output of each command: docs/drivers.md. The
emulators' physics here is a constant, documented source (CIE illuminant A
for the meter, a 2856 K Planckian spectrum for the spectrometer), labelled as
emulated; the virtual lab injects real physics later.
"""

from __future__ import annotations

import argparse
import functools
import shlex
import signal
import sys
import threading

import numpy as np

from drivers.cl200a import CL200A
from drivers.cl200a_emulator import IDENTITY as METER_EMULATED
from drivers.cl200a_emulator import CL200AEmulator
from drivers.dimmer import CHANNELS, MAX_BAUDRATE, MAX_LEVEL, PARITIES, STOPBITS, Dimmer
from drivers.dimmer import DEFAULT_BAUDRATE as DIMMER_BAUDRATE
from drivers.dimmer import DEFAULT_PARITY as DIMMER_PARITY
from drivers.dimmer_emulator import DimmerEmulator
from drivers.errors import ConfigError
from drivers.serial_link import MAX_RETRIES, MAX_TIMEOUT_S
from drivers.specbos import BAUDRATES as SPECBOS_BAUDRATES
from drivers.specbos import Specbos
from drivers.specbos_emulator import SpecbosEmulator
from rig.commands import add_command, whole_number
from rig.config.toml import MAX_DURATION_S
from rig.errors import InputError, OutputError
from rig.io.json_output import print_json
from rig.io.output import check_output_path
from rig.run.devices import record_url
from rig.run.safe_state import report_unsafe
from sim.colour.sources import illuminant_A_XYZ, planck_spectrum

WAVELENGTH_RANGE_NM = (200, 1100)
"""The specbos 1211's range, nm (the driver checks start < end and the step as well)."""
MAX_AVERAGES = 1000
MAX_INTEGRATION_MS = 60000.0
"""The driver's bounds (:meth:`drivers.specbos.Specbos.configure`), checked here too, so that
a bad value costs no port."""
MAX_EMULATED_LUX = 1e6
"""Ten times the CL-200A's range (100,000 lx): an emulated illuminant beyond is a typo."""


def _recorded(port: str, cassette: str | None) -> str:
    return record_url(port, cassette) if cassette else port


def _input_errors(func):
    """Bad input the drivers refuse (ConfigError) exits 2, like other input errors."""
    @functools.wraps(func)
    def wrapper(args: argparse.Namespace) -> int:
        try:
            return func(args)
        except ConfigError as error:
            raise InputError(str(error)) from error
    return wrapper


def _positive(text: str, high: float = MAX_TIMEOUT_S) -> float:
    """A number above 0 and at most ``high`` (default an hour, the longest reply timeout):
    argparse refuses the option with this message otherwise."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0 < value <= high:
        raise argparse.ArgumentTypeError(f"must be a number > 0 and <= {high:g}, got {text}")
    return value


def _at_most(high: float):
    """:func:`_positive` with another upper bound, as an argparse ``type``."""
    parse = functools.partial(_positive, high=high)
    parse.__name__ = f"number 0..{high:g}"
    return parse


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--timeout", type=_positive, default=2.0, metavar="S",
                        help="read timeout per reply in seconds (default 2)")
    parser.add_argument("--retries", type=whole_number(0, MAX_RETRIES), default=2,
                        help="retries per command (default 2)")
    parser.add_argument("--record", metavar="CASSETTE",
                        help="record the device traffic to this cassette (docs/cassettes.md)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


# --- meter ---------------------------------------------------------------
@_input_errors
def meter_read(args: argparse.Namespace) -> int:
    with CL200A(_recorded(args.port, args.record), timeout_s=args.timeout,
                     retries=args.retries, identity=args.identity) as meter:
        meter.connect()
        reading = meter.measure()
    if args.json:
        print_json(reading.as_dict())
    else:
        flag = "  LOW LUMINANCE (chromaticity unreliable)" if reading.low_luminance else ""
        print(f"Ev {reading.Ev:g} lx  x {reading.x:.4f}  y {reading.y:.4f}  "
              f"X {reading.X:g}  Y {reading.Y:g}  Z {reading.Z:g}{flag}  [{reading.identity}]")
    return 0


# --- spectro -------------------------------------------------------------
def _integration(text: str) -> float | None:
    if text == "auto":
        return None
    return _positive(text, high=MAX_INTEGRATION_MS)


@_input_errors
def spectro_read(args: argparse.Namespace) -> int:
    if args.out:
        check_output_path(args.out)  # before measuring: a bad path costs no measurement
    with Specbos(_recorded(args.port, args.record), timeout_s=args.timeout,
                 retries=args.retries, baudrate=args.baudrate) as spectro:
        spectro.identify()
        spectro.configure(start_nm=args.start, end_nm=args.end, step_nm=args.step,
                          integration_ms=args.integration_ms, averages=args.averages)
        reading = spectro.measure()
    if args.out:
        # pandas and the table writer only for a CSV: a plain read starts without them
        import pandas as pd

        from rig.io.tables import csv_text, write_csv

        # the column is named after the device, so an emulated spectrum says EMULATED
        # wherever it goes (rig colour names each spectrum after its column)
        table = pd.DataFrame({"wavelength_nm": reading.wavelength_nm,
                              f"{reading.identity} W/(m^2 nm)": reading.values})
        try:
            write_csv(table, args.out)
        except OutputError:
            # the measurement is not lost: it goes to stdout, then the error is reported
            sys.stdout.write(csv_text(table))
            raise
    if args.json:
        print_json(reading.as_dict())
    else:
        X, Y, Z = reading.XYZ
        peak = reading.wavelength_nm[int(np.argmax(reading.values))]
        print(f"X {X:g}  Y {Y:g}  Z {Z:g}  {reading.values.size} values "
              f"{reading.wavelength_nm[0]:g}-{reading.wavelength_nm[-1]:g} nm, "
              f"peak at {peak:g} nm  [{reading.identity}]")
    return 0


# --- dimmer --------------------------------------------------------------
def _dimmer(args: argparse.Namespace) -> Dimmer:
    if args.record and args.tcp:
        raise ConfigError("--record: records serial ports (Modbus RTU, --port) only; "
                          "Modbus TCP does not go through pyserial")
    line = {key: getattr(args, key) for key in ("baudrate", "parity", "stopbits")
            if getattr(args, key) is not None}
    if args.tcp and line:
        raise ConfigError(f"--{'/--'.join(line)}: settings of a serial (Modbus RTU, --port) "
                          "dimmer; Modbus TCP has none")
    report_unsafe("dimmer", ports=[args.port or args.tcp])
    port = _recorded(args.port, args.record) if args.port else None
    return Dimmer(port, tcp=args.tcp, device_id=args.device_id, max_level=args.max_level,
                  timeout_s=args.timeout, retries=args.retries, identity=args.identity,
                  **line)


def _print_levels(args: argparse.Namespace, dimmer: Dimmer, levels: tuple[int, ...]) -> None:
    above = dimmer.above_max_level(levels)  # a dimmer whose maximum is not the one given
    if args.json:
        print_json({"device": dimmer.identity, "max_level": dimmer.max_level,
                    "levels": dict(zip(CHANNELS, levels, strict=True)),
                    "above_max_level": sorted(above)})
    else:
        flag = f"  ABOVE MAX LEVEL: {', '.join(above)}" if above else ""
        print("  ".join(f"{c} {v}" for c, v in zip(CHANNELS, levels, strict=True))
              + f"  (of {dimmer.max_level}){flag}  [{dimmer.identity}]")


@_input_errors
def dimmer_set(args: argparse.Namespace) -> int:
    with _dimmer(args) as dimmer:
        levels = [getattr(args, channel) for channel in CHANNELS]
        _print_levels(args, dimmer, dimmer.set_levels(*levels))
    return 0


@_input_errors
def dimmer_get(args: argparse.Namespace) -> int:
    with _dimmer(args) as dimmer:
        _print_levels(args, dimmer, dimmer.get_levels())
    return 0


# --- emulate -------------------------------------------------------------
def _wait(duration_s: float | None) -> None:
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    try:
        done.wait(duration_s)
    except KeyboardInterrupt:
        pass


@_input_errors
def emulate(args: argparse.Namespace) -> int:
    if args.device == "meter":
        X, Y, Z = (float(v) for v in illuminant_A_XYZ(args.lux))
        emulator = CL200AEmulator(lambda: (X, Y, Z), CL200AEmulator.parse_faults(args.faults),
                                  fast=args.fast)
        server = emulator.serve(preload_colour=False)  # a quick start, no colour-science
        # the meter's bytes cannot say it is emulated (no identity query): declare it
        where, hint = server.port, (f"rig meter read --port {server.port} "
                                    f"--identity {shlex.quote(METER_EMULATED)}")
        note = f"EMULATED CL-200A: CIE illuminant A at {args.lux:g} lx"
        stop = server.stop
    elif args.device == "spectro":
        emulator = SpecbosEmulator(planck_spectrum, SpecbosEmulator.parse_faults(args.faults),
                                   fast=args.fast)
        server = emulator.serve()
        where, hint = server.port, f"rig spectro read --port {server.port}"
        note = "EMULATED specbos 1211: Planckian 2856 K, 0.01 W/(m^2 nm) at 560 nm"
        stop = server.stop
    else:
        dimmer = DimmerEmulator(faults=DimmerEmulator.parse_faults(args.faults),
                                on_levels=lambda levels: print(
                                    f"levels {levels}", file=sys.stderr, flush=True))
        where = dimmer.serve_rtu() if args.rtu else dimmer.serve_tcp(port=args.port)
        option = f"--port {where}" if args.rtu else f"--tcp {where}"
        hint = f"rig dimmer set {option} 100 200 300 400"
        note = "EMULATED Modbus dimmer (" + ("RTU on a pty" if args.rtu else "TCP") + ")"
        stop = dimmer.stop
    print(where, flush=True)
    print(f"{note}; faults: {args.faults or 'none'}\ntry: {hint}\nCtrl-C stops.",
          file=sys.stderr, flush=True)
    try:
        _wait(args.duration)
    finally:
        stop()
    return 0


def register(subparsers) -> None:
    meter = add_command(subparsers, "meter")
    meter_sub = meter.add_subparsers(dest="action", required=True)
    read = meter_sub.add_parser("read", help="one reading: X, Y, Z, Ev, x, y, error")
    read.add_argument("--port", required=True, metavar="URL",
                      help="device path or pyserial URL (socket://, rfc2217://, replay://)")
    read.add_argument("--identity", default="Konica Minolta CL-200A",
                      help="the meter's identity (the protocol has none to query; "
                           "rig emulate meter prints the one to declare for it; a "
                           "replayed cassette names the device it recorded)")
    _common(read)
    read.set_defaults(func=meter_read)

    spectro = add_command(subparsers, "spectro")
    spectro_sub = spectro.add_subparsers(dest="action", required=True)
    read = spectro_sub.add_parser("read", help="one spectrum and its XYZ")
    read.add_argument("--port", required=True, metavar="URL")
    read.add_argument("--out", metavar="CSV", help="write wavelength_nm,value rows here")
    wavelength = whole_number(*WAVELENGTH_RANGE_NM)
    read.add_argument("--start", type=wavelength, default=380, help="first wavelength, nm (380)")
    read.add_argument("--end", type=wavelength, default=780, help="last wavelength, nm (780)")
    read.add_argument("--step", type=whole_number(1, 900), default=1,
                      help="wavelength step, nm (1)")
    read.add_argument("--integration-ms", type=_integration, default=None, metavar="MS|auto",
                      help="fixed integration time in ms, or auto (default)")
    read.add_argument("--averages", type=whole_number(1, MAX_AVERAGES), default=1)
    read.add_argument("--baudrate", type=int, choices=SPECBOS_BAUDRATES, default=None,
                      help="line speed; default: found by asking *idn? at each, fastest first")
    _common(read)
    read.set_defaults(func=spectro_read)

    dimmer = add_command(subparsers, "dimmer")
    dimmer_sub = dimmer.add_subparsers(dest="action", required=True)
    for name, func, helptext in (("set", dimmer_set, "set R G B Y, verified by read-back"),
                                 ("get", dimmer_get, "read the four levels")):
        action = dimmer_sub.add_parser(name, help=helptext)
        target = action.add_mutually_exclusive_group(required=True)
        target.add_argument("--port", metavar="URL", help="Modbus RTU serial port or URL")
        target.add_argument("--tcp", metavar="HOST:PORT", help="Modbus TCP")
        action.add_argument("--device-id", type=whole_number(1, 247), default=1)
        action.add_argument("--max-level", type=whole_number(1, MAX_LEVEL), default=1000)
        action.add_argument("--baudrate", type=whole_number(1, MAX_BAUDRATE), default=None,
                            help=f"RTU line speed (default {DIMMER_BAUDRATE})")
        action.add_argument("--parity", choices=PARITIES, default=None,
                            help=f"RTU parity (default {DIMMER_PARITY}: 8E1, Modbus's default)")
        action.add_argument("--stopbits", type=int, choices=STOPBITS, default=None,
                            help="RTU stop bits (default 1 with parity, 2 without)")
        action.add_argument("--identity", default="Modbus 4-channel LED dimmer",
                            help="the dimmer's identity if it does not answer Modbus "
                                 "function 43 (device identification) itself")
        _common(action)
        if name == "set":
            for channel in CHANNELS:  # one positional each: argparse can't name nargs=4 parts
                action.add_argument(channel, type=whole_number(0, MAX_LEVEL),
                                    help=f"level of channel {channel}")
        action.set_defaults(func=func)

    emulate_parser = add_command(subparsers, "emulate")
    emulate_parser.add_argument("device", choices=("meter", "spectro", "dimmer"))
    emulate_parser.add_argument("--faults", metavar="SPEC",
                                help="fault plan, e.g. no-reply@3,bad-bcc@xyz "
                                     "(docs/reliability.md)")
    emulate_parser.add_argument("--lux", type=_at_most(MAX_EMULATED_LUX), default=1000.0,
                                help="meter: illuminance of the emulated illuminant A (1000)")
    emulate_parser.add_argument("--rtu", action="store_true",
                                help="dimmer: Modbus RTU on a pty instead of TCP")
    emulate_parser.add_argument("--port", type=int, default=0,
                                help="dimmer TCP port (default: a free one)")
    emulate_parser.add_argument("--fast", action="store_true",
                                help="meter, spectro: answer at once, without the device's "
                                     "wire and measurement time (the virtual lab's mode)")
    emulate_parser.add_argument("--duration", type=_at_most(MAX_DURATION_S), default=None,
                                metavar="S",
                                help="stop after S seconds (default: until Ctrl-C)")
    emulate_parser.set_defaults(func=emulate)
