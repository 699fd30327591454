"""Shared helpers: an emulated meter on a pty, and a timer for the bound checks."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

CASSETTES = Path(__file__).resolve().parents[2] / "fixtures" / "cassettes"
ILLUMINANT_A_XYZ_1000LX = (1098.5, 1000.0, 355.8)
"""CIE illuminant A (2 degree, X/Y/Z = 109.85/100/35.58) scaled to Y = 1000 lx."""


@contextmanager
def within(bound_s: float) -> Iterator[None]:
    """Assert that the block returns (or raises) within ``bound_s`` seconds."""
    start = time.monotonic()
    try:
        yield
    finally:
        elapsed = time.monotonic() - start
        assert elapsed < bound_s, f"took {elapsed:.2f} s, bound {bound_s} s"


@pytest.fixture
def cassettes() -> Path:
    return CASSETTES
