"""Reference data on a spectral grid: CIE 1931 2 degree CMFs, illuminants, whites.

The data themselves come from colour-science's datasets (CIE 015:2018 tables,
1 nm); this module only cuts them to a grid. Coarser grids take every n-th
1 nm sample, which is how a 5 nm or 10 nm instrument table is formed from the
1 nm table in CIE 015.
"""

from __future__ import annotations

from functools import lru_cache

import colour
import numpy as np

from sim.colour.grid import CANONICAL_GRID, SpectralGrid
from sim.errors import SpectrumError

OBSERVER = "CIE 1931 2 Degree Standard Observer"
K_M_LM_PER_W = 683.0
"""Maximum luminous efficacy for photopic vision, lm/W (CIE 015:2018, 7.1)."""


def _on_grid(values_1nm: np.ndarray, start_1nm: float, grid: SpectralGrid) -> np.ndarray:
    wavelengths = grid.wavelengths_nm
    index = np.rint(wavelengths - start_1nm).astype(int)
    if np.any(np.abs(wavelengths - np.rint(wavelengths)) > 1e-9) or index[0] < 0 or (
        index[-1] >= values_1nm.shape[0]
    ):
        raise SpectrumError(
            f"grid {grid.start_nm:g}-{grid.end_nm:g} nm step {grid.step_nm:g}: reference data "
            "exist on whole nanometres only"
        )
    return values_1nm[index]


@lru_cache(maxsize=16)
def cmfs_on(grid: SpectralGrid = CANONICAL_GRID) -> np.ndarray:
    """(W, 3) float64 colour-matching functions xbar, ybar, zbar on ``grid``."""
    cmfs = colour.MSDS_CMFS[OBSERVER]
    out = _on_grid(np.asarray(cmfs.values), cmfs.shape.start, grid)
    out.setflags(write=False)
    return out


@lru_cache(maxsize=32)
def illuminant_on(name: str, grid: SpectralGrid = CANONICAL_GRID) -> np.ndarray:
    """(W,) relative spectral power of a CIE illuminant (``A``, ``D65``...) on ``grid``."""
    if name not in colour.SDS_ILLUMINANTS:
        raise SpectrumError(
            f"illuminant {name!r}: allowed are {', '.join(sorted(colour.SDS_ILLUMINANTS))}"
        )
    sd = colour.SDS_ILLUMINANTS[name].copy().align(colour.SpectralShape(360, 830, 1))
    out = _on_grid(np.asarray(sd.values), 360.0, grid)
    out.setflags(write=False)
    return out


def white_names() -> list[str]:
    return sorted(colour.CCS_ILLUMINANTS[OBSERVER])


def white_xy(white) -> np.ndarray:
    """Chromaticity (x, y) of a reference white.

    ``white`` is an illuminant name of the CIE 1931 2 degree observer (``D65``,
    ``A``, ...), a string ``"x,y"``, or a pair of numbers.
    """
    if isinstance(white, str):
        return _named_white_xy(white).copy()
    return _checked_xy(np.asarray(white, dtype=np.float64).reshape(-1), white)


@lru_cache(maxsize=64)
def _named_white_xy(white: str) -> np.ndarray:
    # cached: colour-science's case-insensitive mapping slugifies every key on each lookup
    table = colour.CCS_ILLUMINANTS[OBSERVER]
    if white in table:
        return np.asarray(table[white], dtype=np.float64)
    try:
        xy = np.array([float(p) for p in white.split(",")])
    except ValueError:
        xy = np.array([])
    if xy.size != 2:
        raise SpectrumError(
            f"white {white!r}: allowed are an illuminant name ({', '.join(white_names())}) "
            "or a chromaticity 'x,y'"
        )
    return _checked_xy(xy, white)


def _checked_xy(xy: np.ndarray, white) -> np.ndarray:
    if xy.size != 2 or not np.all(np.isfinite(xy)) or np.any(xy <= 0) or xy.sum() >= 1:
        raise SpectrumError(f"white {white!r}: x and y must be positive with x + y < 1")
    return xy


def white_XYZ(white="D65", Y_n: float = 100.0) -> np.ndarray:
    """(3,) tristimulus values of the reference white scaled to luminance ``Y_n``."""
    x, y = white_xy(white)
    return np.array([x / y, 1.0, (1.0 - x - y) / y]) * Y_n
