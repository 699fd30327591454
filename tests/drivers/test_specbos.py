"""specbos: reply parsing, the driver against its emulator on a pty, the fault matrix."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from drivers.errors import (
    ConfigError,
    ConnectionLost,
    DeviceTimeout,
    ProtocolError,
    SpectrometerError,
    SpectrometerOverexposed,
)
from drivers.specbos import (
    Specbos,
    measurement_window_s,
    parse_error_code,
    parse_spectrum,
    parse_xyz,
    spectrum_fetch_s,
)
from drivers.specbos_emulator import (
    EmulatedMeasurement,
    Exposure,
    SpecbosEmulator,
    automatic_integration_ms,
)

TIMEOUT_S = 0.25


def ramp(wavelength_nm: np.ndarray) -> np.ndarray:
    return 1e-4 * (wavelength_nm - 370.0)


def flat_xyz(wavelength_nm, values):
    return (float(values.sum()), float(values.mean()), 1.0)


def test_parse_replies():
    assert parse_xyz(b"1.5\r2e-3\r3\r") == (1.5, 0.002, 3.0)
    assert parse_xyz(b"X: 1.5\rY= 2e-3\r Z 3 \r") == (1.5, 0.002, 3.0)
    with pytest.raises(ProtocolError, match="three lines"):
        parse_xyz(b" X: 1.5 Y: 2e-3 Z: 3 \r")  # one line: not what the instrument sends
    with pytest.raises(ProtocolError, match="three lines"):
        parse_xyz(b"Y: 1\rX: 2\rZ: 3\r")
    assert parse_error_code(b"Error Code: 12\r") == 12
    header, values = parse_spectrum(b"h1\rh2\r1.0e-3\r2.5\r", 2)
    assert header == ("h1", "h2") and values.tolist() == [0.001, 2.5]
    assert parse_spectrum(b"h1\rh2\r1.0e-3\r2.5\r\r", 2)[1].tolist() == [0.001, 2.5]
    with pytest.raises(ProtocolError, match="3 values, expected 2"):
        parse_spectrum(b"h1\rh2\r1\r2\r3\r", 2)
    with pytest.raises(ProtocolError, match="does not parse"):
        parse_spectrum(b"h1\rh2\r1\r2#\r", 2)


def test_the_measurement_window_follows_the_configured_ceiling():
    # overhead 3.6 s + twice the longest integration per average + (auto) adaptation + margin
    assert measurement_window_s(2.0, 1000.0, 2, 0.25) == pytest.approx(3.6 + 0.008 + 0.25)
    assert measurement_window_s(None, 1000.0, 1, 0.25) == pytest.approx(3.6 + 3.0 + 0.25)
    assert measurement_window_s(None, 8000.0, 1, 2.0) == pytest.approx(29.6)
    # the fetch: twice its size on the wire at the line's rate, plus the margin
    assert spectrum_fetch_s(401, 38400, 0.25) == pytest.approx(
        0.25 + 2 * (200 + 401 * 16 + 1) * 10 / 38400)


def serve(spec=None, tristimulus=flat_xyz, **options):
    """The strict, timed emulator (a measurement takes 0.5 s + its integrations)."""
    emulator = SpecbosEmulator(ramp, SpecbosEmulator.parse_faults(spec), tristimulus, **options)
    return emulator, emulator.serve()


def run(port, integration_ms=2.0, baudrate=None):
    with Specbos(port, timeout_s=TIMEOUT_S, baudrate=baudrate) as spectro:
        identity = spectro.identify()
        spectro.configure(start_nm=380, end_nm=780, step_nm=5, integration_ms=integration_ms,
                          averages=2)
        return identity, spectro.measure()


def test_measure_against_emulator_on_pty():
    emulator, server = serve()
    with server:
        identity, reading = run(server.port)
    assert "JETI_SB1211" in identity and "EMULATED" in identity
    assert reading.wavelength_nm.tolist() == list(range(380, 781, 5))
    np.testing.assert_allclose(reading.values, ramp(reading.wavelength_nm), rtol=1e-6)
    # *fetch:XYZ: three lines, all read (flat_xyz gives sum, mean and 1)
    assert reading.XYZ == pytest.approx((reading.values.sum(), reading.values.mean(), 1.0),
                                        rel=1e-5)
    assert reading.integration_ms == 2.0 and reading.averages == 2
    assert b"*conf:wran 380 780 5\r" in emulator.received
    assert emulator.busy_refused == [] and len(emulator.measured) == 1


def test_a_fixed_integration_time_leaves_automatic_mode_first():
    emulator, server = serve()
    with server:
        run(server.port, integration_ms=7.0)
    sent = [request for request in emulator.received if b"expo" in request or b"tint" in request]
    assert sent == [b"*conf:expo 2\r", b"*conf:tint 7\r"]
    measured = emulator.measured[-1]
    assert not measured.automatic and measured.integration_ms == 7.0


def test_default_tristimulus_is_cie1931_with_y_in_lux():
    emulator, server = serve(tristimulus=None)
    with server:
        _, reading = run(server.port)
    step = 5.0
    # ramp spectrum: Y = 683 * sum(E * ybar) * step; ybar peaks near 555 nm
    assert reading.XYZ[1] == pytest.approx(683 * step * float(
        np.interp(reading.wavelength_nm, [380, 555, 780], [0, 1, 0]) @ reading.values) * 0.53,
        rel=0.25)


def test_auto_integration_is_configured_and_the_chosen_time_is_read_back():
    emulator, server = serve()
    with server, Specbos(server.port, timeout_s=TIMEOUT_S) as spectro:
        spectro.configure(integration_ms=None, max_integration_ms=50)
        reading = spectro.measure()
    # the light source does not choose: the emulator's own rule, 10 ms at a 0.01 peak
    chosen = automatic_integration_ms(ramp(reading.wavelength_nm), 50.0)
    assert chosen == pytest.approx(10.0 * 0.01 / ramp(np.array(780.0)))
    assert reading.integration_ms == pytest.approx(chosen, rel=1e-5)
    assert emulator.measured[-1].automatic and reading.values.size == 401
    assert reading.saturated is False
    assert b"*para:expo 1\r" in emulator.received and b"*conf:maxtin 50\r" in emulator.received
    assert emulator.received[-1] == b"*para:tint?\r"


def test_what_the_light_source_says_of_the_measurement_reaches_the_reading():
    seen = []

    def light(wavelength_nm, exposure):
        seen.append(exposure)
        return EmulatedMeasurement(np.ones(wavelength_nm.size), integration_ms=12.5)

    server = SpecbosEmulator(light).serve()
    with server, Specbos(server.port, timeout_s=TIMEOUT_S) as spectro:
        spectro.configure(integration_ms=None, max_integration_ms=40)
        reading = spectro.measure()
    assert (reading.integration_ms, reading.saturated) == (12.5, False)
    assert seen == [Exposure(integration_ms=None, max_integration_ms=40.0)]


def test_an_overexposed_measurement_is_refused_as_the_specbos_refuses_it():
    # the real instrument: *init NAK, *stat:err? -> 120 (ArgyllCMS spectro/specbos.h)
    def light(wavelength_nm, exposure):
        return EmulatedMeasurement(np.ones(wavelength_nm.size), integration_ms=2.0,
                                   saturated=True)

    emulator = SpecbosEmulator(light)
    with emulator.serve() as server, Specbos(server.port, timeout_s=TIMEOUT_S) as spectro:
        spectro.configure(integration_ms=None, max_integration_ms=40)
        with pytest.raises(SpectrometerOverexposed, match=r"'\*init' answered NAK, error "
                           r"code 120 \(overexposure\): .*neutral-density filter") as error:
            spectro.measure()
        assert error.value.code == 120
        assert spectro.query("*stat:txterr?") == "overexposure"
    assert emulator.last is None  # nothing kept to fetch
    assert emulator.received.count(b"*init\r") == 1  # a device's refusal is not retried
    assert b"saturated" not in b"".join(emulator.received)


def test_an_instrument_that_refuses_the_integration_time_query_gives_none(caplog):
    caplog.set_level(logging.INFO, logger="drivers")
    emulator, server = serve("error=1@para:tint")
    with server, Specbos(server.port, timeout_s=TIMEOUT_S) as spectro:
        spectro.configure(integration_ms=None, max_integration_ms=20)
        first, second = spectro.measure(), spectro.measure()
    assert first.integration_ms is None and second.integration_ms is None
    assert "stored without one" in caplog.text
    assert emulator.received.count(b"*para:tint?\r") == 1  # noted once, not asked again


RECOVERED = ["no-reply@init", "no-reply@fetch:sprad", "bad-bcc@fetch:sprad",
             "truncated@fetch:sprad", "extra-bytes@fetch:sprad", "extra-bytes@init",
             "bad-bcc@conf:wran", "truncated@idn"]


@pytest.mark.timeout(10)
@pytest.mark.parametrize("spec", RECOVERED)
def test_fault_recovered(spec, caplog):
    emulator, server = serve(spec)
    caplog.set_level(logging.WARNING, logger="drivers")
    with server:
        _, reading = run(server.port)
    assert reading.values.size == 81
    assert len(emulator.faults.log) == 1
    if "extra-bytes" not in spec:  # ENQ is dropped without a retry
        # a cut *idn? reply while the baud rate is probed: that rate is asked again
        assert ("asking again" if spec == "truncated@idn" else "retrying") in caplog.text


@pytest.mark.timeout(10)
@pytest.mark.parametrize("spec,code", [("nak@init", 4), ("error=12@conf:tint", 12),
                                       ("error=120@init", 120)])
def test_nak_queries_the_error_code(spec, code):
    _, server = serve(spec)
    with server, pytest.raises(SpectrometerError) as caught:
        run(server.port)
    assert caught.value.code == code and f"error code {code}" in str(caught.value)
    assert isinstance(caught.value, SpectrometerOverexposed) == (code == 120)


@pytest.mark.timeout(10)
def test_persistent_garbled_fetch_gives_up_with_a_protocol_error():
    _, server = serve("bad-bcc@fetch:sprad,bad-bcc@fetch:sprad#2,bad-bcc@fetch:sprad#3")
    with server, pytest.raises(ProtocolError) as caught:
        run(server.port)
    assert "fetch:sprad" in str(caught.value) and "3 attempt" in str(caught.value)


@pytest.mark.timeout(10)
def test_persistent_no_reply_is_a_timeout():
    _, server = serve("no-reply@idn,no-reply@idn#2,no-reply@idn#3")
    with server, pytest.raises(DeviceTimeout, match="idn.*3 attempt"):
        run(server.port, baudrate=921600)


@pytest.mark.timeout(10)
def test_no_answer_at_any_rate_names_the_rates_tried():
    emulator, server = serve("no-reply@idn")
    with server, pytest.raises(DeviceTimeout, match="at 921600, 115200, 38400 baud"):
        run(server.port)
    assert emulator.received == [b"*idn?\r"] and server.unheard == 2 * len(b"*idn?\r")


@pytest.mark.timeout(10)
def test_disconnect_is_connection_lost():
    _, server = serve("disconnect@fetch:sprad")
    with server, pytest.raises(ConnectionLost):
        run(server.port)


@pytest.mark.parametrize("kwargs,field", [
    ({"step_nm": 0}, "step_nm"), ({"start_nm": 780, "end_nm": 380}, "start_nm"),
    ({"averages": 0}, "averages"), ({"integration_ms": -1}, "integration_ms"),
])
def test_bad_settings_are_refused_before_sending(kwargs, field):
    emulator, server = serve()
    with server, Specbos(server.port, timeout_s=TIMEOUT_S) as spectro:
        with pytest.raises(ConfigError, match=field):
            spectro.configure(**kwargs)
    assert emulator.received == []
