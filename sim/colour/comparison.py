"""Simulated against measured colour: ΔE per pattern and the tolerance summary.

One function serves the CLI's ``rig compare``, the campaign comparison and
the reports, so that every ΔE in the project is taken the same way:

- relative (default): each colour is scaled to Y = 100 before CIELAB, as
  the study's K does, so ΔE measures chromaticity alone;
- absolute (``Y_n`` given): colours are used as given against a white of
  luminance ``Y_n`` in their unit, so brightness differences count too.

Classes are scored on ΔE*ab (CIE 1976), as in the study.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.colour.difference import XYZ_to_Lab, delta_E, normalise_to_Y100
from sim.colour.tolerance import classify, summary_statistics, tolerance_table


@dataclass(frozen=True)
class Comparison:
    """Per-pattern results, each (N,) or (N, 3)."""

    Lab_a: np.ndarray
    Lab_b: np.ndarray
    delta_E_1976: np.ndarray
    delta_E_2000: np.ndarray
    class_index: np.ndarray


def compare_XYZ(XYZ_a, XYZ_b, white="D65", Y_n: float | None = None, names=None) -> Comparison:
    """Compare (N, 3) colours ``XYZ_a`` with ``XYZ_b`` pattern by pattern."""
    if Y_n is None:
        XYZ_a, XYZ_b = normalise_to_Y100(XYZ_a, names), normalise_to_Y100(XYZ_b, names)
        Y_n = 100.0
    Lab_a = XYZ_to_Lab(XYZ_a, white, Y_n)
    Lab_b = XYZ_to_Lab(XYZ_b, white, Y_n)
    dE76 = delta_E(Lab_a, Lab_b, "cie1976")
    dE00 = delta_E(Lab_a, Lab_b, "ciede2000")
    return Comparison(Lab_a, Lab_b, dE76, dE00, classify(dE76))


def summarise(comparison: Comparison) -> dict:
    """The JSON summary: n, delta_e statistics for both formulas, class table (ΔE*ab)."""
    return {
        "n": int(comparison.delta_E_1976.size),
        "delta_e": {
            "cie1976": summary_statistics(comparison.delta_E_1976),
            "ciede2000": summary_statistics(comparison.delta_E_2000),
        },
        "classes": tolerance_table(comparison.delta_E_1976),
    }
