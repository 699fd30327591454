"""``rig view`` of a room of several luminaires (fixtures): a slider group per luminaire and
a master, each luminaire's own characterisation, the plan (the study's Fig. 1) with its
circles and sensors, a tune run's levels; the page's image against the exact synthesis and
its sensors against ``rig illuminance``, in headless Chromium."""

import base64
import contextlib
import io
import json
import re
from pathlib import Path

import colour
import numpy as np
import pytest

from rig.bench.chromium import Browser, file_url
from tests.conftest import REPORT_CAMPAIGNS
from tests.report import browser
from tests.report.test_view import Snapshot, srgb_png_to_Lab

pytestmark = pytest.mark.timeout(300)
ROOT = Path(__file__).resolve().parents[2]
QUALITY = "draft"
LAMP = ROOT / "fixtures" / "photometry" / "virtual-lab-downlight.ies"
FIXTURES = ("L1", "L2", "L3")

SCENE = """[scene]
name = "three-lamps"
[materials.paint]
reflectance = {{ wavelength_nm = [380, 460, 540, 620, 700, 780],
                value = [0.70, 0.75, 0.80, 0.82, 0.83, 0.83] }}
[materials.floor]
reflectance = {{ wavelength_nm = [380, 460, 540, 620, 700, 780],
                value = [0.12, 0.14, 0.19, 0.30, 0.35, 0.37] }}
[materials.oak]
reflectance = {{ wavelength_nm = [380, 460, 540, 620, 700, 780],
                value = [0.25, 0.28, 0.40, 0.55, 0.59, 0.60] }}
[[surfaces]]
name = "room"
shape = "box"
min = [0, 0, 0]
max = [4, 2.7, 3]
material = "paint"
faces = {{ floor = "floor" }}
[[surfaces]]
name = "desk"
shape = "box"
min = [0.6, 0.7, 1.1]
max = [2.2, 0.75, 1.9]
material = "oak"
{lamps}
[camera]
position = [3.8, 1.8, 2.8]
look_at = [1.5, 0.6, 1.2]
fov_deg = 70
width = 48
height = 36
[[sensors]]
name = "desk-1"
position = [1.0, 0.7501, 1.5]
normal = [0, 1, 0]
[[sensors]]
name = "desk-2"
position = [1.9, 0.7501, 1.5]
normal = [0, 1, 0]
[[sensors]]
name = "floor"
position = [3.2, 0.001, 1.0]
normal = [0, 1, 0]
"""
"""A 4 x 3 m room with a desk, three downlights L1..L3 (the virtual lab's, absolute) and
three sensors; 48 x 36 pixels."""
LAMPS_X = (1.0, 2.0, 3.2)

RIG = """name = "three-lamps"
scene = "room.toml"
[[buses]]
name = "bus"
driver = "modbus-rtu"
port = "virtual"
{luminaires}
[meter]
driver = "cl200a"
port = "virtual"
[[meter.heads]]
head = 0
name = "desk-1"
[[meter.heads]]
head = 1
name = "desk-2"
[spectrometer]
driver = "specbos"
port = "virtual"
"""
TARGETS = """[[targets]]
sensor = "desk-1"
E = 300
cct = 4000
[[targets]]
sensor = "desk-2"
E = 200
E_min = true
"""


def _lamp(name, x):
    return (f'[[luminaires]]\nname = "{name}"\nkind = "point"\nposition = [{x}, 2.6, 1.5]\n'
            f'photometry = "{LAMP.as_posix()}"\nspectrum = "channels"\nfixture = "{name}"\n')


def _main(*args) -> str:
    from rig.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main([str(a) for a in args]) == 0
    return out.getvalue()


@pytest.fixture(scope="module")
def room(lab_store, tmp_path_factory):
    """The three-lamp room, its rig, each luminaire's characterisation and a tune run of
    it, and rig view of it twice: with the lab store's one-luminaire characterisation
    (every luminaire takes it: ``shared``) and with the room's own, the tune loaded
    (``own``)."""
    folder = tmp_path_factory.mktemp("three-lamps")
    scene = folder / "room.toml"
    scene.write_text(SCENE.format(lamps="".join(_lamp(n, x) for n, x in
                                                 zip(FIXTURES, LAMPS_X, strict=True))))
    (folder / "rig.toml").write_text(RIG.format(luminaires="".join(
        f'[[luminaires]]\nname = "{n}"\nwatts = {{ R = 11.5, G = 17.0, B = 8.0, Y = 23.0 }}\n'
        f'dimmer = {{ bus = "bus", device_id = {i + 1} }}\n' for i, n in enumerate(FIXTURES))))
    (folder / "targets.toml").write_text(TARGETS)
    db, cache = folder / "room.sqlite", folder / "cache"
    _main("run", REPORT_CAMPAIGNS / "char-small.toml", "--rig", folder / "rig.toml", "--db", db)
    tuned = json.loads(_main("tune", "--rig", folder / "rig.toml", "--db", db,
                             "--characterization", 1, "--targets", folder / "targets.toml",
                             "--readings", 2, "--max-steps", 3, "--settle-s", 0, "--json"))
    lab_db, _, lab_char = lab_store
    common = ["--quality", QUALITY, "--cache", cache]
    _main("view", scene, "--db", lab_db, "--characterization", lab_char, *common, "--out",
          folder / "shared.html")
    _main("view", scene, "--db", db, "--characterization", 1, "--tune", tuned["run"], *common,
          "--out", folder / "own.html")
    return {"scene": scene, "db": db, "cache": cache, "tune": tuned, "lab": lab_store,
            "shared": folder / "shared.html", "own": folder / "own.html", "folder": folder}


@pytest.fixture(scope="module")
def chromium():
    found, why = browser.find_chromium()
    if found is None:
        pytest.skip(why)
    return found


def page_data(page) -> dict:
    text = page.read_text(encoding="utf-8")
    return json.loads(re.search(r'<script type="application/json" id="view-data">(.*?)'
                                "</script>", text, re.S).group(1))


def synthesis(room, db, char):
    """The exact synthesis of the room (the page's transport, from the cache) with each
    fixture's model from ``char`` in ``db``, as rig render and rig illuminance make them."""
    from rig.analysis.rendering import (
        luminaire_channels_from_store,
        scene_fixture_models,
        solved_transport,
    )
    from rig.config.scenes import load_scene
    from sim.render import transport_settings
    from sim.synthesis.channels import FixtureSynthesis

    scene = load_scene(room["scene"])
    found = luminaire_channels_from_store(db, char)
    models = scene_fixture_models(scene, {f: c for f, c in found.items() if f is not None},
                                  found.get(None), str(room["scene"]))
    solved, _ = solved_transport(scene, transport_settings(QUALITY, image=True), room["cache"])
    return FixtureSynthesis(solved, models), models


def query(setting: dict) -> str:
    return "?" + "&".join(f"{f}={','.join(map(str, v))}" for f, v in setting.items())


# -- the page's data --------------------------------------------------------------------------

def test_a_group_per_luminaire_and_a_master_with_the_error_stated(room):
    for page, models in ((room["shared"], 1), (room["own"], 3)):
        data = page_data(page)
        meta = data["meta"]
        assert [g["name"] for g in meta["fixtures"]] == list(FIXTURES)
        assert all(g["channels"] == ["R", "G", "B", "Y"] for g in meta["fixtures"])
        assert len(meta["models"]) == models
        text = page.read_text(encoding="utf-8")
        for i in range(3):
            assert all(f'id="slider-{i}-{c}"' in text for c in "RGBY")
        assert all(f'id="slider-all-{c}"' in text for c in ("R", "G", "B", "Y", "dim"))
        check = meta["basis_check"]
        assert check["settings"] >= 9 and check["max"] <= 0.2
        assert f"largest {check['max']:.3f}" in text
        assert check["sensor_relative"] < 1e-9
        assert [f'data-luminaire="{n}"' in text for n in FIXTURES] == [True] * 3
        assert "VIRTUAL" in text and page.stat().st_size < 2e6


def test_each_luminaire_takes_its_own_characterisation(chromium, room):
    data = page_data(room["own"])
    sources = [g["source"] for g in data["meta"]["fixtures"]]
    assert [f", luminaire {n};" in s for s, n in zip(sources, FIXTURES, strict=True)] \
        == [True] * 3
    exact, models = synthesis(room, room["db"], 1)
    full = [models[f].pattern_XYZ(models[f].highest_level)[0] for f in FIXTURES]
    # the virtual lab's luminaires differ (ageing, heat sink, seeds): three models
    assert min(abs(a[1] - b[1]) / a[1] for a, b in [(full[0], full[1]), (full[1], full[2])]) \
        > 1e-3
    setting = {f: np.full(4, 700) for f in FIXTURES}
    with Browser(chromium) as b:
        b.open(file_url(room["own"]) + query(setting) + "&snapshot=1")
        rows = Snapshot(b.evaluate("document.documentElement.outerHTML")).rows
    want = exact.sensor_XYZ(setting)[0]
    one = synthesis(room, room["db"], 1)[0].__class__(
        exact.solved, {f: models["L1"] for f in FIXTURES}).sensor_XYZ(setting)[0]
    assert [float(r[1]) for r in rows] == pytest.approx(want[:, 1], rel=1e-9)
    assert np.abs(one[:, 1] - want[:, 1]).max() > 1e-3 * want[:, 1].max()  # L1's for all: not it


def test_the_knots_are_the_measured_levels(lab_store):
    from rig.analysis.rendering import channels_from_store
    from rig.analysis.view_fixtures_data import level_knots

    lab_db, _, lab_char = lab_store
    model = channels_from_store(lab_db, lab_char).model  # char-small: 250, 500, 750, 1000
    assert [k.tolist() for k in level_knots(model)] == [[0, 250, 500, 750, 1000]] * 4


def test_the_basis_images_keep_to_their_budget_and_the_page_states_the_cost(room):
    from rig.analysis.view_fixtures_data import (
        check_settings,
        fixture_page,
        page_check,
        selection_settings,
    )

    lab_db, _, lab_char = room["lab"]
    exact, _ = synthesis(room, lab_db, lab_char)
    fragments = page_data(room["shared"])["arrays"]["pixel"]["shape"][0]
    row = fragments * 2 * 4 / 3 * len(FIXTURES)  # one basis image a luminaire, base64
    free = fixture_page(exact, selection_settings(exact))
    capped = fixture_page(exact, selection_settings(exact), budget_bytes=2.5 * row)
    assert free.k >= 2 and capped.k == 1  # 1 + k images a luminaire within 2.5 rows
    assert page_check(exact, capped, check_settings(exact))["max"] > \
        page_check(exact, free, check_settings(exact))["max"]


# -- in the browser ------------------------------------------------------------------------------

SETTINGS = [{"L1": (100, 1000, 100, 1000), "L2": (600, 1000, 1000, 1000), "L3": (0, 0, 0, 0)},
            {"L1": (0, 0, 0, 0), "L2": (0, 0, 0, 0), "L3": (1000, 333, 0, 20)}]


@pytest.mark.parametrize("setting", SETTINGS)
def test_the_image_is_the_exact_synthesis_and_the_sensors_rig_illuminance(chromium, room, rig,
                                                                         tmp_path, setting):
    from rig.analysis.view_data import PAGE_DELTA_E00, ImageReference

    lab_db, _, lab_char = room["lab"]
    levels = [f"--levels={f}={','.join(map(str, v))}" for f, v in setting.items()]
    common = [room["scene"], "--db", lab_db, "--characterization", lab_char, *levels,
              "--quality", QUALITY, "--cache", room["cache"]]
    status, out, err = rig("illuminance", *common, "--json")
    assert status == 0, err
    expected = json.loads(out)["sensors"]
    status, _, err = rig("render", *common, "--out", tmp_path / "render.png")
    assert status == 0, err
    with Browser(chromium) as b:
        b.open(file_url(room["shared"]) + query(setting) + "&snapshot=1")
        assert b.evaluate("document.body.dataset.snapshot") == "ready"
        xyz = np.array(b.evaluate("window.viewXYZ()"), np.float64).reshape(-1, 3)
        dom = b.evaluate("document.documentElement.outerHTML")
        plan = b.evaluate('JSON.stringify(Array.from(document.querySelectorAll("svg text.lx"))'
                          ".map(t => [t.dataset.sensor, t.textContent]))")
    assert b.console_errors == [] and b.exceptions == []
    exact, _ = synthesis(room, lab_db, lab_char)
    image = exact.image_XYZ_exact({f: np.array(v) for f, v in setting.items()}).reshape(-1, 3)
    reference = ImageReference(image, ~exact.solved.luminaire_pixels().reshape(-1))
    assert reference.delta_E00(xyz).max() <= PAGE_DELTA_E00
    snapshot = Snapshot(dom)
    shot = base64.b64decode(snapshot.src.split(",", 1)[1])
    dE = colour.delta_E(srgb_png_to_Lab(shot), srgb_png_to_Lab((tmp_path / "render.png")
                                                               .read_bytes()), method="CIE 2000")
    assert dE.shape == (36, 48) and dE.mean() <= 0.5
    assert [r[0] for r in snapshot.rows] == [s["name"] for s in expected]
    for row, sensor in zip(snapshot.rows, expected, strict=True):
        lx, x, y = map(float, row[1:4])
        assert lx == pytest.approx(sensor["illuminance_lx"], rel=1e-9)
        assert (x, y) == pytest.approx((sensor["x"], sensor["y"]), rel=1e-9)
    assert json.loads(plan) == [[s["name"], f"{s['name']} {s['illuminance_lx']:.1f} lx"]
                                for s in expected]


def _circles(b) -> dict:
    return json.loads(b.evaluate(
        'JSON.stringify(Object.fromEntries(Array.from(document.querySelectorAll('
        '"circle.luminaire")).map(c => [c.dataset.fixture, Number(c.getAttribute("r"))])))'))


def test_the_plan_sizes_each_luminaire_by_its_level_and_follows_the_sliders(chromium, room):
    from rig.analysis.rendering import channels_from_store

    lab_db, _, lab_char = room["lab"]
    model = channels_from_store(lab_db, lab_char).model  # every fixture's, on this page
    meta = page_data(room["shared"])["meta"]
    setting = {"L1": (1000, 1000, 1000, 1000), "L2": (0, 250, 0, 700), "L3": (0, 0, 0, 0)}
    with Browser(chromium) as b:
        b.open(file_url(room["shared"]) + query(setting))
        reach = meta["plan"]["radius"] * float(b.evaluate(
            'document.getElementById("plan").dataset.pxPerM'))
        circles = _circles(b)
        labels = b.evaluate('document.querySelectorAll("svg text.lx").length')
        # the keyboard moves L3's Y one step: its circle appears, a sensor's lx changes
        before = b.evaluate('document.querySelector("svg text.lx").textContent')
        b.evaluate('document.getElementById("slider-2-Y").value = 499;'
                   'document.getElementById("slider-2-Y").focus()')
        b.key("ArrowRight", "ArrowRight", 39)
        moved = _circles(b)
        after = b.evaluate('document.querySelector("svg text.lx").textContent')
        errors = b.evaluate("JSON.stringify(window.pageErrors)")
    net = {f: model.pattern_XYZ(np.array(v))[0][1] - model.dark_XYZ[1] for f, v in
           setting.items()}
    full = model.pattern_XYZ(model.highest_level)[0][1] - model.dark_XYZ[1]
    assert set(circles) == set(FIXTURES) and labels == 3
    for f in FIXTURES:  # area proportional to the luminous share
        assert circles[f] == pytest.approx(reach * np.sqrt(net[f] / full), abs=0.01)
    assert circles["L1"] == pytest.approx(reach, abs=0.01) and circles["L3"] == 0
    share = (model.pattern_XYZ(np.array([0, 0, 0, 500]))[0][1] - model.dark_XYZ[1]) / full
    assert moved["L3"] == pytest.approx(reach * np.sqrt(share), abs=0.01)
    assert moved["L1"] == circles["L1"] and after != before
    assert json.loads(errors) == [] and b.console_errors == [] and b.exceptions == []
    assert b.requests and all(re.match(r"(file|data):", url) for url in b.requests), \
        b.requests


def test_the_master_sets_every_luminaire_and_dims_them(chromium, room):
    with Browser(chromium) as b:
        b.open(file_url(room["shared"]) + "?R=400&L2=10,20,30,40")
        first = b.evaluate("window.viewLevels()")
        b.evaluate('var n = document.getElementById("number-all-G"); n.value = 800;'
                   'n.dispatchEvent(new Event("change"))')
        master = b.evaluate("window.viewLevels()")
        left, top, width = json.loads(b.evaluate(
            'JSON.stringify((s => { s.scrollIntoView({block: "center"});'
            'const r = s.getBoundingClientRect(); return [r.left, r.top + r.height / 2,'
            'r.width]; })(document.getElementById("slider-all-dim")))'))
        b.drag((left + width - 2, top), (left + width / 2, top))  # a real drag to about half
        dim = int(b.evaluate('document.getElementById("slider-all-dim").value'))
        dimmed = b.evaluate("window.viewLevels()")
        b.evaluate('var n = document.getElementById("number-0-B"); n.value = 5;'
                   'n.dispatchEvent(new Event("change"))')
        after = b.evaluate('document.getElementById("slider-all-dim").value')
        query_text = b.evaluate('document.getElementById("query").textContent')
        mixed = b.evaluate('document.getElementById("slider-all-B").classList.contains("mixed")')
    assert first == {"L1": [400, 0, 0, 0], "L2": [10, 20, 30, 40], "L3": [400, 0, 0, 0]}
    assert master == {"L1": [400, 800, 0, 0], "L2": [10, 800, 30, 40], "L3": [400, 800, 0, 0]}
    assert 30 <= dim <= 70
    assert dimmed == {f: [int(np.floor(v * (dim / 100) + 0.5)) for v in levels]
                      for f, levels in master.items()}
    assert after == "100" and mixed
    assert query_text.startswith(f"?L1={dimmed['L1'][0]},{dimmed['L1'][1]},5,")
    assert b.console_errors == [] and b.exceptions == []


def test_a_tune_runs_levels_load_with_its_readings(chromium, room):
    tuned = room["tune"]
    want = {f: [tuned["levels"][f][c] for c in "RGBY"] for f in FIXTURES}
    assert any(any(v) for v in want.values())
    meta = page_data(room["own"])["meta"]
    assert meta["tune"]["run"] == tuned["run"] and meta["tune"]["step"] == len(tuned["steps"]) - 1
    with Browser(chromium) as b:
        b.open(file_url(room["own"]))
        loaded = b.evaluate("window.viewLevels()")
        note = b.evaluate('document.getElementById("tune-note").textContent')
        cells = json.loads(b.evaluate(
            'JSON.stringify(Array.from(document.querySelectorAll("#sensor-table tbody tr"))'
            ".map(tr => Array.from(tr.cells).map(td => td.textContent)))"))
        b.open(file_url(room["own"]) + "?L2=1,2,3,4")  # the query wins over the tune
        queried = b.evaluate("window.viewLevels()")
        b.evaluate('document.getElementById("tune-load").click()')
        again = b.evaluate("window.viewLevels()")
    assert loaded == want and again == want
    assert queried == {**want, "L2": [1, 2, 3, 4]}
    assert f"tune run {tuned['run']}'s last step" in note
    from sim.instruments.lighting_control import SensorTarget

    x, y = SensorTarget.from_cct("desk-1", 300.0, 4000.0, 0.0, False).xy
    targets = {r[0]: r[6] for r in cells}
    assert targets == {"desk-1": f"300.0 at x {x:.4f}, y {y:.4f}", "desk-2": "≥ 200.0",
                       "floor": "-"}
    heads = {s: v for s, v in tuned["sensors"].items()}
    for row in cells:
        if row[0] in heads:  # its head's mean reading at the last step, beside the model's
            assert float(row[7]) == pytest.approx(heads[row[0]]["measured"]["Y"], abs=0.006)
            assert float(row[1]) == pytest.approx(float(row[7]), rel=0.05)
        else:
            assert row[6:] == ["-", "-"]
    assert b.console_errors == [] and b.exceptions == []


def test_a_channel_measured_at_many_levels_takes_its_svd_in_the_page(chromium, room,
                                                                     monkeypatch, tmp_path):
    """A characterisation at every level (the built-in characterize) has a knot at each:
    past MAX_KNOTS a channel takes its weight-space SVD's per-level table; made so here by
    lowering MAX_KNOTS below char-small's five knots."""
    from rig.analysis import view_fixtures_data
    from rig.analysis.view_data import PAGE_DELTA_E00, ImageReference

    monkeypatch.setattr(view_fixtures_data, "MAX_KNOTS", 3)
    page = tmp_path / "svd.html"
    lab_db, _, lab_char = room["lab"]
    _main("view", room["scene"], "--db", lab_db, "--characterization", lab_char, "--quality",
          QUALITY, "--cache", room["cache"], "--out", page)
    meta = page_data(page)["meta"]
    assert all(m["kinds"] == ["table"] * 4 for m in meta["models"])
    setting = {"L1": (120, 640, 0, 999), "L2": (0, 0, 873, 0), "L3": (333, 333, 333, 333)}
    with Browser(chromium) as b:
        b.open(file_url(page) + query(setting) + "&snapshot=1")
        xyz = np.array(b.evaluate("window.viewXYZ()"), np.float64).reshape(-1, 3)
        rows = Snapshot(b.evaluate("document.documentElement.outerHTML")).rows
    exact, _ = synthesis(room, lab_db, lab_char)
    full = {f: np.array(v) for f, v in setting.items()}
    want = exact.sensor_XYZ(full)[0]
    assert [float(r[1]) for r in rows] == pytest.approx(want[:, 1], rel=1e-6)
    reference = ImageReference(exact.image_XYZ_exact(full).reshape(-1, 3),
                               ~exact.solved.luminaire_pixels().reshape(-1))
    assert reference.delta_E00(xyz).max() <= PAGE_DELTA_E00
    assert b.console_errors == [] and b.exceptions == []


def test_rig_bench_view_times_the_page_of_several_luminaires(chromium, room):
    from rig.bench.view import format_result, time_page

    result = time_page(room["shared"], presses=5)  # rig bench view --page, fewer presses
    assert result["redraw"]["n"] >= 4 * 5 and result["errors"] == []
    assert 0 < result["room"]["median_ms"] <= result["redraw"]["median_ms"]
    assert result["basis_images"] == 3 * (1 + page_data(room["shared"])["meta"]["k"])
    assert "settings" in format_result(result)


# -- bad input: one line each, exit 2, nothing written -------------------------------------------

def _one_line(status, err, *words):
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    for word in words:
        assert word in lines[0], lines[0]


def test_a_tune_run_that_is_not_one_or_does_not_fit_is_refused(room, rig, tmp_path):
    lab_db, grid, lab_char = room["lab"]
    out = tmp_path / "v.html"
    status, _, err = rig("view", room["scene"], "--db", room["db"], "--characterization", 1,
                         "--tune", 1, "--out", out)
    _one_line(status, err, "--tune 1", "not a tune run")
    office = ROOT / "rig" / "builtin" / "scenes" / "virtual-office.toml"
    status, _, err = rig("view", office, "--db", room["db"], "--characterization", 1,
                         "--out", out)
    _one_line(status, err, "--characterization 1", "no characterisation of L4")
    status, _, err = rig("view", room["scene"], "--db", lab_db, "--characterization", lab_char,
                         "--run", grid, "--out", out)
    _one_line(status, err, "--run", "fixtures")
    assert not out.exists()
