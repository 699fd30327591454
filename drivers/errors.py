"""The exception family of :mod:`drivers`.

Two families sit under :class:`DriverError`: the transport failed
(:class:`DeviceTimeout`, :class:`ConnectionLost`, :class:`ProtocolError`), or
the device itself reported an error (:class:`DeviceError` and its subclasses).
Each also inherits the matching builtin, so ``except TimeoutError`` works.
Messages say the device, the command, what was expected, what came back and
what to do.
"""

from __future__ import annotations


class DriverError(Exception):
    """Base of every error raised by :mod:`drivers`."""


class ConfigError(DriverError, ValueError):
    """Bad input from the caller: a URL, a fault spec, a level, a setting.

    The message names the field and the allowed values.
    """


class DeviceTimeout(DriverError, TimeoutError):
    """The device did not send a complete reply within the read timeout."""


class ConnectionLost(DriverError, ConnectionError):
    """The port could not be opened, or it went away (unplugged, emulator gone)."""


class ProtocolError(DriverError, ValueError):
    """A reply came but cannot be used: bad BCC/CRC, truncated, unparsable."""


class ReplayMismatch(DriverError, ValueError):
    """A replayed session diverged from its cassette (or left part of it unused)."""


class DeviceError(DriverError):
    """The device answered and reported an error of its own."""


class MeterOverRange(DeviceError):
    """CL-200A error code 5: the light is above the meter's range."""


class MeterNeedsPowerCycle(DeviceError):
    """CL-200A error codes 1-3: the meter must be switched off and on again."""


class SpectrometerError(DeviceError):
    """The spectroradiometer answered NAK; ``code`` is its ``*stat:err?`` code."""

    def __init__(self, message: str, code: int | None = None) -> None:
        super().__init__(message)
        self.code = code


class SpectrometerOverexposed(SpectrometerError):
    """The specbos refused a measurement with error code 120, overexposure: the light
    saturates its detector (in automatic mode even at the shortest integration time)."""


class DimmerError(DeviceError):
    """The dimmer answered a Modbus exception; ``code`` is the exception code."""

    def __init__(self, message: str, code: int | None = None) -> None:
        super().__init__(message)
        self.code = code


class DimmerVerifyError(DeviceError):
    """The dimmer's levels read back differ from those written, after re-applying."""


class WaitInterrupted(Exception):
    """A wait (an integration, a protocol gap) cut short by the caller's stop check
    (:mod:`drivers.waits`): no device failed, so it is not a :class:`DriverError`."""
