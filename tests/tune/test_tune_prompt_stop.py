"""SIGTERM during a tune's warm-up stops it at once (docs/tune.md, "Stops"): the wait is cut,
the tune is stored interrupted with no step, and the luminaire is left at its safe levels."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from rig.run.safe_state import SAFE_STATE_ENV
from rig.store.store import Store
from tests.campaign.loopback import loopback_rig
from tests.campaign.runs import ROOT


@pytest.mark.timeout(90)
def test_sigterm_in_a_tunes_30_s_warm_up_ends_it_interrupted_and_safe(char_store, tmp_path):
    db = tmp_path / "t.sqlite"
    shutil.copy(char_store, db)
    env = {**os.environ, "PYTHONPATH": str(ROOT), SAFE_STATE_ENV: str(tmp_path / "markers")}
    with loopback_rig(tmp_path) as (_, dimmer, rig_path):
        process = subprocess.Popen(
            [sys.executable, "-m", "rig.cli", "tune", "--db", str(db), "--rig", str(rig_path),
             "--characterization", "1", "--target", "E=25,cct=3200", "--warmup-s", "30"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        deadline = time.monotonic() + 60
        while dimmer.levels == (0, 0, 0, 0):  # the first step's levels are set: warming up
            assert process.poll() is None and time.monotonic() < deadline, \
                process.communicate()[1]
            time.sleep(0.01)
        time.sleep(1.0)
        process.send_signal(signal.SIGTERM)
        # a safety bound only, far inside the 30 s warm-up a plain sleep would have waited
        out, err = process.communicate(timeout=10)
        assert dimmer.levels == (0, 0, 0, 0), err
    assert process.returncode == 130, err
    assert "stopped by the user during step 0" in out + err
    with Store(db) as store:
        record = store.run(2)
        assert record.status == "interrupted"
        log = [m for _, m in store.run_log(2) if m.startswith("safe state")]
    assert log[-1].startswith("safe state confirmed")
