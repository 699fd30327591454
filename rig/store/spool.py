"""The local spool: readings taken while the store's server cannot be reached.

When a PostgreSQL store loses its server mid-run, the reading in hand is
appended here (one JSON line, fsynced) before the runner waits and retries,
so a runner killed during the outage loses nothing it measured: the next
``rig resume`` of the run on this machine delivers the spool first. A spool
is one file per run, named by the run's UUID, in :func:`spool_dir`.

Delivering is idempotent: a reading is keyed by (run, step index, repeat, and
head for a meter reading) in the store, so one whose commit reached the server
before the connection dropped is not stored twice. The readings of several
meter heads at one step are one line (:meth:`Spool.append_events`), so a torn
line drops the whole step, never some of its heads, and the spool is delivered
in one transaction.
"""

from __future__ import annotations

import base64
import json
import os
from pathlib import Path
from typing import Any

from rig.errors import InputError, StoreError

SPOOL_ENV = "RIG_SPOOL_DIR"
"""Where the spool files go; default ``$XDG_STATE_HOME/spectral-rig/spool`` (that is,
``~/.local/state/spectral-rig/spool``)."""


def spool_dir() -> Path:
    if os.environ.get(SPOOL_ENV):
        return Path(os.environ[SPOOL_ENV])
    state = os.environ.get("XDG_STATE_HOME") or Path.home() / ".local" / "state"
    return Path(state) / "spectral-rig" / "spool"


def _encode(value: Any) -> Any:
    if isinstance(value, bytes):
        return {"b64": base64.b64encode(value).decode("ascii")}
    return value


def _decode(value: Any) -> Any:
    if isinstance(value, dict):
        return base64.b64decode(value["b64"])
    return value


class Spool:
    """The spool file of the run ``uid``: events in the order they were taken."""

    def __init__(self, uid: str, directory: Path | None = None) -> None:
        self.uid = uid
        self.path = (directory or spool_dir()) / f"run-{uid}.jsonl"

    def append(self, table: str, head: tuple, columns: list[str], values: tuple) -> None:
        """Keep one event (``head``: run_id, step_index, repeat, kind, levels), durably."""
        self._write({"uid": self.uid, "table": table, "head": list(head), "columns": columns,
                     "values": [_encode(v) for v in values]})

    def append_events(self, table: str, head: tuple,
                      rows: list[tuple[list[str], tuple]]) -> None:
        """Keep the events of one step (``rows``: (columns, values) each, e.g. one per
        meter head) durably, as one line: all of them, or, torn, none."""
        if len(rows) == 1:
            self.append(table, head, *rows[0])
            return
        self._write({"uid": self.uid, "table": table, "head": list(head),
                     "events": [{"columns": list(columns),
                                 "values": [_encode(v) for v in values]}
                                for columns, values in rows]})

    def _write(self, entry: dict) -> None:
        line = json.dumps(entry, allow_nan=False) + "\n"
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
            new = not self.path.exists()
            with open(self.path, "a", encoding="utf-8") as spool:
                spool.write(line)
                spool.flush()
                os.fsync(spool.fileno())
            if new:
                _fsync_dir(self.path.parent)
        except OSError as error:
            raise StoreError(f"the spool {self.path} cannot be written ({error.strerror}); "
                             f"set {SPOOL_ENV} to a writable local folder") from None

    def entries(self) -> list[tuple[str, tuple, list[str], tuple]]:
        """(table, head, columns, values) of each event kept (a line of several events gives
        each). A last line cut short (the process died while writing it) is the reading in
        flight, never acknowledged."""
        try:
            lines = self.path.read_text(encoding="utf-8").splitlines()
        except FileNotFoundError:
            return []
        except OSError as error:
            raise StoreError(f"the spool {self.path} cannot be read ({error.strerror})") from None
        found = []
        for number, line in enumerate(lines, 1):
            try:
                entry = json.loads(line)
                events = entry["events"] if "events" in entry else [entry]
                found += [(entry["table"], tuple(entry["head"]), list(event["columns"]),
                           tuple(_decode(v) for v in event["values"])) for event in events]
            except (ValueError, KeyError, TypeError) as error:
                if number == len(lines):
                    break
                raise InputError(f"{self.path}: line {number}: not a spool entry ({error}); "
                                 "move the file away to go on without it") from None
        return found

    def __len__(self) -> int:
        return len(self.entries())

    def clear(self) -> None:
        """Forget the events, once every one is committed in the store."""
        try:
            self.path.unlink()
        except FileNotFoundError:
            return
        _fsync_dir(self.path.parent)


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
