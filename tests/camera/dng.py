"""A tiny DNG written with tifffile, for reading camera raw files through rawpy (LibRaw).

An RGGB Bayer mosaic of 16-bit samples with the DNG tags LibRaw needs: DNGVersion,
CFARepeatPatternDim, CFAPattern, BlackLevel, WhiteLevel, ColorMatrix1, AsShotNeutral.
LibRaw refuses images under 22 pixels on a side, so the smallest is 24x24.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def bayer_mosaic(rgb_dn: np.ndarray) -> np.ndarray:
    """(2h, 2w) RGGB mosaic whose 2x2 block (i, j) holds pixel (i, j) of (h, w, 3) DN."""
    rgb_dn = np.asarray(rgb_dn, dtype=np.uint16)
    h, w, _ = rgb_dn.shape
    mosaic = np.empty((2 * h, 2 * w), dtype=np.uint16)
    mosaic[0::2, 0::2] = rgb_dn[..., 0]
    mosaic[0::2, 1::2] = rgb_dn[..., 1]
    mosaic[1::2, 0::2] = rgb_dn[..., 1]
    mosaic[1::2, 1::2] = rgb_dn[..., 2]
    return mosaic


def write_dng(path: Path, rgb_dn: np.ndarray, black: int = 64, white: int = 4095,
              as_shot_neutral=(0.5, 1.0, 0.8)) -> Path:
    """Write (h, w, 3) DN (black level included) as an RGGB DNG of (2h, 2w) samples."""
    import tifffile

    neutral = []
    for value in as_shot_neutral:
        neutral += [int(round(value * 10000)), 10000]
    identity = []
    for value in np.eye(3).ravel():
        identity += [int(value), 1]
    tags = [
        (33421, "H", 2, (2, 2), True),  # CFARepeatPatternDim
        (33422, "B", 4, (0, 1, 1, 2), True),  # CFAPattern: R G / G B
        (50706, "B", 4, (1, 4, 0, 0), True),  # DNGVersion
        (50707, "B", 4, (1, 1, 0, 0), True),  # DNGBackwardVersion
        (50708, "s", 0, "spectral-rig test camera", True),  # UniqueCameraModel
        (50710, "B", 3, (0, 1, 2), True),  # CFAPlaneColor
        (50711, "H", 1, 1, True),  # CFALayout: rectangular
        (50714, "H", 1, black, True),  # BlackLevel
        (50717, "H", 1, white, True),  # WhiteLevel
        (50721, "2i", 9, tuple(identity), True),  # ColorMatrix1
        (50728, "2I", 3, tuple(neutral), True),  # AsShotNeutral
        (50778, "H", 1, 21, True),  # CalibrationIlluminant1: D65
        (271, "s", 0, "spectral-rig", True),  # Make
        (272, "s", 0, "test", True),  # Model
    ]
    tifffile.imwrite(path, bayer_mosaic(rgb_dn), photometric=32803, subfiletype=0,
                     extratags=tags)
    return Path(path)
