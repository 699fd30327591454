"""The ``rig`` command line.

Each command group lives in a module of :mod:`rig.commands` with a
``register(subparsers)`` function that adds its parser and sets ``func``.
Errors a user can act on (bad input, undefined colour) print one line and
exit with status 2; no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from drivers.errors import DriverError
from rig import __version__
from rig.errors import InputError, RigError
from sim.errors import SimError

COMMAND_MODULES: tuple[str, ...] = (
    "rig.commands.colour",
    "rig.commands.compare",
    "rig.commands.bench",
    "rig.commands.demo",
    "rig.commands.instruments",
    "rig.commands.campaign",
    "rig.commands.report",
)

INPUT_ERRORS = (InputError, SimError)
"""Errors in what the user gave: exit status 2."""
RUN_ERRORS = (RigError, DriverError)
"""Errors while running (a device, a store): exit status 1."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rig", description="spectral-rig: measure, simulate and compare light colour."
    )
    parser.add_argument("--version", action="version", version=f"spectral-rig {__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def configure_logging() -> None:
    """Warnings (retries, resets, low luminance) on stderr, one line each. pymodbus's own
    log is silenced: its timeouts and refusals reach the user as our one-line errors."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("pymodbus").setLevel(logging.CRITICAL)


def main(argv=None) -> int:
    configure_logging()
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except INPUT_ERRORS as error:
        print(f"rig {args.command}: error: {error}", file=sys.stderr)
        return 2
    except RUN_ERRORS as error:
        print(f"rig {args.command}: error: {error}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # `rig ... | head` closed the pipe: not an error of ours
        return 0
    except KeyboardInterrupt:
        print(f"rig {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
