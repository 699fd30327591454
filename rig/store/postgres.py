"""The server backend: a store in a PostgreSQL database (psycopg 3), shared by a lab.

``--db postgresql://USER@HOST:PORT/DBNAME`` (or ``postgres://``, or a libpq
``service=NAME``) opens it; every libpq option in the URL or service (TLS:
``sslmode``, ``sslrootcert``, ...) passes through to libpq untouched. A
password is refused there: it would show in the process list, the shell's
history and every message that names the store; libpq takes it from
``~/.pgpass`` (``PGPASSFILE``), a service file or its environment.

The same guarantees as the embedded store:

- each reading is one autocommitted ``INSERT`` with ``synchronous_commit =
  on``: committed and on the server's disk before ``record_event`` returns;
- the run lock is a session-level advisory lock on the server per run
  (:data:`LOCK_CLASS`, run id), so two runners on two machines cannot
  measure one run; the server drops it when the runner's connection ends;
- the schema version is checked on open; ``rig store upgrade`` migrates;
- if the server or the network goes away mid-run, the reading in hand is kept
  in the local spool (:mod:`rig.store.spool`) and the store retries with
  back-off (:data:`RETRY_ENV`), so the sweep waits at the current step; once
  the server answers again the spool is delivered (idempotently: a reading is
  keyed by its run, step index and repeat) and the run goes on, or, past the
  retry time, the command stops and ``rig resume`` delivers the spool later.
"""

from __future__ import annotations

import logging
import math
import os
import re
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from datetime import datetime
from typing import Any, TypeVar

import psycopg
from psycopg import errors as pg_errors
from psycopg.conninfo import conninfo_to_dict

from rig.errors import (
    InputError,
    NotAStoreError,
    RunLockedError,
    StoreError,
    StoreUnavailableError,
)
from rig.store.schema import COLUMN_NAMES, SCHEMA_VERSION, schema_sql
from rig.store.spool import Spool
from rig.store.store import Event, StepLike, Store, check_schema_version, timestamp

log = logging.getLogger(__name__)
T = TypeVar("T")

LOCK_CLASS = 0x52494701
"""The first key of spectral-rig's advisory locks (the second is the run id; 0 guards
the creation of the schema), so they cannot clash with another application's."""
LOCK_GRACE_S = 1.0
"""How long taking a run's lock tries before it refuses."""
RETRY_ENV = "RIG_STORE_RETRY_S"
RETRY_DEFAULT_S = 600.0
"""How long a run waits for a server that went away before it stops (10 minutes)."""
BACKOFF_FIRST_S, BACKOFF_MAX_S = 0.1, 5.0
"""The first wait before reconnecting, doubled at each failed try up to the longest."""
CONNECT_DEFAULTS = {"connect_timeout": "10", "application_name": "spectral-rig",
                    "keepalives": "1", "keepalives_idle": "10", "keepalives_interval": "5",
                    "keepalives_count": "3"}
"""libpq options set unless the URL or service sets them: give up on a silent network
within seconds instead of the operating system's hours."""
_PASSWORD_HINT = ("put it in ~/.pgpass (or the file PGPASSFILE names) or a service file "
                  "(PGSERVICEFILE), never on the command line")


def check_target(target: str) -> dict[str, str]:
    """The libpq options of ``--db``; a URL or string that holds a password is refused."""
    try:
        options = conninfo_to_dict(target)
    except psycopg.ProgrammingError as error:
        raise InputError(f"--db: not a PostgreSQL URL or libpq connection string "
                         f"({one_line(error)})") from None
    if "password" in options:
        raise InputError(f"--db: a password in the URL would show in the process list, "
                         f"the shell's history and messages; {_PASSWORD_HINT}")
    return options


def retry_seconds() -> float:
    text = os.environ.get(RETRY_ENV)
    if text is None:
        return RETRY_DEFAULT_S
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < 0:
        raise InputError(f"{RETRY_ENV}={text!r}: expected a number of seconds >= 0")
    return value


USER_TABLES = ("SELECT table_name FROM information_schema.tables "
               "WHERE table_schema = current_schema()")
"""The tables of the connection's schema: where a store's tables are, or none."""


def pg_sql(sql: str) -> str:
    """A statement written with ``?`` placeholders (as every store's SQL is) in psycopg's
    ``%s`` style, a literal ``%`` doubled."""
    return sql.replace("%", "%%").replace("?", "%s")


def one_line(error: BaseException) -> str:
    return re.sub(r"\s+", " ", str(error)).strip() or type(error).__name__


def connect(target: str, *, read_only: bool = False) -> psycopg.Connection:
    """An autocommit connection to the server of ``target``, each commit durable; raises
    :class:`_ConnectionLost` when the server cannot be reached."""
    options = check_target(target)
    extra = {k: v for k, v in CONNECT_DEFAULTS.items() if k not in options}
    try:
        connection = psycopg.connect(target, autocommit=True, **extra)
    except psycopg.OperationalError as error:
        text = one_line(error)
        if re.search(r'database "[^"]*" does not exist', text):
            raise InputError(f"--db {target}: {text}; create it first (createdb, or CREATE "
                             "DATABASE as in docs/storage.md)") from None
        if re.search(r"password|authentication", text):
            raise StoreError(f"{target}: the server refused the login ({text}); "
                             f"{_PASSWORD_HINT}") from None
        raise _ConnectionLost(f"{target}: cannot connect to the PostgreSQL server ({text})"
                              ) from None
    try:
        connection.execute("SET synchronous_commit = on")
        if read_only:
            connection.execute("SET default_transaction_read_only = on")
    except psycopg.Error as error:
        connection.close()
        raise _ConnectionLost(f"{target}: the connection failed ({one_line(error)})") from None
    return connection


class _ConnectionLost(StoreUnavailableError):
    """The connection to the server broke (or could not be made)."""


class PostgresStore(Store):
    """A measurement store in the PostgreSQL database that ``target`` names."""

    def __init__(self, target: str, *, read_only: bool = False, create: bool = True) -> None:
        self.path = str(target)
        self.read_only = read_only
        self._target = self.path
        self._descriptors = {}
        self._uids: dict[int, str] = {}
        self._locks: set[int] = set()
        self._running: set[int] = set()
        """Runs locked by this store and seen running: only the lock's holder records
        into a run or stops it, so their status needs no asking per reading."""
        self._retry_s = retry_seconds()
        self._sleep: Callable[[float], None] = time.sleep
        self._db = connect(self._target, read_only=read_only)
        try:
            self._configure(create)
        except BaseException:
            self._db.close()
            raise

    def close(self) -> None:
        self._db.close()

    # -- statements ---------------------------------------------------------------------

    def _mapped(self, error: psycopg.Error) -> StoreError:
        text = one_line(error)
        if self._db.broken or self._db.closed or isinstance(error, pg_errors.AdminShutdown):
            return _ConnectionLost(f"{self.path}: the connection to the server was lost "
                                   f"({text})")
        if isinstance(error, pg_errors.ReadOnlySqlTransaction):
            return StoreError(f"{self.path}: the store is opened read-only ({text}); use a "
                              "command that only reads it")
        if isinstance(error, pg_errors.InsufficientPrivilege):
            return StoreError(f"{self.path}: permission denied ({text}); this role may not "
                              "do that: see the roles in docs/storage.md")
        if isinstance(error, pg_errors.UndefinedTable | pg_errors.UndefinedColumn):
            return StoreError(f"{self.path}: damaged store ({text})")
        return StoreError(f"{self.path}: store error ({text})")

    def _execute(self, sql: str, params: Sequence[Any] = ()) -> psycopg.Cursor:
        try:
            return self._db.execute(pg_sql(sql), tuple(params))
        except psycopg.Error as error:
            raise self._mapped(error) from None

    def _executemany(self, sql: str, rows: Iterable[Sequence[Any]]) -> None:
        try:
            with self._db.cursor() as cursor:
                cursor.executemany(pg_sql(sql), [tuple(r) for r in rows])
        except psycopg.Error as error:
            raise self._mapped(error) from None

    @contextmanager
    def _transaction(self) -> Iterator[None]:
        try:
            with self._db.transaction():
                yield
        except psycopg.Error as error:
            raise self._mapped(error) from None

    def _column_names(self, cursor: Any) -> list[str]:
        return [COLUMN_NAMES.get(d.name, d.name) for d in cursor.description]

    # -- opening ------------------------------------------------------------------------

    def _tables(self) -> set[str]:
        return {r[0] for r in self._execute(USER_TABLES)}

    def _configure(self, create: bool) -> None:
        tables = self._tables()
        if tables:
            self._check_schema(tables)  # before any write: a foreign database stays untouched
            return
        if not create or self.read_only:
            raise InputError(f"--db {self.path}: no such store (the database holds no "
                             "tables); `rig run --db ...` with a role that may create tables "
                             "makes one")
        with self._transaction():  # a second process creating at once waits here
            self._execute("SELECT pg_advisory_xact_lock(?::int4, 0)", (LOCK_CLASS,))
            if not self._tables():
                for statement in schema_sql("postgresql"):
                    self._execute(statement)
                self._execute("INSERT INTO schema_version VALUES (?, ?)",
                              (SCHEMA_VERSION, timestamp()))

    def _check_schema(self, tables: set[str]) -> None:
        if "schema_version" not in tables:
            raise NotAStoreError(f"{self.path}: a PostgreSQL database but not a spectral-rig "
                                 f"store (no schema_version table; it holds "
                                 f"{', '.join(sorted(tables)[:5])}); nothing was written "
                                 "into it")
        versions = [r[0] for r in self._execute("SELECT version FROM schema_version")]
        check_schema_version(self.path, versions, tables,
                             "one transaction, as the tables' owner; back up with pg_dump "
                             "first")

    # -- the run lock -------------------------------------------------------------------

    def _try_lock(self, run_id: int) -> bool:
        return bool(self._execute("SELECT pg_try_advisory_lock(?::int4, ?::int4)",
                                  (LOCK_CLASS, run_id)).fetchone()[0])

    @contextmanager
    def lock_run(self, run_id: int) -> Iterator[None]:
        """Hold the run's advisory lock on the server for the block."""
        self.require_runs(run_id)
        # a runner that just died may still hold it for a moment, until the server has
        # seen its connection end: a resume right after a kill waits that long, no more
        deadline = time.monotonic() + LOCK_GRACE_S
        while not (locked := self._try_lock(run_id)) and time.monotonic() < deadline:
            self._sleep(0.05)
        if not locked:
            holder = self._execute(
                "SELECT pid FROM pg_locks WHERE locktype = 'advisory' AND granted "
                "AND classid = ?::int4::oid AND objid = ?::int4::oid AND objsubid = 2 "
                "AND database = (SELECT oid FROM pg_database "
                "WHERE datname = current_database())", (LOCK_CLASS, run_id)).fetchone()
            who = f" held by server process {holder[0]}" if holder else ""
            raise RunLockedError(f"{self.path}: run {run_id} is being measured by another "
                                 f"process (the server's advisory lock of the run{who}); "
                                 "wait for it or stop it first")
        self._locks.add(run_id)
        # what recording needs, fetched now: a reading taken while the server is away
        # must be spooled without asking it
        self._run_uid(run_id)
        for stream, keys in self.descriptors(run_id).items():
            self._descriptors[(run_id, stream)] = keys
        try:
            yield
        finally:
            self._locks.discard(run_id)
            self._running.discard(run_id)
            if not (self._db.broken or self._db.closed):
                try:
                    self._execute("SELECT pg_advisory_unlock(?::int4, ?::int4)",
                                  (LOCK_CLASS, run_id))
                except StoreError:
                    pass  # the connection went: the server dropped the lock with it

    # -- riding out an outage -----------------------------------------------------------

    def _reconnect(self) -> None:
        self._db.close()
        self._db = connect(self._target, read_only=self.read_only)
        self._running.clear()  # the lock was free meanwhile: ask each run's status again
        for run_id in sorted(self._locks):
            if not self._try_lock(run_id):
                self._locks.discard(run_id)
                raise RunLockedError(
                    f"{self.path}: run {run_id}'s lock was lost while the server was away, "
                    "and another process holds it now; this runner stops (what it had not "
                    f"stored is in the spool {self._spool(run_id).path})")

    def _retrying(self, what: str, action: Callable[[], T]) -> T:
        """``action()``, reconnecting with back-off while the server cannot be reached,
        for up to :func:`retry_seconds`."""
        delay, lost_since, cause = BACKOFF_FIRST_S, None, ""
        while True:
            try:
                if self._db.broken or self._db.closed:
                    self._reconnect()
                result = action()
            except _ConnectionLost as error:
                now = time.monotonic()
                if lost_since is None:
                    lost_since, cause = now, str(error)
                waited = now - lost_since
                if waited + delay > self._retry_s:
                    raise StoreUnavailableError(
                        f"{cause}; gave up {what} after {waited:.0f} s of retries "
                        f"({RETRY_ENV}={self._retry_s:g})") from None
                log.warning("%s; %s: retrying in %.1f s", error, what, delay)
                self._sleep(delay)
                delay = min(2 * delay, BACKOFF_MAX_S)
                continue
            if lost_since is not None:
                log.warning("%s: the server answers again after %.1f s", self.path,
                            time.monotonic() - lost_since)
            return result

    def _run_uid(self, run_id: int) -> str:
        if run_id not in self._uids:
            self._uids[run_id] = self.run(run_id).uid
        return self._uids[run_id]

    def _spool(self, run_id: int) -> Spool:
        return Spool(self._uids[run_id])

    def _deliver(self, run_id: int) -> int:
        """Store every event of the run's spool (idempotently) in one transaction, so the
        heads of a step arrive together, then empty it."""
        spool = self._spool(run_id)
        entries = spool.entries()
        if entries:
            with self._transaction():
                for table, head, columns, values in entries:
                    self._insert_row(table, (run_id, *head[1:]), columns, values)
        spool.clear()
        return len(entries)

    # -- the writes of a run ------------------------------------------------------------

    def record_events(self, run_id: int, stream: str, step: StepLike, events: Sequence[Event],
                      measured_at: datetime | None = None, setting: Any = None) -> int:
        keys = self._descriptors.get((run_id, stream))
        if keys is None or run_id not in self._uids:  # not locked by this store: ask now
            keys = self._retrying(f"reading run {run_id}'s descriptor",
                                  lambda: self._recording_keys(run_id, stream))
            self._retrying(f"reading run {run_id}", lambda: self._run_uid(run_id))
        table, head, rows = self._event_rows(run_id, stream, step, keys, events, measured_at,
                                             setting)
        spool = self._spool(run_id)
        if not spool.path.exists():  # else earlier readings wait there: keep their order
            try:
                if run_id not in self._running:
                    self._recording_keys(run_id, stream)  # the run is running
                    if run_id in self._locks:
                        self._running.add(run_id)
                return self._insert_step(table, head, rows)
            except _ConnectionLost:
                pass
        spool.append_events(table, head, rows)  # one line: the step's heads go together
        lost_at = time.monotonic()
        count = self._retrying(f"storing run {run_id}'s readings (kept in the spool "
                               f"{spool.path})", lambda: self._deliver(run_id))
        self._retrying(f"logging run {run_id}", lambda: Store.log(
            self, run_id, f"store connection lost for {time.monotonic() - lost_at:.1f} s; "
            f"{count} reading(s) kept in the local spool meanwhile, then stored"))
        return len(rows)

    def record_failure(self, run_id: int, step: StepLike, **kwargs: Any) -> None:
        self._retrying(f"recording a failure of run {run_id}",
                       lambda: Store.record_failure(self, run_id, step, **kwargs))

    def log(self, run_id: int, message: str) -> None:
        self._retrying(f"logging run {run_id}", lambda: Store.log(self, run_id, message))

    def finish_run(self, run_id: int, status: str, reason: str = "") -> None:
        attempts = 0

        def finish() -> None:
            nonlocal attempts
            attempts += 1
            if attempts > 1:  # an earlier try may have committed before the line dropped
                row = self._execute("SELECT status FROM runs WHERE run_id = ?",
                                    (run_id,)).fetchone()
                if row is not None and row[0] == status:
                    return
            if run_id in self._uids:
                self._deliver(run_id)
            self._running.discard(run_id)
            Store.finish_run(self, run_id, status, reason)

        self._retrying(f"recording the stop of run {run_id}", finish)

    def resume_run(self, run_id: int) -> None:
        """Mark the run running again, then deliver what a runner that lost the server
        kept in this machine's spool."""
        Store.resume_run(self, run_id)
        uid = self._run_uid(run_id)
        count = self._deliver(run_id)
        if count:
            Store.log(self, run_id, f"delivered {count} reading(s) kept in the local spool "
                                    f"{Spool(uid).path}")
