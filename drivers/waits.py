"""Waits a driver can be told to cut short: a stop check polled while it waits.

A driver waits out an instrument's integration (the CL-200A's, the specbos's measurement
window) and the gaps its protocol needs. A caller that must stop promptly (Ctrl-C or
SIGTERM during a run) sets the driver's ``stop_check``, a function returning True once a
stop is asked; the wait then raises :class:`drivers.errors.WaitInterrupted` within
:data:`POLL_S`. With no stop check a wait is a plain sleep. Drivers know nothing of who
asks (they import neither ``rig`` nor ``sim``).
"""

from __future__ import annotations

import time
from collections.abc import Callable

from drivers.errors import WaitInterrupted

POLL_S = 0.05
"""How often a wait looks at its stop check: a stop lands within this, well under 1 s."""

StopCheck = Callable[[], bool]


def pause(seconds: float, stop_check: StopCheck | None, what: str) -> None:
    """Sleep ``seconds``; raise :class:`WaitInterrupted` (naming ``what``) as soon as
    ``stop_check()`` is true."""
    if stop_check is None:
        if seconds > 0:
            time.sleep(seconds)
        return
    deadline = time.monotonic() + seconds
    while True:
        check(stop_check, what)
        left = deadline - time.monotonic()
        if left <= 0:
            return
        time.sleep(min(left, POLL_S))


def check(stop_check: StopCheck | None, what: str) -> None:
    """Raise :class:`WaitInterrupted` if a stop is asked."""
    if stop_check is not None and stop_check():
        raise WaitInterrupted(f"stopped during {what}")
