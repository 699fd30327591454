"""One module per CLI command group; each defines ``register(subparsers)``.

:data:`COMMANDS` names every command, the module that registers it and its
one-line help, so ``rig --help`` lists them all and ``rig COMMAND`` imports only
the module it runs. A module adds its parsers with :func:`add_command`, which
takes the help from here: one place for it.
"""

from __future__ import annotations

import argparse

COMMANDS: dict[str, tuple[str, str]] = {
    "colour": ("rig.commands.colour", "XYZ, xy and CIELAB of spectra in a CSV"),
    "compare": ("rig.commands.compare", "colour difference of two pattern, X, Y, Z tables, "
                                        "or of a stored run and its simulation"),
    "run": ("rig.commands.campaign", "run a campaign on a rig, storing every reading"),
    "resume": ("rig.commands.campaign", "continue an interrupted run"),
    "runs": ("rig.commands.campaign", "list the runs in a store"),
    "export": ("rig.commands.campaign", "export a run's readings (parquet or CSV)"),
    "simulate": ("rig.commands.campaign", "simulate a grid run's patterns from a "
                                          "characterisation run"),
    "report": ("rig.commands.report", "tolerance report of a simulated grid run: "
                                      "summary.json, figures, report.html"),
    "compare-image": ("rig.commands.compare_image", "a render (OpenEXR XYZ) against a "
                                                    "photograph: ΔE00 map, brightness ratio, "
                                                    "summary.json"),
    "photograph": ("rig.commands.photograph", "VIRTUAL camera: photograph a scene lit by the "
                                              "virtual lab's luminaire (16-bit TIFF)"),
    "store": ("rig.commands.store", "look after a store: upgrade its schema"),
    "sync": ("rig.commands.store", "copy runs from one store into another (a rig's SQLite "
                                   "file into the lab's PostgreSQL server)"),
    "meter": ("rig.commands.instruments", "CL-200A colour illuminance meter"),
    "spectro": ("rig.commands.instruments", "specbos 1211-style spectroradiometer"),
    "dimmer": ("rig.commands.instruments", "4-channel Modbus LED dimmer"),
    "emulate": ("rig.commands.instruments", "serve an emulated instrument; prints the port "
                                            "to use"),
    "render": ("rig.commands.render", "render a scene for one pattern (sRGB PNG, XYZ "
                                      "OpenEXR) or for a grid run's patterns (--run)"),
    "illuminance": ("rig.commands.render", "illuminance, XYZ and x, y at a scene's sensors "
                                           "for a pattern"),
    "view": ("rig.commands.view", "one self-contained HTML page: the room relit live by R, "
                                  "G, B, Y sliders"),
    "tune": ("rig.commands.tune", "set the luminaire to a target colour and illuminance, "
                                  "the meter in the loop (a run of kind tune)"),
    "bench": ("rig.commands.bench", "benchmarks: run time against error"),
    "demo": ("rig.commands.demo", "the whole study on the built-in virtual lab"),
}


DB_HELP = ("the store: an SQLite file, or a PostgreSQL server's postgresql://USER@HOST:PORT/"
           "DBNAME URL or libpq service=NAME (no password in it: ~/.pgpass or a service "
           "file; docs/storage.md)")
"""The help of every ``--db``: the backend follows from the value."""


def add_command(subparsers, name: str, **kwargs):
    """Add the parser of command ``name``, with its help from :data:`COMMANDS`."""
    return subparsers.add_parser(name, help=COMMANDS[name][1], **kwargs)


def whole_number(low: int, high: int):
    """An argparse ``type``: a whole number ``low..high``; argparse refuses anything else with
    this message, naming the option (exit 2)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"expected a whole number {low}..{high}, got "
                                             f"{text}")
        return value

    parse.__name__ = f"whole number {low}..{high}"
    return parse


MAX_ID = 2**63 - 1
"""The largest run id (:data:`rig.store.store.MAX_RUN_ID`, not imported here: ``rig --help``
loads no store): a store keeps ids as SQLite (or PostgreSQL bigint) 64-bit integers."""
RUN_ID = whole_number(1, MAX_ID)
"""The ``type`` of every run id option: a larger one was an OverflowError in the store."""
