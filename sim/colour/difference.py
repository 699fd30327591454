"""CIELAB against an explicit reference white, and colour differences.

The formulas are colour-science's (``XYZ_to_Lab``, ``delta_E``); this module
fixes the conventions of the rig around them:

- the reference white is explicit: an illuminant name of the CIE 1931 2 degree
  observer (default ``D65``) or a chromaticity, at luminance ``Y_n``;
- :func:`normalise_to_Y100` scales every colour to Y = 100 first, as the
  study's relative colour does, so that a difference measures chromaticity
  alone (a meter's absolute reading in lx against a simulated relative
  colour); without it, colours are taken as given against a white of
  luminance ``Y_n`` in the same unit, and brightness counts too.

Near black CIELAB uses its linear segment (CIE 015:2018, eq. 8.5), which
colour-science implements; negative XYZ from noisy data stay finite there.
"""

from __future__ import annotations

import colour
import numpy as np

from sim.colour.datasets import white_xy
from sim.errors import ColourInputError, UndefinedColourError, describe_rows

DELTA_E_METHODS = {"cie1976": "CIE 1976", "ciede2000": "CIE 2000"}
"""The rig's names for colour-science's methods: ΔE*ab (CIE 1976) and ΔE00."""


def normalise_to_Y100(XYZ, names=None) -> np.ndarray:
    """Scale each (N, 3) colour to Y = 100; refuse Y <= 0, where the scale has no value."""
    XYZ = np.asarray(XYZ, dtype=np.float64)
    Y = XYZ[..., 1:2]
    bad = np.flatnonzero(~(Y[..., 0] > 0))
    if bad.size:
        raise UndefinedColourError(
            f"cannot normalise to Y = 100: Y is not positive for {describe_rows(bad, names)}",
            bad,
        )
    with np.errstate(over="ignore"):  # divide first: Y may be subnormal or near 1e308
        scaled = XYZ / Y * 100.0
    bad = np.flatnonzero(~np.isfinite(scaled).all(axis=-1).reshape(-1))
    if bad.size:
        raise UndefinedColourError(
            f"cannot normalise to Y = 100: X or Z is more than 1e306 times Y for "
            f"{describe_rows(bad, names)}; such a colour has no chromaticity to compare", bad)
    return scaled


def XYZ_to_Lab(XYZ, white="D65", Y_n: float = 100.0) -> np.ndarray:
    """CIE 1976 L*a*b* of (..., 3) XYZ against ``white`` of luminance ``Y_n``.

    Parameters
    ----------
    XYZ : (..., 3) tristimulus values in the unit of ``Y_n``.
    white : illuminant name, ``"x,y"`` or an (x, y) pair; see
        :func:`sim.colour.datasets.white_xy`.
    Y_n : luminance of the reference white.

    Returns
    -------
    (..., 3) L* (0-100 for colours not brighter than the white), a*, b*.

    References
    ----------
    CIE 015:2018 Colorimetry, 4th ed., section 8.2.1.

    Examples
    --------
    >>> import numpy as np
    >>> from sim.colour.datasets import white_XYZ
    >>> np.round(XYZ_to_Lab(white_XYZ("D65")), 6).tolist()
    [100.0, 0.0, 0.0]
    >>> np.round(XYZ_to_Lab([20.0, 20.0, 20.0]), 2).tolist()
    [51.84, 4.99, 3.28]
    """
    if not 0 < Y_n < float("inf"):
        raise ColourInputError(f"Y_n = {Y_n}: the white's luminance must be a positive, "
                               "finite number")
    return colour.XYZ_to_Lab(np.asarray(XYZ, dtype=np.float64) / Y_n, illuminant=white_xy(white))


def delta_E(Lab_1, Lab_2, method: str = "cie1976") -> np.ndarray:
    """Colour difference of (..., 3) Lab pairs; ``method`` from :data:`DELTA_E_METHODS`.

    Examples
    --------
    >>> float(delta_E([50.0, 0.0, 0.0], [50.0, 3.0, 4.0]))
    5.0
    """
    if method not in DELTA_E_METHODS:
        raise ColourInputError(f"delta E method {method!r}: allowed are "
                               f"{', '.join(DELTA_E_METHODS)}")
    return np.asarray(colour.delta_E(Lab_1, Lab_2, method=DELTA_E_METHODS[method]))
