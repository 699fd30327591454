"""A rig of several luminaires and heads on the virtual lab, end to end: the characterisation
of each luminaire, the gain matrix measured per head, the gains against the simulated room,
and least-power tunes to per-sensor targets.

Outside truth: the virtual lab's own physics (each luminaire's true spectrum through the
room's transport and the meter's filters, noise-free) for what the heads measure; the linear
programme's optimum on the simulated gains for the tune's power."""

import json

import numpy as np
import pytest

from rig.analysis.gains import RESOLVED_SEM, compare_gains
from rig.config.rigs import load_rig
from rig.store.store import Store

from .room import write_room


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    """The small room characterised (each luminaire alone at four levels) and its gains
    measured (each channel alone at 500 and 1000, three readings), once for the module."""
    from rig.cli import main

    folder = tmp_path_factory.mktemp("room")
    paths = write_room(folder)
    db = folder / "room.sqlite"
    for campaign in ("characterize", "gains"):
        assert main(["run", str(paths[campaign]), "--rig", str(paths["rig"]), "--db",
                     str(db)]) == 0
    return paths, db


def test_every_head_is_stored_with_the_step_s_setting(room):
    paths, db = room
    with Store.existing(db) as store:
        _, rows = store.rows("SELECT step_index, repeat, head, setting FROM meter_readings "
                             "WHERE run_id = 2 ORDER BY step_index, repeat, head")
    assert len(rows) == (1 + 3 * 4 * 2) * 3 * 2  # steps x repeats x heads
    assert {r[2] for r in rows} == {"head-desk", "head-wall"}
    dark = json.loads(rows[0][3])
    assert dark == {n: {"R": 0, "G": 0, "B": 0, "Y": 0} for n in "ABC"}
    lit = json.loads(rows[6][3])  # step 1: luminaire A's red at 500
    assert lit["A"] == {"R": 500, "G": 0, "B": 0, "Y": 0} and lit["B"]["R"] == 0


def test_the_measured_gains_are_the_lab_s_physics(room):
    """Each entry's mean reading minus the dark's against the virtual lab's noise-free
    heads at that setting (its physics computed apart from the pipeline): equal within four
    standard errors and the meter's four digits."""
    from rig.analysis.gains import measured_gains
    from rig.config.virtual_lab import load_virtual_lab
    from rig.run.virtual_room import VirtualRoomLab, solve_room

    paths, db = room
    rig = load_rig(paths["rig"])
    with Store.existing(db) as store:
        gains = measured_gains(store, 2)
    lab = VirtualRoomLab(load_virtual_lab(), rig, solve_room(rig))
    lab.warmup_s, lab.settle_s = 1800.0, 0.0
    sensor_of = lab.room.sensor_of_head
    checked = 0
    for i, (name, channel, level) in enumerate(gains.columns):
        index = 1 + 3 * i + 1  # the step of this entry (the dark is step 0), its middle repeat
        lab._step = (index, 1)
        for other in lab.lit:
            lab.lit[other][:] = 0
        dark = lab.heads_XYZ().copy()
        lab.lit[name]["RGBY".index(channel)] = level
        true = lab.heads_XYZ() - dark
        for k, head in enumerate(gains.heads):
            want = true[sensor_of[head], 1]
            got = gains.XYZ[i, k, 1]
            allowed = 4 * gains.sem[i, k] + 2e-3 * abs(want) + 0.02
            assert abs(got - want) <= allowed, (name, channel, level, head, got, want)
            checked += 1
    assert checked == 48


def test_the_gains_agree_with_the_simulated_room_where_the_meter_resolves_them(room):
    """Simulated through the meter's filters (--meter-model lab), so that only the room and
    the characterisation are compared: every resolved entry within 2 % (the virtual
    spectroradiometer's 0.3 nm wavelength offset moves the red channel's simulated light by
    about 1-2 %) and most within 1 %."""
    paths, db = room
    found = compare_gains(db, 2, 1, meter_model="lab")
    s = found.summary()
    resolved = found.resolved()
    assert s["resolved"] == len(resolved) >= 10
    assert all(e.measured_sem_lx <= RESOLVED_SEM * e.measured_lx for e in resolved)
    errors = np.array([e.error for e in resolved])
    assert np.abs(errors).max() <= 0.02
    assert (np.abs(errors) <= 0.01).mean() >= 0.8
    assert found.findings == ()
    cie = compare_gains(db, 2, 1)  # the meter's own mismatch left in: the blue reads ~10 % low
    assert cie.summary()["error_abs_mean"] > s["error_abs_mean"]


def test_a_wall_darker_than_the_model_is_named(tmp_path, room):
    """The lab's room with its x = 6 m wall 0.1 darker than the model's: the entries near it
    are worst, and the finding names that wall."""
    from rig.cli import main

    paths, db = room
    wrong = write_room(tmp_path / "wrong", wall=', right = "dark-paint"')
    store = tmp_path / "wrong.sqlite"
    store.write_bytes(db.read_bytes())  # the same characterisation
    assert main(["run", str(wrong["gains"]), "--rig", str(wrong["rig"]), "--db",
                 str(store)]) == 0
    found = compare_gains(store, 3, 1, scene_path=paths["scene"], meter_model="lab")
    assert any("face at x = 6.00 m" in f for f in found.findings), found.findings
    assert found.worst(1)[0].sensor == "by-the-wall"


def test_a_tune_to_per_sensor_targets_meets_them_at_the_lp_s_least_power(room, rig,
                                                                           tmp_path):
    paths, db = room
    targets = tmp_path / "targets.toml"
    targets.write_text('[[targets]]\nsensor = "desk"\nE = 300\ncct = 4000\n\n'
                       '[[targets]]\nsensor = "by-the-wall"\nE = 150\nE_min = true\n')
    status, out, err = rig("tune", "--rig", paths["rig"], "--db", db, "--characterization", 1,
                           "--targets", targets, "--json")
    assert status == 0, err
    result = json.loads(out)
    assert result["converged"] and len(result["steps"]) <= 5
    assert set(result["levels"]) == {"A", "B", "C"}
    desk = result["sensors"]["desk"]
    assert abs(desk["measured"]["Y"] / 300 - 1) <= 0.01 and desk["delta_e"] <= 0.5
    assert result["sensors"]["by-the-wall"]["measured"]["Y"] >= 150 * 0.99
    assert set(desk["measured_sem"]) == {"X", "Y", "Z"} and desk["measured_sem"]["Y"] > 0
    # met beyond the meter's noise: the error plus twice its standard error within 1 %
    assert abs(desk["measured"]["Y"] / 300 - 1) + 2 * desk["measured_sem"]["Y"] / 300 <= 0.01
    # Δu'v' beside ΔE*ab: colour-science's u'v' of the reading against the target's
    import colour

    from sim.colour.quality import CCT_Duv_to_xy

    uv = colour.xy_to_Luv_uv(np.array([colour.XYZ_to_xy(np.array(list(
        desk["measured"].values()))), CCT_Duv_to_xy(4000, 0.0)]))
    assert desk["delta_uv"] == pytest.approx(float(np.linalg.norm(uv[0] - uv[1])), rel=1e-6)
    assert result["sensors"]["by-the-wall"]["delta_uv"] is None  # a floor of E alone
    # the power against the programme's optimum on the model's gains at full level, for the
    # same targets: within 2 % (the loop meets the targets as the meter reads them, through
    # the LEDs' dimming curves, which the linear gains do not have)
    from rig.tune.lighting import lighting_model
    from rig.tune.targets import TargetsRequest
    from sim.instruments.lighting_control import least_power

    model = lighting_model(db, TargetsRequest(targets.read_text(), 1), load_rig(paths["rig"]))
    optimum = least_power(model.G, model.D, model.targets, model.power).power_w
    assert result["power_w"] == pytest.approx(optimum, rel=0.02)


def test_a_target_the_meter_cannot_resolve_stops_the_tune_and_says_what_it_can(room, rig,
                                                                              tmp_path):
    """At 2 lx the virtual meter's noise keeps the standard error of ΔE*ab above a third of
    0.5 after every reading allowed: the tune stops (exit 1), naming the head and the
    tolerance its readings resolve, instead of calling noise met."""
    paths, db = room
    targets = tmp_path / "dim.toml"
    targets.write_text('[[targets]]\nsensor = "desk"\nE = 2\ncct = 4000\n')
    status, out, err = rig("tune", "--rig", paths["rig"], "--db", db, "--characterization", 1,
                           "--targets", targets, "--readings", 4, "--max-readings", 8,
                           "--json")
    assert status == 1, err
    result = json.loads(out)
    assert not result["converged"] and len(result["steps"]) == 1
    assert "the meter cannot resolve the tolerances at sensor desk (head head-desk, 2 lx) in " \
        "8 readings" in result["reason"]
    with Store(db) as store:
        run = max(r.run_id for r in store.runs())
        _, rows = store.rows("SELECT COUNT(DISTINCT repeat) FROM meter_readings WHERE "
                             "run_id = ?", (run,))
    assert rows[0][0] == 8  # every reading allowed was taken first


def test_infeasible_targets_are_refused_before_any_device(room, rig, tmp_path):
    paths, db = room
    targets = tmp_path / "bad.toml"
    targets.write_text('[[targets]]\nsensor = "desk"\nE = 300\ncct = 2700\n\n'
                       '[[targets]]\nsensor = "by-the-wall"\nE = 300\ncct = 6500\n')
    with Store.existing(db) as store:
        before = len(store.runs())
    status, out, err = rig("tune", "--rig", paths["rig"], "--db", db, "--characterization", 1,
                           "--targets", targets)
    assert status == 2
    assert "targets infeasible: desk (E 300 lx" in err and "conflicts with by-the-wall" in err
    assert "nearest feasible:" in err and err.count("\n") == 1
    with Store.existing(db) as store:
        assert len(store.runs()) == before


def test_an_unknown_sensor_and_mismatched_fixtures_are_one_line(room, rig, tmp_path):
    paths, db = room
    targets = tmp_path / "t.toml"
    targets.write_text('[[targets]]\nsensor = "window"\nE = 300\n')
    status, _, err = rig("tune", "--rig", paths["rig"], "--db", db, "--characterization", 1,
                         "--targets", targets)
    assert status == 2 and "target sensor(s) 'window' not in" in err
    assert "its sensors with a head: desk, by-the-wall" in err
    fewer = write_room(tmp_path / "fewer", names=("A", "B"))
    status, _, err = rig("compare", "--gains", "--db", db, "--run", 2, "--characterization", 1,
                         "--scene", fewer["scene"])
    assert status == 2 and "rig luminaires with no scene fixture: C" in err
    missing = tmp_path / "no-such-meter.toml"
    status, _, err = rig("compare", "--gains", "--db", db, "--run", 2, "--characterization", 1,
                         "--meter-model", missing)
    assert status == 2 and err.strip() == f"rig compare: error: {missing}: no such file"


def test_a_run_stopped_by_a_device_error_resumes_with_every_head_once(tmp_path):
    """The meter fails mid-run (over range at its 20th XYZ read): the run stops, failed;
    `rig resume` measures the rest, and every step ends with each head stored once."""
    from rig.config.campaigns import load_campaign
    from rig.run import session

    paths = write_room(tmp_path / "room")
    db = tmp_path / "resume.sqlite"
    rig = load_rig(paths["rig"])
    first = session.start(db, load_campaign(paths["gains"]), rig,
                          faults={"meter": "error=5@xyz#20"}, progress=None)
    assert first.status == "failed" and "meter" in first.reason
    with Store.existing(db) as store:
        done = len(store.done_steps(first.run_id))
    # two heads, each read once a step: the 20th read is step 9's second head (head 04), so
    # steps 0-8 are stored, and the reason names the step and the head
    assert done == 9 and first.reason.startswith("step 9: meter: ") and "(head 04)" in first.reason
    again = session.resume(db, first.run_id, progress=None)
    assert again.status == "completed" and again.measured == 75 - done
    with Store.existing(db) as store:
        _, rows = store.rows("SELECT step_index, repeat, head FROM meter_readings WHERE "
                             "run_id = ?", (first.run_id,))
    assert len(rows) == len(set(rows)) == 75 * 2


def test_a_tune_stopped_by_a_device_error_resumes_to_its_targets(room, rig, tmp_path):
    """The meter fails at its 20th XYZ read (the tune's second step, its third reading): the
    tune run stops, failed; `rig resume` continues from its stored steps and converges."""
    from rig.tune import lighting
    from rig.tune.targets import TargetsRequest

    paths, db = room
    store = tmp_path / "tune.sqlite"
    store.write_bytes(db.read_bytes())
    request = TargetsRequest('[[targets]]\nsensor = "desk"\nE = 250\nx = 0.42\ny = 0.40\n',
                             1, readings=8)
    _, first = lighting.start(store, request, load_rig(paths["rig"]),
                              faults={"meter": "error=5@xyz#20"}, progress=None)
    assert first.status == "failed" and len(first.steps) == 1
    status, out, err = rig("resume", "--db", store, first.run_id)
    assert status == 0, err
    # both endings, the failure and the completion, left every luminaire at 0, read back
    with Store.existing(store) as s:
        safe = [m for _, m in s.run_log(first.run_id) if m.startswith("safe state")]
    assert safe == ["safe state pending: driving the luminaires (safe levels A 0 0 0 0; "
                    "B 0 0 0 0; C 0 0 0 0)",
                    "safe state confirmed: A 0 0 0 0; B 0 0 0 0; C 0 0 0 0 read back"] * 2
    with Store.existing(store) as s:
        record = s.run(first.run_id)
        _, rows = s.rows("SELECT step_index, repeat, head FROM meter_readings WHERE run_id = ?",
                         (first.run_id,))
    assert record.status == "completed"
    assert len(rows) == len(set(rows))  # no reading stored twice
    assert "converged" in out
