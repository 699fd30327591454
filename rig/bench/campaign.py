"""``rig bench campaign``: the runner's throughput on the virtual lab, per store backend.

Runs a campaign (default the 10^4-pattern RGBY grid) on the built-in
virtual rig, with the virtual lab's waits costing no real time (no settle
delay). Reports the wall time of the run (from the first step to the last
commit), the time spent inside device calls (the drivers talking to the
emulators over ptys and a loopback socket, including the emulators' work),
and the rest: the runner's own overhead per step, which includes committing
each reading (SQLite with fsync; PostgreSQL with ``synchronous_commit = on``).

Without ``--db`` the run goes into a fresh temporary SQLite store. With
``--db postgresql://...`` it runs first into a temporary SQLite store, then
into that PostgreSQL database (a scratch one: the runs stay there), and then
``runners`` runners at once, each its own process and virtual lab, each on its
own run in the same database.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rig.config.campaigns import load_campaign
from rig.config.rigs import load_rig
from rig.run import session
from rig.store.store import is_server_target

DEFAULT_CAMPAIGN = "rgby-grid"
"""The built-in 10^4-pattern grid."""


def run_once(db, campaign_path=DEFAULT_CAMPAIGN, rig_name: str = "virtual") -> dict:
    """One run of the campaign into the store ``db``, timed."""
    campaign = load_campaign(campaign_path)
    start = time.perf_counter()
    outcome = session.start(db, campaign, load_rig(rig_name), progress=None)
    total_s = time.perf_counter() - start
    steps = max(outcome.measured, 1)
    return {
        "campaign": campaign.name,
        "rig": rig_name,
        "run_id": outcome.run_id,
        "steps": outcome.measured,
        "status": outcome.status,
        "total_s": total_s,
        "run_s": outcome.wall_s,
        "device_s": outcome.device_s,
        "runner_overhead_ms_per_step": 1e3 * (outcome.wall_s - outcome.device_s) / steps,
        "steps_per_s": outcome.measured / outcome.wall_s if outcome.wall_s else 0.0,
    }


_WORKER = ("import json, sys\nfrom rig.bench.campaign import run_once\n"
           "print(json.dumps(run_once(sys.argv[1], sys.argv[2], sys.argv[3])))\n")


def run_concurrently(db: str, runners: int, campaign_path=DEFAULT_CAMPAIGN,
                     rig_name: str = "virtual") -> dict:
    """``runners`` processes, each one run into ``db`` at the same time."""
    start = time.perf_counter()
    processes = [subprocess.Popen([sys.executable, "-c", _WORKER, db, str(campaign_path),
                                   rig_name], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True) for _ in range(runners)]
    results = []
    for process in processes:
        out, err = process.communicate()
        if process.returncode != 0:
            from rig.errors import RigError

            last = (err.strip().splitlines() or ["(no output)"])[-1]
            raise RigError(f"a concurrent runner failed (exit {process.returncode}): {last}")
        results.append(json.loads(out))
    return {"runners": results, "wall_s": time.perf_counter() - start,
            "steps": sum(r["steps"] for r in results)}


def run_benchmark(campaign_path=DEFAULT_CAMPAIGN, rig_name: str = "virtual",
                  store_dir: str | None = None, db=None, runners: int = 3) -> dict:
    """The campaign into a temporary SQLite store, or into ``db``; with a PostgreSQL
    ``db``: SQLite, then PostgreSQL, then ``runners`` runners at once into PostgreSQL."""
    if db is not None and not is_server_target(db):
        return run_once(db, campaign_path, rig_name)
    with tempfile.TemporaryDirectory(dir=store_dir) as tmp:
        result = run_once(Path(tmp) / "bench.sqlite", campaign_path, rig_name)
    if db is None:
        return result
    result = {"sqlite": result, "postgresql": run_once(db, campaign_path, rig_name)}
    result["postgresql_over_sqlite"] = result["postgresql"]["run_s"] / result["sqlite"]["run_s"]
    if runners > 1:
        result["concurrent"] = run_concurrently(db, runners, campaign_path, rig_name)
    return result


def _format_one(result: dict, label: str = "") -> list[str]:
    return [
        f"campaign {result['campaign']} on rig {result['rig']}{label}: {result['steps']} "
        f"steps, {result['status']}",
        f"  whole command (lab start, devices, run):  {result['total_s']:8.2f} s",
        f"  run, first step to last commit:           {result['run_s']:8.2f} s "
        f"({result['steps_per_s']:.0f} steps/s)",
        f"  of which in device calls:                 {result['device_s']:8.2f} s",
        f"  runner's own overhead per step:           "
        f"{result['runner_overhead_ms_per_step']:8.3f} ms",
    ]


def format_result(result: dict) -> str:
    if "sqlite" not in result:
        return "\n".join(_format_one(result))
    lines = [*_format_one(result["sqlite"], ", into SQLite"),
             *_format_one(result["postgresql"], ", into PostgreSQL"),
             f"PostgreSQL / SQLite run time: {result['postgresql_over_sqlite']:.2f}"]
    concurrent = result.get("concurrent")
    if concurrent:
        lines.append(f"{len(concurrent['runners'])} runners at once into PostgreSQL: "
                     f"{concurrent['steps']} steps in {concurrent['wall_s']:.2f} s")
        for i, runner in enumerate(concurrent["runners"], 1):
            lines.append(f"  runner {i} (run {runner['run_id']}): {runner['steps']} steps "
                         f"{runner['status']}, run {runner['run_s']:.2f} s, device calls "
                         f"{runner['device_s']:.2f} s, overhead "
                         f"{runner['runner_overhead_ms_per_step']:.3f} ms/step")
    return "\n".join(lines)
