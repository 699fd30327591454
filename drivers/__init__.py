"""Instrument drivers: talk bytes to devices, nothing else.

Importing this package registers the ``record://`` and ``replay://`` URL
schemes with pyserial, so every port opened with ``serial.serial_for_url``
(ours, and pymodbus's serial client) can be recorded or replayed.
"""

from __future__ import annotations

import serial

URL_HANDLER_PACKAGE = "drivers.urlhandlers"

if URL_HANDLER_PACKAGE not in serial.protocol_handler_packages:
    serial.protocol_handler_packages.append(URL_HANDLER_PACKAGE)
