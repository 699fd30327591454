"""The shipped example rigs of a real lab load (validated, never opened), and the
spectroradiometer's distance is the rig's (docs/first-hardware.md)."""

from __future__ import annotations

import logging
from pathlib import Path
from types import SimpleNamespace

import pytest

from rig.analysis.rendering import characterisation_distance
from rig.config.campaigns import check_campaign_rig, load_campaign
from rig.config.rigs import builtin_rigs, load_rig, rig_from_toml
from rig.errors import InputError

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "rig" / "builtin" / "rigs" / "examples"
GUIDE = (ROOT / "docs" / "first-hardware.md").read_text(encoding="utf-8")
EXPECTED = {  # name: (dimmer driver, instruments, spectrometer_distance_m)
    "lab-rtu": ("modbus-rtu", ("meter", "spectrometer"), 2.0),
    "lab-tcp": ("modbus-tcp", ("meter", "spectrometer"), 2.0),
    "meter-only": ("modbus-rtu", ("meter",), None),
    "specbos-only": ("modbus-rtu", ("spectrometer",), 2.0),
}


def test_every_example_rig_loads_with_stable_port_names_and_the_guide_names_it():
    found = sorted(p.stem for p in EXAMPLES.glob("*.toml"))
    assert found == sorted(EXPECTED)
    for name, (driver, instruments, distance_m) in EXPECTED.items():
        rig = load_rig(EXAMPLES / f"{name}.toml")
        assert (rig.name, rig.dimmer.driver, rig.instruments(), rig.spectrometer_distance_m) \
            == (name, driver, instruments, distance_m)
        assert not rig.virtual
        serial_ports = [m.port for m in rig.meters]
        serial_ports += [rig.spectrometer.port] if rig.spectrometer else []
        serial_ports += [rig.dimmer.port] if driver == "modbus-rtu" else []
        assert serial_ports and all(p.startswith("/dev/serial/by-id/") for p in serial_ports)
        assert f"rig/builtin/rigs/examples/{name}.toml" in GUIDE
    assert "examples" not in builtin_rigs()  # examples are copied and edited, not run as is


RIG = """
name = "lab"
{distance}
[dimmer]
driver = "modbus-tcp"
port = "192.168.0.20:502"
{spectrometer}
"""
SPECBOS = '[spectrometer]\ndriver = "specbos"\nport = "/dev/serial/by-id/usb-JETI-if00"'


def rig_text(distance: str = "spectrometer_distance_m = 2.0", spectrometer: str = SPECBOS):
    return RIG.format(distance=distance, spectrometer=spectrometer)


def test_the_rig_states_the_spectroradiometer_distance_only_with_one():
    assert rig_from_toml(rig_text(), "lab.toml").spectrometer_distance_m == 2.0
    assert rig_from_toml(rig_text(""), "lab.toml").spectrometer_distance_m is None
    with pytest.raises(InputError, match="lab.toml: key 'spectrometer_distance_m': only with "
                                         "a \\[spectrometer\\] table"):
        rig_from_toml(rig_text(spectrometer=""), "lab.toml")
    with pytest.raises(InputError, match="lab.toml: key 'spectrometer_distance_m'"):
        rig_from_toml(rig_text("spectrometer_distance_m = 0"), "lab.toml")


def test_the_rig_distance_wins_over_the_campaigns_with_a_warning(caplog):
    characterize = load_campaign("characterize")  # states the virtual lab's 5 m
    assert characterize.spectrometer_distance_m == 5.0
    rig = rig_from_toml(rig_text(), "lab.toml")
    with caplog.at_level(logging.WARNING, logger="rig.config.campaigns"):
        bound = check_campaign_rig(characterize, rig)
    assert bound.spectrometer_distance_m == 2.0
    assert ("campaigns/characterize.toml: key 'spectrometer_distance_m' = 5 m differs from "
            "rig lab.toml, key 'spectrometer_distance_m' = 2 m: the rig's geometry wins, the "
            "run is at 2 m") in caplog.text
    caplog.clear()
    agreeing = rig_from_toml(rig_text("spectrometer_distance_m = 5.0"), "lab.toml")
    assert check_campaign_rig(characterize, agreeing).spectrometer_distance_m == 5.0
    assert caplog.text == ""
    silent = rig_from_toml(rig_text(""), "lab.toml")  # the campaign's key is still read
    assert check_campaign_rig(characterize, silent).spectrometer_distance_m == 5.0


def test_a_stored_run_takes_the_rig_distance_first_then_the_campaigns():
    campaign_text = load_campaign("characterize").toml_text
    record = SimpleNamespace(run_id=7, rig_toml=rig_text(), campaign_toml=campaign_text,
                             virtual=False, lab_toml=None)
    assert characterisation_distance(record) == (2.0, "rig lab, key spectrometer_distance_m")
    record.rig_toml = rig_text("")
    assert characterisation_distance(record) == \
        (5.0, "campaign characterize, key spectrometer_distance_m")
