"""``report.html``: one self-contained page, images embedded as PNG data URIs.

The page checks itself as it loads, so a headless browser can tell whether
it rendered: a first inline script collects JavaScript errors, failed
resource loads and ``console.error`` calls; on ``load`` it writes onto
``<body>`` ``data-checked="true"``, ``data-images-total``,
``data-images-loaded``, ``data-images-ok`` and ``data-errors`` (a count),
and the messages into ``<pre id="page-errors">``.
"""

from __future__ import annotations

import base64
from dataclasses import dataclass
from html import escape

SELF_CHECK = """<script>
window.pageErrors = [];
window.addEventListener("error", function (event) {
  var target = event.target && event.target.tagName ? event.target.tagName + " " +
      (event.target.getAttribute("alt") || "") : "";
  window.pageErrors.push(event.message || ("failed to load: " + target));
}, true);
var consoleError = console.error;
console.error = function () {
  window.pageErrors.push(Array.prototype.join.call(arguments, " "));
  consoleError.apply(console, arguments);
};
window.addEventListener("load", function () {
  var images = Array.prototype.slice.call(document.images);
  var loaded = images.filter(function (i) { return i.complete && i.naturalWidth > 0; });
  var body = document.body;
  body.dataset.imagesTotal = images.length;
  body.dataset.imagesLoaded = loaded.length;
  body.dataset.imagesOk = String(images.length > 0 && loaded.length === images.length);
  body.dataset.errors = window.pageErrors.length;
  document.getElementById("page-errors").textContent = JSON.stringify(window.pageErrors);
  body.dataset.checked = "true";
});
</script>"""

STYLE = """<style>
body { font-family: system-ui, sans-serif; max-width: 1400px; margin: 0 auto; padding: 0 1.5em;
       color: #222; line-height: 1.45; }
.virtual { background: #fff3cd; border: 2px solid #b8860b; padding: 0.6em 1em; font-weight: bold; }
table { border-collapse: collapse; margin: 0.5em 0 1em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th { background: #eee; } td.text, th.text { text-align: left; }
tr.within-b td { background: #f3f8f3; }
figure { margin: 1em 0 2em; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { max-width: 70em; } .rule { font-size: 1.2em; font-weight: bold; }
#page-errors { display: none; }
</style>"""


@dataclass(frozen=True)
class Image:
    file_name: str
    png: bytes
    alt: str
    caption: str
    """HTML (already escaped where needed)."""


def image_html(image: Image) -> str:
    data = base64.b64encode(image.png).decode("ascii")
    return (f'<figure id="{escape(image.file_name.removesuffix(".png"))}">'
            f'<img src="data:image/png;base64,{data}" alt="{escape(image.alt)}">'
            f"<figcaption>{image.caption} <small>(also {escape(image.file_name)})</small>"
            "</figcaption></figure>")


def table_html(header: list[str], rows: list[list[str]], table_id: str = "",
               row_classes: list[str] | None = None, text_columns: int = 1) -> str:
    """A table of already-escaped cells; the first ``text_columns`` are left-aligned."""
    def cells(tag, values):
        return "".join(f'<{tag} class="text">{v}</{tag}>' if i < text_columns else
                       f"<{tag}>{v}</{tag}>" for i, v in enumerate(values))
    row_classes = row_classes or [""] * len(rows)
    body = "".join(f'<tr class="{c}">{cells("td", r)}</tr>'
                   for r, c in zip(rows, row_classes, strict=True))
    id_attribute = f' id="{table_id}"' if table_id else ""
    return f"<table{id_attribute}><thead><tr>{cells('th', header)}</tr></thead>" \
           f"<tbody>{body}</tbody></table>"


def page_html(title: str, virtual_banner: str | None, sections: list[tuple[str, str, str]]
              ) -> str:
    """The page: ``sections`` are (id, heading, body HTML)."""
    banner = f'<p class="virtual" id="virtual-banner">{escape(virtual_banner)}</p>' \
        if virtual_banner else ""
    contents = "".join(f'<li><a href="#{sid}">{escape(heading)}</a></li>'
                       for sid, heading, _ in sections)
    body = "".join(f'<section id="{sid}"><h2>{escape(heading)}</h2>{html}</section>'
                   for sid, heading, html in sections)
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{escape(title)}</title>{SELF_CHECK}{STYLE}</head><body>"
            f"<h1>{escape(title)}</h1>{banner}<nav><ol>{contents}</ol></nav>{body}"
            '<pre id="page-errors"></pre></body></html>\n')
