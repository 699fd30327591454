"""Reading and writing the CSV tables of the CLI, with errors a user can act on.

Two shapes:

- spectra: first column ``wavelength_nm`` (strictly increasing), then one
  column per spectrum, named in the header;
- colours: columns ``pattern, X, Y, Z`` (more columns are ignored), one row
  per pattern, ``pattern`` unique.

Every problem raises :class:`rig.errors.InputError` naming the file, the line
(the header is line 1) or column, and what was expected.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pandas as pd

from rig.errors import InputError
from sim.errors import WavelengthError
from sim.spectral_grid import check_wavelengths

WAVELENGTH_COLUMN = "wavelength_nm"
XYZ_COLUMNS = ("pattern", "X", "Y", "Z")


def _read_text_table(path: Path) -> pd.DataFrame:
    """Every cell as text. The csv module, not pandas, checks the shape, so that a row with
    a field too many or too few is named as such (pandas shifts it into other columns)."""
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            rows = [(number, [cell.strip() for cell in row])
                    for number, row in enumerate(csv.reader(handle), start=1) if row]
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise InputError(f"{path}: not a readable CSV table ({error})") from None
    if not rows:
        raise InputError(f"{path}: empty; expected a header line and data rows")
    _, header = rows[0]
    if "" in header:
        raise InputError(f"{path}: line 1: column {header.index('') + 1} has no name")
    repeated = sorted({name for name in header if header.count(name) > 1})
    if repeated:
        raise InputError(f"{path}: line 1: column name(s) {', '.join(map(repr, repeated))} "
                         "appear more than once; every column needs its own name")
    for number, row in rows[1:]:
        if len(row) != len(header):
            raise InputError(f"{path}: line {number}: {len(row)} fields, but the header has "
                             f"{len(header)}")
    return pd.DataFrame([row for _, row in rows[1:]], columns=header, dtype=str,
                        index=pd.Index([number for number, _ in rows[1:]], name="line"))


def _numeric(path: Path, frame: pd.DataFrame, columns) -> np.ndarray:
    """The named columns as float64, refusing any cell that is not a number."""
    out = np.empty((len(frame), len(columns)))
    for j, column in enumerate(columns):
        text = frame[column].str.strip()
        values = pd.to_numeric(text, errors="coerce").to_numpy(dtype=np.float64)
        written_nan = text.str.lower().isin(["nan", "+nan", "-nan"]).to_numpy()
        bad = np.flatnonzero(np.isnan(values) & ~written_nan)
        if bad.size:
            row = int(bad[0])
            raise InputError(
                f"{path}: line {frame.index[row]}, column {column!r}: "
                f"{frame[column].iloc[row]!r} is not a number"
            )
        # numpy parses strings with Python's float(), which rounds correctly; pandas'
        # fast parser can be off by an ulp, and the instruments' digits must survive.
        out[:, j] = np.asarray(text.to_numpy(dtype=str), dtype=np.float64)
    return out


def read_spectra_csv(path) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Return (names, wavelength_nm (M,), spectra (N, M)) from a spectra CSV."""
    path = Path(path)
    frame = _read_text_table(path)
    columns = [str(c).strip() for c in frame.columns]
    frame.columns = columns
    if WAVELENGTH_COLUMN not in columns:
        raise InputError(
            f"{path}: no {WAVELENGTH_COLUMN!r} column; the first column must be "
            f"{WAVELENGTH_COLUMN!r}, then one column per spectrum (found: "
            f"{', '.join(columns[:5])})"
        )
    if columns[0] != WAVELENGTH_COLUMN:
        raise InputError(f"{path}: column {WAVELENGTH_COLUMN!r} must come first, not "
                         f"{columns[0]!r}")
    names = columns[1:]
    if not names:
        raise InputError(f"{path}: no spectrum columns after {WAVELENGTH_COLUMN!r}")
    if len(frame) < 2:
        raise InputError(f"{path}: need at least two wavelength rows, found {len(frame)}")
    values = _numeric(path, frame, columns)
    try:
        wavelength_nm = check_wavelengths(values[:, 0])
    except WavelengthError as error:
        raise InputError(f"{path}: line {frame.index[error.index]}, column "
                         f"{WAVELENGTH_COLUMN!r}: {error.detail}") from None
    return names, wavelength_nm, values[:, 1:].T.copy()


def read_xyz_csv(path) -> pd.DataFrame:
    """Return a frame indexed by ``pattern`` with float columns X, Y, Z."""
    path = Path(path)
    frame = _read_text_table(path)
    frame.columns = [str(c).strip() for c in frame.columns]
    missing = [c for c in XYZ_COLUMNS if c not in frame.columns]
    if missing:
        raise InputError(
            f"{path}: missing column(s) {', '.join(map(repr, missing))}; expected columns "
            f"{', '.join(XYZ_COLUMNS)}"
        )
    if frame.empty:
        raise InputError(f"{path}: no rows after the header; expected one row per pattern")
    patterns = frame["pattern"].str.strip()
    empty = np.flatnonzero((patterns == "").to_numpy())
    if empty.size:
        raise InputError(f"{path}: line {frame.index[empty[0]]}, column 'pattern': empty "
                         "pattern id")
    duplicated = np.flatnonzero(patterns.duplicated().to_numpy())
    if duplicated.size:
        row = int(duplicated[0])
        raise InputError(
            f"{path}: line {frame.index[row]}, column 'pattern': {patterns.iloc[row]!r} appears "
            "twice; pattern ids must be unique"
        )
    values = _numeric(path, frame, XYZ_COLUMNS[1:])
    bad = np.argwhere(~np.isfinite(values))
    if bad.size:
        row, col = bad[0]
        raise InputError(
            f"{path}: line {frame.index[row]}, column {XYZ_COLUMNS[1 + col]!r}: not a finite "
            "number"
        )
    return pd.DataFrame(values, index=pd.Index(patterns, name="pattern"), columns=["X", "Y", "Z"])


def refuse_non_positive_Y(path, frame: pd.DataFrame) -> None:
    """Relative colour scales each row to Y = 100: a row with Y <= 0 has no such scale."""
    bad = frame.index[~(frame["Y"] > 0)]
    if len(bad):
        raise InputError(f"{path}: pattern {bad[0]!r}: Y = {frame.loc[bad[0], 'Y']:g}; relative "
                         "colour needs Y > 0 (or compare absolutely with --absolute-white YN)")


def match_patterns(path_a, a: pd.DataFrame, path_b, b: pd.DataFrame):
    """Align two colour tables on ``pattern``; refuse ids present in only one."""
    only_a = a.index.difference(b.index, sort=False)
    only_b = b.index.difference(a.index, sort=False)
    for path, other, ids in ((path_a, path_b, only_a), (path_b, path_a, only_b)):
        if len(ids):
            shown = ", ".join(map(repr, list(ids[:5]))) + (
                f" and {len(ids) - 5} more" if len(ids) > 5 else ""
            )
            raise InputError(
                f"{path}: column 'pattern': {shown} not in {other}; both files must hold the "
                "same pattern ids"
            )
    return a, b.loc[a.index]


def shortest_repr(value: float) -> str:
    """The shortest text that reads back as the same float (Python's repr)."""
    return repr(float(value))


def write_csv(frame: pd.DataFrame, out) -> None:
    """Write ``frame`` to a path, or to stdout when ``out`` is None or '-'.

    Floats are written with Python's shortest round-trip repr, so a table read
    back holds bit-identical numbers. pandas' default formats through numpy's
    print options, which colour-science sets to numpy 1.13's legacy style
    (12 significant digits) when it is imported.
    """
    import sys

    target = sys.stdout if out in (None, "-") else out
    frame.to_csv(target, index=False, float_format=shortest_repr)
