"""The report's colour figures: CIE 1931 xy diagram, reference drift, swatches.

The spectral locus and the sRGB gamut triangle come from :mod:`sim.colour.display`.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from rig.report.data import ReportData  # noqa: E402
from rig.report.figures import DPI, virtual_tag  # noqa: E402
from rig.report.swatches import RENDERING_NOTE, Swatch  # noqa: E402
from sim.colour.display import SRGB_PRIMARIES_xy, spectral_locus_xy  # noqa: E402
from sim.colour.tristimulus import XYZ_to_xy  # noqa: E402

MEASURED_COLOUR, SIMULATED_COLOUR = "#0072B2", "#D55E00"


def chromaticity_figure(data: ReportData) -> Figure:
    """Measured and simulated xy of every pattern: the whole diagram, and a zoom with links."""
    patterns = data.compared.patterns
    measured = XYZ_to_xy(patterns[["X", "Y", "Z"]].to_numpy())
    simulated = XYZ_to_xy(patterns[["X_sim", "Y_sim", "Z_sim"]].to_numpy())
    locus = spectral_locus_xy()
    srgb = SRGB_PRIMARIES_xy
    fig, (full, zoom) = plt.subplots(1, 2, figsize=(13, 6), dpi=DPI)
    for ax in (full, zoom):
        ax.plot(*np.vstack([locus, locus[:1]]).T, color="black", lw=1.0,
                label="spectral locus 380-780 nm, closed by the purple line")
        ax.plot(*np.vstack([srgb, srgb[:1]]).T, color="0.45", lw=0.9, ls="--",
                label="sRGB gamut")
        ax.set_xlabel("CIE 1931 x")
        ax.set_ylabel("CIE 1931 y")
        ax.set_aspect("equal")
    for ax, size in ((full, 3), (zoom, 1.5)):
        ax.scatter(*measured.T, s=size, color=MEASURED_COLOUR, label="measured (meter)",
                   lw=0, zorder=3)
        ax.scatter(*simulated.T, s=size, color=SIMULATED_COLOUR, marker="s",
                   label="simulated (from spectra)", lw=0, zorder=3, alpha=0.6)
    full.set_xlim(0, 0.8)
    full.set_ylim(0, 0.9)
    for wavelength in (460, 480, 500, 520, 540, 560, 580, 600, 620):
        x, y = locus[wavelength - 380]
        full.annotate(f"{wavelength}", (x, y), fontsize=6, color="0.3",
                      xytext=(3, 3), textcoords="offset points")
    full.set_title("CIE 1931 xy chromaticity diagram")
    full.legend(fontsize=7, loc="upper right")
    both = np.vstack([measured, simulated])
    lo, hi = both.min(axis=0), both.max(axis=0)
    margin = 0.05 * (hi - lo).max() + 1e-3
    zoom.set_xlim(lo[0] - margin, hi[0] + margin)
    zoom.set_ylim(lo[1] - margin, hi[1] + margin)
    links = LineCollection(np.stack([simulated, measured], axis=1), cmap="viridis",
                           linewidths=0.9, zorder=4)
    links.set_array(data.delta_E_1976)
    zoom.add_collection(links)
    fig.colorbar(links, ax=zoom, shrink=0.8, label="ΔE*ab of the pair (line colour)")
    zoom.set_title("Zoom on the patterns: each line joins a pattern's simulated and "
                   "measured xy", fontsize=9)
    fig.suptitle("Measured against simulated chromaticity" + virtual_tag(data), fontsize=11)
    fig.tight_layout()
    return fig


def drift_figure(data: ReportData) -> Figure | None:
    """Y (lx) and x, y of the reference pattern over the run; None without references."""
    ref = data.references.dropna(subset=["Y", "cie_x", "cie_y"])
    if ref.empty:
        return None
    step = ref["step_index"].to_numpy()
    elapsed_min = ((ref["measured_at"] - data.grid.started_at).dt.total_seconds()
                   .to_numpy() / 60)
    levels = ", ".join(f"{c} {int(ref[f'level_{c}'].iloc[0])}" for c in "RGBY")
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), dpi=DPI, sharex=True)
    Y = ref["Y"].to_numpy()
    axes[0].plot(step, Y, marker="o", color="#0072B2")
    axes[0].set_ylabel("Y (lx)")
    relative = axes[0].secondary_yaxis("right", functions=(lambda v: 100 * (v / Y[0] - 1),
                                                           lambda p: Y[0] * (1 + p / 100)))
    relative.set_ylabel("change from first (%)")
    for ax, key, name, colour_ in ((axes[1], "cie_x", "x", "#D55E00"),
                                   (axes[2], "cie_y", "y", "#009E73")):
        ax.plot(step, ref[key].to_numpy(), marker="s", color=colour_)
        ax.set_ylabel(f"CIE 1931 {name}")
        ax.ticklabel_format(axis="y", useOffset=False)
    axes[-1].set_xlabel("step index of the run (reference reading every few hundred patterns)")
    if len(step) > 1 and np.all(np.diff(step) > 0) and np.all(np.diff(elapsed_min) > 0):
        top = axes[0].secondary_xaxis("top", functions=(
            lambda s: np.interp(s, step, elapsed_min), lambda m: np.interp(m, elapsed_min, step)))
        top.set_xlabel("minutes since the run started (reading time)")
    fig.suptitle(f"Drift of the reference pattern ({levels}), {len(ref)} readings"
                 + virtual_tag(data), fontsize=10)
    fig.tight_layout()
    return fig


def swatch_figure(data: ReportData, items: list[Swatch], heading: str) -> Figure:
    """Measured (left) and simulated (right) colour of each pattern, as sRGB squares."""
    columns = 4
    rows = -(-len(items) // columns)
    fig, ax = plt.subplots(figsize=(12, 1.9 * rows + 1.1), dpi=DPI)
    ax.set_xlim(0, columns * 3)
    ax.set_ylim(-rows * 2.1, 0.4)
    ax.axis("off")
    outside = 0
    for i, item in enumerate(items):
        x0, y0 = (i % columns) * 3 + 0.15, -(i // columns) * 2.1 - 1.2
        for dx, rgb, out, label in ((0, item.rgb_measured, item.outside_measured, "measured"),
                                    (1.3, item.rgb_simulated, item.outside_simulated,
                                     "simulated")):
            ax.add_patch(Rectangle((x0 + dx, y0), 1.2, 1.2, facecolor=rgb, edgecolor="0.3",
                                   hatch="xx" if out else None, lw=0.8))
            ax.text(x0 + dx + 0.6, y0 + 1.25, label + ("\n(outside sRGB)" if out else ""),
                    ha="center", va="bottom", fontsize=7)
            outside += out
        r, g, b, y = item.levels
        ax.text(x0 + 1.25, y0 - 0.12, f"{item.title}\nR {r} G {g} B {b} Y {y}\n"
                f"ΔE*ab {item.delta_E_1976:.2f}, class {item.class_name}\n"
                f"E {100 * item.illuminance_error:+.1f} %, Δu'v' {item.delta_uv:.4f}", ha="center",
                va="top", fontsize=7)
    note = (f"{RENDERING_NOTE}. Cross-hatched: chromaticity outside the sRGB gamut, drawn "
            f"clipped ({outside} of {2 * len(items)} swatches here).")
    fig.suptitle(heading + virtual_tag(data), fontsize=10)
    fig.text(0.5, 0.01, note, ha="center", fontsize=7.5)
    return fig
