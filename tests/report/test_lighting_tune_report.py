"""The report of a tune of several luminaires (issue 23, item 7): every head's E error and
ΔE*ab per step, the power per step and the final levels, on a three-head tune run written
through the store's API with known readings."""

import json

import colour
import numpy as np
import pytest

from rig.errors import InputError
from rig.report.lighting_tune import (
    convergence_figure,
    convergence_rows,
    load_lighting_tune,
    write_lighting_tune_report,
)
from rig.report.tune import write_tune_report
from rig.store.store import Store
from tests.report import many_luminaires as many

D65 = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]


def _store(tmp_path, **kwargs):
    path = tmp_path / "lab.sqlite"
    with Store(path) as store:
        char = many.characterization_run(store)
        run = many.tune_run(store, char, **kwargs)
    return path, run


def _delta_e(XYZ, target_xy) -> float:
    """ΔE*ab (CIE 1976) at Y = 100 against D65, by colour-science."""
    measured = colour.XYZ_to_Lab(np.asarray(XYZ) / XYZ[1], D65)
    target = colour.XYZ_to_Lab(colour.xy_to_XYZ(target_xy), D65)
    return float(colour.delta_E(measured, target, method="CIE 1976"))


def test_three_heads_are_scored_at_every_step_against_their_targets(tmp_path):
    path, run = _store(tmp_path)
    data = load_lighting_tune(path, run)
    assert data.heads == many.HEADS and data.sensors == many.SENSORS
    assert data.indices == (0, 1, 2) and data.phases == ("model", "correction", "correction")
    targets = {"desk-3": 400.0, "desk-1": 500.0, "desk-2": 300.0}
    for k in range(3):
        for i, sensor in enumerate(many.SENSORS):
            assert data.e_error[k, i] == pytest.approx(many.TUNE_XYZ[k, i, 1] / targets[sensor]
                                                       - 1)
        # desk-3: x, y 0.38, 0.38; desk-2 has no colour target
        assert data.delta_e[k, 0] == pytest.approx(_delta_e(many.TUNE_XYZ[k, 0], (0.38, 0.38)),
                                                   abs=1e-6)
        assert np.isnan(data.delta_e[k, 2])
    np.testing.assert_allclose(data.sem, many.SPREAD)  # two readings at ± SPREAD
    assert (data.readings == 2).all()
    assert data.converged


def test_the_power_per_step_is_the_rigs_watts_at_the_steps_levels(tmp_path):
    path, run = _store(tmp_path)
    data = load_lighting_tune(path, run)
    watts = {"R": 10.0, "G": 12.0, "B": 8.0, "Y": 20.0}
    for k, lit in enumerate(many.TUNE_SETTINGS):
        linear = sum(watts[c] * lit[("L1", c)] / 1000 for c in "RGBY")
        curve = 30.0 * np.interp(lit[("L10", "W")], [0, 500, 1000], [0, 0.4, 1.0])
        assert data.power_w[k] == pytest.approx(linear + curve)


def test_the_convergence_table_has_one_row_per_head_per_step(tmp_path):
    path, run = _store(tmp_path, steps=2, killed_step=True)
    data = load_lighting_tune(path, run)
    assert data.indices == (0, 1)  # the killed step (readings, no tune event) is none
    rows = convergence_rows(data)
    assert [(r[0], r[2]) for r in rows] == [(str(k), h) for k in (0, 1) for h in many.HEADS]
    window = rows[0]
    assert window[3] == "desk-3" and window[4] == "E 400 lx, x,y 0.3800,0.3800"
    assert window[5] == f"{many.TUNE_XYZ[0, 0, 1]:.4g} ± 0.05"
    assert window[8] == f"{100 * (many.TUNE_XYZ[0, 0, 1] / 400 - 1):+.2f} %"
    assert [r[10] for r in rows[:3]] == ["no", "no", "no"]
    assert not data.converged


def test_the_figure_has_a_line_per_head_against_the_tolerances(tmp_path):
    path, run = _store(tmp_path)
    data = load_lighting_tune(path, run)
    figure = convergence_figure(data)
    e_axis, de_axis, power_axis = figure.axes
    labels = [line.get_label() for line in e_axis.get_lines() if not line.get_label()
              .startswith("_")]
    assert labels == ["window (desk-3)", "desk-1", "desk-2, floor"]
    np.testing.assert_allclose(e_axis.get_lines()[1].get_ydata(),
                               100 * data.e_error[:, 0])  # [0] is the zero line
    coloured = [line.get_label() for line in de_axis.get_lines()]
    assert coloured[:2] == ["window (desk-3)", "desk-1"] and "desk-2" not in coloured
    np.testing.assert_allclose(power_axis.get_lines()[0].get_ydata(), data.power_w)
    assert "VIRTUAL LAB" in figure._suptitle.get_text()


def test_the_report_folder_of_a_tune_of_several_luminaires(tmp_path, rig):
    path, run = _store(tmp_path)
    status, out, err = rig("report", "--db", path, "--run", run, "--out", tmp_path / "r")
    assert status == 0, err
    folder = tmp_path / "r"
    assert {p.name for p in folder.iterdir()} == {"summary.json", "report.html",
                                                  "tune-convergence.png"}
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    assert summary["converged"] is True
    assert summary["levels"] == {"L1": {"R": 312, "G": 405, "B": 118, "Y": 192},
                                 "L10": {"W": 650}}
    assert len(summary["steps"]) == 3
    assert set(summary["steps"][0]["heads"]) == set(many.HEADS)
    desk_1 = summary["sensors"]["desk-1"]
    assert desk_1["head"] == "desk-1" and desk_1["measured_sem"]["Y"] == pytest.approx(0.05)
    assert desk_1["measured"]["Y"] == pytest.approx(many.TUNE_XYZ[2, 1, 1])
    assert summary["sensors"]["desk-2"]["target"] == {"E": 300.0, "E_min": True}
    html = (folder / "report.html").read_text(encoding="utf-8")
    assert 'id="virtual-banner"' in html and "measured Y (lx) (VIRTUAL)" in html
    table = html[html.index('<table id="final-levels">'):]
    table = table[:table.index("</table>")]
    assert "<td>312</td>" in table and "<td>650</td>" in table
    assert write_tune_report(path, run, tmp_path / "again").parent.joinpath(
        "summary.json").read_bytes() == (folder / "summary.json").read_bytes()


def test_a_real_tune_is_not_labelled_virtual_and_a_campaign_run_is_refused(tmp_path):
    path, run = _store(tmp_path, virtual=False)
    page = write_lighting_tune_report(path, run, tmp_path / "r")
    html = page.read_text(encoding="utf-8")
    assert "virtual-banner" not in html and "VIRTUAL" not in html
    with pytest.raises(InputError, match="run 1 is a campaign run, not a tune of several"):
        load_lighting_tune(path, 1)
