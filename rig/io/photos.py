"""Photographs in and out: the virtual camera's 16-bit TIFF, and reading every kind of photo
that ``rig compare-image`` takes, with OpenEXR renders.

Writing (:func:`write_virtual_photo`): the raw-like 16-bit RGB of
:func:`sim.camera.sensor.photograph` as a zlib-compressed TIFF. Its ImageDescription is one JSON
object ``{"VIRTUAL": true, "label": ..., "format": "spectral-rig virtual photograph 1",
"camera": {settings}, ...}``; Make is ``VIRTUAL`` and Software says "virtual camera
(VIRTUAL)", so any TIFF reader shows it is not a real photograph.

Reading (:func:`read_photo`), chosen by the file's suffix and checked by its first bytes:

- ``.tif``/``.tiff``, 16-bit RGB written by the virtual camera: camera signal in
  W/(m^2 sr), ``(DN - black) / dn_per_signal`` from its metadata (absolute);
- ``.tif``, 16-bit RGB, any other: linear camera RGB ``DN / 65535``, black 0 (relative);
- ``.tif``, 8-bit RGB: as a JPEG (below), with the same warning;
- ``.exr`` with channels ``X, Y, Z``: XYZ as stored, taken as cd/m^2 (absolute);
  with ``R, G, B``: linear camera RGB (relative);
- ``.jpg``/``.jpeg``: 8-bit sRGB decoded to linear sRGB, **with a warning** that it is
  display-referred (the camera applied its tone curve and white balance) (relative);
- anything else: a camera raw file through rawpy (LibRaw), developed linear (gamma 1),
  16 bits, no auto-brightening, **no white balance** (unit multipliers; the camera's
  as-shot multipliers are kept as metadata), the camera's raw colour space, half size
  (each 2x2 Bayer block one pixel: no demosaicing), no flip. ``value / 65535`` is the
  fraction of the range from black to white level (relative).

A pixel is *clipped* where any channel reaches 98 % of saturation (the virtual camera's
well or white level, 65535 for other 16-bit data, 255 for 8-bit). Anything marked
VIRTUAL (the TIFF above; an EXR with a header attribute ``VIRTUAL`` or any attribute
whose text says VIRTUAL, as ``rig render`` writes for a virtual-lab characterisation)
comes back with ``virtual = True``.

Every problem is one :class:`~rig.errors.InputError` naming the file.
"""

from __future__ import annotations

import io
import json
import logging
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rig.errors import InputError
from rig.io.output import write_output
from sim.camera.sensor import VIRTUAL_LABEL, Photograph

VIRTUAL_FORMAT = "spectral-rig virtual photograph 1"
CLIP_FRACTION = 0.98
EXR_MAGIC = b"\x76\x2f\x31\x01"
TIFF_MAGICS = (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+")
JPEG_MAGIC = b"\xff\xd8\xff"
JPEG_WARNING = ("is an 8-bit display-referred image (the camera applied its tone curve and "
                "white balance); it is read as sRGB, so its colours and brightness are only "
                "indicative")


@dataclass
class PhotoImage:
    """A photograph as linear floats, with what is known about it."""

    path: Path
    kind: str
    """``raw``, ``tiff``, ``exr`` or ``jpeg``."""
    space: str
    """``camera`` (linear camera RGB), ``XYZ`` or ``sRGB`` (linear sRGB)."""
    values: np.ndarray
    """(H, W, 3) float64 in ``space``."""
    absolute: bool
    """Camera signal in W/(m^2 sr), or XYZ in cd/m^2; else a relative scale."""
    clipped: np.ndarray
    """(H, W) bool."""
    virtual: bool = False
    camera: str | None = None
    """The camera the file says took it (the virtual camera's sensitivities)."""
    white_balance_gains: tuple[float, float, float] | None = None
    """As shot, where the file records them."""
    how_read: str = ""
    warnings: list[str] = field(default_factory=list)
    metadata: dict = field(default_factory=dict)


# -- writing -------------------------------------------------------------------------------

def virtual_description(shot: Photograph, extra: dict | None = None) -> dict:
    """The JSON object a virtual photograph carries in its ImageDescription."""
    return {"VIRTUAL": True, "label": VIRTUAL_LABEL, "format": VIRTUAL_FORMAT,
            "camera": shot.camera.settings(), "height": int(shot.dn.shape[0]),
            "width": int(shot.dn.shape[1]), "saturated_pixels": int(shot.saturated.sum()),
            **(extra or {})}


def write_virtual_photo(path, shot: Photograph, extra: dict | None = None,
                        option: str = "--out") -> Path:
    """Write ``shot`` as a 16-bit RGB TIFF marked VIRTUAL (see the module docstring);
    ``extra`` (plain JSON values: the scene, the pattern, the seed) joins its metadata."""
    import tifffile

    from rig import __version__

    dn = np.asarray(shot.dn)
    if dn.dtype != np.uint16 or dn.ndim != 3 or dn.shape[-1] != 3:
        raise InputError(f"{option} {path}: a virtual photograph is (H, W, 3) uint16, "
                         f"not {dn.shape} {dn.dtype}")
    description = json.dumps(virtual_description(shot, extra), allow_nan=False)
    camera = shot.camera.settings()["sensitivities"]
    buffer = io.BytesIO()
    tifffile.imwrite(buffer, dn, photometric="rgb", compression="zlib", metadata=None,
                     description=description,
                     software=f"spectral-rig {__version__} virtual camera (VIRTUAL)",
                     extratags=[(271, "s", 0, "VIRTUAL", True),
                                (272, "s", 0, f"virtual camera, {camera} sensitivities",
                                 True)])
    return write_output(path, buffer.getvalue(), option)


# -- reading -------------------------------------------------------------------------------

def _existing(path, option: str) -> Path:
    path = Path(path)
    if not path.exists():
        raise InputError(f"{option} {path}: no such file")
    if path.is_dir():
        raise InputError(f"{option} {path}: is a folder, not an image file")
    try:
        with open(path, "rb") as handle:
            head = handle.read(8)
    except OSError as error:
        raise InputError(f"{option} {path}: cannot be read ({error.strerror or error})") from None
    if not head:
        raise InputError(f"{option} {path}: the file is empty")
    return path


def _head(path: Path) -> bytes:
    with open(path, "rb") as handle:
        return handle.read(8)


def header_says_virtual(header: dict) -> bool:
    """An EXR header marks a virtual image: an attribute named VIRTUAL, or any text
    attribute that says VIRTUAL."""
    for key, value in header.items():
        if str(key).upper() == "VIRTUAL":
            return True
        if isinstance(value, str | bytes) and "VIRTUAL" in (
                value.decode("utf-8", "replace") if isinstance(value, bytes) else value):
            return True
    return False


def _read_exr_channels(path: Path, option: str) -> tuple[dict, dict]:
    import OpenEXR

    if _head(path)[:4] != EXR_MAGIC:
        raise InputError(f"{option} {path}: not an OpenEXR file (its first bytes are not "
                         "the EXR magic number)")
    try:
        with OpenEXR.File(str(path), separate_channels=True) as exr:
            header = dict(exr.header())
            channels = {name: np.asarray(ch.pixels) for name, ch in exr.channels().items()}
    except (RuntimeError, OSError, ValueError) as error:
        raise InputError(f"{option} {path}: the OpenEXR file cannot be read ({error})") from None
    return header, channels


def read_xyz_exr(path, option: str = "RENDER") -> tuple[np.ndarray, dict, bool]:
    """(H, W, 3) float64 XYZ (cd/m^2), the header and whether it says VIRTUAL, of an
    OpenEXR image with channels X, Y, Z (as ``rig render`` writes them)."""
    path = _existing(path, option)
    header, channels = _read_exr_channels(path, option)
    if not {"X", "Y", "Z"} <= set(channels):
        raise InputError(f"{option} {path}: has channels {', '.join(sorted(channels)) or 'none'};"
                         " expected X, Y, Z (an XYZ render in cd/m^2, as rig render writes)")
    XYZ = np.stack([channels[c] for c in "XYZ"], axis=-1).astype(np.float64)
    return XYZ, _plain_header(header), header_says_virtual(header)


def _plain_header(header: dict) -> dict:
    return {str(k): (v if isinstance(v, str | int | float | bool) else str(v))
            for k, v in header.items()}


def read_photo(path, option: str = "PHOTO") -> PhotoImage:
    """The photograph at ``path`` as linear floats (the table of the module docstring)."""
    path = _existing(path, option)
    suffix = path.suffix.lower()
    if suffix == ".exr":
        return _read_exr_photo(path, option)
    if suffix in (".tif", ".tiff"):
        return _read_tiff(path, option)
    if suffix in (".jpg", ".jpeg"):
        return _read_jpeg(path, option)
    return _read_raw(path, option)


def _read_exr_photo(path: Path, option: str) -> PhotoImage:
    header, channels = _read_exr_channels(path, option)
    virtual = header_says_virtual(header)
    if {"X", "Y", "Z"} <= set(channels):
        values = np.stack([channels[c] for c in "XYZ"], axis=-1).astype(np.float64)
        return PhotoImage(path, "exr", "XYZ", values, True, np.zeros(values.shape[:2], bool),
                          virtual, how_read="OpenEXR X, Y, Z taken as XYZ in cd/m^2",
                          metadata=_plain_header(header))
    if {"R", "G", "B"} <= set(channels):
        values = np.stack([channels[c] for c in "RGB"], axis=-1).astype(np.float64)
        return PhotoImage(path, "exr", "camera", values, False,
                          np.zeros(values.shape[:2], bool), virtual,
                          how_read="OpenEXR R, G, B taken as linear camera RGB",
                          metadata=_plain_header(header))
    raise InputError(f"{option} {path}: has channels {', '.join(sorted(channels)) or 'none'}; "
                     "expected X, Y, Z or R, G, B")


def _read_tiff(path: Path, option: str) -> PhotoImage:
    import tifffile

    if _head(path)[:4] not in TIFF_MAGICS:
        raise InputError(f"{option} {path}: not a TIFF file (its first bytes are not a TIFF "
                         "header)")
    try:
        with _quiet("tifffile"), tifffile.TiffFile(path) as tif:
            page = tif.pages[0]
            data = page.asarray()
            planar = page.planarconfig == 2
            description = page.description or ""
    except (tifffile.TiffFileError, ValueError, OSError, KeyError, IndexError) as error:
        raise InputError(f"{option} {path}: the TIFF file cannot be read ({error})") from None
    if planar and data.ndim == 3:
        data = np.moveaxis(data, 0, -1)
    if data.ndim != 3 or data.shape[-1] != 3:
        raise InputError(f"{option} {path}: a TIFF of shape {data.shape}; expected RGB "
                         "(height, width, 3)")
    if data.dtype == np.uint8:
        return _display_referred(path, "tiff", data, option)
    if data.dtype != np.uint16:
        raise InputError(f"{option} {path}: a TIFF of {data.dtype} samples; expected 16-bit "
                         "(or 8-bit) RGB")
    meta = _virtual_metadata(description)
    if meta is None:
        values = data.astype(np.float64) / 65535.0
        clipped = np.any(data >= CLIP_FRACTION * 65535, axis=-1)
        return PhotoImage(path, "tiff", "camera", values, False, clipped,
                          virtual="VIRTUAL" in description,
                          how_read="16-bit TIFF taken as linear camera RGB, black level 0, "
                          "relative scale (value / 65535)")
    camera = meta["camera"]
    try:
        black = float(camera["black_level_dn"])
        per_signal = float(camera["dn_per_signal"])
        top = min(float(camera["white_level_dn"]),
                  black + float(camera["full_well_e"]) * float(camera["dn_per_e"]))
        gains = tuple(float(g) for g in camera["white_balance_gains"])
        name = str(camera["sensitivities"])
    except (KeyError, TypeError, ValueError) as error:
        raise InputError(f"{option} {path}: the virtual photograph's metadata lacks or "
                         f"garbles {error}; it cannot be read as one") from None
    if not (per_signal > 0 and np.isfinite(per_signal) and top > black) or len(gains) != 3:
        raise InputError(f"{option} {path}: the virtual photograph's camera settings are "
                         "not usable (dn_per_signal, black and white levels, gains)")
    values = (data.astype(np.float64) - black) / per_signal
    clipped = np.any(data >= black + CLIP_FRACTION * (top - black), axis=-1)
    return PhotoImage(path, "tiff", "camera", values, True, clipped, True, name, gains,
                      how_read="VIRTUAL camera TIFF: (DN - black) / dn_per_signal, camera "
                      "signal in W/(m^2 sr)", metadata=meta)


@contextmanager
def _quiet(logger: str):
    """Silence a library's log while it reads a damaged file: its complaint reaches the
    user as our one-line error instead."""
    log = logging.getLogger(logger)
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        log.setLevel(level)


def _virtual_metadata(description: str) -> dict | None:
    try:
        meta = json.loads(description)
    except ValueError:
        return None
    if isinstance(meta, dict) and meta.get("VIRTUAL") is True and isinstance(
            meta.get("camera"), dict):
        return meta
    return None


def _read_jpeg(path: Path, option: str) -> PhotoImage:
    from PIL import Image, UnidentifiedImageError

    if _head(path)[:3] != JPEG_MAGIC:
        raise InputError(f"{option} {path}: not a JPEG file (its first bytes are not a JPEG "
                         "marker)")
    try:
        with Image.open(path) as image:
            image.load()
            if image.mode != "RGB":
                raise InputError(f"{option} {path}: a JPEG in mode {image.mode}; expected RGB")
            data = np.asarray(image)
    except (UnidentifiedImageError, OSError, SyntaxError) as error:
        raise InputError(f"{option} {path}: the JPEG file cannot be read ({error})") from None
    return _display_referred(path, "jpeg", data, option)


def _display_referred(path: Path, kind: str, data: np.ndarray, option: str) -> PhotoImage:
    import colour

    encoded = data.astype(np.float64) / 255.0
    linear = colour.cctf_decoding(encoded, function="sRGB")
    return PhotoImage(path, kind, "sRGB", np.asarray(linear), False,
                      np.any(data >= 255, axis=-1),
                      how_read="8-bit sRGB, decoded with the sRGB transfer function",
                      warnings=[f"{option} {path} {JPEG_WARNING}"])


def _read_raw(path: Path, option: str) -> PhotoImage:
    import rawpy

    try:
        with rawpy.imread(str(path)) as raw:
            rgb = raw.postprocess(gamma=(1, 1), no_auto_bright=True, output_bps=16,
                                  output_color=rawpy.ColorSpace.raw, user_wb=[1.0] * 4,
                                  use_camera_wb=False, use_auto_wb=False, half_size=True,
                                  user_flip=0, highlight_mode=rawpy.HighlightMode.Clip)
            wb = [float(g) for g in raw.camera_whitebalance]
            black = [int(b) for b in raw.black_level_per_channel]
            white = int(raw.white_level)
            pattern = raw.color_desc.decode("ascii", "replace")
    except (rawpy.LibRawError, OSError, ValueError) as error:
        reason = str(error).strip("b'\"")
        raise InputError(f"{option} {path}: not a camera raw file that LibRaw can read "
                         f"({reason}); give a raw file, a 16-bit TIFF, an OpenEXR or a JPEG"
                         ) from None
    if rgb.ndim != 3 or rgb.shape[-1] != 3:
        raise InputError(f"{option} {path}: the raw file developed to shape {rgb.shape}; "
                         "expected RGB")
    gains = None
    if len(wb) >= 3 and all(np.isfinite(wb[:3])) and min(wb[:3]) > 0:
        gains = tuple(g / wb[1] for g in wb[:3])
    return PhotoImage(path, "raw", "camera", rgb.astype(np.float64) / 65535.0, False,
                      np.any(rgb >= CLIP_FRACTION * 65535, axis=-1),
                      white_balance_gains=gains,
                      how_read="camera raw through rawpy: linear 16-bit, no auto-brightening, "
                      "no white balance, raw colour space, half size, no flip",
                      metadata={"black_level_per_channel": black, "white_level": white,
                                "colours": pattern, "camera_whitebalance": wb})
