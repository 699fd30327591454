"""Simulated against measured colour: ΔE per pattern and the tolerance summary.

One function serves the CLI's ``rig compare``, the campaign comparison and
the reports, so that every ΔE in the project is taken the same way:

- relative (default): each colour is scaled to Y = 100 before CIELAB, as
  the study's K does, so ΔE measures chromaticity alone;
- absolute (``Y_n`` given): colours are used as given against a white of
  luminance ``Y_n`` in their unit, so brightness differences count too.

Classes are scored on ΔE*ab (CIE 1976), as in the study. A relative ΔE*ab cannot see
brightness (a pattern 30 % too dark scores 0), so beside it every pattern, every class
and the summary state the illuminance error ``Y_a / Y_b - 1`` (A against B, as given,
before any scaling) and Δu'v' (CIE 1976 UCS), from :mod:`sim.colour.difference`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.colour.difference import (
    XYZ_to_Lab,
    delta_E,
    delta_uv,
    illuminance_error,
    normalise_to_Y100,
)
from sim.colour.tolerance import (
    classify,
    signed_statistics,
    summary_statistics,
    tolerance_table,
)


@dataclass(frozen=True)
class Comparison:
    """Per-pattern results, each (N,) or (N, 3)."""

    Lab_a: np.ndarray
    Lab_b: np.ndarray
    delta_E_1976: np.ndarray
    delta_E_2000: np.ndarray
    class_index: np.ndarray
    illuminance_error: np.ndarray
    """``Y_a / Y_b - 1`` of the colours as given (relative, not %)."""
    delta_uv: np.ndarray
    """CIE 1976 u'v' distance."""


def compare_XYZ(XYZ_a, XYZ_b, white="D65", Y_n: float | None = None, names=None) -> Comparison:
    """Compare (N, 3) colours ``XYZ_a`` with ``XYZ_b`` pattern by pattern."""
    e_error, duv = illuminance_error(XYZ_a, XYZ_b), delta_uv(XYZ_a, XYZ_b)
    if Y_n is None:
        XYZ_a, XYZ_b = normalise_to_Y100(XYZ_a, names), normalise_to_Y100(XYZ_b, names)
        Y_n = 100.0
    Lab_a = XYZ_to_Lab(XYZ_a, white, Y_n)
    Lab_b = XYZ_to_Lab(XYZ_b, white, Y_n)
    dE76 = delta_E(Lab_a, Lab_b, "cie1976")
    dE00 = delta_E(Lab_a, Lab_b, "ciede2000")
    return Comparison(Lab_a, Lab_b, dE76, dE00, classify(dE76), e_error, duv)


def summarise(comparison: Comparison) -> dict:
    """The JSON summary: n, delta_e statistics for both formulas, the illuminance error
    (%) and Δu'v' statistics, class table (ΔE*ab) with each class's illuminance error and
    Δu'v'."""
    duv = comparison.delta_uv  # NaN where a colour has no light (absolute mode only)
    return {
        "n": int(comparison.delta_E_1976.size),
        "delta_e": {
            "cie1976": summary_statistics(comparison.delta_E_1976),
            "ciede2000": summary_statistics(comparison.delta_E_2000),
        },
        "illuminance_error_percent": signed_statistics(100 * comparison.illuminance_error),
        "delta_uv": summary_statistics(duv[np.isfinite(duv)]),
        "classes": tolerance_table(comparison.delta_E_1976, comparison.illuminance_error,
                                   comparison.delta_uv),
    }
