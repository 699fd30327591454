"""Text handling shared by the readers: decoding, lines, strict numbers, angle checks."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from sim.errors import PhotometryError

_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?")
_INTEGER = re.compile(r"[+-]?\d+")
_LINE_BREAK = re.compile(r"\r\n|\r|\n")
_ANGLE_TOLERANCE_DEG = 1e-6
MIN_ANGLE_STEP_DEG = 1e-4
MAX_CANDELA = 1e15


def decode(data: bytes) -> str:
    """Text of a file: UTF-8 (a BOM dropped) when it decodes, else Latin-1 (never fails)."""
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def read_text(path) -> tuple[str, str]:
    """(text, name) of a file on disk; an unreadable file is a PhotometryError."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as error:
        raise PhotometryError(str(path), None, "a readable photometric file",
                              f"{type(error).__name__}: {error.strerror or error}") from None
    return decode(data), str(path)


def split_lines(text: str) -> list[str]:
    """Lines of ``text`` for CRLF, LF or CR line ends (only those: no form feeds etc.)."""
    lines = _LINE_BREAK.split(text)
    if lines and lines[-1] == "":
        lines.pop()
    return lines


def show(token: str, limit: int = 40) -> str:
    """A found token as the messages quote it."""
    return repr(token if len(token) <= limit else token[:limit] + "...")


def to_float(token: str, source: str, line: int, what: str) -> float:
    """A decimal number (no nan, inf, hex, underscores or decimal comma) that is finite."""
    if not _NUMBER.fullmatch(token):
        raise PhotometryError(source, line, f"a number ({what})", show(token))
    value = float(token)
    if not np.isfinite(value):
        raise PhotometryError(source, line, f"a finite number ({what})", show(token))
    return value


def to_int(token: str, source: str, line: int, what: str) -> int:
    """An integer written as digits."""
    if not _INTEGER.fullmatch(token):
        raise PhotometryError(source, line, f"an integer ({what})", show(token))
    return int(token)


def check_range(value, low, high, source, line, what, unit=""):
    """``low <= value <= high`` or a PhotometryError naming the range."""
    if not low <= value <= high:
        raise PhotometryError(source, line, f"{what} between {low:g} and {high:g}{unit}",
                              f"{value:g}")
    return value


def same_angle(a: float, b: float) -> bool:
    return abs(a - b) <= _ANGLE_TOLERANCE_DEG


def check_increasing(angles, lines, source, what):
    """Angles increasing by at least MIN_ANGLE_STEP_DEG, or an error at the first that is not."""
    for k in range(1, len(angles)):
        if not angles[k] >= angles[k - 1] + MIN_ANGLE_STEP_DEG:
            raise PhotometryError(source, lines[k], f"{what} in strictly increasing order "
                                  f"(after {angles[k - 1]:g}, by {MIN_ANGLE_STEP_DEG:g} degrees "
                                  "at least)", f"{angles[k]:g}")


def scale_values(values, factor, source, line, what):
    """``values * factor``, refusing a product above MAX_CANDELA cd (an error at ``line``)."""
    largest = float(np.max(values)) if np.size(values) else 0.0
    if largest * factor > MAX_CANDELA:
        raise PhotometryError(source, line, f"intensities of at most {MAX_CANDELA:g} cd",
                              f"{largest:g} x {factor:g} ({what})")
    return np.asarray(values, dtype=np.float64) * factor


def check_gamma(angles, lines, source) -> tuple[float, float]:
    """Type C vertical angles: increasing, first 0 or 90, last 90 or 180; returns the range."""
    check_increasing(angles, lines, source, "gamma angles")
    first, last = angles[0], angles[-1]
    if not (same_angle(first, 0.0) or same_angle(first, 90.0)):
        raise PhotometryError(source, lines[0], "a first gamma angle of 0 or 90 degrees "
                              "(type C)", f"{first:g}")
    if not (same_angle(last, 90.0) or same_angle(last, 180.0)):
        raise PhotometryError(source, lines[-1], "a last gamma angle of 90 or 180 degrees "
                              "(type C)", f"{last:g}")
    return (0.0 if same_angle(first, 0.0) else 90.0), (90.0 if same_angle(last, 90.0) else 180.0)


def full_gamma_grid(angles, first, last, rows) -> tuple[np.ndarray, np.ndarray]:
    """Gamma grid 0..180 with zero rows where the file has no data; snaps the ends."""
    g = np.asarray(angles, dtype=np.float64).copy()
    g[0], g[-1] = first, last
    rows = np.asarray(rows, dtype=np.float64)
    if first > 0.0:
        g = np.concatenate([[0.0], g])
        rows = np.concatenate([np.zeros((rows.shape[0], 1)), rows], axis=1)
    if last < 180.0:
        g = np.concatenate([g, [180.0]])
        rows = np.concatenate([rows, np.zeros((rows.shape[0], 1))], axis=1)
    return g, rows
