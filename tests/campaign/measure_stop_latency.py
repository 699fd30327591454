"""Stop latency of `rig run` on the loopback emulators (docs/benchmarks.md): SIGTERM and
SIGINT during the warm-up, a settle and the meter's integration wait; seconds from the
signal to the run stored `interrupted` (its log line's time), and to the process's exit
(the safe state, the store's last writes and the interpreter's exit included).

Run from the repository root: ``python -m tests.campaign.measure_stop_latency``.
"""

import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

from rig.store.store import Store
from tests.campaign.loopback import campaign_text, loopback_rig

CASES = {
    "warm-up (warmup_s 30)": (dict(warmup_s=30.0), "", lambda d: d.levels == (1000,) * 4),
    "settle (settle_s 30)": (dict(settle_s=30.0), "", lambda d: d.levels != (0, 0, 0, 0)),
    "meter integration (integration_s 30)": (dict(), "integration_s",
                                             lambda d: d.levels != (0, 0, 0, 0)),
}


def once(case, sig):
    options, integration, ready = CASES[case]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        camp = tmp / "c.toml"
        camp.write_text(campaign_text(**options))
        with loopback_rig(tmp) as (_, dimmer, rig_path):
            if integration:
                rig_path.write_text(rig_path.read_text().replace("integration_s = 0.0",
                                                                 "integration_s = 30.0"))
            env = {**os.environ, "PYTHONPATH": os.getcwd(),
                   "RIG_SAFE_STATE_DIR": str(tmp / "m")}
            p = subprocess.Popen([sys.executable, "-m", "rig.cli", "run", str(camp), "--rig",
                                  str(rig_path), "--db", str(tmp / "s.sqlite")],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                                 text=True)
            while not ready(dimmer):
                assert p.poll() is None, p.stderr.read()
                time.sleep(0.005)
            time.sleep(1.0)
            t0, wall = time.monotonic(), datetime.now(UTC)
            p.send_signal(sig)
            out, err = p.communicate(timeout=30)
            dt = time.monotonic() - t0
            assert dimmer.levels == (0, 0, 0, 0), dimmer.levels
            with Store(tmp / "s.sqlite") as store:
                [stopped] = [datetime.fromisoformat(at) for at, m in store.run_log(1)
                             if m.startswith("interrupted")]
            return dt, (stopped - wall).total_seconds(), out.strip().splitlines()[0]


def main() -> None:
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    for case in CASES:
        for sig in (signal.SIGTERM, signal.SIGINT):
            results = [once(case, sig) for _ in range(3)]
            exits = [r[0] for r in results]
            stops = [r[1] for r in results]
            print(f"{case:38s} {sig.name:7s} stored stopped: median "
                  f"{statistics.median(stops):.3f} s max {max(stops):.3f} s; exited: median "
                  f"{statistics.median(exits):.3f} s max {max(exits):.3f} s  ({results[0][2]})",
                  flush=True)


if __name__ == "__main__":
    main()
