"""One campaign run end to end: virtual lab (if any), devices, store, runner.

``start`` begins a new run; ``resume`` continues one from its stored record
(the campaign, rig and lab text kept in the store, never the files, which
may have changed since). The run's lock (:meth:`rig.store.store.Store.lock_run`:
a ``flock``'d file beside an SQLite store, an advisory lock on a PostgreSQL
server), held for the life of the process, refuses a second runner on the same
run; it goes when the process dies, even by ``kill -9``. ``db`` is whatever
``--db`` gave: the store picks its backend from it.
"""

from __future__ import annotations

import sys
from contextlib import contextmanager, nullcontext
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from rig.campaign.plan import Campaign
from rig.config.campaigns import campaign_from_toml, check_campaign_rig
from rig.config.rigs import RigConfig, rig_from_toml
from rig.errors import RigError
from rig.run.devices import open_devices
from rig.run.identities import resume_on_same_devices
from rig.run.runner import Runner, RunOutcome
from rig.run.safe_state import SafeState, report_unsafe, shutdown
from rig.store.store import Store

if TYPE_CHECKING:
    from rig.config.virtual_lab import VirtualLabConfig


@contextmanager
def run_lock(db: str | Path, run_id: int):
    """Hold the lock of run ``run_id`` of the store ``db`` for the block, as a runner does;
    refuse (:class:`rig.errors.RunLockedError`) if another process holds it."""
    with Store.existing(db) as store, store.lock_run(run_id):
        yield


def _execute(db: str | Path, campaign: Campaign, rig: RigConfig,
             lab_config: VirtualLabConfig | None,
             run_id: int | None, record_dir: Path | None, faults: dict[str, str] | None,
             progress: TextIO | None, accept_device_change: bool = False) -> RunOutcome:
    """Open the store first (a bad one is refused before any device starts), take a resumed
    run's lock before its devices open, then measure."""
    campaign = check_campaign_rig(campaign, rig)
    if lab_config is not None:
        from rig.config.virtual_lab import check_campaign_lab

        check_campaign_lab(campaign, lab_config)
    with Store(db) as store:
        if run_id is None:
            return _measure(store, campaign, rig, lab_config, None, record_dir, faults,
                            progress)
        with store.lock_run(run_id):
            was = store.run(run_id)
            store.resume_run(run_id)
            return _measure(store, campaign, rig, lab_config, run_id, record_dir, faults,
                            progress, (was, accept_device_change))


def _measure(store: Store, campaign: Campaign, rig: RigConfig,
             lab_config: VirtualLabConfig | None, run_id: int | None,
             record_dir: Path | None,
             faults: dict[str, str] | None, progress: TextIO | None,
             resuming: tuple | None = None) -> RunOutcome:
    """``resuming``: (the run's record before the resume, whether a change of devices is
    accepted) for a resumed run."""
    lab = None
    if rig.virtual:  # imported here: a real rig's run needs none of the simulated physics
        lab = virtual_lab_for(rig, lab_config, faults)
    report_unsafe("resume" if run_id is not None else "run", rig)
    with lab if lab is not None else nullcontext():
        try:
            devices = open_devices(rig, lab.ports if lab else None, record_dir,
                                   instruments=campaign.instruments,
                                   identities=lab.identities if lab else None)
        except Exception as error:
            if run_id is not None:  # resumed but nothing measured: say why it stopped again
                store.finish_run(run_id, "failed", f"devices could not be opened: {error}")
            raise
        outcome = None
        safe = None
        try:
            safe = SafeState(rig, devices, "resume" if run_id is not None else "run").begin()
            if run_id is not None:
                safe.attach(store, run_id)
                was, accept = resuming
                resume_on_same_devices(store, run_id, rig.name, was, devices.identities(),
                                       accept)
                return (outcome := _run(store, run_id, campaign, devices, lab, progress))
            identities = devices.identities()
            virtual = rig.virtual or any("EMULATED" in i for i in identities.values())
            run_id = store.start_run(
                campaign_name=campaign.name, campaign_toml=campaign.toml_text,
                rig_toml=rig.toml_text, streams=campaign.instruments, virtual=virtual,
                device_identities=identities, plan_steps=campaign.step_count(),
                lab_toml=lab_config.toml_text if lab else None)
            safe.attach(store, run_id)
            with store.lock_run(run_id):
                return (outcome := _run(store, run_id, campaign, devices, lab, progress))
        finally:
            # every ending: the luminaires to their safe levels, read back, then the ports
            shutdown(safe, devices, strict=outcome is not None and outcome.status == "completed")


def _run(store, run_id, campaign, devices, lab, progress) -> RunOutcome:
    if progress is not None:
        label = " on the VIRTUAL lab (simulated instruments)" if lab else ""
        progress.write(f"run {run_id}: {campaign.name}, {campaign.step_count()} steps{label}\n")
    if lab is not None:
        lab.begin_run(campaign.settle_s, campaign.warmup_s)
        runner = Runner(store, run_id, campaign, devices, sleep=lab.sleep,
                        begin_step=lab.begin_step, progress=progress)
    else:
        runner = Runner(store, run_id, campaign, devices, progress=progress)
    return runner.run()


def virtual_lab_for(rig: RigConfig, lab_config: VirtualLabConfig, faults=None):
    """The virtual lab of a virtual rig: the one-luminaire lab, or, for a rig of several
    luminaires or heads, the simulated room (its transport solved or taken from the cache)."""
    if rig.many:
        from rig.run.virtual_room import VirtualRoomLab, solve_room

        return VirtualRoomLab(lab_config, rig, solve_room(rig), faults)
    from rig.run.virtual_lab import VirtualLab

    return VirtualLab(lab_config, rig, faults)


STDERR = "stderr"
"""``progress`` default: the process's stderr at call time (tests swap it)."""


def _progress_stream(progress):
    return sys.stderr if progress is STDERR else progress


def lab_config_for(rig: RigConfig, lab_path=None, lab_toml: str | None = None,
                source: str = "") -> VirtualLabConfig | None:
    """The virtual lab's parameters for a virtual rig (from a file, a run's record or the
    built-in ones); None for a real rig."""
    if not rig.virtual:
        return None
    from rig.config.virtual_lab import load_virtual_lab, virtual_lab_from_toml

    if lab_toml is not None:
        return virtual_lab_from_toml(lab_toml, source)
    return load_virtual_lab(lab_path)


def start(db_path, campaign: Campaign, rig: RigConfig, *, lab_path=None,
          record_dir: Path | None = None, faults: dict[str, str] | None = None,
          progress: TextIO | None = STDERR) -> RunOutcome:
    return _execute(db_path, campaign, rig, lab_config_for(rig, lab_path), None,
                    record_dir, faults, _progress_stream(progress))


def resume(db_path, run_id: int | None = None, *, faults: dict[str, str] | None = None,
           progress: TextIO | None = STDERR, accept_device_change: bool = False) -> RunOutcome:
    """Continue run ``run_id`` (default: the latest not completed) on the devices it began
    with; other devices are refused unless ``accept_device_change`` (rig/run/identities.py)."""
    with Store.existing(db_path) as store:
        if run_id is None:
            unfinished = [r for r in store.runs() if r.status != "completed"]
            if not unfinished:
                raise RigError(f"{db_path}: every run is completed; nothing to resume")
            run_id = unfinished[-1].run_id
        record = store.run(run_id)
    if record.status == "completed":
        raise RigError(f"{db_path}: run {run_id} is completed; nothing to resume")
    campaign = campaign_from_toml(record.campaign_toml, f"run {run_id} campaign")
    rig = rig_from_toml(record.rig_toml, f"run {run_id} rig")
    lab = lab_config_for(rig, lab_toml=record.lab_toml, source=f"run {run_id} virtual lab")
    return _execute(db_path, campaign, rig, lab, run_id, None, faults,
                    _progress_stream(progress), accept_device_change)
