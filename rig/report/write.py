"""``write_report``: summary.json, the figures as PNG, and report.html, into one folder."""

from __future__ import annotations

import io
import os
from pathlib import Path

import matplotlib.pyplot as plt

from rig.io.output import prepare_output_dir, write_output
from rig.report import figures, figures_colour, sections, swatches
from rig.report.comparisons import ImageSources, build_comparisons, comparisons_section
from rig.report.data import ReportData, load_report_data
from rig.report.html import Image, image_html, page_html
from rig.report.summary import build_summary, summary_json

WORST_SHOWN = 8
VIRTUAL_BANNER = ("VIRTUAL LAB: this data comes from simulated instruments (the virtual lab), "
                  "not from measurement. Do not take it for measured results.")


def _png(figure) -> bytes:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    plt.close(figure)
    return buffer.getvalue()


def _figures(data: ReportData) -> dict[str, Image | None]:
    per_channel = [sorted(set(data.levels[:, c].tolist())) for c in range(4)]
    positions = figures.fixed_level_indices(min(len(v) for v in per_channel))
    held = ", ".join(str(p + 1) for p in positions)
    held_levels = ", ".join(str(per_channel[0][p]) for p in positions)
    chosen = swatches.swatches(data, swatches.chosen_rows(data.levels))
    worst = swatches.swatches(data, swatches.worst_rows(data.delta_E_1976, WORST_SHOWN))
    drift = figures_colour.drift_figure(data)
    return {
        "distribution": Image("delta-e-distribution.png", _png(figures.distribution_figure(data)),
                              "histogram and cumulative curve of delta E with class bands",
                              "Left: how many patterns fall at each ΔE (log scale), ΔE*ab "
                              "filled, ΔE00 outlined. Right: the share of patterns at or below "
                              "each ΔE. Grey and white bands are the tolerance classes; the "
                              "dashed line is the upper limit of class B (6.5)."),
        "grid": Image("delta-e-grid.png", _png(figures.small_multiples_figure(data)),
                      "small multiples of mean delta E over pairs of channels",
                      "How to read it: each row is one pair of channels, whose levels form "
                      "the axes of its three heat maps; the two other channels are held, "
                      f"both at the same level index: {held} (left to right; for R: "
                      f"levels {held_levels}). A cell's colour is the mean ΔE*ab "
                      "of the patterns there (one pattern per cell, unless repeated); "
                      "brighter is worse, on one scale for all panels; × marks a mean above "
                      "6.5, outside class B. Read a row left to right to see how the two "
                      "other channels' output changes the agreement."),
        "trend": Image("delta-e-by-level.png", _png(figures.trend_figure(data)),
                       "delta E against each channel level",
                       "Mean (solid) and 95th percentile (dashed) of ΔE*ab over all patterns "
                       "that have the channel at that level, the others at every level."),
        "chromaticity": Image("chromaticity-xy.png",
                              _png(figures_colour.chromaticity_figure(data)),
                              "CIE 1931 xy diagram of measured and simulated colour",
                              "Each pattern's measured (blue dots) and simulated (orange "
                              "squares) chromaticity; right, a zoom where a line joins the two "
                              "of each pattern, coloured by its ΔE*ab."),
        "drift": None if drift is None else Image(
            "reference-drift.png", _png(drift), "reference pattern drift over the run",
            "Y in lx (right axis: change from the first reading) and x, y of the reference "
            "pattern against the step at which it was read; top axis: minutes since start."),
        "chosen": Image("swatches-chosen.png", _png(figures_colour.swatch_figure(
            data, chosen, "Chosen patterns: measured (left) and simulated (right)")),
            "swatches of chosen patterns", "Landmark patterns: all channels lowest, middle, "
            "highest, and each channel alone at its highest."),
        "worst": Image("swatches-worst.png", _png(figures_colour.swatch_figure(
            data, worst, f"The {len(worst)} worst patterns: measured (left) and simulated "
            "(right)")), "swatches of the worst patterns",
            f"The {len(worst)} patterns of largest ΔE*ab."),
    }


def write_report(store_path, grid_run: int, char_run: int | None, out_dir,
                 image_sources: ImageSources | None = None, compared=None,
                 view_page=None) -> Path:
    """Write ``summary.json``, one PNG per figure and ``report.html`` into ``out_dir``.

    ``char_run`` None: the only characterisation run the grid run was simulated from.
    ``image_sources``: renders (and photographs) of chosen patterns for the section of
    comparison images (:mod:`rig.report.comparisons`), figures in ``out_dir/comparisons``.
    ``compared``: the run's comparison (white D65), when the caller has computed it.
    ``view_page``: a ``rig view`` page to link (by its path relative to ``out_dir``; it may
    be written afterwards). Returns the path of ``report.html``. Raises
    :class:`rig.errors.InputError` on an unknown run, a run that was not simulated, or a
    store that does not exist.
    """
    out_dir = prepare_output_dir(out_dir)
    data = load_report_data(store_path, grid_run, char_run, compared)
    summary = build_summary(data, swatches.gamut_counts(data))
    comparisons = (None if image_sources is None else build_comparisons(
        image_sources, out_dir, summary["grid_run"]["run_id"],
        summary["characterization_run"]["run_id"]))
    if comparisons is not None:
        summary["image_comparisons"] = {k: v for k, v in comparisons.items()
                                        if not k.startswith("_")}
    write_output(out_dir / "summary.json", summary_json(summary))
    images = _figures(data)
    for image in images.values():
        if image is not None:
            write_output(out_dir / image.file_name, image.png)
    grid = summary["grid_run"]
    title = (f"Tolerance report: run {grid['run_id']} ({grid['campaign_name']}) against its "
             f"simulation from run {summary['characterization_run']['run_id']}")
    body = [
        ("glance", "At a glance", sections.glance_section(summary)),
        ("tolerance", "Tolerance classes", sections.tolerance_section(summary)),
        ("distribution", "Distribution of ΔE", image_html(images["distribution"])),
        ("grid", "ΔE over the grid", image_html(images["grid"])),
        ("trend", "ΔE against each channel's level", image_html(images["trend"])),
        ("region", "Where simulation and measurement agree",
         sections.region_section(summary)),
        ("chromaticity", "Measured against simulated chromaticity",
         image_html(images["chromaticity"])),
        ("drift", "Drift of the reference pattern",
         sections.drift_section(summary, images["drift"])),
        ("swatches", "Colour comparison", sections.gamut_note(summary)
         + image_html(images["chosen"]) + image_html(images["worst"])),
    ]
    if comparisons is not None:
        body.append(("images", "Renders against photographs",
                     comparisons_section(comparisons)))
    if view_page is not None:
        body.append(("view", "The room under any pattern", sections.view_section(
            os.path.relpath(Path(view_page).absolute(), out_dir.absolute()))))
    body.append(("metadata", "Runs, devices and software", sections.metadata_section(summary)))
    page = out_dir / "report.html"
    write_output(page, page_html(title, VIRTUAL_BANNER if data.virtual else None, body))
    return page
