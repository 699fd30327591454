"""The embedded backend: a store in one SQLite file (stdlib ``sqlite3``).

WAL journal, so readers never block the writer; ``synchronous = FULL``, so a
committed reading survives a power cut; one transaction per event. The run
lock is a ``flock``'d file beside the store, which the kernel releases when
the process dies, even by ``kill -9``.
"""

from __future__ import annotations

import fcntl
import os
import sqlite3
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rig.errors import InputError, NotAStoreError, RunLockedError, StoreError
from rig.store.schema import BUSY_TIMEOUT_S, SCHEMA_VERSION, schema_sql
from rig.store.store import Store, check_schema_version, timestamp


def sqlite_error(path: Path, error: sqlite3.Error) -> StoreError:
    text = str(error)
    if "readonly" in text or "read-only" in text:
        return StoreError(f"{path}: the store is read-only ({text}); make the file and its "
                          "folder writable, or use a command that only reads it")
    if "not a database" in text:
        return NotAStoreError(f"{path}: not a spectral-rig store ({text}); nothing was "
                              "written into it")
    if "malformed" in text:
        return StoreError(f"{path}: damaged store ({text})")
    return StoreError(f"{path}: store error ({text})")


def lock_path(db_path: str | Path, run_id: int) -> Path:
    """The lock file of a run of the SQLite store at ``db_path``."""
    return Path(f"{db_path}.run{run_id}.lock")


class SQLiteStore(Store):
    """A measurement store in the SQLite file ``path``."""

    def __init__(self, path: str | Path, *, read_only: bool = False,
                 create: bool = True) -> None:
        self.path = Path(path)
        self.read_only = read_only
        self._descriptors = {}
        if not create and not self.path.is_file():
            raise InputError(f"--db {path}: no such store")
        if self.path.exists() and not self.path.is_file():
            raise NotAStoreError(f"{self.path}: is a folder, not a store file")
        if self.path.is_file() and self.path.stat().st_size == 0:
            raise NotAStoreError(f"{self.path}: an empty file (0 bytes), not a spectral-rig "
                                 "store; nothing was written into it: delete it or give "
                                 "another path")
        try:
            if read_only:
                self._db = sqlite3.connect(f"file:{self.path}?mode=ro", uri=True,
                                           timeout=BUSY_TIMEOUT_S, isolation_level=None)
            else:
                self._db = sqlite3.connect(self.path, timeout=BUSY_TIMEOUT_S,
                                           isolation_level=None)  # autocommit: we say BEGIN
        except sqlite3.Error as error:
            raise StoreError(f"{self.path}: cannot be opened as a store ({error})") from None
        try:
            self._configure()
        except sqlite3.Error as error:
            self._db.close()
            raise sqlite_error(self.path, error) from None
        except StoreError:
            self._db.close()
            raise

    def close(self) -> None:
        self._db.close()

    def _execute(self, sql: str, params: Sequence[Any] = ()) -> sqlite3.Cursor:
        try:
            return self._db.execute(sql, tuple(params))
        except sqlite3.Error as error:
            raise sqlite_error(self.path, error) from None

    def _executemany(self, sql: str, rows: Iterable[Sequence[Any]]) -> None:
        try:
            self._db.executemany(sql, rows)
        except sqlite3.Error as error:
            raise sqlite_error(self.path, error) from None

    @contextmanager
    def _transaction(self) -> Iterator[None]:
        """``BEGIN IMMEDIATE`` ... ``COMMIT``, or ``ROLLBACK`` when the block raises."""
        self._execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            self._db.execute("ROLLBACK")
            raise
        self._execute("COMMIT")

    @contextmanager
    def lock_run(self, run_id: int) -> Iterator[None]:
        """Hold the run's lock file (``flock``) for the block.

        The file is opened without following a symbolic link and without truncating, so
        a link planted in its place cannot make the runner clobber the file it points to.
        """
        path = lock_path(self.path, run_id)
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
        except OSError as error:
            raise StoreError(f"{self.path}: cannot use the lock file {path} "
                             f"({error.strerror}); it must be a plain file (not a link) that "
                             "this user can write") from None
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise RunLockedError(f"{self.path}: run {run_id} is being measured by another "
                                     f"process (lock {path}); wait for it or stop it "
                                     "first") from None
            try:
                yield
            finally:
                fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)

    def _configure(self) -> None:
        tables = {r[0] for r in self._db.execute("SELECT name FROM sqlite_master "
                                                 "WHERE type = 'table'")}
        if tables:
            self._check_schema(tables)  # before any write: a foreign file stays untouched
        if self.read_only:
            self._db.execute("PRAGMA query_only = ON")
            return
        self._db.execute("PRAGMA foreign_keys = ON")
        mode = self._db.execute("PRAGMA journal_mode = WAL").fetchone()[0]
        if mode != "wal":
            raise StoreError(f"{self.path}: the file system refused WAL mode (got {mode!r}); "
                             "put the store on a local disk")
        self._db.execute("PRAGMA synchronous = FULL")
        if not tables:
            self._create()

    def _create(self) -> None:
        self._db.execute("BEGIN IMMEDIATE")  # a second process creating at once waits
        if not self._db.execute("SELECT 1 FROM sqlite_master").fetchone():
            # executescript() would commit the open transaction first; run each
            # statement inside it instead, so the schema appears all at once.
            for statement in schema_sql("sqlite"):
                self._db.execute(statement)
            self._db.execute("INSERT INTO schema_version VALUES (?, ?)",
                             (SCHEMA_VERSION, timestamp()))
        self._db.execute("COMMIT")

    def _check_schema(self, tables: set[str]) -> None:
        if "schema_version" not in tables:
            raise NotAStoreError(f"{self.path}: an SQLite file but not a spectral-rig store "
                                 "(no schema_version table); nothing was written into it")
        versions = [r[0] for r in self._db.execute("SELECT version FROM schema_version")]
        check_schema_version(self.path, versions, tables, "a backup of the file is kept")

