"""``rig bench view``: how fast ``rig view``'s page redraws in headless Chromium, and how
large it is (docs/benchmarks.md).

The page is the lab room (``virtual-lab-room``, 256 x 192) from a characterisation: the
one given (``--db``, ``--characterization``), else the built-in ``characterize`` campaign
(4001 spectra) run on the virtual rig into a temporary store. Or ``--page`` times a page
already written. Chromium is driven through the DevTools protocol
(:mod:`rig.bench.chromium`) with real input events: key presses on each slider in turn
(one level a press; on the page of a room of several luminaires, ``--page``, the master's,
each moving every luminaire) and a mouse drag, each followed by a wait for the next frame. The
times are the page's own, from the browser's performance timing: ``redraw`` (the
``performance.measure`` around forming the image, putting it on the canvas and every
number of the page) and input to drawn (the input event's time stamp to the end of the
redraw it caused).
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import numpy as np

from rig.bench.chromium import Browser, file_url

PRESSES_PER_SLIDER = 40
NEXT_FRAME = "new Promise(done => requestAnimationFrame(() => done(true)))"


def build_page(folder: Path, db=None, characterization=None, quality="normal",
               progress=None) -> Path:
    """The lab room's page in ``folder`` (see the module docstring)."""
    from rig.builtin import builtin_file
    from rig.report.view_build import write_view

    if db is None:
        from rig.config.campaigns import load_campaign
        from rig.config.rigs import load_rig
        from rig.run.session import start

        db = folder / "lab.sqlite"
        if progress:
            progress("characterising the VIRTUAL lab (built-in campaign characterize)")
        outcome = start(db, load_campaign("characterize"), load_rig("virtual"), progress=None)
        characterization = outcome.run_id
    page = folder / "view.html"
    if progress:
        progress(f"rig view of virtual-lab-room at {quality} quality")
    return write_view(builtin_file("scenes", "virtual-lab-room.toml"), db, characterization,
                      page, quality=quality, cache=folder / "cache").path


def _stats(values) -> dict:
    values = np.asarray(values, dtype=np.float64)
    return {"n": int(values.size), "median_ms": float(np.median(values)),
            "p95_ms": float(np.percentile(values, 95)), "max_ms": float(values.max())}


def time_page(page: Path, presses: int = PRESSES_PER_SLIDER) -> dict:
    """Open ``page`` in headless Chromium and time its redraws (see the module docstring)."""
    started = time.perf_counter()
    with Browser() as browser:
        browser.open(file_url(page) + "?R=300&G=300&B=300&Y=300")
        loaded_s = time.perf_counter() - started
        meta = json.loads(browser.evaluate(
            'JSON.stringify(JSON.parse(document.getElementById("view-data").textContent)'
            ".meta)"))
        browser.evaluate("performance.clearMeasures(); window.viewInputMs = []")
        sliders = timed_sliders(meta)
        for slider in sliders:
            browser.evaluate(f'document.getElementById("{slider}").focus()')
            for _ in range(presses):
                browser.key("ArrowRight", "ArrowRight", 39)
                browser.evaluate(NEXT_FRAME)
        box = json.loads(browser.evaluate(
            f'(s => {{ s.scrollIntoView({{block: "center"}}); return JSON.stringify('
            f's.getBoundingClientRect()); }})(document.getElementById("{sliders[0]}"))'))
        y = box["top"] + box["height"] / 2
        browser.drag((box["left"] + 0.3 * box["width"], y),
                     (box["left"] + 0.9 * box["width"], y), steps=30)
        browser.evaluate(NEXT_FRAME)
        redraws = browser.evaluate(
            "performance.getEntriesByName('redraw').map(e => e.duration)")
        room = browser.evaluate("performance.getEntriesByName('room').map(e => e.duration)")
        inputs = browser.evaluate("window.viewInputMs")
        agent = browser.evaluate("navigator.userAgent")
        errors = browser.console_errors + browser.exceptions
    if meta.get("page") == "fixtures":
        images = len(meta["fixtures"]) * (1 + meta["k"])
        ranks = {"luminaires": len(meta["fixtures"]), "band profiles": meta["k"]}
    else:
        images, ranks = 1 + sum(meta["ranks"]), meta["basis_ranks"]
    return {"page": str(page), "page_mb": page.stat().st_size / 1e6,
            "basis_images": images, "ranks": ranks,
            "basis_check": meta["basis_check"], "size": f"{meta['width']} x {meta['height']}",
            "load_s": loaded_s, "redraw": _stats(redraws), "room": _stats(room),
            "input_to_drawn": _stats(inputs),
            "browser": agent, "errors": errors}


def timed_sliders(meta) -> list[str]:
    """The sliders the key presses move: R, G, B, Y; on the page of several luminaires the
    master's (each moves every luminaire)."""
    if meta.get("page") == "fixtures":
        names = dict.fromkeys(c for g in meta["fixtures"] for c in g["channels"])
        return [f"slider-all-{c}" for c in names]
    return [f"slider-{c}" for c in meta["channels"]]


def run_benchmark(page=None, db=None, characterization=None, quality="normal",
                  progress=None) -> dict:
    with tempfile.TemporaryDirectory(prefix="rig-bench-view-") as folder:
        if page is None:
            page = build_page(Path(folder), db, characterization, quality, progress)
        if progress:
            progress(f"timing {page} in headless Chromium")
        return time_page(Path(page))


def format_result(result: dict) -> str:
    r, i, check = result["redraw"], result["input_to_drawn"], result["basis_check"]
    return "\n".join([
        f"page {result['size']}: {result['page_mb']:.1f} MB, {result['basis_images']} basis "
        f"images (ranks {result['ranks']}); ΔE00 against the 1 nm synthesis at most "
        f"{check['max']:.3f}, mean {check['mean']:.4f} on "
        + (f"{check['patterns']} patterns" if "patterns" in check
           else f"{check['settings']} settings"),
        f"loaded in {result['load_s']:.2f} s ({result['browser']})",
        f"redraw         median {r['median_ms']:6.1f} ms  p95 {r['p95_ms']:6.1f} ms  max "
        f"{r['max_ms']:6.1f} ms  ({r['n']} redraws: key presses and a drag)",
        f"  of it, room  median {result['room']['median_ms']:6.1f} ms  p95 "
        f"{result['room']['p95_ms']:6.1f} ms  (the image: weighted sum, exposure, sRGB, canvas)",
        f"input to drawn median {i['median_ms']:6.1f} ms  p95 {i['p95_ms']:6.1f} ms  max "
        f"{i['max_ms']:6.1f} ms",
        f"console errors: {len(result['errors'])}"])
