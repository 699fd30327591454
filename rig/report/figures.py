"""The report's ΔE figures: distribution with class bands, grid small multiples, trends.

Each function takes the report data and returns a matplotlib Figure (Agg);
:mod:`rig.report.page` saves them as PNG and embeds them. Colour maps are
viridis (sequential, colour-blind safe); per-channel lines use Okabe-Ito
colours and a distinct marker each, so they read in grey too.
"""

from __future__ import annotations

from itertools import combinations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from rig.report.data import ReportData  # noqa: E402
from sim.colour.tolerance import (
    CLASS_B_LIMIT,
    TOLERANCE_CLASSES,  # noqa: E402
)
from sim.instruments.channels import CHANNELS  # noqa: E402

OKABE_ITO = {"R": "#D55E00", "G": "#009E73", "B": "#0072B2", "Y": "#E69F00"}
"""Okabe & Ito (2008) colours for the channels: vermillion, bluish green, blue, orange."""
MARKERS = {"R": "o", "G": "s", "B": "^", "Y": "D"}
FIXED_LEVEL_POSITIONS = (1, 6, 10)
"""1-based level indices at which the two other channels are held in the small multiples."""
DPI = 100


def virtual_tag(data: ReportData) -> str:
    return "  [VIRTUAL LAB: simulated instruments]" if data.virtual else ""


def _class_bands(ax, upper: float) -> None:
    """Shade the tolerance classes in alternating grey and name them along the top."""
    for i, c in enumerate(TOLERANCE_CLASSES):
        lo, hi = max(c.lo, 1e-3), min(c.hi, upper)
        if lo >= upper:
            break
        if i % 2 == 0:
            ax.axvspan(lo, hi, color="0.92", zorder=0)
        ax.text(np.sqrt(lo * hi), 1.0, c.name, transform=ax.get_xaxis_transform(),
                rotation=90, ha="center", va="top", fontsize=7, color="0.25")
    ax.axvline(CLASS_B_LIMIT, color="black", lw=1.0, ls="--", zorder=1)


def distribution_figure(data: ReportData) -> Figure:
    """Histogram (log ΔE) and cumulative curve of ΔE*ab and ΔE00, class bands drawn."""
    dE76, dE00 = data.delta_E_1976, data.delta_E_2000
    floor = 1e-2
    upper = max(30.0, float(max(dE76.max(), dE00.max())) * 1.2)
    bins = np.geomspace(floor, upper, 61)
    fig, (hist, cumulative) = plt.subplots(1, 2, figsize=(13, 4.6), dpi=DPI)
    for ax in (hist, cumulative):
        ax.set_xscale("log")
        ax.set_xlim(floor, upper)
        _class_bands(ax, upper)
        ax.set_xlabel("colour difference ΔE (log scale; below 0.01 counted at 0.01)")
    hist.hist(np.clip(dE76, floor, None), bins=bins, color="#0072B2", alpha=0.85,
              label="ΔE*ab (CIE 1976): classes scored on this", zorder=2)
    hist.hist(np.clip(dE00, floor, None), bins=bins, histtype="step", color="#D55E00", lw=1.5,
              label="ΔE00 (CIEDE2000)", zorder=3)
    hist.set_ylabel("patterns per bin")
    hist.set_title(f"Distribution of ΔE, {dE76.size} patterns")
    for values, colour, label in ((dE76, "#0072B2", "ΔE*ab"), (dE00, "#D55E00", "ΔE00")):
        ordered = np.sort(values)
        cumulative.step(np.clip(ordered, floor, None), 100 * np.arange(1, ordered.size + 1)
                        / ordered.size, where="post", color=colour, lw=1.8, label=label,
                        zorder=3)
    within_B = 100 * np.mean(dE76 <= CLASS_B_LIMIT)
    cumulative.axhline(99, color="0.4", lw=0.8, ls=":")
    cumulative.set_ylim(0, 101)
    cumulative.set_ylabel("patterns with ΔE at most x (%)")
    cumulative.set_title(f"Cumulative: {within_B:.1f} % within class B "
                         f"(ΔE*ab <= {CLASS_B_LIMIT:g}, dashed)")
    for ax in (hist, cumulative):
        ax.legend(loc="center left", fontsize=8, framealpha=0.9)
    fig.suptitle("Simulated against measured colour" + virtual_tag(data), fontsize=11)
    fig.tight_layout()
    return fig


def fixed_level_indices(count: int) -> list[int]:
    """0-based indices of the held levels: 1, 6, 10 of a 10-level grid, scaled to ``count``."""
    return sorted({round((p - 1) * (count - 1) / 9) for p in FIXED_LEVEL_POSITIONS})


def grid_means(levels: np.ndarray, delta_E: np.ndarray, a: int, b: int,
               held: dict[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean ΔE over (level of channel a, level of channel b) where the others are ``held``.

    Returns (values_a, values_b, means (len(values_a), len(values_b))), NaN where no pattern.
    """
    values_a, values_b = np.unique(levels[:, a]), np.unique(levels[:, b])
    rows = np.ones(len(levels), dtype=bool)
    for c, level in held.items():
        rows &= levels[:, c] == level
    ia = np.searchsorted(values_a, levels[rows, a])
    ib = np.searchsorted(values_b, levels[rows, b])
    sums = np.zeros((values_a.size, values_b.size))
    counts = np.zeros_like(sums)
    np.add.at(sums, (ia, ib), delta_E[rows])
    np.add.at(counts, (ia, ib), 1)
    with np.errstate(invalid="ignore"):
        return values_a, values_b, np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def small_multiples_figure(data: ReportData) -> Figure:
    """Rows: the 6 channel pairs; columns: the two other channels held at levels 1, 6, 10."""
    levels, dE = data.levels, data.delta_E_1976
    pairs = list(combinations(range(len(CHANNELS)), 2))
    per_channel = [np.unique(levels[:, c]) for c in range(len(CHANNELS))]
    positions = fixed_level_indices(min(len(v) for v in per_channel))
    vmax = max(CLASS_B_LIMIT * 1.5, float(np.percentile(dE, 99.5)))
    fig, axes = plt.subplots(len(pairs), len(positions), dpi=DPI, squeeze=False,
                             figsize=(3.2 * len(positions) + 1.8, 2.9 * len(pairs)),
                             layout="constrained")
    image = None
    for r, (a, b) in enumerate(pairs):
        others = [c for c in range(len(CHANNELS)) if c not in (a, b)]
        for k, position in enumerate(positions):
            held = {c: int(per_channel[c][min(position, len(per_channel[c]) - 1)])
                    for c in others}
            values_a, values_b, means = grid_means(levels, dE, a, b, held)
            ax = axes[r, k]
            image = ax.imshow(means, origin="lower", cmap="viridis", vmin=0, vmax=vmax,
                              aspect="auto", interpolation="nearest")
            outside = np.argwhere(means > CLASS_B_LIMIT)
            ax.scatter(outside[:, 1], outside[:, 0], marker="x", s=14, color="white", lw=1.0)
            ax.set_xticks(range(values_b.size), [str(v) for v in values_b], fontsize=6,
                          rotation=90)
            ax.set_yticks(range(values_a.size), [str(v) for v in values_a], fontsize=6)
            ax.set_xlabel(f"{CHANNELS[b]} level", fontsize=8)
            ax.set_ylabel(f"{CHANNELS[a]} level", fontsize=8)
            held_text = ", ".join(f"{CHANNELS[c]} = {v}" for c, v in held.items())
            ax.set_title(f"{CHANNELS[a]} x {CHANNELS[b]}; {held_text}", fontsize=8)
    colorbar = fig.colorbar(image, ax=axes, shrink=0.4, location="right", extend="max")
    colorbar.set_label(f"mean ΔE*ab per cell (x: mean above {CLASS_B_LIMIT:g}, outside class B)")
    colorbar.ax.yaxis.set_label_position("left")
    for c in TOLERANCE_CLASSES:
        if c.hi < vmax:
            colorbar.ax.axhline(c.hi, color="white", lw=0.8)
            colorbar.ax.text(1.6, c.hi, c.name, transform=colorbar.ax.get_yaxis_transform(),
                             fontsize=6, va="center")
    fig.suptitle("ΔE*ab over the grid: two channels' levels, the other two held at level index "
                 + ", ".join(str(p + 1) for p in positions) + virtual_tag(data), fontsize=10)
    return fig


def trend_figure(data: ReportData) -> Figure:
    """Mean and 95th percentile of ΔE*ab against each channel's level, one line per channel."""
    levels, dE = data.levels, data.delta_E_1976
    fig, ax = plt.subplots(figsize=(9, 4.8), dpi=DPI)
    for c, channel in enumerate(CHANNELS):
        values = np.unique(levels[:, c])
        index = np.searchsorted(values, levels[:, c])
        mean = np.bincount(index, dE, values.size) / np.bincount(index, minlength=values.size)
        p95 = np.array([np.percentile(dE[index == i], 95) for i in range(values.size)])
        ax.plot(values, mean, color=OKABE_ITO[channel], marker=MARKERS[channel], lw=1.8,
                label=f"{channel}: mean")
        ax.plot(values, p95, color=OKABE_ITO[channel], marker=MARKERS[channel], lw=1.0,
                ls="--", mfc="none", label=f"{channel}: 95th percentile")
    for c in TOLERANCE_CLASSES[3:7]:
        ax.axhline(c.hi, color="0.6", lw=0.7, ls=":")
        ax.text(1.0, c.hi, f" {c.name} <= {c.hi:g}", transform=ax.get_yaxis_transform(),
                va="center", fontsize=7, color="0.3")
    ax.set_xlabel("dimmer level of the channel (0..max); the other channels take all levels")
    ax.set_ylabel("ΔE*ab")
    ax.set_ylim(bottom=0)
    ax.set_title("ΔE*ab against each channel's level" + virtual_tag(data), fontsize=10)
    ax.legend(ncol=2, fontsize=7, loc="upper left")
    fig.tight_layout()
    return fig
