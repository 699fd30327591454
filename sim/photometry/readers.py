"""One entry point for photometric files: :func:`read_photometry`, by file suffix.

The readers sit in a registry, :data:`PHOTOMETRY_READERS`, keyed by format;
the format comes from the suffix (``.ies``, ``.ldt``, any case) unless
``file_format`` names it.
"""

from __future__ import annotations

from pathlib import Path

from sim.errors import PhotometryError
from sim.photometry.ies import read_ies
from sim.photometry.ldt import read_ldt
from sim.photometry.table import IntensityTable

__all__ = ["PHOTOMETRY_READERS", "read_photometry"]

PHOTOMETRY_READERS = {"IES": read_ies, "EULUMDAT": read_ldt}
"""Readers by format name; each takes ``(path, method=...)`` and returns an IntensityTable."""

_SUFFIXES = {".ies": "IES", ".ldt": "EULUMDAT"}


def read_photometry(path, file_format: str | None = None,
                    method: str = "Fritsch-Carlson") -> IntensityTable:
    """Read an IES LM-63 or EULUMDAT file into an intensity table in cd.

    Parameters
    ----------
    path : str or Path
        The file; ``.ies`` or ``.ldt`` unless ``file_format`` is given.
    file_format : str, optional
        ``"IES"`` or ``"EULUMDAT"``, overriding the suffix.
    method : str
        Interpolation method of the table (see
        :data:`~sim.photometry.interpolation.TABLE_INTERPOLATION_METHODS`).

    Returns
    -------
    IntensityTable

    Raises
    ------
    PhotometryError
        An unknown format, or a file that the reader refuses (with its line).
    """
    path = Path(path)
    name = file_format or _SUFFIXES.get(path.suffix.lower())
    if name not in PHOTOMETRY_READERS:
        found = repr(file_format) if file_format else f"the suffix {path.suffix!r}"
        raise PhotometryError(str(path), None, "an .ies or .ldt file, or file_format one of "
                              f"{sorted(PHOTOMETRY_READERS)}", found)
    return PHOTOMETRY_READERS[name](path, method=method)
