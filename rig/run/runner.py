"""The campaign runner: for each step, set the levels, settle, measure, store.

- Steps already stored (``Store.done_steps``) are skipped, so a resume after
  Ctrl-C, ``kill -9`` or a power cut measures each step exactly once.
- Ctrl-C (SIGINT) or SIGTERM asks for a stop, which lands within a second: a
  wait in progress (the warm-up, a settle) ends at once, a measurement in
  progress is finished if it is within :data:`FINISH_GRACE_S`, else its
  instrument's wait (an integration) is cut and the step left for the resume;
  the run is marked ``interrupted``. A warm-up cut short stores what was left of it in the run's
  log (:data:`WARMUP_LEFT`), and the resume warms up for that long only.
- A device error follows the campaign's ``on_device_error`` policy:
  ``retry`` the whole step up to ``retries`` times (then ``after_retries``),
  ``skip`` (record the failure, go on) or ``stop`` (the run is marked
  ``failed``, with a reason that names the device; it can be resumed).
- Progress (count, rate, ETA) goes to ``progress``, at most once a second.
"""

from __future__ import annotations

import logging
import re
import signal
import threading
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TextIO

from drivers.errors import (
    DriverError,
    ReplayMismatch,
    SpectrometerOverexposed,
    WaitInterrupted,
)
from rig.campaign.plan import Campaign, Step
from rig.run.devices import Devices
from rig.run.events import EVENT_DATA
from rig.store.schema import OVEREXPOSED_COMMAND
from rig.store.settings import setting_json
from rig.store.store import Store

log = logging.getLogger(__name__)

WARMUP_LEFT = re.compile(r"^warm-up stopped: (\d+(?:\.\d+)?) s left$")
"""The run-log line a stopped warm-up leaves (what a resume warms up for)."""
WARMUP_DONE = "warm-up done"
FINISH_GRACE_S = 0.25
"""A stop lets a measurement in progress finish if it does within this; after it, the
instruments' waits are cut (the step then stays undone for the resume). Settles and the
warm-up are cut at once: nothing of the step is stored before them."""


class Stopped(Exception):
    """A wait of a run's or a tune's own (or a tune's readings) cut short by a stop request."""


class StopRequest:
    """A stop request (Ctrl-C, SIGTERM) of a run or a tune: false until set; a real-time
    wait ends at once when it is set, so a stop during a 1,800 s warm-up lands within a
    second."""

    def __init__(self) -> None:
        self._event = threading.Event()

    def set(self) -> None:
        self._event.set()

    def __bool__(self) -> bool:
        return self._event.is_set()

    def wait(self, seconds: float, sleep=None) -> None:
        """Wait ``seconds``: in real time on the request where ``sleep`` is None or
        ``time.sleep``, else as ``sleep`` does (a virtual or replayed clock);
        :class:`Stopped` once a stop is requested."""
        if sleep is None or sleep is time.sleep:
            self._event.wait(max(seconds, 0.0))
        else:
            sleep(seconds)
        if self:
            raise Stopped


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
                 sleep: Callable[[float], None] | None = None,
                 begin_step: Callable[[Step], None] | None = None,
                 progress: TextIO | None = None) -> None:
        self.store, self.run_id, self.campaign, self.devices = store, run_id, campaign, devices
        self.sleep = sleep
        """How to wait (the virtual lab's virtual time); None: real time, on the stop
        request, so that a stop ends the wait at once."""
        self.begin_step = begin_step or (lambda step: None)
        self.progress_out = progress
        self._stop_requested = StopRequest()
        self._stop_at = 0.0
        self._shown: dict[str, tuple[int, ...]] = {}
        """Luminaire -> the levels this runner set and read back (a rig of several)."""
        self._device_s = 0.0
        self._started = time.perf_counter()
        self._said_saturated = False

    def request_stop(self) -> None:
        """Stop (what Ctrl-C and SIGTERM do): a wait ends at once, a measurement in
        progress within :data:`FINISH_GRACE_S`."""
        if not self._stop_requested:
            self._stop_at = time.monotonic()
        self._stop_requested.set()

    def _cut_measurement(self) -> bool:
        """The instruments' stop check: true once a stop has waited out the grace."""
        return (bool(self._stop_requested)
                and time.monotonic() - self._stop_at >= FINISH_GRACE_S)

    def run(self) -> RunOutcome:
        self._started = time.perf_counter()
        done = self.store.done_steps(self.run_id)
        todo = [s for s in self.campaign.plan() if (s.index, s.repeat) not in done]
        progress = Progress(self.campaign.step_count(), len(done), self.progress_out)
        measured = skipped = 0
        with stop_on_sigint(self.request_stop), self._stops_drivers():
            try:
                self._warm_up()
            except (Stopped, WaitInterrupted):
                return self._finish("interrupted", measured, skipped,
                                    "stopped by the user during the warm-up")
            for step in todo:
                if self._stop_requested:
                    return self._finish("interrupted", measured, skipped,
                                        f"stopped by the user before step {step.index}")
                try:
                    self._measure_with_policy(step)
                    measured += 1
                except (Stopped, WaitInterrupted):
                    return self._finish("interrupted", measured, skipped,
                                        f"stopped by the user during step {step.index}")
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

    def _wait(self, seconds: float) -> None:
        """Wait ``seconds`` (virtual time where a ``sleep`` was given); raise
        :class:`Stopped` as soon as a stop is requested."""
        self._stop_requested.wait(seconds, self.sleep)

    @contextmanager
    def _stops_drivers(self):
        """The instruments' waits (integration, protocol gaps) polled for a stop too."""
        instruments = [d for d in (self.devices.spectrometer, *self.devices.meters.values(),
                                   self.devices.meter) if d is not None]
        for device in instruments:
            device.stop_check = self._cut_measurement
        try:
            yield
        finally:
            for device in instruments:
                device.stop_check = None

    def _warmup_left_s(self) -> float:
        """The warm-up to do: all of it, or what a stopped one left (from the run log)."""
        left = self.campaign.warmup_s
        for _, message in self.store.run_log(self.run_id):
            if (match := WARMUP_LEFT.match(message)) is not None:
                left = min(float(match.group(1)), self.campaign.warmup_s)
            elif message == WARMUP_DONE or message.startswith("completed"):
                left = self.campaign.warmup_s  # done: a later resume warms up afresh
        return left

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
            left = self._warmup_left_s()
            rest = "" if left == self.campaign.warmup_s else \
                f" (the rest of the {self.campaign.warmup_s:g} s stopped earlier)"
            self.store.log(self.run_id, f"warm-up at {self.campaign.warmup_levels} for "
                                        f"{left:g} s{rest}")
            started = time.monotonic()
            try:
                self._wait(left)
            except Stopped:
                remaining = max(left - (time.monotonic() - started), 0.0)
                self.store.log(self.run_id, f"warm-up stopped: {remaining:.3f} s left")
                raise
            self.store.log(self.run_id, WARMUP_DONE)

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
            self._wait(self.campaign.settle_s)
            for instrument in self.campaign.instruments:
                reading = self._call(instrument, "measure",
                                     self.devices.instrument(instrument).measure)
                self.store.record_event(self.run_id, instrument, step,
                                        EVENT_DATA[instrument](reading))
            return
        self._set_setting(step.setting, "set levels")
        self._wait(self.campaign.settle_s)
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
    """While running, Ctrl-C (SIGINT) or SIGTERM requests a stop instead of raising: the
    wait in progress ends at once (:meth:`Runner._wait`), a measurement in progress is
    finished and stored. A second Ctrl-C raises KeyboardInterrupt at once."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, request_stop: Callable[[], None]):
        self.request_stop = request_stop
        self.previous: dict = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self.previous = {s: signal.signal(s, self._handle) for s in self.SIGNALS}
        return self

    def _handle(self, signum, frame) -> None:
        name = "SIGTERM" if signum == signal.SIGTERM else "Ctrl-C"
        log.warning("%s: stopping (press Ctrl-C again to abort at once)", name)
        self.request_stop()
        signal.signal(signal.SIGINT, signal.default_int_handler)

    def __exit__(self, *exc) -> None:
        for number, previous in self.previous.items():
            signal.signal(number, previous if previous is not None else signal.SIG_DFL)
