"""A strict reader of EULUMDAT (``.ldt``) files into an :class:`IntensityTable`.

EULUMDAT is line-based: every field on its own line, in this order
(Stockmar 1990, 1998), line numbers as in the file:

====  ==================================================================
1     company / data bank / version (text)
2     Ityp, type indicator: 0 .. 3
3     Isym, symmetry indicator: 0 .. 4
4     Mc, number of C planes in 0 .. 360 (1 .. 721)
5     Dc, distance between C planes in degrees (0: not equidistant)
6     Ng, number of intensities per C plane (2 .. 361)
7     Dg, distance between them in degrees (0: not equidistant)
8-12  report number, luminaire name, luminaire number, file name, date/user
13-21 dimensions of the luminaire and its luminous area, mm
22-25 DFF %, LORL %, conversion factor for luminous intensities, tilt
26    n, number of standard sets of lamps (1 .. 20)
then  per set, six lines: number of lamps (negative: absolute photometry),
      type, total luminous flux of the lamps in lm, colour temperature,
      colour rendering, wattage including ballast
then  10 direct ratios; the Mc C angles; the Ng gamma angles; the stored
      intensities in cd/klm, plane after plane; then only blank lines.
====  ==================================================================

Which C planes are stored (Mc1 .. Mc2, 1-based, in the format's terms):

- Isym 0, no symmetry: all Mc planes, C0 .. C(360 - Dc);
- Isym 1, rotational: one plane (C0);
- Isym 2, symmetric about C0-C180: Mc/2 + 1 planes, C0 .. C180;
- Isym 3, symmetric about C90-C270: Mc/2 + 1 planes from Mc1 = 3 Mc/4 + 1,
  i.e. **C270 .. C360 = C0 .. C90**, in that order;
- Isym 4, symmetric about both planes: Mc/4 + 1 planes, C0 .. C90.

Intensities are in cd per 1000 lm of lamp flux; in cd they are
``value * conversion factor * total lamp flux / 1000``, with the flux of the
chosen lamp set (the first unless told). An absolute-photometry file (the
DIAL / Lighting Analysts agreement of 2009: a negative number of lamps, the
luminaire's flux in the flux field, LORL 100 %) scales the same way.

A number is a plain decimal (``12``, ``-0.5``, ``1e3``); a decimal comma, two
numbers on one line, ``nan`` or ``inf`` are refused with the line. The C and
gamma angles must agree with Dc and Dg when those are not 0, and the C angles
with the symmetry (e.g. Isym 2 lists C180 at position Mc/2 + 1).

References
----------
Stockmar, A. W. (1990). EULUMDAT - ein Leuchtendatenformat fuer den
europaeischen Beleuchtungsplaner. Tagungsband Licht '90, 641-644.

Stockmar, A. W. (1998). EULUMDAT/2 - Extended version of a well established
luminaire data format. CIBSE National Lighting Conference, 353-362.
"""

from __future__ import annotations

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

__all__ = ["LDT_SYMMETRIES", "parse_ldt", "read_ldt"]

LDT_SYMMETRIES = {0: "none", 1: "rotational", 2: "C0-C180", 3: "C90-C270", 4: "quadrant"}
"""Isym and the symmetry it names (see :data:`sim.photometry.table.SYMMETRIES`)."""

_MAX_C_PLANES = 721
_MAX_GAMMA = 361
_MAX_LAMP_SETS = 20
_STEP_TOLERANCE_DEG = 1e-3
_DIMENSIONS = ("length/diameter of the luminaire (mm)", "width of the luminaire (mm)",
               "height of the luminaire (mm)", "length/diameter of the luminous area (mm)",
               "width of the luminous area (mm)", "height of the luminous area C0 (mm)",
               "height of the luminous area C90 (mm)", "height of the luminous area C180 (mm)",
               "height of the luminous area C270 (mm)")


class _Lines:
    """The file's lines, taken one field at a time with their numbers."""

    def __init__(self, text: str, source: str):
        self.lines = split_lines(text)
        self.next_line = 1
        self.source = source

    def take(self, what: str) -> tuple[str, int]:
        number = self.next_line
        if number > len(self.lines):
            raise PhotometryError(self.source, number, what, "the end of the file")
        self.next_line += 1
        return self.lines[number - 1], number

    def text(self) -> str:
        return self.take("a text line")[0].strip()

    def _token(self, what: str) -> tuple[str, int]:
        line, number = self.take(what)
        parts = line.split()
        if len(parts) != 1:
            found = "an empty line" if not parts else f"{len(parts)} values {show(line.strip())}"
            raise PhotometryError(self.source, number, f"{what}, one value on its line", found)
        return parts[0], number

    def number(self, what: str) -> tuple[float, int]:
        token, number = self._token(f"a number ({what})")
        return to_float(token, self.source, number, what), number

    def integer(self, what: str) -> tuple[int, int]:
        token, number = self._token(f"an integer ({what})")
        return to_int(token, self.source, number, what), number


def _check_steps(angles, lines, step, step_line, source, what):
    if step < 0:
        raise PhotometryError(source, step_line, f"a {what} step >= 0 degrees", f"{step:g}")
    if step == 0:
        return
    for k, (angle, line) in enumerate(zip(angles, lines, strict=True)):
        if abs(angle - k * step) > _STEP_TOLERANCE_DEG:
            raise PhotometryError(source, line, f"{what} angle {k + 1} = {k} x {step:g} = "
                                  f"{k * step:g} degrees (the step on line {step_line})",
                                  f"{angle:g}")


def _stored_planes(isym: int, mc: int, c, c_lines, source) -> np.ndarray:
    """Indices (0-based, in file order) of the C planes an Isym stores; checks the angles."""
    if isym == 0:
        return np.arange(mc)
    if isym == 1:
        return np.array([0])
    if isym == 2:
        index = np.arange(mc // 2 + 1)
        required = {mc // 2: 180.0}
    elif isym == 3:
        index = np.concatenate([np.arange(3 * mc // 4, mc), np.arange(mc // 4 + 1)])
        required = {mc // 4: 90.0, 3 * mc // 4: 270.0}
    else:
        index = np.arange(mc // 4 + 1)
        required = {mc // 4: 90.0}
    for k, angle in required.items():
        if not same_angle(c[k], angle):
            raise PhotometryError(source, c_lines[k], f"C angle {k + 1} = {angle:g} degrees "
                                  f"(a symmetry plane of Isym {isym} with Mc = {mc})",
                                  f"{c[k]:g}")
    return index


def parse_ldt(text: str, source: str = "<ldt>", lamp_set: int = 0,
              method: str = "Fritsch-Carlson") -> IntensityTable:
    """Read the text of an EULUMDAT file into an intensity table in cd.

    Parameters
    ----------
    text : str
        The file's text; CRLF, LF or CR line ends.
    source : str
        The file's name, for messages.
    lamp_set : int
        Which standard set of lamps (0-based) scales cd/klm to cd.
    method : str
        Interpolation method of the table.

    Returns
    -------
    IntensityTable
        C 0..360 and gamma 0..180 with the symmetry expanded, in cd;
        ``header`` holds the descriptive lines, lamp sets and factors.

    Raises
    ------
    PhotometryError
        For any departure from the format, naming the file and the line.

    References
    ----------
    Stockmar (1990); Stockmar (1998).

    Examples
    --------
    >>> from pathlib import Path
    >>> lines = (["Example", "1", "1", "1", "0", "3", "45", "", "", "", "", ""]
    ...          + ["0"] * 9 + ["100", "100", "1", "0", "1"]
    ...          + ["1", "LED", "2000", "3000K", "90", "20"] + ["0.5"] * 10
    ...          + ["0", "0", "45", "90", "500", "353.5534", "0"])
    >>> table = parse_ldt("\\r\\n".join(lines))
    >>> table.symmetry, table.candela[0].tolist()   # 500 cd/klm x 2000 lm / 1000
    ('rotational', [1000.0, 707.1068, 0.0, 0.0])
    """
    f = _Lines(text, source)
    company = f.text()
    ityp, line = f.integer("Ityp, type indicator")
    check_range(ityp, 0, 3, source, line, "Ityp")
    isym, isym_line = f.integer("Isym, symmetry indicator")
    check_range(isym, 0, 4, source, isym_line, "Isym")
    mc, mc_line = f.integer("Mc, number of C planes")
    check_range(mc, 1, _MAX_C_PLANES, source, mc_line, "Mc")
    divisor = {2: 2, 3: 4, 4: 4}.get(isym, 1)
    if mc % divisor:
        raise PhotometryError(source, mc_line, f"Mc a multiple of {divisor} for Isym {isym}",
                              str(mc))
    dc, dc_line = f.number("Dc, distance between C planes")
    ng, ng_line = f.integer("Ng, number of intensities per C plane")
    check_range(ng, 2, _MAX_GAMMA, source, ng_line, "Ng")
    dg, dg_line = f.number("Dg, distance between gamma angles")
    descriptive = {key: f.text() for key in ("report_number", "luminaire_name",
                                             "luminaire_number", "file_name", "date_user")}
    dimensions = tuple(f.number(what)[0] for what in _DIMENSIONS)
    dff, _ = f.number("DFF, downward flux fraction (%)")
    lorl, _ = f.number("LORL, light output ratio (%)")
    conversion, line = f.number("conversion factor for luminous intensities")
    if not conversion > 0:
        raise PhotometryError(source, line, "a conversion factor > 0", f"{conversion:g}")
    tilt, _ = f.number("tilt of the luminaire during measurement")
    n_sets, sets_line = f.integer("number of standard sets of lamps")
    check_range(n_sets, 1, _MAX_LAMP_SETS, source, sets_line, "a number of lamp sets")
    sets = []
    for k in range(n_sets):
        lamps, _ = f.integer(f"number of lamps of set {k + 1}")
        kind = f.text()
        flux, flux_line = f.number(f"total luminous flux of the lamps of set {k + 1} (lm)")
        if not flux > 0:
            raise PhotometryError(source, flux_line, f"a total luminous flux of set {k + 1} > 0 "
                                  "lm", f"{flux:g}")
        colour, rendering = f.text(), f.text()
        watts, _ = f.number(f"wattage of set {k + 1} including ballast (W)")
        sets.append({"lamps": lamps, "type": kind, "flux_lm": flux, "colour": colour,
                     "colour_rendering": rendering, "watts": watts, "flux_line": flux_line})
    if not 0 <= lamp_set < n_sets:
        raise PhotometryError(source, sets_line, f"a lamp set below {n_sets} (the file's count)",
                              f"lamp_set={lamp_set}")
    direct_ratios = tuple(f.number(f"direct ratio {k + 1} of 10")[0] for k in range(10))

    c, c_lines = _angle_lines(f, mc, "C", 0.0, 360.0)
    if not same_angle(c[0], 0.0):
        raise PhotometryError(source, c_lines[0], "a first C angle of 0 degrees", f"{c[0]:g}")
    if mc > 1 and not c[-1] < 360.0:
        raise PhotometryError(source, c_lines[-1], "C angles below 360 degrees (C360 is C0)",
                              f"{c[-1]:g}")
    check_increasing(c, c_lines, source, "C angles")
    _check_steps(c, c_lines, dc, dc_line, source, "C")
    gamma, g_lines = _angle_lines(f, ng, "gamma", 0.0, 180.0)
    first, last = check_gamma(gamma, g_lines, source)
    _check_steps([g - gamma[0] for g in gamma], g_lines, dg, dg_line, source, "gamma")

    planes = _stored_planes(isym, mc, c, c_lines, source)
    values = np.empty((planes.size, ng))
    for p, plane in enumerate(planes):
        for k in range(ng):
            value, line = f.number(f"luminous intensity (cd/klm) at C {c[plane]:g}, "
                                   f"gamma {gamma[k]:g}")
            if value < 0:
                raise PhotometryError(source, line, "a luminous intensity >= 0", f"{value:g}")
            values[p, k] = value
    for number in range(f.next_line, len(f.lines) + 1):
        if f.lines[number - 1].strip():
            raise PhotometryError(source, number, f"the end of the file after the "
                                  f"{values.size} luminous intensities",
                                  show(f.lines[number - 1].strip()))

    chosen = sets[lamp_set]
    scale = conversion * chosen["flux_lm"] / 1000.0
    c_stored = np.asarray(c)[planes]
    c_stored[np.isclose(c_stored, 0.0, rtol=0, atol=1e-6)] = 0.0
    symmetry = LDT_SYMMETRIES[isym]
    scaled = scale_values(values, scale, source, chosen["flux_line"],
                          "conversion factor x lamp flux / 1000")
    c_full, rows = expand_symmetry(c_stored, scaled, symmetry)
    if symmetry != "rotational" and (c_full.size - 1 != mc or
                                     np.max(np.abs(c_full[:-1] - np.asarray(c))) > 1e-4):
        bad = next((k for k in range(mc) if k >= c_full.size - 1
                    or abs(c_full[k] - c[k]) > 1e-4), mc - 1)
        raise PhotometryError(source, c_lines[bad], f"C angles symmetric as Isym {isym} makes "
                              "them (the mirror images of the stored planes)", f"{c[bad]:g}")
    gamma_full, candela = full_gamma_grid(gamma, first, last, rows)
    for s in sets:
        s.pop("flux_line")
    header = {
        "company": company, "ityp": ityp, "isym": isym, "mc": mc, "dc": dc, "ng": ng, "dg": dg,
        **descriptive, "dimensions_mm": dimensions, "dff_percent": dff, "lorl_percent": lorl,
        "conversion_factor": conversion, "tilt_deg": tilt, "lamp_sets": tuple(sets),
        "lamp_set": lamp_set, "absolute_photometry": chosen["lamps"] < 0,
        "direct_ratios": direct_ratios,
    }
    return IntensityTable(c_full, gamma_full, candela, (first, last), symmetry, source,
                          "EULUMDAT", header, method)


def _angle_lines(f: _Lines, count: int, what: str, low: float, high: float):
    angles, lines = [], []
    for k in range(count):
        value, line = f.number(f"{what} angle {k + 1} of {count}")
        check_range(value, low, high, f.source, line, f"a {what} angle", " degrees")
        angles.append(value)
        lines.append(line)
    return angles, lines


def read_ldt(path, lamp_set: int = 0, method: str = "Fritsch-Carlson") -> IntensityTable:
    """Read an EULUMDAT file from disk; see :func:`parse_ldt`."""
    text, name = read_text(path)
    return parse_ldt(text, name, lamp_set, method)
