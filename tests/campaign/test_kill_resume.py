"""Kill the runner (SIGKILL, SIGINT) at many points and resume: nothing lost, nothing twice.

Each run and resume is a real ``rig`` process on the virtual lab, killed from
outside once the store holds a given number of readings; on both backends (an SQLite
file, a real PostgreSQL server).
"""

import os
import signal
import subprocess
import sys
import time

import pytest

from rig.config.campaigns import load_campaign
from rig.config.rigs import load_rig
from rig.run import session
from rig.run.session import run_lock
from rig.store.readers import meter_frame
from rig.store.sqlite import lock_path
from rig.store.store import Store
from tests.campaign.runs import RELIABILITY, assert_same_results
from tests.stores import count

STEPS = 174


def stored_count(db) -> int:
    return count(db, "meter_readings")


def rig_process(*args, log):
    return subprocess.Popen([sys.executable, "-m", "rig.cli", *map(str, args)],
                            stdout=log, stderr=subprocess.STDOUT)


def wait_for(db, count: int, process, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while stored_count(db) < count:
        if process.poll() is not None:
            raise AssertionError(f"rig exited ({process.returncode}) before {count} readings")
        if time.monotonic() > deadline:
            raise AssertionError(f"no {count} readings within {timeout_s} s")
        time.sleep(0.002)


def completed_once(db) -> list[str]:
    """Run 1 of ``db`` is completed with each step's reading stored once; its log lines."""
    with Store(db) as store:
        record = store.run(1)
        meter = meter_frame(store, 1)
        log_lines = [message for _, message in store.run_log(1)]
    assert record.status == "completed"
    assert len(meter) == STEPS and not meter.duplicated(["step_index", "repeat"]).any()
    return log_lines


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    db = tmp_path_factory.mktemp("uninterrupted") / "lab.sqlite"
    assert session.start(db, load_campaign(RELIABILITY), load_rig("virtual"),
                         progress=None).status == "completed"
    return db


def test_sigkill_at_ten_points_then_resume_equals_an_uninterrupted_run(uninterrupted, db,
                                                                         backend, tmp_path):
    # 8 ... 152 of 174 steps; every other one on the server, whose part of the test (the
    # advisory lock dropped with the killed runner's connection, the commits) each kill
    # exercises alike, to keep the suite's time
    kills = 10 if backend == "sqlite" else 5
    kill_points = [8 + 16 * (10 // kills) * i for i in range(kills)]
    with open(tmp_path / "rig.log", "w") as log:
        process = rig_process("run", RELIABILITY, "--rig", "virtual", "--db", db, log=log)
        for point in kill_points:
            wait_for(db, point, process)
            process.send_signal(signal.SIGKILL)
            assert process.wait(timeout=10) == -signal.SIGKILL
            process = rig_process("resume", "--db", db, log=log)
        assert process.wait(timeout=120) == 0, (tmp_path / "rig.log").read_text()[-2000:]
    log_lines = completed_once(db)
    assert sum(line.startswith("resumed (was running") for line in log_lines) == kills
    assert_same_results(uninterrupted, db)


def test_ctrl_c_finishes_the_step_then_resume_completes(uninterrupted, db, tmp_path):
    with open(tmp_path / "rig.log", "w") as log:
        process = rig_process("run", RELIABILITY, "--rig", "virtual", "--db", db, log=log)
        wait_for(db, 60, process)
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=30) == 130
        with Store(db) as store:
            record = store.run(1)
            count = len(store.done_steps(1))
        assert record.status == "interrupted" and "stopped by the user" in record.stop_reason
        assert 60 <= count < STEPS
        # every step begun was finished: both streams hold the same steps
        with Store(db) as store:
            assert store.done_steps(1, "meter") == store.done_steps(1, "spectrometer")
        process = rig_process("resume", "--db", db, "1", log=log)
        assert process.wait(timeout=120) == 0
    assert_same_results(uninterrupted, db)


def interrupted_run(db) -> int:
    """A run of the reliability campaign on the virtual rig, stopped before any step."""
    campaign, rig = load_campaign(RELIABILITY), load_rig("virtual")
    with Store(db) as store:
        run_id = store.start_run(campaign_name=campaign.name, campaign_toml=campaign.toml_text,
                                 rig_toml=rig.toml_text, streams=campaign.instruments,
                                 virtual=True, plan_steps=campaign.step_count())
        store.finish_run(run_id, "interrupted", "stopped by the test")
    return run_id


def test_resume_refuses_while_another_runner_holds_the_run(db):
    # the test holds the run's lock itself, as a runner would: no race with a run that
    # could end before the second process has started
    run_id = interrupted_run(db)
    with run_lock(db, run_id):
        second = subprocess.run([sys.executable, "-m", "rig.cli", "resume", "--db", str(db)],
                                capture_output=True, text=True, timeout=120)
    assert second.returncode == 1
    assert "being measured by another process" in second.stderr
    with Store(db) as store:
        assert store.run(run_id).status == "interrupted" and not store.done_steps(run_id)


def test_the_lock_file_never_follows_a_planted_link(tmp_path):
    db = tmp_path / "lab.sqlite"
    run_id = interrupted_run(db)
    victim = tmp_path / "precious.txt"
    victim.write_text("measured data\n")
    lock_path(db, run_id).symlink_to(victim)
    done = subprocess.run([sys.executable, "-m", "rig.cli", "resume", "--db", str(db)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 1 and "must be a plain file (not a link)" in done.stderr
    assert victim.read_text() == "measured data\n"


# -- the server goes away mid-run (PostgreSQL) ------------------------------------------

def spooled(spool_dir) -> int:
    """Readings waiting in the runner's spool files."""
    files = list(spool_dir.glob("*.jsonl")) if spool_dir.exists() else []
    return sum(len(f.read_text().splitlines()) for f in files)


def wait_for_spool(spool_dir, process, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while spooled(spool_dir) == 0:
        if process.poll() is not None:
            raise AssertionError(f"rig exited ({process.returncode}) before it spooled")
        if time.monotonic() > deadline:
            raise AssertionError(f"nothing spooled within {timeout_s} s")
        time.sleep(0.01)


def rig_env(tmp_path, **extra) -> dict:
    return {**os.environ, "RIG_SPOOL_DIR": str(tmp_path / "spool"), **extra}


def test_the_server_restarted_mid_run_loses_and_duplicates_nothing(uninterrupted, pg_server,
                                                                   tmp_path):
    db = pg_server.new_database()
    with open(tmp_path / "rig.log", "w") as log:
        process = subprocess.Popen([sys.executable, "-m", "rig.cli", "run", RELIABILITY,
                                    "--rig", "virtual", "--db", db], stdout=log,
                                   stderr=subprocess.STDOUT, env=rig_env(tmp_path))
        wait_for(db, 50, process)
        pg_server.stop("fast")  # every connection ends at once
        try:
            wait_for_spool(tmp_path / "spool", process)  # the sweep waits at its step
            assert process.poll() is None
        finally:
            pg_server.start()
        assert process.wait(timeout=120) == 0, (tmp_path / "rig.log").read_text()[-2000:]
    log_lines = completed_once(db)
    assert count(db, "spectra") == STEPS
    assert any(line.startswith("store connection lost for") for line in log_lines)
    assert spooled(tmp_path / "spool") == 0  # delivered, and the spool file gone
    assert "the server answers again" in (tmp_path / "rig.log").read_text()
    assert_same_results(uninterrupted, db)


def test_past_the_retry_time_the_run_stops_and_resume_delivers_the_spool(uninterrupted,
                                                                         pg_server, tmp_path):
    db = pg_server.new_database()
    env = rig_env(tmp_path, RIG_STORE_RETRY_S="0.5")
    with open(tmp_path / "rig.log", "w") as log:
        process = subprocess.Popen([sys.executable, "-m", "rig.cli", "run", RELIABILITY,
                                    "--rig", "virtual", "--db", db], stdout=log,
                                   stderr=subprocess.STDOUT, env=env)
        wait_for(db, 30, process)
        pg_server.stop("fast")
        try:
            assert process.wait(timeout=60) == 1
            kept = spooled(tmp_path / "spool")
        finally:
            pg_server.start()
    output = (tmp_path / "rig.log").read_text()
    assert "gave up storing run 1's readings" in output and "spool" in output
    assert kept >= 1 and count(db, "meter_readings") < STEPS
    with open(tmp_path / "resume.log", "w") as log:
        resumed = subprocess.run([sys.executable, "-m", "rig.cli", "resume", "--db", db],
                                 stdout=log, stderr=subprocess.STDOUT, env=env, timeout=120)
    assert resumed.returncode == 0, (tmp_path / "resume.log").read_text()[-2000:]
    log_lines = completed_once(db)
    assert any(line.startswith(f"delivered {kept} reading(s) kept in the local spool")
               for line in log_lines)
    assert spooled(tmp_path / "spool") == 0
    assert_same_results(uninterrupted, db)
