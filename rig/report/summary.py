"""``summary.json``: the tolerance report as data, byte for byte reproducible.

The schema is documented in ``docs/report.md``. Reproducible means: nothing
of the report run itself (no time of writing), keys sorted, and every float
written with 6 significant digits, so the same store gives the same bytes.
"""

from __future__ import annotations

import json
import math
from datetime import datetime

import numpy as np

from rig import __version__
from rig.report.data import LEVEL_COLUMNS, WHITE, ReportData
from rig.report.region import REQUIRED_PERCENT, Region, region_within_class_B
from rig.store.store import RunRecord
from sim.colour.comparison import summarise
from sim.colour.tolerance import CLASS_B_LIMIT, summary_statistics, tolerance_table
from sim.instruments.channels import CHANNELS

SCHEMA = "spectral-rig/report-summary/1"
SIGNIFICANT_DIGITS = 6


def run_metadata(record: RunRecord) -> dict:
    return {
        "run_id": record.run_id,
        "uid": record.uid,
        "campaign_name": record.campaign_name,
        "status": record.status,
        "stop_reason": record.stop_reason,
        "virtual": record.virtual,
        "measured_by": record.measured_by,
        "device_identities": record.device_identities,
        "software_version": record.software_version,
        "plan_steps": record.plan_steps,
        "started_at": record.started_at.isoformat(),
        "stopped_at": record.stopped_at.isoformat() if record.stopped_at else None,
    }


def by_channel_level(data: ReportData) -> dict:
    """Per channel, per level of it: n, ΔE statistics, fraction within class B."""
    levels = data.levels
    breakdown = {}
    for c, channel in enumerate(CHANNELS):
        rows = []
        for level in np.unique(levels[:, c]):
            at = levels[:, c] == level
            rows.append({
                "level": int(level),
                "n": int(at.sum()),
                "cie1976": summary_statistics(data.delta_E_1976[at]),
                "ciede2000": summary_statistics(data.delta_E_2000[at]),
                "fraction_within_B": float(np.mean(data.delta_E_1976[at] <= CLASS_B_LIMIT)),
            })
        breakdown[channel] = rows
    return breakdown


def reference_drift(data: ReportData) -> dict:
    """The reference pattern's readings: Y (lx) and xy, first to last, and their spread."""
    ref = data.references.dropna(subset=["Y", "cie_x", "cie_y"])
    if ref.empty:
        return {"n": 0}
    Y, x, y = (ref[k].to_numpy() for k in ("Y", "cie_x", "cie_y"))
    shift = np.hypot(x - x[0], y - y[0])
    return {
        "n": int(len(ref)),
        "levels": [int(v) for v in ref[list(LEVEL_COLUMNS)].iloc[0]],
        "Y_lx": {"first": Y[0], "last": Y[-1], "min": Y.min(), "max": Y.max()},
        "Y_change_percent": 100.0 * (Y[-1] - Y[0]) / Y[0],
        "xy_first": [x[0], y[0]],
        "xy_last": [x[-1], y[-1]],
        "xy_max_shift_from_first": shift.max(),
    }


def region_summary(region: Region | None) -> dict | None:
    if region is None:
        return None
    return {
        "rule": region.rule,
        "constraints": [{"channel": c.channel, "min": c.minimum, "max": c.maximum}
                        for c in region.constraints],
        "patterns": region.patterns,
        "fraction_of_patterns": region.fraction_of_patterns,
        "within_B": region.within,
        "fraction_within_B": region.fraction_within,
    }


def build_summary(data: ReportData, gamut_outside: dict[str, int] | None = None) -> dict:
    """The summary as a dict of plain JSON types (floats not yet rounded)."""
    base = summarise(data.compared.comparison)
    region = region_within_class_B(data.levels, data.delta_E_1976)
    summary = {
        "schema": SCHEMA,
        "report_software_version": __version__,
        "virtual": data.virtual,
        "grid_run": run_metadata(data.grid),
        "characterization_run": run_metadata(data.characterization),
        "simulation_software_version": data.simulation_software_version,
        "comparison": {"white": WHITE, "mode": "relative: each colour scaled to Y = 100",
                       "classes_scored_on": "cie1976"},
        "n": base["n"],
        "excluded": data.compared.excluded,
        "delta_e": base["delta_e"],
        "illuminance_error_percent": base["illuminance_error_percent"],
        "delta_uv": base["delta_uv"],
        "classes": {"cie1976": base["classes"],
                    "ciede2000": tolerance_table(data.delta_E_2000)},
        "by_channel_level": by_channel_level(data),
        "region_within_B": {"class_limit": CLASS_B_LIMIT,
                            "required_fraction": REQUIRED_PERCENT / 100,
                            "found": region_summary(region)},
        "reference_drift": reference_drift(data),
    }
    if gamut_outside is not None:
        summary["srgb_gamut_outside"] = gamut_outside
    if data.device_changes:  # only then: a run on its own instruments keeps its summary
        summary["grid_run"]["device_changes"] = list(data.device_changes)
    return summary


def fixed_floats(value):
    """``value`` with every float at :data:`SIGNIFICANT_DIGITS` and NaN/inf as None."""
    if isinstance(value, dict):
        return {str(k): fixed_floats(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [fixed_floats(v) for v in value]
    if isinstance(value, bool | int | np.bool_) and not isinstance(value, np.floating):
        return bool(value) if isinstance(value, bool | np.bool_) else int(value)
    if isinstance(value, float | np.floating):
        value = float(value)
        if not math.isfinite(value):
            return None
        return float(f"{value:.{SIGNIFICANT_DIGITS}g}")
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, datetime):
        return value.isoformat()
    return value


def summary_json(summary: dict) -> str:
    """The text of ``summary.json``: sorted keys, 2-space indent, fixed floats, final newline."""
    return json.dumps(fixed_floats(summary), sort_keys=True, indent=2, ensure_ascii=False,
                      allow_nan=False) + "\n"
