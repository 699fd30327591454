"""The measurement store on both backends (an SQLite file, a real PostgreSQL server): modes,
uniqueness, round trips, refusals."""

import sqlite3
from datetime import UTC, datetime

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from rig.campaign.plan import Step
from rig.errors import InputError, NotAStoreError, StoreError
from rig.store.export import export_run
from rig.store.readers import failures_frame, meter_frame, simulated_frame
from rig.store.schema import SCHEMA_VERSION
from rig.store.store import Store
from tests.store.events import meter_data, spectrum_data
from tests.stores import count, execute


def new_run(store: Store, streams=("meter",), virtual=True) -> int:
    return store.start_run(campaign_name="quick", campaign_toml="name = 'quick'\n",
                           rig_toml="name = 'virtual'\n", streams=streams, virtual=virtual,
                           device_identities={"meter": {"model": "CL-200A", "serial": "42"}},
                           plan_steps=81)


def meter(store: Store, run_id: int, i: int, repeat: int = 0, **extra) -> bool:
    step = Step(i, "pattern", (i, 2 * i, 3 * i, 4 * i), repeat)
    values = dict(X=1 / 3 + i, Y=2.0 + i, Z=3.0 + i, Ev_lx=2.0 + i, cie_x=0.1 * i, cie_y=1 / 7)
    return store.record_event(run_id, "meter", step, meter_data(**(values | extra)))


def test_wal_mode_and_full_sync_on_every_connection(tmp_path):
    path = tmp_path / "s.sqlite"
    with Store(path) as store:
        assert store._db.execute("PRAGMA journal_mode").fetchone() == ("wal",)
        assert store._db.execute("PRAGMA synchronous").fetchone() == (2,)  # FULL
    # WAL is a property of the file: a plain connection sees it too
    assert sqlite3.connect(path).execute("PRAGMA journal_mode").fetchone() == ("wal",)


def test_a_committed_row_is_visible_to_a_second_connection_at_once(db):
    with Store(db) as store:
        run_id = new_run(store)
        assert count(db, "meter_readings") == 0
        meter(store, run_id, 0)
        assert count(db, "meter_readings") == 1  # another connection, at once
        with Store.existing(db, read_only=True) as reader:
            assert reader.done_steps(run_id) == {(0, 0)}


def test_recording_a_step_again_is_a_no_op_but_a_changed_plan_is_an_error(db):
    with Store(db) as store:
        run_id = new_run(store)
        assert meter(store, run_id, 3) is True
        assert meter(store, run_id, 3, X=99.0) is False
        assert meter(store, run_id, 3, repeat=1) is True
        frame = meter_frame(store, run_id)
        assert list(frame["X"]) == [1 / 3 + 3, 1 / 3 + 3]  # the first reading kept
        with pytest.raises(StoreError, match="step 3 repeat 0 is stored as pattern .3, 6, 9, 12."
                           ".*plan has changed"):
            store.record_event(run_id, "meter", Step(3, "pattern", (0, 0, 0, 0), 0),
                               meter_data())


def test_done_steps_needs_every_stream_of_the_run(db):
    with Store(db) as store:
        run_id = new_run(store, streams=("meter", "spectrometer"))
        meter(store, run_id, 0)
        meter(store, run_id, 1)
        store.record_event(run_id, "spectrometer", Step(1, "pattern", (1, 2, 3, 4), 0),
                           spectrum_data(np.ones(3), 380.0, 5.0))
        assert store.done_steps(run_id) == {(1, 0)}
        assert store.done_steps(run_id, "meter") == {(0, 0), (1, 0)}


def test_spectra_round_trip_bit_exactly(db):
    rng = np.random.default_rng(5)
    spectra = rng.normal(size=(4, 401)) * 10.0 ** rng.integers(-300, 300, size=(4, 401))
    spectra[0, :4] = [np.nan, np.inf, -0.0, 5e-324]  # NaN, inf, negative zero, subnormal
    with Store(db) as store:
        run_id = new_run(store, streams=("spectrometer",))
        for i, values in enumerate(spectra):
            store.record_event(run_id, "spectrometer", Step(i, "pattern", (i, 0, 0, 0), 0),
                               spectrum_data(values, integration_time_s=0.25))
        levels, wavelength_nm, values = store.spectra_array(run_id)
    assert values.tobytes() == spectra.tobytes()
    assert np.array_equal(wavelength_nm, np.arange(380.0, 781.0))
    assert levels.tolist() == [[i, 0, 0, 0] for i in range(4)]


def test_meter_export_round_trips_through_csv_and_parquet(db, tmp_path):
    with Store(db) as store:
        run_id = new_run(store)
        for i in range(5):
            meter(store, run_id, i, raw_frames=f"frame, {i}\n\"quoted\"")
        meter(store, run_id, 5, error_code="5", low_luminance=True, battery_low=True)
        expected = meter_frame(store, run_id)
        csv_path = export_run(store, run_id, tmp_path / "m.csv", "csv")
        parquet_path = export_run(store, run_id, tmp_path / "m.parquet")
    expected.insert(0, "virtual", True)
    text = {"kind": object, "error_code": object, "raw_frames": object,  # pandas 3 reads str
            "head": object, "setting": object}
    back = pd.read_parquet(parquet_path).astype(text)
    pd.testing.assert_frame_equal(back, expected)
    assert b"CL-200A" in pq.read_schema(parquet_path).metadata[b"spectral_rig.run"]
    back = pd.read_csv(csv_path, dtype=text)
    back["measured_at"] = pd.to_datetime(back["measured_at"], utc=True)
    for column in ("raw_frames", "head", "setting"):  # CSV has no empty string nor None
        expected[column] = expected[column].replace({"": np.nan, None: np.nan})
    for flag in ("low_luminance", "battery_low"):
        expected[flag] = expected[flag].astype(bool)
    pd.testing.assert_frame_equal(back, expected, check_dtype=False, check_exact=True)
    assert back["error_code"].iloc[5] == "5" and back["battery_low"].iloc[5]


def test_spectra_export_has_one_column_per_wavelength(db, tmp_path):
    spectra = np.arange(12, dtype=np.float64).reshape(3, 4) / 7
    with Store(db) as store:
        run_id = new_run(store, streams=("spectrometer",))
        for i, values in enumerate(spectra):
            store.record_event(run_id, "spectrometer", Step(i, "pattern", (0, i, 0, 0), 0),
                               spectrum_data(values, 380.0, 0.5))
        csv_path = export_run(store, run_id, tmp_path / "s.csv", format="csv")
        parquet_path = export_run(store, run_id, tmp_path / "s.parquet")
    for back in (pd.read_csv(csv_path),
                 pd.read_parquet(parquet_path)):
        assert list(back.columns[-4:]) == ["380", "380.5", "381", "381.5"]
        assert np.array_equal(back[["380", "380.5", "381", "381.5"]].to_numpy(), spectra)
        assert back["level_G"].tolist() == [0, 1, 2]


def test_run_record_lifecycle_and_log(db):
    with Store(db) as store:
        run_id = new_run(store, virtual=False)
        record = store.run(run_id)
        assert (record.status, record.virtual, record.plan_steps) == ("running", False, 81)
        assert record.device_identities["meter"]["serial"] == "42"
        assert record.started_at.tzinfo is not None and record.stopped_at is None
        store.finish_run(run_id, "interrupted", "Ctrl-C")
        with pytest.raises(StoreError, match="run 1 is interrupted; resume_run"):
            meter(store, run_id, 0)
        with pytest.raises(StoreError, match="not running .status interrupted"):
            store.finish_run(run_id, "completed")
        store.resume_run(run_id)
        meter(store, run_id, 0)
        store.finish_run(run_id, "completed")
        assert [m for _, m in store.run_log(run_id)] == [
            "started", "interrupted: Ctrl-C", "resumed (was interrupted: Ctrl-C)", "completed"]
        assert [r.status for r in store.runs()] == ["completed"]
        with pytest.raises(StoreError, match="no run 7 .runs here: 1"):
            store.run(7)


def test_failures_are_recorded_with_their_step(db):
    with Store(db) as store:
        run_id = new_run(store)
        at = datetime(2025, 1, 2, 3, 4, 5, tzinfo=UTC)
        store.record_failure(run_id, Step(4, "pattern", (1, 1, 1, 1), 0), device="meter",
                             command="measure", message="timeout after 2 s", at=at)
        frame = failures_frame(store, run_id)
    assert frame.to_dict("records") == [{"step_index": 4, "repeat": 0, "device": "meter",
                                         "command": "measure", "message": "timeout after 2 s",
                                         "at": "2025-01-02T03:04:05.000000+00:00"}]


def test_simulated_xyz_is_unique_per_pair_and_a_resimulation_replaces_it(db):
    with Store(db) as store:
        grid, char = new_run(store), new_run(store, streams=("spectrometer",))
        store.store_simulated(grid, char, [0, 1, 2], np.arange(9.0).reshape(3, 3))
        store.store_simulated(grid, char, [0, 1], [[1.0, 2.0, np.nan], [4.0, 5.0, 6.0]])
        frame = simulated_frame(store, grid, char)
        assert frame["step_index"].tolist() == [0, 1]
        assert np.array_equal(frame[["X", "Y", "Z"]].to_numpy(),
                              [[1.0, 2.0, np.nan], [4.0, 5.0, 6.0]], equal_nan=True)
        with pytest.raises(StoreError, match="step_index holds a step twice"):
            store.store_simulated(grid, char, [3, 3], np.ones((2, 3)))
        assert len(simulated_frame(store, grid, char)) == 2
    # the schema itself forbids duplicates
    with pytest.raises(Exception, match="(?i)unique"):
        execute(db, "INSERT INTO simulated_xyz SELECT * FROM simulated_xyz")


def test_unknown_schema_version_is_refused(db):
    Store(db).close()
    execute(db, "UPDATE schema_version SET version = ?", (SCHEMA_VERSION + 1,))
    with pytest.raises(NotAStoreError, match=f"schema version {SCHEMA_VERSION + 1}, newer "
                       f"than the version {SCHEMA_VERSION} spectral-rig .* reads"):
        Store(db)
    execute(db, "UPDATE schema_version SET version = 1")
    with pytest.raises(NotAStoreError, match="older than .* upgrade it with: rig store "
                       "upgrade --db"):
        Store.existing(db, read_only=True)


def test_foreign_files_are_refused(tmp_path):
    other = tmp_path / "other.sqlite"
    with sqlite3.connect(other) as db:
        db.execute("CREATE TABLE t (x)")
    with pytest.raises(NotAStoreError, match="not a spectral-rig store"):
        Store(other)
    text = tmp_path / "notes.sqlite"
    text.write_text("not a database at all, just some words " * 20)
    with pytest.raises(NotAStoreError, match="not a spectral-rig store"):
        Store(text)


def test_export_needs_a_stream_when_the_run_has_two(db, tmp_path):
    with Store(db) as store:
        run_id = new_run(store, streams=("meter", "spectrometer"))
        with pytest.raises(InputError, match="choose one with --stream"):
            export_run(store, run_id, tmp_path / "x.csv", "csv")
        with pytest.raises(InputError, match="no 'spectrometer' stream"):
            export_run(store, new_run(store), tmp_path / "x.csv", "csv", stream="spectrometer")
