"""``rig colour SPECTRA.csv``: tristimulus values, chromaticity and CIELAB of spectra."""

from __future__ import annotations

import sys

import numpy as np
import pandas as pd

from rig.commands import add_command
from rig.errors import InputError
from rig.io.output import check_output_path
from rig.io.tables import read_spectra_csv, write_csv
from sim.colour.difference import XYZ_to_Lab
from sim.colour.grid import CANONICAL_GRID, resample_spectra
from sim.colour.tristimulus import XYZ_to_xy, spectra_to_XYZ_absolute, spectra_to_XYZ_relative
from sim.errors import SimError


def register(subparsers) -> None:
    parser = add_command(
        subparsers, "colour",
        description="Read spectra (first column wavelength_nm, one column per spectrum), "
        "resample them onto 380-780 nm at 1 nm, and write one row per spectrum: name, X, Y, Z, "
        "x, y, L, a, b. X, Y, Z are relative (Y = 100) unless --absolute.",
    )
    parser.add_argument("spectra", metavar="SPECTRA.csv")
    parser.add_argument(
        "--absolute",
        action="store_true",
        help="absolute colour (683 lm/W): for W/(m^2 nm) input, Y and illuminance_lx are in lx",
    )
    parser.add_argument("--white", default="D65", help="CIELAB reference white (default D65)")
    parser.add_argument("--out", metavar="OUT.csv", help="write here instead of stdout")
    parser.set_defaults(func=run)


def run(args) -> int:
    try:
        return colour_of_file(args)
    except SimError as error:  # name the file: the user acts on it
        raise InputError(f"{args.spectra}: {error}") from None


def colour_of_file(args) -> int:
    if args.out:
        check_output_path(args.out)
    names, wavelength_nm, values = read_spectra_csv(args.spectra)
    resampled = resample_spectra(wavelength_nm, values, CANONICAL_GRID, names=names)
    for lo, hi in resampled.held_nm:
        print(
            f"rig colour: {args.spectra}: {lo:g}-{hi:g} nm lies outside the measured range; "
            "the nearest measured value is held there",
            file=sys.stderr,
        )
    spectra = resampled.values
    if args.absolute:
        XYZ = spectra_to_XYZ_absolute(spectra, names=names)
        # a dark spectrum has an absolute colour (zero) but no chromaticity: flag it
        defined = XYZ[:, 1] > 0
        for name in np.asarray(names)[~defined]:
            print(f"rig colour: {args.spectra}: spectrum {name!r} has no luminance; x, y, L, a, "
                  "b are left empty", file=sys.stderr)
    else:
        defined = np.ones(len(names), bool)
    relative = np.full((len(names), 3), np.nan)
    relative[defined] = spectra_to_XYZ_relative(
        spectra[defined], names=list(np.asarray(names)[defined])
    )
    if not args.absolute:
        XYZ = relative
    xy = np.full((len(names), 2), np.nan)
    Lab = np.full((len(names), 3), np.nan)
    xy[defined] = XYZ_to_xy(relative[defined])
    Lab[defined] = XYZ_to_Lab(relative[defined], args.white)
    frame = pd.DataFrame(
        {
            "name": names,
            "X": XYZ[:, 0], "Y": XYZ[:, 1], "Z": XYZ[:, 2],
            "x": xy[:, 0], "y": xy[:, 1],
            "L": Lab[:, 0], "a": Lab[:, 1], "b": Lab[:, 2],
        }
    )
    if args.absolute:
        frame["illuminance_lx"] = XYZ[:, 1]
    write_csv(frame, args.out)
    if args.out:
        print(f"rig colour: {len(frame)} spectra -> {args.out}", file=sys.stderr)
    return 0
