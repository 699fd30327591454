"""``view.html``: the lit room under any pattern, live, in one self-contained page.

Everything the page needs travels inside it as JSON in a ``<script type=
"application/json">`` (arrays as little-endian base64): the basis images
(:func:`rig.analysis.view_data.page_basis`, float16), each channel's coefficients, the
sensors' per-level XYZ tables, each channel's spectra and XYZ per level, the Planckian
table of the CCT, and with a grid run its measured patterns and with photographs their
display images. The script (``view_common.js``, what the pages share, and ``view.js``,
beside this module) forms the image and every number from them as the sliders move; no
request leaves the page. The report's self-check
(:data:`rig.report.html.SELF_CHECK`) collects script errors into ``#page-errors``.
"""

from __future__ import annotations

import base64
import json
from dataclasses import dataclass, field
from html import escape
from importlib import resources

import numpy as np

from rig.report.html import SELF_CHECK

SPECTRUM_STEP_NM = 5
"""The pattern's spectrum as the page plots it: every 5th nanometre of the 1 nm table."""


def array_field(values, dtype) -> dict:
    """An array as the page reads it: dtype, shape and little-endian base64 bytes."""
    array = np.ascontiguousarray(values, dtype=np.dtype(dtype).newbyteorder("<"))
    return {"dtype": np.dtype(dtype).name, "shape": list(array.shape),
            "b64": base64.b64encode(array.tobytes()).decode("ascii")}


@dataclass
class ViewContent:
    """What the page shows, as plain values and arrays (see :func:`view_html`)."""

    title: str
    meta: dict
    arrays: dict = field(default_factory=dict)
    photos: dict = field(default_factory=dict)
    """Pattern text -> {"png": bytes, "virtual": bool, "file": name}."""
    grid: dict | None = None


def view_json(content: ViewContent) -> str:
    document = {"meta": content.meta, "arrays": content.arrays, "grid": content.grid,
                "photos": {k: {"src": "data:image/png;base64,"
                                      + base64.b64encode(v["png"]).decode("ascii"),
                               "virtual": v["virtual"], "file": v["file"]}
                           for k, v in content.photos.items()}}
    # inside <script>: no "</" may appear, so every "<" is escaped
    return json.dumps(document, allow_nan=False, separators=(",", ":")).replace("<", "\\u003c")


def page_script(name: str) -> str:
    """The page's script: ``view_common.js`` (what the pages share) and ``name``."""
    folder = resources.files("rig.report")
    return "\n".join(folder.joinpath(n).read_text(encoding="utf-8")
                     for n in ("view_common.js", name))


STYLE = """<style>
body { font-family: system-ui, sans-serif; margin: 0 auto; padding: 0 1.2em; color: #222;
       max-width: 1500px; line-height: 1.4; }
.virtual { background: #fff3cd; border: 2px solid #b8860b; padding: 0.4em 0.8em;
           font-weight: bold; }
.row { display: flex; flex-wrap: wrap; gap: 1.2em; align-items: flex-start; }
.controls label { display: grid; grid-template-columns: 1.5em 22em 5em; gap: 0.5em;
                  align-items: center; margin: 0.2em 0; }
.controls input[type=range] { width: 22em; }
canvas.room, .photo img { width: 512px; image-rendering: pixelated; border: 1px solid #999; }
.room-column, .photo { width: 514px; }
table { border-collapse: collapse; margin: 0.4em 0; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: right; }
th { background: #eee; } td.text { text-align: left; }
#page-errors, #snapshot-area { display: none; }
.note { color: #555; font-size: 0.9em; max-width: 60em; }
</style>"""

BODY = """<h1>{title}</h1>{banner}
<div class="row">
 <div class="room-column"><canvas id="room" class="room" width="{width}" height="{height}"></canvas>
  <p class="note" id="exposure-note"></p></div>
 <div class="photo" id="photo-area"><p id="photo-note"></p><img id="photo" alt="photograph"
  hidden></div>
</div>
<div class="row">
 <div class="controls" id="controls">{sliders}
  <p>Exposure: <label style="display:inline"><input type="radio" name="exposure"
   id="exposure-auto" value="auto" checked> auto</label>
   <label style="display:inline"><input type="radio" name="exposure" id="exposure-fixed"
   value="fixed"> fixed</label> <input type="number" id="exposure-value" min="0.001"
   step="any" value="100"> cd/m²</p>
  <p>White: <select id="white"><option value="D65">D65 (colours as rendered)</option>
   <option value="pattern">pattern (its white shown neutral, Bradford)</option></select></p>
  {initial}<p>Query string: <code id="query"></code></p>
 </div>
 <div><h3>Sensors</h3><table id="sensor-table"><thead><tr><th>sensor</th><th>lx</th>
  <th>x</th><th>y</th><th>CCT (K)</th><th>Duv</th></tr></thead><tbody></tbody></table>
  <div id="grid-area"></div></div>
</div>
<div class="row">
 <div><h3>The pattern's spectrum</h3><canvas id="spectrum" width="520" height="260"></canvas>
  <p class="note" id="pattern-note"></p></div>
 <div><h3>CIE 1931 xy</h3><canvas id="xy" width="300" height="320"></canvas></div>
</div>
<p class="note" id="basis-note">{basis_note}</p>
<p class="note">{source_note}</p>
<div id="snapshot-area"><img id="snapshot" alt="snapshot"><table id="sensors"><thead><tr>
<th>name</th><th>lx</th><th>x</th><th>y</th><th>CCT</th><th>Duv</th></tr></thead><tbody>
</tbody></table></div>
<pre id="page-errors"></pre>"""


def _sliders(channels, highest) -> str:
    return "".join(
        f'<label><b>{escape(c)}</b><input type="range" id="slider-{escape(c)}" min="0" '
        f'max="{int(top)}" step="1" value="0"><input type="number" id="number-{escape(c)}" '
        f'min="0" max="{int(top)}" step="1" value="0"></label>'
        for c, top in zip(channels, highest, strict=True))


def view_html(content: ViewContent) -> str:
    """The page: one HTML document, nothing outside it."""
    meta = content.meta
    banner = (f'<p class="virtual" id="virtual-banner">{escape(meta["virtual_text"])}</p>'
              if meta.get("virtual") else "")
    body = BODY.format(title=escape(content.title), banner=banner, width=meta["width"],
                       height=meta["height"],
                       sliders=_sliders(meta["channels"], meta["highest_level"]),
                       initial=(f'<p id="tune-note">Loaded: {escape(meta["initial_note"])}.</p>'
                                if meta.get("initial") is not None else ""),
                       basis_note=escape(meta["basis_note"]),
                       source_note=escape(meta["source_note"]))
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{escape(content.title)}</title>{SELF_CHECK}{STYLE}</head><body>{body}"
            f'<script type="application/json" id="view-data">{view_json(content)}</script>'
            f"<script>{page_script('view.js')}</script></body></html>\n")
