"""Fault plans for the emulators: which command gets which fault (docs/reliability.md).

A plan is data, parsed from a SPEC string of comma-separated items
``KIND[=VALUE]@WHEN``:

- ``WHEN`` is ``N`` (the N-th command the emulator receives, from 1),
  ``NAME`` (the first command of that name) or ``NAME#K`` (the K-th of it);
- ``VALUE`` is the device error code for ``error`` (and ``nak``) faults.

Example: ``no-reply@3,bad-bcc@xyz,error=5@evxy#2,disconnect@7``.
Each item fires once. Every emulator states which kinds and command names it
accepts, so a typo is refused with the allowed values.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass

from drivers.errors import ConfigError

FAULT_KINDS: dict[str, str] = {
    "no-reply": "the device sends nothing back",
    "bad-bcc": "one reply byte is wrong: meter BCC / Modbus CRC fails, spectro text unparsable",
    "truncated": "only the first half of the reply is sent",
    "extra-bytes": "stray bytes come with the reply (spectrometer: ENQ bytes)",
    "error": "the device reports an error code (VALUE, else the device's default)",
    "nak": "the device refuses the command (NAK / Modbus exception 7 / meter code 4)",
    "disconnect": "the device goes away (pty or socket closed) instead of replying",
    "reset": "the device resets to its power-on state before the command (dimmer)",
}


@dataclass(frozen=True)
class Fault:
    """One planned fault: ``kind`` (a key of FAULT_KINDS), its ``value``, and when."""

    kind: str
    value: int | None = None
    index: int | None = None
    command: str | None = None
    occurrence: int = 1

    def matches(self, index: int, command: str, occurrence: int) -> bool:
        if self.index is not None:
            return self.index == index
        return self.command == command and self.occurrence == occurrence


class FaultPlan:
    """Faults keyed by command; :meth:`on_command` tells which fires now."""

    def __init__(self, faults: Iterable[Fault] = ()) -> None:
        self.faults = list(faults)
        self._fired: set[int] = set()
        self._count = 0
        self._per_name: Counter[str] = Counter()
        self.log: list[tuple[int, str, str]] = []

    @classmethod
    def parse(
        cls, spec: str | None, kinds: Iterable[str], commands: Iterable[str]
    ) -> FaultPlan:
        """Parse a SPEC string, allowing only ``kinds`` and command names ``commands``."""
        kinds, commands = tuple(kinds), tuple(commands)
        faults = []
        for item in (spec or "").split(","):
            item = item.strip()
            if not item:
                continue
            faults.append(_parse_item(item, kinds, commands))
        return cls(faults)

    def on_command(self, command: str) -> Fault | None:
        """Count one received command named ``command``; return the fault to apply."""
        self._count += 1
        self._per_name[command] += 1
        for number, fault in enumerate(self.faults):
            if number in self._fired:
                continue
            if fault.matches(self._count, command, self._per_name[command]):
                self._fired.add(number)
                self.log.append((self._count, command, fault.kind))
                return fault
        return None


def _parse_item(item: str, kinds: tuple[str, ...], commands: tuple[str, ...]) -> Fault:
    form = "KIND[=VALUE]@N|NAME|NAME#K"
    what, at, when = item.partition("@")
    if not at or not when:
        raise ConfigError(f"fault {item!r}: expected {form}")
    kind, eq, value_text = what.partition("=")
    if kind not in kinds:
        raise ConfigError(f"fault {item!r}: unknown fault kind {kind!r}; allowed: {list(kinds)}")
    value = None
    if eq:
        if kind not in ("error", "nak") or not value_text.isdigit():
            raise ConfigError(
                f"fault {item!r}: only 'error' and 'nak' take a value, a whole number"
            )
        value = int(value_text)
    if when.isdigit():
        if int(when) < 1:
            raise ConfigError(f"fault {item!r}: command number counts from 1")
        return Fault(kind, value, index=int(when))
    name, colon, count = when.partition("#")
    if name not in commands:
        raise ConfigError(f"fault {item!r}: unknown command {name!r}; allowed: {list(commands)}")
    if colon and not (count.isdigit() and int(count) >= 1):
        raise ConfigError(f"fault {item!r}: after '#' give which occurrence, 1 or more")
    return Fault(kind, value, command=name, occurrence=int(count) if colon else 1)
