"""Photometric files in, a luminous intensity table I(C, gamma) in cd out.

Readers of IES LM-63 (1986, 1991, 1995, 2002, 2019) and EULUMDAT files of
type C photometry, every symmetry of both, into one :class:`IntensityTable`
on a full grid (C 0..360, gamma 0..180), interpolated by a monotone cubic
(periodic in C) and integrated to its luminous flux; the photometric angles
of local directions and a luminaire's orientation in a scene (``aim``,
``rotate_deg``). As colour-science keeps its readers in ``colour.io``: text
in, a table out, no device, database or CLI. See ``docs/photometry.md``.

Examples
--------
>>> from sim.photometry import parse_ies
>>> table = parse_ies("IES:LM-63-2019\\nTILT=NONE\\n1 -1 1 3 1 1 2 0 0 0\\n1 1 0\\n"
...                   "0 45 90\\n0\\n100 70.71067811865476 0\\n")
>>> round(float(table.intensity_cd([0, 0, -1])), 6)   # straight down
100.0
"""

from sim.errors import PhotometryError
from sim.photometry.geometry import (
    Orientation,
    aim_to_rotation,
    c_gamma_to_direction,
    direction_to_c_gamma,
)
from sim.photometry.ies import IES_VERSIONS, parse_ies, read_ies
from sim.photometry.interpolation import TABLE_INTERPOLATION_METHODS, table_interpolator
from sim.photometry.ldt import LDT_SYMMETRIES, parse_ldt, read_ldt
from sim.photometry.placement import PlacedLuminaire, axis_irradiance_to_intensity
from sim.photometry.readers import PHOTOMETRY_READERS, read_photometry
from sim.photometry.table import SYMMETRIES, IntensityTable, expand_symmetry

__all__ = [
    "IES_VERSIONS",
    "LDT_SYMMETRIES",
    "PHOTOMETRY_READERS",
    "SYMMETRIES",
    "TABLE_INTERPOLATION_METHODS",
    "IntensityTable",
    "Orientation",
    "PhotometryError",
    "PlacedLuminaire",
    "aim_to_rotation",
    "axis_irradiance_to_intensity",
    "c_gamma_to_direction",
    "direction_to_c_gamma",
    "expand_symmetry",
    "parse_ies",
    "parse_ldt",
    "read_ies",
    "read_ldt",
    "read_photometry",
    "table_interpolator",
]
