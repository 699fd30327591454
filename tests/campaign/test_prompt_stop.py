"""SIGTERM or Ctrl-C during a wait stops a run at once (docs/reliability.md, "Prompt
stops"): the run is stored interrupted, the luminaire safe, and the resume warms up for
what was left of the warm-up. Stop latencies are measured in docs/benchmarks.md."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from drivers.errors import WaitInterrupted
from drivers.waits import pause
from rig.run import runner as runner_module
from rig.run import session
from rig.run.safe_state import SAFE_STATE_ENV
from rig.store.store import Store
from tests.campaign.loopback import loopback_campaign, loopback_rig
from tests.campaign.runs import ROOT

WARM = (1000, 1000, 1000, 1000)


def warmup_left(db, run_id=1) -> list[float]:
    with Store(db) as store:
        return [float(m.split()[2]) for _, m in store.run_log(run_id)
                if runner_module.WARMUP_LEFT.match(m)]


@pytest.mark.timeout(60)
def test_sigterm_in_a_30_s_warm_up_ends_the_run_stored_interrupted_and_safe(tmp_path):
    _, campaign_path = loopback_campaign(tmp_path, warmup_s=30.0)
    db = tmp_path / "s.sqlite"
    env = {**os.environ, "PYTHONPATH": str(ROOT), SAFE_STATE_ENV: str(tmp_path / "markers")}
    with loopback_rig(tmp_path) as (_, dimmer, rig_path):
        process = subprocess.Popen(
            [sys.executable, "-m", "rig.cli", "run", str(campaign_path), "--rig", str(rig_path),
             "--db", str(db)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env=env)
        deadline = time.monotonic() + 30
        while dimmer.levels != WARM:  # the warm-up has begun
            assert process.poll() is None and time.monotonic() < deadline, process.stderr.read()
            time.sleep(0.01)
        time.sleep(1.0)
        process.send_signal(signal.SIGTERM)
        # a safety bound only: the contract (1 s) is measured in docs/benchmarks.md
        out, err = process.communicate(timeout=5)
        assert process.returncode == 130, err
        assert dimmer.levels == (0, 0, 0, 0)
    assert out.startswith("run 1: interrupted; 0 steps measured (stopped by the user during "
                          "the warm-up)")
    assert f"continue with: rig resume --db {db} 1" in err
    with Store(db) as store:
        record = store.run(1)
    assert record.status == "interrupted"
    [left] = warmup_left(db)
    assert 0 < left < 30.0  # what was left of it: stored for the resume


def test_the_resume_warms_up_for_what_was_left_then_measures_every_step(tmp_path,
                                                                       monkeypatch):
    campaign, _ = loopback_campaign(tmp_path, warmup_s=30.0)
    db = tmp_path / "s.sqlite"
    monkeypatch.setenv(SAFE_STATE_ENV, str(tmp_path / "markers"))
    waits: list[float] = []
    original = runner_module.Runner._wait

    def stop_in_the_warm_up(self, seconds):
        waits.append(seconds)
        if len(waits) == 1:
            time.sleep(0.01)  # some of the warm-up gone
            self.request_stop()  # what SIGTERM's handler does, mid-wait
        return original(self, 0.0)

    monkeypatch.setattr(runner_module.Runner, "_wait", stop_in_the_warm_up)
    with loopback_rig(tmp_path) as (rig, dimmer, _):
        first = session.start(db, campaign, rig, progress=None)
        assert first.status == "interrupted" and first.measured == 0
        assert first.reason == "stopped by the user during the warm-up"
        assert dimmer.levels == (0, 0, 0, 0)
        [left] = warmup_left(db)
        assert waits == [30.0] and left < 30.0
        monkeypatch.setattr(runner_module.Runner, "_wait",
                            lambda self, seconds: waits.append(seconds))
        again = session.resume(db, progress=None)
        assert again.status == "completed" and again.measured == 16
        assert dimmer.levels == (0, 0, 0, 0)
    # the warm-up's rest (as stored, to the ms), then each step's settle (0 s)
    assert waits == [30.0, left] + [0.0] * 16
    with Store(db) as store:
        messages = [m for _, m in store.run_log(1)]
    assert f"warm-up at (1000, 1000, 1000, 1000) for {left:g} s (the rest of the 30 s " \
           "stopped earlier)" in messages


def test_a_driver_wait_ends_within_its_poll_once_a_stop_is_asked():
    asked = []
    with pytest.raises(WaitInterrupted, match="stopped during the meter's integration"):
        pause(30.0, lambda: bool(asked.append(1)) or len(asked) > 2, "the meter's integration")
    assert len(asked) == 3  # polled, not slept through
    pause(0.0, lambda: False, "nothing")  # no stop asked: the wait just ends


def test_a_measurement_in_progress_is_cut_only_after_the_grace(monkeypatch):
    from rig.run.runner import FINISH_GRACE_S, Runner

    now = [100.0]
    monkeypatch.setattr(runner_module.time, "monotonic", lambda: now[0])
    runner = Runner.__new__(Runner)  # only its stop state matters here
    runner._stop_requested, runner._stop_at = runner_module.StopRequest(), 0.0
    assert not runner._cut_measurement()  # no stop asked
    runner.request_stop()
    now[0] += FINISH_GRACE_S / 2
    assert not runner._cut_measurement()  # the step may still finish whole
    runner.request_stop()  # a second request does not restart the grace
    now[0] += FINISH_GRACE_S / 2
    assert runner._cut_measurement()
