"""Headless Chromium, driven with command-line flags only (no extra Python package).

The flags keep Chromium off the network (this machine's network is closed;
without them it hangs on lookups) and every call is bounded by a timeout.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from html.parser import HTMLParser
from pathlib import Path

from rig.bench.chromium import FLAGS

RUN_TIMEOUT_S = 60


def find_chromium() -> tuple[str | None, str]:
    """(path of chromium, '') or (None, why it is not available). A test never installs it:
    .ci/run does (Debian's ``chromium`` package), and README's "Tests" says how."""
    found = shutil.which("chromium")
    if found:
        return found, ""
    return None, ("chromium is not installed (Debian: apt-get install chromium; .ci/run "
                  "installs it for CI)")


def _run(chromium: str, *args: str) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory(prefix="chromium-profile-") as profile:
        return subprocess.run([chromium, *FLAGS, f"--user-data-dir={profile}", *args],
                              capture_output=True, text=True, timeout=RUN_TIMEOUT_S)


def dump_dom(chromium: str, page: Path, query: str = "") -> str:
    """The page's DOM after load (scripts run; 5 s of virtual time for them); ``query``
    (``?...``) is added to its file:// URL."""
    done = _run(chromium, "--virtual-time-budget=5000", "--dump-dom",
                page.resolve().as_uri() + query)
    if done.returncode != 0:
        raise RuntimeError(f"chromium --dump-dom exited {done.returncode}: {done.stderr[-2000:]}")
    return done.stdout


def screenshot(chromium: str, page: Path, png: Path, window=(1400, 3000)) -> Path:
    png.parent.mkdir(parents=True, exist_ok=True)
    done = _run(chromium, f"--window-size={window[0]},{window[1]}", f"--screenshot={png}",
                page.resolve().as_uri())
    if done.returncode != 0 or not png.is_file():
        raise RuntimeError(f"chromium --screenshot exited {done.returncode}: "
                           f"{done.stderr[-2000:]}")
    return png


class PageState(HTMLParser):
    """What the page's self-check wrote: body data attributes, errors, table row counts."""

    def __init__(self, dom: str):
        super().__init__()
        self.body: dict[str, str] = {}
        self.errors_text = ""
        self.table_rows: dict[str, int] = {}
        self._in_errors = False
        self._table: str | None = None
        self.feed(dom)

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "body":
            self.body = {k: v for k, v in attrs.items() if k.startswith("data-")}
        elif tag == "pre" and attrs.get("id") == "page-errors":
            self._in_errors = True
        elif tag == "table":
            self._table = attrs.get("id") or ""
            self.table_rows[self._table] = 0
        elif tag == "tr" and self._table is not None:
            self.table_rows[self._table] += 1

    def handle_endtag(self, tag):
        if tag == "pre":
            self._in_errors = False
        elif tag == "table":
            self._table = None

    def handle_data(self, data):
        if self._in_errors:
            self.errors_text += data
