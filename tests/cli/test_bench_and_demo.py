import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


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


def _counted(monkeypatch, calls: list, module, name: str):
    """Count the calls of ``module.name`` (and still make them) in ``calls``."""
    real = getattr(module, name)

    def counting(*args, **kwargs):
        calls.append(name)
        return real(*args, **kwargs)

    monkeypatch.setattr(module, name, counting)


@pytest.mark.timeout(600)  # the whole study, renders, photographs and the live page
def test_demo_runs_the_study_on_the_virtual_lab(rig, tmp_path, monkeypatch):
    from importlib import import_module  # (``import rig.x`` would hide the fixture)

    calls = []
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))  # every transport solved
    # every module that holds the name, imported before any is wrapped (or a wrapper
    # would wrap a wrapper)
    holders = [import_module(m) for m in ("rig.analysis.comparison", "rig.commands.demo",
                                          "rig.report.data")]
    _counted(monkeypatch, calls, import_module("rig.analysis.rendering"), "solve_transport")
    for module in holders:
        _counted(monkeypatch, calls, module, "compare_run")
    # every step as the demo runs it, its transports at draft quality (the qualities' own
    # results are tests/render's): the normal and high solves took most of this test's time
    monkeypatch.setattr(holders[1], "RENDER_QUALITY", "draft")
    monkeypatch.setattr(holders[1], "PHOTO_QUALITY", "draft")
    status, out, _ = rig("demo", "--out", tmp_path,
                         "--characterization",
                         ROOT / "fixtures" / "campaigns" / "characterize-small.toml",
                         "--grid", "quick")
    assert status == 0
    # one transport for the renders and the closing image, one for the photographs, and
    # one comparison for the table, the worst and best patterns and the report; then the
    # office's: its room's sensors for the gains, the tune's model (draft), and the image
    # its render and its live page share (the virtual lab's own room is sim's, not counted)
    assert sorted(calls) == ["compare_run"] + ["solve_transport"] * 5
    assert "VIRTUAL lab" in out and "41 steps" in out and "81 steps" in out
    assert "indiscernible" in out and "beyond D" in out
    assert "simulated 81 patterns of run 2" in out
    assert f"report: {tmp_path / 'report' / 'report.html'}" in out
    assert (tmp_path / "report" / "summary.json").exists()
    # it renders the chosen patterns, photographs them with the VIRTUAL camera, and the
    # report sets one against the other
    from PIL import Image

    index = json.loads((tmp_path / "renders" / "index.json").read_text())
    names = [Path(e["png"]).stem for e in index["images"]]
    assert len(names) == 4 and index["virtual"] is True  # the study's two, worst, best
    png = Image.open(tmp_path / "renders" / f"{names[0]}.png")
    assert "VIRTUAL" in png.text["simulated"] and "VIRTUAL" in png.text["spectra"]
    assert sorted(p.stem for p in (tmp_path / "photos").glob("*.tif")) == sorted(names)
    summary = json.loads((tmp_path / "report" / "summary.json").read_text())
    shown = summary["image_comparisons"]["shown"]
    assert [Path(r["render_png"]).stem for r in shown] == names
    for row in shown:
        assert row["comparison"]["virtual"] is True
        assert 0.5 < row["comparison"]["brightness_ratio"] < 1.05
        assert (tmp_path / "report" / "comparisons" / Path(row["render_png"]).stem
                / "delta_e00.png").is_file()
    page = (tmp_path / "report" / "report.html").read_text()
    assert 'id="images"' in page and 'id="image-comparisons"' in page
    # and it ends by rendering the room for one pattern: a PNG and an EXR of XYZ
    assert out.rstrip().splitlines()[-4] == (f"render: {tmp_path / 'lab-room.png'}, XYZ "
                                            f"{tmp_path / 'lab-room.exr'}  (pattern "
                                            "R=600,G=1000,B=1000,Y=1000)")
    one = Image.open(tmp_path / "lab-room.png")
    assert "R=600,G=1000,B=1000,Y=1000" in one.text["pattern"] and "VIRTUAL" in one.text["spectra"]
    assert (tmp_path / "lab-room.exr").stat().st_size > 0
    # and the live page of the room, which the report links (tests/report/test_view.py
    # opens such a page in Chromium)
    assert f"view: {tmp_path / 'view.html'}" in out
    assert (tmp_path / "view.html").stat().st_size > 1_000_000
    assert 'id="view-link" href="../view.html"' in page
    # and the office: its gains against the simulated room, its tune, its render and page
    assert "gains run 3 (VIRTUAL lab (simulated instruments)) against the room virtual-office" \
        in out and "tune run 4: converged" in out
    office = json.loads((tmp_path / "office-report" / "summary.json").read_text())
    assert office["gains"]["summary"]["entries"] == 12 * 4 * 2 * 6 and office["virtual"]
    assert Image.open(tmp_path / "office.png").text["setting"].startswith("L1=")
    assert (tmp_path / "office-view.html").stat().st_size > 1_000_000
    status, out, _ = rig("compare", "--db", tmp_path / "lab.sqlite", "--run", 2,
                         "--characterization", 1, "--json")
    summary = json.loads(out)
    assert status == 0 and summary["n"] == 81
    assert summary["measured_by"] == "VIRTUAL lab (simulated instruments)"
    # the median ΔE*ab, computed here from the stored readings and simulation with
    # colour-science: each colour scaled to Y = 100, D65 (CIE 1931 2°) white at Y = 100
    assert summary["delta_e"]["cie1976"]["median"] == pytest.approx(
        median_delta_E_ab(tmp_path / "lab.sqlite", 2, 1), rel=1e-9)


def median_delta_E_ab(db, grid_run: int, char_run: int) -> float:
    """The median ΔE*ab of run ``grid_run``'s pattern readings against their simulation from
    ``char_run``, by colour-science alone (each XYZ scaled to Y = 100, D65 white)."""
    import colour
    import numpy as np

    from rig.store.readers import meter_frame, simulated_frame
    from rig.store.store import Store

    with Store.existing(db, read_only=True) as store:
        measured = meter_frame(store, grid_run)
        simulated = simulated_frame(store, grid_run, char_run)
    merged = measured[measured["kind"] == "pattern"].merge(
        simulated[["step_index", "X", "Y", "Z"]], on="step_index", suffixes=("", "_sim"))
    assert len(merged) == 81
    white = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]
    Lab = [colour.XYZ_to_Lab(xyz / xyz[:, 1:2], white) for xyz in
           (merged[["X", "Y", "Z"]].to_numpy(), merged[["X_sim", "Y_sim", "Z_sim"]].to_numpy())]
    return float(np.median(colour.delta_E(*Lab, method="CIE 1976")))


def stored_span_s(db, run_id: int) -> tuple[int, float]:
    """(readings, seconds from the first reading's measured_at to the last) of a stored run:
    the store's own clock, apart from the benchmark's timers."""
    from rig.store.readers import meter_frame
    from rig.store.store import Store

    with Store.existing(db, read_only=True) as store:
        frame = meter_frame(store, run_id)
    times = frame["measured_at"]
    return len(frame), (times.max() - times.min()).total_seconds()


def test_bench_campaign_reports_overhead_and_throughput(rig, tmp_path):
    db = tmp_path / "bench.sqlite"
    status, out, _ = rig("bench", "campaign", "--campaign", "quick", "--db", db, "--json")
    result = json.loads(out)
    assert status == 0 and result["status"] == "completed" and result["steps"] == 81
    # what the store holds bounds what the benchmark reports: its 81 readings were taken
    # within the run's time (the store's clock against the benchmark's timer), itself
    # within the whole command's
    readings, span_s = stored_span_s(db, result["run_id"])
    assert readings == result["steps"]
    assert 0 < span_s <= result["run_s"] <= result["total_s"]
    assert 0 < result["device_s"] < result["run_s"]
    # the overhead is the part of the run outside the device calls: neither none nor all
    overhead_s = result["runner_overhead_ms_per_step"] * result["steps"] / 1e3
    assert 0 < overhead_s < result["run_s"]


def test_bench_patterns_writes_every_image_and_reports_its_error(rig):
    status, out, err = rig("bench", "patterns", "--quick", "--size", "32", "--json")
    assert status == 0, err
    result = json.loads(out)
    assert result["patterns"] == result["written"] == 81
    assert result["basis_error"] <= 1e-5  # basis images against the 1 nm spectrum
    assert result["encoder_max_8bit_steps"] <= 1


def test_bench_patterns_needs_the_store_and_the_run_together(rig, tmp_path):
    status, _, err = rig("bench", "patterns", "--db", tmp_path / "x.sqlite")
    assert status == 2 and "--db and --characterization go together" in err


def test_bench_campaign_into_postgresql_runs_sqlite_then_the_server_then_runners_at_once(
        rig, pg_url):
    from tests.stores import count

    status, out, err = rig("bench", "campaign", "--campaign", "quick", "--db", pg_url,
                           "--runners", "2", "--json")
    assert status == 0, err
    result = json.loads(out)
    for backend in ("sqlite", "postgresql"):
        assert result[backend]["status"] == "completed" and result[backend]["steps"] == 81
        assert 0 < result[backend]["device_s"] < result[backend]["run_s"]
    # each backend's run holds its 81 readings within the time reported for it (the store's
    # clock against the benchmark's), and the ratio is of those two runs
    readings, span_s = stored_span_s(pg_url, result["postgresql"]["run_id"])
    assert readings == 81 and 0 < span_s <= result["postgresql"]["run_s"]
    assert result["postgresql_over_sqlite"] * result["sqlite"]["run_s"] >= span_s
    runners = result["concurrent"]["runners"]
    assert [r["status"] for r in runners] == ["completed"] * 2
    assert sorted(r["run_id"] for r in runners) == [2, 3]  # each its own run, at once
    assert count(pg_url, "meter_readings") == 3 * 81 and count(pg_url, "runs") == 3


def test_bench_startup_times_each_lab_command_and_names_what_it_loaded(rig, tmp_path):
    from rig.bench.startup import LAB_COMMANDS

    status, out, err = rig("bench", "startup", "--repeats", "1", "--json")
    assert status == 0, err
    rows = json.loads(out)["rows"]
    assert [r["command"] for r in rows] == [f"rig {c} --help" for c in LAB_COMMANDS]
    assert all(0 < r["min_s"] <= r["median_s"] and r["heavy"] == [] for r in rows)
    # another checkout's package is timed too, and one that is none is refused
    status, _, err = rig("bench", "startup", "--tree", tmp_path)
    assert status == 2 and f"--tree {tmp_path}: not a checkout (no rig/cli.py in it)" in err
