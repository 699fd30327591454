"""``rig tune --targets``: every luminaire of a rig set so that each sensor meets its target.

**The model** (:func:`lighting_model`): the rig's room (its ``scene``, or ``--scene``)
solved once for every luminaire (one transport component per fixture), each luminaire's
characterised channels (its own from a characterisation of the rig, or one luminaire's
for all), and so, at every meter head's sensor, each (luminaire, channel)'s XYZ per unit
level fraction at full, ``G (S, J, 3)``, and the dark's, ``D (S, 3)``
(:class:`sim.synthesis.channels.FixtureSynthesis`). Every sensor's XYZ is linear in the
fractions to the tables' curvature, so least power under the targets is a linear
programme (:mod:`sim.instruments.lighting_control`, HiGHS); the fractions are rounded to
whole levels and checked. Before any hardware step the model step is refined on the
exact tables (the correction applied to the model's own prediction, at most
:data:`MODEL_REFINEMENTS` times), and infeasible targets are refused (exit 2) with the
sensors that conflict and the nearest feasible set.

**The loop** (:class:`LightingLoop`): set every dimmer (each verified), settle, read every
head ``readings`` times (stored as the ``meter`` stream, one row per head), then each
head's ``tune`` event (predicted, measured mean, ΔE*ab, E error); the correction takes
each head's reading as a bias and solves the programme again
(:func:`sim.instruments.lighting_control.correct`). A target is met when ΔE*ab and the
E error are within the tolerances (a floor: only a shortfall counts). The loop's state is
the last stored step alone, so a resumed tune goes on as an uninterrupted one would.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drivers.errors import DriverError
from rig.campaign.plan import Step
from rig.config.rigs import RigConfig
from rig.errors import InputError
from rig.run.events import meter_event
from rig.run.runner import Stopped, StopRequest, stop_on_sigint
from rig.store.settings import decode_setting, setting_json
from rig.store.store import Store
from rig.tune.session import start_tune_run
from rig.tune.targets import LIGHTING_OBJECTIVES, TargetsRequest, check_sensors
from sim.colour.difference import delta_uv
from sim.instruments.lighting_control import (
    PowerModel,
    check_levels,
    correct,
    plan_levels,
    repair_levels,
    round_levels,
    score,
)
from sim.instruments.tuning import Tolerances, reading_uncertainty

MODEL_REFINEMENTS = 1
"""Corrections of the model step on the model's exact tables before the first hardware step."""
CORRECTION = "scale"
"""How the loop takes a reading in (:func:`sim.instruments.lighting_control.correct`)."""


@dataclass
class LightingModel:
    columns: tuple[tuple[str, str], ...]
    """(luminaire, channel) of each column, in the rig's order."""
    heads: tuple[str, ...]
    sensors: tuple[str, ...]
    """Each head's scene sensor."""
    tables: tuple[np.ndarray, ...]
    """Per column, (levels + 1, S, 3): its channel alone at every level, net of the dark, at
    each head (CIE lx, or what the heads' meter reads: ``observed``)."""
    D: np.ndarray
    """(S, 3) the dark at each head."""
    max_level: np.ndarray
    power: PowerModel
    targets: tuple
    """One :class:`SensorTarget` or None per head."""
    lights: tuple[tuple[str, tuple[str, ...]], ...]
    label: str
    where: str
    models: dict
    """Each fixture's channel model in the room (intensity), for renders of a setting."""
    observed: str = "CIE 1931"

    @property
    def G(self) -> np.ndarray:
        """(S, J, 3) each column's XYZ per unit level fraction at full level."""
        return np.stack([t[-1] for t in self.tables], axis=1)

    def setting(self, levels) -> tuple[tuple[str, tuple[int, ...]], ...]:
        by = {}
        for (name, _), level in zip(self.columns, levels, strict=True):
            by.setdefault(name, []).append(int(level))
        return tuple((name, tuple(by[name])) for name, _ in self.lights)

    def secant_G(self, levels) -> np.ndarray:
        """(S, J, 3) each column's gain as a secant at ``levels``: its net XYZ at its level
        per unit fraction (the full level's where it is off), so that ``D + G f`` is the
        tables' exact prediction at ``levels``: the programme then sees each channel's
        dimming curve where the levels are, not only at full."""
        G = self.G.copy()
        for j, level in enumerate(levels):
            if level > 0:
                G[:, j] = self.tables[j][level] * (self.max_level[j] / level)
        return G

    def predict(self, levels) -> np.ndarray:
        """(S, 3) XYZ at the heads from the tables at whole ``levels`` (J,): light adds."""
        return self.D + sum(t[int(level)] for t, level in zip(self.tables, levels, strict=True))


def _columns(rig: RigConfig) -> tuple[tuple[str, str], ...]:
    return tuple((lum.name, c) for lum in rig.luminaires for c in lum.channels)


def _power(rig: RigConfig, request: TargetsRequest, channels) -> PowerModel:
    columns = _columns(rig)
    names = tuple(f"{n}.{c}" for n, c in columns)
    if request.objective == "flux":
        # radiant flux at full is proportional to the characterised net spectrum's sum
        watts = [float(np.nansum(channels[n].model.table[channels[n].model.channels.index(c), -1]
                                 - channels[n].model.dark)) for n, c in columns]
        return PowerModel(np.array(watts), (), names)
    missing = [lum.name for lum in rig.luminaires if lum.watts is None]
    if missing:
        raise InputError(f"{rig.source}: objective power needs every luminaire's watts; "
                         f"{', '.join(missing)} state none (or use --objective flux)")
    watts = [w for lum in rig.luminaires for w in lum.watts]
    tables = [None if lum.power_curve is None else
              (lum.power_curve.levels, lum.power_curve.fractions)
              for lum in rig.luminaires for _ in lum.channels]
    top = [lum.max_level for lum in rig.luminaires for _ in lum.channels]
    return PowerModel.from_levels(np.array(watts, float), tables, np.array(top, float), names)


def lighting_model(db, request: TargetsRequest, rig: RigConfig,
                   lab_toml: str | None = None) -> LightingModel:
    """The model of ``request`` on ``rig``; ``lab_toml``: the virtual lab's parameters (its
    meter's filters, for ``--meter-model lab``)."""
    from rig.analysis.gains import meter_observer
    from rig.analysis.rendering import (
        luminaire_channels_from_store,
        scene_fixture_models,
        solved_transport,
    )
    from rig.config.rig_scene import check_rig_scene, scene_path
    from rig.config.scenes import load_scene
    from sim.render import transport_settings
    from sim.synthesis.channels import FixtureSynthesis

    path = Path(request.scene) if request.scene else scene_path(rig)
    scene = load_scene(path)
    check_rig_scene(rig, scene, str(path))
    head_sensors = {h.name: h.sensor for _, h in rig.heads()}
    goals = request.goals
    check_sensors(goals, tuple(dict.fromkeys(head_sensors.values())),
                  f"rig {rig.name}'s heads in {path}", request.source)
    by_sensor = {g.sensor: g for g in goals}
    channels = luminaire_channels_from_store(db, request.characterization)
    if None in channels:  # one luminaire's characterisation: every luminaire's
        channels = {lum.name: channels[None] for lum in rig.luminaires}
    missing = [lum.name for lum in rig.luminaires if lum.name not in channels]
    if missing:
        raise InputError(f"run {request.characterization}: no characterisation of "
                         f"{', '.join(missing)}")
    models = scene_fixture_models(scene, channels, None, str(path))
    solved, _ = solved_transport(scene, transport_settings(request.quality, image=False))
    index = {name: i for i, name in enumerate(solved.sensor_names)}
    heads = tuple(head_sensors)
    sensors = tuple(head_sensors[h] for h in heads)
    rows = [index[s] for s in sensors]
    columns = _columns(rig)
    observer, observed = meter_observer(request.meter_model, lab_toml, f"rig {rig.name}")
    tables, D = channel_tables(FixtureSynthesis(solved, models), models, columns, rows, observer)
    top = np.array([rig.luminaire(n).max_level for n, _ in columns], float)
    lights = tuple((lum.name, lum.channels) for lum in rig.luminaires)
    first = next(iter(channels.values()))
    return LightingModel(columns, heads, sensors, tables, D, top, _power(rig, request, channels),
                         tuple(by_sensor.get(s) for s in sensors), lights, first.label,
                         f"{len(heads)} heads in {scene.name}", models, observed)


def channel_tables(synthesis, models, columns, rows, observer=None):
    """(per column (levels + 1, S, 3) net XYZ at the sensors ``rows``, (S, 3) the dark):
    each channel alone at every level, net of the dark, through the room (one
    :meth:`~sim.render.solved.SolvedTransport.sensor_XYZ` of its every level's spectrum);
    with ``observer`` what a meter with those filters reads instead of CIE XYZ."""
    solved = synthesis.solved
    dark = synthesis.spectra({})
    D = solved.sensor_XYZ(dark, observer=observer)[rows]
    tables = []
    for name, channel in columns:
        model = models[name]
        c = model.channels.index(channel)
        net = np.where(np.isfinite(model.table[c]), model.table[c], 0.0) - model.dark
        spectra = []
        for k, comp in enumerate(solved.components):
            if isinstance(comp.spectrum, str) and comp.fixture == name:
                spectra.append(net * solved.component_factor(k, model.pattern_spectra(
                    model.highest_level)[0]))
            else:
                spectra.append(np.zeros_like(net[:1]))
        tables.append(np.ascontiguousarray(
            solved.sensor_XYZ(spectra, observer=observer)[..., rows, :]))
    return tuple(tables), D


@dataclass(frozen=True)
class PlannedStep:
    levels: np.ndarray
    predicted: np.ndarray
    power_w: float


def model_step(model: LightingModel, tolerances: Tolerances) -> PlannedStep:
    """The least-power levels for the targets on the model; infeasible targets are refused
    (:class:`InputError`, exit 2). The programme on the gains at full, then again on the
    gains as secants where its levels are (:meth:`LightingModel.secant_G`: the tables'
    exact prediction there), at most :data:`MODEL_REFINEMENTS` times, keeping the least
    power whose whole levels meet every target on the tables."""
    plan = plan_levels(model.G, model.D, model.targets, model.power, model.max_level,
                       tolerances=tolerances)
    if not plan.solution.feasible and not plan.solution.infeasibility.within_tolerances:
        raise InputError(plan.solution.infeasibility.text())
    levels = plan.check.levels
    best = None
    for _ in range(MODEL_REFINEMENTS):
        exact = model.predict(levels)
        watts = float(model.power.power_w(levels / model.max_level))
        if (score(exact, model.targets, tolerances)[2] <= 1.0).all() and \
                (best is None or watts < best.power_w):
            best = PlannedStep(levels, exact, watts)
        G = model.secant_G(levels)
        step = correct(G, model.D, model.targets, model.power, levels / model.max_level,
                       exact, tolerances=tolerances)
        following = _whole(step.fractions, model, step.G, step.D, tolerances)
        if np.array_equal(following, levels):
            break
        levels = following
    if best is None:
        best = PlannedStep(levels, model.predict(levels),
                           float(model.power.power_w(levels / model.max_level)))
    return best


def _whole(fractions, model, G, D, tolerances) -> np.ndarray:
    levels = round_levels(fractions, model.max_level)
    check = check_levels(levels, model.max_level, G, D, model.targets, tolerances)
    if not check.all_met:
        check = repair_levels(levels, fractions, model.max_level, G, D, model.targets,
                              tolerances, model.power)
    return check.levels


def _mean_and_sem(readings: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(heads, 3) mean and standard error of the mean of (heads, n, 3) readings, NaN
    entries (a reading a head lacks) left out: NaN sem where a head has one reading."""
    readings = np.asarray(readings, dtype=np.float64)
    ok = np.isfinite(readings)
    n = ok.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(ok, readings, 0.0).sum(axis=1) / n
        square = np.where(ok, (readings - mean[:, None, :]) ** 2, 0.0).sum(axis=1)
        sem = np.where(n > 1, np.sqrt(square / (n - 1)) / np.sqrt(n), np.nan)
    return np.where(n > 0, mean, np.nan), sem


@dataclass(frozen=True)
class StoredLightingStep:
    """A whole step of a tune of several luminaires, as the store holds it."""

    index: int
    phase: str
    setting: str
    """Every luminaire's levels (the stored setting text)."""
    readings: np.ndarray
    """(heads, n, 3) XYZ (lx) of each head's readings in repeat order; NaN where a head
    has fewer readings than another."""

    @property
    def mean_and_sem(self) -> tuple[np.ndarray, np.ndarray]:
        return _mean_and_sem(self.readings)


def stored_lighting_steps(store: Store, run_id: int, heads: tuple[str, ...]
                          ) -> list[StoredLightingStep]:
    """The whole steps of tune run ``run_id``, in order: each one's ``tune`` event (its
    summary, stored last) marks it whole and gives its setting and phase; its readings
    are the ``meter`` rows of that step, one per head and repeat, arranged by ``heads``
    (the rig's head names; a reading of a head not among them is refused, one line)."""
    _, done = store.rows("SELECT step_index, phase, setting FROM tune_steps WHERE run_id = ? "
                         "ORDER BY step_index", (run_id,))
    _, rows = store.rows("SELECT step_index, repeat, head, X, Y, Z FROM meter_readings "
                         "WHERE run_id = ? ORDER BY step_index, repeat", (run_id,))
    order = {h: i for i, h in enumerate(heads)}
    by_step: dict[int, list[tuple]] = {}
    for index, repeat, head, X, Y, Z in rows:
        if head not in order:
            raise InputError(f"{store.path}: run {run_id} step {index}: a reading of head "
                             f"{head!r}, which the run's rig does not have (its heads: "
                             f"{', '.join(map(repr, heads))})")
        by_step.setdefault(index, []).append((order[head], repeat, (X, Y, Z)))
    steps = []
    for index, phase, setting in done:
        mine = by_step.get(index, [])
        repeats = sorted({r for _, r, _ in mine})
        at = {r: k for k, r in enumerate(repeats)}
        readings = np.full((len(heads), max(len(repeats), 1), 3), np.nan)
        for h, r, XYZ in mine:
            readings[h, at[r]] = [np.nan if v is None else v for v in XYZ]
        steps.append(StoredLightingStep(int(index), phase, setting, readings))
    return steps


class _StepFailed(Exception):
    def __init__(self, device: str, command: str, error: DriverError):
        super().__init__(f"{device}: {command}: {error}")
        self.device, self.command, self.error = device, command, error


@dataclass
class LightingStep:
    index: int
    levels: np.ndarray
    predicted: np.ndarray
    measured: np.ndarray
    sem: np.ndarray
    delta_e: np.ndarray
    e_error: np.ndarray
    fit: np.ndarray
    phase: str
    unresolved: tuple[int, ...] = ()
    """Heads whose reading's standard error exceeds a third of a tolerance."""
    unsure: tuple[int, ...] = ()
    """Heads within the tolerances, but not by twice the reading's standard error."""
    head_sem: np.ndarray | None = None
    """(S, 2): each head's standard error of ΔE*ab (0 without a colour target) and of the
    relative E error (NaN for a head without a target or with one reading)."""


def head_uncertainty(readings: np.ndarray, targets, tolerances: Tolerances, delta_e, e_error
                     ) -> tuple[tuple[int, ...], tuple[int, ...], np.ndarray]:
    """(unresolved, unsure, (S, 2) standard errors) of each aimed head's (S, n, 3) readings
    (NaN rows: a reading a head lacks), by the rules of ``rig tune --target``
    (:meth:`Tolerances.resolved`, :meth:`Tolerances.met_surely`): a floor's error is its
    shortfall only."""
    sem = np.full((len(targets), 2), np.nan)
    unresolved, unsure = [], []
    for i, target in enumerate(targets):
        if target is None:
            continue
        rows = readings[i][~np.isnan(readings[i]).any(axis=1)]
        if target.xy is not None:
            u = reading_uncertainty(rows, target.XYZ, tolerances.white)
            sem[i] = u.delta_e_sem, u.e_error_sem
        elif len(rows) > 1:
            sem[i] = 0.0, rows[:, 1].std(ddof=1) / np.sqrt(len(rows)) / target.E_lx
        if not (sem[i, 0] <= tolerances.delta_e / 3 and sem[i, 1] <= tolerances.illuminance / 3):
            unresolved.append(i)
            continue
        e_miss = min(e_error[i], 0.0) if target.floor else e_error[i]
        de = 0.0 if target.xy is None else delta_e[i]
        within = de <= tolerances.delta_e and abs(e_miss) <= tolerances.illuminance
        surely = (de + 2 * sem[i, 0] <= tolerances.delta_e
                  and abs(e_miss) + 2 * sem[i, 1] <= tolerances.illuminance)
        if within and not surely:
            unsure.append(i)
    return tuple(unresolved), tuple(unsure), sem


@dataclass
class LightingOutcome:
    run_id: int
    status: str
    converged: bool
    steps: list
    reason: str = ""
    model_step_s: float | None = None
    power_w: float | None = None


class LightingLoop:
    def __init__(self, store: Store, run_id: int, request: TargetsRequest, model: LightingModel,
                 devices, *, sleep=time.sleep, begin_step=None, first=None, model_step_s=None,
                 progress=None):
        self.store, self.run_id, self.request, self.model = store, run_id, request, model
        self.devices, self.sleep = devices, sleep
        self.begin_step = begin_step or (lambda step: None)
        self.first, self.model_step_s, self.progress = first, model_step_s, progress
        self.tolerances = Tolerances(request.tolerance_de, request.tolerance_e)
        self._stop = StopRequest()

    # -- the stored state --------------------------------------------------------------
    def _setting_text(self, levels) -> str:
        return setting_json(self.model.setting(levels), dict(self.model.lights))

    def _levels_of(self, text: str) -> np.ndarray:
        setting = decode_setting(text)
        return np.array([setting[n][c] for n, c in self.model.columns])

    def history(self) -> list[LightingStep]:
        """The steps stored (:func:`stored_lighting_steps`): each one's ``tune`` event marks
        it whole; its heads' readings give each head's mean. A step killed before its tune
        event is measured again."""
        steps = []
        for stored in stored_lighting_steps(self.store, self.run_id, self.model.heads):
            levels = self._levels_of(stored.setting)
            steps.append(self._scored(stored.index, levels, self.model.predict(levels),
                                      stored.readings, stored.phase))
        return steps

    def _stored_repeats(self, index: int, text: str) -> dict[int, np.ndarray]:
        """The repeats of step ``index`` stored before a restart at this setting, each
        (heads, 3) XYZ (NaN for a head it lacks): a resumed step reads only the rest, so
        its mean is that of the readings the store holds."""
        _, rows = self.store.rows("SELECT repeat, head, X, Y, Z FROM meter_readings WHERE "
                                  "run_id = ? AND step_index = ? AND setting = ?",
                                  (self.run_id, index, text))
        heads = {h: i for i, h in enumerate(self.model.heads)}
        out: dict[int, np.ndarray] = {}
        for repeat, head, *XYZ in rows:
            if head in heads:
                row = out.setdefault(repeat, np.full((len(heads), 3), np.nan))
                row[heads[head]] = [np.nan if v is None else v for v in XYZ]
        return out

    def _scored(self, index, levels, predicted, readings, phase) -> LightingStep:
        """A step scored from its (S, n, 3) readings: the means, their errors and how sure."""
        measured, sem = _mean_and_sem(readings)
        delta_e, e_error, fit = score(measured, self.model.targets, self.tolerances)
        unresolved, unsure, head_sem = head_uncertainty(readings, self.model.targets,
                                                        self.tolerances, delta_e, e_error)
        return LightingStep(index, np.asarray(levels), predicted, measured, sem, delta_e,
                            e_error, fit, phase, unresolved, unsure, head_sem)

    def _wanted(self, rows: list) -> bool:
        """Whether a step with ``rows`` ((S, 3) each) takes another reading: fewer than
        ``readings``; or, below ``max_readings``, a head's standard error above a third of a
        tolerance, or a head within the tolerances but not beyond twice that error."""
        if len(rows) < self.request.readings:
            return True
        if len(rows) >= self.request.reading_limit:
            return False
        readings = np.stack(rows).transpose(1, 0, 2)
        measured, _ = _mean_and_sem(readings)
        delta_e, e_error, _ = score(measured, self.model.targets, self.tolerances)
        unresolved, unsure, _ = head_uncertainty(readings, self.model.targets,
                                                 self.tolerances, delta_e, e_error)
        return bool(unresolved or unsure)

    # -- a step --------------------------------------------------------------------------
    def _next_levels(self, steps: list[LightingStep]) -> np.ndarray:
        if not steps:
            if self.first is None:
                started = time.perf_counter()
                self.first = model_step(self.model, self.tolerances)
                self.model_step_s = time.perf_counter() - started
            return self.first.levels
        last = steps[-1]
        G, f = self.model.secant_G(last.levels), last.levels / self.model.max_level
        # the columns the last step lit stay the ones in use: a reading corrects the model
        # where the levels are, and a jump to another vertex would meet errors it never saw
        # (all columns again where they alone cannot meet the targets)
        for bounds in ((0.0, np.where(last.levels > 0, 1.0, 0.0)), (0.0, 1.0)):
            step = correct(G, self.model.D, self.model.targets, self.model.power, f,
                           last.measured, bounds=bounds, tolerances=self.tolerances,
                           form=CORRECTION)
            if step.solution.feasible:
                break
        return _whole(step.fractions, self.model, step.G, step.D, self.tolerances)

    def _call(self, device: str, command: str, action):
        try:
            return action()
        except DriverError as error:
            raise _StepFailed(device, command, error) from error

    def _measure(self, index: int, levels, phase: str, warm: bool) -> LightingStep:
        setting = self.model.setting(levels)
        text = self._setting_text(levels)
        for name, values in setting:
            dimmer = self.devices.dimmers[name]
            self._call(f"dimmer {name}", "set levels", lambda d=dimmer, v=values: d.set_levels(*v))
        self._stop.wait((self.request.warmup_s if warm else 0.0) + self.request.settle_s,
                        self.sleep)
        heads = {h: i for i, h in enumerate(self.model.heads)}
        rows: list[np.ndarray] = []
        stored = self._stored_repeats(index, text)
        pattern = tuple(0 for _ in range(4))
        while self._wanted(rows):
            repeat = len(rows)
            if repeat in stored:  # read before a restart: kept, as the store keeps it
                rows.append(stored[repeat])
                continue
            if self._stop:
                raise Stopped
            step = Step(index, "pattern", pattern, repeat, setting)
            self.begin_step(step)
            got = self._call("meter", "measure", self.devices.read_heads)
            self.store.record_events(self.run_id, "meter", step,
                                     [(h, meter_event(r)) for h, r in got], setting=text)
            row = np.full((len(heads), 3), np.nan)
            for h, r in got:
                row[heads[h]] = (r.X, r.Y, r.Z)
            rows.append(row)
        predicted = self.model.predict(levels)
        result = self._scored(index, levels, predicted, np.stack(rows).transpose(1, 0, 2),
                              phase)
        # the step's tune event is its summary, at its worst head (every head's readings are
        # in the meter stream): stored last, it marks the step whole
        aimed = [i for i, t in enumerate(self.model.targets) if t is not None]
        worst = max(aimed, key=lambda i: result.fit[i])
        event = {**{f"predicted_{c}": float(predicted[worst, k]) for k, c in enumerate("XYZ")},
                 **{f"measured_{c}": float(result.measured[worst, k])
                    for k, c in enumerate("XYZ")},
                 "delta_e": float(np.nan_to_num(result.delta_e[worst], nan=0.0)),
                 "e_error": float(result.e_error[worst]), "phase": phase}
        self.store.record_event(self.run_id, "tune", Step(index, "pattern", pattern, 0), event,
                                setting=text)
        return result

    def _unresolved_reason(self, step: LightingStep) -> str:
        """Why the tune stops: a head whose meter cannot resolve the tolerances at its light
        level within ``max_readings``, and what it can resolve (three standard errors)."""
        i = step.unresolved[0]
        de_sem, e_sem = step.head_sem[i]
        target = self.model.targets[i]
        colour = "" if target.xy is None else f"ΔE*ab >= {3 * de_sem:.2f} and "
        return (f"the meter cannot resolve the tolerances at sensor {target.sensor} (head "
                f"{self.model.heads[i]}, {target.E_lx:g} lx) in {self.request.reading_limit} "
                "readings: standard "
                f"error ΔE*ab {de_sem:.3f}, E {100 * e_sem:.2f} %; it resolves {colour}"
                f"E error >= {300 * e_sem:.2f} %")

    def _say(self, step: LightingStep) -> None:
        if self.progress is None:
            return
        aimed = [i for i, t in enumerate(self.model.targets) if t is not None]
        worst = max(aimed, key=lambda i: step.fit[i])
        met = int((step.fit[aimed] <= 1.0).sum())
        watts = self.model.power.power_w(step.levels / self.model.max_level)
        de = step.delta_e[worst]
        self.progress.write(
            f"  step {step.index} ({step.phase}): {met}/{len(aimed)} heads met, {watts:.1f} W; "
            f"worst {self.model.heads[worst]}: E error {100 * step.e_error[worst]:+.2f} %"
            + ("" if np.isnan(de) else f", ΔE*ab {de:.3f}") + "\n")
        self.progress.flush()

    def run(self) -> LightingOutcome:
        steps = self.history()
        with stop_on_sigint(self._stop.set):
            while True:
                aimed = [i for i, t in enumerate(self.model.targets) if t is not None]
                if steps and (steps[-1].fit[aimed] <= 1.0).all() and not steps[-1].unsure:
                    return self._finish("completed", True, steps, "")
                if steps and steps[-1].unresolved:
                    return self._finish("completed", False, steps,
                                        self._unresolved_reason(steps[-1]))
                if len(steps) >= self.request.max_steps:
                    return self._finish("completed", False, steps,
                                        f"not converged in {len(steps)} steps")
                if self._stop:
                    return self._finish("interrupted", False, steps,
                                        f"stopped by the user before step {len(steps)}")
                index = len(steps)
                levels = self._next_levels(steps)
                try:
                    step = self._measure(index, levels, "model" if index == 0 else "correction",
                                         warm=index == 0)
                except Stopped:
                    return self._finish("interrupted", False, steps,
                                        f"stopped by the user during step {index}")
                except _StepFailed as failure:
                    self.store.record_failure(self.run_id, Step(index, "pattern", (0, 0, 0, 0), 0),
                                              device=failure.device, command=failure.command,
                                              message=str(failure.error))
                    return self._finish("failed", False, steps, f"step {index}: {failure}")
                steps.append(step)
                self._say(step)

    def _finish(self, status, converged, steps, reason) -> LightingOutcome:
        self.store.finish_run(self.run_id, status, reason)
        power = None if not steps else float(self.model.power.power_w(
            steps[-1].levels / self.model.max_level))
        return LightingOutcome(self.run_id, status, converged, steps, reason, self.model_step_s,
                               power)


def _finite(value) -> float | None:
    value = float(value)
    return value if np.isfinite(value) else None


def outcome_json(model: LightingModel, outcome: LightingOutcome, request: TargetsRequest,
                 virtual: bool) -> dict:
    """The contract of ``rig tune --targets --json`` (docs/intelligent-lighting.md)."""
    last = outcome.steps[-1] if outcome.steps else None
    levels = {}
    if last is not None:
        for name, values in model.setting(last.levels):
            levels[name] = dict(zip(dict(model.lights)[name], values, strict=True))
    sensors = {}
    for i, head in enumerate(model.heads):
        target = model.targets[i]
        entry = {"head": head, "target": None if target is None else
                 {"E": target.E_lx, "E_min": target.floor,
                  **({} if target.xy is None else {"x": target.xy[0], "y": target.xy[1]})}}
        if last is not None:
            entry["measured"] = dict(zip("XYZ", map(float, last.measured[i]), strict=True))
            entry["measured_sem"] = {c: (None if np.isnan(v) else float(v))
                                     for c, v in zip("XYZ", last.sem[i], strict=True)}
            entry["delta_e"] = None if np.isnan(last.delta_e[i]) else float(last.delta_e[i])
            entry["e_error"] = None if np.isnan(last.e_error[i]) else float(last.e_error[i])
            # Δu'v' beside ΔE*ab where the target has a colour (a relative ΔE*ab and a floor
            # alone cannot show a chromaticity shift and a brightness shift apart)
            entry["delta_uv"] = None if target is None or target.xy is None else _finite(
                delta_uv(last.measured[i], target.XYZ))
        sensors[model.sensors[i]] = entry
    steps = [{"index": s.index, "phase": s.phase, "levels": {
        n: dict(zip(dict(model.lights)[n], v, strict=True)) for n, v in model.setting(s.levels)},
        "power_w": float(model.power.power_w(s.levels / model.max_level)),
        "heads_met": int(sum(1 for i, t in enumerate(model.targets)
                             if t is not None and s.fit[i] <= 1.0))} for s in outcome.steps]
    return {"run": outcome.run_id, "status": outcome.status, "converged": outcome.converged,
            "virtual": virtual, "objective": request.objective,
            "objective_means": LIGHTING_OBJECTIVES[request.objective],
            "power_w": outcome.power_w, "levels": levels, "sensors": sensors, "steps": steps,
            "model_step_ms": None if outcome.model_step_s is None
            else 1000 * outcome.model_step_s, "reason": outcome.reason}


def start(db, request: TargetsRequest, rig: RigConfig, *, lab_path=None, record_dir=None,
          faults=None, progress=sys.stderr):
    """A new tune of every luminaire to ``request``'s targets: (model, outcome). The model
    step (refusing infeasible targets) comes before any device opens."""
    return start_many(db, [request], rig, lab_path=lab_path, record_dir=record_dir,
                      faults=faults, progress=progress)[0]


def start_many(db, requests: list[TargetsRequest], rig: RigConfig, *, lab_path=None,
               record_dir=None, faults=None, progress=None, model=None):
    """One tune run per request, one after another on the same devices and virtual lab
    (``rig bench tune --luminaires``); every request's model step is made, and infeasible
    targets refused, before any device opens. ``model``: a :func:`lighting_model` of the
    same room and characterisation to reuse (its targets replaced by each request's)."""
    from rig.run.session import lab_config_for
    from rig.tune.session import _opened_lab

    if not rig.meters:
        raise InputError(f"{rig.source}: the rig has no [meter]; rig tune measures with it")
    with Store.existing(db) as store:
        store.require_runs(*{r.characterization for r in requests})
    lab_config = lab_config_for(rig, lab_path)
    lab_toml = lab_config.toml_text if lab_config is not None else None
    planned = []
    for request in requests:
        mine = lighting_model(db, request, rig, lab_toml) if model is None else \
            with_targets(model, request, rig)
        tolerances = Tolerances(request.tolerance_de, request.tolerance_e)
        started = time.perf_counter()
        first = model_step(mine, tolerances)
        planned.append((request, mine, first, time.perf_counter() - started))
    out = []
    with Store(db) as store, _opened_lab(rig, lab_config, record_dir, faults) as opened:
        devices, lab, state = opened
        for request, mine, first, elapsed in planned:
            run_id = start_tune_run(store, devices, rig, request, lab_config if lab else None,
                                    f"tune {request.label}")
            state["safe"].attach(store, run_id)
            with store.lock_run(run_id):
                outcome = _run(store, run_id, request, mine, devices, lab, first, elapsed,
                               progress, rig)
            out.append((mine, outcome))
        state["ok"] = all(o.status == "completed" for _, o in out)
    return out


def with_targets(model: LightingModel, request: TargetsRequest, rig: RigConfig) -> LightingModel:
    """``model`` with ``request``'s targets (the same room, characterisation and power)."""
    from dataclasses import replace

    by_sensor = {g.sensor: g for g in request.goals}
    check_sensors(request.goals, tuple(dict.fromkeys(model.sensors)), f"rig {rig.name}'s heads",
                  request.source)
    return replace(model, targets=tuple(by_sensor.get(s) for s in model.sensors))


def _run(store, run_id, request, model, devices, lab, first, elapsed, progress, rig):
    from rig.tune.session import _wait

    if progress is not None:
        label = " on the VIRTUAL lab (simulated instruments)" if lab else ""
        progress.write(f"run {run_id}: tune {request.label} at {model.where}, objective "
                       f"{request.objective}{label}\n")
    if lab is not None:
        lab.begin_run(request.settle_s, request.warmup_s)
    loop = LightingLoop(store, run_id, request, model, devices,
                        sleep=lab.sleep if lab else _wait(rig),
                        begin_step=lab.begin_step if lab else None, first=first,
                        model_step_s=elapsed, progress=progress)
    return loop.run()


def resume(db, run_id: int, record, *, faults=None, progress=sys.stderr,
           accept_device_change: bool = False):
    from rig.config.rigs import rig_from_toml
    from rig.run.session import lab_config_for
    from rig.tune.session import _opened_lab
    from rig.tune.targets import targets_request_from_toml

    request = targets_request_from_toml(record.campaign_toml, f"run {run_id} tune request")
    rig = rig_from_toml(record.rig_toml, f"run {run_id} rig")
    lab_config = lab_config_for(rig, lab_toml=record.lab_toml, source=f"run {run_id} virtual lab")
    model = lighting_model(db, request, rig, record.lab_toml)
    with Store(db) as store, store.lock_run(run_id):
        store.resume_run(run_id)

        def failed(error):
            store.finish_run(run_id, "failed", f"devices could not be opened: {error}")

        with _opened_lab(rig, lab_config, None, faults, on_open_error=failed) as opened:
            devices, lab, state = opened
            state["safe"].attach(store, run_id)
            from rig.run.identities import resume_on_same_devices

            resume_on_same_devices(store, run_id, rig.name, record, devices.identities(),
                                   accept_device_change)
            outcome = _run(store, run_id, request, model, devices, lab, None, None, progress,
                           rig)
            state["ok"] = outcome.status == "completed"
    return model, outcome
