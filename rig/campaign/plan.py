"""The campaign model: what a run measures, in what order, and the plan it expands to.

A :class:`Campaign` is plain data; :func:`rig.config.campaigns.load_campaign`
reads one from TOML (every key in ``docs/campaigns.md``).

:meth:`Campaign.plan` lists the steps, in order, that a runner performs. It
is deterministic, so ``Step.index`` is a stable number a resumed run can use
to skip the steps it already stored. Build a resumed plan from the campaign
text kept in the run record, not from a file that may have been edited since.
:meth:`Campaign.step_count` is arithmetic on the pattern spec: a plan's size
is known (and a huge one refused) before any list is built.
"""

from __future__ import annotations

import itertools
import math
import random
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Literal

from sim.instruments.channels import CHANNELS

INSTRUMENTS = ("meter", "spectrometer")
ORDERS = ("as-listed", "serpentine", "random")
ON_DEVICE_ERROR = ("retry", "skip", "stop")
AFTER_RETRIES = ("skip", "stop")
PATTERN_SPECS = ("grid", "list", "single_channel", "gains")

StepKind = Literal["pattern", "dark", "reference"]
Levels = tuple[int, int, int, int]
"""Dimmer levels of the channels R, G, B, Y."""



@dataclass(frozen=True, slots=True)
class Step:
    index: int
    """Position in the plan, 0..n-1; unique, and stable for a given campaign text."""
    kind: StepKind
    levels: Levels
    repeat: int
    """Which reading of this pattern, 0..repeats-1; the repeats of a pattern are consecutive."""
    setting: tuple[tuple[str, tuple[int, ...]], ...] | None = None
    """The levels of every luminaire at this step (luminaire name, its levels in its
    channel order); None for a one-luminaire rig, whose ``levels`` are the whole truth.
    The store keeps it as JSON with the channels named (:func:`rig.store.settings.setting_json`)."""


@dataclass(frozen=True)
class GridPatterns:
    """Every combination of the channels' levels; R varies slowest, Y fastest."""

    channel_levels: tuple[tuple[int, ...], ...]

    def count(self) -> int:
        return math.prod(len(levels) for levels in self.channel_levels)

    def as_listed(self) -> list[tuple[StepKind, Levels]]:
        return [("pattern", p) for p in itertools.product(*self.channel_levels)]

    def serpentine(self) -> list[tuple[StepKind, Levels]]:
        return [("pattern", p) for p in snake_product(self.channel_levels)]


@dataclass(frozen=True)
class ListPatterns:
    patterns: tuple[Levels, ...]

    def count(self) -> int:
        return len(self.patterns)

    def as_listed(self) -> list[tuple[StepKind, Levels]]:
        return [("pattern", p) for p in self.patterns]


@dataclass(frozen=True)
class SingleChannelPatterns:
    """Each channel alone at each level, the others at 0; the dark (all 0) first if asked."""

    channels: tuple[str, ...]
    levels: tuple[int, ...]
    dark: bool

    def count(self) -> int:
        return len(self.channels) * len(self.levels) + int(self.dark)

    def _alone(self, channel: str, level: int) -> Levels:
        return tuple(level if c == channel else 0 for c in CHANNELS)  # type: ignore[return-value]

    def as_listed(self) -> list[tuple[StepKind, Levels]]:
        return self._dark() + [("pattern", self._alone(c, level))
                               for c in self.channels for level in self.levels]

    def serpentine(self) -> list[tuple[StepKind, Levels]]:
        # Up one channel, down the next: the luminaire's output never jumps
        # from the dimmest level of one channel to the brightest of the next.
        out = self._dark()
        for i, channel in enumerate(self.channels):
            levels = self.levels if i % 2 == 0 else self.levels[::-1]
            out += [("pattern", self._alone(channel, level)) for level in levels]
        return out

    def _dark(self) -> list[tuple[StepKind, Levels]]:
        return [("dark", (0, 0, 0, 0))] if self.dark else []


@dataclass(frozen=True)
class GainsPatterns:
    """Each luminaire's each channel alone at each level, every other light off; the dark
    first if asked. Its steps depend on the rig's luminaires: see
    :mod:`rig.campaign.luminaires`."""

    levels: tuple[int, ...]
    dark: bool
    lights: tuple[tuple[str, tuple[str, ...]], ...] | None = None
    """The luminaires measured (name, channels), once bound to a rig."""


Patterns = GridPatterns | ListPatterns | SingleChannelPatterns | GainsPatterns


def snake_product(axes: Sequence[Sequence[int]]) -> list[tuple[int, ...]]:
    """The product of ``axes`` in boustrophedon order (a reflected mixed-radix Gray code).

    Consecutive tuples differ in exactly one position, by one step along that
    axis: each block of the first axis runs the rest of the product forwards or
    backwards, so a block starts where the previous one ended.

    >>> snake_product([[0, 1], [5, 6, 7]])
    [(0, 5), (0, 6), (0, 7), (1, 7), (1, 6), (1, 5)]
    """
    if not axes:
        return [()]
    rest = snake_product(axes[1:])
    out: list[tuple[int, ...]] = []
    for i, value in enumerate(axes[0]):
        out += [(value, *tail) for tail in (rest if i % 2 == 0 else reversed(rest))]
    return out


def seeded_permutation(n: int, seed: int) -> list[int]:
    """A permutation of 0..n-1 that stays the same across Python versions.

    ``random.shuffle`` may change between versions; ``Random.random()`` for an
    integer seed may not (Python's documented reproducibility guarantee), so
    this is Fisher-Yates on ``random()``. A resumed run relies on it.
    """
    rng = random.Random(seed)
    order = list(range(n))
    for i in range(n - 1, 0, -1):
        j = int(rng.random() * (i + 1))
        order[i], order[j] = order[j], order[i]
    return order


@dataclass(frozen=True)
class Campaign:
    source: str
    name: str
    description: str
    instruments: tuple[str, ...]
    max_level: int
    patterns: Patterns
    order: str
    seed: int | None
    settle_s: float
    repeats: int
    warmup_s: float
    warmup_levels: Levels | None
    """Shown for ``warmup_s`` before the first step; ``None`` when there is no warm-up."""
    reference: Levels | None
    reference_every: int | None
    on_device_error: str
    retries: int
    """Retries of a failed device command (``retry`` policy only; else 0)."""
    after_retries: str | None
    """``skip`` or ``stop`` once retries are spent (``retry`` policy only)."""
    toml_text: str
    spectrometer_distance_m: float | None = None
    """On-axis distance from the luminaire to the spectroradiometer (m), when the campaign
    states it: with the photometric file's shape it makes the characterised spectral
    irradiance an absolute spectral intensity, ``I = E d^2``."""
    luminaires: tuple[str, ...] | None = None
    """On a rig of several luminaires, those that show the patterns (None: every one)."""
    others_level: int = 0
    """The level every channel of the other luminaires is held at."""
    lights: tuple[tuple[str, tuple[str, ...]], ...] | None = None
    """Every luminaire of the rig (name, channels) once bound to a rig of several
    (:func:`rig.campaign.luminaires.bind_campaign`); None: a one-luminaire plan."""

    def ordered_patterns(self) -> list[tuple[StepKind, Levels]]:
        """Patterns (and the dark) in campaign order, before references and repeats."""
        if self._alone():
            return [(kind, levels) for kind, levels, _ in self._entries()]
        if self.order == "serpentine":
            return self.patterns.serpentine()  # type: ignore[union-attr]
        listed = self.patterns.as_listed()
        if self.order == "random":
            return [listed[i] for i in seeded_permutation(len(listed), self.seed)]  # type: ignore[arg-type]
        return listed

    def _entries(self) -> list[tuple[StepKind, Levels, tuple | None]]:
        """(kind, levels, setting) in campaign order: a gains campaign's settings are its
        own (one channel of one luminaire); the others' follow from the levels."""
        if self._alone():
            from rig.campaign.luminaires import alone_entries

            return alone_entries(self)
        return [(kind, levels, None) for kind, levels in self.ordered_patterns()]

    def _alone(self) -> bool:
        """Each luminaire's channels measured alone: gains, or a characterisation (single
        channel patterns) on a rig of several luminaires."""
        return isinstance(self.patterns, GainsPatterns) or (
            self.lights is not None and isinstance(self.patterns, SingleChannelPatterns))

    def pattern_count(self) -> int:
        if self._alone():
            from rig.campaign.luminaires import alone_count

            return alone_count(self)
        return self.patterns.count()

    def plan(self) -> Iterator[Step]:
        """The steps in order. The reference, if any, is measured first, after every
        ``reference_every`` patterns (the dark counts; repeats do not), and last, so
        every pattern lies between two reference readings."""
        measured = self._entries()
        sequence: list[tuple[StepKind, Levels, tuple | None]] = []
        reference = ("reference", self.reference, None)
        if self.reference is None:
            sequence = measured
        else:
            every = self.reference_every or len(measured)
            sequence.append(reference)
            for done, pattern in enumerate(measured, start=1):
                sequence.append(pattern)
                if done % every == 0 or done == len(measured):
                    sequence.append(reference)
        if self.lights is not None:
            from rig.campaign.luminaires import step_setting

            sequence = [(kind, levels, setting or step_setting(self, levels))
                        for kind, levels, setting in sequence]
        index = 0
        for kind, levels, setting in sequence:
            for repeat in range(self.repeats):
                yield Step(index, kind, levels, repeat, setting)
                index += 1

    def step_count(self) -> int:
        return plan_size(self.pattern_count(), self.reference is not None,
                         self.reference_every, self.repeats)


def plan_size(patterns: int, reference: bool, reference_every: int | None, repeats: int) -> int:
    """Steps of a plan of ``patterns`` patterns: with a reference, one first, one after every
    ``reference_every`` patterns and one last; each reading ``repeats`` times.

    >>> plan_size(10_000, True, 500, 1)
    10021
    """
    references = 0
    if reference:
        every = reference_every or patterns
        references = 1 + -(-patterns // every)
    return (patterns + references) * repeats
