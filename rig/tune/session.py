"""One ``rig tune`` end to end: model, reachability, virtual lab (if any), devices, store.

The model and the model step come first: a target the luminaire cannot reach is refused
(:class:`sim.instruments.tuning.UnreachableTarget`, exit 2) before any device opens or any run is
stored. A resumed tune (:func:`resume`, from ``rig resume``) takes its request, rig and
lab from the run's record and holds the run's lock, as a campaign's resume does.
"""

from __future__ import annotations

import sys
import time
from contextlib import contextmanager, nullcontext
from typing import TextIO

from rig.config.rigs import RigConfig, rig_from_toml
from rig.errors import InputError, RigError
from rig.run.devices import open_devices
from rig.run.identities import resume_on_same_devices
from rig.run.safe_state import SafeState, report_unsafe, shutdown
from rig.run.session import lab_config_for
from rig.store.store import Store
from rig.tune.loop import TuneLoop, TuneOutcome, request_tolerances
from rig.tune.model import TuneModel, scene_meter_optics, tune_model
from rig.tune.request import TuneRequest, request_from_toml
from sim.instruments.tuning import model_step


def _check_rig(rig: RigConfig) -> None:
    if rig.meter is None:
        raise InputError(f"{rig.source}: the rig has no [meter]; rig tune measures with the "
                         "colour meter")


def _wait(rig: RigConfig):
    """How the loop waits: real time, except on a rig whose every port replays a cassette
    without its recorded timing, where a wait would only cost time (the bytes do not
    depend on it)."""
    ports = [*(lum.dimmer.port for lum in rig.luminaires),
             *(c.port for c in (*rig.meters, rig.spectrometer) if c)]
    if all(p.startswith("replay://") and "timing=recorded" not in p for p in ports):
        return lambda seconds: None
    return time.sleep


def _first_step(model: TuneModel, request: TuneRequest):
    started = time.perf_counter()
    chosen = model_step(model.tables, model.spectra, *request.target_xy(),
                        objective=request.objective,
                        tolerances=request_tolerances(request))
    return chosen, time.perf_counter() - started


@contextmanager
def _opened_lab(rig: RigConfig, lab_config, record_dir=None, faults=None, on_open_error=None):
    """(devices, lab or None, state) for the block: the virtual lab serving (the simulated
    room for a rig of several luminaires), the meters and the dimmers open;
    ``on_open_error(error)`` is told when they cannot be opened."""
    report_unsafe("tune", rig)
    lab = None
    if rig.virtual:  # the simulated physics only for a virtual rig
        from rig.run.session import virtual_lab_for

        lab = virtual_lab_for(rig, lab_config, faults)
    with lab if lab is not None else nullcontext():
        try:
            devices = open_devices(rig, lab.ports if lab else None, record_dir,
                                   instruments=("meter",),
                                   identities=lab.identities if lab else None)
        except Exception as error:
            if on_open_error is not None:
                on_open_error(error)
            raise
        state = {"ok": False, "safe": None}
        try:
            state["safe"] = SafeState(rig, devices, "tune").begin()
            yield devices, lab, state
        finally:
            # every ending: the luminaires to their safe levels, read back, then the ports
            shutdown(state["safe"], devices, strict=state["ok"])


def _tune(store: Store, opened, request: TuneRequest, rig: RigConfig, lab_config,
          model: TuneModel, run_id: int | None, progress, first=None,
          resuming: tuple | None = None) -> TuneOutcome:
    """Measure one tune: a new run (``run_id`` None) is started and locked here; a resumed
    one comes locked, with ``resuming`` (its record before the resume, whether a change of
    devices is accepted)."""
    devices, lab, state = opened
    new = run_id is None
    if new:
        run_id = start_tune_run(store, devices, rig, request, lab_config if lab else None,
                                f"tune {request.target}")
    state["safe"].attach(store, run_id)
    if not new:
        was, accept = resuming
        resume_on_same_devices(store, run_id, rig.name, was, devices.identities(), accept)
    with store.lock_run(run_id) if new else nullcontext():
        if progress is not None:
            label = " on the VIRTUAL lab (simulated instruments)" if lab else ""
            progress.write(f"run {run_id}: tune {request.target} at {model.where}, "
                           f"objective {request.objective}{label}\n")
        if lab is not None:
            lab.meter_optics = None if model.transport is None else \
                scene_meter_optics(model, lab_config)
            lab.begin_run(request.settle_s, request.warmup_s)
        loop = TuneLoop(store, run_id, request, model, devices,
                        sleep=lab.sleep if lab else _wait(rig),
                        begin_step=lab.begin_step if lab else None,
                        first_levels=first[0].levels if first else None,
                        model_step_s=first[1] if first else None, progress=progress)
        outcome = loop.run()
    state["ok"] = outcome.status == "completed"
    return outcome


def start_tune_run(store: Store, devices, rig: RigConfig, request, lab_config,
                   name: str) -> int:
    """A new run of kind ``tune`` holding ``request`` (its TOML), the rig and the lab."""
    identities = devices.identities()
    virtual = rig.virtual or any("EMULATED" in i for i in identities.values())
    return store.start_run(
        campaign_name=name, campaign_toml=request.to_toml(), rig_toml=rig.toml_text,
        streams=("meter", "tune"), virtual=virtual, device_identities=identities,
        plan_steps=request.max_steps,
        lab_toml=lab_config.toml_text if lab_config is not None else None, run_kind="tune")


def start(db, request: TuneRequest, rig: RigConfig, *, lab_path=None, record_dir=None,
          faults=None, progress: TextIO | None = sys.stderr) -> TuneOutcome:
    """A new tune run in ``db`` (the store holding the characterisation run)."""
    return start_many(db, [request], rig, lab_path=lab_path, record_dir=record_dir,
                      faults=faults, progress=progress)[0]


def start_many(db, requests: list[TuneRequest], rig: RigConfig, *, lab_path=None,
               record_dir=None, faults=None, progress: TextIO | None = None
               ) -> list[TuneOutcome]:
    """One tune run per request, one after another on the same devices (and virtual lab):
    what a lab's sequence of targets, the tests and ``rig bench tune`` do. Every request
    is checked (model step, reachability) before any device opens."""
    _check_rig(rig)
    lab_config = lab_config_for(rig, lab_path)
    with Store.existing(db) as store:
        store.require_runs(*{r.characterization for r in requests})
    models: dict = {}
    planned = []
    for request in requests:
        key = (request.characterization, request.scene, request.sensor, request.quality)
        if key not in models:
            models[key] = tune_model(db, request)
        # refuses an unreachable target: nothing opened, nothing stored
        planned.append((request, models[key], _first_step(models[key], request)))
    with Store(db) as store, _opened_lab(rig, lab_config, record_dir, faults) as opened:
        return [_tune(store, opened, request, rig, lab_config, model, None, progress, first)
                for request, model, first in planned]


def resume(db, run_id: int, *, faults=None, progress: TextIO | None = sys.stderr,
           accept_device_change: bool = False) -> TuneOutcome:
    """Continue tune run ``run_id`` from its stored steps, on the devices it began with
    (other devices: only with ``accept_device_change``, rig/run/identities.py)."""
    with Store.existing(db) as store:
        record = store.run(run_id)
    if record.run_kind != "tune":
        raise InputError(f"{db}: run {run_id} is a {record.run_kind} run, not a tune")
    if record.status == "completed":
        raise RigError(f"{db}: run {run_id} is completed; nothing to resume")
    from rig.tune.targets import is_targets_request

    if is_targets_request(record.campaign_toml):
        from rig.tune import lighting

        return lighting.resume(db, run_id, record, faults=faults, progress=progress,
                               accept_device_change=accept_device_change)[1]
    request = request_from_toml(record.campaign_toml, f"run {run_id} tune request")
    rig = rig_from_toml(record.rig_toml, f"run {run_id} rig")
    lab_config = lab_config_for(rig, lab_toml=record.lab_toml, source=f"run {run_id} virtual lab")
    model = tune_model(db, request)
    with Store(db) as store, store.lock_run(run_id):
        store.resume_run(run_id)
        def failed(error):
            store.finish_run(run_id, "failed", f"devices could not be opened: {error}")

        with _opened_lab(rig, lab_config, None, faults, on_open_error=failed) as opened:
            return _tune(store, opened, request, rig, lab_config, model, run_id, progress,
                         resuming=(record, accept_device_change))
