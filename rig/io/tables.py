"""Reading and writing the CSV tables of the CLI, with errors a user can act on.

Two shapes:

- spectra: first column ``wavelength_nm`` (strictly increasing), then one
  column per spectrum, named in the header;
- colours: columns ``pattern, X, Y, Z`` (more columns are ignored), one row
  per pattern, ``pattern`` unique.

Every problem raises :class:`rig.errors.InputError` naming the file, the line
(the header is line 1) or column, and what was expected. Reading is linear in
the size of the table, however many columns it has.

Written tables (:func:`write_csv`) keep every float exactly, and neutralise
text cells that a spreadsheet would run as a formula.
"""

from __future__ import annotations

import csv
import io
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd

from rig.errors import InputError
from rig.io.output import write_output
from sim.colour.grid import check_wavelengths
from sim.errors import WavelengthError

WAVELENGTH_COLUMN = "wavelength_nm"
XYZ_COLUMNS = ("pattern", "X", "Y", "Z")
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")
"""First characters that make a spreadsheet read a cell as a formula (OWASP CSV injection)."""


class TextTable:
    """A CSV file's header and its data rows as stripped text, with their line numbers."""

    def __init__(self, path: Path, header: list[str], rows: list[list[str]], lines: list[int]):
        self.path, self.header, self.rows, self.lines = path, header, rows, lines

    def column(self, name: str) -> int:
        return self.header.index(name)

    def numbers(self, columns: list[int]) -> np.ndarray:
        """(rows, len(columns)) float64 of the named column indices; a cell that is not a
        number is refused with its line and column."""
        cells = np.array([[row[j] for j in columns] for row in self.rows], dtype=object)
        cells = cells.reshape(len(self.rows), len(columns))
        try:
            # numpy parses strings with Python's float(), which rounds correctly; the
            # instruments' digits must survive.
            return cells.astype(str).astype(np.float64)
        except ValueError:
            pass
        for j, column in enumerate(columns):
            for i, text in enumerate(cells[:, j]):
                try:
                    float(text)
                except ValueError:
                    raise InputError(f"{self.path}: line {self.lines[i]}, column "
                                     f"{self.header[column]!r}: {text!r} is not a number"
                                     ) from None
        raise AssertionError("unreachable: some cell did not parse")


def read_text_table(path) -> TextTable:
    """Every cell as text. The csv module checks the shape, so that a row with a field too
    many or too few is named as such."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            numbered = [(number, [cell.strip() for cell in row])
                        for number, row in enumerate(csv.reader(handle), start=1) if row]
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, not a CSV file") from None
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise InputError(f"{path}: not a readable CSV table ({error})") from None
    if not numbered:
        raise InputError(f"{path}: empty; expected a header line and data rows")
    _, header = numbered[0]
    if "" in header:
        raise InputError(f"{path}: line 1: column {header.index('') + 1} has no name")
    repeated = sorted(name for name, count in Counter(header).items() if count > 1)
    if repeated:
        raise InputError(f"{path}: line 1: column name(s) {', '.join(map(repr, repeated[:5]))} "
                         "appear more than once; every column needs its own name")
    for number, row in numbered[1:]:
        if len(row) != len(header):
            raise InputError(f"{path}: line {number}: {len(row)} fields, but the header has "
                             f"{len(header)}")
    return TextTable(path, header, [row for _, row in numbered[1:]],
                     [number for number, _ in numbered[1:]])


def read_spectra_csv(path) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Return (names, wavelength_nm (M,), spectra (N, M)) from a spectra CSV."""
    table = read_text_table(path)
    columns = table.header
    if WAVELENGTH_COLUMN not in columns:
        raise InputError(
            f"{table.path}: no {WAVELENGTH_COLUMN!r} column; the first column must be "
            f"{WAVELENGTH_COLUMN!r}, then one column per spectrum (found: "
            f"{', '.join(columns[:5])})"
        )
    if columns[0] != WAVELENGTH_COLUMN:
        raise InputError(f"{table.path}: column {WAVELENGTH_COLUMN!r} must come first, not "
                         f"{columns[0]!r}")
    names = columns[1:]
    if not names:
        raise InputError(f"{table.path}: no spectrum columns after {WAVELENGTH_COLUMN!r}")
    if len(table.rows) < 2:
        raise InputError(f"{table.path}: need at least two wavelength rows, found "
                         f"{len(table.rows)}")
    values = table.numbers(list(range(len(columns))))
    try:
        wavelength_nm = check_wavelengths(values[:, 0])
    except WavelengthError as error:
        raise InputError(f"{table.path}: line {table.lines[error.index]}, column "
                         f"{WAVELENGTH_COLUMN!r}: {error.detail}") from None
    return names, wavelength_nm, values[:, 1:].T.copy()


def read_xyz_csv(path) -> pd.DataFrame:
    """Return a frame indexed by ``pattern`` with float columns X, Y, Z."""
    table = read_text_table(path)
    missing = [c for c in XYZ_COLUMNS if c not in table.header]
    if missing:
        raise InputError(
            f"{table.path}: missing column(s) {', '.join(map(repr, missing))}; expected columns "
            f"{', '.join(XYZ_COLUMNS)}"
        )
    if not table.rows:
        raise InputError(f"{table.path}: no rows after the header; expected one row per "
                         "pattern")
    pattern_column = table.column("pattern")
    patterns = [row[pattern_column] for row in table.rows]
    seen: dict[str, int] = {}
    for i, pattern in enumerate(patterns):
        if not pattern:
            raise InputError(f"{table.path}: line {table.lines[i]}, column 'pattern': empty "
                             "pattern id")
        if pattern in seen:
            raise InputError(f"{table.path}: line {table.lines[i]}, column 'pattern': "
                             f"{pattern!r} appears twice; pattern ids must be unique")
        seen[pattern] = i
    values = table.numbers([table.column(c) for c in XYZ_COLUMNS[1:]])
    bad = np.argwhere(~np.isfinite(values))
    if bad.size:
        row, col = bad[0]
        raise InputError(
            f"{table.path}: line {table.lines[row]}, column {XYZ_COLUMNS[1 + col]!r}: not a "
            "finite number"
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


def neutralise_formula(cell):
    """A text cell a spreadsheet would run as a formula, prefixed with ``'``; else as is.

    >>> [neutralise_formula(c) for c in ("=HYPERLINK(1)", "R100G200", -1.5)]
    ["'=HYPERLINK(1)", 'R100G200', -1.5]
    """
    if isinstance(cell, str) and cell.startswith(FORMULA_STARTS):
        return "'" + cell
    return cell


def csv_text(frame: pd.DataFrame) -> str:
    """``frame`` as CSV text: floats as the shortest exact repr, formulas neutralised.

    pandas' default float format goes through numpy's print options, which
    colour-science sets to numpy 1.13's legacy style (12 significant digits)
    when it is imported; the repr keeps every bit.
    """
    frame = frame.copy()
    for column in frame.columns:
        if frame[column].dtype == object or pd.api.types.is_string_dtype(frame[column]):
            frame[column] = frame[column].map(neutralise_formula)
    frame.columns = [neutralise_formula(str(c)) for c in frame.columns]
    buffer = io.StringIO()
    frame.to_csv(buffer, index=False, float_format=shortest_repr)
    return buffer.getvalue()


def write_csv(frame: pd.DataFrame, out, option: str = "--out") -> None:
    """Write ``frame`` to a path, or to stdout when ``out`` is None or '-'."""
    text = csv_text(frame)
    if out in (None, "-"):
        sys.stdout.write(text)
        return
    write_output(out, text, option)
