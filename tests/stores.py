"""Direct SQL on a store of either backend, for tests that look beneath the Store."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from rig.store.store import is_server_target


def execute(db, sql: str, params: tuple = ()) -> list[tuple]:
    """Run one statement on the store ``db`` outside the Store (``?`` placeholders);
    return its rows."""
    if is_server_target(db):
        import psycopg

        with psycopg.connect(db, autocommit=True) as connection:
            cursor = connection.execute(sql.replace("?", "%s"), params)
            return cursor.fetchall() if cursor.description else []
    with sqlite3.connect(Path(db), timeout=10) as connection:
        return connection.execute(sql, params).fetchall()


def count(db, table: str, run_id: int | None = None) -> int:
    """Rows of ``table`` (of one run); 0 while the store or the table is not there yet."""
    if not is_server_target(db) and not Path(db).exists():
        return 0
    where = "" if run_id is None else f" WHERE run_id = {int(run_id)}"
    try:
        return execute(db, f"SELECT COUNT(*) FROM {table}{where}")[0][0]
    except Exception as error:  # the schema not written yet
        if "no such table" in str(error) or "does not exist" in str(error):
            return 0
        raise
