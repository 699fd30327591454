"""Writing rendered images: OpenEXR XYZ floats and sRGB PNGs with their exposure stated.

- :func:`write_exr`: channels ``X``, ``Y``, ``Z`` as float32, Y in cd/m^2, exactly
  as rendered; header attributes carry the metadata strings.
- :func:`XYZ_to_display`: the PNG's mapping, stated in ``docs/rendering.md``:
  optional von Kries (Bradford) adaptation from the pattern's white to D65,
  division by the exposure ``Y_ref`` (cd/m^2 that display as sRGB 1.0), the
  IEC 61966-2-1 matrix and transfer function (:func:`sim.colour.display.XYZ_to_linear_sRGB`:
  no chromatic adaptation), clipping to 0..1.
- :func:`write_png`: 8-bit sRGB with the exposure, the white and the source
  in PNG text chunks;
- :class:`Srgb8Encoder`: the same mapping as one 3x3 matrix and a lookup table of
  the transfer function, for many images (``rig render --run``): within one 8-bit
  step of :func:`XYZ_to_display`, at a fraction of its cost.
"""

from __future__ import annotations

import struct
import tempfile
import zlib
from pathlib import Path

import numpy as np

from rig.errors import OutputError
from rig.io.output import check_output_path, write_output
from sim.colour.display import XYZ_to_linear_sRGB

WHITES = ("D65", "pattern")
"""``D65``: colours as they are (sRGB's white is D65); ``pattern``: adapted so that the
light's own white shows neutral, as a camera's white balance does."""


def default_exposure(XYZ: np.ndarray, emitter_mask: np.ndarray | None = None) -> float:
    """The 99th percentile luminance of the pixels that do not see a luminaire (cd/m^2)."""
    Y = XYZ[..., 1]
    values = Y[~emitter_mask] if emitter_mask is not None and (~emitter_mask).any() else Y
    exposure = float(np.percentile(values, 99)) if values.size else 0.0
    return exposure if exposure > 0 else 1.0


def XYZ_to_display(XYZ: np.ndarray, exposure_cd_m2: float, white_XYZ=None) -> np.ndarray:
    """(H, W, 3) sRGB in 0..1 from XYZ (cd/m^2); see the module docstring."""
    import colour

    XYZ = np.asarray(XYZ, dtype=np.float64)
    if white_XYZ is not None:
        d65 = colour.xy_to_XYZ(colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]
                               ["D65"])
        XYZ = colour.adaptation.chromatic_adaptation_VonKries(
            XYZ, np.asarray(white_XYZ) / white_XYZ[1], d65, transform="Bradford")
    linear = XYZ_to_linear_sRGB(XYZ / exposure_cd_m2)
    return np.clip(colour.cctf_encoding(np.clip(linear, 0.0, 1.0), "sRGB"), 0.0, 1.0)


def display_matrix(exposure_cd_m2: float, white_XYZ=None) -> np.ndarray:
    """(3, 3) ``M`` with ``linear sRGB = XYZ @ M.T`` of :func:`XYZ_to_display`: the optional
    Bradford adaptation to D65, the division by the exposure, the IEC 61966-2-1 matrix."""
    import colour

    M = XYZ_to_linear_sRGB(np.eye(3)).T  # columns: the images of X, Y, Z
    if white_XYZ is not None:
        d65 = colour.xy_to_XYZ(colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]
                               ["D65"])
        cat = colour.adaptation.matrix_chromatic_adaptation_VonKries(
            np.asarray(white_XYZ) / white_XYZ[1], d65, transform="Bradford")
        M = M @ cat
    return M / float(exposure_cd_m2)


class Srgb8Encoder:
    """XYZ (cd/m^2) to 8-bit sRGB as :func:`XYZ_to_display` maps it, fast: one 3x3 product,
    the linear value quantised to 1/65535 and the transfer function looked up (at most one
    8-bit step from the exact mapping, where a value falls on a rounding boundary)."""

    STEPS = 65535

    def __init__(self, exposure_cd_m2: float, white_XYZ=None):
        import colour

        self.matrix = display_matrix(exposure_cd_m2, white_XYZ).astype(np.float32)
        levels = np.arange(self.STEPS + 1) / self.STEPS
        self.lut = np.round(np.clip(colour.cctf_encoding(levels, "sRGB"), 0, 1) * 255
                            ).astype(np.uint8)

    def __call__(self, XYZ) -> np.ndarray:
        linear = np.asarray(XYZ, dtype=np.float32) @ (self.matrix.T * np.float32(self.STEPS))
        np.clip(linear, 0.0, float(self.STEPS), out=linear)
        linear += np.float32(0.5)
        return self.lut[linear.astype(np.uint16)]


def _chunk(kind: bytes, data: bytes) -> bytes:
    return (struct.pack(">I", len(data)) + kind + data
            + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))


def png_bytes(srgb8: np.ndarray, metadata: dict, compress_level: int = 6) -> bytes:
    """The PNG (8-bit RGB) of an (H, W, 3) uint8 image with ``metadata`` as text chunks.

    Written here rather than through Pillow so that many images encode on two threads at
    once: the rows are filtered by numpy (PNG filter 1, "Sub") and compressed by zlib,
    both outside the GIL. Text goes into ``tEXt`` chunks (``iTXt``, UTF-8, where it is
    not Latin-1). References: W3C PNG Specification (Second Edition), 2003.
    """
    image = np.ascontiguousarray(srgb8, dtype=np.uint8)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"an (H, W, 3) image, got {image.shape}")
    height, width, _ = image.shape
    rows = image.reshape(height, width * 3)
    raw = np.empty((height, width * 3 + 1), np.uint8)
    raw[:, 0] = 1  # Sub: each byte less the byte of the pixel to its left
    raw[:, 1:4] = rows[:, :3]
    np.subtract(rows[:, 3:], rows[:, :-3], out=raw[:, 4:])
    parts = [b"\x89PNG\r\n\x1a\n",
             _chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))]
    for key, value in metadata.items():
        key, value = str(key)[:79], str(value)
        try:
            parts.append(_chunk(b"tEXt", key.encode("latin-1") + b"\0"
                                + value.encode("latin-1")))
        except UnicodeEncodeError:
            parts.append(_chunk(b"iTXt", key.encode("latin-1", "replace") + b"\0\0\0\0\0"
                                + value.encode("utf-8")))
    parts.append(_chunk(b"IDAT", zlib.compress(raw.tobytes(), compress_level)))
    parts.append(_chunk(b"IEND", b""))
    return b"".join(parts)


def write_png(path, srgb: np.ndarray, metadata: dict, option: str = "--out") -> Path:
    """An sRGB image in 0..1 (float) or uint8 as a PNG with ``metadata``."""
    srgb8 = srgb if srgb.dtype == np.uint8 else np.round(srgb * 255).astype(np.uint8)
    return write_output(path, png_bytes(srgb8, metadata), option)


def write_exr(path, XYZ: np.ndarray, metadata: dict, option: str = "--xyz",
              sync: bool = True) -> Path:
    import OpenEXR

    path = check_output_path(path, option)
    XYZ = np.ascontiguousarray(XYZ, dtype=np.float32)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    header.update({str(k): str(v) for k, v in metadata.items()})
    channels = {name: np.ascontiguousarray(XYZ[..., i]) for i, name in enumerate("XYZ")}
    # OpenEXR writes only to a named file: encode into a private temporary one, then
    # write the bytes whole or not at all, as every output is written
    with tempfile.TemporaryDirectory(prefix="rig-exr-") as folder:
        encoded = Path(folder) / "image.exr"
        try:
            with OpenEXR.File(header, channels) as out:
                out.write(str(encoded))
            data = encoded.read_bytes()
        except OSError as error:
            raise OutputError(f"{option} {path}: encoding the image failed ({error})") from None
    return write_output(path, data, option, sync=sync)
