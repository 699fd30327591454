"""Every command that takes ``--db`` works with a PostgreSQL URL, and gives what it gives
with an SQLite file: the same campaigns on the virtual lab (same seed) into both."""

import json
from pathlib import Path

import pandas as pd
import pytest

from tests.conftest import postgres_server

ROOT = Path(__file__).resolve().parents[2]
CHAR = ROOT / "fixtures" / "campaigns" / "characterize-small.toml"
QUICK = ROOT / "campaigns" / "quick.toml"
pytestmark = pytest.mark.usefixtures("pg_server")  # skipped, with the reason, without one


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    from rig.cli import main

    pg = postgres_server().new_database()
    sqlite = tmp_path_factory.mktemp("both") / "lab.sqlite"
    for db in (sqlite, pg):
        assert main(["run", str(CHAR), "--db", str(db)]) == 0
        assert main(["run", str(QUICK), "--rig", "virtual", "--db", str(db)]) == 0
    return sqlite, pg


def test_runs_lists_the_same_runs(stores, rig):
    listed = []
    for db in stores:
        status, out, _ = rig("runs", "--db", db, "--json")
        assert status == 0
        listed.append([{k: v for k, v in r.items() if k != "started_at"}
                       for r in json.loads(out)])
    assert listed[0] == listed[1] and [r["steps"] for r in listed[1]] == [41, 81]


@pytest.mark.parametrize("stream,run", [("meter", 2), ("spectrometer", 1)])
def test_export_gives_the_same_readings(stores, rig, tmp_path, stream, run):
    frames = []
    for i, db in enumerate(stores):
        out = tmp_path / f"{i}.csv"
        status, _, err = rig("export", "--db", db, "--run", run, "--stream", stream,
                             "--format", "csv", "--out", out)
        assert status == 0, err
        frames.append(pd.read_csv(out).drop(columns=["measured_at"]))
    pd.testing.assert_frame_equal(frames[0], frames[1], check_exact=True)
    status, _, _ = rig("export", "--db", stores[1], "--run", run, "--stream", stream,
                       "--out", tmp_path / "run.parquet")
    assert status == 0 and len(pd.read_parquet(tmp_path / "run.parquet")) == len(frames[1])


def test_simulate_compare_and_report(stores, rig, tmp_path):
    results = []
    for db in stores:
        status, out, err = rig("simulate", "--db", db, "--run", 2, "--characterization", 1)
        assert status == 0 and "simulated XYZ of 81 steps" in out, err
        status, out, err = rig("compare", "--db", db, "--run", 2, "--characterization", 1,
                               "--json")
        assert status == 0, err
        results.append(json.loads(out))
    assert results[0] == results[1] and results[1]["n"] == 81
    status, out, err = rig("report", "--db", stores[1], "--run", 2, "--out", tmp_path)
    assert status == 0, err
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["n"] == 81 and (tmp_path / "report.html").is_file()


def test_resume_upgrade_and_an_unknown_run_answer_as_on_sqlite(stores, rig):
    for db in stores:
        status, _, err = rig("resume", "--db", db)
        assert status == 1 and "every run is completed" in err
        status, out, _ = rig("store", "upgrade", "--db", db)
        assert status == 0 and "nothing to do" in out
        status, _, err = rig("export", "--db", db, "--run", 9, "--format", "csv",
                             "--out", "/dev/null")
        assert status == 2 and "no run 9 (runs here: 1, 2)" in err


def test_renders_come_out_the_same_from_either_store(stores, rig, transport_cache, tmp_path):
    """rig illuminance, rig render and rig render --run read the characterisation (and the
    grid run) from a PostgreSQL store as from an SQLite file."""
    scene = ROOT / "fixtures" / "scenes" / "virtual-lab-room.toml"
    common = ("--quality", "draft", "--cache", transport_cache)
    sensors, indexes = [], []
    for name, db in zip(("sqlite", "postgresql"), stores, strict=True):
        status, out, err = rig("illuminance", scene, "--db", db, "--characterization", 1,
                               "--pattern", "R=300,G=1000,B=500,Y=800", "--json", *common)
        assert status == 0, err
        sensors.append([s["illuminance_lx"] for s in json.loads(out)["sensors"]])
        status, _, err = rig("render", scene, "--db", db, "--run", 2, "--characterization", 1,
                             "--patterns", "study;R=100,G=100,B=100,Y=100", "--out",
                             tmp_path / name, *common)
        assert status == 0, err
        index = json.loads((tmp_path / name / "index.json").read_text())
        indexes.append([(e["pattern"], e["mean_Y_cd_m2"]) for e in index["images"]])
    assert sensors[0] == pytest.approx(sensors[1], rel=1e-12) and min(sensors[0]) > 0
    assert indexes[0] == indexes[1] and len(indexes[0]) == 3
