import json

import numpy as np
import pandas as pd
import pytest

from rig.io.tables import read_xyz_csv, write_csv
from sim.colour.difference import XYZ_to_Lab, delta_E


def write_xyz(path, ids, XYZ):
    write_csv(pd.DataFrame({"pattern": ids, "X": XYZ[:, 0], "Y": XYZ[:, 1], "Z": XYZ[:, 2]}), path)
    return path


def test_written_tables_read_back_bit_identical(tmp_path):
    import colour  # noqa: F401  (its import sets numpy's legacy print options)

    XYZ = np.random.default_rng(8).uniform(0, 100, (500, 3))
    frame = read_xyz_csv(write_xyz(tmp_path / "x.csv", [f"p{i}" for i in range(500)], XYZ))
    np.testing.assert_array_equal(frame.to_numpy(), XYZ)


@pytest.fixture
def pair(tmp_path):
    rng = np.random.default_rng(5)
    ids = [f"p{i}" for i in range(200)]
    simulated = rng.uniform(10, 90, (200, 3))
    measured = simulated * rng.normal(1, 0.02, (200, 3)) * 3.7  # meter in lx: other scale
    a = write_xyz(tmp_path / "sim.csv", ids, simulated)
    # the meter file lists the patterns in another order
    order = rng.permutation(200)
    b = write_xyz(tmp_path / "meter.csv", [ids[i] for i in order], measured[order])
    return a, b, simulated, measured


def test_json_summary_matches_an_independent_computation(pair, rig):
    a, b, simulated, measured = pair
    status, out, _ = rig("compare", a, b, "--json")
    assert status == 0
    summary = json.loads(out)
    assert summary["n"] == 200
    expected = delta_E(XYZ_to_Lab(simulated / simulated[:, 1:2] * 100),
                       XYZ_to_Lab(measured / measured[:, 1:2] * 100), "cie1976")
    assert summary["delta_e"]["cie1976"]["max"] == pytest.approx(expected.max(), rel=1e-12)
    assert summary["delta_e"]["cie1976"]["median"] == pytest.approx(np.median(expected))
    names = [c["name"] for c in summary["classes"]]
    assert names[0] == "indiscernible" and names[-1] == "beyond D" and len(names) == 9
    assert {"name", "lo", "hi", "count", "fraction"} <= set(summary["classes"][0])
    assert sum(c["count"] for c in summary["classes"]) == 200


def test_text_output_and_per_pattern_csv(pair, rig, tmp_path):
    a, b, *_ = pair
    out_path = tmp_path / "per.csv"
    status, out, _ = rig("compare", a, b, "--out", out_path)
    assert status == 0
    assert "200 patterns, relative (Y = 100), white D65" in out
    assert "indiscernible" in out and "beyond D" in out
    per = pd.read_csv(out_path)
    assert list(per.columns) == ["pattern", "delta_e_cie1976", "delta_e_ciede2000", "class",
                                 "illuminance_error_percent", "delta_uv"]
    assert len(per) == 200
    assert "E error (A/B - 1)" in out and "Δu'v'" in out and "E error %" in out


def test_a_pattern_30_percent_too_dark_scores_0_but_its_illuminance_error_shows(tmp_path, rig):
    """Relative ΔE*ab cannot see brightness; the illuminance error and Δu'v' beside it are
    checked against colour-science's u'v' per pattern, per class and in the summary."""
    import colour

    measured = np.array([[41.24, 35.0, 30.1], [20.0, 21.0, 25.0], [30.0, 30.0, 30.0]])
    simulated = measured * np.array([[0.7], [1.0], [1.0]])
    simulated[2] = [33.0, 30.0, 27.0]  # another chromaticity, the same Y
    a = write_xyz(tmp_path / "a.csv", ["dark", "same", "shifted"], simulated)
    b = write_xyz(tmp_path / "b.csv", ["dark", "same", "shifted"], measured)
    out_path = tmp_path / "per.csv"
    status, out, _ = rig("compare", a, b, "--json", "--out", out_path)
    assert status == 0
    summary = json.loads(out)
    per = pd.read_csv(out_path).set_index("pattern")
    assert per.loc["dark", "delta_e_cie1976"] == pytest.approx(0.0, abs=1e-9)
    assert per.loc["dark", "illuminance_error_percent"] == pytest.approx(-30.0, abs=1e-9)
    assert per.loc["same", "illuminance_error_percent"] == pytest.approx(0.0, abs=1e-9)
    uv = colour.xy_to_Luv_uv(colour.XYZ_to_xy(np.stack([simulated[2], measured[2]])))
    assert per.loc["shifted", "delta_uv"] == pytest.approx(float(np.linalg.norm(uv[0] - uv[1])),
                                                           rel=1e-9)
    assert per.loc["dark", "delta_uv"] == pytest.approx(0.0, abs=1e-12)
    e = summary["illuminance_error_percent"]
    assert (e["min"], e["max"], e["mean"]) == pytest.approx((-30.0, 0.0, -10.0), abs=1e-9)
    assert summary["delta_uv"]["max"] == pytest.approx(per.loc["shifted", "delta_uv"], rel=1e-9)
    indiscernible = summary["classes"][0]
    assert indiscernible["count"] == 2  # dark and same: ΔE*ab 0
    assert indiscernible["illuminance_error_percent"]["mean"] == pytest.approx(-15.0, abs=1e-9)
    assert indiscernible["illuminance_error_percent"]["min"] == pytest.approx(-30.0, abs=1e-9)


def test_absolute_white_counts_brightness(pair, rig):
    a, *_ = pair
    _, out, _ = rig("compare", a, a, "--json")
    assert json.loads(out)["delta_e"]["cie1976"]["max"] == 0.0
    status, out, _ = rig("compare", a, pair[1], "--json", "--absolute-white", "100")
    assert status == 0
    assert json.loads(out)["delta_e"]["cie1976"]["median"] > 20  # 3.7x brighter


def test_pattern_ids_that_do_not_match(tmp_path, rig):
    XYZ = np.ones((3, 3)) * 20
    a = write_xyz(tmp_path / "a.csv", ["p1", "p2", "p3"], XYZ)
    b = write_xyz(tmp_path / "b.csv", ["p1", "p2", "q9"], XYZ)
    status, _, err = rig("compare", a, b)
    assert status == 2
    assert f"{a}: column 'pattern': 'p3' not in {b}" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("content, message", [
    ("pattern,X,Y\np1,1,2\n", "missing column(s) 'Z'"),
    ("pattern,X,Y,Z\np1,1,2,x\n", "line 2, column 'Z': 'x' is not a number"),
    ("pattern,X,Y,Z\np1,1,2,3\np1,1,2,3\n", "line 3, column 'pattern': 'p1' appears twice"),
    ("pattern,X,Y,Z\np1,1,0,3\n", "pattern 'p1': Y = 0; relative colour needs Y > 0"),
    ("pattern,X,Y,Z\n", "no rows after the header"),
    ("pattern,X,Y,Z\np1,95,100,108,5\n", "line 2: 5 fields, but the header has 4"),
    ("pattern,X,Y,Z\n\np1,95,100\n", "line 3: 3 fields, but the header has 4"),
    ("pattern,X,Y,Y\np1,1,2,3\n", "column name(s) 'Y' appear more than once"),
])
def test_bad_colour_tables(tmp_path, rig, content, message):
    bad = tmp_path / "bad.csv"
    bad.write_text(content)
    status, _, err = rig("compare", bad, bad)
    assert status == 2
    assert message in err and str(bad) in err
    assert len(err.strip().splitlines()) == 1
