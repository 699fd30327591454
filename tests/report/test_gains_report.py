"""The report of a gains run (issue 23, item 5): the measured gain matrix read back from the
store, its heat maps, the worst entries, the findings and summary.json's ``gains`` object,
on a gains run written through the store's API with known readings (no room solved: the
comparison is fabricated from the measured gains with known errors)."""

import json

import numpy as np
import pytest

from rig.analysis.gains import RESOLVED_SEM, measured_gains
from rig.errors import InputError
from rig.report.gains import (
    delta_uv_heat_map,
    error_heat_map,
    gain_matrix,
    gains_summary,
    write_gains_report,
)
from rig.report.summary import fixed_floats
from rig.store.store import Store
from tests.report import many_luminaires as many


@pytest.fixture
def gains_store(tmp_path):
    path = tmp_path / "lab.sqlite"
    with Store(path) as store:
        char = many.characterization_run(store)
        gains = many.gains_run(store)
    return path, gains, char


@pytest.fixture
def comparison(gains_store):
    path, gains, _ = gains_store
    with Store.existing(path, read_only=True) as store:
        return many.fabricated_comparison(measured_gains(store, gains, many.HEADS))


def test_measured_gains_are_the_readings_less_the_dark_in_the_rigs_head_order(gains_store):
    path, gains, _ = gains_store
    with Store.existing(path, read_only=True) as store:
        measured = measured_gains(store, gains, many.HEADS)
    assert measured.heads == many.HEADS  # the rig's order, not the store's alphabetical one
    # every (luminaire, channel, level) once: the reference step (every channel lit) is no gain
    assert sorted(measured.columns) == sorted((lum, ch, level) for lum, ch in many.COLUMNS
                                              for level in many.LEVELS)
    for i, (luminaire, channel, level) in enumerate(measured.columns):
        for k in range(len(many.HEADS)):
            np.testing.assert_allclose(measured.XYZ[i, k],
                                       many.gain_XYZ(luminaire, channel, level, k), rtol=1e-12)
    # two readings at ± SPREAD: sem SPREAD; less the dark's (± DARK_SPREAD): in quadrature
    np.testing.assert_allclose(measured.sem, np.hypot(many.SPREAD, many.DARK_SPREAD))
    np.testing.assert_allclose(measured.dark, many.DARK)


def test_a_run_lighting_several_channels_at_a_step_is_refused_in_one_line(tmp_path):
    path = tmp_path / "lab.sqlite"
    with Store(path) as store:
        run = store.start_run(campaign_name="grid", campaign_toml="", rig_toml=many.RIG_TOML,
                              streams=["meter"], virtual=True)
        many._read_twice(store, run, 0, "pattern",
                         many.setting_of({("L1", "R"): 100, ("L10", "W"): 100}),
                         many.DARK, 0.0)
        with pytest.raises(InputError, match=r"step 0 lights more than one channel: not a "
                                             r"gains run") as error:
            measured_gains(store, run)
    assert "\n" not in str(error.value)


def test_the_matrix_rows_are_luminaire_channels_at_the_top_level_in_natural_order(comparison):
    matrix = gain_matrix(comparison)
    assert matrix.row_labels == ["L1.R", "L1.G", "L1.B", "L1.Y", "L10.W"]  # L1 before L10
    assert {level for _, _, level in matrix.rows} == {1000}
    assert matrix.heads == many.HEADS and matrix.sensors == many.SENSORS
    row, column = matrix.row_labels.index("L1.G"), matrix.heads.index("desk-2")
    assert matrix.error[row, column] == pytest.approx(many.KNOWN_ERROR)
    assert np.allclose(matrix.error[matrix.row_labels.index("L10.W")], many.L10_ERROR)


def _cell_texts(figure) -> dict[tuple[int, int], str]:
    (ax, *_) = figure.axes
    return {(round(t.get_position()[1]), round(t.get_position()[0])): t.get_text()
            for t in ax.texts}


def test_the_heat_map_cell_of_a_known_entry_shows_its_error(comparison):
    matrix = gain_matrix(comparison)
    figure = error_heat_map(comparison, virtual=True)
    texts = _cell_texts(figure)
    assert len(texts) == len(matrix.rows) * len(matrix.heads)  # a value in every cell
    row, column = matrix.row_labels.index("L1.G"), matrix.heads.index("desk-2")
    assert texts[(row, column)] == "+4.2"
    assert texts[(matrix.row_labels.index("L10.W"), 0)] == "+5.0"
    ax = figure.axes[0]
    assert [t.get_text() for t in ax.get_yticklabels()] == matrix.row_labels
    # a diverging map centred on 0: 0 at the middle of the colour scale
    image = ax.get_images()[0]
    assert image.norm(0.0) == pytest.approx(0.5)
    assert image.norm.vmin == pytest.approx(-image.norm.vmax)
    assert "VIRTUAL LAB" in ax.get_title()


def test_the_delta_uv_heat_map_writes_each_entrys_delta_uv(comparison):
    matrix = gain_matrix(comparison)
    figure = delta_uv_heat_map(comparison)
    texts = _cell_texts(figure)
    known = next(e for e in comparison.entries
                 if (e.luminaire, e.channel, e.level, e.head) == many.KNOWN)
    row, column = matrix.row_labels.index("L1.G"), matrix.heads.index("desk-2")
    assert texts[(row, column)] == f"{known.delta_uv:.4f}"
    assert known.delta_uv > 1e-3  # the fabricated tint shows
    assert "VIRTUAL" not in figure.axes[0].get_title()


def test_the_gains_object_holds_the_comparisons_own_numbers(comparison):
    gains = gains_summary(comparison)
    assert gains["summary"] == comparison.summary()
    # the statistics are over the entries the meter resolves (standard error <= 0.25 %)
    resolved = [e for e in comparison.entries
                if e.measured_sem_lx <= RESOLVED_SEM * e.measured_lx]
    errors = [many.entry_error(e.luminaire, e.channel, e.level, e.head) for e in resolved]
    assert gains["summary"]["entries"] == len(many.COLUMNS) * len(many.LEVELS) * 3
    assert gains["summary"]["resolved"] == len(resolved) > 0
    assert gains["summary"]["error_abs_max"] == pytest.approx(max(map(abs, errors)))
    assert gains["summary"]["within_1_percent"] == sum(abs(e) <= 0.01 for e in errors)
    worst = gains["worst"][0]
    assert (worst["luminaire"], worst["channel"]) == ("L10", "W")
    assert worst["error"] == pytest.approx(many.L10_ERROR)
    assert any(f.startswith("luminaire L10: every entry +5.0 %") for f in gains["findings"])


def test_the_report_of_a_gains_run(gains_store, comparison, tmp_path):
    path, gains, char = gains_store
    page = write_gains_report(path, gains, None, tmp_path / "out", comparison=comparison)
    out = page.parent
    assert {p.name for p in out.iterdir()} == {"summary.json", "report.html",
                                               "gains-error.png", "gains-delta-uv.png"}
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["characterization_run"]["run_id"] == char  # the store's only one
    assert summary["gains_run"]["run_id"] == gains
    assert summary["gains"]["summary"] == fixed_floats(comparison.summary())
    html = page.read_text(encoding="utf-8")
    assert 'id="virtual-banner"' in html  # measured by the virtual lab
    assert "measured lx (VIRTUAL)" in html
    table = html[html.index('<table id="gains-worst">'):]
    table = table[:table.index("</table>")]
    assert table.count("<tr") == 1 + 10  # the header and the 10 worst
    assert "<td>+5.00 %</td>" in table
    assert "luminaire L10: every entry +5.0 %" in html
    # rerun: byte for byte the same summary
    again = write_gains_report(path, gains, char, tmp_path / "again", comparison=comparison)
    assert (again.parent / "summary.json").read_bytes() == (out / "summary.json").read_bytes()


def test_a_real_gains_run_is_not_labelled_virtual(tmp_path):
    path = tmp_path / "lab.sqlite"
    with Store(path) as store:
        store.start_run(campaign_name="characterize", rig_toml=many.RIG_TOML,
                        campaign_toml=(many.builtin_file("campaigns", "characterize-quick.toml")
                                       .read_text(encoding="utf-8")),
                        streams=["spectrometer"], virtual=False)
        gains = many.gains_run(store, virtual=False)
        comparison = many.fabricated_comparison(measured_gains(store, gains, many.HEADS))
    page = write_gains_report(path, gains, None, tmp_path / "out", comparison=comparison)
    html = page.read_text(encoding="utf-8")
    assert "virtual-banner" not in html and "VIRTUAL LAB" not in html
    assert "measured lx</th>" in html


def test_a_run_that_is_not_a_gains_run_or_an_ambiguous_characterisation_is_refused(
        gains_store, comparison, tmp_path):
    path, gains, char = gains_store
    with pytest.raises(InputError, match=f"run {char} .* is not a gains run"):
        write_gains_report(path, char, None, tmp_path / "a", comparison=comparison)
    with Store(path) as store:
        many.characterization_run(store)
    with pytest.raises(InputError, match="characterisation runs .*; choose"):
        write_gains_report(path, gains, None, tmp_path / "b", comparison=comparison)


def test_rig_report_writes_what_rig_compare_gains_json_says(gains_store, comparison, rig,
                                                           monkeypatch, tmp_path):
    """Both commands through the CLI, the room's simulation replaced by the fabricated
    comparison: summary.json's gains summary is compare --gains --json's summary."""
    path, gains, char = gains_store
    asked = []

    def fabricated(db, run_id, characterization, scene_path=None, quality="normal",
                   meter_model=None):
        asked.append((run_id, characterization, scene_path, quality))
        return comparison

    monkeypatch.setattr("rig.analysis.gains.compare_gains", fabricated)
    status, out, err = rig("compare", "--gains", "--db", path, "--run", gains,
                           "--characterization", char, "--json")
    assert status == 0, err
    compared = json.loads(out)
    status, out, err = rig("report", "--db", path, "--run", gains, "--out", tmp_path / "r",
                           "--scene", "room.toml", "--quality", "draft")
    assert status == 0, err
    assert "gains report written" in out
    assert asked[-1] == (gains, char, "room.toml", "draft")
    summary = json.loads((tmp_path / "r" / "summary.json").read_text(encoding="utf-8"))
    assert summary["gains"]["summary"] == fixed_floats(compared["summary"])
    assert summary["gains"]["findings"] == compared["findings"]
    status, _, err = rig("report", "--db", path, "--run", gains, "--out", tmp_path / "s",
                         "--renders", tmp_path)
    assert status == 2 and "is a gains run" in err
