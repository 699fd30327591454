"""Rig configs: the built-in virtual rig, and errors that name file, key and what is allowed."""

from pathlib import Path

import pytest

from rig.config.rigs import builtin_rigs, load_rig
from rig.errors import InputError

REAL_RIG = """
name = "lab-1"
[dimmer]
driver = "modbus-tcp"
port = "192.168.0.20:502"
device_id = 3
max_level = 1000
timeout_s = 0.5
retries = 2
[dimmer.registers]
R = 10
Y = 13
[meter]
driver = "cl200a"
port = "/dev/ttyUSB0"
baudrate = 9600
timeout_s = 2
retries = 1
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "rig.toml"
    path.write_text(text)
    return path


def test_virtual_rig_is_built_in_and_every_port_is_virtual():
    assert "virtual" in builtin_rigs()
    rig = load_rig("virtual")
    assert rig.virtual
    assert rig.instruments() == ("meter", "spectrometer")
    dimmer = rig.dimmer
    assert (dimmer.driver, dimmer.device_id, dimmer.max_level) == ("modbus-tcp", 1, 1000)
    assert {rig.dimmer.port, rig.meter.port, rig.spectrometer.port} == {"virtual"}
    assert dict(rig.meter.timings) == {"pc_mode_gap_s": 0.0, "hold_settle_s": 0.0,
                                       "integration_s": 0.0}
    serial = load_rig("virtual-serial")
    assert serial.virtual and serial.dimmer.driver == "modbus-rtu"
    assert 'driver = "specbos"' in rig.toml_text  # the text itself, for the run record


def test_timings_are_per_driver(tmp_path):
    text = load_rig("virtual").toml_text.replace("integration_s = 0.0", "integration_s = -1")
    with pytest.raises(InputError, match="key 'meter.integration_s'.*>= 0"):
        load_rig(write(tmp_path, text))
    spectro = load_rig("virtual").toml_text.replace('driver = "specbos"',
                                                    'driver = "specbos"\nintegration_s = 1')
    with pytest.raises(InputError, match="unknown key 'spectrometer.integration_s'"):
        load_rig(write(tmp_path, spectro))


def test_a_real_rig_loads_with_its_overrides(tmp_path):
    rig = load_rig(write(tmp_path, REAL_RIG))
    assert not rig.virtual
    assert rig.spectrometer is None and rig.instruments() == ("meter",)
    assert rig.dimmer.registers == (("R", 10), ("Y", 13))
    assert (rig.dimmer.timeout_s, rig.dimmer.retries) == (0.5, 2)
    assert (rig.meter.baudrate, rig.meter.timeout_s, rig.meter.retries) == (9600, 2.0, 1)


@pytest.mark.parametrize(
    ("old", "new", "names"),
    [
        ('driver = "modbus-tcp"', 'driver = "modbus"', ["dimmer.driver", "'modbus-rtu'",
                                                        "'modbus-tcp'"]),
        ('port = "192.168.0.20:502"', 'port = "192.168.0.20"', ["dimmer.port", "host:port"]),
        ("device_id = 3", "device_id = 0", ["dimmer.device_id", "1..247"]),
        ("device_id = 3", "device_id = true", ["dimmer.device_id", "1..247"]),
        ("Y = 13", "W = 13", ["dimmer.registers.W", "R, G, B, Y"]),
        ("R = 10", "R = 70000", ["dimmer.registers.R", "0..65535"]),
        ('driver = "cl200a"', 'driver = "cl500a"', ["meter.driver", "'cl200a'"]),
        ("timeout_s = 2", "timeout_s = 0", ["meter.timeout_s", "> 0"]),
        ("retries = 1", "retrys = 1", ["meter.retrys", "timeout_s, retries"]),
        ('name = "lab-1"', 'name = ""', ["'name'", "non-empty string"]),
        ("max_level = 1000", "max_level = 1000\nbaudrate = 9600",
         ["dimmer.baudrate", "modbus-rtu"]),
    ],
)
def test_a_mistake_names_file_key_and_what_is_allowed(tmp_path, old, new, names):
    assert old in REAL_RIG
    path = write(tmp_path, REAL_RIG.replace(old, new, 1))
    with pytest.raises(InputError) as caught:
        load_rig(path)
    message = str(caught.value)
    assert message.startswith(str(path))
    for name in names:
        assert name in message


def test_virtual_and_real_ports_do_not_mix(tmp_path):
    text = load_rig("virtual-serial").toml_text.replace('port = "virtual"', 'port = "/dev/ttyUSB0"',
                                                        1)
    with pytest.raises(InputError, match="dimmer.port.*mixed with 'virtual'"):
        load_rig(write(tmp_path, text))


def test_missing_dimmer_file_or_bad_toml(tmp_path):
    with pytest.raises(InputError, match="missing key 'dimmer'; expected a table"):
        load_rig(write(tmp_path, 'name = "x"\n'))
    with pytest.raises(InputError, match="not valid TOML"):
        load_rig(write(tmp_path, "name = \n"))
    built_in = "virtual, virtual-office, virtual-serial"
    with pytest.raises(InputError, match=f"not a built-in rig .built-in: {built_in}"):
        load_rig(tmp_path / "nowhere.toml")


RTU_RIG = """
name = "lab-rtu"
[dimmer]
driver = "modbus-rtu"
port = "/dev/ttyUSB1"
"""


def test_a_modbus_rtu_dimmer_takes_baud_rate_parity_and_stop_bits(tmp_path):
    default = load_rig(write(tmp_path, RTU_RIG)).dimmer
    assert (default.baudrate, default.parity, default.stopbits) == (None, None, None)
    rig = load_rig(write(tmp_path, RTU_RIG + 'baudrate = 9600\nparity = "N"\nstopbits = 2\n'))
    assert (rig.dimmer.baudrate, rig.dimmer.parity, rig.dimmer.stopbits) == (9600, "N", 2)
    with pytest.raises(InputError, match=r"key 'dimmer.parity'.*allowed values: 'E', 'O', 'N'"):
        load_rig(write(tmp_path, RTU_RIG + 'parity = "even"\n'))
    with pytest.raises(InputError, match=r"key 'dimmer.stopbits'.*allowed values: 1, 2"):
        load_rig(write(tmp_path, RTU_RIG + "stopbits = 3\n"))
    tcp = REAL_RIG.replace("max_level = 1000", 'max_level = 1000\nparity = "E"')
    with pytest.raises(InputError, match="key 'dimmer.parity'.*only a modbus-rtu"):
        load_rig(write(tmp_path, tcp))


@pytest.mark.parametrize("section,rate,allowed", [
    ("meter", 19200, "9600"), ("spectrometer", 57600, "921600, 115200, 38400")])
def test_an_instrument_baud_rate_is_one_it_talks_at(tmp_path, section, rate, allowed):
    text = REAL_RIG.replace("baudrate = 9600", "") + \
        '[spectrometer]\ndriver = "specbos"\nport = "/dev/ttyACM0"\n'
    text = text.replace(f"[{section}]\n", f"[{section}]\nbaudrate = {rate}\n")
    with pytest.raises(InputError, match=rf"key '{section}.baudrate'.*allowed values: {allowed}"):
        load_rig(write(tmp_path, text))
