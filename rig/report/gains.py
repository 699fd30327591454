"""``rig report`` of a gains run: the measured illumination-gain matrix against the simulated.

From a :class:`rig.analysis.gains.GainComparison` (what ``rig compare --gains`` prints):
two heat maps of luminaire.channel (rows, each at its highest measured level) by sensor
(columns), one of the illuminance error ``simulated / measured - 1`` in % on a diverging
map centred on 0, one of Δu'v'; the worst entries; what they point to (the comparison's
findings); and ``summary.json``'s ``gains`` object, whose ``summary`` is the one of
``rig compare --gains --json``. Written into one folder by :func:`write_gains_report`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from html import escape
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import TwoSlopeNorm  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from rig import __version__  # noqa: E402
from rig.errors import InputError  # noqa: E402
from rig.io.output import prepare_output_dir, write_output  # noqa: E402
from rig.report.html import Image, image_html, page_html, table_html  # noqa: E402
from rig.report.summary import run_metadata, summary_json  # noqa: E402
from rig.report.write import VIRTUAL_BANNER, _png  # noqa: E402

SCHEMA = "spectral-rig/gains-report/1"
WORST_SHOWN = 10
"""Entries in the worst table (as ``rig compare --gains`` lists by default)."""
CHANNEL_ORDER = ("R", "G", "B", "Y", "W")
ERROR_FLOOR = 0.01
"""The diverging scale reaches at least ±1 %: the issue's agreement per entry, so that
errors within it stay pale."""
VIRTUAL_TAG = "\n[VIRTUAL LAB: simulated instruments]"


def _natural(name: str) -> list:
    """``L2`` before ``L10``."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name)]


@dataclass(frozen=True)
class GainMatrix:
    """One value per (luminaire.channel, sensor) at each channel's highest measured level."""

    rows: tuple[tuple[str, str, int], ...]
    """(luminaire, channel, level) of each row: natural luminaire order, channels R G B Y W."""
    heads: tuple[str, ...]
    sensors: tuple[str, ...]
    """Each column's sensor (its head's)."""
    error: np.ndarray
    """(rows, columns) ``simulated / measured - 1``; NaN where unknown."""
    delta_uv: np.ndarray
    resolved: np.ndarray | None = None
    """(rows, columns) whether the meter resolves the entry (its cell coloured; grey else)."""

    @property
    def row_labels(self) -> list[str]:
        return [f"{lum}.{channel}" for lum, channel, _ in self.rows]

    @property
    def column_labels(self) -> list[str]:
        return [s if s == h or not h else f"{s}\n(head {h})"
                for h, s in zip(self.heads, self.sensors, strict=True)]

    @property
    def levels(self) -> tuple[int, ...]:
        return tuple(sorted({level for _, _, level in self.rows}))

    def level_text(self) -> str:
        levels = self.levels
        return (f"level {levels[0]}" if len(levels) == 1
                else "each channel's highest measured level")


def gain_matrix(comparison) -> GainMatrix:
    """The heat maps' values from the comparison's entries."""
    top: dict[tuple[str, str], int] = {}
    for e in comparison.entries:
        top[(e.luminaire, e.channel)] = max(top.get((e.luminaire, e.channel), e.level), e.level)
    rank = {c: i for i, c in enumerate(CHANNEL_ORDER)}
    keys = sorted(top, key=lambda k: (_natural(k[0]), rank.get(k[1], len(rank)), k[1]))
    heads = tuple(comparison.measured.heads) or tuple(dict.fromkeys(e.head
                                                                     for e in comparison.entries))
    sensor_of = {e.head: e.sensor for e in comparison.entries}
    row = {k: i for i, k in enumerate(keys)}
    column = {h: j for j, h in enumerate(heads)}
    error = np.full((len(keys), len(heads)), np.nan)
    delta_uv = np.full_like(error, np.nan)
    resolved = np.zeros(error.shape, bool)
    for e in comparison.entries:
        key = (e.luminaire, e.channel)
        if e.level == top[key] and e.head in column:
            error[row[key], column[e.head]] = e.error
            delta_uv[row[key], column[e.head]] = e.delta_uv
            resolved[row[key], column[e.head]] = e.resolved
    return GainMatrix(tuple((lum, ch, top[(lum, ch)]) for lum, ch in keys), heads,
                      tuple(sensor_of.get(h, h) for h in heads), error, delta_uv, resolved)


def _heat_map(matrix: GainMatrix, values: np.ndarray, texts: list[list[str]], cmap: str, norm,
              colour_label: str, title: str) -> Figure:
    n_rows, n_columns = values.shape
    fig, ax = plt.subplots(figsize=(max(6.5, 2.8 + 1.15 * n_columns), 1.9 + 0.3 * n_rows), dpi=100,
                           layout="constrained")
    # an entry the meter does not resolve keeps its number but no colour: its error is the
    # meter's noise, and coloured it would set the scale
    shown = values if matrix.resolved is None else np.where(matrix.resolved, values, np.nan)
    masked = np.ma.masked_invalid(shown)
    colours = plt.get_cmap(cmap).with_extremes(bad="0.85")
    image = ax.imshow(masked, cmap=colours, norm=norm, aspect="auto", interpolation="nearest")
    for i in range(n_rows):
        for j in range(n_columns):
            shade = float(norm(shown[i, j])) if np.isfinite(shown[i, j]) else 0.5
            dark = shade < 0.55 if cmap == "viridis" else not 0.2 <= shade <= 0.8
            ax.text(j, i, texts[i][j], ha="center", va="center", fontsize=7,
                    color="white" if dark else "black")
    ax.set_xticks(range(n_columns), matrix.column_labels, fontsize=8)
    ax.set_yticks(range(n_rows), matrix.row_labels, fontsize=7)
    ax.xaxis.tick_top()
    ax.set_xlabel("sensor (meter head)")
    ax.set_ylabel("luminaire.channel")
    colorbar = fig.colorbar(image, ax=ax, shrink=max(0.3, min(1.0, 12 / max(n_rows, 1))))
    colorbar.set_label(colour_label)
    ax.set_title(title, fontsize=10)
    return fig


def error_texts(matrix: GainMatrix) -> list[list[str]]:
    """Each cell's text: the error in % with its sign, one decimal; ``n/a`` where unknown."""
    return [[f"{100 * v:+.1f}" if np.isfinite(v) else "n/a" for v in row] for row in matrix.error]


def delta_uv_texts(matrix: GainMatrix) -> list[list[str]]:
    return [[f"{v:.4f}" if np.isfinite(v) else "n/a" for v in row] for row in matrix.delta_uv]


def error_heat_map(comparison, matrix: GainMatrix | None = None, virtual: bool = False
                   ) -> Figure:
    """Luminaire.channel x sensor, colour and text ``simulated / measured - 1`` in %."""
    matrix = matrix or gain_matrix(comparison)
    scored = matrix.error if matrix.resolved is None else \
        np.where(matrix.resolved, matrix.error, np.nan)
    finite = np.abs(scored[np.isfinite(scored)])
    limit = 100 * max(ERROR_FLOOR, float(finite.max()) if finite.size else 0.0)
    norm = TwoSlopeNorm(vcenter=0.0, vmin=-limit, vmax=limit)
    return _heat_map(matrix, 100 * matrix.error, error_texts(matrix), "RdBu_r", norm,
                     "simulated / measured − 1 (%)",
                     f"Illuminance error per gain at {matrix.level_text()}"
                     + (VIRTUAL_TAG if virtual else ""))


def delta_uv_heat_map(comparison, matrix: GainMatrix | None = None, virtual: bool = False
                      ) -> Figure:
    """Luminaire.channel x sensor, colour and text Δu'v' (CIE 1976 UCS)."""
    from matplotlib.colors import Normalize

    matrix = matrix or gain_matrix(comparison)
    scored = matrix.delta_uv if matrix.resolved is None else \
        np.where(matrix.resolved, matrix.delta_uv, np.nan)
    finite = scored[np.isfinite(scored)]
    top = max(1e-3, float(finite.max()) if finite.size else 0.0)
    return _heat_map(matrix, matrix.delta_uv, delta_uv_texts(matrix), "viridis",
                     Normalize(0.0, top), "Δu'v' (simulated against measured)",
                     f"Chromaticity difference per gain at {matrix.level_text()}"
                     + (VIRTUAL_TAG if virtual else ""))


# -- the page's parts -------------------------------------------------------------------------

def _entry_json(entry) -> dict:
    return entry.as_json()


def gains_summary(comparison, worst: int = WORST_SHOWN) -> dict:
    """``summary.json``'s ``gains`` object: ``summary`` (as ``rig compare --gains --json``),
    the findings, the worst entries and the heat maps' matrices."""
    matrix = gain_matrix(comparison)
    measured = comparison.measured
    return {"run": measured.run_id, "scene": comparison.scene_name,
            "channels": comparison.channels_label, "measured_by": measured.measured_by,
            "virtual": measured.virtual, "summary": comparison.summary(),
            "findings": list(comparison.findings),
            "worst": [_entry_json(e) for e in comparison.worst(worst)],
            "matrix": {"rows": matrix.row_labels, "levels": [r[2] for r in matrix.rows],
                       "heads": list(matrix.heads), "sensors": list(matrix.sensors),
                       "error": matrix.error.tolist(), "delta_uv": matrix.delta_uv.tolist()}}


def _pct(value, digits: int = 2, sign: bool = True) -> str:
    if value is None or not np.isfinite(value):
        return "n/a"
    return f"{100 * value:{'+' if sign else ''}.{digits}f} %"


def glance_html(comparison, virtual: bool) -> str:
    s = comparison.summary()
    measured = comparison.measured
    levels = sorted({e.level for e in comparison.entries})
    by = escape(measured.measured_by)
    by = f"<b>{by}</b>" if measured.virtual else by
    return (f"<p>Gains run {measured.run_id}, measured by {by}, against the room "
            f"<code>{escape(comparison.scene_name)}</code> simulated "
            f"from {escape(comparison.channels_label)}"
            f"{' (VIRTUAL characterisation)' if virtual and not measured.virtual else ''}."
            f" {s['entries']} entries (luminaire x channel x level x sensor; levels "
            f"{', '.join(map(str, levels))}), each the light of one channel alone less the "
            "dark's.</p>"
            + table_html(["entries", "|error| mean", "|error| max", "within 1 %",
                          "Δu'v' mean", "Δu'v' max"],
                         [[str(s["entries"]), _pct(s["error_abs_mean"], sign=False),
                           _pct(s["error_abs_max"], sign=False), str(s["within_1_percent"]),
                           _num(s["delta_uv_mean"], 4), _num(s["delta_uv_max"], 4)]],
                         table_id="gains-statistics", text_columns=0))


def _num(value, digits: int = 3) -> str:
    return "n/a" if value is None or not np.isfinite(value) else f"{value:.{digits}f}"


def worst_html(comparison, worst: int = WORST_SHOWN) -> str:
    tag = " (VIRTUAL)" if comparison.measured.virtual else ""
    rows = []
    for e in comparison.worst(worst):
        sem = "" if not np.isfinite(e.measured_sem_lx) else f" ± {e.measured_sem_lx:.3g}"
        rows.append([escape(e.luminaire), escape(e.channel), str(e.level), escape(e.sensor),
                     f"{e.measured_lx:.4g}{sem}", f"{e.simulated_lx:.4g}", _pct(e.error),
                     _num(e.delta_uv, 4), _pct(e.indirect_share, 1, sign=False)])
    return ("<p>The entries of largest |error|, at every level measured. Measured lx is the "
            "mean over the step's readings less the dark's (± its standard error where the "
            "step was read more than once); the interreflected share is the simulated light "
            "that reached the sensor after at least one bounce.</p>"
            + table_html(["luminaire", "channel", "level", "sensor", f"measured lx{tag}",
                          "simulated lx", "error", "Δu'v'", "interreflected share"], rows,
                         table_id="gains-worst", text_columns=2))


def findings_html(comparison) -> str:
    if not comparison.findings:
        return ("<p id=\"gains-findings\">No pattern in the errors: no luminaire or sensor "
                "whose entries share one error beyond 1 %, and no growth of the error with "
                "the interreflected share. What remains is noise, or a cause local to single "
                "entries.</p>")
    items = "".join(f"<li>{escape(f)}</li>" for f in comparison.findings)
    return ("<p>Read at the highest level measured, where noise matters least: a luminaire "
            "whose every sensor is off by one share points to its photometric file, "
            "intensity or characterisation; a sensor off under every luminaire to its head "
            "(where it stands, its calibration); errors that grow with the interreflected "
            f"share to a reflectance.</p><ul id=\"gains-findings\">{items}</ul>")


def gains_section(comparison, images: dict[str, Image]) -> list[tuple[str, str, str]]:
    """The report's sections of a gain comparison: (id, heading, HTML)."""
    return [("gains-error", "Illuminance error per gain", image_html(images["error"])),
            ("gains-delta-uv", "Chromaticity difference per gain",
             image_html(images["delta_uv"])),
            ("gains-worst-entries", "The worst entries", worst_html(comparison)),
            ("gains-findings-section", "What the errors point to", findings_html(comparison))]


def gains_images(comparison, virtual: bool) -> dict[str, Image]:
    matrix = gain_matrix(comparison)
    where = matrix.level_text()
    return {
        "error": Image("gains-error.png", _png(error_heat_map(comparison, matrix, virtual)),
                       "heat map of the illuminance error per luminaire channel and sensor",
                       f"Rows: each luminaire's each channel alone at {where}; columns: the "
                       "sensors, where the meter heads stand. Each cell is simulated / "
                       "measured − 1 in %, written in it; the diverging colours are centred "
                       "on 0 (red: the model gives more light than measured, blue: less), "
                       "reaching at least ±1 %. A row of one colour points to the luminaire, a "
                       "column to the sensor."),
        "delta_uv": Image("gains-delta-uv.png",
                          _png(delta_uv_heat_map(comparison, matrix, virtual)),
                          "heat map of delta u'v' per luminaire channel and sensor",
                          "The same entries: Δu'v' (CIE 1976 UCS) between the simulated and "
                          "the measured chromaticity of each gain, written in each cell."),
    }


# -- the folder -----------------------------------------------------------------------------

def is_gains_run(record) -> bool:
    """True for a campaign run whose campaign is ``patterns.gains``."""
    from rig.campaign.plan import GainsPatterns
    from rig.config.campaigns import campaign_from_toml

    if record.run_kind != "campaign":
        return False
    try:
        campaign = campaign_from_toml(record.campaign_toml, f"run {record.run_id} campaign")
    except InputError:
        return False
    return isinstance(campaign.patterns, GainsPatterns)


def characterization_runs(store, but: int) -> list[int]:
    """Ids of the store's characterisation runs (``patterns.single_channel``), ``but`` aside."""
    from rig.campaign.plan import SingleChannelPatterns
    from rig.config.campaigns import campaign_from_toml

    found = []
    for record in store.runs():
        if record.run_id == but or record.run_kind != "campaign":
            continue
        try:
            campaign = campaign_from_toml(record.campaign_toml, "campaign")
        except InputError:
            continue
        if isinstance(campaign.patterns, SingleChannelPatterns):
            found.append(record.run_id)
    return found


def resolve_characterization(store, gains_run: int, char_run: int | None) -> int:
    if char_run is not None:
        store.require_runs(char_run)
        return char_run
    found = characterization_runs(store, gains_run)
    if len(found) == 1:
        return found[0]
    if not found:
        raise InputError(f"{store.path}: no characterisation run to simulate gains run "
                         f"{gains_run} from; give --characterization CHAR_RUN")
    raise InputError(f"{store.path}: characterisation runs {', '.join(map(str, found))}; "
                     f"choose the one gains run {gains_run} is simulated from with "
                     "--characterization")


def _metadata_html(summary: dict) -> str:
    from rig.report.sections import runs_table

    return (runs_table((("gains run", summary["gains_run"]),
                        ("characterisation run", summary["characterization_run"])))
            + f"<p>Report by spectral-rig {escape(summary['report_software_version'])}.</p>")


def write_gains_report(store_path, gains_run: int, char_run: int | None, out_dir,
                       scene_path=None, quality: str = "normal", comparison=None,
                       meter_model: str | None = None) -> Path:
    """Write ``summary.json``, ``gains-error.png``, ``gains-delta-uv.png`` and ``report.html``
    of gains run ``gains_run`` into ``out_dir``; return the path of ``report.html``.

    ``char_run`` None: the store's only characterisation run. ``comparison``: the
    :class:`~rig.analysis.gains.GainComparison`, when the caller has it (else
    :func:`rig.analysis.gains.compare_gains` of the run, in ``scene_path`` or the rig's
    scene, at transport ``quality``).
    """
    from rig.store.store import Store

    with Store.existing(store_path, read_only=True) as store:
        store.require_runs(gains_run)
        record = store.run(gains_run)
        if not is_gains_run(record):
            raise InputError(f"{store.path}: run {gains_run} ({record.campaign_name}) is not a "
                             "gains run (patterns.gains)")
        char_run = resolve_characterization(store, gains_run, char_run)
        characterization = store.run(char_run)
    if comparison is None:
        from rig.analysis.gains import compare_gains

        comparison = compare_gains(store_path, gains_run, char_run, scene_path, quality,
                                   meter_model)
    out_dir = prepare_output_dir(out_dir)
    virtual = record.virtual or characterization.virtual
    summary = {"schema": SCHEMA, "report_software_version": __version__, "virtual": virtual,
               "gains_run": run_metadata(record),
               "characterization_run": run_metadata(characterization),
               "gains": gains_summary(comparison)}
    write_output(out_dir / "summary.json", summary_json(summary))
    images = gains_images(comparison, virtual)
    for image in images.values():
        write_output(out_dir / image.file_name, image.png)
    body = [("glance", "At a glance", glance_html(comparison, virtual)),
            *gains_section(comparison, images),
            ("metadata", "Runs, devices and software", _metadata_html(summary))]
    title = (f"Gain report: run {gains_run} ({record.campaign_name}) against the room "
             f"{comparison.scene_name} simulated from run {char_run}")
    page = out_dir / "report.html"
    write_output(page, page_html(title, VIRTUAL_BANNER if virtual else None, body))
    return page
