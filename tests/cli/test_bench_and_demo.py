import json

import pandas as pd


def test_bench_colour_prints_every_row_with_its_error(rig):
    status, out, _ = rig("bench", "colour", "--json", "--repeats", "1",
                         "--reference-patterns", "300")
    assert status == 0
    rows = json.loads(out)["rows"]
    methods = [r["method"] for r in rows]
    assert methods[0].startswith("colour-science loop")
    for step in (1, 5, 10):
        for dtype in ("float64", "float32"):
            assert f"vectorised, {step} nm, {dtype}" in methods
    by_method = {r["method"]: r for r in rows}
    exact = by_method["vectorised, 1 nm, float64"]
    assert exact["patterns"] == 10_000
    assert exact["max_abs_dXYZ"] < 1e-9 and exact["max_dE00"] < 1e-9
    assert by_method["vectorised, 1 nm, float32"]["max_dE00"] < 0.01
    # coarser sampling of narrow LEDs costs accuracy: the table must show it
    assert by_method["vectorised, 10 nm, float64"]["max_dE00"] > exact["max_dE00"]


def test_demo_prints_the_tolerance_table_and_writes_results(rig, tmp_path):
    status, out, _ = rig("demo", "--out", tmp_path)
    assert status == 0
    assert "SIMULATED tristimulus meter" in out
    assert "indiscernible" in out and "beyond D" in out
    per = pd.read_csv(tmp_path / "per-pattern.csv")
    assert len(per) == 10_000
    status, out, _ = rig("compare", tmp_path / "simulated.csv",
                         tmp_path / "measured-simulated-meter.csv", "--json")
    assert json.loads(out)["delta_e"]["cie1976"]["max"] == per["delta_e_cie1976"].max()
