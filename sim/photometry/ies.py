"""A strict reader of IES LM-63 photometric files (type C) into an :class:`IntensityTable`.

Versions read, by their first line:

================  =====================  ====================================
first line        version                line 11's second number
================  =====================  ====================================
(none)            LM-63-1986             ballast-lamp photometric factor
``IESNA91``       LM-63-1991             ballast-lamp photometric factor
``IESNA:LM-63-1995``  LM-63-1995         ballast-lamp photometric factor
``IESNA:LM-63-2002``  LM-63-2002         future use (read, not applied)
``IES:LM-63-2019``    LM-63-2019         future use (read, not applied)
================  =====================  ====================================

Layout: label lines (1986) or ``[KEYWORD] text`` lines (1991 on) up to a
``TILT=`` line; then numbers separated by blanks, commas or line ends:
``<# lamps> <lumens/lamp> <multiplier> <# vertical> <# horizontal>
<photometric type> <units type> <width> <length> <height>``, ``<ballast
factor> <second number> <input watts>``, the vertical angles, the
horizontal angles, and the candela values, one horizontal angle after
another. Nothing but blanks may follow them.

The candela values are multiplied by the multiplier and the ballast factor,
and for 1986-1995 by the ballast-lamp photometric factor (LM-63-2002 renamed
that field "future use"). ``lumens/lamp = -1`` marks absolute photometry:
the values are then the luminaire's own candelas; otherwise they are for
lamps of the rated lumens. Either way the table is in cd.

Refused with a :class:`~sim.errors.PhotometryError` naming the line:
photometric types A (3) and B (2); ``TILT=INCLUDE`` and ``TILT=<file>`` (the
lamp-tilt multipliers depend on the tilt as installed, which a table of one
orientation cannot hold); anything not a finite decimal number where one is
due; counts, angles or values out of the standard's ranges.

Horizontal (C) angles of type C, as LM-63 reads them: a single angle 0 is
rotational symmetry; 0 to 90, symmetry about both vertical planes
(quadrant); 0 to 180, bilateral symmetry about the C0-C180 plane; 90 to 270,
bilateral symmetry about the C90-C270 plane; 0 to a last angle above 180 and
up to 360, no symmetry (a last angle below 360 is joined to the 0 plane
periodically). Vertical (gamma) angles start at 0 or 90 and end at 90 or 180.

References
----------
IES (2019). ANSI/IES LM-63-19, Approved Method: IES Standard File Format for
the Electronic Transfer of Photometric Data and Related Information.
Illuminating Engineering Society.

IESNA (2002). ANSI/IESNA LM-63-02, IESNA Standard File Format for the
Electronic Transfer of Photometric Data and Related Information.

IESNA (1995). IESNA LM-63-1995, IESNA Standard File Format for Electronic
Transfer of Photometric Data and Related Information.
"""

from __future__ import annotations

import re

import numpy as np

from sim.errors import PhotometryError
from sim.photometry._text import (
    check_gamma,
    check_increasing,
    check_range,
    full_gamma_grid,
    read_text,
    same_angle,
    scale_values,
    show,
    split_lines,
    to_float,
    to_int,
)
from sim.photometry.table import IntensityTable, expand_symmetry

__all__ = ["IES_VERSIONS", "parse_ies", "read_ies"]

IES_VERSIONS = {
    "IESNA91": "IESNA:LM-63-1991",
    "IESNA:LM-63-1995": "IESNA:LM-63-1995",
    "IESNA:LM-63-2002": "IESNA:LM-63-2002",
    "IES:LM-63-2019": "IES:LM-63-2019",
}
"""First lines of the versions that have one, and the version each names."""

_FUTURE_USE = {"IESNA:LM-63-2002", "IES:LM-63-2019"}
_SEPARATOR = re.compile(r"[,\s]+")
_MAX_VERTICAL = 1801    # 0.1 degree over 0..180
_MAX_HORIZONTAL = 3601  # 0.1 degree over 0..360
_PHOTOMETRIC_TYPES = {1: "C", 2: "B", 3: "A"}


class _Tokens:
    """The numbers after the TILT line, each with its line number."""

    def __init__(self, lines: list[str], first_line: int, source: str):
        self.items: list[tuple[str, int]] = []
        for number, line in enumerate(lines[first_line - 1:], start=first_line):
            self.items.extend((t, number) for t in _SEPARATOR.split(line.strip()) if t)
        self.position = 0
        self.source = source
        self.last_line = len(lines)

    def next(self, what: str) -> tuple[str, int]:
        if self.position >= len(self.items):
            raise PhotometryError(self.source, self.last_line, what, "the end of the file")
        item = self.items[self.position]
        self.position += 1
        return item

    def number(self, what: str) -> tuple[float, int]:
        token, line = self.next(f"a number ({what})")
        return to_float(token, self.source, line, what), line

    def integer(self, what: str) -> tuple[int, int]:
        token, line = self.next(f"an integer ({what})")
        return to_int(token, self.source, line, what), line


def _header(lines: list[str], source: str):
    """Version, keywords and the line number of the TILT line."""
    first = lines[0].strip() if lines else ""
    if first in IES_VERSIONS:
        version, start = IES_VERSIONS[first], 2
    elif first.upper().startswith(("IESNA", "IES:")):
        raise PhotometryError(source, 1, f"a version line, one of {sorted(IES_VERSIONS)}",
                              show(first))
    else:
        version, start = "IESNA:LM-63-1986", 1
    keywords: dict[str, str] = {}
    labels: list[str] = []
    last_key = None
    for number in range(start, len(lines) + 1):
        text = lines[number - 1].strip()
        if text.startswith("TILT="):
            return version, keywords, labels, number
        if not text:
            continue
        if version == "IESNA:LM-63-1986":
            labels.append(text)
            continue
        match = re.fullmatch(r"\[([^\[\]]+)\]\s*(.*)", text)
        if not match:
            raise PhotometryError(source, number, "a keyword line '[KEYWORD] text' or the "
                                  "'TILT=' line", show(text))
        key, value = match.group(1).strip().upper(), match.group(2)
        if key == "MORE" and last_key is not None:
            keywords[last_key] += "\n" + value
        else:
            keywords[key] = value if key not in keywords else keywords[key] + "\n" + value
            last_key = key
    raise PhotometryError(source, max(len(lines), 1), "a 'TILT=' line before the photometric "
                          "data", "the end of the file")


def _symmetry(c: list[float], lines: list[int], source: str) -> str:
    first, last = c[0], c[-1]
    if same_angle(first, 0.0):
        if len(c) == 1:
            return "rotational"
        if same_angle(last, 90.0):
            return "quadrant"
        if same_angle(last, 180.0):
            return "C0-C180"
        if 180.0 < last <= 360.0 + 1e-6:
            return "none"
    elif same_angle(first, 90.0):
        if same_angle(last, 270.0) and len(c) > 1:
            return "C90-C270"
        raise PhotometryError(source, lines[-1], "a last horizontal angle of 270 after a first "
                              "of 90 (symmetry about the C90-C270 plane)", f"{last:g}")
    else:
        raise PhotometryError(source, lines[0], "a first horizontal angle of 0 or 90 degrees "
                              "(type C)", f"{first:g}")
    raise PhotometryError(source, lines[-1], "a last horizontal angle of 0 (rotational), 90 "
                          "(quadrant), 180 (bilateral) or above 180 up to 360 (none)",
                          f"{last:g}")


def parse_ies(text: str, source: str = "<ies>", method: str = "Fritsch-Carlson") \
        -> IntensityTable:
    """Read the text of an IES LM-63 file (type C) into an intensity table in cd.

    Parameters
    ----------
    text : str
        The file's text; CRLF, LF or CR line ends.
    source : str
        The file's name, for messages.
    method : str
        Interpolation method of the table.

    Returns
    -------
    IntensityTable
        C 0..360 and gamma 0..180, the symmetry expanded; ``header`` holds
        the keywords (or 1986 label lines), the lamp data and factors.

    Raises
    ------
    PhotometryError
        For any departure from the format, naming the file and the line.

    References
    ----------
    IES LM-63-2019; IESNA LM-63-2002; IESNA LM-63-1995.

    Examples
    --------
    >>> ies = '''IES:LM-63-2019
    ... [TEST] example
    ... TILT=NONE
    ... 1 -1 1 3 1 1 2 0 0 0
    ... 1 1 10
    ... 0 45 90
    ... 0
    ... 100 70.7107 0'''
    >>> table = parse_ies(ies)
    >>> table.symmetry, table.c_deg.tolist(), table.candela[0].tolist()
    ('rotational', [0.0, 360.0], [100.0, 70.7107, 0.0, 0.0])
    """
    lines = split_lines(text)
    version, keywords, labels, tilt_line = _header(lines, source)
    tilt = lines[tilt_line - 1].strip()[len("TILT="):].strip()
    if tilt != "NONE":
        raise PhotometryError(source, tilt_line, "TILT=NONE", show("TILT=" + tilt),
                              "lamp-tilt multipliers (TILT=INCLUDE or a tilt file) are not "
                              "supported: they depend on the tilt as installed")
    tokens = _Tokens(lines, tilt_line + 1, source)
    n_lamps, line = tokens.integer("number of lamps")
    check_range(n_lamps, 1, 10**6, source, line, "a number of lamps")
    lumens, line = tokens.number("lumens per lamp")
    if not (lumens > 0 or lumens == -1):
        raise PhotometryError(source, line, "lumens per lamp > 0, or -1 for absolute "
                              "photometry", f"{lumens:g}")
    multiplier, multiplier_line = tokens.number("candela multiplier")
    line = multiplier_line
    if not multiplier > 0:
        raise PhotometryError(source, line, "a candela multiplier > 0", f"{multiplier:g}")
    n_vertical, line = tokens.integer("number of vertical angles")
    check_range(n_vertical, 2, _MAX_VERTICAL, source, line, "a number of vertical angles")
    n_horizontal, line = tokens.integer("number of horizontal angles")
    check_range(n_horizontal, 1, _MAX_HORIZONTAL, source, line, "a number of horizontal angles")
    photometric_type, line = tokens.integer("photometric type")
    if photometric_type != 1:
        found = (f"{photometric_type} (type {_PHOTOMETRIC_TYPES[photometric_type]})"
                 if photometric_type in _PHOTOMETRIC_TYPES else str(photometric_type))
        raise PhotometryError(source, line, "photometric type 1 (type C)", found,
                              "types A and B are not supported")
    units, line = tokens.integer("units type")
    if units not in (1, 2):
        raise PhotometryError(source, line, "units type 1 (feet) or 2 (metres)", str(units))
    width, _ = tokens.number("width of the luminous opening")
    length, _ = tokens.number("length of the luminous opening")
    height, _ = tokens.number("height of the luminous opening")
    ballast, line = tokens.number("ballast factor")
    if not ballast > 0:
        raise PhotometryError(source, line, "a ballast factor > 0", f"{ballast:g}")
    second_name = "future use" if version in _FUTURE_USE else "ballast-lamp photometric factor"
    second, line = tokens.number(second_name)
    if version not in _FUTURE_USE and not second > 0:
        raise PhotometryError(source, line, "a ballast-lamp photometric factor > 0",
                              f"{second:g}")
    watts, line = tokens.number("input watts")
    if watts < 0:
        raise PhotometryError(source, line, "input watts >= 0", f"{watts:g}")

    gamma, gamma_lines = _angles(tokens, n_vertical, "vertical angle", 0.0, 180.0)
    first, last = check_gamma(gamma, gamma_lines, source)
    c, c_lines = _angles(tokens, n_horizontal, "horizontal angle", 0.0, 360.0)
    check_increasing(c, c_lines, source, "horizontal angles")
    symmetry = _symmetry(c, c_lines, source)

    values = np.empty(n_vertical * n_horizontal)
    for k in range(values.size):
        token, line = tokens.next(f"candela value {k + 1} of {values.size} "
                                  f"({n_horizontal} horizontal x {n_vertical} vertical angles)")
        values[k] = to_float(token, source, line, "candela value")
        if values[k] < 0:
            raise PhotometryError(source, line, "a candela value >= 0", show(token))
    if tokens.position < len(tokens.items):
        token, line = tokens.items[tokens.position]
        raise PhotometryError(source, line, f"the end of the file after the {values.size} "
                              "candela values", show(token))

    factor = multiplier * ballast * (1.0 if version in _FUTURE_USE else second)
    rows = scale_values(values, factor, source, multiplier_line,
                        "multiplier x ballast factor" + ("" if version in _FUTURE_USE else
                                                         " x ballast-lamp factor"))
    rows = rows.reshape(n_horizontal, n_vertical)
    c_stored = np.asarray(c)  # the ends snapped to the angles the checks matched
    ends = {"rotational": (0.0, 0.0), "quadrant": (0.0, 90.0), "C0-C180": (0.0, 180.0),
            "C90-C270": (90.0, 270.0), "none": (0.0, 360.0 if same_angle(c[-1], 360) else c[-1])}
    c_stored[0], c_stored[-1] = ends[symmetry]
    c_full, rows_full = expand_symmetry(c_stored, rows, symmetry)
    gamma_full, candela = full_gamma_grid(gamma, first, last, rows_full)
    header = {
        "keywords": dict(keywords), "labels": tuple(labels), "lamps": n_lamps,
        "lumens_per_lamp": None if lumens == -1 else lumens, "absolute_photometry": lumens == -1,
        "multiplier": multiplier, "ballast_factor": ballast, second_name.replace(" ", "_")
        .replace("-", "_"): second, "input_watts": watts, "units_type": units,
        "luminous_opening": (width, length, height),
    }
    return IntensityTable(c_full, gamma_full, candela, (first, last), symmetry, source,
                          version, header, method)


def _angles(tokens: _Tokens, count: int, what: str, low: float, high: float):
    angles, lines = [], []
    for k in range(count):
        value, line = tokens.number(f"{what} {k + 1} of {count}")
        check_range(value, low, high, tokens.source, line, f"a {what}", " degrees")
        angles.append(value)
        lines.append(line)
    return angles, lines


def read_ies(path, method: str = "Fritsch-Carlson") -> IntensityTable:
    """Read an IES LM-63 file from disk; see :func:`parse_ies`."""
    text, name = read_text(path)
    return parse_ies(text, name, method)
