"""Leave every luminaire at the rig's safe levels whenever a run or a tune ends.

Every ending of ``rig run``, ``rig resume`` and ``rig tune`` (completed, failed, Ctrl-C,
SIGTERM, a device error, any exception) goes through :meth:`SafeState.end` before the
ports close: each luminaire is set to its ``safe_levels`` (the rig TOML's; default all 0)
and read back (:meth:`drivers.dimmer.Dimmer.set_levels` verifies). Ctrl-C and SIGTERM are
held back while it runs, so a second Ctrl-C cannot leave a luminaire half set. A failure
is one line on stderr and one in the log of every run the session drove.

``kill -9`` (SIGKILL) and a power cut cannot be caught. So, on a real rig, a marker file
(:func:`marker_dir`) is written when a run or a tune starts driving the luminaires and
removed once their safe state is confirmed; the next ``rig run``, ``resume``, ``tune`` or
``dimmer`` on the same rig (same name, or a dimmer port in common) reports one left behind
by a process that is gone (:func:`report_unsafe`). The virtual lab's luminaires live in
the process that simulates them and go with it: a virtual rig writes no marker.
"""

from __future__ import annotations

import json
import logging
import os
import re
import signal
import sys
import uuid
from collections.abc import Iterable
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from drivers.errors import ConfigError, DriverError

if TYPE_CHECKING:  # `rig dimmer` reports markers without loading any rig config
    from rig.config.rigs import RigConfig

log = logging.getLogger(__name__)

SAFE_STATE_ENV = "RIG_SAFE_STATE_DIR"
"""Where the markers go; default ``$XDG_STATE_HOME/spectral-rig/safe-state`` (that is,
``~/.local/state/spectral-rig/safe-state``)."""
HELD_SIGNALS = {signal.SIGINT, signal.SIGTERM}
"""Held back (blocked) while the luminaires are being made safe and the ports close."""


def marker_dir() -> Path:
    if os.environ.get(SAFE_STATE_ENV):
        return Path(os.environ[SAFE_STATE_ENV])
    state = os.environ.get("XDG_STATE_HOME") or Path.home() / ".local" / "state"
    return Path(state) / "spectral-rig" / "safe-state"


REPLAY = "replay://"


def dimmer_ports(rig: RigConfig) -> list[str]:
    return sorted({lum.dimmer.port for lum in rig.luminaires})


def drives_light(rig: RigConfig) -> bool:
    """False for a virtual rig and one whose every dimmer replays a cassette: no luminaire
    outlives the process, so no marker is worth writing."""
    return not rig.virtual and not all(p.startswith(REPLAY) for p in dimmer_ports(rig))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: it exists
        return True
    return True


def _markers() -> Iterable[tuple[Path, dict]]:
    folder = marker_dir()
    if not folder.is_dir():
        return
    for path in sorted(folder.glob("*.json")):
        try:
            yield path, json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue  # being written, or not ours: never worth a traceback


def _left_behind(name: str | None, ports: Iterable[str]) -> list[tuple[Path, dict]]:
    """Markers of a process that is gone, of the rig ``name`` or sharing a port."""
    ports = set(ports)
    return [(path, m) for path, m in _markers()
            if (m.get("rig") == name or ports & set(m.get("dimmer_ports", ())))
            and m.get("pid") != os.getpid() and not _alive(int(m.get("pid", 0)))]


def _describe(marker: dict) -> str:
    runs = marker.get("runs") or []
    what = (", ".join(f"run {r['run_id']} of {r['db']}" for r in runs) if runs
            else f"a `rig {marker.get('command', '')}` that stored no run")
    return (f"{what} (rig {marker.get('rig')!r}) began driving the luminaires at "
            f"{marker.get('started_at')} and ended without its safe state")


def report_unsafe(command: str, rig: RigConfig | None = None, ports: Iterable[str] = (),
                  out: TextIO | None = None) -> int:
    """Say, one line each, which earlier runs or tunes of this rig (or on these dimmer
    ports) ended without their safe state; return how many."""
    if rig is not None and not drives_light(rig):
        return 0
    name = rig.name if rig is not None else None
    found = _left_behind(name, [*ports, *(dimmer_ports(rig) if rig else ())])
    out = out or sys.stderr
    for _, marker in found:
        out.write(f"rig {command}: warning: {_describe(marker)} (killed, or the safe state "
                  "failed): the luminaires may still be lit\n")
    out.flush()
    return len(found)


class SafeState:
    """One session's drive of the luminaires: :meth:`begin` when the devices are open,
    :meth:`attach` for each run stored, :meth:`end` at any ending (see :func:`shutdown`)."""

    def __init__(self, rig: RigConfig, devices, command: str, err: TextIO | None = None):
        self.rig, self.devices, self.command, self.err = rig, devices, command, err
        self.runs: list[tuple[object, int]] = []
        self.path: Path | None = None
        self.started_at = datetime.now(UTC).isoformat(timespec="seconds")
        self.confirmed = False

    def begin(self) -> SafeState:
        if drives_light(self.rig):
            folder = marker_dir()
            folder.mkdir(parents=True, exist_ok=True)
            slug = re.sub(r"[^A-Za-z0-9_.-]+", "-", self.rig.name)[:40]
            self.path = folder / f"{slug}-{os.getpid()}-{uuid.uuid4().hex[:8]}.json"
            self._write()
        return self

    def _write(self) -> None:
        if self.path is None:
            return
        marker = {"rig": self.rig.name, "rig_source": self.rig.source,
                  "dimmer_ports": dimmer_ports(self.rig), "command": self.command,
                  "pid": os.getpid(), "started_at": self.started_at,
                  "runs": [{"db": str(store.path), "run_id": run_id}
                           for store, run_id in self.runs]}
        temporary = self.path.with_suffix(".tmp")
        temporary.write_text(json.dumps(marker, sort_keys=True), encoding="utf-8")
        temporary.replace(self.path)  # never a half-written marker

    def attach(self, store, run_id: int) -> None:
        """Run ``run_id`` of ``store`` drives the luminaires from now: said in its log."""
        self.runs.append((store, run_id))
        self._write()
        store.log(run_id, "safe state pending: driving the luminaires (safe levels "
                          f"{self._levels_text()})")

    def _levels_text(self) -> str:
        return "; ".join(f"{name} {' '.join(map(str, levels))}"
                         for name, levels in self.rig.safe_setting())

    def end(self) -> bool:
        """Every luminaire at its safe levels, each read back; True when all are. A
        failure is one line on stderr and in each attached run's log; the marker stays."""
        problems = []
        for name, levels in self.rig.safe_setting():
            dimmer = self.devices.dimmers.get(name)
            if dimmer is None:
                continue
            try:
                dimmer.set_levels(*levels)  # writes, reads back, raises if they differ
            except (DriverError, ConfigError, OSError) as error:
                if self.rig.luminaire(name).dimmer.port.startswith(REPLAY):
                    # a replayed dimmer lights nothing; a cassette recorded before the
                    # safe state existed simply ends before its writes
                    self._log_all(f"safe state of {name} not replayed: {error}")
                    continue
                problems.append(f"{name}: {error}")
        if problems:
            message = (f"safe state NOT confirmed (safe levels {self._levels_text()}): "
                       f"{'; '.join(problems)}; check the luminaires")
            self._log_all(message)
            (self.err or sys.stderr).write(f"rig {self.command}: error: {message}\n")
            (self.err or sys.stderr).flush()
            return False
        self.confirmed = True
        self._log_all(f"safe state confirmed: {self._levels_text()} read back")
        if self.path is not None:
            self.path.unlink(missing_ok=True)
            # the luminaires are safe now, whatever an earlier killed process left
            for path, _ in _left_behind(self.rig.name, dimmer_ports(self.rig)):
                path.unlink(missing_ok=True)
        return True

    def _log_all(self, message: str) -> None:
        for store, run_id in self.runs:
            try:
                store.log(run_id, message)
            except Exception as error:  # noqa: BLE001 - the store may be what failed
                log.warning("run %d: could not log %r: %s", run_id, message, error)


def shutdown(safe: SafeState | None, devices, strict: bool) -> None:
    """The end of every drive: the safe state (when the devices opened), then the ports
    closed, with Ctrl-C and SIGTERM held back until both are done (a held one acts after)."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, HELD_SIGNALS)
    try:
        if safe is not None:
            safe.end()
        devices.close(strict=strict)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
