"""Validated reading of TOML files: every mistake names the file, the dotted key, and what
is allowed. Rig configs (:mod:`rig.config.rigs`), campaigns (:mod:`rig.config.campaigns`),
the virtual lab's parameters (:mod:`rig.config.virtual_lab`) and scenes
(:mod:`rig.config.scenes`) all read through it, so their errors look alike.

Every file is TOML 1.1, parsed by ``tomli`` (>= 2.4): an inline table may span lines,
as a scene's reflectance table does. Python's ``tomllib`` reads TOML 1.0 only.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import tomli

from rig.errors import InputError

_REQUIRED = object()

MAX_INTEGER = 2**63 - 1
"""The largest integer any setting may hold unless it says less: SQLite's INTEGER, so every
value a run stores fits (a larger one was an OverflowError deep in the store)."""
MAX_DURATION_S = 7 * 86400.0
"""The longest duration (``unit="s"``) a setting may give, a week: longer than any wait of a
lab step, while 1e300 s overflowed the clocks (``OverflowError: timestamp out of range``)."""


def read_toml(path: Path) -> tuple[str, dict[str, Any]]:
    """The text and the parsed tables of a TOML file, as :class:`InputError` on failure."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"{path}: cannot be read as UTF-8 text ({error})") from None
    return text, parse_toml(text, path)


def parse_toml(text: str, source: Path | str) -> dict[str, Any]:
    try:
        return tomli.loads(text)
    except tomli.TOMLDecodeError as error:
        raise InputError(f"{source}: not valid TOML ({error})") from None


def _is_integer(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)  # TOML true is not 1


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


class TomlSection:
    """One table of a TOML file under validation; every error names file and dotted key."""

    def __init__(self, source: Path | str, data: dict[str, Any], prefix: str = "") -> None:
        self.source = source
        self.data = data
        self.prefix = prefix

    def dotted(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def error(self, key: str, problem: str) -> InputError:
        return InputError(f"{self.source}: key {self.dotted(key)!r}: {problem}")

    def only(self, allowed: Iterable[str]) -> None:
        """Refuse keys not in ``allowed``: a typo must not silently fall back to a default."""
        allowed = tuple(allowed)
        for key in self.data:
            if key not in allowed:
                where = f"in [{self.prefix}]" if self.prefix else "at the top level"
                raise InputError(
                    f"{self.source}: unknown key {self.dotted(key)!r}; allowed keys {where}: "
                    f"{', '.join(allowed)}"
                )

    def has(self, key: str) -> bool:
        return key in self.data

    def _get(self, key: str, default: Any, expected: str) -> Any:
        if key in self.data:
            return self.data[key]
        if default is _REQUIRED:
            raise InputError(
                f"{self.source}: missing key {self.dotted(key)!r}; expected {expected}"
            )
        return default

    def string(self, key: str, default: Any = _REQUIRED, *, non_empty: bool = True) -> str:
        expected = "a non-empty string" if non_empty else "a string"
        value = self._get(key, default, expected)
        if value is default:
            return value
        if not isinstance(value, str) or (non_empty and not value.strip()):
            raise self.error(key, f"{value!r} is not allowed; expected {expected}")
        return value

    def choice(self, key: str, allowed: tuple[str, ...], default: Any = _REQUIRED) -> str:
        expected = "one of " + ", ".join(map(repr, allowed))
        value = self._get(key, default, expected)
        if value is default:
            return value
        if value not in allowed:
            raise self.error(key, f"{value!r} is not allowed; allowed values: "
                             f"{', '.join(map(repr, allowed))}")
        return value

    def integer(self, key: str, low: int, high: int = MAX_INTEGER,
                default: Any = _REQUIRED) -> int:
        expected = f"an integer {low}..{high}"
        value = self._get(key, default, expected)
        if value is default:
            return value
        if not _is_integer(value) or value < low or (high is not None and value > high):
            raise self.error(key, f"{value!r} is not allowed; expected {expected}")
        return value

    def number(self, key: str, low: float, default: Any = _REQUIRED, *,
               low_open: bool = False, unit: str = "", high: float | None = None) -> float:
        """A finite number above ``low`` (or at it), at most ``high``; a duration (``unit``
        "s") is at most :data:`MAX_DURATION_S` unless ``high`` says otherwise."""
        if high is None and unit == "s":
            high = MAX_DURATION_S
        bound = f"> {low:g}" if low_open else f">= {low:g}"
        if high is not None:
            bound += f" and <= {high:g}"
        expected = f"a number {bound}" + (f" ({unit})" if unit else "")
        value = self._get(key, default, expected)
        if value is default:
            return value
        if (not _is_number(value) or value != value
                or (value <= low if low_open else value < low) or value == float("inf")
                or (high is not None and value > high)):
            raise self.error(key, f"{value!r} is not allowed; expected {expected}")
        return float(value)

    def boolean(self, key: str, default: Any = _REQUIRED) -> bool:
        value = self._get(key, default, "true or false")
        if not isinstance(value, bool):
            raise self.error(key, f"{value!r} is not allowed; expected true or false")
        return value

    def table(self, key: str, default: Any = _REQUIRED) -> TomlSection:
        value = self._get(key, default, "a table")
        if value is default:
            return value
        if not isinstance(value, dict):
            raise self.error(key, f"{value!r} is not allowed; expected a table")
        return TomlSection(self.source, value, self.dotted(key))
