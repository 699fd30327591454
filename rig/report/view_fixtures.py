"""``view.html`` of a room of several luminaires: the lit room and its plan (the study's
Fig. 1: each luminaire a circle sized by its level, each sensor with its lx) under any
setting, live, in one self-contained page.

As the one-luminaire page (:mod:`rig.report.view`), everything travels inside it as
JSON (arrays as little-endian base64): per luminaire its basis images and tables
(:mod:`rig.analysis.view_fixtures_data`), per characterised model its colours, light and
spectrum at its knots, the sensors, the plan. The script (``view_common.js`` and
``view_fixtures.js``) forms the image and every number as the sliders move; no request
leaves the page.
"""

from __future__ import annotations

from html import escape

from rig.report.html import SELF_CHECK
from rig.report.view import STYLE, ViewContent, page_script, view_json

PLAN_WIDTH_PX = 480
"""The plan's width on the page; its height follows the room's shape."""

FIXTURE_STYLE = """<style>
.groups { display: flex; flex-wrap: wrap; gap: 0.5em; margin-top: 0.8em; }
h3.first { margin-top: 0; }
fieldset.group { border: 1px solid #bbb; padding: 0.2em 0.5em 0.3em; margin: 0; }
fieldset.group.master { border: 2px solid #555; background: #f6f6f6; }
fieldset.group.picked { border-color: #c0392b; box-shadow: 0 0 0 2px #f3c1b9; }
fieldset.group legend { font-weight: bold; padding: 0 0.3em; }
fieldset.group legend .share { font-weight: normal; color: #555; }
.controls fieldset.group label { display: grid; grid-template-columns: 2.4em 9em 4.6em;
  gap: 0.3em; align-items: center; margin: 0.1em 0; }
.controls fieldset.group input[type=range] { width: 9em; }
.controls fieldset.group input[type=number] { width: 4.2em; }
input.mixed { opacity: 0.55; }
svg.plan { border: 1px solid #999; background: #fff; }
svg.plan .outline { fill: #fbfaf7; stroke: #333; }
svg.plan .footprint { fill: #d9d6cf; stroke: #8f8a80; fill-opacity: 0.75; }
svg.plan .reach { fill: none; stroke: #bbb; stroke-dasharray: 4 3; }
svg.plan .luminaire { stroke: #6b5200; cursor: pointer; }
svg.plan .name { font-size: 11px; fill: #333; text-anchor: middle; pointer-events: none; }
svg.plan .sensor { fill: #2c7fb8; }
svg.plan .lx { font-size: 11px; fill: #14507a; paint-order: stroke; stroke: #fff;
  stroke-width: 3px; stroke-linejoin: round; }
.plan-column { width: 486px; }
td.target, td.measured { color: #555; }
</style>"""

BODY = """<h1>{title}</h1>{banner}
<div class="row">
 <div class="room-column"><canvas id="room" class="room" width="{width}" height="{height}"></canvas>
  <p class="note" id="exposure-note"></p></div>
 <div class="plan-column">{plan}<p class="note" id="plan-note">{plan_note}</p></div>
 <div><h3 class="first">Sensors</h3><table id="sensor-table"><thead><tr><th>sensor</th>
  <th>lx</th><th>x</th><th>y</th><th>CCT (K)</th><th>Duv</th>{tune_heads}</tr></thead>
  <tbody></tbody></table></div>
</div>
<div class="controls" id="controls"><div class="groups">{groups}</div>
 <p>Exposure: <label style="display:inline"><input type="radio" name="exposure"
  id="exposure-auto" value="auto" checked> auto</label>
  <label style="display:inline"><input type="radio" name="exposure" id="exposure-fixed"
  value="fixed"> fixed</label> <input type="number" id="exposure-value" min="0.001"
  step="any" value="100"> cd/m²</p>
 <p>White: <select id="white"><option value="D65">D65 (colours as rendered)</option>
  <option value="pattern">pattern (the light's white shown neutral, Bradford)</option>
  </select></p>
 {tune}<p>Query string: <code id="query"></code></p>
</div>
<div class="row">
 <div><h3>The light's spectrum</h3><canvas id="spectrum" width="520" height="260"></canvas>
  <p class="note" id="pattern-note"></p></div>
 <div><h3>CIE 1931 xy</h3><canvas id="xy" width="300" height="320"></canvas></div>
</div>
<p class="note" id="basis-note">{basis_note}</p>
<p class="note">{source_note}</p>
<div id="snapshot-area"><img id="snapshot" alt="snapshot"><table id="sensors"><thead><tr>
<th>name</th><th>lx</th><th>x</th><th>y</th><th>CCT</th><th>Duv</th></tr></thead><tbody>
</tbody></table></div>
<pre id="page-errors"></pre>"""

DIM_TITLE = ("dim every luminaire: percent of each level as it was when you began to dim "
             "(any other slider starts again from 100)")
PLAN_NOTE = ("Plan, seen from above (x across, z down the page; grey: the furniture's "
             "footprints). Each luminaire is a circle whose area is its luminous share: its "
             "light's Y over its Y with every channel at its highest (the dashed circle is "
             "100 %), filled in its light's colour; click one to pick its sliders. Each "
             "sensor is a blue square with its illuminance.")


def _slider(group: int | str, channel: str, top: int, label: str | None = None,
            title: str = "") -> str:
    key = f"{group}-{channel}"
    tip = f' title="{escape(title)}"' if title else ""
    return (f'<label{tip}><b>{escape(label or channel)}</b><input type="range" id="slider-{key}" '
            f'data-group="{group}" data-channel="{escape(channel)}" min="0" max="{int(top)}" '
            f'step="1" value="0"><input type="number" id="number-{key}" data-group="{group}" '
            f'data-channel="{escape(channel)}" min="0" max="{int(top)}" step="1" '
            'value="0"></label>')


def _groups(meta) -> str:
    fixtures = meta["fixtures"]
    names = list(dict.fromkeys(c for g in fixtures for c in g["channels"]))
    tops = {c: max(g["highest"][g["channels"].index(c)] for g in fixtures
                   if c in g["channels"]) for c in names}
    master = ('<fieldset class="group master" id="group-all"><legend>all luminaires '
              '<span class="share" id="share-all"></span></legend>'
              + "".join(_slider("all", c, tops[c]) for c in names)
              + _slider("all", "dim", 100, "dim", DIM_TITLE) + "</fieldset>")
    out = [master]
    for i, g in enumerate(fixtures):
        out.append(f'<fieldset class="group" id="group-{i}" data-fixture="{escape(g["name"])}">'
                   f'<legend>{escape(g["name"])} <span class="share" id="share-{i}"></span>'
                   "</legend>" + "".join(_slider(i, c, top) for c, top in
                                         zip(g["channels"], g["highest"], strict=True))
                   + "</fieldset>")
    return "".join(out)


def _plan_svg(plan: dict) -> str:
    x0, z0, x1, z1 = plan["room"]
    margin = 0.04 * max(x1 - x0, z1 - z0)
    width, depth = x1 - x0 + 2 * margin, z1 - z0 + 2 * margin
    px = PLAN_WIDTH_PX / width  # pixels per metre

    def X(x):
        return f"{(x - x0 + margin) * px:.1f}"

    def Z(z):
        return f"{(z - z0 + margin) * px:.1f}"

    height = depth * px
    parts = [f'<svg id="plan" class="plan" xmlns="http://www.w3.org/2000/svg" '
             f'width="{PLAN_WIDTH_PX}" height="{height:.0f}" '
             f'viewBox="0 0 {PLAN_WIDTH_PX} {height:.1f}" data-px-per-m="{px:.6g}">',
             f'<rect class="outline" x="{X(x0)}" y="{Z(z0)}" width="{(x1 - x0) * px:.1f}" '
             f'height="{(z1 - z0) * px:.1f}"/>']
    for f in plan["footprints"]:
        a, b, c, d = f["box"]
        parts.append(f'<rect class="footprint" x="{X(a)}" y="{Z(b)}" '
                     f'width="{max((c - a) * px, 1.5):.1f}" '
                     f'height="{max((d - b) * px, 1.5):.1f}"><title>{escape(f["name"])} '
                     f'(top {f["top"]:.2f} m)</title></rect>')
    radius = plan["radius"] * px
    for lum in plan["luminaires"]:
        if lum["fixture"] is None:
            continue
        parts.append(f'<circle class="reach" cx="{X(lum["x"])}" cy="{Z(lum["z"])}" '
                     f'r="{radius:.1f}"/>')
    for lum in plan["luminaires"]:
        if lum["fixture"] is None:  # a fixed spectrum: a small grey disc
            parts.append(f'<circle cx="{X(lum["x"])}" cy="{Z(lum["z"])}" r="4" '
                         f'fill="#999"><title>{escape(lum["name"])} (fixed)</title></circle>')
            continue
        parts.append(f'<circle class="luminaire" data-luminaire="{escape(lum["name"])}" '
                     f'data-fixture="{escape(lum["fixture"])}" cx="{X(lum["x"])}" '
                     f'cy="{Z(lum["z"])}" r="0" fill="#fff3b0" fill-opacity="0.8">'
                     f'<title>{escape(lum["name"])}</title></circle>'
                     f'<text class="name" x="{X(lum["x"])}" y="{Z(lum["z"])}" dy="4">'
                     f'{escape(lum["name"])}</text>')
    for s in plan["sensors"]:
        parts.append(f'<rect class="sensor" x="{float(X(s["x"])) - 3:.1f}" '
                     f'y="{float(Z(s["z"])) - 3:.1f}" width="6" height="6"/>'
                     f'<text class="lx" data-sensor="{escape(s["name"])}" '
                     f'x="{float(X(s["x"])) + 6:.1f}" y="{float(Z(s["z"])) + 4:.1f}">'
                     f'{escape(s["name"])}</text>')
    parts.append("</svg>")
    return "".join(parts)


def fixture_view_html(content: ViewContent) -> str:
    """The page: one HTML document, nothing outside it."""
    meta = content.meta
    banner = (f'<p class="virtual" id="virtual-banner">{escape(meta["virtual_text"])}</p>'
              if meta.get("virtual") else "")
    tune = meta.get("tune")
    tune_html = "" if tune is None else (
        f'<p id="tune-note">Loaded: {escape(tune["text"])}. '
        '<button type="button" id="tune-load">load the tune\'s levels again</button></p>')
    tune_heads = "" if tune is None else "<th>target lx</th><th>tune lx</th>"
    body = BODY.format(title=escape(content.title), banner=banner, width=meta["width"],
                       height=meta["height"], plan=_plan_svg(meta["plan"]),
                       plan_note=escape(PLAN_NOTE), groups=_groups(meta), tune=tune_html,
                       tune_heads=tune_heads, basis_note=escape(meta["basis_note"]),
                       source_note=escape(meta["source_note"]))
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{escape(content.title)}</title>{SELF_CHECK}{STYLE}{FIXTURE_STYLE}</head>"
            f"<body>{body}"
            f'<script type="application/json" id="view-data">{view_json(content)}</script>'
            f"<script>{page_script('view_fixtures.js')}</script></body></html>\n")
