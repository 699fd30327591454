"""No driver lets a non-finite number (nan, inf) out of a device's reply: a ProtocolError.

The specbos replies are free-form numbers (``float`` takes ``nan``, ``inf``, and ``1e999``
overflows to inf), so each parse checks; the CL-200A's values are sign, four digits and
an exponent digit, and the dimmer's are 16-bit registers, so neither can carry one, which
the CL-200A case shows.
"""

from __future__ import annotations

import pytest

from drivers.cl200a import decode_value
from drivers.errors import ProtocolError
from drivers.specbos import finite, parse_spectrum, parse_xyz


@pytest.mark.parametrize("word", ["nan", "inf", "-inf", "Infinity", "1e999"])
def test_a_non_finite_value_in_any_reply_is_a_protocol_error(word):
    with pytest.raises(ProtocolError, match="value 2 of 2 is .*not a finite number"):
        parse_spectrum(f"h1\rh2\r1.5\r{word}\r".encode(), 2)
    if word[-1].isdigit():  # the XYZ lines take numbers only: nan/inf do not even parse
        with pytest.raises(ProtocolError, match="XYZ value Y is inf: not a finite number"):
            parse_xyz(f"1\r{word}\r3\r".encode())
    else:
        with pytest.raises(ProtocolError, match="three lines"):
            parse_xyz(f"1\r{word}\r3\r".encode())


@pytest.mark.parametrize("field", [b"+nan 0", b"+ inf0", b"+1e993"])
def test_a_cl200a_value_takes_digits_only(field):
    with pytest.raises(ProtocolError, match="not a CL-200A value"):
        decode_value(field)


def test_the_specbos_integration_time_is_checked_too():
    with pytest.raises(ProtocolError, match=r"\*para:tint\? answer '1e999' is inf"):
        finite(float("1e999"), "*para:tint? answer '1e999'")
