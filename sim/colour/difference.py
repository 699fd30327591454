"""CIELAB against an explicit reference white, and colour differences: the one home.

Every ΔE, CIELAB and CIE 1976 u'v' of the project is taken here (a test,
``tests/sim/test_one_colour_difference.py``, fails when another module calls
colour-science's ``XYZ_to_Lab`` or ``delta_E`` itself, or composes a ΔE from XYZ).
The formulas are colour-science's (``XYZ_to_Lab``, ``delta_E``, ``xy_to_Luv_uv``);
this module fixes the conventions of the rig around them:

- the reference white is explicit: an illuminant name of the CIE 1931 2 degree
  observer (default ``D65``) or a chromaticity, at luminance ``Y_n``;
- :func:`normalise_to_Y100` scales every colour to Y = 100 first, as the
  study's relative colour does, so that a difference measures chromaticity
  alone (a meter's absolute reading in lx against a simulated relative
  colour); without it, colours are taken as given against a white of
  luminance ``Y_n`` in the same unit, and brightness counts too;
- :func:`relative_Lab` / :func:`relative_delta_E`: the study's relative colour
  (each scaled to Y = 100) against ``white``, as ``rig compare`` and ``rig tune``
  score it; NaN where a colour has no luminance;
- :func:`image_delta_E00`: per-pixel ΔE00 of two images against one white whose
  luminance is a number or a rule (:class:`PercentileWhite`);
- a relative ΔE*ab cannot see brightness (a pattern 30 % too dark scores 0), so it
  goes with :func:`illuminance_error` and :func:`delta_uv` (CIE 1976 u'v').

Near black CIELAB uses its linear segment (CIE 015:2018, eq. 8.5), which
colour-science implements; negative XYZ from noisy data stay finite there.
"""

from __future__ import annotations

from dataclasses import dataclass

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


def relative_Lab(XYZ, white="D65") -> np.ndarray:
    """CIELAB of (..., 3) colours each scaled to Y = 100, against ``white`` at Y = 100:
    the study's relative colour. NaN where Y is not positive (no light, no colour); use
    :func:`normalise_to_Y100` first where such a colour must be refused instead.

    Examples
    --------
    >>> import numpy as np
    >>> np.round(relative_Lab([[20.0, 20.0, 20.0], [2.0, 2.0, 2.0], [1.0, 0.0, 1.0]]), 2)
    array([[ 100.  ,    8.54,    5.61],
           [ 100.  ,    8.54,    5.61],
           [    nan,     nan,     nan]])
    """
    XYZ = np.asarray(XYZ, dtype=np.float64)
    Y = XYZ[..., 1:2]
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        scaled = np.where(Y > 0, XYZ / np.where(Y > 0, Y, 1.0) * 100.0, np.nan)
    return XYZ_to_Lab(scaled, white, 100.0)


def relative_delta_E(XYZ, reference, white="D65", method: str = "cie1976") -> np.ndarray:
    """ΔE of (..., 3) colours to ``reference`` (broadcast), each scaled to Y = 100 against
    ``white`` (:func:`relative_Lab`): chromaticity alone; NaN where either has no light."""
    return delta_E(relative_Lab(XYZ, white), relative_Lab(reference, white), method)


def delta_E_XYZ(XYZ_1, XYZ_2, white="D65", Y_n: float = 100.0,
                method: str = "cie1976") -> np.ndarray:
    """ΔE of (..., 3) colour pairs as given, against ``white`` of luminance ``Y_n`` in
    their unit (brightness counts)."""
    return delta_E(XYZ_to_Lab(XYZ_1, white, Y_n), XYZ_to_Lab(XYZ_2, white, Y_n), method)


@dataclass(frozen=True)
class PercentileWhite:
    """An image's CIELAB white luminance: this percentile of the *reference* image's
    luminance over the pixels compared (99: the brightest pixels that are not highlights)."""

    percentile: float = 99.0

    def luminance(self, reference_Y) -> float:
        values = np.asarray(reference_Y, dtype=np.float64).reshape(-1)
        values = values[np.isfinite(values)]
        return float(np.percentile(values, self.percentile)) if values.size else float("nan")


def image_delta_E00(XYZ, reference, white_Y: float | PercentileWhite,
                    white="D65") -> np.ndarray:
    """ΔE00 per pixel of (n, 3) (or (..., 3)) image XYZ against ``reference``, both
    against one white: chromaticity ``white``, luminance ``white_Y`` (a number in the
    images' unit, or a :class:`PercentileWhite` rule on the reference's luminance)."""
    reference = np.asarray(reference, dtype=np.float64)
    Y_n = white_Y.luminance(reference[..., 1]) if isinstance(white_Y, PercentileWhite) \
        else float(white_Y)
    if not (np.isfinite(Y_n) and Y_n > 0):
        raise ColourInputError(f"the CIELAB white's luminance {Y_n!r} (rule {white_Y!r}) is "
                               "not a positive number; give it explicitly")
    return delta_E_XYZ(XYZ, reference, white, Y_n, "ciede2000")


def uv_prime(XYZ) -> np.ndarray:
    """CIE 1976 UCS u', v' of (..., 3) XYZ (colour-science); NaN where X + 15 Y + 3 Z is
    not positive (no light: colour-science would give the default white's)."""
    XYZ = np.asarray(XYZ, dtype=np.float64)
    dark = ~(XYZ[..., 0] + 15 * XYZ[..., 1] + 3 * XYZ[..., 2] > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        uv = np.asarray(colour.xy_to_Luv_uv(colour.XYZ_to_xy(XYZ)), dtype=np.float64)
    return np.where(dark[..., None], np.nan, uv)


def delta_uv(XYZ_1, XYZ_2) -> np.ndarray:
    """Δu'v' (CIE 1976 UCS distance) of (..., 3) colour pairs: chromaticity, no white."""
    return np.linalg.norm(uv_prime(XYZ_1) - uv_prime(XYZ_2), axis=-1)


def illuminance_error(XYZ, reference) -> np.ndarray:
    """Relative illuminance (luminance) error ``Y / Y_ref - 1`` of (..., 3) colours
    against ``reference`` (broadcast); NaN where the reference's Y is not positive.

    Examples
    --------
    >>> round(float(illuminance_error([7.0, 7.0, 7.0], [10.0, 10.0, 10.0])), 12)
    -0.3
    """
    Y = np.asarray(XYZ, dtype=np.float64)[..., 1]
    Y_ref = np.asarray(reference, dtype=np.float64)[..., 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(Y_ref > 0, Y / np.where(Y_ref > 0, Y_ref, 1.0) - 1.0, np.nan)
