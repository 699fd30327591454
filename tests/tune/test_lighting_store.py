"""What a tune of several luminaires reads back from the store (rig.tune.lighting): the whole
steps with every head's readings, and a step resumed after a kill keeping the readings the
store holds. Fake devices and a fake room: no transport is solved."""

from types import SimpleNamespace

import numpy as np
import pytest

from drivers.cl200a import MeterReading
from rig.errors import InputError
from rig.store.store import Store
from rig.tune.lighting import LightingLoop, LightingModel, stored_lighting_steps
from rig.tune.targets import TargetsRequest
from sim.instruments.lighting_control import PowerModel
from tests.report import many_luminaires as many


def _model(request) -> LightingModel:
    """A model that predicts nothing (zeros) at the three heads: its tables all zero."""
    columns = tuple((lum.name, c) for lum in many.RIG.luminaires for c in lum.channels)
    goals = {g.sensor: g for g in request.goals}
    tables = tuple(np.zeros((1001, 3, 3)) for _ in columns)
    return LightingModel(columns, many.HEADS, many.SENSORS, tables, np.zeros((3, 3)),
                         np.full(len(columns), 1000.0), PowerModel(np.ones(len(columns))),
                         tuple(goals.get(s) for s in many.SENSORS),
                         tuple((lum.name, lum.channels) for lum in many.RIG.luminaires),
                         "fake", "3 heads", {})


class Meter:
    """Every head reads ``Y`` = 100 * (1 + head index) + the call count; X = Z = Y."""

    def __init__(self):
        self.calls = 0

    def read_heads(self):
        self.calls += 1
        return [(h, MeterReading(v, v, v, v, 1 / 3, 1 / 3, " ", False, False, "fake", ()))
                for h, v in ((h, 100.0 * (1 + k) + self.calls)
                             for k, h in enumerate(many.HEADS))]


def test_stored_steps_are_those_with_a_tune_event_each_head_in_the_rigs_order(tmp_path):
    with Store(tmp_path / "lab.sqlite") as store:
        run = many.tune_run(store, many.characterization_run(store), steps=2,
                            killed_step=True)
        steps = stored_lighting_steps(store, run, many.HEADS)
        assert [s.index for s in steps] == [0, 1]
        mean, sem = steps[1].mean_and_sem
        np.testing.assert_allclose(mean, many.TUNE_XYZ[1])
        np.testing.assert_allclose(sem, many.SPREAD)
        with pytest.raises(InputError, match="head 'window', which the run's rig does not"):
            stored_lighting_steps(store, run, ("desk-1", "desk-2"))


def test_a_resumed_step_keeps_its_stored_readings_and_reads_only_the_rest(tmp_path):
    request = TargetsRequest(many.TARGETS_TOML, 1, readings=3)
    model = _model(request)
    levels = np.array([650, 312, 405, 118, 192])
    with Store(tmp_path / "lab.sqlite") as store:
        run = store.start_run(campaign_name="tune", campaign_toml=request.to_toml(),
                              rig_toml=many.RIG_TOML, streams=("meter", "tune"),
                              virtual=True, run_kind="tune")
        meter = Meter()
        devices = SimpleNamespace(dimmers={lum.name: SimpleNamespace(set_levels=lambda *v: None)
                                           for lum in many.RIG.luminaires},
                                  read_heads=meter.read_heads)
        loop = LightingLoop(store, run, request, model, devices, sleep=lambda s: None)
        text = loop._setting_text(levels)
        # killed after the first repeat: its readings are stored, the step's tune event not
        from rig.campaign.plan import Step
        from rig.run.events import meter_event

        store.record_events(run, "meter", Step(0, "pattern", (0, 0, 0, 0), 0),
                            [(h, meter_event(r)) for h, r in Meter().read_heads()],
                            setting=text)
        assert loop.history() == []
        step = loop._measure(0, levels, "model", warm=False)
        assert meter.calls == 2  # repeats 1 and 2; repeat 0 is the stored one
        # repeat 0 read 100 (k+1) + 1, the new ones + 1 and + 2: the mean is + 4/3
        expected = np.array([100.0 * (1 + k) + 4 / 3 for k in range(3)])
        np.testing.assert_allclose(step.measured[:, 1], expected)
        (again,) = loop.history()
        np.testing.assert_allclose(again.measured, step.measured)
        np.testing.assert_allclose(again.sem, step.sem)


def test_the_request_of_a_tune_run_reads_back_as_written():
    """Its targets file's text (newlines, quotes, a backslash) survives the run record."""
    from rig.tune.targets import targets_request_from_toml

    text = many.TARGETS_TOML + '# a "quoted" note \\ and a tab\t\n'
    request = TargetsRequest(text, 3, readings=4)
    assert targets_request_from_toml(request.to_toml(), "record") == request
