import json
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
QUICK = str(ROOT / "campaigns" / "quick.toml")


@pytest.fixture(scope="module")
def lab_db(tmp_path_factory):
    from rig.cli import main

    db = tmp_path_factory.mktemp("cli") / "lab.sqlite"
    assert main(["run", str(ROOT / "fixtures" / "campaigns" / "characterize-small.toml"),
                 "--db", str(db)]) == 0
    assert main(["run", QUICK, "--rig", "virtual", "--db", str(db)]) == 0
    return db


def test_runs_lists_both_runs_as_virtual(lab_db, rig):
    status, out, _ = rig("runs", "--db", lab_db, "--json")
    runs = json.loads(out)
    assert status == 0 and [r["campaign"] for r in runs] == ["characterize-small", "quick"]
    assert all(r["virtual"] and r["status"] == "completed" for r in runs)
    assert runs[1]["steps"] == runs[1]["plan_steps"] == 81
    assert "EMULATED" in runs[1]["devices"]["meter"]
    status, out, _ = rig("runs", "--db", lab_db)
    assert "VIRTUAL (simulated instruments)" in out


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_export_writes_the_run(lab_db, rig, tmp_path, fmt):
    out = tmp_path / f"run2.{fmt}"
    status, text, _ = rig("export", "--db", lab_db, "--run", 2, "--format", fmt, "--out", out)
    assert status == 0 and str(out) in text
    frame = pd.read_csv(out) if fmt == "csv" else pd.read_parquet(out)
    assert len(frame) == 81 and frame["virtual"].all()


def test_simulate_then_compare(lab_db, rig):
    status, out, _ = rig("simulate", "--db", lab_db, "--run", 2, "--characterization", 1)
    assert status == 0 and "simulated XYZ of 81 steps" in out
    status, out, _ = rig("compare", "--db", lab_db, "--run", 2, "--characterization", 1)
    assert status == 0 and "81 patterns" in out and "VIRTUAL lab" in out


@pytest.mark.parametrize("args, message", [
    (["run", QUICK, "--db", "x.sqlite", "--faults", "lamp=no-reply@1"],
     "DEVICE one of dimmer, meter, spectrometer"),
    (["run", QUICK, "--db", "x.sqlite", "--rig", "nowhere.toml"],
     "not a built-in rig"),
    (["run", "nowhere.toml", "--db", "x.sqlite"], "nowhere.toml: no such file"),
    (["simulate", "--db", "none.sqlite", "--run", "2", "--characterization", "1"],
     "no such store"),
    (["compare", "--db", "none.sqlite", "--run", "2"], "--characterization CHAR_RUN"),
])
def test_bad_arguments_exit_2_with_one_line(rig, tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    status, _, err = rig(*args)
    assert status == 2 and message in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("command", [
    ["simulate", "--run", "9", "--characterization", "1"],
    ["compare", "--run", "9", "--characterization", "1"],
    ["export", "--run", "9"],
])
def test_an_unknown_run_is_bad_input(lab_db, rig, command):
    status, _, err = rig(command[0], "--db", lab_db, *command[1:])
    assert status == 2 and "no run 9 (runs here: 1, 2)" in err


def test_a_characterisation_run_cannot_be_compared_without_simulation(lab_db, rig):
    status, _, err = rig("compare", "--db", lab_db, "--run", 1, "--characterization", 1)
    assert status == 2 and len(err.strip().splitlines()) == 1
    assert "run 1: not simulated from run 1 yet; run rig simulate --run 1" in err


def test_resume_of_a_completed_store_says_so(lab_db, rig):
    status, _, err = rig("resume", "--db", lab_db)
    assert status == 1 and "nothing to resume" in err


def test_export_of_the_simulated_stream(lab_db, rig, tmp_path):
    rig("simulate", "--db", lab_db, "--run", 2, "--characterization", 1)
    out = tmp_path / "simulated.csv"
    status, _, err = rig("export", "--db", lab_db, "--run", 2, "--stream", "simulated",
                         "--characterization", 1, "--format", "csv", "--out", out)
    assert status == 0, err
    frame = pd.read_csv(out)
    assert len(frame) == 81 and frame["virtual"].all() and frame["characterization_run"].eq(1).all()
    assert list(frame.columns[:8]) == ["virtual", "step_index", "characterization_run", "kind",
                                       "level_R", "level_G", "level_B", "level_Y"]
    assert (frame["Y"] > 0).all()
    status, _, err = rig("export", "--db", lab_db, "--run", 2, "--stream", "simulated",
                         "--out", tmp_path / "x.csv")
    assert status == 2 and "needs --characterization" in err


def test_export_chooses_a_stream_of_a_two_stream_run(rig, tmp_path):
    import shutil

    from rig.store.migrate import upgrade_store

    db = tmp_path / "lab.sqlite"
    shutil.copy(ROOT / "fixtures" / "stores" / "schema-v1.sqlite", db)
    upgrade_store(db)
    status, _, err = rig("export", "--db", db, "--run", 2, "--out", tmp_path / "x.csv")
    assert status == 2 and "choose one with --stream (meter, spectrometer, tune, simulated)" in err
    for stream, columns in (("meter", "Ev_lx"), ("spectrometer", "780")):
        out = tmp_path / f"{stream}.parquet"
        status, _, err = rig("export", "--db", db, "--run", 2, "--stream", stream, "--out", out)
        assert status == 0 and columns in pd.read_parquet(out).columns and len(
            pd.read_parquet(out)) == 19


def test_csv_cells_a_spreadsheet_would_run_are_neutralised(tmp_path):
    from rig.io.tables import write_csv

    frame = pd.DataFrame({"name": ["=cmd|'/c calc'!A1", "+1", "-x", "@SUM(A1)", "plain"],
                          "value": [-1.5, 2.0, 3.0, 4.0, 5.0]})
    write_csv(frame, tmp_path / "out.csv")
    back = pd.read_csv(tmp_path / "out.csv")
    assert back["name"].tolist() == ["'=cmd|'/c calc'!A1", "'+1", "'-x", "'@SUM(A1)", "plain"]
    assert back["value"].tolist() == [-1.5, 2.0, 3.0, 4.0, 5.0]  # numbers stay numbers
