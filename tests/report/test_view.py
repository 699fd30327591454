"""``rig view``'s page in a real browser (headless Chromium): its snapshot against ``rig
render`` and its sensors against ``rig illuminance``, sliders that redraw, no request and
no console error; and the command's one-line errors."""

import base64
import contextlib
import io
import json
import re
import sqlite3
from html.parser import HTMLParser
from pathlib import Path

import colour
import numpy as np
import pytest
from PIL import Image

from rig.bench.chromium import Browser, file_url
from tests.report import browser

pytestmark = pytest.mark.timeout(300)
ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "fixtures" / "scenes" / "virtual-lab-room.toml"
QUALITY = "draft"
PHOTOGRAPHED = "R=600,G=1000,B=1000,Y=1000"
PATTERNS = [("R=600,G=1000,B=1000,Y=1000", []),
            ("R=100,G=1000,B=100,Y=1000", ["--white", "pattern"]),
            ("R=1000,G=250,B=0,Y=500", ["--exposure", "40"])]
"""Three patterns, with rig render's options: the automatic exposure and D65, the
pattern's white, a fixed exposure; the page takes the same as white=, exposure=."""


@pytest.fixture(scope="session")
def chromium():
    found, why = browser.find_chromium()
    if found is None:
        pytest.skip(why)
    return found


@pytest.fixture(scope="session")
def tuned_lab(lab_store, tmp_path_factory):
    """A copy of the test store with a tune run of the virtual luminaire (rig tune
    --target): (its path, rig tune --json)."""
    from rig.cli import main

    path, _, char = lab_store
    copy = tmp_path_factory.mktemp("tuned-lab") / "lab.sqlite"
    with sqlite3.connect(path) as source, sqlite3.connect(copy) as target:
        source.backup(target)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        main(["tune", "--rig", "virtual", "--db", str(copy), "--characterization", str(char),
              "--target", "E=30,cct=4000", "--readings", "2", "--max-steps", "2",
              "--settle-s", "0", "--json"])
    return copy, json.loads(out.getvalue())


@pytest.fixture(scope="session")
def view_page(lab_store, tuned_lab, tmp_path_factory):
    """rig view of the test store (draft), with its grid run, one VIRTUAL photograph and
    the tune run's last pattern loaded (the store's copy that has it): (page, cache folder,
    lab_store)."""
    from rig.cli import main

    path, grid, char = lab_store
    tuned, tune = tuned_lab
    folder = tmp_path_factory.mktemp("view")
    cache, photos = folder / "cache", folder / "photos"
    photos.mkdir()
    name = "_".join(f"{c}{int(v):04d}" for c, v in
                    (p.split("=") for p in PHOTOGRAPHED.split(",")))
    assert main(["photograph", str(SCENE), "--pattern", PHOTOGRAPHED, "--out",
                 str(photos / f"{name}.tif"), "--quality", "draft", "--cache", str(cache)]) == 0
    page = folder / "view.html"
    assert main(["view", str(SCENE), "--db", str(tuned), "--characterization", str(char),
                 "--run", str(grid), "--photos", str(photos), "--tune", str(tune["run"]),
                 "--quality", QUALITY, "--cache", str(cache), "--out", str(page)]) == 0
    return page, cache, lab_store


class Snapshot(HTMLParser):
    """The snapshot's data URL and the rows of ``<table id="sensors">`` in a DOM dump."""

    def __init__(self, dom: str):
        super().__init__()
        self.src, self.rows, self._in, self._row = None, [], False, None
        self.feed(dom)

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "img" and attrs.get("id") == "snapshot":
            self.src = attrs.get("src")
        elif tag == "table":
            self._in = attrs.get("id") == "sensors"
        elif tag == "tr" and self._in:
            self._row = []
        elif tag == "td" and self._row is not None:
            self._row.append("")

    def handle_endtag(self, tag):
        if tag == "tr" and self._row:
            self.rows.append(self._row)
        if tag == "tr":
            self._row = None
        elif tag == "table":
            self._in = False

    def handle_data(self, data):
        if self._row:
            self._row[-1] += data


def srgb_png_to_Lab(data: bytes) -> np.ndarray:
    rgb = np.asarray(Image.open(io.BytesIO(data)).convert("RGB"), dtype=np.float64) / 255
    return colour.XYZ_to_Lab(colour.sRGB_to_XYZ(rgb))


def query(pattern: str, options: list[str]) -> str:
    pairs = pattern.split(",")
    extra = {"--white": "white", "--exposure": "exposure"}
    pairs += [f"{extra[k]}={v}" for k, v in zip(options[::2], options[1::2], strict=True)]
    return "?" + "&".join(pairs) + "&snapshot=1"


@pytest.mark.parametrize("pattern,options", PATTERNS)
def test_the_snapshot_is_rig_render_and_the_sensors_rig_illuminance(chromium, view_page, rig,
                                                                     tmp_path, pattern,
                                                                     options):
    page, cache, (db, _, char) = view_page
    common = [SCENE, "--db", db, "--characterization", char, "--pattern", pattern,
              "--quality", QUALITY, "--cache", cache]
    status, _, err = rig("render", *common, "--out", tmp_path / "render.png", *options)
    assert status == 0, err
    status, out, err = rig("illuminance", *common, "--json")
    assert status == 0, err
    expected = json.loads(out)["sensors"]
    dom = browser.dump_dom(chromium, page, query(pattern, options))
    assert 'data-snapshot="ready"' in dom
    snapshot = Snapshot(dom)
    shot = base64.b64decode(snapshot.src.split(",", 1)[1])
    render = (tmp_path / "render.png").read_bytes()
    dE = colour.delta_E(srgb_png_to_Lab(shot), srgb_png_to_Lab(render), method="CIE 2000")
    assert dE.shape == (192, 256)
    assert dE.mean() <= 0.5, dE.mean()
    assert [r[0] for r in snapshot.rows] == [s["name"] for s in expected]
    for row, sensor in zip(snapshot.rows, expected, strict=True):
        lx, x, y, cct, duv = map(float, row[1:6])
        assert lx == pytest.approx(sensor["illuminance_lx"], rel=0.005)
        assert x == pytest.approx(sensor["x"], rel=0.005)
        assert y == pytest.approx(sensor["y"], rel=0.005)
        XYZ = [sensor[k] for k in "XYZ"]
        # the page's Ohno (2013) against colour-science's on the same Planckian table
        want_cct, want_duv = colour.temperature.XYZ_to_CCT_Ohno2013(XYZ)
        assert cct == pytest.approx(want_cct, abs=0.5)
        assert duv == pytest.approx(want_duv, abs=1e-5)


def _canvas(b: Browser) -> str:
    return b.evaluate('document.getElementById("room").toDataURL()')


def _centre(b: Browser, element: str) -> tuple[float, float, float]:
    box = json.loads(b.evaluate(f'JSON.stringify(document.getElementById("{element}")'
                                ".getBoundingClientRect())"))
    return box["left"], box["top"] + box["height"] / 2, box["width"]


def test_moving_a_slider_redraws_with_no_request_and_no_console_error(chromium, view_page):
    page, _, _ = view_page
    with Browser(chromium) as b:
        b.open(file_url(page) + "?R=0&G=500&B=500&Y=500")
        assert b.evaluate("document.body.dataset.viewReady") == "true"
        before, draws = _canvas(b), b.evaluate("window.viewRedraws")
        sensors = b.evaluate('document.querySelector("#sensor-table tbody").textContent')
        left, y, width = _centre(b, "slider-R")
        b.drag((left + 2, y), (left + 0.8 * width, y))  # a real mouse drag of the R slider
        level = int(b.evaluate('document.getElementById("slider-R").value'))
        assert 600 <= level <= 1000
        assert int(b.evaluate('document.getElementById("number-R").value')) == level
        assert b.evaluate("window.viewRedraws") > draws
        assert _canvas(b) != before
        assert b.evaluate('document.querySelector("#sensor-table tbody").textContent') \
            != sensors
        assert f"R={level}&" in b.evaluate('document.getElementById("query").textContent')
        b.evaluate('document.getElementById("slider-G").focus()')
        b.key("ArrowRight", "ArrowRight", 39)  # the keyboard moves it one step
        assert int(b.evaluate('document.getElementById("number-G").value')) == 501
        assert "Nearest measured pattern" in b.evaluate(
            'document.getElementById("grid-area").textContent')
        b.evaluate("document.getElementById('white').value = 'pattern';"
                   "document.getElementById('white').dispatchEvent(new Event('change'))")
        assert b.evaluate('document.getElementById("exposure-note").textContent').endswith(
            "white pattern.")
        errors = b.evaluate('JSON.stringify(window.pageErrors)')
    assert json.loads(errors) == []
    assert b.console_errors == [] and b.exceptions == []
    assert b.requests and all(re.match(r"(file|data):", url) for url in b.requests), \
        b.requests


def test_the_photograph_shows_beside_its_pattern_marked_virtual(chromium, view_page):
    page, _, _ = view_page
    with Browser(chromium) as b:
        b.open(file_url(page) + "?" + PHOTOGRAPHED.replace(",", "&"))
        assert b.evaluate('document.getElementById("photo").hidden') is False
        assert b.evaluate('document.getElementById("photo").naturalWidth') > 0
        assert b.evaluate('document.getElementById("photo-note").textContent').startswith(
            "VIRTUAL photograph")
        b.evaluate('var n = document.getElementById("number-B"); n.value = 10;'
                   'n.dispatchEvent(new Event("change"))')
        assert b.evaluate('document.getElementById("photo").hidden') is True
        assert b.evaluate('document.getElementById("photo-note").textContent').startswith(
            "No photograph of R=600,G=1000,B=10,Y=1000")
    assert b.console_errors == [] and b.exceptions == []


def test_a_tune_runs_last_pattern_loads_unless_the_query_sets_one(chromium, view_page,
                                                                  tuned_lab):
    page, _, _ = view_page
    _, tune = tuned_lab
    last = tune["steps"][-1]["levels"]
    with Browser(chromium) as b:
        b.open(file_url(page))
        loaded = [int(b.evaluate(f'document.getElementById("number-{c}").value'))
                  for c in "RGBY"]
        note = b.evaluate('document.getElementById("tune-note").textContent')
        b.open(file_url(page) + "?R=5")
        queried = [int(b.evaluate(f'document.getElementById("number-{c}").value'))
                   for c in "RGBY"]
    assert loaded == [last[c] for c in "RGBY"] and any(loaded)
    assert queried == [5] + loaded[1:]
    assert f"tune run {tune['run']}'s last step (step {len(tune['steps']) - 1}" in note
    assert b.console_errors == [] and b.exceptions == []


def test_the_pages_cct_and_duv_are_colour_sciences_on_both_branches(chromium, view_page):
    """Ohno (2013): the triangular solution within |Duv| < 0.002, the parabolic one
    beyond; the page against colour-science at 2000-20000 K on and off the locus."""
    page, _, _ = view_page
    points = [colour.temperature.CCT_to_XYZ_Ohno2013([T, duv])
              for T in (2000, 2700, 4000, 6500, 20000)
              for duv in (0.0, 0.0015, -0.0019, 0.004, -0.012, 0.02)]
    with Browser(chromium) as b:
        b.open(file_url(page))
        found = b.evaluate(f"{json.dumps([list(map(float, p)) for p in points])}"
                           ".map(p => window.viewCCT(p[0], p[1], p[2]))")
    for XYZ, (cct, duv) in zip(points, found, strict=True):
        want_cct, want_duv = colour.temperature.XYZ_to_CCT_Ohno2013(XYZ)
        assert cct == pytest.approx(want_cct, rel=1e-9)
        assert duv == pytest.approx(want_duv, abs=1e-9)  # the parabola cancels digits


def test_rig_bench_view_times_the_page_through_its_performance_timing(chromium, view_page,
                                                                      rig):
    page, _, _ = view_page
    status, out, err = rig("bench", "view", "--page", page, "--json")
    assert status == 0, err
    result = json.loads(out)
    assert result["redraw"]["n"] >= 4 * 40  # a redraw for each key press, more for the drag
    assert 0 < result["room"]["median_ms"] <= result["redraw"]["median_ms"]
    assert result["errors"] == [] and result["page_mb"] == pytest.approx(
        page.stat().st_size / 1e6)


def test_the_page_states_its_error_and_fits_its_size(view_page):
    page, _, _ = view_page
    text = page.read_text(encoding="utf-8")
    data = json.loads(re.search(r'<script type="application/json" id="view-data">(.*?)'
                                "</script>", text, re.S).group(1))
    check = data["meta"]["basis_check"]
    assert check["patterns"] >= 15 and check["max"] <= 0.2
    assert f"largest {check['max']:.3f}" in text
    assert "VIRTUAL" in text
    assert page.stat().st_size <= 25e6


# -- bad input: one line each, exit 2 ----------------------------------------------------------

def _one_line(status, err, *words):
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    for word in words:
        assert word in lines[0], lines[0]


def test_a_scene_without_channels_luminaires_is_refused(lab_store, rig, tmp_path):
    db, _, char = lab_store
    scene = ROOT / "fixtures" / "scenes" / "point-over-plane.toml"
    status, _, err = rig("view", scene, "--db", db, "--characterization", char,
                         "--out", tmp_path / "v.html")
    _one_line(status, err, "point-over-plane.toml", '"channels"')
    assert not (tmp_path / "v.html").exists()


def test_a_grid_run_of_another_characterisation_is_refused(lab_store, rig, tmp_path):
    from rig.config.campaigns import load_campaign
    from rig.config.rigs import load_rig
    from rig.run.session import start
    from tests.conftest import REPORT_CAMPAIGNS

    db, grid, char = lab_store
    copy = tmp_path / "lab.sqlite"
    with sqlite3.connect(db) as source, sqlite3.connect(copy) as target:
        source.backup(target)
    other = start(copy, load_campaign(REPORT_CAMPAIGNS / "char-small.toml"), load_rig("virtual"),
                  progress=None)
    status, _, err = rig("view", SCENE, "--db", copy, "--characterization", other.run_id,
                         "--run", grid, "--out", tmp_path / "v.html", "--quality", "draft")
    _one_line(status, err, f"--run {grid}", f"simulated from run {char}",
              f"--characterization {other.run_id}")


def test_a_photos_folder_without_photographs_of_patterns_is_refused(lab_store, rig, tmp_path):
    db, _, char = lab_store
    (tmp_path / "holiday.tif").write_bytes(b"not a pattern's photograph")
    status, _, err = rig("view", SCENE, "--db", db, "--characterization", char, "--photos",
                         tmp_path, "--out", tmp_path / "v.html")
    _one_line(status, err, f"--photos {tmp_path}", "R0600_G1000_B1000_Y1000.tif")


@pytest.mark.parametrize("where", ["missing-folder", "a-folder"])
def test_an_unwritable_out_is_refused(lab_store, rig, tmp_path, where):
    db, _, char = lab_store
    out = tmp_path / "no-such-folder" / "v.html" if where == "missing-folder" else tmp_path
    status, _, err = rig("view", SCENE, "--db", db, "--characterization", char, "--out", out)
    _one_line(status, err, "--out", str(out))
