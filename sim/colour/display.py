"""Colours for a display: sRGB without chromatic adaptation, its gamut, the spectral locus.

A light's colour is shown as the light looks, not as a white-balanced camera
would show it: XYZ goes to linear sRGB with colour-science's ``XYZ_to_RGB``
against the sRGB white itself, with no chromatic adaptation transform, so a
warm light looks warm. A chromaticity outside the sRGB triangle has a
negative linear component; callers mark it, never clip it silently.

References
----------
IEC 61966-2-1:1999, Multimedia systems and equipment - Colour measurement and
management - Part 2-1: Default RGB colour space - sRGB.
"""

from __future__ import annotations

import colour
import numpy as np

from sim.colour.datasets import cmfs_on
from sim.colour.grid import CANONICAL_GRID
from sim.colour.tristimulus import XYZ_to_xy

GAMUT_TOLERANCE = 1e-6
"""A linear component below -GAMUT_TOLERANCE (after scaling) is outside sRGB."""
SRGB_PRIMARIES_xy = np.asarray(colour.RGB_COLOURSPACES["sRGB"].primaries, dtype=np.float64)
"""(3, 2) chromaticities of the sRGB red, green and blue primaries."""


def spectral_locus_xy() -> np.ndarray:
    """(401, 2) chromaticity of the monochromatic stimuli 380..780 nm (CIE 1931 2°).

    >>> bool(abs(spectral_locus_xy()[520 - 380, 1] - 0.8338) < 1e-3)
    True
    """
    return XYZ_to_xy(cmfs_on(CANONICAL_GRID))


def XYZ_to_linear_sRGB(XYZ) -> np.ndarray:
    """(..., 3) linear sRGB of ``XYZ`` (any scale), without chromatic adaptation."""
    return colour.XYZ_to_RGB(np.asarray(XYZ, dtype=np.float64), "sRGB", illuminant=None,
                             chromatic_adaptation_transform=None, apply_cctf_encoding=False)


def outside_sRGB(XYZ) -> np.ndarray:
    """(...,) bool: the chromaticity of ``XYZ`` lies outside the sRGB gamut."""
    XYZ = np.asarray(XYZ, dtype=np.float64)
    rgb = XYZ_to_linear_sRGB(XYZ / XYZ[..., 1:2])
    return np.any(rgb < -GAMUT_TOLERANCE * np.abs(rgb).max(axis=-1, keepdims=True), axis=-1)


def pair_to_display(XYZ_a, XYZ_b) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Encoded sRGB (N, 2, 3) in 0..1 of (N, 3) pairs of colours shown side by side.

    Both of a pair are scaled to Y = 1, then together by the factor that brings their
    largest linear component to 1: the brightest the display can show them without
    changing their ratio. Returns ``(rgb, outside, linear)``: ``rgb`` has negative
    components clipped to 0 where ``outside`` (N, 2) is True, and only there;
    ``linear`` is the unclipped scaled linear sRGB.
    """
    XYZ = np.stack([XYZ_a, XYZ_b], axis=1).astype(np.float64)
    XYZ = XYZ / XYZ[..., 1:2]
    linear = XYZ_to_linear_sRGB(XYZ)
    linear = linear / linear.max(axis=(1, 2), keepdims=True)
    outside = np.any(linear < -GAMUT_TOLERANCE, axis=-1)
    shown = np.clip(linear, 0.0, 1.0)
    return colour.cctf_encoding(shown, function="sRGB"), outside, linear
