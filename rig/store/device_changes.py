"""The devices changes a run's log records (``rig resume --accept-device-change``).

A resume on other instruments than the run began with, when accepted, writes one run-log
line, :data:`DEVICE_CHANGE` and then a JSON object ``{device: [was, now]}``; its time is the
log line's. The report marks the steps measured after it (:func:`steps_after`).
"""

from __future__ import annotations

import json
from datetime import datetime

DEVICE_CHANGE = "device change accepted: "


def device_change_line(changed: dict[str, list]) -> str:
    return DEVICE_CHANGE + json.dumps(changed, sort_keys=True)


def device_changes(run_log) -> list[tuple[datetime, dict[str, list]]]:
    """(when, {device: [was, now]}) of each accepted change in a run's log
    ((time text, message) pairs, as :meth:`rig.store.store.Store.run_log` gives them)."""
    return [(datetime.fromisoformat(at), json.loads(message.removeprefix(DEVICE_CHANGE)))
            for at, message in run_log if message.startswith(DEVICE_CHANGE)]


def steps_after(changes, measured: list[tuple[int, datetime]]) -> list[dict]:
    """Per change: when, what changed, and the step indices (of ``measured``: (step index,
    measured at) pairs) measured after it, sorted and distinct."""
    out = []
    for at, changed in changes:
        after = sorted({index for index, when in measured if when >= at})
        out.append({"at": at.isoformat(), "changed": changed, "steps_after": after})
    return out
