"""The closed loop of ``rig tune``: set the levels, settle, measure, correct; each step stored.

Step 0 shows the model step's levels (:func:`sim.instruments.tuning.model_step`); each later step
the correction (:class:`sim.instruments.tuning.Broyden`) from all the steps before. A step's events
are committed one by one: its meter readings (stream ``meter``, repeats 0..readings-1,
as a campaign stores repeats) and then its ``tune`` event (predicted XYZ, the readings'
mean, ΔE*ab and illuminance error). The loop's state is a function of the stored steps
alone, so a resumed tune (``rig resume``) rebuilds it from the store and goes on exactly
as an uninterrupted one would; a step killed before its ``tune`` event is completed: the
readings stored are kept, the missing ones taken (at the step's levels, set again).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from drivers.errors import DriverError
from rig.campaign.plan import Step
from rig.run.events import meter_event
from rig.run.runner import stop_on_sigint
from rig.store.schema import LEVEL_COLUMNS
from rig.store.store import Store
from rig.tune.model import TuneModel
from rig.tune.request import TuneRequest
from sim.instruments.tuning import (
    Broyden,
    Tolerances,
    illuminance_error,
    model_step,
    target_XYZ,
)


class _StepFailed(Exception):
    def __init__(self, device: str, command: str, error: DriverError):
        super().__init__(f"{device}: {command}: {error}")
        self.device, self.command, self.error = device, command, error


@dataclass(frozen=True)
class TuneStep:
    index: int
    levels: tuple[int, int, int, int]
    predicted: tuple[float, float, float]
    measured: tuple[float, float, float]
    delta_e: float
    e_error: float
    phase: str

    def as_json(self) -> dict:
        return {"levels": dict(zip("RGBY", self.levels, strict=True)),
                "predicted": dict(zip("XYZ", self.predicted, strict=True)),
                "measured": dict(zip("XYZ", self.measured, strict=True)),
                "delta_e": self.delta_e, "e_error": self.e_error, "phase": self.phase}


@dataclass
class TuneOutcome:
    run_id: int
    status: str
    converged: bool
    steps: list[TuneStep]
    reason: str = ""
    model_step_s: float | None = None
    """Seconds the model step took (None when a resumed run had it already)."""
    measured_now: int = 0
    """Steps this process measured."""
    extra: dict = field(default_factory=dict)


def stored_steps(store: Store, run_id: int) -> tuple[list[dict], dict[int, dict]]:
    """(the run's tune events in step order, its meter readings (in repeat order) by step
    index)."""
    columns, rows = store.rows(
        f"SELECT step_index, {', '.join(LEVEL_COLUMNS)}, predicted_X, predicted_Y, "
        "predicted_Z, measured_X, measured_Y, measured_Z, delta_e, e_error, phase FROM "
        "tune_steps WHERE run_id = ? ORDER BY step_index", (run_id,))
    tune = [dict(zip(columns, row, strict=True)) for row in rows]
    columns, rows = store.rows(f"SELECT step_index, repeat, {', '.join(LEVEL_COLUMNS)}, X, Y, Z "
                               "FROM meter_readings WHERE run_id = ? ORDER BY step_index, "
                               "repeat", (run_id,))
    meter: dict[int, list[dict]] = {}
    for row in rows:
        meter.setdefault(row[0], []).append(dict(zip(columns, row, strict=True)))
    return tune, meter


class TuneLoop:
    def __init__(self, store: Store, run_id: int, request: TuneRequest, model: TuneModel,
                 devices, *, sleep: Callable[[float], None] = time.sleep,
                 begin_step: Callable[[Step], None] | None = None,
                 first_levels: tuple[int, ...] | None = None, model_step_s: float | None = None,
                 progress=None) -> None:
        self.store, self.run_id, self.request, self.model = store, run_id, request, model
        self.devices, self.sleep = devices, sleep
        self.begin_step = begin_step or (lambda step: None)
        self.first_levels, self.model_step_s = first_levels, model_step_s
        self.progress = progress
        self.target = target_XYZ(*request.target_xy())
        self.tolerances = Tolerances(request.tolerance_de, request.tolerance_e)
        self._stop = False

    def _step_record(self, index, levels, measured, phase) -> TuneStep:
        predicted = self.model.tables.XYZ(np.array(levels))[0]
        measured = np.asarray(measured, dtype=np.float64)
        return TuneStep(index, tuple(int(v) for v in levels),
                        tuple(float(v) for v in predicted), tuple(float(v) for v in measured),
                        float(self.tolerances.delta_E(measured, self.target)),
                        float(illuminance_error(measured, self.target)), phase)

    def _record(self, step: TuneStep) -> None:
        data = {**{f"predicted_{c}": v for c, v in zip("XYZ", step.predicted, strict=True)},
                **{f"measured_{c}": v for c, v in zip("XYZ", step.measured, strict=True)},
                "delta_e": step.delta_e, "e_error": step.e_error, "phase": step.phase}
        self.store.record_event(self.run_id, "tune", Step(step.index, "pattern", step.levels, 0),
                                data)

    def _history(self) -> list[TuneStep]:
        """The steps stored so far; one whose tune event is missing is completed now."""
        tune, meter = stored_steps(self.store, self.run_id)
        steps = [TuneStep(r["step_index"], tuple(r[c] for c in LEVEL_COLUMNS),
                          (r["predicted_X"], r["predicted_Y"], r["predicted_Z"]),
                          (r["measured_X"], r["measured_Y"], r["measured_Z"]), r["delta_e"],
                          r["e_error"], r["phase"]) for r in tune]
        following = len(steps)
        if following in meter:  # killed before the step's tune event
            rows = meter[following]
            levels = tuple(rows[0][c] for c in LEVEL_COLUMNS)
            readings = [(r["X"], r["Y"], r["Z"]) for r in rows]
            if len(readings) < self.request.readings:
                readings += self._readings(Step(following, "pattern", levels, 0), len(readings))
            step = self._step_record(following, levels, np.mean(readings, axis=0),
                                     "model" if following == 0 else "correction")
            self._record(step)
            self.store.log(self.run_id, f"step {following}: completed after a restart from "
                                        f"{len(rows)} stored reading(s)")
            steps.append(step)
        return steps

    def _next_levels(self, steps: list[TuneStep]) -> tuple[int, ...]:
        if not steps:
            if self.first_levels is None:
                started = time.perf_counter()
                chosen = model_step(self.model.tables, self.model.spectra,
                                    *self.request.target_xy(), objective=self.request.objective,
                                    tolerances=self.tolerances)
                self.model_step_s = time.perf_counter() - started
                self.first_levels = chosen.levels
            return self.first_levels
        broyden = Broyden(self.model.tables, steps[0].levels)
        for before, after in zip(steps, steps[1:], strict=False):
            broyden.update(np.subtract(after.levels, before.levels),
                           np.subtract(after.measured, before.measured))
        last = steps[-1]
        return broyden.correct(last.levels, last.measured, self.target, self.tolerances)

    def _met(self, step: TuneStep) -> bool:
        return step.delta_e <= self.request.tolerance_de and \
            abs(step.e_error) <= self.request.tolerance_e

    def _say(self, step: TuneStep) -> None:
        if self.progress is not None:
            levels = ",".join(f"{c}={v}" for c, v in zip("RGBY", step.levels, strict=True))
            self.progress.write(f"  step {step.index} ({step.phase}): {levels}  ΔE*ab "
                                f"{step.delta_e:.3f}  E error {100 * step.e_error:+.2f} %\n")
            self.progress.flush()

    def run(self) -> TuneOutcome:
        steps = self._history()
        measured_now = 0
        with stop_on_sigint(self._request_stop):
            while True:
                if steps and self._met(steps[-1]):
                    return self._finish("completed", True, steps, "", measured_now)
                if len(steps) >= self.request.max_steps:
                    last = steps[-1]
                    return self._finish(
                        "completed", False, steps,
                        f"not converged in {len(steps)} steps: closest ΔE*ab "
                        f"{min(s.delta_e for s in steps):.3f}, last ΔE*ab {last.delta_e:.3f} "
                        f"and illuminance error {100 * last.e_error:+.2f} %", measured_now)
                if self._stop:
                    return self._finish("interrupted", False, steps,
                                        f"stopped by the user before step {len(steps)}",
                                        measured_now)
                levels = self._next_levels(steps)
                index = len(steps)
                step = Step(index, "pattern", levels, 0)
                try:
                    readings = self._readings(step, 0, warm=index == 0)
                except _StepFailed as failure:
                    self.store.record_failure(self.run_id, step, device=failure.device,
                                              command=failure.command,
                                              message=str(failure.error))
                    return self._finish("failed", False, steps,
                                        f"step {index}: {failure}", measured_now)
                record = self._step_record(index, levels, np.mean(readings, axis=0),
                                           "model" if index == 0 else "correction")
                self._record(record)
                measured_now += 1
                steps.append(record)
                self._say(record)

    def _readings(self, step: Step, first: int, warm: bool = False) -> list[tuple]:
        """Set the step's levels (verified), wait, and take readings ``first``..readings-1,
        each stored as it comes; their XYZ."""
        self._call("dimmer", "set levels", lambda: self.devices.dimmer.set_levels(*step.levels))
        self.sleep((self.request.warmup_s if warm else 0.0) + self.request.settle_s)
        out = []
        for repeat in range(first, self.request.readings):
            reading_step = Step(step.index, "pattern", step.levels, repeat)
            self.begin_step(reading_step)
            reading = self._call("meter", "measure", self.devices.instrument("meter").measure)
            self.store.record_event(self.run_id, "meter", reading_step, meter_event(reading))
            out.append((reading.X, reading.Y, reading.Z))
        return out

    @staticmethod
    def _call(device: str, command: str, action):
        try:
            return action()
        except DriverError as error:
            raise _StepFailed(device, command, error) from error

    def _request_stop(self) -> None:
        self._stop = True

    def _finish(self, status, converged, steps, reason, measured_now) -> TuneOutcome:
        self.store.finish_run(self.run_id, status, reason)
        return TuneOutcome(self.run_id, status, converged, steps, reason, self.model_step_s,
                           measured_now)
