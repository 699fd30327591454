"""Each command of the lab PC imports what it runs: ``rig run``, ``rig resume``, ``rig meter``,
``rig spectro``, ``rig dimmer`` and ``rig emulate``, run as a user runs them (``python -m
rig.cli`` in a fresh process, answering ``--help`` and doing real work against replayed
traffic or emulators served by this test), load none of colour-science, pandas, matplotlib
or scipy. What each process loaded is read from its own ``-X importtime`` trace."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from drivers.cl200a_emulator import IDENTITY as METER_EMULATED
from drivers.cl200a_emulator import CL200AEmulator
from drivers.dimmer_emulator import DimmerEmulator
from drivers.specbos_emulator import SpecbosEmulator
from rig.bench.startup import HEAVY, LAB_COMMANDS, loaded_modules
from sim.colour.sources import planck_spectrum

ROOT = Path(__file__).resolve().parents[2]
AVOIDED_ON_A_REAL_RIG = ("rig.report", "rig.store.readers", "rig.run.virtual_lab")
"""Nor, on a rig of real (here replayed) devices, the report, the pandas readers or the
virtual lab's simulated physics."""


def rig(*argv: str, cwd: Path = ROOT, timeout: float = 60) -> tuple[subprocess.CompletedProcess,
                                                                     set[str]]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-X", "importtime", "-m", "rig.cli", *argv],
                          capture_output=True, text=True, cwd=cwd, env=env, timeout=timeout)
    return done, loaded_modules(done.stderr)


def heavy(modules: set[str], also: tuple[str, ...] = ()) -> list[str]:
    return sorted(m for m in modules
                  if m.split(".")[0] in HEAVY or any(m == a or m.startswith(a + ".")
                                                     for a in also))


def test_the_trace_reader_sees_a_heavy_import():
    # the same reader on a process that does load pandas: the check below can fail
    done = subprocess.run([sys.executable, "-X", "importtime", "-c", "import pandas"],
                          capture_output=True, text=True, timeout=60)
    assert "pandas" in heavy(loaded_modules(done.stderr))


@pytest.mark.parametrize("command", LAB_COMMANDS)
def test_the_help_of_each_lab_command_loads_nothing_heavy(command):
    done, modules = rig(command, "--help")
    assert done.returncode == 0 and f"usage: rig {command}" in done.stdout, done.stderr[-500:]
    assert "rig.commands" in modules  # the trace is read (the reader is not blind)
    assert not heavy(modules), heavy(modules)


def test_a_run_and_a_resume_on_replayed_devices_load_nothing_heavy(tmp_path):
    db = tmp_path / "lab.sqlite"
    done, modules = rig("run", "fixtures/campaigns/replay.toml", "--rig",
                        "fixtures/cassettes/campaign/rig.toml", "--db", str(db))
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.startswith("run 1: completed; 19 steps measured")
    assert "drivers.specbos" in modules and "rig.run.runner" in modules
    assert not heavy(modules, AVOIDED_ON_A_REAL_RIG), heavy(modules, AVOIDED_ON_A_REAL_RIG)
    done, modules = rig("resume", "--db", str(db))
    assert done.returncode == 1
    assert "every run is completed; nothing to resume" in done.stderr
    assert "rig.store.store" in modules and not heavy(modules), heavy(modules)


def test_the_instrument_commands_read_emulators_loading_nothing_heavy():
    with CL200AEmulator(lambda: (95.0, 100.0, 108.0), fast=True).serve() as meter:
        done, modules = rig("meter", "read", "--port", meter.port, "--identity",
                            METER_EMULATED)
    assert done.returncode == 0 and done.stdout.startswith("Ev 100 lx"), done.stderr[-500:]
    assert not heavy(modules), heavy(modules)
    with SpecbosEmulator(planck_spectrum, fast=True).serve() as spectro:
        done, modules = rig("spectro", "read", "--port", spectro.port, "--step", "5",
                            "--integration-ms", "5")
    assert done.returncode == 0 and "81 values 380-780 nm" in done.stdout, done.stderr[-500:]
    assert not heavy(modules), heavy(modules)
    with DimmerEmulator() as dimmer:
        address = dimmer.serve_tcp()
        done, modules = rig("dimmer", "set", "--tcp", address, "100", "200", "300", "400")
    assert done.returncode == 0, done.stderr[-500:]
    assert done.stdout.startswith("R 100  G 200  B 300  Y 400  (of 1000)")
    assert not heavy(modules), heavy(modules)


@pytest.mark.parametrize("device", ["meter", "spectro", "dimmer"])
def test_each_emulator_serves_loading_nothing_heavy(device):
    done, modules = rig("emulate", device, "--duration", "0.2")
    assert done.returncode == 0, done.stderr[-500:]
    assert "EMULATED" in done.stderr and done.stdout.strip()  # the port it served
    assert f"drivers.{'cl200a' if device == 'meter' else device}_emulator".replace(
        "spectro_", "specbos_") in modules
    assert not heavy(modules), heavy(modules)


def test_the_render_package_imports_its_parts_at_first_use():
    probe = ("import sys\nfrom sim.render import meshing\n"
             "print(sorted(m for m in ('sim.render.light_transport', 'sim.render.solved', "
             "'embreex') if m in sys.modules))\nimport sim.render\nsim.render.solve_transport\n"
             "print('sim.render.light_transport' in sys.modules, "
             "'solve_transport' in dir(sim.render))\n")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=60)
    assert done.stdout.splitlines() == ["[]", "True True"], done.stderr[-2000:]
