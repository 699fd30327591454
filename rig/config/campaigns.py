"""Reading a campaign's TOML into a :class:`rig.campaign.plan.Campaign`.

A campaign is a TOML file (every key in ``docs/campaigns.md``), validated on
load: any mistake, an unknown key included, is an :class:`InputError` naming
the file, the dotted key and what is allowed, because a typo must not
silently change a lab run. A plan larger than :data:`MAX_STEPS` is refused
with its size before anything is built.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from pathlib import Path
from typing import Any

from drivers.dimmer import MAX_LEVEL
from drivers.serial_link import MAX_RETRIES
from rig.builtin import builtin_file
from rig.campaign.plan import (
    AFTER_RETRIES,
    INSTRUMENTS,
    ON_DEVICE_ERROR,
    ORDERS,
    PATTERN_SPECS,
    Campaign,
    GainsPatterns,
    GridPatterns,
    Levels,
    ListPatterns,
    Patterns,
    SingleChannelPatterns,
    plan_size,
)
from rig.config.rigs import RigConfig
from rig.config.toml import TomlSection, parse_toml, read_toml
from rig.errors import InputError
from sim.instruments.channels import CHANNELS

log = logging.getLogger(__name__)

MAX_STEPS = 10_000_000
"""The largest plan accepted: about four months at one step a second."""
_TOP_KEYS = ("name", "description", "instruments", "max_level", "patterns", "order", "seed",
             "settle_s", "repeats", "warmup_s", "warmup_levels", "reference", "reference_every",
             "on_device_error", "retries", "after_retries", "spectrometer_distance_m",
             "luminaires", "others_level")


def builtin_campaigns() -> tuple[str, ...]:
    """Names of the campaigns shipped with the package (the top-level ``campaigns/``)."""
    return tuple(sorted(p.name.removesuffix(".toml") for p in builtin_file("campaigns").iterdir()
                        if p.name.endswith(".toml")))


def load_campaign(name_or_path: str | Path) -> Campaign:
    """The campaign in a TOML file, or a built-in one by name (``rgby-grid``), validated.

    A path that exists wins over a built-in of the same name.
    """
    path = Path(name_or_path)
    if not path.exists() and str(name_or_path) in builtin_campaigns():
        text = builtin_file("campaigns", f"{name_or_path}.toml").read_text(encoding="utf-8")
        return campaign_from_toml(text, f"campaigns/{name_or_path}.toml")
    if not path.exists():
        raise InputError(f"{path}: no such file, and not a built-in campaign "
                         f"(built-in: {', '.join(builtin_campaigns())})")
    text, data = read_toml(path)
    return campaign_from_toml(text, path, data)


def campaign_from_toml(text: str, source: str | Path,
                       data: dict[str, Any] | None = None) -> Campaign:
    """Validate a campaign given as text (e.g. the copy kept in a run record); ``data`` is
    the text already parsed, when the caller has it."""
    top = TomlSection(source, parse_toml(text, source) if data is None else data)
    top.only(_TOP_KEYS)
    max_level = top.integer("max_level", 1, MAX_LEVEL, default=1000)
    patterns = _patterns(top.table("patterns"), max_level)
    order = top.choice("order", ORDERS, default="as-listed")
    gains = isinstance(patterns, GainsPatterns)
    if gains and top.has("others_level"):
        raise top.error("others_level", "not with patterns.gains: a gain is a channel alone, "
                        "every other light off")
    if order == "serpentine" and isinstance(patterns, ListPatterns):
        raise top.error("order", "'serpentine' needs patterns.grid or patterns.single_channel; "
                        "for patterns.list allowed values: 'as-listed', 'random'")
    seed = _only_with(top, "seed", order == "random", "order = 'random'",
                      lambda: top.integer("seed", 0))
    warmup_s = top.number("warmup_s", 0.0, default=0.0, unit="s")
    warmup_levels = _only_with(top, "warmup_levels", warmup_s > 0, "warmup_s > 0",
                               lambda: _levels_tuple(top, "warmup_levels", max_level))
    reference = (_levels_tuple(top, "reference", max_level) if top.has("reference") else None)
    reference_every = _only_with(top, "reference_every", reference is not None, "reference",
                                 lambda: top.integer("reference_every", 1), required=False)
    policy = top.choice("on_device_error", ON_DEVICE_ERROR, default="stop")
    retries = _only_with(top, "retries", policy == "retry", "on_device_error = 'retry'",
                         lambda: top.integer("retries", 1, MAX_RETRIES))
    after_retries = _only_with(top, "after_retries", policy == "retry",
                               "on_device_error = 'retry'",
                               lambda: top.choice("after_retries", AFTER_RETRIES, "stop"),
                               required=False)
    if policy == "retry" and after_retries is None:
        after_retries = "stop"
    repeats = top.integer("repeats", 1, default=1)
    instruments = _instruments(top)
    distance_m = _only_with(top, "spectrometer_distance_m", "spectrometer" in instruments,
                            "'spectrometer' in instruments",
                            lambda: top.number("spectrometer_distance_m", 0.0, low_open=True,
                                               unit="m"), required=False)
    if not gains:  # a gains plan's size follows from the rig: checked when bound to it
        _check_size(source, patterns.count(), reference is not None, reference_every, repeats)
    return Campaign(
        source=str(source), name=top.string("name"),
        description=top.string("description", "", non_empty=False),
        instruments=instruments, max_level=max_level, patterns=patterns, order=order,
        seed=seed, settle_s=top.number("settle_s", 0.0, unit="s"),
        repeats=repeats, warmup_s=warmup_s,
        warmup_levels=warmup_levels, reference=reference, reference_every=reference_every,
        on_device_error=policy, retries=retries or 0, after_retries=after_retries,
        toml_text=text, spectrometer_distance_m=distance_m,
        luminaires=_luminaire_names(top), others_level=top.integer("others_level", 0, max_level,
                                                                    default=0),
    )


def _check_size(source, patterns: int, reference: bool, reference_every, repeats: int) -> None:
    steps = plan_size(patterns, reference, reference_every, repeats)
    if steps > MAX_STEPS:
        raise InputError(f"{source}: the plan has {steps:,} steps ({patterns:,} "
                         f"patterns x {repeats:,} repeats, with references); at most "
                         f"{MAX_STEPS:,} are allowed: split it into several campaigns")


def _luminaire_names(top: TomlSection) -> tuple[str, ...] | None:
    if not top.has("luminaires"):
        return None
    value = top.data["luminaires"]
    if (not isinstance(value, list) or not value
            or not all(isinstance(v, str) and v for v in value) or len(set(value)) != len(value)):
        raise top.error("luminaires", f"{value!r} is not allowed; expected a non-empty list of "
                        "distinct luminaire names of the rig")
    return tuple(value)


def _only_with(top: TomlSection, key: str, applies: bool, condition: str, read,
               required: bool = True):
    """Read ``key`` that belongs with ``condition``: required (or optional) there, refused
    elsewhere, since a key that would be ignored usually means another key is wrong."""
    if not applies:
        if top.has(key):
            raise top.error(key, f"only allowed with {condition}")
        return None
    if not top.has(key):
        if required:
            raise InputError(f"{top.source}: missing key {key!r}; required with {condition}")
        return None
    return read()


def _instruments(top: TomlSection) -> tuple[str, ...]:
    value = top.data.get("instruments")
    allowed = ", ".join(map(repr, INSTRUMENTS))
    if "instruments" not in top.data:
        raise InputError(f"{top.source}: missing key 'instruments'; expected a non-empty list "
                         f"of {allowed}")
    if not isinstance(value, list) or not value:
        raise top.error("instruments", f"{value!r} is not allowed; expected a non-empty list "
                        f"of {allowed}")
    for item in value:
        if item not in INSTRUMENTS:
            raise top.error("instruments", f"{item!r} is not an instrument; allowed: {allowed}")
    if len(set(value)) != len(value):
        raise top.error("instruments", f"{value!r} names an instrument twice")
    return tuple(value)


def _patterns(section: TomlSection, max_level: int) -> Patterns:
    section.only(PATTERN_SPECS)
    given = [k for k in PATTERN_SPECS if section.has(k)]
    if len(given) != 1:
        raise InputError(
            f"{section.source}: key 'patterns': give exactly one of "
            f"{', '.join('patterns.' + k for k in PATTERN_SPECS)} (found "
            f"{', '.join(given) or 'none'})"
        )
    if given[0] == "list":
        return _pattern_list(section, max_level)
    table = section.table(given[0])
    if given[0] == "gains":
        table.only(("levels", "dark"))
        return GainsPatterns(_level_spec(table, "levels", max_level, low=1),
                             table.boolean("dark", default=True))
    if given[0] == "grid":
        table.only(("levels", *CHANNELS))
        channel_levels = []
        for channel in CHANNELS:
            if not table.has(channel) and not table.has("levels"):
                raise InputError(
                    f"{section.source}: key 'patterns.grid.{channel}': no levels for channel "
                    f"{channel}; give patterns.grid.levels (every channel) or "
                    f"patterns.grid.{channel}"
                )
            key = channel if table.has(channel) else "levels"
            channel_levels.append(_level_spec(table, key, max_level, low=0))
        return GridPatterns(tuple(channel_levels))
    table.only(("channels", "levels", "dark"))
    channels = table.data.get("channels", CHANNELS)
    # a list, not a bare 5 or "R" (tuple(5) was a TypeError, tuple("RG") two channels)
    channels = tuple(channels) if isinstance(channels, list | tuple) else None
    if (not channels or any(c not in CHANNELS for c in channels)
            or len(set(channels)) != len(channels)):
        raise table.error("channels", f"{table.data['channels']!r} is not allowed; expected a "
                          f"list of distinct channels of {', '.join(map(repr, CHANNELS))}")
    raw = table.data.get("levels")
    if raw == 0 or (isinstance(raw, list) and 0 in raw):
        raise table.error("levels", "level 0 of a channel alone is the dark; give levels "
                          f"1..{max_level} and dark = true")
    levels = _level_spec(table, "levels", max_level, low=1)
    return SingleChannelPatterns(channels, levels, table.boolean("dark", default=False))


def _pattern_list(section: TomlSection, max_level: int) -> ListPatterns:
    value = section.data["list"]
    if not isinstance(value, list) or not value:
        raise section.error("list", f"{value!r} is not allowed; expected a non-empty list of "
                            "[R, G, B, Y] level lists")
    patterns = tuple(_levels_value(section, f"list[{i}]", item, max_level)
                     for i, item in enumerate(value))
    return ListPatterns(patterns)


def _levels_tuple(section: TomlSection, key: str, max_level: int) -> Levels:
    return _levels_value(section, key, section.data[key], max_level)


def _levels_value(section: TomlSection, key: str, value, max_level: int) -> Levels:
    if (not isinstance(value, list) or len(value) != len(CHANNELS)
            or not all(_is_level(v, 0, max_level) for v in value)):
        raise section.error(key, f"{value!r} is not allowed; expected [R, G, B, Y]: four "
                            f"integer levels 0..{max_level}")
    return tuple(value)  # type: ignore[return-value]


def _is_level(value, low: int, max_level: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and low <= value <= max_level


def _level_spec(section: TomlSection, key: str, max_level: int, low: int) -> tuple[int, ...]:
    """Levels given as one integer (fixed), a list, or ``{start, stop, step}`` (stop included)."""
    value = section.data[key]
    expected = (f"an integer {low}..{max_level}, a list of distinct such integers, or "
                f"{{start, stop, step}} with {low} <= start <= stop <= {max_level}, step >= 1 "
                "and stop = start + k * step")
    if _is_level(value, low, max_level):
        return (value,)
    if isinstance(value, list) and value and all(_is_level(v, low, max_level) for v in value):
        if len(set(value)) != len(value):
            raise section.error(key, f"{value!r} repeats a level; expected {expected}")
        return tuple(value)
    if isinstance(value, dict):
        table = section.table(key)
        table.only(("start", "stop", "step"))
        start = table.integer("start", low, max_level)
        stop = table.integer("stop", start, max_level)
        step = table.integer("step", 1, default=1)
        if (stop - start) % step:
            raise table.error("stop", f"{stop} is not start + k * step ({start} + k * {step}); "
                              f"expected {expected}")
        return tuple(range(start, stop + 1, step))
    raise section.error(key, f"{value!r} is not allowed; expected {expected}")


def _rig_distance(campaign: Campaign, rig: RigConfig) -> Campaign:
    """The spectroradiometer's distance is the rig's (its geometry): a campaign run on a rig
    that states it measures at the rig's distance. A campaign that states another wins
    nothing but a warning: a campaign is a plan shared between rigs (the built-in ones state
    the virtual lab's 5 m), while the rig file describes where this lab's instrument
    stands. The run keeps both texts, and readers take the rig's
    (:func:`rig.analysis.rendering.characterisation_distance`)."""
    distance_m = rig.spectrometer_distance_m
    if distance_m is None or campaign.spectrometer_distance_m == distance_m:
        return campaign
    stated = campaign.spectrometer_distance_m
    if stated is not None:
        log.warning("%s: key 'spectrometer_distance_m' = %g m differs from rig %s, key "
                    "'spectrometer_distance_m' = %g m: the rig's geometry wins, the run is "
                    "at %g m", campaign.source, stated, rig.source, distance_m, distance_m)
    return replace(campaign, spectrometer_distance_m=distance_m)


def check_campaign_rig(campaign: Campaign, rig: RigConfig) -> Campaign:
    """Refuse a rig that lacks an instrument the campaign reads, or whose dimmers count
    levels on another scale; return the campaign bound to the rig's luminaires when it has
    several (:func:`rig.campaign.luminaires.bind_campaign`), else as it is."""
    campaign = _rig_distance(campaign, rig)
    missing = [i for i in campaign.instruments if i not in rig.instruments()]
    if missing:
        raise InputError(
            f"{campaign.source}: key 'instruments': {', '.join(missing)} not configured in rig "
            f"{rig.source} (it has: {', '.join(rig.instruments()) or 'none'})"
        )
    for lum in rig.luminaires:
        if lum.max_level != campaign.max_level:
            whose = "the dimmer" if rig.single else f"luminaire {lum.name}'s dimmer"
            raise InputError(
                f"{campaign.source}: key 'max_level': {campaign.max_level}, but {whose} of rig "
                f"{rig.source} has max_level = {lum.max_level}; levels must be on the "
                "dimmer's scale"
            )
    if rig.single:
        stated = [key for key, value in (("luminaires", campaign.luminaires),
                                         ("others_level", campaign.others_level)) if value]
        if stated:
            raise InputError(f"{campaign.source}: key {stated[0]!r}: rig {rig.source} has one "
                             "luminaire; this key is for rigs of several")
        if isinstance(campaign.patterns, GainsPatterns):
            raise InputError(f"{campaign.source}: key 'patterns.gains': rig {rig.source} has "
                             "one luminaire and no sensors to gain; use patterns.single_channel")
        return campaign
    from rig.campaign.luminaires import bind_campaign

    bound = bind_campaign(campaign, tuple((lum.name, lum.channels) for lum in rig.luminaires))
    _check_size(campaign.source, bound.pattern_count(), bound.reference is not None,
                bound.reference_every, bound.repeats)
    return bound

