"""The measurement store: written as the run goes, safe to kill; SQLite or PostgreSQL.

Tables follow the start / descriptor / event / stop document model: a row of
``runs`` is the start (and, once finished, the stop) of a run; ``descriptors``
say what each stream's data keys hold (dtype, shape, units); each row of
``meter_readings`` (one per meter head), ``spectra`` or ``tune_steps`` is one
event, written by :meth:`Store.record_event` (a step's heads together:
:meth:`Store.record_events`) after checking its data against the stream's
descriptor, with the step's ``setting`` (every luminaire's levels,
:mod:`rig.store.settings`); ``failures``, ``run_log`` and ``simulated_xyz`` hang off runs. The
schema is in :mod:`rig.store.schema`; column by column, with units, in
``docs/storage.md``. Tables as pandas frames: :mod:`rig.store.readers` (this
module imports no pandas, so the runner's path stays light).

``Store(db)`` is the one entry point: ``db`` is an SQLite file's path
(:class:`rig.store.sqlite.SQLiteStore`, the embedded default) or a PostgreSQL
server's ``postgresql://`` URL or libpq ``service=NAME``
(:class:`rig.store.postgres.PostgresStore`); both keep the interface of this
class, so nothing above the store knows which database it has.

Durability: one transaction per event, committed (and, on SQLite with WAL and
``synchronous = FULL``, on PostgreSQL with ``synchronous_commit = on``, flushed
to disk) before the record call returns. A ``kill -9`` loses at most the
measurement in flight, and a power cut loses nothing that was committed.

Recording a step again (same run, step index, repeat, and head for a meter
reading) is a no-op that returns ``False``, so a resumed run may re-record
freely; it is an error if the stored row has another kind, other levels or
another setting, since then the plan has changed. The readings of several meter
heads at one step are written together (:meth:`Store.record_events`), in one
transaction.

Opening never writes into a file or database that is not a spectral-rig store:
a file that is not SQLite, a foreign SQLite file or database, an empty file, a
store missing a table, or a store of another schema version is refused with
one line, before anything (WAL mode included) is written.
"""

from __future__ import annotations

import json
import math
import re
import uuid
from collections.abc import Iterable, Mapping, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from rig import __version__
from rig.errors import NotAStoreError, StoreError, UnknownRunError
from rig.store.schema import (
    BLOB_DTYPES,
    BUSY_TIMEOUT_S,
    EVENT_KEYS,
    FINAL_STATUSES,
    HEADED_STREAMS,
    KINDS,
    LEVEL_COLUMNS,
    RUN_KINDS,
    SCHEMA_VERSION,
    STREAM_DATA_KEYS,
    STREAM_TABLES,
    STREAMS,
    TABLE_NAMES,
    event_columns,
    spectrometer_data_keys,
)
from rig.store.settings import setting_text

__all__ = ["BUSY_TIMEOUT_S", "Event", "RunRecord", "StepLike", "Store", "encode_event",
           "check_schema_version", "is_server_target", "timestamp"]


MAX_RUN_ID = 2**63 - 1
"""The largest run id a store holds (a 64-bit integer in SQLite and PostgreSQL)."""


class StepLike(Protocol):
    """What the store needs of a step; :class:`rig.campaign.plan.Step` is one. A step may
    also carry a ``setting`` (see :meth:`Store.record_events`)."""

    index: int
    kind: str
    levels: tuple[int, int, int, int]
    repeat: int


Event = tuple[str, Mapping[str, Any]]
"""(head, data) of one event: the meter head that read ('' for a rig's one head, and for
every stream but the meter's), and the data its descriptor describes."""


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
    run_kind: str = "campaign"
    """``campaign`` (``rig run``: :attr:`campaign_toml` is the campaign) or ``tune``
    (``rig tune``: it is the tune's request)."""

    @property
    def measured_by(self) -> str:
        """How the run's data was measured, as every output says it."""
        return "VIRTUAL lab (simulated instruments)" if self.virtual else "real instruments"


def timestamp(at: datetime | None = None) -> str:
    """ISO 8601 UTC text with microseconds, as every time in the store is written."""
    at = at or datetime.now(UTC)
    if at.tzinfo is None:
        raise StoreError(f"{at!r} has no time zone; give an aware datetime (e.g. UTC)")
    return at.astimezone(UTC).isoformat(timespec="microseconds")


def check_schema_version(where: Path | str, versions: list, tables: set[str],
                         upgrade_note: str) -> None:
    """Refuse a store whose ``schema_version`` rows are not this code's version, or that
    misses a table: before anything is written into it."""
    if len(versions) != 1 or not isinstance(versions[0], int):
        raise StoreError(f"{where}: damaged store: schema_version holds {versions!r}, "
                         "expected one version number")
    version = versions[0]
    if version < SCHEMA_VERSION:
        raise NotAStoreError(
            f"{where}: store schema version {version}, older than the version "
            f"{SCHEMA_VERSION} spectral-rig {__version__} reads; upgrade it with: rig store "
            f"upgrade --db {where} ({upgrade_note})")
    if version > SCHEMA_VERSION:
        raise NotAStoreError(
            f"{where}: store schema version {version}, newer than the version "
            f"{SCHEMA_VERSION} spectral-rig {__version__} reads; open it with the "
            "spectral-rig version that wrote it")
    missing = [t for t in TABLE_NAMES if t not in tables]
    if missing:
        raise StoreError(f"{where}: damaged store: missing table(s) {', '.join(missing)}")


_SERVER_URL = re.compile(r"^postgres(ql)?://", re.IGNORECASE)
_CONNINFO = re.compile(r"^\s*(service|host|hostaddr|dbname|user|port)\s*=")


def is_server_target(db: str | Path) -> bool:
    """Whether ``--db`` names a PostgreSQL server (a ``postgresql://`` or ``postgres://``
    URL, or a libpq ``key=value`` string such as ``service=lab``) rather than a file."""
    return isinstance(db, str) and bool(_SERVER_URL.match(db) or _CONNINFO.match(db))


class Store:
    """A measurement store: ``Store(db)`` opens it for writing, creating it when it does
    not exist yet (an SQLite file; the tables in an empty PostgreSQL database);
    :meth:`existing` opens one that must exist, read-only if asked.

    ``db`` chooses the backend (:func:`is_server_target`): the object is a
    :class:`rig.store.sqlite.SQLiteStore` or a :class:`rig.store.postgres.PostgresStore`,
    each a ``Store`` with this interface.
    """

    path: Path | str
    """Where the store is, as messages name it: the file, or the URL / service (which
    never holds a password: one is refused)."""
    read_only: bool

    def __new__(cls, db: str | Path, *args: Any, **kwargs: Any) -> Store:
        if cls is Store:
            if is_server_target(db):
                from rig.store.postgres import PostgresStore
                cls = PostgresStore
            else:
                from rig.store.sqlite import SQLiteStore
                cls = SQLiteStore
        return super().__new__(cls)

    @classmethod
    def existing(cls, db: str | Path, *, read_only: bool = False) -> Store:
        """Open a store that must already exist: reading a mistyped path must not create one."""
        return cls(db, read_only=read_only, create=False)

    def __init__(self, db: str | Path, *, read_only: bool = False,
                 create: bool = True) -> None:
        raise NotImplementedError  # pragma: no cover - __new__ picks a backend

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        raise NotImplementedError

    # -- what each backend provides ------------------------------------------------------

    def _execute(self, sql: str, params: Sequence[Any] = ()) -> Any:
        """Run one statement (``?`` placeholders) and return its cursor; a database error
        is raised as a :class:`StoreError` naming the store."""
        raise NotImplementedError

    def _executemany(self, sql: str, rows: Iterable[Sequence[Any]]) -> None:
        raise NotImplementedError

    def _transaction(self) -> AbstractContextManager[None]:
        """A block whose statements commit together, or not at all when it raises."""
        raise NotImplementedError

    def lock_run(self, run_id: int) -> AbstractContextManager[None]:
        """Hold the run's lock for the block, refusing (:class:`rig.errors.RunLockedError`)
        when another process holds it: one runner per run. The lock goes when the process
        dies, even by ``kill -9``."""
        raise NotImplementedError

    def _column_names(self, cursor: Any) -> list[str]:
        return [d[0] for d in cursor.description]

    # -- start, resume, stop ------------------------------------------------------------

    def start_run(self, *, campaign_name: str, campaign_toml: str, rig_toml: str,
                  streams: Sequence[str], virtual: bool,
                  device_identities: Mapping[str, Any] | None = None,
                  plan_steps: int | None = None, spectral_unit: str = "W/(m^2 nm)",
                  software_version: str = __version__, lab_toml: str | None = None,
                  run_kind: str = "campaign") -> int:
        """Record the start of a run and a descriptor per stream; return its ``run_id``.

        ``streams`` are the campaign's instruments (``meter``, ``spectrometer``);
        ``device_identities`` (JSON-able: model, serial, firmware of each device) and
        ``virtual`` (data from the virtual lab) are kept with the run; ``run_kind`` is one
        of :data:`rig.store.schema.RUN_KINDS`.
        """
        if run_kind not in RUN_KINDS:
            raise StoreError(f"run kind {run_kind!r}: expected one of {', '.join(RUN_KINDS)}")
        unknown = [s for s in streams if s not in STREAMS]
        if unknown or not streams or len(set(streams)) != len(streams):
            raise StoreError(f"streams {list(streams)!r}: expected distinct names of "
                             f"{', '.join(STREAMS)}")
        keys = {**STREAM_DATA_KEYS, "spectrometer": spectrometer_data_keys(spectral_unit)}
        now = timestamp()
        with self._transaction():
            run_id = int(self._execute(
                "INSERT INTO runs (uid, campaign_name, campaign_toml, rig_toml, "
                "software_version, device_identities, virtual, plan_steps, started_at, status, "
                "lab_toml, run_kind) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, 'running', ?, ?) "
                "RETURNING run_id",
                (str(uuid.uuid4()), campaign_name, campaign_toml, rig_toml, software_version,
                 json.dumps(dict(device_identities or {}), sort_keys=True), bool(virtual),
                 plan_steps, now, lab_toml, run_kind)).fetchone()[0])
            self._executemany(
                "INSERT INTO descriptors VALUES (?, ?, ?, ?)",
                [(run_id, s, json.dumps(keys[s], sort_keys=True), now) for s in streams])
            self._log(run_id, "started")
        return run_id

    def resume_run(self, run_id: int) -> None:
        """Mark a run that stopped (or whose process died) running again."""
        record = self.run(run_id)
        if record.status == "completed":
            raise StoreError(f"{self.path}: run {run_id} is completed; nothing to resume")
        was = f"resumed (was {record.status}" + (f": {record.stop_reason})"
                                                 if record.stop_reason else ")")
        with self._transaction():
            self._execute("UPDATE runs SET status = 'running', stopped_at = NULL, "
                             "stop_reason = NULL WHERE run_id = ?", (run_id,))
            self._log(run_id, was)

    def finish_run(self, run_id: int, status: str, reason: str = "") -> None:
        """Record the stop of a running run: ``status`` one of :data:`FINAL_STATUSES`."""
        if status not in FINAL_STATUSES:
            raise StoreError(f"status {status!r}: expected one of {', '.join(FINAL_STATUSES)}")
        with self._transaction():
            updated = self._execute(
                "UPDATE runs SET status = ?, stop_reason = ?, stopped_at = ? "
                "WHERE run_id = ? AND status = 'running'",
                (status, reason or None, timestamp(), run_id)).rowcount
            if not updated:
                raise StoreError(f"{self.path}: run {run_id} is not running "
                                 f"({self._status(run_id)}); cannot finish it")
            self._log(run_id, f"{status}" + (f": {reason}" if reason else ""))

    def log(self, run_id: int, message: str) -> None:
        """Append a progress or event line to the run's log (committed at once)."""
        self._log(run_id, message)

    # -- events -------------------------------------------------------------------------

    def record_event(self, run_id: int, stream: str, step: StepLike, data: Mapping[str, Any],
                     measured_at: datetime | None = None, *, head: str = "",
                     setting: str | Mapping[str, Mapping[str, int]] | None = None) -> bool:
        """Store one event of ``stream``, committed before return.

        ``data`` must hold exactly the keys of the stream's descriptor, each of its dtype
        (and shape, for arrays); anything else is a :class:`StoreError` naming the key.
        ``head`` names the meter head that read ('' for a rig's one head); ``setting`` as
        in :meth:`record_events`. Returns ``False``, writing nothing, when the store
        already held this (run, step index, repeat, head).
        """
        return self.record_events(run_id, stream, step, [(head, data)], measured_at,
                                  setting) == 1

    def record_events(self, run_id: int, stream: str, step: StepLike, events: Sequence[Event],
                      measured_at: datetime | None = None,
                      setting: str | Mapping[str, Mapping[str, int]] | None = None) -> int:
        """Store the events of one step, one per meter head (``events``: (head, data), heads
        distinct), in one transaction: all are stored, or, when one is refused, none.
        Returns how many were new (a head already stored at the step is kept as it was).

        ``setting`` is the levels of every luminaire at the step: its stored text
        (:func:`rig.store.settings.encode_setting`) or the mapping luminaire -> {channel:
        level}; left out (None), the step's own ``setting`` is taken when it is such a text
        or mapping, and NULL stored when the step has none (a one-luminaire run). A
        :class:`rig.campaign.plan.Step`'s setting holds level tuples without the channel
        names: give it as ``setting=setting_json(step.setting, channels_of)``.
        """
        keys = self._recording_keys(run_id, stream)
        table, head, rows = self._event_rows(run_id, stream, step, keys, events, measured_at,
                                             setting)
        return self._insert_step(table, head, rows)

    def _insert_step(self, table: str, head: tuple, rows: list[tuple[list[str], tuple]]
                     ) -> int:
        """Insert a step's event rows in one transaction; how many were new."""
        if len(rows) == 1:  # one statement in autocommit mode: its own transaction
            return int(self._insert_row(table, head, *rows[0]))
        with self._transaction():
            return sum(self._insert_row(table, head, columns, values)
                       for columns, values in rows)

    def _event_rows(self, run_id: int, stream: str, step: StepLike,
                    keys: Mapping[str, dict[str, Any]], events: Sequence[Event],
                    measured_at: datetime | None, setting: Any
                    ) -> tuple[str, tuple, list[tuple[list[str], tuple]]]:
        """(table, event head, (columns, values) per event) of one step's events, every
        event checked before any is written."""
        where = f"{self.path}: run {run_id} {stream} event"
        head = self._event_head(run_id, step)
        text = _step_setting(step, setting, f"{where} at step {step.index}")
        if isinstance(events, Mapping) or not events:
            raise StoreError(f"{where}s at step {step.index}: expected a non-empty list of "
                             "(head, data)")
        heads = [event[0] if isinstance(event, tuple | list) and len(event) == 2 else None
                 for event in events]
        for name in heads:
            if not isinstance(name, str):
                raise StoreError(f"{where}s at step {step.index}: each event is (head, "
                                 f"data) with head a string; got head {name!r}")
        if stream not in HEADED_STREAMS and any(heads):
            raise StoreError(f"{where}: head {next(h for h in heads if h)!r}: only the "
                             f"{', '.join(HEADED_STREAMS)} stream has heads; give ''")
        twice = sorted({h for h in heads if heads.count(h) > 1})
        if twice:
            raise StoreError(f"{where}s at step {step.index}: head(s) "
                             f"{', '.join(map(repr, twice))} given twice; one event per head")
        rows = []
        for name, (_, data) in zip(heads, events, strict=True):
            columns, values = self._event_values(run_id, stream, keys, data, measured_at)
            extra = {"head": name} if stream in HEADED_STREAMS else {}
            rows.append(([*columns, *extra, "setting"], (*values, *extra.values(), text)))
        return STREAM_TABLES[stream], head, rows

    def _event_values(self, run_id: int, stream: str, keys: Mapping[str, dict[str, Any]],
                      data: Mapping[str, Any], measured_at: datetime | None
                      ) -> tuple[list[str], tuple]:
        """The storage columns and values of an event, checked against ``keys``."""
        values = encode_event(keys, data, f"{self.path}: run {run_id} {stream} event")
        columns = [c.name for c in event_columns(keys)]
        return ([*columns, "measured_at"],
                (*(values[c] for c in columns), timestamp(measured_at)))

    def record_failure(self, run_id: int, step: StepLike, *, device: str, command: str,
                       message: str, at: datetime | None = None) -> None:
        """Record a device failure at a step (the ``skip`` policy, or each failed retry)."""
        self._execute(
            "INSERT INTO failures (run_id, step_index, repeat, device, command, message, at) "
            "VALUES (?, ?, ?, ?, ?, ?, ?)",
            (run_id, step.index, step.repeat, device, command, message, timestamp(at)))

    def done_steps(self, run_id: int, stream: str | None = None) -> set[tuple[int, int]]:
        """(step_index, repeat) stored for ``stream``, or, by default, for every stream of
        the run: a step whose meter reading was stored but not its spectrum is not done."""
        if stream is not None and stream not in STREAMS:
            raise StoreError(f"stream {stream!r}: expected one of {', '.join(STREAMS)}")
        streams = [stream] if stream else self.run(run_id).streams
        done: set[tuple[int, int]] | None = None
        for name in streams:
            rows = set(self._execute(f"SELECT step_index, repeat FROM {STREAM_TABLES[name]} "
                                        "WHERE run_id = ?", (run_id,)))
            done = rows if done is None else done & rows
        return done or set()

    # -- reading ------------------------------------------------------------------------

    def runs(self) -> list[RunRecord]:
        return [self.run(r[0]) for r in self._execute("SELECT run_id FROM runs "
                                                         "ORDER BY run_id")]

    def run(self, run_id: int) -> RunRecord:
        if not 1 <= run_id <= MAX_RUN_ID:  # no store holds it, and SQL cannot bind it
            self._require_runs(run_id)
        row = self._execute(
            "SELECT run_id, uid, campaign_name, campaign_toml, rig_toml, software_version, "
            "device_identities, virtual, plan_steps, started_at, stopped_at, status, "
            "stop_reason, lab_toml, run_kind FROM runs WHERE run_id = ?", (run_id,)).fetchone()
        if row is None:
            self._require_runs(run_id)
        streams = tuple(r[0] for r in self._execute(
            "SELECT stream FROM descriptors WHERE run_id = ? ORDER BY stream", (run_id,)))
        try:
            return RunRecord(row[0], row[1], row[2], row[3], row[4], row[5], json.loads(row[6]),
                             bool(row[7]), row[8], datetime.fromisoformat(row[9]),
                             datetime.fromisoformat(row[10]) if row[10] else None, row[11],
                             row[12], streams, row[13], row[14])
        except (TypeError, ValueError) as error:
            raise StoreError(f"{self.path}: damaged store: the row of run {run_id} in table "
                             f"runs cannot be read ({error})") from None

    def descriptors(self, run_id: int) -> dict[str, dict[str, Any]]:
        """Per stream: data key -> {dtype, shape, units, nullable, ...}."""
        self._require_runs(run_id)
        found = {}
        for stream, keys in self._execute(
                "SELECT stream, data_keys FROM descriptors WHERE run_id = ?", (run_id,)):
            try:
                found[stream] = json.loads(keys)
            except ValueError as error:
                raise StoreError(f"{self.path}: damaged store: the {stream} descriptor of run "
                                 f"{run_id} is not JSON ({error})") from None
        return found

    def spectra_array(self, run_id: int, kinds: Iterable[str] | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(levels (N, 4) int64, wavelength_nm (W,) float64, values (N, W) float64) of the
        run's spectra of ``kinds`` (default all), ordered by (step_index, repeat)."""
        self._require_runs(run_id)
        kinds = tuple(kinds or KINDS)
        rows = self._execute(
            f"SELECT {', '.join(LEVEL_COLUMNS)}, wavelength_start_nm, "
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
        blob = b"".join(r[8] for r in rows)
        if dtype not in BLOB_DTYPES or len(blob) != len(rows) * count * BLOB_DTYPES[dtype]:
            raise StoreError(f"{self.path}: damaged store: run {run_id}'s spectra do not hold "
                             f"{count} values of {dtype!r} each")
        values = np.frombuffer(blob, dtype=dtype).reshape(-1, count)
        levels = np.array([r[:4] for r in rows], dtype=np.int64)
        return levels, start + step * np.arange(count), values.astype(np.float64)

    def run_log(self, run_id: int) -> list[tuple[str, str]]:
        """(time, message) of the run's log lines, in order."""
        return list(self._execute("SELECT at, message FROM run_log WHERE run_id = ? "
                                     "ORDER BY log_id", (run_id,)))

    def rows(self, sql: str, params: Sequence[Any] = ()) -> tuple[list[str], list[tuple]]:
        """(column names, rows) of a query (``?`` placeholders): what the readers build
        frames from. Names are spelled as in the schema (``X``), on every backend."""
        cursor = self._execute(sql, tuple(params))
        return self._column_names(cursor), cursor.fetchall()

    def require_runs(self, *run_ids: int) -> None:
        """Refuse a run id that is not here, so a reader never mistakes it for an empty run."""
        self._require_runs(*run_ids)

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
        if np.unique(step_index).size != step_index.size:
            raise StoreError(f"{self.path}: simulated XYZ of run {grid_run_id}: step_index "
                             "holds a step twice; give each step once")
        self._require_runs(grid_run_id, char_run_id)
        now = timestamp()
        rows = [(grid_run_id, char_run_id, int(i),
                 *(float(v) if math.isfinite(v) else None for v in xyz), software_version, now)
                for i, xyz in zip(step_index, XYZ, strict=True)]
        with self._transaction():
            self._execute("DELETE FROM simulated_xyz WHERE grid_run_id = ? "
                             "AND char_run_id = ?", (grid_run_id, char_run_id))
            self._executemany("INSERT INTO simulated_xyz VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                              rows)
        return len(rows)

    # -- internals ----------------------------------------------------------------------

    def _log(self, run_id: int, message: str) -> None:
        self._execute("INSERT INTO run_log (run_id, at, message) VALUES (?, ?, ?)",
                         (run_id, timestamp(), message))

    def _status(self, run_id: int) -> str:
        row = self._execute("SELECT status FROM runs WHERE run_id = ?", (run_id,)).fetchone()
        return f"status {row[0]}" if row else "no such run"

    def _recording_keys(self, run_id: int, stream: str) -> dict[str, dict[str, Any]]:
        """The stream's data keys, after checking the run records now and has the stream."""
        if stream not in STREAMS:
            raise StoreError(f"stream {stream!r}: expected one of {', '.join(STREAMS)}")
        row = self._execute("SELECT status FROM runs WHERE run_id = ?", (run_id,)).fetchone()
        if row is None:
            raise StoreError(f"{self.path}: no run {run_id}")
        if row[0] != "running":
            raise StoreError(f"{self.path}: run {run_id} is {row[0]}; resume_run({run_id}) "
                             "before recording into it")
        if (run_id, stream) not in self._descriptors:
            descriptor = self.descriptors(run_id).get(stream)
            if descriptor is None:
                raise StoreError(f"{self.path}: run {run_id} has no {stream!r} stream; name it "
                                 "in start_run(streams=...)")
            self._descriptors[(run_id, stream)] = descriptor
        return self._descriptors[(run_id, stream)]

    @staticmethod
    def _event_head(run_id: int, step: StepLike) -> tuple:
        """(run_id, step_index, repeat, kind, level_R, level_G, level_B, level_Y)."""
        if step.kind not in KINDS:
            raise StoreError(f"step kind {step.kind!r}: expected one of {', '.join(KINDS)}")
        levels = tuple(int(v) for v in step.levels)
        if len(levels) != 4:
            raise StoreError(f"step levels {step.levels!r}: expected (R, G, B, Y)")
        return (run_id, int(step.index), int(step.repeat), step.kind, *levels)

    def _insert_row(self, table: str, head: tuple, columns: list[str], values: tuple) -> bool:
        """Insert one event row; False (nothing written) when its step (and head) is stored
        already. ``columns`` may lack those that a spool entry written before schema 4
        lacks (``head``, ``setting``): they take their defaults."""
        marks = ", ".join("?" * (len(head) + len(values)))
        key = EVENT_KEYS[table]
        inserted = self._execute(
            f"INSERT INTO {table} (run_id, step_index, repeat, kind, "
            f"{', '.join(LEVEL_COLUMNS)}, {', '.join(columns)}) VALUES ({marks}) "
            f"ON CONFLICT ({', '.join(key)}) DO NOTHING", head + values).rowcount
        if inserted:
            return True
        run_id, index, repeat, kind, *levels = head
        row = dict(zip(columns, values, strict=True))
        extra = {name: row.get(name, "") for name in key[3:]}  # the head: '' by default
        compared = ["kind", *LEVEL_COLUMNS, *(["setting"] if "setting" in row else [])]
        stored = self._execute(
            f"SELECT {', '.join(compared)} FROM {table} WHERE run_id = ? AND step_index = ? "
            "AND repeat = ?" + "".join(f" AND {name} = ?" for name in extra),
            (run_id, index, repeat, *extra.values())).fetchone()
        given = (kind, *levels, *([row["setting"]] if "setting" in row else []))
        if tuple(stored) != given:
            at = "".join(f" {name} {value!r}" for name, value in extra.items() if value)
            n = 1 + len(LEVEL_COLUMNS)
            setting = (f" (setting {stored[n]}, now {given[n]})"
                       if len(given) > n and stored[n] != given[n] else "")
            raise StoreError(
                f"{self.path}: run {run_id} step {index} repeat {repeat}{at} is stored as "
                f"{stored[0]} {tuple(stored[1:n])}, now given as {kind} {tuple(levels)}"
                f"{setting}: the plan has changed since the run started; resume from the "
                "campaign text in the run record")
        return False

    def _require_runs(self, *run_ids: int) -> None:
        ids = [r[0] for r in self._execute("SELECT run_id FROM runs ORDER BY run_id")]
        for run_id in run_ids:
            if run_id not in ids:
                raise UnknownRunError(f"{self.path}: no run {run_id} (runs here: "
                                      f"{', '.join(map(str, ids)) or 'none'})")


def _step_setting(step: StepLike, setting: Any, where: str) -> str | None:
    """The stored text of a step's setting: ``setting`` when given, else the step's own
    when it is a text or a mapping; None (NULL) when neither has one."""
    if setting is None:
        setting = getattr(step, "setting", None)
        if setting is not None and not isinstance(setting, str | Mapping):
            luminaires = ", ".join(str(item[0]) for item in setting)
            raise StoreError(f"{where}: the step's setting ({luminaires}) holds levels "
                             "without their channel names; pass setting=setting_json("
                             "step.setting, channels_of) (rig.store.settings)")
    return setting_text(setting, f"{where}: setting")


# -- checking and encoding an event against its descriptor ------------------------------

def _check_scalar(key: dict[str, Any], value: Any) -> Any:
    """The value as stored, or raise ValueError saying what the dtype wants."""
    dtype = key["dtype"]
    if value is None:
        if key.get("nullable", False):
            return None
        raise ValueError("is None, but the key is not nullable")
    if dtype == "boolean":
        if not isinstance(value, bool | np.bool_):
            raise ValueError(f"{value!r} is not a boolean")
        return bool(value)
    if dtype == "integer":
        if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
            raise ValueError(f"{value!r} is not an integer")
        return int(value)
    if dtype == "number":
        if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.number):
            raise ValueError(f"{value!r} is not a number")
        if not math.isfinite(value):
            raise ValueError(f"{value!r} is not finite")
        return float(value)
    if dtype == "string":
        if not isinstance(value, str):
            raise ValueError(f"{value!r} is not a string")
        return value
    raise ValueError(f"unknown dtype {dtype!r} in the descriptor")


def _encode_array(name: str, key: dict[str, Any], value: Any,
                  sizes: dict[str, int]) -> dict[str, Any]:
    array = np.asarray(value)
    if array.ndim != 1 or array.size == 0 or not np.issubdtype(array.dtype, np.number):
        raise ValueError(f"of shape {array.shape} and dtype {array.dtype}: expected a "
                         "non-empty 1-D array of numbers")
    dim = key["shape"][0]
    if sizes.setdefault(dim, array.size) != array.size:
        raise ValueError(f"has {array.size} values, but {dim} is {sizes[dim]}")
    array = array.astype(np.float64)
    if key["encoding"] == "grid":
        if not np.all(np.isfinite(array)):
            raise ValueError("holds a value that is not finite")
        stem = name.removesuffix("_nm")
        step = float(array[1] - array[0]) if array.size > 1 else 1.0
        uniform = np.allclose(np.diff(array), step, rtol=0, atol=1e-9 * max(1.0, abs(step)))
        if not (step > 0 and uniform):
            raise ValueError("is not a uniform increasing grid")
        return {f"{stem}_start_nm": float(array[0]), f"{stem}_step_nm": step,
                f"{stem}_count": array.size}
    return {"value_dtype": "<f8", name: array.astype("<f8").tobytes()}


def encode_event(keys: Mapping[str, dict[str, Any]], data: Mapping[str, Any],
                 where: str) -> dict[str, Any]:
    """The storage columns of an event (see :func:`rig.store.schema.event_columns`), after
    checking ``data`` against the descriptor ``keys``: the same keys, each of its dtype."""
    missing = [k for k in keys if k not in data]
    unknown = [k for k in data if k not in keys]
    if missing or unknown:
        raise StoreError(f"{where}: data keys do not match the descriptor"
                         + (f"; missing {', '.join(missing)}" if missing else "")
                         + (f"; unknown {', '.join(unknown)}" if unknown else "")
                         + f" (descriptor keys: {', '.join(keys)})")
    columns: dict[str, Any] = {}
    sizes: dict[str, int] = {}
    for name, key in keys.items():
        try:
            if key["dtype"] == "array":
                columns.update(_encode_array(name, key, data[name], sizes))
            else:
                columns[name] = _check_scalar(key, data[name])
        except ValueError as error:
            raise StoreError(f"{where}: key {name!r} ({key['dtype']}): {error}") from None
    return columns
