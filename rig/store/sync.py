"""``rig sync``: copy runs from one store (a rig PC's SQLite file) into another (the lab's
PostgreSQL server), idempotently.

A run is known in every store by its UUID (``runs.uid``), never by its number, so the
run numbers of two rigs never collide: a run new to the target gets the target's next
number. Then, per run, in one transaction (a sync cut short leaves the target as it
was):

- the run's record: status, stop time and reason follow the source (a run resumed and
  finished on the rig after a sync shows so after the next);
- its events (meter readings, spectra, tune steps), every column (a meter reading's
  head, every event's setting): those whose key (step index, repeat, and head for a
  meter reading) the target lacks; a second sync copies nothing, a run resumed on the
  rig adds only its new rows;
- its failures and log lines: those past the ones already copied (both only grow).

Simulated XYZ are not copied: they follow from the measurements; run ``rig simulate``
on the target. A synced run is the rig's: measure (resume) it on the rig, and sync again.
"""

from __future__ import annotations

from dataclasses import dataclass

from rig.store.schema import EVENT_KEYS, STREAM_TABLES, TABLES_BY_NAME, Table
from rig.store.store import Store


@dataclass(frozen=True)
class SyncedRun:
    source_run: int
    target_run: int
    uid: str
    new: bool
    """True when the run was not in the target before."""
    copied: dict[str, int]
    """Rows copied per table."""

    @property
    def total(self) -> int:
        return sum(self.copied.values())


def _columns(table: Table, *, without: tuple[str, ...] = ()) -> list[str]:
    return [c.name for c in table.columns if c.name not in without]


def _as_stored(table: Table, columns: list[str], row: tuple) -> tuple:
    """Booleans as booleans (SQLite hands back 0/1, PostgreSQL wants true/false)."""
    types = {c.name: c.type for c in table.columns}
    return tuple(bool(v) if types[name] == "boolean" and v is not None else v
                 for name, v in zip(columns, row, strict=True))


def _insert_rows(target: Store, table: str, columns: list[str], rows: list[tuple]) -> None:
    """Insert ``rows`` (run_id first, then ``columns``) into ``table`` of ``target``."""
    if rows:
        target._executemany(f"INSERT INTO {table} (run_id, {', '.join(columns)}) VALUES "
                            f"({', '.join('?' * (len(columns) + 1))})", rows)


def _copy_run(source: Store, target: Store, run_id: int) -> SyncedRun:
    runs = TABLES_BY_NAME["runs"]
    record_columns = _columns(runs, without=("run_id",))
    _, (record,) = source.rows(f"SELECT {', '.join(record_columns)} FROM runs "
                               "WHERE run_id = ?", (run_id,))
    record = dict(zip(record_columns, _as_stored(runs, record_columns, record), strict=True))
    copied: dict[str, int] = {}
    with target._transaction():
        found = target._execute("SELECT run_id, status, stopped_at, stop_reason FROM runs "
                                "WHERE uid = ?", (record["uid"],)).fetchone()
        new = found is None
        if new:
            target_id = int(target._execute(
                f"INSERT INTO runs ({', '.join(record_columns)}) VALUES "
                f"({', '.join('?' * len(record_columns))}) RETURNING run_id",
                tuple(record.values())).fetchone()[0])
            table = TABLES_BY_NAME["descriptors"]
            columns = _columns(table, without=("run_id",))
            _, rows = source.rows(f"SELECT {', '.join(columns)} FROM descriptors "
                                  "WHERE run_id = ?", (run_id,))
            _insert_rows(target, "descriptors", columns, [(target_id, *row) for row in rows])
            copied["runs"] = 1
        else:
            target_id = int(found[0])
            stop = (record["status"], record["stopped_at"], record["stop_reason"])
            if tuple(found[1:]) != stop:
                target._execute("UPDATE runs SET status = ?, stopped_at = ?, stop_reason = ? "
                                "WHERE run_id = ?", (*stop, target_id))
                copied["runs"] = 1
        for name in STREAM_TABLES.values():
            copied[name] = _copy_events(source, target, TABLES_BY_NAME[name], run_id,
                                        target_id)
        for name, order in (("failures", "failure_id"), ("run_log", "log_id")):
            copied[name] = _copy_appended(source, target, TABLES_BY_NAME[name], order,
                                          run_id, target_id)
    return SyncedRun(run_id, target_id, record["uid"], new,
                     {k: v for k, v in copied.items() if v})


def _copy_events(source: Store, target: Store, table: Table, run_id: int,
                 target_id: int) -> int:
    key = EVENT_KEYS[table.name][1:]  # an event's key in its run
    have = {tuple(r) for r in target._execute(
        f"SELECT {', '.join(key)} FROM {table.name} WHERE run_id = ?", (target_id,))}
    columns = _columns(table, without=("run_id",))
    at = [columns.index(name) for name in key]
    _, rows = source.rows(f"SELECT {', '.join(columns)} FROM {table.name} WHERE run_id = ? "
                          f"ORDER BY {', '.join(key)}", (run_id,))
    new = [(target_id, *_as_stored(table, columns, row)) for row in rows
           if tuple(row[i] for i in at) not in have]
    _insert_rows(target, table.name, columns, new)
    return len(new)


def _copy_appended(source: Store, target: Store, table: Table, order: str, run_id: int,
                   target_id: int) -> int:
    (already,) = target._execute(f"SELECT COUNT(*) FROM {table.name} WHERE run_id = ?",
                                 (target_id,)).fetchone()
    columns = _columns(table, without=(order, "run_id"))
    _, rows = source.rows(f"SELECT {', '.join(columns)} FROM {table.name} WHERE run_id = ? "
                          f"ORDER BY {order}", (run_id,))
    new = [(target_id, *row) for row in rows[already:]]
    _insert_rows(target, table.name, columns, new)
    return len(new)


def sync_runs(source_db, target_db, run_id: int | None = None) -> list[SyncedRun]:
    """Copy every run (or run ``run_id``) of the store ``source_db`` into ``target_db``
    (created if it does not exist); return what each run's copy added."""
    with Store.existing(source_db, read_only=True) as source, Store(target_db) as target:
        if run_id is not None:
            source.require_runs(run_id)
        ids = [run_id] if run_id is not None else [r.run_id for r in source.runs()]
        return [_copy_run(source, target, i) for i in ids]
