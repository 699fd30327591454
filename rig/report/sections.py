"""The text of the report page, section by section, from the summary and the figures."""

from __future__ import annotations

from html import escape
from pathlib import Path

from rig.report.html import Image, image_html, table_html
from sim.colour.tolerance import CLASS_B_LIMIT, TOLERANCE_CLASSES


def _pct(fraction: float) -> str:
    return f"{100 * fraction:.1f} %"


def _number(value, form: str, unit: str = "") -> str:
    return "–" if value is None else format(value, form) + unit


def brightness_table(summary: dict) -> str:
    """The simulated-against-measured illuminance error (%) and Δu'v' statistics: what a
    relative ΔE*ab (each colour at Y = 100) cannot see."""
    e, duv = summary["illuminance_error_percent"], summary["delta_uv"]
    return ("<p>A relative ΔE*ab does not see brightness: the illuminance error (simulated "
            "/ measured − 1) and Δu'v' (CIE 1976 UCS) of the colours as given.</p>"
            + table_html(["quantity", "mean", "median", "min", "max", "|·| 95th percentile"],
                         [["illuminance error", *(_number(e[k], "+.2f", " %") for k in
                                                  ("mean", "median", "min", "max")),
                           _number(e["abs_p95"], ".2f", " %")],
                          ["Δu'v'", _number(duv["mean"], ".4f"), _number(duv["median"], ".4f"),
                           "–", _number(duv["max"], ".4f"), _number(duv["p95"], ".4f")]],
                         table_id="brightness"))


def glance_section(summary: dict) -> str:
    s76, s00 = summary["delta_e"]["cie1976"], summary["delta_e"]["ciede2000"]
    within_B = next(c for c in summary["classes"]["cie1976"] if c["name"] == "B")
    found = summary["region_within_B"]["found"]
    region = (f'<p>Agreement region: <span class="rule" id="region-rule">{escape(found["rule"])}'
              f'</span> ({found["patterns"]} patterns, {_pct(found["fraction_of_patterns"])} '
              f'of the grid; {_pct(found["fraction_within_B"])} of them within class B).</p>'
              if found else "<p>No rule on one or two channels holds 99 % within class B.</p>")
    excluded = "; ".join(f"{n} {why}" for why, n in summary["excluded"].items() if n)
    return (f"<p><b>{summary['n']}</b> patterns compared; <b>"
            f"{_pct(within_B['cumulative_fraction'])}</b> within class B "
            f"(ΔE*ab ≤ {CLASS_B_LIMIT:g})."
            f"{' Left out: ' + escape(excluded) + '.' if excluded else ''}</p>"
            + table_html(["formula", "mean", "median", "95th percentile", "max"], [
                [name, *(f"{s[k]:.3f}" for k in ("mean", "median", "p95", "max"))]
                for name, s in (("ΔE*ab (CIE 1976)", s76), ("ΔE00 (CIEDE2000)", s00))],
                table_id="statistics") + brightness_table(summary) + region)


def tolerance_section(summary: dict) -> str:
    rows, classes = [], []
    for c, a, b in zip(TOLERANCE_CLASSES, summary["classes"]["cie1976"],
                       summary["classes"]["ciede2000"], strict=True):
        span = f"{c.lo:g}-{c.hi:g}" if c.hi != float("inf") else f"> {c.lo:g}"
        rows.append([escape(c.name), span, escape(c.meaning), str(a["count"]),
                     _pct(a["fraction"]), _pct(a["cumulative_fraction"]),
                     _number(a["illuminance_error_percent"]["mean"], "+.2f", " %"),
                     _number(a["delta_uv"]["mean"], ".4f"), str(b["count"]),
                     _pct(b["fraction"]), _pct(b["cumulative_fraction"])])
        classes.append("within-b" if c.hi <= CLASS_B_LIMIT else "")
    return ("<p>Classes of the study, closed on the right (lo &lt; ΔE ≤ hi). They are scored "
            "on ΔE*ab; the ΔE00 columns apply the same limits to CIEDE2000 for comparison. "
            "Each ΔE*ab class states its patterns' mean illuminance error (simulated / "
            "measured − 1) and mean Δu'v'. Shaded rows are within class B.</p>"
            + table_html(["class", "ΔE range", "meaning", "ΔE*ab count", "fraction",
                          "cumulative", "E error mean", "Δu'v' mean", "ΔE00 count",
                          "fraction", "cumulative"], rows,
                         table_id="tolerance-table", row_classes=classes, text_columns=3))


def region_section(summary: dict) -> str:
    found = summary["region_within_B"]["found"]
    how = ("<p>Searched: every rule <i>lo ≤ level ≤ hi</i> on one or two channels (either "
           "bound may be absent), bounds among the grid levels. Chosen: the rule covering the "
           "most patterns among those with at least 99 % of their patterns within class B "
           f"(ΔE*ab ≤ {CLASS_B_LIMIT:g}); ties go to fewer bounds.</p>")
    if not found:
        return how + "<p>No such rule: no region of the grid reaches 99 % within class B.</p>"
    return (how + f'<p class="rule">{escape(found["rule"])}</p><p>Coverage: '
            f'{found["patterns"]} of {summary["n"]} patterns '
            f'({_pct(found["fraction_of_patterns"])}); {found["within_B"]} of them '
            f'({_pct(found["fraction_within_B"])}) within class B.</p>')


def drift_section(summary: dict, image: Image | None) -> str:
    drift = summary["reference_drift"]
    if image is None:
        return ("<p>This run has no reference readings (its campaign sets no "
                "<code>reference</code> pattern), so the drift cannot be shown.</p>")
    return (f"<p>{drift['n']} readings of the reference pattern (levels R, G, B, Y = "
            f"{', '.join(map(str, drift['levels']))}). Y changed by "
            f"{drift['Y_change_percent']:+.2f} % from first to last; xy moved at most "
            f"{drift['xy_max_shift_from_first']:.4f} from the first reading.</p>"
            + image_html(image))


def gamut_note(summary: dict) -> str:
    gamut = summary["srgb_gamut_outside"]
    return (f"<p>Over all {gamut['patterns']} patterns, {gamut['measured']} measured and "
            f"{gamut['simulated']} simulated chromaticities lie outside the sRGB gamut; "
            "such swatches are cross-hatched and labelled, drawn clipped.</p>")


def runs_table(runs) -> str:
    """The runs' metadata table: one row per (role, run metadata of the summary)."""
    rows = []
    for role, run in runs:
        devices = "<br>".join(f"{escape(k)}: {escape(str(v))}"
                              for k, v in sorted(run["device_identities"].items()))
        rows.append([role, str(run["run_id"]), escape(run["campaign_name"]),
                     escape(run["measured_by"]), devices, escape(run["software_version"]),
                     escape(run["started_at"]), escape(run["stopped_at"] or "running"),
                     escape(run["status"])])
    return table_html(["role", "run", "campaign", "measured by", "devices", "software",
                       "started (UTC)", "stopped (UTC)", "status"], rows, table_id="metadata",
                      text_columns=9)


def device_changes_html(run: dict) -> str:
    """A warning paragraph per accepted device change, naming the steps measured after it."""
    out = []
    for change in run.get("device_changes", ()):
        what = "; ".join(f"{escape(name)}: {escape(str(was))} &rarr; {escape(str(now))}"
                         for name, (was, now) in sorted(change["changed"].items()))
        steps = change["steps_after"]
        listed = ", ".join(map(str, steps)) if steps else "none"
        out.append(f'<p class="device-change"><strong>Devices changed</strong> at '
                   f"{escape(change['at'])} (resumed with --accept-device-change): {what}. "
                   f"{len(steps)} step(s) measured after it: {listed}.</p>")
    return "".join(out)


def metadata_section(summary: dict) -> str:
    return (runs_table((("grid run", summary["grid_run"]),
                        ("characterisation run", summary["characterization_run"])))
            + device_changes_html(summary["grid_run"])
            + f"<p>Simulation by spectral-rig {escape(summary['simulation_software_version'])};"
            f" report by spectral-rig {escape(summary['report_software_version'])}. Colours "
            f"compared {escape(summary['comparison']['mode'])}, CIELAB white "
            f"{escape(summary['comparison']['white'])}.</p>")


def view_section(href: str) -> str:
    """The link to the ``rig view`` page (``href`` relative to the report)."""
    target = escape(Path(href).as_posix())
    return (f'<p><a id="view-link" href="{target}">{target}</a>: the lit room under any '
            "pattern, live (rig view): R, G, B, Y sliders relight the rendered room and "
            "give each sensor's illuminance, chromaticity, CCT and Duv, the pattern's "
            "spectrum and the nearest measured grid pattern; one page, opened from the "
            "disk, no server.</p>")
