"""The specbos emulator refuses what the instrument refuses: driven with raw commands
through pyserial, not with the driver."""

from __future__ import annotations

import time

import numpy as np
import pytest
import serial

from drivers.specbos_emulator import (
    BUSY,
    FORMAT,
    MEASURE_OVERHEAD_S,
    NO_DATA,
    REFUSED,
    UNKNOWN,
    SpecbosEmulator,
)

ACK, BEL, NAK = b"\x06", b"\x07", b"\x15"
QUIET_S = 0.3


def light(wavelength_nm: np.ndarray) -> np.ndarray:
    return np.full(wavelength_nm.size, 0.01)


@pytest.fixture
def specbos():
    emulator = SpecbosEmulator(light, tristimulus=lambda wl, v: (1.0, 2.0, 3.0))
    with emulator.serve() as server:
        line = serial.Serial(server.port, 921600, timeout=QUIET_S)
        yield emulator, line
        line.close()


def say(line, command: bytes, wanted: int = 1) -> bytes:
    """Send ``command``; read a status byte, or ``wanted`` CR-ended lines."""
    line.write(command)
    if wanted == 0:
        return line.read(1)
    return b"".join(line.read_until(b"\r") for _ in range(wanted))


def measure(line) -> None:
    """``*init``: ACK now, BEL when the measurement (0.5 s and more) is done."""
    assert say(line, b"*init\r", 0) == ACK
    line.timeout = 5
    assert line.read_until(BEL).endswith(BEL)
    line.timeout = QUIET_S


def error_code(line) -> int:
    return int(say(line, b"*stat:err?\r").split(b":")[1])


def test_the_queries_public_clients_send_at_start_are_answered(specbos):
    _, line = specbos
    for query in (b"*idn?", b"*vers?", b"*para:serno?", b"*para:spnum?", b"*para:wavbeg?",
                  b"*para:wavend?", b"*contr:mhead?", b"*stat:txterr?"):
        reply = say(line, query + b"\r")
        assert reply.endswith(b"\r") and len(reply) > 1, query
    assert say(line, b"*para:wavbeg?\r") == b"Predefined start wave: 350\r"
    assert say(line, b"*rst\r", 0) == ACK


def test_a_command_ending_in_cr_lf_is_refused(specbos):
    _, line = specbos
    assert say(line, b"*idn?\r\n", 0) == NAK
    assert error_code(line) == UNKNOWN
    assert say(line, b"*idn?\r") == b"JETI_SB1211\r"


def test_xyz_comes_in_three_lines_after_a_measurement(specbos):
    _, line = specbos
    assert say(line, b"*fetch:XYZ\r", 0) == NAK and error_code(line) == NO_DATA
    say(line, b"*conf:expo 2\r", 0), say(line, b"*conf:tint 2\r", 0)
    measure(line)
    assert say(line, b"*fetch:XYZ\r", 3) == b"1\r2\r3\r"


def test_a_fixed_time_needs_automatic_mode_left_first(specbos):
    emulator, line = specbos
    assert say(line, b"*conf:tint 5\r", 0) == NAK and error_code(line) == REFUSED
    assert say(line, b"*conf:expo 2\r", 0) == ACK and say(line, b"*conf:tint 5\r", 0) == ACK
    assert emulator.integration_ms == 5.0


def test_the_spectrum_needs_function_6_and_format_4_or_its_argument(specbos):
    _, line = specbos
    say(line, b"*conf:expo 2\r", 0), say(line, b"*conf:tint 2\r", 0)
    say(line, b"*conf:wran 380 390 5\r", 0)
    measure(line)
    assert say(line, b"*fetch:sprad\r", 0) == NAK and error_code(line) == NO_DATA  # no func 6
    assert say(line, b"*conf:func 6\r", 0) == ACK
    assert say(line, b"*fetch:sprad\r", 0) == NAK and error_code(line) == FORMAT  # no format
    reply = say(line, b"*fetch:sprad 4\r", 2 + 3 + 1)  # 2 header lines, 3 values, empty line
    assert [float(v) for v in reply.split(b"\r")[2:5]] == [0.01] * 3 and reply.endswith(b"\r\r")
    assert say(line, b"*fetch:sprad 1\r", 0) == NAK and error_code(line) == FORMAT
    assert say(line, b"*conf:form 4\r", 0) == ACK
    assert say(line, b"*fetch:sprad\r", 6).count(b"\r") == 6


def test_a_command_during_a_measurement_is_refused_busy(specbos):
    emulator, line = specbos
    say(line, b"*conf:expo 2\r", 0), say(line, b"*conf:tint 200\r", 0)
    start = time.monotonic()
    assert say(line, b"*init\r", 0) == ACK
    assert say(line, b"*init\r", 0) == NAK  # at once: the first is still measuring
    line.timeout = 3
    assert line.read(1) == BEL
    elapsed = time.monotonic() - start
    assert elapsed >= MEASURE_OVERHEAD_S + 2 * 0.2 - 0.01  # at least its measurement time
    assert error_code(line) == BUSY and emulator.busy_refused == [b"*init\r"]
    assert len(emulator.measured) == 1


def test_a_client_at_another_rate_is_not_heard():
    emulator = SpecbosEmulator(light, baudrate=115200)
    with emulator.serve() as server:
        with serial.Serial(server.port, 921600, timeout=QUIET_S) as line:
            assert say(line, b"*idn?\r") == b""
        with serial.Serial(server.port, 115200, timeout=QUIET_S) as line:
            assert say(line, b"*idn?\r") == b"JETI_SB1211\r"
    assert emulator.received == [b"*idn?\r"] and server.unheard == 6


def test_the_fast_mode_measures_at_once_and_refuses_the_same():
    emulator = SpecbosEmulator(light, fast=True)
    assert emulator.handle(b"*init\r").chunks == ((0.0, ACK), (0.0, BEL))
    assert emulator.measured[-1].busy_s == 0.0
    assert emulator.handle(b"*conf:tint 5\r").chunks == ((0.0, NAK),)
    timed = SpecbosEmulator(light).handle(b"*init\r")
    assert sum(delay for delay, _ in timed.chunks) == pytest.approx(
        MEASURE_OVERHEAD_S + 3 * 10.0 / 1000 + 2 * 10 / 921600)  # auto: 10 ms at 0.01


def test_the_emulators_cmf_table_is_colour_sciences_cie_1931_table():
    import colour

    from drivers.cie1931_cmfs import START_NM, XYZ_BAR
    from drivers.specbos_emulator import cie1931_tristimulus

    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    assert START_NM == cmfs.wavelengths[0] and len(XYZ_BAR) == cmfs.wavelengths.size
    np.testing.assert_array_equal(np.array(XYZ_BAR), cmfs.values)  # every digit
    # and the XYZ it serves is colour-science's sum for a spectrum on a 5 nm grid
    wavelength_nm = np.arange(380.0, 781.0, 5.0)
    values = np.linspace(0.001, 0.02, wavelength_nm.size)
    bars = cmfs.copy().align(colour.SpectralShape(380, 780, 5)).values
    expected = 683.0 * (values @ bars) * 5.0
    np.testing.assert_allclose(cie1931_tristimulus()(wavelength_nm, values), expected,
                               rtol=1e-12)
