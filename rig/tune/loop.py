"""The closed loop of ``rig tune``: set the levels, settle, measure, correct; each step stored.

Step 0 shows the model step's levels (:func:`sim.instruments.tuning.model_step`); each later step
the correction (:class:`sim.instruments.tuning.Broyden`) from all the steps before. A step's events
are committed one by one: its meter readings (stream ``meter``, repeats 0..n-1, as a
campaign stores repeats) and then its ``tune`` event (predicted XYZ, the readings'
mean, ΔE*ab and illuminance error). The loop's state is a function of the stored steps
alone, so a resumed tune (``rig resume``) rebuilds it from the store and goes on exactly
as an uninterrupted one would; a step killed before its ``tune`` event is completed: the
readings stored are kept, the missing ones taken (at the step's levels, set again).

**Uncertainty** (docs/tune.md). A step takes ``readings`` readings, then one more at a time
(up to ``max_readings``) while their standard error exceeds a third of a tolerance
(:meth:`sim.instruments.tuning.Tolerances.resolved`), or while their mean is within the
tolerances but not by two standard errors: each decision depends only on the readings so
far, so a resumed step ends where an uninterrupted one would. A target is met
only when each error plus twice its standard error is within its tolerance
(:meth:`~sim.instruments.tuning.Tolerances.met_surely`); a step whose standard error is
still above a third of a tolerance after ``max_readings`` ends the tune (not converged,
exit 1), naming the tolerance the meter resolves at that light level (three standard
errors). The standard errors are not stored: they follow from the step's stored readings.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from drivers.errors import DriverError
from rig.campaign.plan import Step
from rig.run.events import meter_event
from rig.run.runner import Stopped, StopRequest, stop_on_sigint
from rig.store.schema import LEVEL_COLUMNS
from rig.store.store import Store
from rig.tune.model import TuneModel
from rig.tune.request import TuneRequest
from sim.colour.difference import delta_uv
from sim.instruments.tuning import (
    Broyden,
    ReadingUncertainty,
    Tolerances,
    illuminance_error,
    model_step,
    reading_uncertainty,
    target_XYZ,
)

NAN3 = (float("nan"),) * 3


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
    measured_sem: tuple[float, float, float] = NAN3
    """Standard error of :attr:`measured` (lx), from the step's readings."""
    readings: int = 0
    delta_e_sem: float = float("nan")
    e_error_sem: float = float("nan")
    delta_uv: float = float("nan")
    """Δu'v' (CIE 1976) of the reading to the target."""

    @classmethod
    def scored(cls, index, levels, predicted, readings, target, tolerances: Tolerances,
               phase: str) -> TuneStep:
        """The step of ``readings`` (n, 3) at ``levels``: their mean scored against the
        target, with its standard errors."""
        u = reading_uncertainty(readings, target, tolerances.white)
        return cls(index, tuple(int(v) for v in levels), tuple(float(v) for v in predicted),
                   tuple(float(v) for v in u.mean),
                   float(tolerances.delta_E(u.mean, target)),
                   float(illuminance_error(u.mean, target)), phase,
                   tuple(float(v) for v in u.sem), u.n, u.delta_e_sem, u.e_error_sem,
                   float(delta_uv(u.mean, target)))

    @property
    def uncertainty(self) -> ReadingUncertainty:
        return ReadingUncertainty(np.array(self.measured), np.array(self.measured_sem),
                                  self.readings, self.delta_e_sem, self.e_error_sem)

    def as_json(self) -> dict:
        return {"levels": dict(zip("RGBY", self.levels, strict=True)),
                "predicted": dict(zip("XYZ", self.predicted, strict=True)),
                "measured": dict(zip("XYZ", self.measured, strict=True)),
                "measured_sem": dict(zip("XYZ", self.measured_sem, strict=True)),
                "readings": self.readings, "delta_e": self.delta_e,
                "delta_e_sem": self.delta_e_sem, "e_error": self.e_error,
                "e_error_sem": self.e_error_sem, "delta_uv": self.delta_uv,
                "phase": self.phase}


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


def request_tolerances(request) -> Tolerances:
    """The request's tolerances, against its white (D65 for a request without one)."""
    return Tolerances(request.tolerance_de, request.tolerance_e,
                      getattr(request, "white", "D65"))


def stored_step(row: dict, readings: list[dict], target, tolerances: Tolerances) -> TuneStep:
    """A step as its tune event stored it, with the standard errors and Δu'v' of its
    stored ``readings`` (the meter rows of its step index)."""
    XYZ = np.array([(r["X"], r["Y"], r["Z"]) for r in readings], dtype=np.float64)
    u = reading_uncertainty(XYZ.reshape(-1, 3), target, tolerances.white)
    measured = (row["measured_X"], row["measured_Y"], row["measured_Z"])
    return TuneStep(row["step_index"], tuple(row[c] for c in LEVEL_COLUMNS),
                    (row["predicted_X"], row["predicted_Y"], row["predicted_Z"]), measured,
                    row["delta_e"], row["e_error"], row["phase"],
                    tuple(float(v) for v in u.sem), u.n, u.delta_e_sem, u.e_error_sem,
                    float(delta_uv(np.array(measured), target)))


def describe_step(step: TuneStep) -> str:
    """ΔE*ab, E error and Δu'v' with their standard errors, as the terminal shows a step."""
    return (f"ΔE*ab {step.delta_e:.3f} ± {step.delta_e_sem:.3f}  E error "
            f"{100 * step.e_error:+.2f} ± {100 * step.e_error_sem:.2f} %  Δu'v' "
            f"{step.delta_uv:.4f}  ({step.readings} readings)")


def unresolved_reason(step: TuneStep, tolerances: Tolerances, E_lx: float) -> str:
    """Why a tune stops where its meter cannot resolve the tolerances: the standard errors
    after the step's readings and the tolerances they do resolve (three of them)."""
    if step.readings < 2:
        return (f"the meter cannot resolve the tolerance: step {step.index} has one reading, "
                "which has no standard error; take --readings 2 or more")
    wider = []
    if not step.delta_e_sem <= tolerances.delta_e / 3:
        wider.append(f"ΔE*ab {tolerances.delta_e:g} (it resolves ΔE*ab >= "
                     f"{3 * step.delta_e_sem:.3g})")
    if not step.e_error_sem <= tolerances.illuminance / 3:
        wider.append(f"illuminance {100 * tolerances.illuminance:g} % (it resolves >= "
                     f"{300 * step.e_error_sem:.3g} %)")
    return (f"the meter cannot resolve the tolerance at {E_lx:g} lx: after {step.readings} "
            f"readings at step {step.index} the standard error is ΔE*ab "
            f"{step.delta_e_sem:.3g} and {100 * step.e_error_sem:.3g} % of E, more than a "
            f"third of {' and '.join(wider)}; widen the tolerance, raise --max-readings, or "
            "measure at more light")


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
        self.tolerances = request_tolerances(request)
        self._stop = StopRequest()

    def _step_record(self, index, levels, readings, phase) -> TuneStep:
        predicted = self.model.tables.XYZ(np.array(levels))[0]
        return TuneStep.scored(index, levels, predicted, readings, self.target,
                               self.tolerances, phase)

    def _record(self, step: TuneStep) -> None:
        data = {**{f"predicted_{c}": v for c, v in zip("XYZ", step.predicted, strict=True)},
                **{f"measured_{c}": v for c, v in zip("XYZ", step.measured, strict=True)},
                "delta_e": step.delta_e, "e_error": step.e_error, "phase": step.phase}
        self.store.record_event(self.run_id, "tune", Step(step.index, "pattern", step.levels, 0),
                                data)

    def _history(self) -> list[TuneStep]:
        """The steps stored so far; one whose tune event is missing is completed now."""
        tune, meter = stored_steps(self.store, self.run_id)
        steps = [stored_step(r, meter.get(r["step_index"], []), self.target, self.tolerances)
                 for r in tune]
        following = len(steps)
        if following in meter:  # killed before the step's tune event
            rows = meter[following]
            levels = tuple(rows[0][c] for c in LEVEL_COLUMNS)
            readings = [(r["X"], r["Y"], r["Z"]) for r in rows]
            readings += self._readings(Step(following, "pattern", levels, 0), readings)
            step = self._step_record(following, levels, readings,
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
        return self.tolerances.met_surely(step.delta_e, step.e_error, step.uncertainty)

    def _say(self, step: TuneStep) -> None:
        if self.progress is not None:
            levels = ",".join(f"{c}={v}" for c, v in zip("RGBY", step.levels, strict=True))
            self.progress.write(f"  step {step.index} ({step.phase}): {levels}  "
                                f"{describe_step(step)}\n")
            self.progress.flush()

    def run(self) -> TuneOutcome:
        steps = self._history()
        measured_now = 0
        with stop_on_sigint(self._request_stop):
            while True:
                if steps and self._met(steps[-1]):
                    return self._finish("completed", True, steps, "", measured_now)
                if steps and not self.tolerances.resolved(steps[-1].uncertainty):
                    return self._finish("completed", False, steps,
                                        unresolved_reason(steps[-1], self.tolerances,
                                                          self.request.target_xy()[0]),
                                        measured_now)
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
                    readings = self._readings(step, [], warm=index == 0)
                except Stopped:
                    return self._finish("interrupted", False, steps,
                                        f"stopped by the user during step {index}",
                                        measured_now)
                except _StepFailed as failure:
                    self.store.record_failure(self.run_id, step, device=failure.device,
                                              command=failure.command,
                                              message=str(failure.error))
                    return self._finish("failed", False, steps,
                                        f"step {index}: {failure}", measured_now)
                record = self._step_record(index, levels, readings,
                                           "model" if index == 0 else "correction")
                self._record(record)
                measured_now += 1
                steps.append(record)
                self._say(record)

    def _wanted(self, readings: list) -> bool:
        """Whether the step needs another reading after ``readings``: fewer than
        ``readings``; or, below ``max_readings``, a standard error above a third of a
        tolerance, or a mean within the tolerances that two standard errors would take
        out of them (more readings decide it)."""
        if len(readings) < self.request.readings:
            return True
        if len(readings) >= self.request.max_readings:
            return False
        u = reading_uncertainty(readings, self.target, self.tolerances.white)
        if not self.tolerances.resolved(u):
            return True
        # within the tolerances but not beyond the noise: another reading may confirm it
        delta_e = float(self.tolerances.delta_E(u.mean, self.target))
        e_error = float(illuminance_error(u.mean, self.target))
        return (delta_e <= self.tolerances.delta_e and abs(e_error) <= self.tolerances.illuminance
                and not self.tolerances.met_surely(delta_e, e_error, u))

    def _readings(self, step: Step, stored: list, warm: bool = False) -> list[tuple]:
        """The readings the step still needs after its ``stored`` ones (:meth:`_wanted`):
        set the step's levels (verified), wait, and take them one by one, each stored as it
        comes; their XYZ (none, and no device call, when the stored ones suffice)."""
        if not self._wanted(stored):
            return []
        self._call("dimmer", "set levels", lambda: self.devices.dimmer.set_levels(*step.levels))
        self._stop.wait((self.request.warmup_s if warm else 0.0) + self.request.settle_s,
                        self.sleep)
        out: list[tuple] = []
        while self._wanted(stored + out):
            if self._stop:
                raise Stopped
            reading_step = Step(step.index, "pattern", step.levels, len(stored) + len(out))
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
        self._stop.set()

    def _finish(self, status, converged, steps, reason, measured_now) -> TuneOutcome:
        self.store.finish_run(self.run_id, status, reason)
        return TuneOutcome(self.run_id, status, converged, steps, reason, self.model_step_s,
                           measured_now)
