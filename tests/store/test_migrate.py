"""Stores written by schema 1 and 2 (kept as fixtures/stores/schema-v1.sqlite and
schema-v2.sqlite) are refused until ``rig store upgrade`` migrates them; afterwards they
open, read and record as a new one (a tune run too)."""

import hashlib
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from rig.campaign.plan import Step
from rig.errors import NotAStoreError, StoreError
from rig.store.readers import meter_frame, simulated_frame, spectra_frame
from rig.store.schema import SCHEMA_VERSION
from rig.store.store import Store
from tests.store.events import meter_data

V1 = Path(__file__).resolve().parents[2] / "fixtures" / "stores" / "schema-v1.sqlite"
V2 = V1.with_name("schema-v2.sqlite")


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture
def v1(tmp_path):
    path = tmp_path / "lab.sqlite"
    shutil.copy(V1, path)
    return path


def raw_v1_spectra(path: Path) -> np.ndarray:
    with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
        blobs = [r[0] for r in db.execute("SELECT spectral_values FROM spectra WHERE run_id = 1 "
                                          "ORDER BY step_index, repeat")]
    return np.frombuffer(b"".join(blobs), dtype="<f8").reshape(len(blobs), -1)


def test_an_old_store_is_refused_with_the_command_that_upgrades_it(v1, rig):
    before = digest(v1)
    with pytest.raises(NotAStoreError, match=f"schema version 1, older than the version "
                       f"{SCHEMA_VERSION}.*rig store upgrade --db {v1}"):
        Store(v1)
    code, _, err = rig("runs", "--db", v1)
    assert code == 2 and "rig store upgrade" in err
    assert digest(v1) == before  # refused without a write


def test_upgrade_keeps_a_backup_and_every_reading(v1, rig):
    original = digest(v1)
    expected_spectra = raw_v1_spectra(v1)
    code, out, _ = rig("store", "upgrade", "--db", v1)
    assert code == 0 and f"from schema version 1 to {SCHEMA_VERSION}" in out
    backup = v1.with_name("lab.sqlite.v1.bak")
    assert backup.is_file() and raw_v1_spectra(backup).tobytes() == expected_spectra.tobytes()
    assert digest(v1) != original
    with Store(v1) as store:
        assert [r.campaign_name for r in store.runs()] == ["characterize-small", "replay"]
        levels, _, values = store.spectra_array(1)
        assert values.tobytes() == expected_spectra.tobytes() and len(levels) == 41
        readings = meter_frame(store, 2)
        spectra = spectra_frame(store, 2)
        simulated = simulated_frame(store, 2, 1)
        descriptor = store.descriptors(2)
        migrations = store.rows("SELECT from_version, to_version FROM migrations")[1]
    assert len(readings) == 19 and readings["battery_low"].isna().all()
    assert spectra["averages"].isna().all() and spectra["saturated"].isna().all()
    assert len(simulated) == 19 and np.isfinite(simulated[["X", "Y", "Z"]].to_numpy()).all()
    assert descriptor["meter"]["battery_low"]["nullable"] is True
    assert "schema version 2" in descriptor["spectrometer"]["averages"]["note"]
    assert migrations == [(1, 2), (2, 3), (3, 4)]
    code, out, _ = rig("compare", "--db", v1, "--run", 2, "--characterization", 1, "--json")
    assert code == 0 and '"n": 16' in out


def test_an_upgraded_store_records_new_readings(v1):
    from rig.store.migrate import upgrade_store

    upgrade_store(v1)
    with Store(v1) as store:
        store.finish_run(2, "interrupted", "test") if store.run(2).status == "running" else None
        store.resume_run(2) if store.run(2).status != "completed" else None
        run_id = store.start_run(campaign_name="more", campaign_toml="", rig_toml="",
                                 streams=("meter",), virtual=True)
        assert store.record_event(run_id, "meter", Step(0, "pattern", (1, 1, 1, 1), 0),
                                  meter_data(battery_low=True))
        assert bool(meter_frame(store, run_id)["battery_low"].iloc[0]) is True


def test_a_second_upgrade_does_nothing(v1, rig):
    assert rig("store", "upgrade", "--db", v1)[0] == 0
    after = digest(v1)
    code, out, _ = rig("store", "upgrade", "--db", v1)
    assert code == 0 and "nothing to do" in out and digest(v1) == after


def test_upgrade_refuses_what_is_not_a_store(tmp_path, rig):
    foreign = tmp_path / "x.sqlite"
    with sqlite3.connect(foreign) as db:
        db.execute("CREATE TABLE t (x)")
    before = digest(foreign)
    code, _, err = rig("store", "upgrade", "--db", foreign)
    assert code == 2 and "not a spectral-rig store" in err and digest(foreign) == before
    assert rig("store", "upgrade", "--db", tmp_path / "none.sqlite")[0] == 2


def test_a_schema_2_store_upgrades_to_hold_tune_runs(tmp_path, rig):
    from rig.store.schema import TUNE_DATA_KEYS

    path = tmp_path / "v2.sqlite"
    shutil.copy(V2, path)
    with pytest.raises(NotAStoreError, match="schema version 2"):
        Store(path)
    with sqlite3.connect(f"file:{V2}?mode=ro", uri=True) as db:
        before = db.execute("SELECT * FROM descriptors ORDER BY run_id, stream").fetchall()
        readings = db.execute("SELECT * FROM meter_readings ORDER BY step_index").fetchall()
    code, out, _ = rig("store", "upgrade", "--db", path)
    assert code == 0 and f"from schema version 2 to {SCHEMA_VERSION}" in out
    assert path.with_name("v2.sqlite.v2.bak").is_file()
    with sqlite3.connect(path) as db:
        assert db.execute("SELECT * FROM descriptors ORDER BY run_id, stream").fetchall() \
            == before
        upgraded = db.execute("SELECT * FROM meter_readings ORDER BY step_index").fetchall()
    # every column kept as it was, version 4's head ('') and setting (NULL) after them
    assert [row[:-2] for row in upgraded] == readings
    assert {row[-2:] for row in upgraded} == {("", None)}
    with Store(path) as store:
        assert [r.run_kind for r in store.runs()] == ["campaign", "campaign"]
        assert store.rows("SELECT from_version, to_version FROM migrations")[1] == [(2, 3),
                                                                                 (3, 4)]
        run_id = store.start_run(campaign_name="tune", campaign_toml="", rig_toml="",
                                 streams=("meter", "tune"), virtual=True, run_kind="tune")
        data = {k: ("model" if k == "phase" else 1.0) for k in TUNE_DATA_KEYS}
        assert store.record_event(run_id, "tune", Step(0, "pattern", (1, 1, 1, 1), 0), data)
        assert store.run(run_id).run_kind == "tune"
        assert store.descriptors(run_id)["tune"]["delta_e"]["units"] == "1"


V3 = V1.with_name("schema-v3.sqlite")
EVENT_TABLES = ("meter_readings", "spectra", "tune_steps")


def all_rows(path: Path) -> dict[str, list[tuple]]:
    with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
        tables = [r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = "
                                           "'table' AND name != 'sqlite_sequence'")]
        return {t: db.execute(f"SELECT * FROM {t} ORDER BY rowid").fetchall() for t in tables}


@pytest.mark.parametrize("fixture", [V1, V2, V3])
def test_every_older_store_upgrades_to_4_keeping_every_row_and_column(fixture, tmp_path, rig):
    path = tmp_path / "old.sqlite"
    shutil.copy(fixture, path)
    before = all_rows(fixture)
    code, out, err = rig("store", "upgrade", "--db", path)
    assert code == 0 and f"to {SCHEMA_VERSION};" in out, err
    after = all_rows(path)
    added = {V1: {"migrations", "tune_steps"}, V2: {"tune_steps"}, V3: set()}[fixture]
    assert set(after) == set(before) | added
    for table, rows in before.items():
        if table in EVENT_TABLES:  # the readings as they were, then '' (one head) and NULL
            extra = ("", None) if table == "meter_readings" else (None,)
            if fixture == V1:  # and before them NULL where version 2's columns are
                extra = (None, *extra) if table == "meter_readings" else (None, None, *extra)
            assert [row[:-len(extra)] for row in after[table]] == rows, table
            assert {row[-len(extra):] for row in after[table]} == {extra}
        elif table == "runs":  # version 3's run_kind after them
            assert [row[:len(rows[0])] for row in after[table]] == rows
        elif table == "schema_version":
            assert after[table] == [(SCHEMA_VERSION, rows[0][1])]
        elif table != "migrations" and (table, fixture) != ("descriptors", V1):
            assert after[table] == rows, table  # version 2 rewrote version 1's descriptors
    with sqlite3.connect(path) as db:
        assert db.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
        assert db.execute("PRAGMA foreign_key_check").fetchall() == []


def test_a_schema_3_store_upgrades_to_hold_many_heads(tmp_path, rig):
    from rig.store.readers import heads_frame
    from rig.tune.loop import stored_steps

    path = tmp_path / "v3.sqlite"
    shutil.copy(V3, path)
    with pytest.raises(NotAStoreError, match=f"schema version 3, older than the version "
                       f"{SCHEMA_VERSION}"):
        Store(path)
    code, out, _ = rig("store", "upgrade", "--db", path)
    assert code == 0 and "from schema version 3 to 4" in out
    assert path.with_name("v3.sqlite.v3.bak").is_file()
    with Store(path) as store:
        assert store.rows("SELECT from_version, to_version FROM migrations")[1] == [(3, 4)]
        assert [r.run_kind for r in store.runs()] == ["campaign", "campaign", "tune"]
        tune, meter = stored_steps(store, 3)  # the tune run reads as before
        assert [t["phase"] for t in tune] == ["model", "correction"]
        assert sum(map(len, meter.values())) == 32
        old = heads_frame(store, 2)
        assert len(old) == 19 and set(old["head"]) == {""} and old["setting"].isna().all()
        run_id = store.start_run(campaign_name="gains", campaign_toml="", rig_toml="",
                                 streams=("meter",), virtual=True)
        step = Step(0, "pattern", (1, 0, 0, 0), 0)
        setting = {"L1": {"R": 1, "G": 0, "B": 0, "Y": 0}, "L2": {"W": 9}}
        assert store.record_events(run_id, "meter", step,
                                   [("desk-1", meter_data()), ("desk-2", meter_data(Y=4.0))],
                                   setting=setting) == 2
        frame = heads_frame(store, run_id)
    assert frame["head"].tolist() == ["desk-1", "desk-2"] and frame["L2.W"].tolist() == [9, 9]
    code, out, _ = rig("compare", "--db", path, "--run", 2, "--characterization", 1, "--json")
    assert code == 0 and '"n": 16' in out


def test_a_meter_table_that_schema_3_did_not_make_is_not_rebuilt():
    from rig.store.schema import meter_rebuild_sql

    with pytest.raises(StoreError, match="damaged store: the table meter_readings is not as "
                       "schema 3 made it"):
        meter_rebuild_sql("CREATE TABLE meter_readings (run_id INTEGER, step_index INTEGER)")
