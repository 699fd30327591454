"""A scene's tabulated spectra say how their points are joined (docs/scenes.md, "Tabulated
spectra"): linear by default, as pbrt, Mitsuba and Radiance join them; Sprague and the
cubic spline on request, each colour-science's own; the rule is refused with one line when
it is unknown or does not fit the table, enters the transport key, and a coarse table says
how far the other rules would move its colour."""

from __future__ import annotations

from dataclasses import replace

import colour
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig.analysis.rendering import scene_light, table_notes
from rig.cli import main
from rig.config.scenes import load_scene
from rig.errors import InputError
from sim.colour.datasets import illuminant_on
from sim.colour.grid import CANONICAL_GRID
from sim.colour.tables import SpectralTable, reflectance_shift_delta_E00, table_to_grid
from sim.render.cache_key import transport_key
from sim.render.light_transport import TransportSettings

from .scenes import CORNELL, CORNELL_WL, FIXTURES
from .test_scene_files import BASE

GRID = CANONICAL_GRID.wavelengths_nm
CHANNELS = FIXTURES.parents[1] / "fixtures" / "spectra" / "rgby-channels-synthetic.csv"

SENSOR = """
[[sensors]]
name = "floor"
position = [0.5, 0.001, 0.5]
normal = [0, 1, 0]
"""


def scene_text(wl, values, rule=""):
    """test_scene_files' scene with its material 'white' tabulated, and a sensor."""
    table = (f"reflectance = {{ wavelength_nm = {[float(w) for w in wl]}, value = "
             f"{[float(v) for v in values]} }}\n{rule}")
    return BASE.replace("reflectance = 0.5", table) + SENSOR


def scene_file(tmp_path, wl, values, rule="", name="scene.toml"):
    path = tmp_path / name
    path.write_text(scene_text(wl, values, rule))
    return path


def held(oracle_inside, lo, hi):
    """The oracle's values inside lo..hi nm, its end values held outside (CIE 015)."""
    inside = (GRID >= lo) & (GRID <= hi)
    out = np.empty(GRID.size)
    out[inside] = oracle_inside
    out[GRID < lo], out[GRID > hi] = oracle_inside[0], oracle_inside[-1]
    return out


def test_the_linear_default_reproduces_a_1_nm_linear_table_exactly(tmp_path):
    """The 9 published points as written give the same reflectance, to the last bit, as the
    same points joined linearly (numpy's interp as the outside rule) and written at 1 nm;
    so the same transport key and the same light at the sensor."""
    sparse = scene_file(tmp_path, CORNELL_WL, CORNELL["green"], name="sparse.toml")
    fine_wl = np.arange(400, 701, 1.0)
    fine_values = np.interp(fine_wl, CORNELL_WL, CORNELL["green"])
    fine = scene_file(tmp_path, fine_wl, fine_values, 'interpolation = "linear"',
                      name="fine.toml")
    a, b = load_scene(sparse), load_scene(fine)
    np.testing.assert_array_equal(a.materials[0].reflectance, b.materials[0].reflectance)
    np.testing.assert_array_equal(a.materials[0].reflectance,
                                  held(fine_values, 400, 700))
    assert a.materials[0].table.interpolation == "linear"
    settings_ = TransportSettings()
    keep = np.ones(settings_.band_count, bool)
    assert transport_key(a, settings_, keep) == transport_key(b, settings_, keep)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=2, max_size=30),
       st.lists(st.floats(1.0, 60.0), min_size=29, max_size=29), st.floats(350.0, 700.0))
def test_linear_is_numpys_interp_on_any_table(values, steps, start):
    wl = start + np.concatenate([[0.0], np.cumsum(steps[:len(values) - 1])])
    if wl[0] > CANONICAL_GRID.end_nm or wl[-1] < CANONICAL_GRID.start_nm:
        return
    on = table_to_grid(wl, values, "linear", upper=1.0)
    np.testing.assert_allclose(on.values, np.interp(GRID, wl, values), rtol=0, atol=1e-15)
    assert on.clipped is None  # a linear join never leaves the range of its points


@pytest.mark.parametrize("rule, interpolator", [
    ("linear", colour.LinearInterpolator),
    ("sprague", colour.SpragueInterpolator),
    ("cubic", colour.CubicSplineInterpolator),
])
def test_each_rule_is_colour_sciences_interpolator(tmp_path, rule, interpolator):
    wl = np.arange(400, 701, 20.0)  # uniform, 16 points: every rule applies
    values = 0.45 + 0.4 * np.sin(wl / 37.0)
    scene = load_scene(scene_file(tmp_path, wl, values, f'interpolation = "{rule}"'))
    inside = GRID[(GRID >= 400) & (GRID <= 700)]
    oracle = held(np.clip(interpolator(wl, values)(inside), 0, 1), 400, 700)
    np.testing.assert_allclose(scene.materials[0].reflectance, oracle, rtol=1e-12, atol=1e-15)
    assert scene.materials[0].table.interpolation == rule


@pytest.mark.parametrize("rule, message", [
    ('"spline"', r"key 'materials.white.interpolation': 'spline' is not allowed; allowed "
                 r"values: 'linear', 'sprague', 'cubic'$"),
    ('"sprague"', r"key 'materials.white.interpolation': 'sprague' needs equally spaced "
                  r"wavelengths, the table's steps are 20-40 nm; allowed for this table: "
                  r"'linear', 'cubic'$"),
])
def test_a_bad_rule_is_one_line_naming_file_key_and_allowed_values(tmp_path, rule, message):
    path = scene_file(tmp_path, CORNELL_WL, CORNELL["red"], f"interpolation = {rule}")
    with pytest.raises(InputError, match=message) as caught:
        load_scene(path)
    assert str(caught.value).startswith(str(path)) and "\n" not in str(caught.value)


def test_a_rule_beside_a_spectrum_that_is_no_table_is_refused(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_text(scene_text([400.0, 700.0], [0.5, 0.5]).replace(
        'spectrum = "D65"', 'spectrum = "D65"\ninterpolation = "cubic"'))
    with pytest.raises(InputError, match=r"key 'luminaires\[0\].interpolation': only allowed "
                                         r"with a tabulated spectrum"):
        load_scene(path)


def test_an_emitted_table_takes_the_rule_too(tmp_path):
    (tmp_path / "lamp.csv").write_text("wavelength_nm,lamp\n" + "".join(
        f"{w},{v}\n" for w, v in zip(range(380, 781, 50), [1, 3, 2, 5, 4, 6, 2, 3, 1],
                                     strict=True)))
    text = scene_text([400.0, 700.0], [0.5, 0.5]).replace(
        'spectrum = "D65"', 'spectrum = "lamp.csv"\ninterpolation = "sprague"')
    (tmp_path / "scene.toml").write_text(text)
    emission = load_scene(tmp_path / "scene.toml").luminaires[0].emission
    oracle = colour.SpragueInterpolator(np.arange(380, 781, 50.0),
                                        [1, 3, 2, 5, 4, 6, 2, 3, 1])(GRID)
    np.testing.assert_allclose(emission.spectrum, np.clip(oracle, 0, None), rtol=1e-12)
    assert emission.table.interpolation == "sprague"


def test_the_rule_enters_the_transport_key(tmp_path):
    scene = load_scene(scene_file(tmp_path, CORNELL_WL, CORNELL["red"]))
    settings_ = TransportSettings()
    keep = np.ones(settings_.band_count, bool)
    white = scene.materials[0]
    # the same reflectance, stated as joined by another rule: another key
    restated = replace(scene, materials=(replace(white, table=replace(white.table,
                                                                      interpolation="cubic")),))
    cubic = load_scene(scene_file(tmp_path, CORNELL_WL, CORNELL["red"],
                                  'interpolation = "cubic"', "cubic.toml"))
    keys = {transport_key(s, settings_, keep) for s in (scene, restated, cubic)}
    assert len(keys) == 3


def test_a_cubic_overshoot_is_clipped_and_said(tmp_path):
    wl, values = [400, 450, 500, 550, 600, 650, 700], [0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]
    scene = load_scene(scene_file(tmp_path, wl, values, 'interpolation = "cubic"'))
    raw = colour.CubicSplineInterpolator(wl, values)(GRID[(GRID >= 400) & (GRID <= 700)])
    assert raw.max() > 1 and raw.min() < 0  # the spline leaves 0..1 on both sides
    np.testing.assert_allclose(scene.materials[0].reflectance,
                               held(np.clip(raw, 0, 1), 400, 700), rtol=1e-12)
    clipped = scene.materials[0].table.on_grid().clipped
    assert clipped.samples == int(np.sum((raw > 1) | (raw < 0)))
    assert abs(clipped.worst_value - 0.5) == pytest.approx(np.max(np.abs(raw - 0.5)))
    (line,) = table_notes(scene, illuminant_on("D65"))
    assert line.startswith("material 'white': 7 points 400-700 nm, steps up to 50 nm, joined "
                           "'cubic'; 'linear' would move its colour under the scene's light by "
                           "ΔE00 ")
    assert line.endswith(f"; its 'cubic' values overshoot to {clipped.worst_value:.4g} at "
                         f"{clipped.worst_nm:g} nm ({clipped.samples} samples of 1 nm), "
                         "clipped to 0..1")


def test_render_and_illuminance_say_how_far_the_other_rules_move_each_colour(tmp_path,
                                                                             capsys):
    """The shipped Cornell box (9 points at 20-40 nm): one line per material, its ΔE00
    that of the two object colours under the pattern's light (CIE 015 with the light as the
    white), computed here again through colour-science."""
    text = (FIXTURES / "cornell-box.toml").read_text()
    path = tmp_path / "cornell-box.toml"
    path.write_text(text.replace("width = 256", "width = 8").replace("height = 256",
                                                                     "height = 8"))
    pattern = "R=600,G=1000,B=1000,Y=1000"
    common = ["--pattern", pattern, "--channels", str(CHANNELS), "--quality", "draft",
              "--no-cache"]
    assert main(["illuminance", str(path), *common, "--json"]) == 0
    lines = capsys.readouterr().err.splitlines()
    assert main(["render", str(path), *common, "--out", str(tmp_path / "c.png")]) == 0
    render_lines = capsys.readouterr().err.splitlines()
    from rig.analysis.rendering import channels_from_csv, parse_pattern

    light = channels_from_csv(CHANNELS).model.pattern_spectra(parse_pattern(pattern))[0]
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"].copy().trim(
        colour.SpectralShape(380, 780, 1))
    for name in ("white", "red", "green"):
        sd_light = colour.SpectralDistribution(light, GRID)
        XYZ = [colour.sd_to_XYZ(colour.SpectralDistribution(
            table_to_grid(CORNELL_WL, CORNELL[name], rule, 1.0).values, GRID), cmfs=cmfs,
            illuminant=sd_light, method="Integration") for rule in ("linear", "cubic")]
        white = colour.XYZ_to_xy(colour.sd_to_XYZ(sd_light, cmfs=cmfs, method="Integration"))
        Lab = [colour.XYZ_to_Lab(x / 100, white) for x in XYZ]
        dE = float(colour.delta_E(Lab[0], Lab[1], method="CIE 2000"))
        expected = (f"material {name!r}: 9 points 400-700 nm, steps up to 40 nm, joined "
                    f"'linear'; 'cubic' would move its colour under the scene's light at "
                    f"{pattern} by ΔE00 {dE:.2f}; 'sprague' needs equally spaced wavelengths, "
                    "the table's steps are 20-40 nm")
        assert f"rig illuminance: {expected}" in lines
        assert f"rig render: {expected}" in render_lines


def test_a_fine_table_or_a_fixed_spectrum_says_nothing(tmp_path):
    wl = np.arange(400, 701, 10.0)
    scene = load_scene(scene_file(tmp_path, wl, np.full(wl.size, 0.5)))
    assert table_notes(scene, scene_light(scene)) == []


def test_the_shift_is_zero_for_a_rule_that_changes_nothing():
    flat = SpectralTable(np.arange(400, 701, 40.0), np.full(8, 0.3), "linear", 1.0)
    assert reflectance_shift_delta_E00(flat, illuminant_on("A")) == pytest.approx(
        {"sprague": 0.0, "cubic": 0.0}, abs=1e-9)
