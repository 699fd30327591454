"""``rig bench startup``: how long a command takes to answer, in a fresh process.

Each command line (default: the lab PC's commands with ``--help``) runs ``repeats`` times
as ``python -m rig.cli ...`` in a new interpreter, from a folder outside any checkout, the
way a user's shell starts it; the wall time of each process is taken from outside, and one
more run with ``-X importtime`` names the heavy packages it loaded (none is the aim:
docs/architecture.md). ``tree`` times the package found in another checkout (a
before/after comparison on the same machine, back to back).
"""

from __future__ import annotations

import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

LAB_COMMANDS = ("run", "resume", "meter", "spectro", "dimmer", "emulate")
"""The commands a lab PC runs: they start without the heavy packages."""
HEAVY = ("colour", "pandas", "matplotlib", "scipy")
_TRACE = re.compile(r"^import time:\s+\d+ \|\s+\d+ \| *(\S+)$", re.M)


def loaded_modules(importtime_trace: str) -> set[str]:
    """The modules an ``-X importtime`` trace (a process's stderr) shows imported."""
    return set(_TRACE.findall(importtime_trace))


def heavy_packages(modules: set[str]) -> list[str]:
    return sorted({m.split(".")[0] for m in modules} & set(HEAVY))


def time_command(argv: list[str], repeats: int, tree: Path | None = None) -> dict:
    """Wall times (s) of ``rig argv`` in ``repeats`` fresh processes, and what it loaded."""
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = str(tree)
    with tempfile.TemporaryDirectory(prefix="rig-bench-startup-") as where:
        command = [sys.executable, "-m", "rig.cli", *argv]
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            subprocess.run(command, cwd=where, env=env, capture_output=True, check=True)
            times.append(time.perf_counter() - start)
        traced = subprocess.run([sys.executable, "-X", "importtime", *command[1:]], cwd=where,
                                env=env, capture_output=True, text=True, check=True)
    return {"command": "rig " + " ".join(argv), "min_s": min(times),
            "median_s": statistics.median(times), "repeats": repeats,
            "heavy": heavy_packages(loaded_modules(traced.stderr))}


def run_benchmark(commands: list[list[str]] | None = None, repeats: int = 7,
                  tree: Path | None = None) -> dict:
    commands = commands or [[name, "--help"] for name in LAB_COMMANDS]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    rows = [time_command(argv, repeats, tree) for argv in commands]
    return {"rows": rows, "tree": str(tree) if tree else "this package",
            "load_average_1min": load}


def format_result(result: dict) -> str:
    lines = [f"{result['tree']}; load average {result['load_average_1min']:.2f} at the start",
             f"{'command':<24} {'min s':>7} {'median s':>9}  heavy packages loaded"]
    for row in result["rows"]:
        lines.append(f"{row['command']:<24} {row['min_s']:>7.2f} {row['median_s']:>9.2f}  "
                     f"{', '.join(row['heavy']) or 'none'}")
    return "\n".join(lines)
