"""specbos: measurements of several seconds, baud rates, the end of a spectrum.

Against the strict, timed emulator: a measurement takes its 0.5 s overhead plus twice
its integration time per average (plus one for adaptation in automatic mode), and a
command that comes while it runs is refused (NAK, error 7), so a driver that waits too
little, or sends ``*init`` again too early, fails here as it would on the instrument.
The driver's timeout is short (0.25 s): the waits come from the measurement window.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest

from drivers.specbos import Specbos
from drivers.specbos_emulator import ASCII, SpecbosEmulator
from tests.drivers.test_specbos import TIMEOUT_S, flat_xyz, ramp

INIT = b"*init\r"


def dim(wavelength_nm: np.ndarray) -> np.ndarray:
    """A light so dim that automatic integration runs into its ceiling."""
    return np.full(wavelength_nm.size, 1e-6)


def slow_ramp(wavelength_nm: np.ndarray) -> np.ndarray:
    """The ramp, taking the emulator 0.3 s to make: as a loaded machine delays it."""
    import time

    time.sleep(0.3)
    return ramp(wavelength_nm)


@pytest.mark.timeout(30)
def test_a_slow_emulator_rings_bel_only_when_its_measurement_has_ended():
    # the BEL and the busy window are timed from one instant: the reply leaves after the
    # emulator has handled the request, so its work cannot make the BEL come early
    emulator = SpecbosEmulator(slow_ramp, tristimulus=flat_xyz)
    with emulator.serve() as server, Specbos(server.port, timeout_s=TIMEOUT_S) as spectro:
        spectro.configure(step_nm=5, integration_ms=500.0)
        reading = spectro.measure()
    assert emulator.received.count(INIT) == 1 and emulator.busy_refused == []
    assert reading.values.size == 81


@pytest.mark.timeout(30)
def test_a_fixed_measurement_of_several_seconds_is_waited_out():
    # 0.5 s + 2 x 1.5 s: longer than the timeout plus twice the integration time
    emulator = SpecbosEmulator(ramp, tristimulus=flat_xyz)
    with emulator.serve() as server, Specbos(server.port, timeout_s=TIMEOUT_S) as spectro:
        spectro.configure(step_nm=5, integration_ms=1500.0)
        reading = spectro.measure()
    assert emulator.measured[-1].busy_s == pytest.approx(3.5)
    assert emulator.received.count(INIT) == 1 and emulator.busy_refused == []
    assert reading.integration_ms == 1500.0 and reading.values.size == 81


@pytest.mark.timeout(30)
def test_automatic_integration_at_low_light_takes_seconds_and_is_read_back():
    emulator = SpecbosEmulator(dim, tristimulus=flat_xyz)
    with emulator.serve() as server, Specbos(server.port, timeout_s=TIMEOUT_S) as spectro:
        spectro.configure(step_nm=5, integration_ms=None, max_integration_ms=1000.0)
        reading = spectro.measure()
    measured = emulator.measured[-1]
    assert measured.automatic and measured.integration_ms == 1000.0  # at the ceiling
    assert measured.busy_s == pytest.approx(0.5 + 1.0 + 2 * 1.0)
    assert reading.integration_ms == 1000.0  # read back with *para:tint?
    assert emulator.received.count(INIT) == 1 and emulator.busy_refused == []


@pytest.mark.timeout(30)
@pytest.mark.parametrize("spec", ["bad-bcc@init", "truncated@init"])
def test_a_failed_init_is_not_sent_again_while_the_measurement_may_run(spec, caplog):
    # bad-bcc: ACK and BEL come garbled, at once and after 1.5 s; truncated: ACK, no BEL.
    # Either way the measurement runs: a second *init before it ends would be refused
    # (and its late BEL taken for the second one's answer).
    caplog.set_level(logging.WARNING, logger="drivers")
    emulator = SpecbosEmulator(ramp, SpecbosEmulator.parse_faults(spec), flat_xyz)
    with emulator.serve() as server, Specbos(server.port, timeout_s=TIMEOUT_S) as spectro:
        spectro.configure(step_nm=5, integration_ms=500.0)
        reading = spectro.measure()
    assert emulator.received.count(INIT) == 2 and emulator.busy_refused == []
    assert reading.values.size == 81 and "retrying" in caplog.text
    if spec == "bad-bcc@init":
        assert "a measurement may still be running" in caplog.text


@pytest.mark.timeout(30)
def test_a_spectrum_at_38400_baud_takes_its_time_on_the_wire():
    # 401 values at 38400 baud: about 1.5 s on the wire, far beyond the 0.25 s timeout
    emulator = SpecbosEmulator(ramp, tristimulus=flat_xyz, baudrate=38400)
    with emulator.serve() as server, Specbos(server.port, timeout_s=TIMEOUT_S,
                                             baudrate=38400) as spectro:
        spectro.identify()
        spectro.configure(integration_ms=2.0)
        reading = spectro.measure()
    np.testing.assert_allclose(reading.values, ramp(reading.wavelength_nm), rtol=1e-6)
    assert emulator.received.count(b"*fetch:sprad\r") == 1  # no retry was needed


@pytest.mark.parametrize("rate", [115200, 38400])
def test_the_baud_rate_is_probed_with_idn(rate):
    emulator = SpecbosEmulator(ramp, tristimulus=flat_xyz, baudrate=rate)
    with emulator.serve() as server, Specbos(server.port, timeout_s=TIMEOUT_S) as spectro:
        identity = spectro.identify()
        assert spectro.baudrate == rate and server.client_baudrate == rate
        spectro.configure(step_nm=10, integration_ms=2.0)
        assert spectro.measure().values.size == 41
    assert "EMULATED" in identity and spectro.model == "specbos 1211"
    # the faster rates were tried first, and were not heard
    assert server.unheard == (1 if rate == 115200 else 2) * len(b"*idn?\r")


def test_a_given_baud_rate_is_not_probed():
    emulator = SpecbosEmulator(ramp, tristimulus=flat_xyz, baudrate=115200)
    with emulator.serve() as server, Specbos(server.port, timeout_s=TIMEOUT_S,
                                             baudrate=115200) as spectro:
        spectro.identify()
    assert server.unheard == 0 and emulator.received[0] == b"*idn?\r"


def test_a_specbos_1201_is_identified_not_refused():
    emulator = SpecbosEmulator(ramp, tristimulus=flat_xyz, model="SB05_EMU_1201")
    with emulator.serve() as server, Specbos(server.port, timeout_s=TIMEOUT_S) as spectro:
        identity = spectro.identify()
    assert spectro.model == "specbos 1201" and identity.startswith("SB05_EMU_1201 serial")
    assert "specbos 1201" in spectro.name


class WithoutClosingLine(SpecbosEmulator):
    """An instrument that ends the spectrum after the last value, with no empty line."""

    def _spectrum(self, args):
        parts = super()._spectrum(args)
        return [(delay, data.removesuffix(b"\r\r") + b"\r") for delay, data in parts]


@pytest.mark.parametrize("emulator_class", [SpecbosEmulator, WithoutClosingLine])
def test_the_closing_empty_line_is_read_when_it_comes(emulator_class, caplog):
    caplog.set_level(logging.INFO, logger="drivers")
    emulator = emulator_class(ramp, tristimulus=flat_xyz)
    with emulator.serve() as server, Specbos(server.port, timeout_s=TIMEOUT_S) as spectro:
        spectro.configure(step_nm=5, integration_ms=2.0)
        first, second = spectro.measure(), spectro.measure()
    for reading in (first, second):
        np.testing.assert_allclose(reading.values, ramp(reading.wavelength_nm), rtol=1e-6)
        assert reading.raw[0].endswith(b"\r\r") == (emulator_class is SpecbosEmulator)
    assert "stray" not in caplog.text  # nothing left over for the next command
    assert emulator.form == ASCII
