import json

import numpy as np
import pytest

from rig.report import write_report
from rig.report.data import load_report_data
from rig.report.summary import fixed_floats, summary_json
from rig.store.readers import meter_frame, simulated_frame
from rig.store.store import Store
from sim.colour.tolerance import classify


def test_summary_json_is_byte_for_byte_the_same_on_a_rerun(lab_store, tmp_path):
    path, grid, char = lab_store
    first = write_report(path, grid, char, tmp_path / "a").with_name("summary.json")
    second = write_report(path, grid, None, tmp_path / "b").with_name("summary.json")
    assert first.read_bytes() == second.read_bytes()
    assert json.loads(first.read_text())["virtual"] is True


def colour_science_delta_E(path, grid: int, char: int):
    """The run's patterns (levels) and their ΔE*ab and ΔE00, measured against simulated, by
    colour-science alone from the stored XYZ: each colour relative (Y = 1), white D65, the
    report's convention (docs/report.md), none of rig's comparison code."""
    import colour

    with Store(path) as store:
        measured = meter_frame(store, grid)
        simulated = simulated_frame(store, grid, char)
    rows = measured[measured["kind"] == "pattern"].merge(
        simulated[["step_index", "X", "Y", "Z"]], on="step_index", suffixes=("", "_sim"))
    D65 = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]

    def Lab(XYZ):
        return colour.XYZ_to_Lab(XYZ / XYZ[:, 1:2], D65)

    a = Lab(rows[["X_sim", "Y_sim", "Z_sim"]].to_numpy())
    b = Lab(rows[["X", "Y", "Z"]].to_numpy())
    return (rows, colour.delta_E(a, b, method="CIE 1976"),
            colour.delta_E(a, b, method="CIE 2000"))


def test_counts_and_breakdown_agree_with_an_independent_comparison(written_report):
    page, (path, grid, char) = written_report
    summary = json.loads(page.with_name("summary.json").read_text())
    patterns, dE, dE00 = colour_science_delta_E(path, grid, char)
    assert summary["n"] == dE.size == 81
    assert summary["excluded"]["reference readings"] == 6
    counts = np.bincount(classify(dE), minlength=9)
    assert [c["count"] for c in summary["classes"]["cie1976"]] == counts.tolist()
    assert sum(c["count"] for c in summary["classes"]["ciede2000"]) == 81
    assert summary["delta_e"]["cie1976"]["max"] == pytest.approx(dE.max(), rel=1e-5)
    assert summary["delta_e"]["ciede2000"]["median"] == pytest.approx(np.median(dE00),
                                                                      rel=1e-5)
    for channel in "RGBY":
        rows = summary["by_channel_level"][channel]
        assert [r["level"] for r in rows] == [100, 550, 1000]
        assert [r["n"] for r in rows] == [27, 27, 27]
        at_1000 = patterns[f"level_{channel}"].to_numpy() == 1000
        assert rows[2]["cie1976"]["mean"] == pytest.approx(dE[at_1000].mean(), rel=1e-5)
    drift = summary["reference_drift"]
    assert drift["n"] == 6 and drift["levels"] == [550, 550, 550, 550]
    assert summary["grid_run"]["campaign_name"] == "grid-small"
    assert summary["grid_run"]["measured_by"].startswith("VIRTUAL")
    assert summary["characterization_run"]["run_id"] == char


def test_the_illuminance_error_and_delta_uv_beside_delta_e_are_colour_sciences(
        written_report):
    """What ΔE*ab at Y = 100 cannot see: simulated / measured − 1 (%) and Δu'v' (CIE 1976,
    colour-science's u'v'), in the summary, per ΔE*ab class and on the page."""
    import colour

    page, (path, grid, char) = written_report
    summary = json.loads(page.with_name("summary.json").read_text())
    patterns, dE, _ = colour_science_delta_E(path, grid, char)
    simulated = patterns[["X_sim", "Y_sim", "Z_sim"]].to_numpy()
    measured = patterns[["X", "Y", "Z"]].to_numpy()
    error = 100 * (simulated[:, 1] / measured[:, 1] - 1)
    uv = [colour.xy_to_Luv_uv(colour.XYZ_to_xy(x)) for x in (simulated, measured)]
    duv = np.linalg.norm(uv[0] - uv[1], axis=-1)
    e = summary["illuminance_error_percent"]
    assert (e["mean"], e["min"], e["max"]) == pytest.approx(
        (error.mean(), error.min(), error.max()), rel=1e-5)
    assert summary["delta_uv"]["max"] == pytest.approx(duv.max(), rel=1e-5)
    classes = classify(dE)
    for k, row in enumerate(summary["classes"]["cie1976"]):
        if row["count"]:
            assert row["illuminance_error_percent"]["mean"] == pytest.approx(
                error[classes == k].mean(), rel=1e-5)
            assert row["delta_uv"]["mean"] == pytest.approx(duv[classes == k].mean(), rel=1e-5)
        else:
            assert row["illuminance_error_percent"]["mean"] is None
    html = page.read_text()
    assert 'id="brightness"' in html and "Δu'v' mean" in html


def test_region_in_the_summary_holds_on_the_data(written_report):
    page, (path, grid, char) = written_report
    found = json.loads(page.with_name("summary.json").read_text())["region_within_B"]["found"]
    data = load_report_data(path, grid, char)
    inside = np.ones(len(data.levels), dtype=bool)
    for c in found["constraints"]:
        column = data.levels[:, "RGBY".index(c["channel"])]
        inside &= (column >= (c["min"] or 0)) & (column <= (c["max"] or 10**6))
    assert inside.sum() == found["patterns"]
    assert np.mean(data.delta_E_1976[inside] <= 6.5) >= 0.99


def test_fixed_float_formatting():
    assert fixed_floats({"a": 0.123456789, "b": float("nan"), "c": np.float64(2.0),
                         "d": [np.int64(3), True]}) == {"a": 0.123457, "b": None, "c": 2.0,
                                                        "d": [3, True]}
    assert summary_json({"b": 1.0, "a": 1e-9}) == '{\n  "a": 1e-09,\n  "b": 1.0\n}\n'
