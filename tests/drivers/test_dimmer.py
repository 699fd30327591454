"""Dimmer: pymodbus client against the pymodbus emulator, TCP on loopback and RTU on a pty."""

from __future__ import annotations

import json
import logging

import pytest

from drivers.dimmer import Dimmer, RegisterMap, parse_tcp
from drivers.dimmer_emulator import IDENTITY, DimmerEmulator
from drivers.errors import ConfigError, ConnectionLost, DeviceTimeout, DimmerError

TIMEOUT_S = 1.0
"""The dimmer's reply timeout here: a reply over the pty comes within it even with a test
worker on each core (at 0.3 s a loaded machine retried a write); a fault that costs a
timeout costs this."""
LEVELS = (100, 200, 300, 1000)


DECLARED = "Acme DM-4 dimmer"


def open_pair(mode, spec=None, seen=None):
    emulator = DimmerEmulator(seen.append if seen is not None else None,
                              DimmerEmulator.parse_faults(spec))
    if mode == "tcp":
        dimmer = lambda: Dimmer(tcp=emulator.serve_tcp(), timeout_s=TIMEOUT_S,  # noqa: E731
                                identity=DECLARED)
    else:
        dimmer = lambda: Dimmer(emulator.serve_rtu(), timeout_s=TIMEOUT_S,  # noqa: E731
                                identity=DECLARED)
    return emulator, dimmer


@pytest.mark.timeout(10)
@pytest.mark.parametrize("mode", ["tcp", "rtu"])
def test_set_and_get_levels(mode):
    seen = []
    emulator, make = open_pair(mode, seen=seen)
    with emulator, make() as dimmer:
        assert dimmer.set_levels(*LEVELS) == LEVELS
        assert dimmer.get_levels() == LEVELS
    assert emulator.levels == LEVELS and seen == [LEVELS]
    assert emulator.requests == ["identify", "write", "read", "read"]


@pytest.mark.timeout(10)
@pytest.mark.parametrize("mode", ["tcp", "rtu"])
def test_emulator_names_itself_emulated_by_function_43(mode):
    emulator, make = open_pair(mode)
    with emulator, make() as dimmer:
        assert dimmer.identity == IDENTITY and "EMULATED" in dimmer.name
    assert emulator.requests == ["identify"]


# A dimmer without function 43: exception 1 (illegal function), a refusal, no reply, or
# a garbled one (RTU: bad CRC; TCP has no checksum to fail). Each costs at most one
# timeout, keeps the declared identity, and the dimmer still works.
NO_IDENTIFICATION = [(mode, spec) for mode in ("tcp", "rtu") for spec in (
    "error=1@identify", "nak@identify", "no-reply@identify", "truncated@identify")] + [
    ("rtu", "bad-bcc@identify")]


@pytest.mark.timeout(10)
@pytest.mark.parametrize("mode,spec", NO_IDENTIFICATION)
def test_without_identification_the_declared_identity_is_kept(mode, spec, caplog):
    caplog.set_level(logging.DEBUG, logger="drivers.dimmer")
    emulator, make = open_pair(mode, spec)
    with emulator:
        dimmer = make()
        with dimmer:
            assert dimmer.identity == DECLARED and len(emulator.faults.log) == 1
            assert "keeping the declared identity" in caplog.text
            assert "retrying" not in caplog.text
            assert dimmer.set_levels(*LEVELS) == LEVELS
    assert emulator.requests == ["identify", "write", "read"]


@pytest.mark.timeout(10)
def test_reset_during_identification_is_a_reset():
    seen = []
    emulator, make = open_pair("rtu", "reset@identify", seen)
    with emulator, make() as dimmer:
        assert dimmer.identity == IDENTITY
    assert seen == [(0, 0, 0, 0)]


RECOVERED = ["no-reply@write", "no-reply@read", "bad-bcc@read", "truncated@read",
             "truncated@write", "extra-bytes@read", "reset@read"]


@pytest.mark.timeout(10)
@pytest.mark.parametrize("spec", RECOVERED)
def test_rtu_fault_recovered(spec, caplog):
    caplog.set_level(logging.WARNING, logger="drivers")
    emulator, make = open_pair("rtu", spec)
    with emulator, make() as dimmer:
        assert dimmer.set_levels(*LEVELS) == LEVELS
    assert emulator.levels == LEVELS and len(emulator.faults.log) == 1
    if spec == "reset@read":
        assert "applying the levels again" in caplog.text
        assert emulator.requests == ["identify", "write", "read", "write", "read"]
    elif spec != "extra-bytes@read":
        assert "retrying" in caplog.text


@pytest.mark.timeout(10)
@pytest.mark.parametrize("mode", ["tcp", "rtu"])
@pytest.mark.parametrize("spec,code", [("error@write", 4), ("error=6@read", 6), ("nak@write", 7)])
def test_exception_replies_are_typed(mode, spec, code):
    emulator, make = open_pair(mode, spec)
    with emulator, make() as dimmer:
        with pytest.raises(DimmerError, match=f"exception {code}") as caught:
            dimmer.set_levels(*LEVELS)
    assert caught.value.code == code


@pytest.mark.timeout(10)
@pytest.mark.parametrize("mode", ["tcp", "rtu"])
def test_disconnect_is_connection_lost(mode):
    emulator, make = open_pair(mode, "disconnect@write")
    with emulator:
        dimmer = make()
        with pytest.raises(ConnectionLost, match="connection lost"):
            dimmer.set_levels(*LEVELS)
        dimmer.close()


@pytest.mark.timeout(10)
@pytest.mark.parametrize("mode", ["tcp", "rtu"])
def test_disconnect_during_identification_is_connection_lost(mode):
    emulator, make = open_pair(mode, "disconnect@identify")
    with emulator:
        with pytest.raises(ConnectionLost, match="connection lost during identify"):
            make()


@pytest.mark.timeout(10)
def test_tcp_no_reply_recovered_and_persistent_no_reply_times_out():
    emulator, make = open_pair("tcp", "no-reply@read")
    with emulator, make() as dimmer:
        assert dimmer.set_levels(*LEVELS) == LEVELS
    emulator, make = open_pair("tcp", ",".join(f"no-reply@read#{k}" for k in range(1, 4)))
    with emulator, make() as dimmer:
        with pytest.raises(DeviceTimeout, match="read levels.*3 attempt"):
            dimmer.get_levels()


@pytest.mark.timeout(10)
def test_level_out_of_range_is_refused_before_sending():
    emulator, make = open_pair("tcp")
    with emulator, make() as dimmer:
        with pytest.raises(ConfigError, match=r"level G=1001: allowed whole numbers 0..1000"):
            dimmer.set_levels(0, 1001, 0, 0)
    assert emulator.requests == ["identify"]  # at connect; no write, no read


def test_bad_configuration_names_the_field():
    with pytest.raises(ConfigError, match="HOST:PORT"):
        parse_tcp("localhost:99999")
    # any registers, one per channel (non-contiguous ones are written run by run:
    # tests/drivers/test_dimmer_bus.py), but never one register for two jobs
    with pytest.raises(ConfigError, match="register 2 is given to two channels"):
        RegisterMap(channels=(0, 1, 2, 2))
    with pytest.raises(ConfigError, match="register 6 is also the pwm_cycle register"):
        RegisterMap(channels=(0, 1, 2, 6))
    with pytest.raises(ConfigError, match="exactly one"):
        Dimmer()


@pytest.mark.parametrize("kwargs,field", [
    ({"parity": "X"}, "parity='X': allowed"), ({"stopbits": 3}, "stopbits=3: allowed"),
    ({"baudrate": 0}, "baudrate=0: allowed")])
def test_bad_serial_settings_name_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        Dimmer("/dev/null", **kwargs)


@pytest.mark.timeout(20)
def test_rtu_opens_8e1_by_default_and_can_be_reopened_at_once(tmp_path):
    with DimmerEmulator() as emulator:
        port = emulator.serve_rtu()
        for attempt in range(4):  # pymodbus alone would fail here: see drivers.dimmer.RtuClient
            with Dimmer(port, timeout_s=TIMEOUT_S) as dimmer:
                assert dimmer.serial_settings == {"baudrate": 19200, "bytesize": 8,
                                                  "parity": "E", "stopbits": 1}
                assert dimmer.set_levels(attempt, 2, 3, 4) == (attempt, 2, 3, 4)
        cassette = tmp_path / "rtu.jsonl"
        with Dimmer(f"record://{port}?cassette={cassette}", timeout_s=TIMEOUT_S, parity="N"):
            pass
    header = json.loads(cassette.read_text().splitlines()[0])
    assert header["settings"] == {"baudrate": 19200, "bytesize": 8, "parity": "N",
                                  "stopbits": 2}  # 8N2 without parity, as Modbus asks


@pytest.mark.timeout(10)
def test_a_dimmer_at_another_baud_rate_does_not_answer():
    with DimmerEmulator() as emulator:
        port = emulator.serve_rtu(baudrate=9600)
        with Dimmer(port, timeout_s=TIMEOUT_S, retries=0, identity=DECLARED) as dimmer:
            assert dimmer.identity == DECLARED  # function 43 unanswered
            with pytest.raises(DeviceTimeout):
                dimmer.get_levels()
    assert emulator.requests == []


@pytest.mark.timeout(10)
def test_levels_read_above_the_maximum_are_flagged(caplog):
    caplog.set_level(logging.WARNING, logger="drivers")
    emulator = DimmerEmulator(power_on_levels=(800, 0, 0, 1000))
    with emulator, Dimmer(tcp=emulator.serve_tcp(), timeout_s=TIMEOUT_S,
                          max_level=500) as dimmer:
        levels = dimmer.get_levels()
        assert dimmer.above_max_level(levels) == {"R": 800, "Y": 1000}
    assert "R=800, Y=1000 read above the maximum 500" in caplog.text


@pytest.mark.timeout(10)
def test_a_level_the_dimmer_refuses_is_a_dimmer_error_with_code_3():
    # past the driver's own check: the emulator answers exception 3 to a level above its
    # maximum (its PWM cycle) and changes nothing
    emulator, make = open_pair("tcp")
    with emulator, make() as dimmer:
        with pytest.raises(DimmerError, match="exception 3") as caught:
            dimmer._call("write levels (function 16)", lambda: dimmer._client.write_registers(
                0, [0, 0, 0, 1001], device_id=1))
    assert caught.value.code == 3 and emulator.levels == (0, 0, 0, 0)
