"""``rig report`` of a tune of several luminaires (``rig tune --targets``): every head's
convergence, the power per step and the final levels, into one folder.

Read back from the store alone (:func:`rig.tune.lighting.stored_lighting_steps`: the run's
whole steps, each head's readings), scored against the run's own targets and tolerances as
the loop scored them (:func:`sim.instruments.lighting_control.score`); the power is the
rig's electrical watts (its ``watts`` and ``power_curve``) at each step's levels. No room
is solved: the report needs no characterisation or scene.

``summary.json`` (schema ``spectral-rig/tune-targets-report/1``, docs/report.md) follows
the keys of ``rig tune --targets --json``: ``converged``, ``power_w``, ``levels``,
``sensors`` (each with its ``target``, ``measured`` and ``measured_sem``) and ``steps``
(each with every head's reading, E error and ΔE*ab); ``tune-convergence.png`` and
``report.html``.
"""

from __future__ import annotations

from dataclasses import dataclass
from html import escape
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.ticker import FuncFormatter  # noqa: E402

from rig import __version__  # noqa: E402
from rig.errors import InputError  # noqa: E402
from rig.io.output import prepare_output_dir, write_output  # noqa: E402
from rig.report.html import Image, image_html, page_html, table_html  # noqa: E402
from rig.report.summary import run_metadata, summary_json  # noqa: E402
from rig.report.write import VIRTUAL_BANNER, _png  # noqa: E402

SCHEMA = "spectral-rig/tune-targets-report/1"
VIRTUAL_TAG = "  [VIRTUAL LAB: simulated instruments]"
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "*")


@dataclass(frozen=True)
class LightingTuneData:
    """A tune run of several luminaires, every step scored at every head."""

    record: object
    request: object
    rig: object
    heads: tuple[str, ...]
    sensors: tuple[str, ...]
    """Each head's scene sensor."""
    targets: tuple
    """Each head's :class:`~sim.instruments.lighting_control.SensorTarget`, or None."""
    indices: tuple[int, ...]
    phases: tuple[str, ...]
    settings: tuple[dict, ...]
    """Each step's levels: luminaire -> channel -> level."""
    measured: np.ndarray
    """(steps, heads, 3) mean XYZ (lx)."""
    sem: np.ndarray
    """(steps, heads, 3) its standard error (NaN with one reading)."""
    readings: np.ndarray
    """(steps, heads) readings averaged."""
    delta_e: np.ndarray
    """(steps, heads) ΔE*ab to the target (NaN without a colour target)."""
    e_error: np.ndarray
    """(steps, heads) measured / target E - 1 (NaN without a target)."""
    fit: np.ndarray
    """(steps, heads) <= 1 meets the target."""
    power_w: np.ndarray | None
    """(steps,) electrical W, None when a luminaire states no watts."""

    @property
    def virtual(self) -> bool:
        return self.record.virtual

    @property
    def aimed(self) -> list[int]:
        return [i for i, t in enumerate(self.targets) if t is not None]

    @property
    def converged(self) -> bool:
        return bool(len(self.indices)) and bool((self.fit[-1, self.aimed] <= 1.0).all())


def is_lighting_tune(record) -> bool:
    from rig.tune.targets import is_targets_request

    return record.run_kind == "tune" and is_targets_request(record.campaign_toml)


def rig_power_w(rig, setting: dict) -> float | None:
    """Electrical W of every luminaire at ``setting`` (None when one states no watts)."""
    if any(lum.watts is None for lum in rig.luminaires):
        return None
    return float(sum(lum.power_w([setting[lum.name][c] for c in lum.channels])
                     for lum in rig.luminaires))


def load_lighting_tune(db, run_id: int) -> LightingTuneData:
    from rig.config.rigs import rig_from_toml
    from rig.store.settings import decode_setting
    from rig.store.store import Store
    from rig.tune.lighting import stored_lighting_steps
    from rig.tune.targets import targets_request_from_toml
    from sim.instruments.lighting_control import score
    from sim.instruments.tuning import Tolerances

    with Store.existing(db, read_only=True) as store:
        store.require_runs(run_id)
        record = store.run(run_id)
        if not is_lighting_tune(record):
            raise InputError(f"{store.path}: run {run_id} is a {record.run_kind} run, not a "
                             "tune of several luminaires (rig tune --targets)")
        request = targets_request_from_toml(record.campaign_toml, f"run {run_id} tune request")
        rig = rig_from_toml(record.rig_toml, f"run {run_id} rig")
        heads = tuple(h.name for _, h in rig.heads())
        stored = stored_lighting_steps(store, run_id, heads)
    sensors = tuple(h.sensor for _, h in rig.heads())
    goals = {g.sensor: g for g in request.goals}
    targets = tuple(goals.get(s) for s in sensors)
    n = len(stored)
    measured = np.full((n, len(heads), 3), np.nan)
    sem = np.full_like(measured, np.nan)
    readings = np.zeros((n, len(heads)), dtype=np.int64)
    for k, step in enumerate(stored):
        measured[k], sem[k] = step.mean_and_sem
        readings[k] = np.isfinite(step.readings[..., 1]).sum(axis=1)
    delta_e, e_error, fit = score(measured, targets,
                                  Tolerances(request.tolerance_de, request.tolerance_e))
    settings = tuple(decode_setting(s.setting, f"run {run_id} step {s.index}")
                     for s in stored)
    powers = [rig_power_w(rig, s) for s in settings]
    power = None if any(p is None for p in powers) else np.array(powers, dtype=np.float64)
    return LightingTuneData(record, request, rig, heads, sensors, targets,
                            tuple(s.index for s in stored), tuple(s.phase for s in stored),
                            settings, measured, sem, readings, delta_e, e_error, fit, power)


# -- summary.json ---------------------------------------------------------------------------

def _none(value):
    return None if value is None or not np.isfinite(value) else float(value)


def _target_json(target) -> dict | None:
    if target is None:
        return None
    return {"E": target.E_lx, "E_min": target.floor,
            **({} if target.xy is None else {"x": target.xy[0], "y": target.xy[1]})}


def _reading_json(data: LightingTuneData, k: int, i: int) -> dict:
    return {"sensor": data.sensors[i],
            "measured": {c: _none(v) for c, v in zip("XYZ", data.measured[k, i], strict=True)},
            "measured_sem": {c: _none(v) for c, v in zip("XYZ", data.sem[k, i], strict=True)},
            "readings": int(data.readings[k, i]), "e_error": _none(data.e_error[k, i]),
            "delta_e": _none(data.delta_e[k, i]),
            "met": None if data.targets[i] is None else bool(data.fit[k, i] <= 1.0)}


def lighting_tune_summary(data: LightingTuneData) -> dict:
    request = data.request
    steps = [{"index": index, "phase": phase, "levels": setting,
              "power_w": None if data.power_w is None else float(data.power_w[k]),
              "heads_met": int((data.fit[k, data.aimed] <= 1.0).sum()),
              "heads": {h: _reading_json(data, k, i) for i, h in enumerate(data.heads)}}
             for k, (index, phase, setting) in enumerate(zip(data.indices, data.phases,
                                                             data.settings, strict=True))]
    sensors = {}
    for i, head in enumerate(data.heads):
        entry = {"head": head, "target": _target_json(data.targets[i])}
        if steps:
            last = _reading_json(data, len(steps) - 1, i)
            entry.update({k: v for k, v in last.items() if k != "sensor"})
        sensors[data.sensors[i]] = entry
    from rig.tune.targets import LIGHTING_OBJECTIVES

    return {"schema": SCHEMA, "report_software_version": __version__,
            "virtual": data.virtual, "run": run_metadata(data.record),
            "measured_by": data.record.measured_by,
            "request": {"objective": request.objective,
                        "objective_means": LIGHTING_OBJECTIVES[request.objective],
                        "tolerance_de": request.tolerance_de,
                        "tolerance_e": request.tolerance_e, "max_steps": request.max_steps,
                        "readings": request.readings,
                        "characterization": request.characterization,
                        "scene": request.scene, "quality": request.quality},
            "converged": data.converged, "status": data.record.status,
            "reason": data.record.stop_reason,
            "power_w": None if data.power_w is None or not steps else float(data.power_w[-1]),
            "levels": data.settings[-1] if steps else {}, "sensors": sensors, "steps": steps}


# -- the figure -----------------------------------------------------------------------------

def _two_five(value: float, _) -> str:
    """A log axis' minor tick label at 2 and 5 times a power of ten only."""
    if value <= 0:
        return ""
    lead = value / 10 ** np.floor(np.log10(value))
    return f"{value:g}" if round(lead) in (2, 5) else ""


def convergence_figure(data: LightingTuneData) -> Figure:
    """Per step: each head's E error (%) and ΔE*ab against the tolerances, and the power."""
    request = data.request
    index = np.array(data.indices)
    coloured = [i for i in data.aimed if data.targets[i].xy is not None]
    panels = 2 + (data.power_w is not None)
    fig, axes = plt.subplots(1, panels, figsize=(5.2 * panels, 4.2), dpi=100,
                             layout="constrained", squeeze=False)
    axes = axes[0]
    palette = plt.get_cmap("tab10" if len(data.heads) <= 10 else "tab20")
    e_axis, de_axis = axes[0], axes[1]
    tolerance = 100 * request.tolerance_e
    e_axis.axhspan(-tolerance, tolerance, color="0.9", zorder=0,
                   label=f"tolerance ±{tolerance:g} %")
    e_axis.axhline(0, color="0.5", lw=0.8)
    for i in data.aimed:
        style = {"color": palette(i % palette.N), "marker": MARKERS[i % len(MARKERS)]}
        name = data.heads[i] + ("" if data.sensors[i] == data.heads[i]
                                else f" ({data.sensors[i]})")
        floor = ", floor" if data.targets[i].floor else ""
        e_axis.plot(index, 100 * data.e_error[:, i], lw=1.5, label=f"{name}{floor}", **style)
        if i in coloured:
            de_axis.semilogy(index, np.maximum(data.delta_e[:, i], 1e-3), lw=1.5, label=name,
                             **style)
    # symlog: linear within a few tolerances, so the band reads, a floor met far above its
    # target (or a first step far off) compressed beyond
    e_axis.set_yscale("symlog", linthresh=max(3 * tolerance, 0.1), linscale=2)
    low, high = e_axis.get_ylim()
    e_axis.set_yticks(sorted({*(t for t in e_axis.get_yticks() if low <= t <= high),
                              -tolerance, tolerance}))
    e_axis.set_ylim(low, high)
    e_axis.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    e_axis.set(xlabel="step", ylabel="illuminance error E / target − 1 (%; symlog)",
               xticks=index, title="Illuminance at each head")
    e_axis.legend(fontsize=7, ncol=2)
    if coloured:
        de_axis.axhline(request.tolerance_de, ls="--", color="0.4",
                        label=f"tolerance {request.tolerance_de:g}")
        de_axis.set(ylabel="ΔE*ab to the target (Y = 100, D65)")
        de_axis.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        de_axis.yaxis.set_minor_formatter(FuncFormatter(_two_five))
        de_axis.legend(fontsize=7, ncol=2)
    else:
        de_axis.text(0.5, 0.5, "no target has a colour:\nilluminance alone",
                     transform=de_axis.transAxes, ha="center", va="center")
    de_axis.set(xlabel="step", xticks=index, title="Colour at each head")
    if data.power_w is not None:
        axes[2].plot(index, data.power_w, "o-", color="k")
        axes[2].set(xlabel="step", ylabel="electrical power (W)", xticks=index,
                    title=f"Power (objective {request.objective})")
    fig.suptitle(f"Tune of {len(data.rig.luminaires)} luminaires to {len(data.aimed)} sensor "
                 f"targets: run {data.record.run_id}"
                 + (VIRTUAL_TAG if data.virtual else ""), fontsize=11)
    return fig


# -- the page -------------------------------------------------------------------------------

def _fmt(value, spec: str, suffix: str = "") -> str:
    return "–" if value is None or not np.isfinite(value) else f"{value:{spec}}{suffix}"


def _target_text(target) -> str:
    return "none" if target is None else escape(target.text())


def convergence_rows(data: LightingTuneData) -> list[list[str]]:
    """One row per head per step: step, phase, head, sensor, target, measured Y ± sem, x, y,
    E error, ΔE*ab, met."""
    rows = []
    for k, (index, phase) in enumerate(zip(data.indices, data.phases, strict=True)):
        for i, head in enumerate(data.heads):
            X, Y, Z = data.measured[k, i]
            total = X + Y + Z
            sem = data.sem[k, i, 1]
            met = "–" if data.targets[i] is None else ("yes" if data.fit[k, i] <= 1 else "no")
            rows.append([str(index), escape(phase), escape(head), escape(data.sensors[i]),
                         _target_text(data.targets[i]),
                         _fmt(Y, ".4g") + ("" if not np.isfinite(sem) else f" ± {sem:.2g}"),
                         _fmt(X / total if total > 0 else np.nan, ".4f"),
                         _fmt(Y / total if total > 0 else np.nan, ".4f"),
                         _fmt(100 * data.e_error[k, i], "+.2f", " %"),
                         _fmt(data.delta_e[k, i], ".3f"), met])
    return rows


def _step_rows(data: LightingTuneData) -> list[list[str]]:
    rows = []
    for k, (index, phase) in enumerate(zip(data.indices, data.phases, strict=True)):
        aimed = data.aimed
        worst = max(aimed, key=lambda i: data.fit[k, i])
        rows.append([str(index), escape(phase),
                     f"{int((data.fit[k, aimed] <= 1.0).sum())} / {len(aimed)}",
                     "–" if data.power_w is None else f"{data.power_w[k]:.2f}",
                     escape(data.heads[worst]),
                     _fmt(100 * data.e_error[k, worst], "+.2f", " %"),
                     _fmt(data.delta_e[k, worst], ".3f")])
    return rows


def final_levels_html(data: LightingTuneData) -> str:
    if not data.indices:
        return "<p>No step was stored.</p>"
    setting = data.settings[-1]
    channels = [c for c in ("R", "G", "B", "Y", "W")
                if any(c in lum.channels for lum in data.rig.luminaires)]
    rows = []
    for lum in data.rig.luminaires:
        levels = setting[lum.name]
        power = ("–" if lum.watts is None
                 else f"{lum.power_w([levels[c] for c in lum.channels]):.2f}")
        rows.append([escape(lum.name),
                     *(str(levels[c]) if c in levels else "" for c in channels), power])
    return table_html(["luminaire", *channels, "power (W)"], rows, table_id="final-levels")


def final_sensors_html(data: LightingTuneData) -> str:
    if not data.indices:
        return ""
    tag = " (VIRTUAL)" if data.virtual else ""
    rows = []
    for i, head in enumerate(data.heads):
        XYZ, sem = data.measured[-1, i], data.sem[-1, i]
        cells = [_fmt(v, ".4g") + ("" if not np.isfinite(s) else f" ± {s:.2g}")
                 for v, s in zip(XYZ, sem, strict=True)]
        met = "–" if data.targets[i] is None else ("yes" if data.fit[-1, i] <= 1 else "no")
        rows.append([escape(head), escape(data.sensors[i]), _target_text(data.targets[i]),
                     *cells, str(int(data.readings[-1, i])),
                     _fmt(100 * data.e_error[-1, i], "+.2f", " %"),
                     _fmt(data.delta_e[-1, i], ".3f"), met])
    return ("<p>The last step's reading at every head: the mean over its readings ± the "
            "standard error of that mean (where it was read more than once).</p>"
            + table_html(["head", "sensor", "target", f"X (lx){tag}", f"Y (lx){tag}",
                          f"Z (lx){tag}", "readings", "E error", "ΔE*ab", "met"], rows,
                         table_id="final-sensors", text_columns=3))


def glance_html(data: LightingTuneData) -> str:
    request, record = data.request, data.record
    state = ("converged" if data.converged else
             f"not converged ({escape(record.stop_reason or record.status)})")
    power = ("" if data.power_w is None or not data.indices
             else f" Final power {data.power_w[-1]:.2f} W.")
    return (f"<p>{len(data.rig.luminaires)} luminaires set for {len(data.aimed)} sensor "
            f"targets at {len(data.heads)} meter heads; objective "
            f"{escape(request.objective)}; tolerances ΔE*ab {request.tolerance_de:g}, "
            f"illuminance {100 * request.tolerance_e:g} % (a floor: only a shortfall "
            f"counts); {request.readings} reading(s) per head and step; "
            f"{len(data.indices)} step(s), {state}.{power} Data: "
            f"{escape(record.measured_by)}.</p>")


def write_lighting_tune_report(db, run_id: int, out_dir) -> Path:
    """Write the report of tune run ``run_id`` (of several luminaires) into ``out_dir``;
    return the path of ``report.html``."""
    data = load_lighting_tune(db, run_id)
    out_dir = prepare_output_dir(out_dir)
    write_output(out_dir / "summary.json", summary_json(lighting_tune_summary(data)))
    body = [("glance", "At a glance", glance_html(data))]
    if data.indices:
        image = Image("tune-convergence.png", _png(convergence_figure(data)),
                      "E error and delta E per step at every head, and the power",
                      "Left: each head's illuminance error per step (its target E; a floor "
                      "is met at or above it), the grey band the tolerance. Middle: ΔE*ab "
                      "of each head with a colour target, the dashed line its tolerance. "
                      "Right: the rig's electrical power at each step's levels. Step 0 is "
                      "the model's least-power plan; each later step a correction from the "
                      "previous step's readings.")
        write_output(out_dir / image.file_name, image.png)
        body += [("convergence", "Convergence at every head", image_html(image)
                  + table_html(["step", "phase", "heads met", "power (W)", "worst head",
                                "its E error", "its ΔE*ab"], _step_rows(data),
                               table_id="tune-steps", text_columns=2)
                  + table_html(["step", "phase", "head", "sensor", "target",
                                "measured Y (lx)" + (" (VIRTUAL)" if data.virtual else ""),
                                "x", "y", "E error", "ΔE*ab", "met"],
                               convergence_rows(data), table_id="tune-heads",
                               text_columns=5)),
                 ("final", "Final levels", final_levels_html(data)
                  + final_sensors_html(data))]
    page = out_dir / "report.html"
    title = f"Tune report: run {run_id}, {data.request.label}"
    write_output(page, page_html(title, VIRTUAL_BANNER if data.virtual else None, body))
    return page
