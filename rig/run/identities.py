"""A resumed run goes on with the instruments it began with, or says what changed.

``rig resume`` compares the identities it opens (each device's model, serial and firmware
as the device reports them; the declared identity of a CL-200A, whose protocol has none;
the EMULATED marker of an emulator, which is part of the identity text) with the ones the
run stored when it started. A difference refuses the resume in one line naming both
(:class:`DeviceChangeError`, exit status 2): data of two instruments, or of a real meter and
an emulator, would be mixed without a word. ``--accept-device-change`` goes on instead and
records the change in the run's log (:mod:`rig.store.device_changes`), with the time it
happened, so the report marks the steps measured after it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rig.errors import InputError
from rig.store.device_changes import device_change_line


class DeviceChangeError(InputError):
    """A resume would measure on other instruments than the run began with."""


def _text(rig_name: str, identities: Mapping[str, Any]) -> str:
    devices = ", ".join(f"{name} {identities[name]!s}" for name in sorted(identities))
    return f"rig {rig_name!r}: {devices or 'no devices'}"


def check_same_devices(store, run_id: int, rig_name: str, stored: Mapping[str, Any],
                       opened: Mapping[str, Any], accept: bool) -> dict[str, list]:
    """Refuse (:class:`DeviceChangeError`) when ``opened`` differs from ``stored``, unless
    ``accept``: then log the change in run ``run_id``; return the changes ({} if none)."""
    changed = {name: [stored.get(name), opened.get(name)]
               for name in sorted(set(stored) | set(opened))
               if stored.get(name) != opened.get(name)}
    if not changed:
        return {}
    if not accept:
        raise DeviceChangeError(
            f"{store.path}: run {run_id} began on {_text(rig_name, stored)}; opened now: "
            f"{_text(rig_name, opened)}; resuming would mix their data: reconnect the run's "
            "instruments, or resume with --accept-device-change to record the change")
    store.log(run_id, device_change_line(changed))
    return changed


def resume_on_same_devices(store, run_id: int, rig_name: str, was, opened: Mapping[str, Any],
                           accept: bool) -> dict[str, list]:
    """:func:`check_same_devices` for a resume; a refused one puts the run back as it was
    (``was``: its record before the resume), so the refusal leaves no trace but its log."""
    try:
        return check_same_devices(store, run_id, rig_name, was.device_identities, opened,
                                  accept)
    except DeviceChangeError:
        store.log(run_id, "resume refused: the devices opened differ from the run's")
        store.finish_run(run_id, was.status, was.stop_reason or "")
        raise
