"""Campaigns on a rig of several luminaires: who shows each pattern, and the gains plan.

A campaign is written without knowing the rig; :func:`bind_campaign` gives it the rig's
luminaires (name and channels, in the rig's order), and then every step carries a
*setting*: each luminaire's levels. The campaign's ``luminaires`` (default: all) show the
pattern (R, G, B, Y, each on the channels it has), the others hold ``others_level``. A
``gains`` campaign measures each luminaire's each channel alone at each level, every other
light off: the illumination-gain matrix (docs/intelligent-lighting.md).

Binding is deterministic in the two texts a run keeps (campaign and rig), so a resumed run
plans the same steps.
"""

from __future__ import annotations

from dataclasses import replace

from rig.campaign.plan import (
    Campaign,
    GainsPatterns,
    Levels,
    SingleChannelPatterns,
    seeded_permutation,
)
from rig.errors import InputError
from sim.instruments.channels import CHANNELS

Setting = tuple[tuple[str, tuple[int, ...]], ...]


def bind_campaign(campaign: Campaign, lights: tuple[tuple[str, tuple[str, ...]], ...]
                  ) -> Campaign:
    """``campaign`` planned for a rig with ``lights`` (name, channels) — its luminaires."""
    names = [name for name, _ in lights]
    listed = campaign.luminaires or tuple(names)
    unknown = [n for n in listed if n not in names]
    if unknown:
        raise InputError(f"{campaign.source}: key 'luminaires': {', '.join(unknown)} not in the "
                         f"rig (its luminaires: {', '.join(names)})")
    patterns = campaign.patterns
    if isinstance(patterns, GainsPatterns):
        patterns = replace(patterns, lights=tuple(lt for lt in lights if lt[0] in listed))
    elif not isinstance(patterns, SingleChannelPatterns):
        odd = [f"{n} ({', '.join(c)})" for n, c in lights
               if n in listed and any(ch not in CHANNELS for ch in c)]
        if odd:
            raise InputError(f"{campaign.source}: key 'patterns': R, G, B, Y patterns cannot "
                             f"be shown by {', '.join(odd)}; leave them out of 'luminaires' "
                             "or measure them with patterns.gains")
    return replace(campaign, patterns=patterns, lights=lights, luminaires=tuple(listed))


def setting_of(lights, levels_by_name: dict[str, tuple[int, ...]]) -> Setting:
    """A setting in the rig's luminaire order."""
    return tuple((name, tuple(levels_by_name[name])) for name, _ in lights)


def on_channels(channels: tuple[str, ...], levels: Levels, rest: int = 0) -> tuple[int, ...]:
    """An R, G, B, Y pattern on a luminaire's channels (``rest`` for a channel outside it)."""
    by_channel = dict(zip(CHANNELS, levels, strict=True))
    return tuple(by_channel.get(c, rest) for c in channels)


def step_setting(campaign: Campaign, levels: Levels) -> Setting:
    """The listed luminaires at ``levels``, the others at ``others_level``."""
    shown = set(campaign.luminaires or ())
    hold = campaign.others_level
    return tuple((name, on_channels(channels, levels) if name in shown
                  else (hold,) * len(channels)) for name, channels in campaign.lights)


def alone_entries(campaign: Campaign) -> list[tuple[str, Levels, Setting | None]]:
    """(kind, levels, setting) of a campaign that measures each luminaire's channels alone
    (``patterns.gains``, and ``patterns.single_channel`` on a rig of several: a
    characterisation of each luminaire), in its order: the dark (every light off), then
    each luminaire's each channel alone at each level, the other luminaires at 0
    (``serpentine``: a channel's levels up, the next one's down; ``random``: seeded).
    ``levels`` is the R, G, B, Y pattern of the channel (zeros for one outside R, G, B, Y:
    the setting says it)."""
    patterns = campaign.patterns
    if campaign.lights is None:
        raise ValueError("this campaign plans its steps once bound to a rig")
    if isinstance(patterns, GainsPatterns):
        measured = [(name, channels) for name, channels in patterns.lights or ()]
    else:  # single_channel: its channels, on each listed luminaire that has them
        listed = set(campaign.luminaires or ())
        measured = [(name, tuple(c for c in patterns.channels if c in channels))
                    for name, channels in campaign.lights if name in listed]
    entries = []
    column = 0
    for name, channels in measured:
        for channel in channels:
            levels = patterns.levels if campaign.order != "serpentine" or column % 2 == 0 \
                else patterns.levels[::-1]
            column += 1
            for level in levels:
                setting = tuple((n, tuple(level if (n == name and c == channel) else 0
                                          for c in chans)) for n, chans in campaign.lights)
                pattern = tuple(level if c == channel else 0 for c in CHANNELS)
                entries.append(("pattern", pattern, setting))
    if campaign.order == "random":
        entries = [entries[i] for i in seeded_permutation(len(entries), campaign.seed)]
    if patterns.dark:
        dark = tuple((name, (0,) * len(channels)) for name, channels in campaign.lights)
        entries.insert(0, ("dark", (0, 0, 0, 0), dark))
    return entries


def alone_count(campaign: Campaign) -> int:
    """The patterns of :func:`alone_entries`, counted without building them."""
    patterns = campaign.patterns
    if isinstance(patterns, GainsPatterns):
        channels = sum(len(c) for _, c in patterns.lights or ())
    else:
        listed = set(campaign.luminaires or ())
        channels = sum(len([c for c in patterns.channels if c in chans])
                       for name, chans in campaign.lights if name in listed)
    return channels * len(patterns.levels) + int(patterns.dark)


def active_column(setting: dict[str, dict[str, int]]) -> tuple[str, str, int] | None:
    """The one (luminaire, channel, level) lit in a gains step's setting; None for the dark."""
    lit = [(name, channel, level) for name, levels in setting.items()
           for channel, level in levels.items() if level]
    if len(lit) > 1:
        raise ValueError(f"setting {setting}: more than one channel lit; not a gains step")
    return lit[0] if lit else None
