"""The measurement store: one SQLite file, written as the run goes, safe to kill.

Tables follow the start / descriptor / event / stop document model: a row of
``runs`` is the start (and, once finished, the stop) of a run; ``descriptors``
say what each stream's columns hold (dtype, shape, units); each row of
``meter_readings`` or ``spectra`` is one event; ``failures``, ``run_log`` and
``simulated_xyz`` hang off runs. The schema is in :mod:`rig.store_schema`;
column by column, with units, in ``docs/storage.md``.

Durability: WAL journal, ``synchronous = FULL``, and one transaction per
event, committed before the record call returns. A ``kill -9`` loses at most
the measurement in flight, and a power cut loses nothing that was committed:
an fsync costs milliseconds where a measurement takes seconds.

Recording a step again (same run, step index, repeat) is a no-op that
returns ``False``, so a resumed run may re-record freely; it is an error if
the stored row has other levels or kind, since then the plan has changed.
"""

from __future__ import annotations

import json
import sqlite3
import uuid
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pandas as pd

from rig import __version__
from rig.errors import InputError, StoreError, UnknownRunError
from rig.store_schema import (
    BLOB_DTYPES,
    BUSY_TIMEOUT_S,
    FINAL_STATUSES,
    KINDS,
    METER_COLUMNS,
    METER_DATA_KEYS,
    SCHEMA,
    SCHEMA_VERSION,
    SPECTRA_COLUMNS,
    STREAMS,
    spectrometer_data_keys,
)
from rig.tables import write_csv


class StepLike(Protocol):
    """What the store needs of a step; :class:`rig.campaign.Step` is one."""

    index: int
    kind: str
    levels: tuple[int, int, int, int]
    repeat: int


@dataclass(frozen=True)
class RunRecord:
    run_id: int
    uid: str
    campaign_name: str
    campaign_toml: str
    rig_toml: str
    software_version: str
    device_identities: dict[str, Any]
    virtual: bool
    """True when the data came from the virtual (simulated) lab."""
    plan_steps: int | None
    started_at: datetime
    stopped_at: datetime | None
    status: str
    stop_reason: str | None
    streams: tuple[str, ...]
    lab_toml: str | None = None
    """The virtual lab's physics parameters (TOML) for a virtual run; None for real ones."""

    @property
    def measured_by(self) -> str:
        """How the run's data was measured, as every output says it."""
        return "VIRTUAL lab (simulated instruments)" if self.virtual else "real instruments"


def _timestamp(at: datetime | None = None) -> str:
    at = at or datetime.now(UTC)
    if at.tzinfo is None:
        raise ValueError(f"{at!r} has no time zone; give an aware datetime (e.g. UTC)")
    return at.astimezone(UTC).isoformat(timespec="microseconds")


class Store:
    """A measurement store in the SQLite file ``path`` (created if absent)."""

    @classmethod
    def existing(cls, path: str | Path) -> Store:
        """Open a store that must already exist: reading a mistyped path must not create one."""
        if not Path(path).is_file():
            raise InputError(f"--db {path}: no such store")
        return cls(path)

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self._db = sqlite3.connect(self.path, timeout=BUSY_TIMEOUT_S,
                                       isolation_level=None)  # autocommit: we say BEGIN
        except sqlite3.Error as error:
            raise StoreError(f"{self.path}: cannot be opened as a store ({error})") from None
        try:
            self._configure()
        except sqlite3.DatabaseError as error:
            self._db.close()
            raise StoreError(f"{self.path}: cannot be opened as a store ({error})") from None
        except StoreError:
            self._db.close()
            raise

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        self._db.close()

    def _configure(self) -> None:
        self._db.execute("PRAGMA foreign_keys = ON")
        mode = self._db.execute("PRAGMA journal_mode = WAL").fetchone()[0]
        if mode != "wal":
            raise StoreError(f"{self.path}: the file system refused WAL mode (got {mode!r}); "
                             "put the store on a local disk")
        self._db.execute("PRAGMA synchronous = FULL")
        self._check_schema()

    def _check_schema(self) -> None:
        tables = {r[0] for r in self._db.execute("SELECT name FROM sqlite_master "
                                                 "WHERE type = 'table'")}
        if not tables:
            self._db.execute("BEGIN IMMEDIATE")  # a second process creating at once waits
            if not self._db.execute("SELECT 1 FROM sqlite_master").fetchone():
                # executescript() would commit the open transaction first; run each
                # statement inside it instead, so the schema appears all at once.
                for statement in filter(str.strip, SCHEMA.split(";")):
                    self._db.execute(statement)
                self._db.execute("INSERT INTO schema_version VALUES (?, ?)",
                                 (SCHEMA_VERSION, _timestamp()))
            self._db.execute("COMMIT")
            return
        if "schema_version" not in tables:
            raise StoreError(f"{self.path}: an SQLite file but not a spectral-rig store "
                             "(no schema_version table)")
        versions = [r[0] for r in self._db.execute("SELECT version FROM schema_version")]
        if versions != [SCHEMA_VERSION]:
            raise StoreError(
                f"{self.path}: store schema version {versions}, but spectral-rig "
                f"{__version__} reads version {SCHEMA_VERSION}; open it with the spectral-rig "
                "version that wrote it"
            )

    # -- start, resume, stop ------------------------------------------------------------

    def start_run(self, *, campaign_name: str, campaign_toml: str, rig_toml: str,
                  streams: Sequence[str], virtual: bool,
                  device_identities: Mapping[str, Any] | None = None,
                  plan_steps: int | None = None, spectral_unit: str = "W/(m^2 nm)",
                  software_version: str = __version__, lab_toml: str | None = None) -> int:
        """Record the start of a run and a descriptor per stream; return its ``run_id``.

        ``streams`` are the campaign's instruments (``meter``, ``spectrometer``);
        ``device_identities`` (JSON-able: model, serial, firmware of each device) and
        ``virtual`` (data from the virtual lab) are kept with the run.
        """
        unknown = [s for s in streams if s not in STREAMS]
        if unknown or not streams or len(set(streams)) != len(streams):
            raise StoreError(f"streams {list(streams)!r}: expected distinct names of "
                             f"{', '.join(STREAMS)}")
        keys = {"meter": METER_DATA_KEYS, "spectrometer": spectrometer_data_keys(spectral_unit)}
        now = _timestamp()
        with self._transaction():
            cursor = self._db.execute(
                "INSERT INTO runs (uid, campaign_name, campaign_toml, rig_toml, "
                "software_version, device_identities, virtual, plan_steps, started_at, status, "
                "lab_toml) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, 'running', ?)",
                (str(uuid.uuid4()), campaign_name, campaign_toml, rig_toml, software_version,
                 json.dumps(dict(device_identities or {}), sort_keys=True), int(virtual),
                 plan_steps, now, lab_toml))
            run_id = int(cursor.lastrowid)
            self._db.executemany(
                "INSERT INTO descriptors VALUES (?, ?, ?, ?)",
                [(run_id, s, json.dumps(keys[s], sort_keys=True), now) for s in streams])
            self._db.execute("INSERT INTO run_log (run_id, at, message) VALUES (?, ?, ?)",
                             (run_id, now, "started"))
        return run_id

    def resume_run(self, run_id: int) -> None:
        """Mark a run that stopped (or whose process died) running again."""
        record = self.run(run_id)
        if record.status == "completed":
            raise StoreError(f"{self.path}: run {run_id} is completed; nothing to resume")
        was = f"resumed (was {record.status}" + (f": {record.stop_reason})"
                                                 if record.stop_reason else ")")
        with self._transaction():
            self._db.execute("UPDATE runs SET status = 'running', stopped_at = NULL, "
                             "stop_reason = NULL WHERE run_id = ?", (run_id,))
            self._log(run_id, was)

    def finish_run(self, run_id: int, status: str, reason: str = "") -> None:
        """Record the stop of a running run: ``status`` one of :data:`FINAL_STATUSES`."""
        if status not in FINAL_STATUSES:
            raise StoreError(f"status {status!r}: expected one of {', '.join(FINAL_STATUSES)}")
        with self._transaction():
            updated = self._db.execute(
                "UPDATE runs SET status = ?, stop_reason = ?, stopped_at = ? "
                "WHERE run_id = ? AND status = 'running'",
                (status, reason or None, _timestamp(), run_id)).rowcount
            if not updated:
                raise StoreError(f"{self.path}: run {run_id} is not running "
                                 f"({self._status(run_id)}); cannot finish it")
            self._log(run_id, f"{status}" + (f": {reason}" if reason else ""))

    def log(self, run_id: int, message: str) -> None:
        """Append a progress or event line to the run's log (committed at once)."""
        self._log(run_id, message)

    # -- events -------------------------------------------------------------------------

    def record_meter(self, run_id: int, step: StepLike, *, X: float | None, Y: float | None,
                     Z: float | None, Ev_lx: float | None, cie_x: float | None,
                     cie_y: float | None, error_code: str | None = None,
                     low_luminance: bool = False, raw_frames: str = "",
                     measured_at: datetime | None = None) -> bool:
        """Store one meter reading, committed before return. ``False`` when the store
        already held this (run, step index, repeat): nothing is written then."""
        self._check_recording(run_id, "meter")
        values = (X, Y, Z, Ev_lx, cie_x, cie_y, error_code, int(bool(low_luminance)),
                  raw_frames, _timestamp(measured_at))
        return self._insert_event("meter_readings", run_id, step,
                                  "X, Y, Z, Ev_lx, cie_x, cie_y, error_code, low_luminance, "
                                  "raw_frames, measured_at", values)

    def record_spectrum(self, run_id: int, step: StepLike, *, spectral_values,
                        wavelength_start_nm: float, wavelength_step_nm: float,
                        integration_time_s: float | None = None, X: float | None = None,
                        Y: float | None = None, Z: float | None = None, raw_header: str = "",
                        value_dtype: str = "<f8", measured_at: datetime | None = None) -> bool:
        """Store one spectrum ((W,) values on the grid start + step * arange(W)).

        ``value_dtype`` is ``<f8`` (default, bit-exact for float64 input) or ``<f4``.
        Returns ``False`` (writing nothing) when the step was already stored.
        """
        if value_dtype not in BLOB_DTYPES:
            raise StoreError(f"value_dtype {value_dtype!r}: expected one of "
                             f"{', '.join(BLOB_DTYPES)}")
        values = np.asarray(spectral_values)
        if values.ndim != 1 or values.size == 0:
            raise StoreError(f"spectral_values of shape {values.shape}: expected (W,), W >= 1")
        self._check_recording(run_id, "spectrometer")
        blob = values.astype(value_dtype, copy=False).tobytes()
        row = (float(wavelength_start_nm), float(wavelength_step_nm), values.size, value_dtype,
               blob, integration_time_s, X, Y, Z, raw_header, _timestamp(measured_at))
        return self._insert_event(
            "spectra", run_id, step,
            "wavelength_start_nm, wavelength_step_nm, wavelength_count, value_dtype, "
            "spectral_values, integration_time_s, X, Y, Z, raw_header, measured_at", row)

    def record_failure(self, run_id: int, step: StepLike, *, device: str, command: str,
                       message: str, at: datetime | None = None) -> None:
        """Record a device failure at a step (the ``skip`` policy, or each failed retry)."""
        self._db.execute(
            "INSERT INTO failures (run_id, step_index, repeat, device, command, message, at) "
            "VALUES (?, ?, ?, ?, ?, ?, ?)",
            (run_id, step.index, step.repeat, device, command, message, _timestamp(at)))

    def done_steps(self, run_id: int, stream: str | None = None) -> set[tuple[int, int]]:
        """(step_index, repeat) stored for ``stream``, or, by default, for every stream of
        the run: a step whose meter reading was stored but not its spectrum is not done."""
        if stream is not None and stream not in STREAMS:
            raise StoreError(f"stream {stream!r}: expected one of {', '.join(STREAMS)}")
        streams = [stream] if stream else self.run(run_id).streams
        table = {"meter": "meter_readings", "spectrometer": "spectra"}
        done: set[tuple[int, int]] | None = None
        for name in streams:
            rows = set(self._db.execute(f"SELECT step_index, repeat FROM {table[name]} "
                                        "WHERE run_id = ?", (run_id,)))
            done = rows if done is None else done & rows
        return done or set()

    # -- reading ------------------------------------------------------------------------

    def runs(self) -> list[RunRecord]:
        return [self.run(r[0]) for r in self._db.execute("SELECT run_id FROM runs "
                                                         "ORDER BY run_id")]

    def run(self, run_id: int) -> RunRecord:
        row = self._db.execute(
            "SELECT run_id, uid, campaign_name, campaign_toml, rig_toml, software_version, "
            "device_identities, virtual, plan_steps, started_at, stopped_at, status, "
            "stop_reason, lab_toml FROM runs WHERE run_id = ?", (run_id,)).fetchone()
        if row is None:
            self._require_runs(run_id)
        streams = tuple(r[0] for r in self._db.execute(
            "SELECT stream FROM descriptors WHERE run_id = ? ORDER BY stream", (run_id,)))
        return RunRecord(row[0], row[1], row[2], row[3], row[4], row[5], json.loads(row[6]),
                         bool(row[7]), row[8], datetime.fromisoformat(row[9]),
                         datetime.fromisoformat(row[10]) if row[10] else None, row[11],
                         row[12], streams, row[13])

    def descriptors(self, run_id: int) -> dict[str, dict[str, Any]]:
        """Per stream: column name -> {dtype, shape, units, ...}."""
        return {s: json.loads(k) for s, k in self._db.execute(
            "SELECT stream, data_keys FROM descriptors WHERE run_id = ?", (run_id,))}

    def meter_frame(self, run_id: int) -> pd.DataFrame:
        """One row per meter reading, ordered by (step_index, repeat); columns as in
        :data:`METER_COLUMNS`, ``measured_at`` as UTC datetimes, NULL read as NaN/None."""
        return self._frame("meter_readings", METER_COLUMNS, run_id)

    def spectra_frame(self, run_id: int) -> pd.DataFrame:
        """The spectra's metadata (no values), ordered like :meth:`spectra_array`."""
        return self._frame("spectra", SPECTRA_COLUMNS, run_id)

    def spectra_array(self, run_id: int, kinds: Iterable[str] | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(levels (N, 4) int64, wavelength_nm (W,) float64, values (N, W) float64) of the
        run's spectra of ``kinds`` (default all), ordered by (step_index, repeat)."""
        self._require_runs(run_id)
        kinds = tuple(kinds or KINDS)
        rows = self._db.execute(
            f"SELECT level_R, level_G, level_B, level_Y, wavelength_start_nm, "
            f"wavelength_step_nm, wavelength_count, value_dtype, spectral_values FROM spectra "
            f"WHERE run_id = ? AND kind IN ({', '.join('?' * len(kinds))}) "
            f"ORDER BY step_index, repeat", (run_id, *kinds)).fetchall()
        if not rows:
            raise StoreError(f"{self.path}: run {run_id} has no spectra of kind "
                             f"{', '.join(kinds)}")
        grids = {r[4:8] for r in rows}
        if len(grids) != 1:
            raise StoreError(f"{self.path}: run {run_id} mixes wavelength grids / dtypes "
                             f"{sorted(grids)}; read them apart with spectra_frame")
        start, step, count, dtype = grids.pop()
        values = np.frombuffer(b"".join(r[8] for r in rows), dtype=dtype).reshape(-1, count)
        levels = np.array([r[:4] for r in rows], dtype=np.int64)
        return levels, start + step * np.arange(count), values.astype(np.float64)

    def failures(self, run_id: int) -> pd.DataFrame:
        return pd.read_sql_query(
            "SELECT step_index, repeat, device, command, message, at FROM failures "
            "WHERE run_id = ? ORDER BY failure_id", self._db, params=(run_id,))

    def run_log(self, run_id: int) -> list[tuple[str, str]]:
        return list(self._db.execute("SELECT at, message FROM run_log WHERE run_id = ? "
                                     "ORDER BY log_id", (run_id,)))

    # -- simulation results -------------------------------------------------------------

    def store_simulated(self, grid_run_id: int, char_run_id: int, step_index,
                        XYZ, software_version: str = __version__) -> int:
        """Store the simulated XYZ ((N, 3), lx) of the grid run's steps ((N,) step_index)
        from the characterisation run, replacing any earlier simulation of the same pair
        in one transaction: a re-simulation supersedes the old one. NaN is stored as NULL.
        """
        step_index = np.asarray(step_index, dtype=np.int64)
        XYZ = np.asarray(XYZ, dtype=np.float64)
        if XYZ.shape != (step_index.size, 3) or step_index.ndim != 1:
            raise StoreError(f"step_index {step_index.shape} and XYZ {XYZ.shape}: expected "
                             "(N,) and (N, 3)")
        self._require_runs(grid_run_id, char_run_id)
        now = _timestamp()
        rows = [(grid_run_id, char_run_id, int(i), *map(float, xyz), software_version, now)
                for i, xyz in zip(step_index, XYZ, strict=True)]
        with self._transaction():
            self._db.execute("DELETE FROM simulated_xyz WHERE grid_run_id = ? "
                             "AND char_run_id = ?", (grid_run_id, char_run_id))
            self._db.executemany("INSERT INTO simulated_xyz VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                                 rows)
        return len(rows)

    def simulated_frame(self, grid_run_id: int, char_run_id: int) -> pd.DataFrame:
        """step_index, X, Y, Z (lx), software_version, computed_at; by step_index."""
        self._require_runs(grid_run_id, char_run_id)
        frame = pd.read_sql_query(
            "SELECT step_index, X, Y, Z, software_version, computed_at FROM simulated_xyz "
            "WHERE grid_run_id = ? AND char_run_id = ? ORDER BY step_index", self._db,
            params=(grid_run_id, char_run_id))
        frame = frame.astype({"step_index": "int64", "X": "float64", "Y": "float64",
                              "Z": "float64"})
        frame["computed_at"] = pd.to_datetime(frame["computed_at"], utc=True, format="ISO8601")
        return frame

    # -- export -------------------------------------------------------------------------

    def export(self, run_id: int, path: str | Path, format: str = "parquet",
               stream: str | None = None) -> Path:
        """Write a run's stream to ``path`` as parquet or csv; return the path.

        Meter: the columns of :meth:`meter_frame`. Spectrometer: those of
        :meth:`spectra_frame`, then one float64 column per wavelength, named by
        its value in nm (``"380"``, ``"380.5"``). Both add a ``virtual`` column;
        parquet also keeps the run record (without the TOML texts) as schema
        metadata under ``spectral_rig.run``. ``stream`` may be left out when the
        run has one stream.
        """
        if format not in ("parquet", "csv"):
            raise StoreError(f"format {format!r}: expected 'parquet' or 'csv'")
        record = self.run(run_id)
        if stream is None:
            if len(record.streams) != 1:
                raise StoreError(f"{self.path}: run {run_id} has streams "
                                 f"{', '.join(record.streams)}; say stream= one of them")
            stream = record.streams[0]
        if stream not in record.streams:
            raise StoreError(f"{self.path}: run {run_id} has no {stream!r} stream (it has "
                             f"{', '.join(record.streams)})")
        if stream == "meter":
            frame = self.meter_frame(run_id)
        else:
            frame = self.spectra_frame(run_id)
            if len(frame):
                _, wavelength_nm, values = self.spectra_array(run_id)
                names = [np.format_float_positional(w, trim="-") for w in wavelength_nm]
                frame = pd.concat([frame, pd.DataFrame(values, columns=names)], axis=1)
        frame.insert(0, "virtual", record.virtual)
        path = Path(path)
        if format == "csv":
            write_csv(frame, path)
            return path
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(frame, preserve_index=False)
        run_info = {k: v for k, v in record.__dict__.items()
                    if k not in ("campaign_toml", "rig_toml")}
        metadata = {**(table.schema.metadata or {}),
                    b"spectral_rig.run": json.dumps(run_info, default=str).encode()}
        pq.write_table(table.replace_schema_metadata(metadata), path)
        return path

    # -- internals ----------------------------------------------------------------------

    def _transaction(self) -> _Transaction:
        return _Transaction(self._db)

    def _log(self, run_id: int, message: str) -> None:
        self._db.execute("INSERT INTO run_log (run_id, at, message) VALUES (?, ?, ?)",
                         (run_id, _timestamp(), message))

    def _status(self, run_id: int) -> str:
        row = self._db.execute("SELECT status FROM runs WHERE run_id = ?", (run_id,)).fetchone()
        return f"status {row[0]}" if row else "no such run"

    def _check_recording(self, run_id: int, stream: str) -> None:
        row = self._db.execute(
            "SELECT status, EXISTS (SELECT 1 FROM descriptors WHERE run_id = ? AND stream = ?) "
            "FROM runs WHERE run_id = ?", (run_id, stream, run_id)).fetchone()
        if row is None:
            raise StoreError(f"{self.path}: no run {run_id}")
        if row[0] != "running":
            raise StoreError(f"{self.path}: run {run_id} is {row[0]}; resume_run({run_id}) "
                             "before recording into it")
        if not row[1]:
            raise StoreError(f"{self.path}: run {run_id} has no {stream!r} stream; name it "
                             "in start_run(streams=...)")

    def _insert_event(self, table: str, run_id: int, step: StepLike, columns: str,
                      values: tuple) -> bool:
        if step.kind not in KINDS:
            raise StoreError(f"step kind {step.kind!r}: expected one of {', '.join(KINDS)}")
        levels = tuple(int(v) for v in step.levels)
        if len(levels) != 4:
            raise StoreError(f"step levels {step.levels!r}: expected (R, G, B, Y)")
        head = (run_id, step.index, step.repeat, step.kind, *levels)
        marks = ", ".join("?" * (len(head) + len(values)))
        # One statement in autocommit mode: one transaction, committed on return.
        inserted = self._db.execute(
            f"INSERT INTO {table} (run_id, step_index, repeat, kind, level_R, level_G, "
            f"level_B, level_Y, {columns}) VALUES ({marks}) "
            "ON CONFLICT (run_id, step_index, repeat) DO NOTHING", head + values).rowcount
        if inserted:
            return True
        stored = self._db.execute(
            f"SELECT kind, level_R, level_G, level_B, level_Y FROM {table} WHERE run_id = ? "
            "AND step_index = ? AND repeat = ?", (run_id, step.index, step.repeat)).fetchone()
        if tuple(stored) != (step.kind, *levels):
            raise StoreError(
                f"{self.path}: run {run_id} step {step.index} repeat {step.repeat} is stored as "
                f"{stored[0]} {stored[1:]}, now given as {step.kind} {levels}: the plan has "
                "changed since the run started; resume from the campaign text in the run record"
            )
        return False

    def _require_runs(self, *run_ids: int) -> None:
        """Refuse a run id that is not here, so a reader never mistakes it for an empty run."""
        ids = [r[0] for r in self._db.execute("SELECT run_id FROM runs ORDER BY run_id")]
        for run_id in run_ids:
            if run_id not in ids:
                raise UnknownRunError(f"{self.path}: no run {run_id} (runs here: "
                                      f"{', '.join(map(str, ids)) or 'none'})")

    def _frame(self, table: str, columns: Mapping[str, str], run_id: int) -> pd.DataFrame:
        self._require_runs(run_id)
        frame = pd.read_sql_query(
            f"SELECT {', '.join(columns)} FROM {table} WHERE run_id = ? "
            "ORDER BY step_index, repeat", self._db, params=(run_id,))
        frame = frame.astype(dict(columns))
        frame["measured_at"] = pd.to_datetime(frame["measured_at"], utc=True, format="ISO8601")
        return frame


class _Transaction:
    """``BEGIN IMMEDIATE`` ... ``COMMIT``, or ``ROLLBACK`` when the block raises."""

    def __init__(self, db: sqlite3.Connection) -> None:
        self._db = db

    def __enter__(self) -> None:
        self._db.execute("BEGIN IMMEDIATE")

    def __exit__(self, exc_type, exc, tb) -> None:
        self._db.execute("ROLLBACK" if exc_type else "COMMIT")
