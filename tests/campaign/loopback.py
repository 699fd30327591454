"""A real-port rig for tests: the Modbus dimmer emulator over loopback TCP and the CL-200A
emulator on a pty, both in this process, so a test reads the dimmer's registers itself."""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

from drivers.cl200a_emulator import CL200AEmulator
from drivers.dimmer_emulator import DimmerEmulator
from rig.config.campaigns import campaign_from_toml
from rig.config.rigs import rig_from_toml

XYZ_500LX = (478.0, 500.0, 380.0)


def rig_text(dimmer_port: str, meter_port: str, name: str = "loopback", extra: str = "") -> str:
    return f"""name = "{name}"
[dimmer]
driver = "modbus-tcp"
port = "{dimmer_port}"
device_id = 1
max_level = 1000
timeout_s = 0.3
[meter]
driver = "cl200a"
port = "{meter_port}"
timeout_s = 0.3
pc_mode_gap_s = 0.0
hold_settle_s = 0.0
integration_s = 0.0
{extra}"""


def campaign_text(warmup_s: float = 0.0, settle_s: float = 0.0, extra: str = "") -> str:
    warm = "\nwarmup_levels = [1000, 1000, 1000, 1000]" if warmup_s > 0 else ""
    return f"""name = "loopback"
instruments = ["meter"]
settle_s = {settle_s}
warmup_s = {warmup_s}{warm}
on_device_error = "stop"
{extra}
[patterns.grid]
levels = [100, 1000]
"""


@contextmanager
def loopback_rig(tmp_path: Path, name: str = "loopback", extra: str = "", meter_faults=None,
                 dimmer_faults=None):
    """(rig config, dimmer emulator, rig file) for the block, the emulators serving."""
    meter = CL200AEmulator(lambda: XYZ_500LX, CL200AEmulator.parse_faults(meter_faults),
                           fast=True)
    with DimmerEmulator(faults=DimmerEmulator.parse_faults(dimmer_faults)) as dimmer, \
            meter.serve(preload_colour=False) as server:
        text = rig_text(dimmer.serve_tcp(), server.port, name, extra)
        path = tmp_path / f"{name}.toml"
        path.write_text(text)
        yield rig_from_toml(text, path), dimmer, path


def loopback_campaign(tmp_path: Path, **options):
    text = campaign_text(**options)
    path = tmp_path / "campaign.toml"
    path.write_text(text)
    return campaign_from_toml(text, path), path
