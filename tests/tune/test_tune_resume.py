"""A tune killed (SIGKILL) mid-way resumes with ``rig resume`` and stores exactly what an
uninterrupted tune stores: each step and each reading once, the same levels and values."""

import shutil
import signal
import subprocess
import sys
import time

import pytest

from rig.config.rigs import load_rig
from rig.store.store import Store
from rig.tune import session
from rig.tune.loop import stored_steps
from rig.tune.request import TuneRequest
from tests.stores import count

TARGET = "E=40,cct=3200"
NEVER = ("--max-steps", "4", "--warmup-s", "1800", "--settle-s", "0")
"""A target the model reaches but the warm luminaire does not (its red channel at full,
ΔE*ab about 3), which the meter resolves at 40 lx: four steps of 16 or more readings each
(more where the standard error exceeds a third of the tolerance), all of them run."""


def safe_state_log(db, run_id=2) -> list[str]:
    with Store(db) as store:
        return [m for _, m in store.run_log(run_id) if m.startswith("safe state")]


PENDING = "safe state pending: driving the luminaires (safe levels luminaire 0 0 0 0)"
CONFIRMED = "safe state confirmed: luminaire 0 0 0 0 read back"


def steps_of(db, run_id=2):
    with Store(db) as store:
        tune, meter = stored_steps(store, run_id)
        record = store.run(run_id)
    return tune, {k: [tuple(r.values()) for r in v] for k, v in meter.items()}, record


@pytest.fixture(scope="module")
def whole(char_store, tmp_path_factory):
    """The same tune, uninterrupted."""
    db = tmp_path_factory.mktemp("whole") / "whole.sqlite"
    shutil.copy(char_store, db)
    request = TuneRequest(TARGET, 1, max_steps=4, warmup_s=1800.0, settle_s=0.0)
    outcome = session.start(db, request, load_rig("virtual"), progress=None)
    assert outcome.status == "completed" and not outcome.converged and len(outcome.steps) == 4
    assert "not converged in 4 steps" in outcome.reason
    assert safe_state_log(db) == [PENDING, CONFIRMED]
    return db


@pytest.mark.parametrize("kill_at", [20, 48])
def test_a_killed_tune_resumes_to_what_an_uninterrupted_one_stores(char_store, whole, tmp_path,
                                                                   kill_at):
    killed = tmp_path / "killed.sqlite"
    shutil.copy(char_store, killed)
    with open(tmp_path / "rig.log", "w") as log:
        process = subprocess.Popen(
            [sys.executable, "-m", "rig.cli", "tune", "--db", str(killed), "--characterization",
             "1", "--target", TARGET, *NEVER], stdout=log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 60
        while count(killed, "meter_readings") < kill_at:
            assert process.poll() is None and time.monotonic() < deadline
            time.sleep(0.002)
        process.send_signal(signal.SIGKILL)
        assert process.wait(timeout=10) == -signal.SIGKILL
    tune, _, record = steps_of(killed)
    assert record.status == "running" and len(tune) < 4  # died mid-way
    done = subprocess.run([sys.executable, "-m", "rig.cli", "resume", "--db", str(killed)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 1 and "not converged in 4 steps" in done.stdout, done.stderr
    assert steps_of(killed)[:2] == steps_of(whole)[:2]
    assert steps_of(killed)[2].status == "completed"


def test_a_device_failure_stops_the_tune_and_resume_finishes_it(char_store, whole, tmp_path):
    db = tmp_path / "failed.sqlite"
    shutil.copy(char_store, db)
    request = TuneRequest(TARGET, 1, max_steps=4, warmup_s=1800.0, settle_s=0.0)
    step0 = len(steps_of(whole)[1][0])
    # the meter asks for a power cycle at its 4th reading of step 1
    outcome = session.start(db, request, load_rig("virtual"),
                            faults={"meter": f"error=1@xyz#{step0 + 4}"}, progress=None)
    assert outcome.status == "failed" and outcome.reason.startswith("step 1: meter: measure")
    with Store(db) as store:
        failures = store.rows("SELECT step_index, device FROM failures")[1]
    assert failures == [(1, "meter")]
    resumed = session.resume(db, outcome.run_id, progress=None)
    assert resumed.status == "completed" and len(resumed.steps) == 4
    assert safe_state_log(db) == [PENDING, CONFIRMED] * 2  # the failure's ending, the resume's
    assert steps_of(db)[:2] == steps_of(whole)[:2]


def test_a_tune_resumed_on_another_meter_is_refused_unless_accepted(char_store, tmp_path):
    import json
    import sqlite3

    from rig.run.identities import DeviceChangeError
    from rig.store.device_changes import device_changes

    db = tmp_path / "changed.sqlite"
    shutil.copy(char_store, db)
    request = TuneRequest(TARGET, 1, tolerance_de=0.001, max_steps=2, warmup_s=0.0,
                          settle_s=0.0)
    outcome = session.start(db, request, load_rig("virtual"), faults={"meter": "error=1@xyz#20"},
                            progress=None)
    assert outcome.status == "failed"
    with Store(db) as store:
        opened = store.run(2).device_identities
    began = {**opened, "meter": "Konica Minolta CL-200A"}  # a real meter's declared identity
    with sqlite3.connect(db) as connection:
        connection.execute("UPDATE runs SET device_identities = ? WHERE run_id = 2",
                           (json.dumps(began),))
    with pytest.raises(DeviceChangeError, match="run 2 began on rig 'virtual': dimmer .*, "
                                                "meter Konica Minolta CL-200A; opened now"):
        session.resume(db, 2, progress=None)
    assert steps_of(db)[2].status == "failed"
    resumed = session.resume(db, 2, progress=None, accept_device_change=True)
    assert resumed.status == "completed"
    with Store(db) as store:
        [(_, changed)] = device_changes(store.run_log(2))
    assert changed == {"meter": ["Konica Minolta CL-200A", opened["meter"]]}


def test_ctrl_c_stops_within_the_step_and_the_resume_completes_it(char_store, whole, rig,
                                                                  tmp_path):
    """Ctrl-C lands between two readings (within a second, not at the step's end): the
    readings taken are kept, and the resume takes the rest, so the tune stores exactly what
    the uninterrupted one did."""
    db = tmp_path / "stopped.sqlite"
    shutil.copy(char_store, db)
    process = subprocess.Popen(
        [sys.executable, "-m", "rig.cli", "tune", "--db", str(db), "--characterization", "1",
         "--target", TARGET, *NEVER], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    whole_tune, whole_meter, _ = steps_of(whole)
    step0 = len(whole_meter[0])
    while count(db, "meter_readings") < step0 + 4:  # in step 1
        assert process.poll() is None and time.monotonic() < deadline
        time.sleep(0.002)
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    assert "stopped by the user during step 1" in out + err
    assert f"continue with: rig resume --db {db} 2" in err
    tune, meter, record = steps_of(db)
    assert record.status == "interrupted" and tune == whole_tune[:1]
    assert len(meter[0]) == step0 and 4 <= len(meter[1]) < len(whole_meter[1])
    assert safe_state_log(db) == [PENDING, CONFIRMED]
    status, _, err = rig("resume", "--db", db, 2)
    assert status == 1, err  # not converged in 4 steps, as the uninterrupted tune
    tune, meter, record = steps_of(db)
    assert record.status == "completed" and tune == whole_tune
    assert [len(meter[k]) for k in sorted(meter)] == [len(whole_meter[k])
                                                      for k in sorted(whole_meter)]


def test_a_tune_syncs_to_and_runs_on_a_postgresql_store(char_store, whole, pg_url, rig):
    # the uninterrupted tune of the SQLite store synced (run 2 there), then one on the server
    assert rig("sync", "--from", whole, "--to", pg_url)[0] == 0
    with Store(whole) as local:
        expected = stored_steps(local, 2)
    with Store(pg_url) as store:
        assert store.run(2).run_kind == "tune" and stored_steps(store, 2) == expected
    code, out, err = rig("tune", "--db", pg_url, "--characterization", 1, "--target",
                         "E=25,cct=3200", "--json")
    assert code == 0, err
    with Store(pg_url) as store:
        record = store.run(3)
        tune, _ = stored_steps(store, 3)
    assert record.run_kind == "tune" and record.status == "completed" and tune
