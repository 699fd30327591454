"""``rig store upgrade``: take a store written by an older schema to the current one.

A store is never changed silently: :class:`rig.store.store.Store` refuses an
older schema and names this command. The upgrade first copies the file
(SQLite's online backup, so a store in WAL mode is copied whole) to
``PATH.v<N>.bak``, then applies every step of :data:`rig.store.schema.MIGRATIONS`
in one transaction, rewrites each run's descriptors to the current data keys
(keys the old schema lacked are marked nullable: older rows hold NULL there),
and records the step in the ``migrations`` table. Nothing measured is changed.

A PostgreSQL store (``--db postgresql://...``) is upgraded the same way, its DDL
rendered for PostgreSQL, in one transaction (PostgreSQL's DDL is transactional, so a
failed upgrade leaves the store as it was); there is no file to copy, so the backup is
the lab's (``pg_dump``), taken before. It runs as the role that owns the tables.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rig import __version__
from rig.errors import InputError, NotAStoreError, StoreError
from rig.store.schema import (
    ADDED_IN_2,
    METER_DATA_KEYS,
    SCHEMA_VERSION,
    added_in_4_sql,
    meter_rebuild_sql,
    migrations_sql,
    spectrometer_data_keys,
)
from rig.store.store import BUSY_TIMEOUT_S, is_server_target, timestamp


@dataclass(frozen=True)
class Upgrade:
    path: Path | str
    from_version: int
    to_version: int
    backup: Path | None
    """The copy of the file as it was; None when nothing needed doing (and for a
    PostgreSQL store, whose backup is the lab's)."""


def _version(db: sqlite3.Connection, path: Path) -> int:
    tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    if "schema_version" not in tables:
        raise NotAStoreError(f"{path}: not a spectral-rig store (no schema_version table); "
                             "nothing was changed")
    versions = [r[0] for r in db.execute("SELECT version FROM schema_version")]
    if len(versions) != 1 or not isinstance(versions[0], int):
        raise StoreError(f"{path}: damaged store: schema_version holds {versions!r}")
    return versions[0]


def _descriptor_v2(stream: str, old: dict) -> dict:
    unit = old.get("spectral_values", {}).get("units", "W/(m^2 nm)")
    keys = METER_DATA_KEYS if stream == "meter" else spectrometer_data_keys(unit)
    new = json.loads(json.dumps(keys))
    for name in ADDED_IN_2[stream]:
        new[name]["nullable"] = True
        new[name]["note"] = "not recorded before store schema version 2: NULL in older rows"
    return new


def _to_2(execute: Callable[[str, tuple], Any], dialect: str) -> None:
    for statement in migrations_sql(dialect)[1]:
        execute(statement, ())
    rows = execute("SELECT run_id, stream, data_keys FROM descriptors", ()).fetchall()
    for run_id, stream, keys in rows:
        execute("UPDATE descriptors SET data_keys = ? WHERE run_id = ? AND stream = ?",
                (json.dumps(_descriptor_v2(stream, json.loads(keys)), sort_keys=True),
                 run_id, stream))


def _to_3(execute: Callable[[str, tuple], Any], dialect: str) -> None:
    """Every run so far is a campaign's (the column's default); descriptors are kept."""
    for statement in migrations_sql(dialect)[2]:
        execute(statement, ())


def _to_4(execute: Callable[[str, tuple], Any], dialect: str) -> None:
    """Every reading so far is of a rig's one head ('') with no setting (NULL): the
    columns' defaults; descriptors are kept (head and setting are no data keys). On
    SQLite the meter readings' table is rebuilt from its own definition as the store
    holds it (:func:`rig.store.schema.meter_rebuild_sql`)."""
    if dialect != "sqlite":
        for statement in migrations_sql(dialect)[3]:
            execute(statement, ())
        return
    for statement in added_in_4_sql(dialect):
        execute(statement, ())
    (create,) = execute("SELECT sql FROM sqlite_master WHERE type = 'table' AND "
                        "name = 'meter_readings'", ()).fetchone()
    for statement in meter_rebuild_sql(create):
        execute(statement, ())


STEPS = {1: _to_2, 2: _to_3, 3: _to_4}


def _apply(execute: Callable[[str, tuple], Any], version: int, dialect: str) -> None:
    for step in range(version, SCHEMA_VERSION):
        STEPS[step](execute, dialect)
        execute("INSERT INTO migrations VALUES (?, ?, ?, ?)",
                (step, step + 1, __version__, timestamp()))
    execute("UPDATE schema_version SET version = ?", (SCHEMA_VERSION,))


def upgrade_store(path: str | Path) -> Upgrade:
    """Upgrade the store at ``path`` (a file, or a PostgreSQL URL) to
    :data:`SCHEMA_VERSION`, keeping a backup of a file."""
    if is_server_target(path):
        return _upgrade_server(str(path))
    path = Path(path)
    if not path.is_file() or path.stat().st_size == 0:
        raise InputError(f"--db {path}: no such store" if not path.exists()
                         else f"--db {path}: not a spectral-rig store")
    try:
        db = sqlite3.connect(path, timeout=BUSY_TIMEOUT_S, isolation_level=None)
    except sqlite3.Error as error:
        raise NotAStoreError(f"{path}: cannot be opened as a store ({error})") from None
    try:
        version = _version(db, path)
        if version == SCHEMA_VERSION:
            return Upgrade(path, version, version, None)
        if version > SCHEMA_VERSION:
            raise NotAStoreError(f"{path}: schema version {version} is newer than this "
                                 f"spectral-rig's ({SCHEMA_VERSION}); nothing was changed")
        backup = path.with_name(f"{path.name}.v{version}.bak")
        if backup.exists():
            raise StoreError(f"{path}: the backup {backup} exists already; move it away "
                             "first, so no earlier copy is overwritten")
        with sqlite3.connect(backup) as copy:
            db.backup(copy)
        copy.close()
        db.execute("BEGIN IMMEDIATE")
        try:
            _apply(db.execute, version, "sqlite")
            db.execute("COMMIT")
        except BaseException:
            db.execute("ROLLBACK")
            raise
        return Upgrade(path, version, SCHEMA_VERSION, backup)
    except sqlite3.DatabaseError as error:
        if "not a database" in str(error):
            raise NotAStoreError(f"{path}: not a spectral-rig store ({error}); nothing was "
                                 "changed") from None
        raise StoreError(f"{path}: upgrade failed, nothing was changed ({error})") from None
    finally:
        db.close()


def _upgrade_server(target: str) -> Upgrade:
    import psycopg

    from rig.store.postgres import USER_TABLES, connect, one_line, pg_sql

    db = connect(target)

    def execute(sql: str, params: tuple) -> Any:
        return db.execute(pg_sql(sql), params)

    try:
        with db.transaction():
            tables = {r[0] for r in execute(USER_TABLES, ())}
            if "schema_version" not in tables:
                raise NotAStoreError(f"{target}: not a spectral-rig store (no schema_version "
                                     "table); nothing was changed")
            # one upgrade at a time, and no store opened meanwhile sees half of one
            execute("LOCK TABLE schema_version IN ACCESS EXCLUSIVE MODE", ())
            versions = [r[0] for r in execute("SELECT version FROM schema_version", ())]
            if len(versions) != 1 or not isinstance(versions[0], int):
                raise StoreError(f"{target}: damaged store: schema_version holds {versions!r}")
            version = versions[0]
            if version > SCHEMA_VERSION:
                raise NotAStoreError(f"{target}: schema version {version} is newer than this "
                                     f"spectral-rig's ({SCHEMA_VERSION}); nothing was changed")
            if version < SCHEMA_VERSION:
                _apply(execute, version, "postgresql")
        return Upgrade(target, version, SCHEMA_VERSION, None)
    except psycopg.Error as error:
        raise StoreError(f"{target}: upgrade failed, nothing was changed ({one_line(error)}); "
                         "run it as the role that owns the tables") from None
    finally:
        db.close()
