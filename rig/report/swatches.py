"""Measured and simulated colour as sRGB swatches, with out-of-gamut colours marked.

Rendering (stated on every swatch figure): **no chromatic adaptation**, the
light's own colour. Each colour's XYZ is converted to linear sRGB with
colour-science's ``XYZ_to_RGB`` against the sRGB white itself (no CAT), so a
warm light looks warm. A pair (measured, simulated) is shown at one common
luminance: both are scaled to Y = 1, then together by the factor that brings
their largest linear component to 1, the brightest the display can show
them without changing their ratio. A chromaticity outside the sRGB triangle
has a negative linear component; it is never clipped silently: the swatch
is drawn clipped, cross-hatched, and counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig.report.data import ReportData
from sim.colour.display import outside_sRGB, pair_to_display
from sim.colour.tolerance import CLASS_NAMES

RENDERING_NOTE = ("sRGB, no chromatic adaptation (the light's own colour); "
                  "each pair at one common luminance")


@dataclass(frozen=True)
class Swatch:
    title: str
    levels: tuple[int, int, int, int]
    delta_E_1976: float
    class_name: str
    rgb_measured: np.ndarray
    rgb_simulated: np.ndarray
    outside_measured: bool
    outside_simulated: bool
    illuminance_error: float = float("nan")
    """Simulated / measured - 1: what the relative ΔE*ab cannot see."""
    delta_uv: float = float("nan")


def chosen_rows(levels: np.ndarray) -> list[tuple[str, int]]:
    """(title, row) of landmark patterns: all low, all mid, all high, each channel alone high.

    Each landmark is the compared pattern nearest (in level) to the target; duplicates drop.
    """
    low, high = levels.min(axis=0), levels.max(axis=0)
    mid = (low + high) / 2
    targets = [("all lowest", low), ("all middle", mid), ("all highest", high)]
    for c, name in enumerate("RGBY"):
        target = low.astype(float)
        target[c] = high[c]
        targets.append((f"{name} highest, others lowest", target))
    seen, rows = set(), []
    for title, target in targets:
        row = int(np.argmin(np.abs(levels - target).sum(axis=1)))
        if row not in seen:
            seen.add(row)
            rows.append((title, row))
    return rows


def worst_rows(delta_E: np.ndarray, count: int) -> list[tuple[str, int]]:
    order = np.argsort(-delta_E, kind="stable")[:count]
    return [(f"worst #{rank + 1}", int(row)) for rank, row in enumerate(order)]


def swatches(data: ReportData, rows: list[tuple[str, int]]) -> list[Swatch]:
    patterns = data.compared.patterns
    index = np.array([row for _, row in rows], dtype=np.int64)
    measured = patterns[["X", "Y", "Z"]].to_numpy()[index]
    simulated = patterns[["X_sim", "Y_sim", "Z_sim"]].to_numpy()[index]
    rgb, outside, _ = pair_to_display(measured, simulated)
    levels = data.levels[index]
    dE = data.delta_E_1976[index]
    classes = data.compared.comparison.class_index[index]
    e_error = data.compared.comparison.illuminance_error[index]
    duv = data.compared.comparison.delta_uv[index]
    return [Swatch(title, tuple(int(v) for v in levels[i]), float(dE[i]),
                   CLASS_NAMES[classes[i]], rgb[i, 0], rgb[i, 1], bool(outside[i, 0]),
                   bool(outside[i, 1]), float(e_error[i]), float(duv[i]))
            for i, (title, _) in enumerate(rows)]


def gamut_counts(data: ReportData) -> dict[str, int]:
    """How many compared patterns' measured / simulated chromaticity lies outside sRGB."""
    patterns = data.compared.patterns
    return {"patterns": int(len(patterns)),
            "measured": int(outside_sRGB(patterns[["X", "Y", "Z"]].to_numpy()).sum()),
            "simulated": int(outside_sRGB(patterns[["X_sim", "Y_sim", "Z_sim"]].to_numpy())
                             .sum())}
