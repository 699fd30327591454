"""Every ending of a run or a tune leaves the luminaires at the rig's safe levels, read back
(docs/reliability.md, "Safe state"); a run that could not (killed, or the dimmer gone) is
reported by the next command on the rig."""

from __future__ import annotations

import json

import pytest

from rig.cli import main
from rig.errors import InputError
from rig.run import runner as runner_module
from rig.run import session
from rig.run.safe_state import SAFE_STATE_ENV, SafeState, marker_dir, report_unsafe
from rig.store.store import Store
from tests.campaign.loopback import loopback_campaign, loopback_rig

SAFE = (0, 0, 0, 0)
DEAD_PID = 2 ** 22 + 1
"""Above Linux's largest pid_max: no process has it."""


@pytest.fixture(autouse=True)
def markers(tmp_path, monkeypatch):
    folder = tmp_path / "safe-state"
    monkeypatch.setenv(SAFE_STATE_ENV, str(folder))
    return folder


def log_of(db, run_id=1) -> list[str]:
    with Store(db) as store:
        return [message for _, message in store.run_log(run_id)]


def test_a_completed_run_leaves_the_dimmer_at_zero_read_back(tmp_path, markers):
    campaign, _ = loopback_campaign(tmp_path)
    with loopback_rig(tmp_path) as (rig, dimmer, _):
        outcome = session.start(tmp_path / "s.sqlite", campaign, rig, progress=None)
        assert outcome.status == "completed" and outcome.measured == 16
        assert dimmer.levels == SAFE
    messages = log_of(tmp_path / "s.sqlite")
    assert messages[1] == "safe state pending: driving the luminaires (safe levels " \
                          "luminaire 0 0 0 0)"
    assert messages[-1] == "safe state confirmed: luminaire 0 0 0 0 read back"
    assert list(markers.glob("*.json")) == []  # confirmed: no marker left


def test_the_rigs_safe_levels_are_the_ones_set(tmp_path):
    campaign, _ = loopback_campaign(tmp_path)
    with loopback_rig(tmp_path, extra="[safe_levels]\nY = 40\nR = 3\n") as (rig, dimmer, _):
        session.start(tmp_path / "s.sqlite", campaign, rig, progress=None)
        assert dimmer.levels == (3, 0, 0, 40)


def test_a_device_error_that_fails_the_run_still_leaves_it_safe(tmp_path):
    campaign, _ = loopback_campaign(tmp_path)
    with loopback_rig(tmp_path, meter_faults="no-reply@9") as (rig, dimmer, _):
        outcome = session.start(tmp_path / "s.sqlite", campaign, rig, progress=None)
        assert outcome.status == "failed" and "meter" in outcome.reason
        assert dimmer.levels == SAFE


def test_an_exception_mid_run_still_leaves_it_safe(tmp_path, monkeypatch):
    campaign, _ = loopback_campaign(tmp_path)
    calls = []

    def broken(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("the disk is full")
        return original(self, *args, **kwargs)

    original = Store.record_event
    monkeypatch.setattr(Store, "record_event", broken)
    with loopback_rig(tmp_path) as (rig, dimmer, _):
        with pytest.raises(RuntimeError, match="the disk is full"):
            session.start(tmp_path / "s.sqlite", campaign, rig, progress=None)
        assert dimmer.levels == SAFE


def test_ctrl_c_pressed_twice_aborts_at_once_and_still_leaves_it_safe(tmp_path, monkeypatch):
    campaign, _ = loopback_campaign(tmp_path)
    original = runner_module.Runner._measure

    def interrupted(self, step):
        if step.index == 4:
            raise KeyboardInterrupt  # what the second Ctrl-C raises mid-step
        return original(self, step)

    monkeypatch.setattr(runner_module.Runner, "_measure", interrupted)
    with loopback_rig(tmp_path) as (rig, dimmer, _):
        with pytest.raises(KeyboardInterrupt):
            session.start(tmp_path / "s.sqlite", campaign, rig, progress=None)
        assert dimmer.levels == SAFE
    assert log_of(tmp_path / "s.sqlite")[-1].startswith("safe state confirmed")


def test_a_resume_ends_safe_too(tmp_path):
    campaign, _ = loopback_campaign(tmp_path)
    db = tmp_path / "s.sqlite"
    with loopback_rig(tmp_path, meter_faults="no-reply@9") as (rig, dimmer, _):
        assert session.start(db, campaign, rig, progress=None).status == "failed"
        resumed = session.resume(db, progress=None)
        assert resumed.status == "completed" and dimmer.levels == SAFE
    assert log_of(db).count("safe state confirmed: luminaire 0 0 0 0 read back") == 2


def test_a_dimmer_gone_at_the_end_is_one_line_and_the_next_command_says_so(tmp_path, capsys,
                                                                          markers):
    campaign, _ = loopback_campaign(tmp_path)
    db = tmp_path / "s.sqlite"
    with loopback_rig(tmp_path, dimmer_faults="disconnect@20") as (rig, dimmer, rig_path):
        outcome = session.start(db, campaign, rig, progress=None)
        port = rig.dimmer.port
    assert outcome.status == "failed"
    err = capsys.readouterr().err.splitlines()
    unsafe = [line for line in err if "safe state NOT confirmed" in line]
    assert len(unsafe) == 1 and unsafe[0].startswith("rig run: error: safe state NOT "
                                                     "confirmed (safe levels luminaire 0 0 0 0)")
    assert log_of(db)[-1].startswith("safe state NOT confirmed")
    [marker] = markers.glob("*.json")
    assert json.loads(marker.read_text())["runs"] == [{"db": str(db), "run_id": 1}]
    # the next command on this dimmer (another process: this one's marker is its own)
    # names the run and when it began
    marker.write_text(json.dumps({**json.loads(marker.read_text()), "pid": DEAD_PID}))
    assert main(["dimmer", "get", "--tcp", port, "--timeout", "0.2"]) == 1
    said = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert said == [f"rig dimmer: warning: run 1 of {db} (rig 'loopback') began driving the "
                    f"luminaires at {json.loads(marker.read_text())['started_at']} and ended "
                    "without its safe state (killed, or the safe state failed): the "
                    "luminaires may still be lit"]


def test_a_killed_runs_marker_is_reported_by_run_and_cleared_by_a_safe_ending(tmp_path,
                                                                             capsys, markers):
    campaign, _ = loopback_campaign(tmp_path)
    with loopback_rig(tmp_path) as (rig, dimmer, _):
        # what `kill -9` leaves: a marker whose process is gone
        left = SafeState(rig, None, "run").begin()
        record = json.loads(left.path.read_text())
        left.path.write_text(json.dumps({**record, "pid": DEAD_PID}))
        assert report_unsafe("run", rig) == 1
        session.start(tmp_path / "s.sqlite", campaign, rig, progress=None)
        assert dimmer.levels == SAFE
    err = capsys.readouterr().err
    assert err.count("rig run: warning: a `rig run` that stored no run (rig 'loopback')") == 2
    assert list(markers.glob("*.json")) == []  # the luminaires are safe now
    assert report_unsafe("run", rig) == 0


def test_a_virtual_or_replayed_rig_writes_no_marker(markers):
    from rig.config.rigs import load_rig
    from tests.campaign.runs import ROOT

    replayed = load_rig(ROOT / "fixtures" / "cassettes" / "campaign" / "rig.toml")
    for rig in (load_rig("virtual"), replayed):
        assert SafeState(rig, None, "run").begin().path is None
    assert not markers.exists() and marker_dir() == markers


@pytest.mark.parametrize(("extra", "message"), [
    ("[safe_levels]\nY = 1001\n", "key 'safe_levels.Y': 1001 is not allowed; expected an "
                                  "integer 0..1000"),
    ("[safe_levels]\nW = 1\n", "unknown key 'safe_levels.W'; allowed keys in [safe_levels]: "
                               "R, G, B, Y"),
    ("[safe_levels.lamp]\nR = 1\n", "unknown key 'safe_levels.lamp'; allowed keys in "
                                    "[safe_levels]: luminaire"),
    ("safe_levels = 0\n", "key 'safe_levels': 0 is not allowed; expected a table"),
])
def test_bad_safe_levels_are_one_line_naming_the_key(tmp_path, extra, message):
    from rig.config.rigs import rig_from_toml
    from tests.campaign.loopback import rig_text

    text = rig_text("127.0.0.1:1", "/dev/null")
    text = text + extra if extra.startswith("[") else extra + text
    with pytest.raises(InputError) as error:
        rig_from_toml(text, "lab.toml")
    assert str(error.value) == f"lab.toml: {message}"
