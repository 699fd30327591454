"""Synthetic scenes for the camera tests: a ColorChecker of flat patches under a CIE
illuminant, as spectral radiance, its XYZ render (OpenEXR) and its virtual photograph."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.camera.sensor import chart_reflectances, cie_1931_observer
from sim.colour.datasets import illuminant_on

ROWS, COLS = 4, 6
"""The chart's layout: 24 patches, row by row in colour-science's order."""


def chart_radiance(illuminant: str = "D65", white_cd_m2: float = 100.0) -> np.ndarray:
    """(24, W) spectral radiance W/(m^2 sr nm) of the patches of a Lambertian chart lit so
    that a perfect white would have luminance ``white_cd_m2``."""
    _, reflectances = chart_reflectances()
    spectrum = np.asarray(illuminant_on(illuminant))
    white_Y = cie_1931_observer().integrate(spectrum)[1]
    return reflectances * spectrum * (white_cd_m2 / white_Y)


def tile(values, pixels: int = 8, rows: int = ROWS, cols: int = COLS) -> np.ndarray:
    """(rows * pixels, cols * pixels, C) image of flat patches from (rows * cols, C) values."""
    values = np.asarray(values)
    grid = values.reshape(rows, cols, -1)
    return np.repeat(np.repeat(grid, pixels, axis=0), pixels, axis=1)


def write_exr(path: Path, image, channels: str = "XYZ", header: dict | None = None) -> Path:
    import OpenEXR

    image = np.ascontiguousarray(image, dtype=np.float32)
    head = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    head.update(header or {})
    data = {name: np.ascontiguousarray(image[..., i]) for i, name in enumerate(channels)}
    with OpenEXR.File(head, data) as out:
        out.write(str(path))
    return Path(path)
