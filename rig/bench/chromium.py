"""Headless Chromium driven through the DevTools protocol over a pipe (no extra package).

``chromium --remote-debugging-pipe`` reads protocol messages (JSON, each ended by a NUL
byte) on its file descriptor 3 and writes on 4: no port, no websocket, nothing on the
network. :class:`Browser` opens one page, gathers what the page logs, throws and requests
while it runs, and lets a caller evaluate script and send real input events (a mouse drag
on a slider, a key press). ``rig bench view`` times the view page with it, and the tests
drive the page's sliders with it.

References: Chrome DevTools Protocol, https://chromedevtools.github.io/devtools-protocol/
(domains Target, Page, Runtime, Network, Log, Input).
"""

from __future__ import annotations

import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars")
"""Keep Chromium off the network (without them it hangs on look-ups where there is none)."""


class BrowserError(RuntimeError):
    """Chromium did not start, answered with an error, or took too long."""


def find_chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


class Browser:
    """One headless Chromium with one page, driven over ``--remote-debugging-pipe``.

    Use as a context manager. :attr:`console_errors`, :attr:`exceptions` and
    :attr:`requests` collect the page's console errors, uncaught exceptions and every
    URL it asked for, from the moment :meth:`open` is called.
    """

    def __init__(self, chromium: str | None = None, timeout_s: float = 60.0,
                 window=(1280, 900)):
        chromium = chromium or find_chromium()
        if chromium is None:
            raise BrowserError("chromium is not installed (Debian: apt-get install chromium)")
        self.timeout_s = timeout_s
        self._profile = tempfile.TemporaryDirectory(prefix="rig-chromium-")
        to_child, self._write = os.pipe()
        self._read, from_child = os.pipe()

        def descriptors():  # the child's 3 and 4, as --remote-debugging-pipe expects
            # copies first: a pipe end may itself be 3 or 4, and dup2 onto itself would
            # leave it close-on-exec
            copies = os.dup(to_child), os.dup(from_child)
            os.dup2(copies[0], 3)
            os.dup2(copies[1], 4)

        self._process = subprocess.Popen(
            [chromium, *FLAGS, f"--user-data-dir={self._profile.name}",
             f"--window-size={window[0]},{window[1]}", "--remote-debugging-pipe",
             "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            preexec_fn=descriptors, close_fds=False)
        os.close(to_child)
        os.close(from_child)
        self._buffer = b""
        self._next_id = 0
        self._events: list[dict] = []
        self.session: str | None = None
        self.console_errors: list[str] = []
        self.exceptions: list[str] = []
        self.requests: list[str] = []

    # -- the protocol ----------------------------------------------------------------------
    def send(self, method: str, params: dict | None = None, session: bool = True) -> dict:
        """Send one command and wait for its answer (events on the way are kept)."""
        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params or {}}
        if session and self.session is not None:
            message["sessionId"] = self.session
        os.write(self._write, json.dumps(message).encode() + b"\0")
        while True:
            reply = self._receive()
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise BrowserError(f"{method}: {reply['error'].get('message')}")
                return reply.get("result", {})
            self._note(reply)

    def _receive(self, deadline: float | None = None) -> dict:
        deadline = deadline or time.monotonic() + self.timeout_s
        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._read], [], [], left)[0]:
                raise BrowserError(f"chromium did not answer within {self.timeout_s:g} s")
            chunk = os.read(self._read, 1 << 20)
            if not chunk:
                raise BrowserError("chromium closed its pipe: "
                                   + self._process.stderr.read().decode(errors="replace")[-800:])
            self._buffer += chunk
        text, _, self._buffer = self._buffer.partition(b"\0")
        return json.loads(text)

    def _note(self, event: dict) -> None:
        method, params = event.get("method", ""), event.get("params", {})
        if method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
            self.console_errors.append(" ".join(str(a.get("value", a.get("description", "")))
                                                for a in params.get("args", [])))
        elif method == "Runtime.exceptionThrown":
            details = params.get("exceptionDetails", {})
            self.exceptions.append(details.get("exception", {}).get("description")
                                   or details.get("text", "exception"))
        elif method == "Log.entryAdded" and params.get("entry", {}).get("level") == "error":
            self.console_errors.append(params["entry"].get("text", ""))
        elif method == "Network.requestWillBeSent":
            self.requests.append(params.get("request", {}).get("url", ""))
        self._events.append(event)

    def wait_event(self, method: str) -> dict:
        """The first event ``method`` since the last call that returned one."""
        deadline = time.monotonic() + self.timeout_s
        while True:
            for i, event in enumerate(self._events):
                if event.get("method") == method:
                    del self._events[: i + 1]
                    return event.get("params", {})
            self._events.clear()
            self._note(self._receive(deadline))

    # -- a page ----------------------------------------------------------------------------
    def open(self, url: str) -> None:
        """Open ``url`` in a new page and wait for its load event."""
        target = self.send("Target.createTarget", {"url": "about:blank"}, session=False)
        attached = self.send("Target.attachToTarget",
                             {"targetId": target["targetId"], "flatten": True}, session=False)
        self.session = attached["sessionId"]
        for domain in ("Page", "Runtime", "Network", "Log"):
            self.send(f"{domain}.enable")
        self._events.clear()
        self.send("Page.navigate", {"url": url})
        self.wait_event("Page.loadEventFired")

    def evaluate(self, expression: str):
        """The value of a script expression in the page (a promise is awaited)."""
        result = self.send("Runtime.evaluate", {"expression": expression, "awaitPromise": True,
                                                "returnByValue": True})
        if "exceptionDetails" in result:
            details = result["exceptionDetails"]
            raise BrowserError(f"{expression[:60]!r} threw: "
                               + (details.get("exception", {}).get("description")
                                  or details.get("text", "")))
        return result.get("result", {}).get("value")

    def drag(self, start: tuple[float, float], end: tuple[float, float], steps: int = 5) -> None:
        """A real mouse drag (press, moves, release) from ``start`` to ``end`` (CSS px)."""
        def mouse(kind, x, y, buttons):
            self.send("Input.dispatchMouseEvent", {"type": kind, "x": x, "y": y,
                                                   "button": "left", "buttons": buttons,
                                                   "clickCount": 1})
        mouse("mousePressed", *start, 1)
        for i in range(1, steps + 1):
            t = i / steps
            mouse("mouseMoved", start[0] + t * (end[0] - start[0]),
                  start[1] + t * (end[1] - start[1]), 1)
        mouse("mouseReleased", *end, 0)

    def key(self, key: str, code: str, key_code: int) -> None:
        """One key press and release (e.g. ``"ArrowRight", "ArrowRight", 39``)."""
        for kind in ("keyDown", "keyUp"):
            self.send("Input.dispatchKeyEvent", {"type": kind, "key": key, "code": code,
                                                 "windowsVirtualKeyCode": key_code})

    def close(self) -> None:
        try:
            if self._process.poll() is None:
                try:
                    self.send("Browser.close", session=False)
                except (BrowserError, OSError):
                    pass
                try:
                    self._process.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    self._process.kill()
                    self._process.wait()
        finally:
            for fd in (self._read, self._write):
                try:
                    os.close(fd)
                except OSError:
                    pass
            self._process.stderr.close()
            self._profile.cleanup()

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def file_url(path) -> str:
    return Path(path).resolve().as_uri()
