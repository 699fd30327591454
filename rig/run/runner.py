"""The campaign runner: for each step, set the levels, settle, measure, store.

- Steps already stored (``Store.done_steps``) are skipped, so a resume after
  Ctrl-C, ``kill -9`` or a power cut measures each step exactly once.
- Ctrl-C (SIGINT) asks for a stop: the step in progress is finished and
  stored, then the run is marked ``interrupted``.
- A device error follows the campaign's ``on_device_error`` policy:
  ``retry`` the whole step up to ``retries`` times (then ``after_retries``),
  ``skip`` (record the failure, go on) or ``stop`` (the run is marked
  ``failed``, with a reason that names the device; it can be resumed).
- Progress (count, rate, ETA) goes to ``progress``, at most once a second.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO

from drivers.errors import DriverError, ReplayMismatch, SpectrometerOverexposed
from rig.campaign.plan import Campaign, Step
from rig.run.devices import Devices
from rig.run.events import EVENT_DATA
from rig.store.schema import OVEREXPOSED_COMMAND
from rig.store.settings import setting_json
from rig.store.store import Store

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RunOutcome:
    run_id: int
    status: str
    measured: int
    skipped: int
    reason: str
    wall_s: float = 0.0
    """Seconds this process spent running the steps."""
    device_s: float = 0.0
    """Of which in device calls (set levels, measure): the rest is the runner's own time."""
    resumable: bool = True
    """False when resuming cannot help: a replayed session left its cassette."""


class StepFailed(Exception):
    def __init__(self, device: str, command: str, error: DriverError):
        super().__init__(f"{device}: {command}: {error}")
        self.device, self.command, self.error = device, command, error


class Progress:
    """``count/total  rate/s  ETA`` lines, at most one per ``every_s``."""

    def __init__(self, total: int, already: int, out: TextIO | None, every_s: float = 1.0):
        self.total, self.done, self.out, self.every_s = total, already, out, every_s
        self.start = time.monotonic()
        self.last = 0.0
        self.new = 0

    def step(self, force: bool = False) -> None:
        self.done += 1
        self.new += 1
        self.show(force)

    def show(self, force: bool = False) -> None:
        now = time.monotonic()
        if self.out is None or (not force and now - self.last < self.every_s):
            return
        self.last = now
        rate = self.new / max(now - self.start, 1e-9)
        left = (self.total - self.done) / rate if rate > 0 else float("inf")
        eta = time.strftime("%H:%M:%S", time.gmtime(left)) if left < 86400 * 30 else "?"
        self.out.write(f"  {self.done}/{self.total} steps  {rate:.1f}/s  ETA {eta}\n")
        self.out.flush()


class Runner:
    def __init__(self, store: Store, run_id: int, campaign: Campaign, devices: Devices, *,
                 sleep: Callable[[float], None] = time.sleep,
                 begin_step: Callable[[Step], None] | None = None,
                 progress: TextIO | None = None) -> None:
        self.store, self.run_id, self.campaign, self.devices = store, run_id, campaign, devices
        self.sleep = sleep
        self.begin_step = begin_step or (lambda step: None)
        self.progress_out = progress
        self._stop_requested = threading.Event()
        self._shown: dict[str, tuple[int, ...]] = {}
        """Luminaire -> the levels this runner set and read back (a rig of several)."""
        self._device_s = 0.0
        self._started = time.perf_counter()
        self._said_saturated = False

    def request_stop(self) -> None:
        """Finish the step in progress, then stop (what Ctrl-C does)."""
        self._stop_requested.set()

    def run(self) -> RunOutcome:
        self._started = time.perf_counter()
        done = self.store.done_steps(self.run_id)
        todo = [s for s in self.campaign.plan() if (s.index, s.repeat) not in done]
        progress = Progress(self.campaign.step_count(), len(done), self.progress_out)
        measured = skipped = 0
        with stop_on_sigint(self.request_stop):
            self._warm_up()
            for step in todo:
                if self._stop_requested.is_set():
                    return self._finish("interrupted", measured, skipped,
                                        f"stopped by the user before step {step.index}")
                try:
                    self._measure_with_policy(step)
                    measured += 1
                except StepFailed as failure:
                    if isinstance(failure.error, SpectrometerOverexposed):
                        self._saturated(step, failure)
                        skipped += 1
                        progress.step()
                        continue
                    self.store.record_failure(self.run_id, step, device=failure.device,
                                              command=failure.command, message=str(failure.error))
                    if isinstance(failure.error, ReplayMismatch):
                        return self._finish("failed", measured, skipped,
                                            f"step {step.index}: {failure}", resumable=False)
                    if self._after_failure() == "stop":
                        return self._finish("failed", measured, skipped,
                                            f"step {step.index}: {failure}")
                    skipped += 1
                progress.step()
            progress.show(force=True)
        return self._finish("completed", measured, skipped, "")

    def _finish(self, status: str, measured: int, skipped: int, reason: str,
                resumable: bool = True) -> RunOutcome:
        self.store.finish_run(self.run_id, status, reason)
        return RunOutcome(self.run_id, status, measured, skipped, reason,
                          time.perf_counter() - self._started, self._device_s, resumable)

    def _saturated(self, step: Step, failure: StepFailed) -> None:
        """An overexposed step: the same light saturates again, so it is neither retried nor
        a reason to stop; it is stored as such (no spectrum), said at once, and the run goes
        on so its end can say every channel and level that saturated."""
        self.store.record_failure(self.run_id, step, device=failure.device,
                                  command=OVEREXPOSED_COMMAND, message=str(failure.error))
        message = f"step {step.index} at levels {step.levels}: {failure.error}"
        self.store.log(self.run_id, message)
        if self.progress_out is None:
            log.warning(message)
        else:  # the device's advice once, then the levels
            said = f"step {step.index} at levels {step.levels}: {failure.device} saturated" \
                if self._said_saturated else message
            self.progress_out.write(f"  SATURATED: {said}\n")
            self._said_saturated = True

    def _after_failure(self) -> str:
        policy = self.campaign.on_device_error
        return self.campaign.after_retries if policy == "retry" else policy

    def _warm_up(self) -> None:
        if self.campaign.warmup_s > 0 and self.campaign.warmup_levels is not None:
            if self.campaign.lights is not None:
                from rig.campaign.luminaires import on_channels

                self._set_setting(tuple((name, on_channels(channels, self.campaign.warmup_levels))
                                        for name, channels in self.campaign.lights),
                                  "set levels (warm-up)")
            else:
                self._call("dimmer", "set levels (warm-up)",
                           lambda: self.devices.dimmer.set_levels(*self.campaign.warmup_levels))
            self.store.log(self.run_id, f"warm-up at {self.campaign.warmup_levels} for "
                                        f"{self.campaign.warmup_s:g} s")
            self.sleep(self.campaign.warmup_s)

    def _measure_with_policy(self, step: Step) -> None:
        attempts = 1 + (self.campaign.retries if self.campaign.on_device_error == "retry" else 0)
        for attempt in range(1, attempts + 1):
            try:
                self._measure(step)
                return
            except StepFailed as failure:
                if isinstance(failure.error, SpectrometerOverexposed):
                    raise  # the same light saturates again: no retry
                message = f"step {step.index}: attempt {attempt}/{attempts} failed: {failure}"
                log.warning(message)
                self.store.log(self.run_id, message)
                if attempt == attempts:
                    raise

    def _measure(self, step: Step) -> None:
        self.begin_step(step)
        if step.setting is None:
            self._call("dimmer", "set levels",
                       lambda: self.devices.dimmer.set_levels(*step.levels))
            self.sleep(self.campaign.settle_s)
            for instrument in self.campaign.instruments:
                reading = self._call(instrument, "measure",
                                     self.devices.instrument(instrument).measure)
                self.store.record_event(self.run_id, instrument, step,
                                        EVENT_DATA[instrument](reading))
            return
        self._set_setting(step.setting, "set levels")
        self.sleep(self.campaign.settle_s)
        setting = setting_json(step.setting, dict(self.campaign.lights))
        for instrument in self.campaign.instruments:
            if instrument == "meter":
                readings = self._call("meter", "measure", self.devices.read_heads)
                self.store.record_events(self.run_id, "meter", step,
                                         [(head, EVENT_DATA["meter"](r)) for head, r in readings],
                                         setting=setting)
            else:
                reading = self._call(instrument, "measure",
                                     self.devices.instrument(instrument).measure)
                self.store.record_event(self.run_id, instrument, step,
                                        EVENT_DATA[instrument](reading), setting=setting)

    def _set_setting(self, setting, command: str) -> None:
        """Every luminaire at its levels, each verified by reading it back; a failure names
        the luminaire's dimmer. A luminaire this runner has already set to the same levels
        (and verified) is left as it is: on a bus of many dimmers a step changes one or
        two, and the others' requests would only cost bus time."""
        for name, levels in setting:
            if self._shown.get(name) == tuple(levels):
                continue
            self._shown.pop(name, None)
            dimmer = self.devices.dimmers[name]
            self._call(f"dimmer {name}", command, lambda d=dimmer, v=levels: d.set_levels(*v))
            self._shown[name] = tuple(levels)

    def _call(self, device: str, command: str, action):
        start = time.perf_counter()
        try:
            return action()
        except DriverError as error:
            raise StepFailed(device, command, error) from error
        finally:
            self._device_s += time.perf_counter() - start


class stop_on_sigint:
    """While running, Ctrl-C requests a stop after the current step instead of raising."""

    def __init__(self, request_stop: Callable[[], None]):
        self.request_stop = request_stop
        self.previous = None

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        log.warning("Ctrl-C: stopping after the current step (press again to abort at once)")
        self.request_stop()
        signal.signal(signal.SIGINT, self.previous or signal.default_int_handler)

    def __exit__(self, *exc) -> None:
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)
