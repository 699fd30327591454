"""A render set against a photograph: sizes aligned, a region, the brightness ratio, ΔE00
per pixel, and both shown on a display. Pure computation on (H, W, 3) arrays.

Rules (stated in ``docs/photographs.md`` too):

- **Alignment** (:func:`align`): images of one size are taken as they are. Otherwise their
  aspect ratios must agree within one pixel of the smaller image (the larger, scaled to
  the smaller's width, has the smaller's height within one pixel) and the larger must be
  at least as large on both axes; the larger is then **area-averaged** down to the
  smaller (each output pixel the overlap-weighted mean of the input pixels it covers;
  exact block means for whole factors). An output pixel that covers any non-finite or
  clipped input pixel is itself non-finite or clipped. Anything else is an
  :class:`ImageComparisonError` naming both sizes.
- **Valid pixels**: finite in both images and not clipped in the photograph.
- **Region** (:func:`automatic_region`): without a given rectangle, the valid pixels that
  both images expose well: render luminance and photograph luminance both positive, and
  each between its own 5th and 95th percentile over the valid pixels (the brightest
  percentiles hold the luminaire and highlights, the darkest hold noise). A given
  rectangle ``x0, y0, x1, y1`` (pixels of the aligned image, ``x1`` and ``y1`` exclusive)
  keeps its valid pixels with positive luminance in both. Fewer than
  :data:`MIN_REGION_PIXELS` is an error.
- **Brightness ratio**: the median over the region of photo Y / render Y, per pixel.
- **ΔE00 map**: CIELAB of the render and of the photograph divided by the brightness
  ratio (so the map shows colour and the *distribution* of light, while the ratio
  reports overall brightness; ``absolute=True`` skips the division), both against one
  white: chromaticity ``white`` (D65 by default), luminance ``Y_n`` (by default the 99th
  percentile of the render's luminance over the valid pixels). Invalid pixels are NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import colour
import numpy as np

from sim.camera.sensor import ChartFit, camera_signal_to_XYZ, tone_curve
from sim.colour.datasets import white_xy
from sim.colour.difference import PercentileWhite, image_delta_E00
from sim.errors import SimError

MIN_REGION_PIXELS = 16
AUTO_PERCENTILES = (5.0, 95.0)
WHITE_PERCENTILE = 99.0
SPACES = ("camera", "XYZ", "sRGB")


class ImageComparisonError(SimError, ValueError):
    """Images that cannot be compared (sizes, an empty region...): bad input, exit 2."""


def describe_size(shape) -> str:
    return f"{shape[1]}x{shape[0]} (width x height)"


def alignment_rule(shape_a, shape_b, names=("the render", "the photograph")) -> str:
    """How images of these shapes are aligned, in words; an error if they cannot be."""
    (ha, wa), (hb, wb) = shape_a[:2], shape_b[:2]
    if (ha, wa) == (hb, wb):
        return f"same size, {describe_size(shape_a)}: taken as they are"
    big, small = ((0, (ha, wa)), (1, (hb, wb))) if ha * wa >= hb * wb else \
        ((1, (hb, wb)), (0, (ha, wa)))
    (i_big, (hB, wB)), (i_small, (hs, ws)) = big, small
    same_aspect = abs(hB * ws / wB - hs) <= 1.0 and abs(wB * hs / hB - ws) <= 1.0
    if not same_aspect or hB < hs or wB < ws:
        raise ImageComparisonError(
            f"{names[0]} is {describe_size(shape_a)} and {names[1]} is "
            f"{describe_size(shape_b)}: their aspect ratios ({wa / ha:.4f} and "
            f"{wb / hb:.4f}) differ by more than one pixel of the smaller, so they cannot "
            "be aligned; crop one to the other's framing")
    return (f"{names[i_big]} ({describe_size((hB, wB))}) area-averaged down to "
            f"{names[i_small]}'s {describe_size((hs, ws))}")


def area_matrix(n_in: int, n_out: int) -> np.ndarray:
    """(n_out, n_in) weights: output pixel i is the overlap-weighted mean of the input
    pixels covering [i, i + 1) * n_in / n_out.

    >>> area_matrix(4, 2).tolist()
    [[0.5, 0.5, 0.0, 0.0], [0.0, 0.0, 0.5, 0.5]]
    """
    scale = n_in / n_out
    lo = np.arange(n_out)[:, np.newaxis] * scale
    p = np.arange(n_in)[np.newaxis, :]
    overlap = np.clip(np.minimum(p + 1, lo + scale) - np.maximum(p, lo), 0.0, None)
    return overlap / scale


def area_average(image, height: int, width: int) -> np.ndarray:
    """(height, width, ...) area average of (H, W, ...) ``image``; a non-finite input makes
    every output pixel it touches NaN."""
    image = np.asarray(image, dtype=np.float64)
    H, W = image.shape[:2]
    if (H, W) == (height, width):
        return image.copy()
    rows, cols = area_matrix(H, height), area_matrix(W, width)
    bad = ~np.isfinite(image)
    out = _separable(rows, np.where(bad, 0.0, image), cols)
    if bad.any():
        out[_separable(rows, bad.astype(np.float64), cols) > 0] = np.nan
    return out


def _separable(rows: np.ndarray, image: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """``rows @ image @ cols.T`` on the first two axes, as two BLAS products."""
    H, W = image.shape[:2]
    h, w, rest = rows.shape[0], cols.shape[0], image.shape[2:]
    step = (rows @ image.reshape(H, -1)).reshape(h, W, -1)  # (h, W, C)
    step = np.ascontiguousarray(step.transpose(0, 2, 1)).reshape(-1, W)  # (h * C, W)
    out = (step @ cols.T).reshape(h, -1, w).transpose(0, 2, 1)  # (h, w, C)
    return np.ascontiguousarray(out).reshape(h, w, *rest)


def align(render, photo, clipped, names=("the render", "the photograph")):
    """Render (H, W, 3), photo (H', W', 3) and the photo's clipped mask (H', W') brought to
    one size (the rule of the module docstring). Returns ``(render, photo, clipped, rule)``."""
    render, photo = np.asarray(render, dtype=np.float64), np.asarray(photo, dtype=np.float64)
    rule = alignment_rule(render.shape, photo.shape, names)
    height = min(render.shape[0], photo.shape[0])
    width = min(render.shape[1], photo.shape[1])
    if render.shape[:2] != (height, width):
        render = area_average(render, height, width)
    if photo.shape[:2] != (height, width):
        photo = area_average(photo, height, width)
        clipped = area_average(np.asarray(clipped, dtype=np.float64), height, width) > 0
    return render, photo, np.asarray(clipped, dtype=bool), rule


def photo_to_XYZ(values, space: str, fit: ChartFit | None) -> np.ndarray:
    """(H, W, 3) XYZ of a photograph in ``space``: camera signal through the chart fit,
    XYZ as it is, linear sRGB through the IEC 61966-2-1 matrix (no adaptation)."""
    values = np.asarray(values, dtype=np.float64)
    if space == "camera":
        if fit is None:
            raise ImageComparisonError("a photograph in camera RGB needs the camera's chart fit")
        return camera_signal_to_XYZ(values, fit)
    if space == "XYZ":
        return values
    if space == "sRGB":
        matrix = np.asarray(colour.RGB_COLOURSPACES["sRGB"].matrix_RGB_to_XYZ)
        return values @ matrix.T
    raise ImageComparisonError(f"photo space {space!r}: allowed are {', '.join(SPACES)}")


def valid_pixels(render_XYZ, photo_XYZ, clipped) -> np.ndarray:
    return (np.isfinite(render_XYZ).all(axis=-1) & np.isfinite(photo_XYZ).all(axis=-1)
            & ~np.asarray(clipped, dtype=bool))


def parse_region(text: str, shape, option: str = "--region") -> tuple[int, int, int, int]:
    """``x0,y0,x1,y1`` in pixels of an image of ``shape``; x1, y1 exclusive."""
    try:
        x0, y0, x1, y1 = (int(part) for part in text.split(","))
    except ValueError:
        raise ImageComparisonError(f"{option} {text!r}: expected four whole numbers "
                                   "x0,y0,x1,y1 (pixels; x1, y1 exclusive)") from None
    height, width = shape[:2]
    if not (0 <= x0 < x1 <= width and 0 <= y0 < y1 <= height):
        raise ImageComparisonError(
            f"{option} {text}: must satisfy 0 <= x0 < x1 <= {width} and 0 <= y0 < y1 <= "
            f"{height} on the aligned image of {describe_size(shape)}")
    return x0, y0, x1, y1


def automatic_region(render_Y, photo_Y, valid,
                     percentiles: tuple[float, float] = AUTO_PERCENTILES) -> np.ndarray:
    """(H, W) bool: the well-exposed pixels of the module docstring's rule."""
    candidates = valid & (render_Y > 0) & (photo_Y > 0)
    if not candidates.any():
        return candidates
    lo_r, hi_r = np.percentile(render_Y[candidates], percentiles)
    lo_p, hi_p = np.percentile(photo_Y[candidates], percentiles)
    return (candidates & (render_Y >= lo_r) & (render_Y <= hi_r)
            & (photo_Y >= lo_p) & (photo_Y <= hi_p))


def rectangle_region(rectangle, render_Y, photo_Y, valid) -> np.ndarray:
    x0, y0, x1, y1 = rectangle
    inside = np.zeros(valid.shape, dtype=bool)
    inside[y0:y1, x0:x1] = True
    return inside & valid & (render_Y > 0) & (photo_Y > 0)


def statistics(values) -> dict:
    values = np.asarray(values, dtype=np.float64)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return {"n": 0, "mean": None, "median": None, "p95": None, "max": None}
    return {"n": int(values.size), "mean": float(values.mean()),
            "median": float(np.median(values)), "p95": float(np.percentile(values, 95)),
            "max": float(values.max())}


@dataclass(frozen=True, eq=False)
class ImageComparison:
    render_XYZ: np.ndarray
    photo_XYZ: np.ndarray
    """The photograph's XYZ divided by the brightness ratio (unless absolute)."""
    valid: np.ndarray
    region: np.ndarray
    rectangle: tuple[int, int, int, int] | None
    brightness_ratio: float
    delta_E00: np.ndarray
    """(H, W), NaN where not valid."""
    white_xy: np.ndarray
    white_Y: float
    alignment: str
    absolute: bool

    def summary(self) -> dict:
        region = self.rectangle if self.rectangle is not None else "automatic"
        return {
            "alignment": self.alignment,
            "size": {"width": int(self.valid.shape[1]), "height": int(self.valid.shape[0])},
            "region": {"rule": region if region == "automatic" else "rectangle",
                       "rectangle_x0_y0_x1_y1": (list(self.rectangle)
                                                 if self.rectangle is not None else None),
                       "percentiles": (list(AUTO_PERCENTILES) if self.rectangle is None
                                       else None),
                       "pixels": int(self.region.sum())},
            "valid_pixels": int(self.valid.sum()),
            "brightness_ratio": self.brightness_ratio,
            "delta_e00_scaled_by_ratio": not self.absolute,
            "lab_white": {"xy": [float(v) for v in self.white_xy], "Y": self.white_Y},
            "delta_e00": {"region": statistics(self.delta_E00[self.region]),
                          "valid": statistics(self.delta_E00[self.valid])},
        }


def compare_images(render_XYZ, photo_XYZ, clipped, *, rectangle=None, white="D65",
                   white_Y: float | None = None, absolute: bool = False,
                   names=("the render", "the photograph")) -> ImageComparison:
    """Align, choose the region, take the brightness ratio and the ΔE00 map (module
    docstring). ``photo_XYZ`` is the photograph already in XYZ (:func:`photo_to_XYZ`)."""
    render, photo, clipped, rule = align(render_XYZ, photo_XYZ, clipped, names)
    valid = valid_pixels(render, photo, clipped)
    render_Y, photo_Y = render[..., 1], photo[..., 1]
    if rectangle is not None:
        rectangle = tuple(int(v) for v in rectangle)
        region = rectangle_region(rectangle, render_Y, photo_Y, valid)
        where = f"the region {','.join(map(str, rectangle))}"
    else:
        region = automatic_region(render_Y, photo_Y, valid)
        where = "the automatic region (pixels both images expose well)"
    if region.sum() < MIN_REGION_PIXELS:
        raise ImageComparisonError(
            f"{names[0]} against {names[1]}: {where} has {int(region.sum())} usable pixels "
            "(finite, positive luminance in both, not clipped in the photograph); at least "
            f"{MIN_REGION_PIXELS} are needed")
    ratio = float(np.median(photo_Y[region] / render_Y[region]))
    shown = photo if absolute else photo / ratio
    if white_Y is None:
        white_Y = PercentileWhite(WHITE_PERCENTILE).luminance(render_Y[valid])
    if not (np.isfinite(white_Y) and white_Y > 0):
        raise ImageComparisonError(f"the CIELAB white's luminance {white_Y!r} is not positive; "
                                   "give it explicitly")
    xy = white_xy(white)
    dE = np.full(valid.shape, np.nan)
    dE[valid] = image_delta_E00(render[valid], shown[valid], white_Y, xy)
    return ImageComparison(render, shown, valid, region, rectangle, ratio, dE, xy,
                           float(white_Y), rule, absolute)


def XYZ_to_display(XYZ, exposure_Y: float, white=None, curve: str = "srgb") -> np.ndarray:
    """(H, W, 3) display values 0..1: XYZ / ``exposure_Y`` (the luminance shown as sRGB
    1.0), optionally adapted (Bradford, von Kries) from ``white`` to D65 as a camera's
    white balance would, the sRGB matrix, then the tone curve. NaN shows black."""
    XYZ = np.nan_to_num(np.asarray(XYZ, dtype=np.float64) / exposure_Y, nan=0.0,
                        posinf=0.0, neginf=0.0)
    if white is not None:
        source = colour.xy_to_XYZ(white_xy(white))
        d65 = colour.xy_to_XYZ(white_xy("D65"))
        XYZ = colour.adaptation.chromatic_adaptation_VonKries(XYZ, source, d65,
                                                             transform="Bradford")
    linear = colour.XYZ_to_RGB(XYZ, "sRGB", illuminant=None,
                               chromatic_adaptation_transform=None, apply_cctf_encoding=False)
    return tone_curve(linear, curve)
