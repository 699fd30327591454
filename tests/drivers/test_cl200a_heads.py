"""CL-200A receptor heads 00..29: frames addressed to a head, one trigger for all heads,
one read per head, and a head that is not fitted (docs/drivers.md, "Heads")."""

from __future__ import annotations

import logging
from functools import reduce

import pytest
import serial

from drivers.cl200a import (
    CL200A,
    CRLF,
    EMULATED_IDENTITY,
    EXT_MODE,
    PC_MODE,
    READ_EVXY,
    READ_XYZ,
    SETTINGS,
    addressed,
    bcc,
    frame,
    parse_measurement,
    unframe,
)
from drivers.cl200a_emulator import CL200AEmulator
from drivers.errors import ConfigError, DeviceTimeout

FAST = {"pc_mode_gap_s": 0.0, "hold_settle_s": 0.0, "integration_s": 0.0}
TIMEOUT_S = 0.25
QUIET_S = 0.3
HEADS = (0, 3, 7, 12, 21, 29)
HOLD, TRIGGER = b"99551  0", b"994021  "


def head_light(head: int) -> tuple[float, float, float]:
    """A different light at each head, each value exact in four digits."""
    return (100.0 + head, 200.0 + 10 * head, 30.0 + head / 2)


def served(emulator: CL200AEmulator):
    """The strict, timed emulator on a pty (commands 08 and 15 are not used here)."""
    return emulator.serve(preload_colour=False)


def xor_of(text: bytes) -> int:
    return reduce(lambda a, b: a ^ b, text, 0)


# --- frames ------------------------------------------------------------------
@pytest.mark.parametrize("verified_body,verified_bcc", [(b"00541   ", 0x13),
                                                         (b"00021200", 0x02)])
@pytest.mark.parametrize("head", [0, 1, 7, 10, 29])
def test_a_frame_to_head_nn_is_the_verified_frame_with_its_head_digits(
        verified_body, verified_bcc, head):
    # protocols.md's verified examples are to head 00; the BCC is an XOR, so the frame to
    # head NN carries the verified BCC XOR the change of its two head digits, in hex
    digits = b"%02d" % head
    expected_bcc = verified_bcc ^ xor_of(digits) ^ xor_of(b"00")
    body = digits + verified_body[2:]
    assert addressed(verified_body, head) == body
    assert frame(body) == b"\x02" + body + b"\x03" + b"%02X" % expected_bcc + b"\r\n"


def test_the_bcc_of_a_head_is_hex_where_decimal_would_differ():
    # 0x13 ^ '2' ^ '9' ^ '0' ^ '0' = 0x18: "18" in hex, "24" the decimal bug would write
    assert bcc(b"29541   ") == b"18"
    assert frame(b"29541   ") == b"\x0229541   \x0318\r\n"
    assert frame(TRIGGER) == b"\x02" + TRIGGER + b"\x03" + b"%02X" % (
        xor_of(TRIGGER) ^ 0x03) + b"\r\n"


# --- the driver's configuration ------------------------------------------------
@pytest.mark.parametrize("heads,what", [
    ((0, 30), "head 30"), ((99,), "head 99"), ((-1,), "head -1"), ((), "no head"),
    ((3, 3), "head 03 given twice"), ((True,), "head True"), ("07", "expected a tuple"),
])
def test_heads_outside_00_to_29_are_refused_naming_the_allowed_values(heads, what):
    with pytest.raises(ConfigError, match=rf"heads=.*{what}.*allowed: head numbers 0\.\.29"):
        CL200A("/dev/null", heads=heads)


def test_head_30_is_refused_before_the_port_is_opened():
    with pytest.raises(ConfigError, match="head 30"):
        CL200A("/dev/does-not-exist", heads=(30,))  # not ConnectionLost: nothing opened


def test_the_emulator_with_several_heads_needs_a_light_per_head():
    with pytest.raises(ConfigError, match="head_xyz"):
        CL200AEmulator(lambda: (1.0, 1.0, 1.0), heads=(0, 1))
    with pytest.raises(ConfigError, match="exactly one"):
        CL200AEmulator()
    with pytest.raises(ConfigError, match="head 30"):
        CL200AEmulator(head_xyz=head_light, heads=(30,))


# --- six heads on one pty --------------------------------------------------------
@pytest.fixture
def six_heads():
    calls: list[tuple[int, int]] = []  # (head, requests the emulator had received)
    emulator = CL200AEmulator(
        head_xyz=lambda head: (calls.append((head, len(emulator.received))),
                               head_light(head))[1], heads=HEADS)
    with served(emulator) as server:
        yield emulator, server, calls


@pytest.mark.timeout(20)
def test_six_heads_one_trigger_then_one_read_per_head(six_heads):
    emulator, server, calls = six_heads
    with CL200A(server.port, timeout_s=TIMEOUT_S, identity=EMULATED_IDENTITY, heads=HEADS,
                **FAST) as meter:
        meter.connect()
        connected = len(emulator.received)
        readings = meter.measure_heads()
    assert list(readings) == list(HEADS)
    for head, reading in readings.items():
        X, Y, Z = head_light(head)
        assert reading.head == head and (reading.X, reading.Y, reading.Z) == (X, Y, Z)
        assert reading.Ev == Y and reading.x == pytest.approx(X / (X + Y + Z), abs=1e-4)
        assert [raw[1:5] for raw in reading.raw] == [b"%02d01" % head, b"%02d02" % head]
        assert reading.error == " " and reading.identity == EMULATED_IDENTITY
    bodies = [request[1:9] for request in emulator.received]
    assert bodies[:connected] == [PC_MODE, PC_MODE, HOLD] + [
        addressed(EXT_MODE, head) for head in HEADS]
    assert bodies[connected:] == [TRIGGER] + [
        addressed(body, head) for head in HEADS for body in (READ_XYZ, READ_EVXY)]
    # every head sampled once, all at the trigger (one integration), none at a read
    trigger_index = connected + 1
    assert calls == [(head, trigger_index) for head in HEADS]
    assert emulator.refused == []


@pytest.mark.timeout(20)
def test_measure_with_several_heads_reads_the_first_head_only(six_heads):
    emulator, server, _ = six_heads
    with CL200A(server.port, timeout_s=TIMEOUT_S, heads=(7, 3), **FAST) as meter:
        meter.connect()
        start = len(emulator.received)
        reading = meter.measure()
    assert reading.head == 7 and reading.Y == head_light(7)[1]
    assert [request[1:9] for request in emulator.received[start:]] == [
        TRIGGER, addressed(READ_XYZ, 7), addressed(READ_EVXY, 7)]
    # PC mode went to the first head named, not to a head 00 the meter may not have
    assert emulator.received[0][1:9] == addressed(PC_MODE, 7)


@pytest.mark.timeout(20)
def test_a_head_refusing_ext_mode_gets_hold_and_ext_again_on_every_head(caplog):
    caplog.set_level(logging.WARNING, logger="drivers")
    emulator = CL200AEmulator(head_xyz=head_light, faults=CL200AEmulator.parse_faults(
        "nak@ext#2"), heads=(0, 3))
    with served(emulator) as server, CL200A(server.port, timeout_s=TIMEOUT_S, heads=(0, 3),
                                          **FAST) as meter:
        meter.connect()
        readings = meter.measure_heads()
    assert {h: r.Y for h, r in readings.items()} == {0: 200.0, 3: 230.0}
    assert "head(s) 03, hold again" in caplog.text
    assert [request[1:5] for request in emulator.received[:8]] == [
        b"0054", b"0054", b"9955", b"0040", b"0340", b"9955", b"0040", b"0340"]


# --- a head that is not fitted -------------------------------------------------
def test_the_emulator_does_not_answer_a_head_that_is_not_fitted():
    emulator = CL200AEmulator(head_xyz=head_light, heads=(0, 1))
    with served(emulator) as server, serial.Serial(server.port, timeout=QUIET_S,
                                                 **SETTINGS) as line:
        line.write(frame(PC_MODE))
        assert unframe(line.read_until(CRLF)) == b"0054    "
        for body in (b"07541   ", b"07011200", b"074010  ", b"3A011200"):
            line.write(frame(body))
            assert line.read_until(CRLF) == b""
        assert [reason for _, reason in emulator.refused] == [
            "head 07 is not fitted (fitted: 00, 01)"] * 3 + [
            "head '3A': not a head number (00..29, 99)"]
        # the fitted heads answer, each for itself: head 01 was not set to EXT mode
        for body in (HOLD, TRIGGER):
            line.write(frame(body))
        line.write(frame(b"004010  "))
        assert unframe(line.read_until(CRLF)) == b"00401 10"
        line.write(frame(TRIGGER))
        line.write(frame(b"01021200"))
        assert parse_measurement(unframe(line.read_until(CRLF))).error == "4"
        line.write(frame(b"00021200"))
        reading = parse_measurement(unframe(line.read_until(CRLF)))
        assert (reading.head, reading.error, reading.values[0]) == ("00", " ", 200.0)


@pytest.mark.timeout(10)
def test_the_driver_names_a_head_that_does_not_answer():
    emulator = CL200AEmulator(head_xyz=head_light, heads=(0, 1))
    with served(emulator) as server, CL200A(server.port, timeout_s=TIMEOUT_S, retries=0,
                                          heads=(0, 1, 7), **FAST) as meter:
        with pytest.raises(DeviceTimeout) as caught:
            meter.connect()
    message = str(caught.value)
    assert "head 07 did not answer: is it fitted and wired?" in message
    assert "command 40" in message and isinstance(caught.value, TimeoutError)
    assert emulator.refused[-1][1] == "head 07 is not fitted (fitted: 00, 01)"
