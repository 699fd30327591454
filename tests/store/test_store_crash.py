"""A writer killed with SIGKILL mid-run leaves a sound store holding what it committed, on
both backends."""

import os
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rig.campaign.plan import Step
from rig.store.store import Store, is_server_target
from tests.store.events import spectrum_data

WAVELENGTHS = 401
ROOT = Path(__file__).resolve().parents[2]

# The child records spectra as fast as it can and prints each index once
# record_event has returned, i.e. once that row is committed.
WRITER = f"""
import sys
import numpy as np
from rig.campaign.plan import Step
from rig.store.store import Store
from tests.store.events import spectrum_data

store = Store(sys.argv[1])
run_id = int(sys.argv[2])
i = 0
while True:
    values = np.sin(np.arange({WAVELENGTHS}) * (i + 1) / 7.0)
    store.record_event(run_id, "spectrometer", Step(i, "pattern", (i % 1001, 0, 0, 0), 0),
                       spectrum_data(values, raw_header="row %d" % i))
    print(i, flush=True)
    i += 1
"""


def expected_values(n: int) -> np.ndarray:
    return np.sin(np.arange(WAVELENGTHS)[np.newaxis, :] * (np.arange(n)[:, np.newaxis] + 1) / 7.0)


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs POSIX SIGKILL")
@pytest.mark.parametrize("kill_after", [5, 60])
def test_sigkill_mid_run_loses_at_most_the_row_in_flight(db, kill_after):
    path = db
    with Store(path) as store:
        run_id = store.start_run(campaign_name="crash", campaign_toml="", rig_toml="",
                                 streams=("spectrometer",), virtual=True)
    with subprocess.Popen([sys.executable, "-c", WRITER, str(path), str(run_id)],
                          stdout=subprocess.PIPE, text=True, cwd=ROOT) as child:
        printed = -1
        while printed < kill_after:
            line = child.stdout.readline()
            assert line, f"writer ended early with status {child.poll()}"
            printed = int(line)
        os.kill(child.pid, signal.SIGKILL)  # the child is writing the next rows meanwhile
        printed = max([printed, *map(int, child.stdout.read().split())])
        assert child.wait() == -signal.SIGKILL

    if not is_server_target(path):
        with sqlite3.connect(path) as connection:
            assert connection.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
    with Store(path) as store:
        stored = sorted(i for i, _ in store.done_steps(run_id))
        # every row it said it committed, in order, plus at most the one committed
        # between its last print and the kill
        assert stored == list(range(len(stored)))
        assert printed + 1 <= len(stored) <= printed + 2
        levels, _, values = store.spectra_array(run_id)
        assert values.tobytes() == expected_values(len(stored)).tobytes()
        assert store.run(run_id).status == "running"  # what a died process leaves
        # the store goes on: the run can be resumed where it stopped
        store.finish_run(run_id, "interrupted", "writer killed")
        store.resume_run(run_id)
        assert store.record_event(run_id, "spectrometer",
                                  Step(len(stored), "pattern", (0, 0, 0, 0), 0),
                                  spectrum_data(np.zeros(WAVELENGTHS)))
