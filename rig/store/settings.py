"""A step's *setting* as the store keeps it: the levels of every luminaire, as JSON text.

A setting names each luminaire and each of its channels: ``{"L1": {"R": 100, "G": 0,
"B": 0, "Y": 0}, "L2": {"W": 1000}}`` (dimmer levels, integers >= 0). The store keeps
it compact with sorted keys (:func:`encode_setting`), so one setting is always one
text and two texts compare as their settings do; NULL where a run has one luminaire
(its levels are then the whole truth).

:class:`rig.campaign.plan.Step` carries a setting as level tuples in each luminaire's
channel order, without the channel names; :func:`setting_json` names them from the
rig's channel lists.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

from rig.errors import StoreError

Setting = dict[str, dict[str, int]]
"""Luminaire name -> channel name -> dimmer level."""


def _is_level(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def check_setting(setting: Any, where: str = "setting") -> Setting:
    """The setting as plain dicts, or a :class:`StoreError` saying what is wrong: a
    non-empty mapping of luminaire names to non-empty mappings of channel names to
    integer levels >= 0 (names: non-empty strings)."""
    if not isinstance(setting, Mapping) or not setting:
        raise StoreError(f"{where}: {setting!r}: expected a non-empty mapping of luminaire "
                         "name -> {channel: level}")
    checked: Setting = {}
    for luminaire, levels in setting.items():
        if not isinstance(luminaire, str) or not luminaire:
            raise StoreError(f"{where}: luminaire name {luminaire!r}: expected a non-empty "
                             "string")
        if not isinstance(levels, Mapping) or not levels:
            raise StoreError(f"{where}: luminaire {luminaire!r}: {levels!r}: expected a "
                             "non-empty mapping of channel -> level")
        for channel, level in levels.items():
            if not isinstance(channel, str) or not channel:
                raise StoreError(f"{where}: luminaire {luminaire!r}: channel name "
                                 f"{channel!r}: expected a non-empty string")
            if not _is_level(level):
                raise StoreError(f"{where}: luminaire {luminaire!r} channel {channel!r}: "
                                 f"level {level!r}: expected an integer >= 0")
        checked[luminaire] = {channel: int(level) for channel, level in levels.items()}
    return checked


def encode_setting(setting: Mapping[str, Mapping[str, int]]) -> str:
    """The stored text of a setting: compact JSON, keys sorted, levels integers."""
    return json.dumps(check_setting(setting), sort_keys=True, separators=(",", ":"))


def decode_setting(text: str | None, where: str = "setting") -> Setting | None:
    """The setting a stored text holds (None for NULL: a one-luminaire step)."""
    if text is None:
        return None
    try:
        setting = json.loads(text) if isinstance(text, str) else None
    except ValueError as error:
        raise StoreError(f"{where}: {text!r} is not JSON ({error})") from None
    return check_setting(setting, where)


def setting_json(setting: Sequence[tuple[str, Sequence[int]]] | None,
                 channels_of: Mapping[str, Sequence[str]]) -> str | None:
    """The stored text of a :attr:`rig.campaign.plan.Step.setting` (luminaire -> levels in
    its channel order), the channels named from ``channels_of`` (luminaire -> its channel
    names, in order); None stays None (a one-luminaire step)."""
    if setting is None:
        return None
    named: Setting = {}
    for luminaire, levels in setting:
        if luminaire not in channels_of:
            raise StoreError(f"setting: luminaire {luminaire!r} is not among the rig's "
                             f"luminaires ({', '.join(channels_of) or 'none'})")
        channels = tuple(channels_of[luminaire])
        if len(levels) != len(channels):
            raise StoreError(f"setting: luminaire {luminaire!r} has {len(levels)} level(s) "
                             f"{tuple(levels)!r} for its {len(channels)} channel(s) "
                             f"{', '.join(channels)}")
        if luminaire in named:
            raise StoreError(f"setting: luminaire {luminaire!r} is given twice")
        named[luminaire] = dict(zip(channels, levels, strict=True))
    return encode_setting(named)


def setting_text(setting: str | Mapping[str, Mapping[str, int]] | None,
                 where: str = "setting") -> str | None:
    """The stored text of what a caller gives as a setting: a text (checked, then
    written in the canonical form) or a mapping; None stays None."""
    if setting is None:
        return None
    if isinstance(setting, str):
        return encode_setting(decode_setting(setting, where))
    if isinstance(setting, Mapping):
        return encode_setting(check_setting(setting, where))
    raise StoreError(f"{where}: {setting!r}: expected the setting's JSON text or a mapping "
                     "luminaire -> {channel: level}")
