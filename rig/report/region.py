"""The region of the grid where simulation and measurement agree: a rule on channel levels.

The study states it as "yellow at 600 or more and red at 600 or less". Here
the rule is found from the data: every rule of the form

    lo_c <= level_c <= hi_c  for one or two channels c  (either bound may be absent)

with bounds among the grid's levels is scored by how many patterns it
covers and what fraction of them is within class B (ΔE*ab <= 6.5). The rule
chosen covers the most patterns among those with at least 99 % within B;
ties go to fewer bounds, then to the higher fraction within B, then to the
first in channel order R, G, B, Y. Counting uses 2-D prefix sums over the
level indices, so all ~2 * 10^4 rules of a 10-level grid take milliseconds.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np

from sim.colour.tolerance import CLASS_B_LIMIT
from sim.instruments.channels import CHANNELS

REQUIRED_PERCENT = 99


@dataclass(frozen=True)
class Constraint:
    channel: str
    minimum: int | None
    maximum: int | None

    def text(self) -> str:
        if self.minimum is not None and self.maximum is not None:
            return f"{self.minimum} <= {self.channel} <= {self.maximum}"
        if self.minimum is not None:
            return f"{self.channel} >= {self.minimum}"
        return f"{self.channel} <= {self.maximum}"


@dataclass(frozen=True)
class Region:
    constraints: tuple[Constraint, ...]
    """Empty: the whole grid."""
    patterns: int
    within: int
    total: int

    @property
    def rule(self) -> str:
        if not self.constraints:
            return "the whole grid"
        return " and ".join(c.text() for c in self.constraints)

    @property
    def fraction_of_patterns(self) -> float:
        return self.patterns / self.total

    @property
    def fraction_within(self) -> float:
        return self.within / self.patterns

    def contains(self, levels) -> np.ndarray:
        """(N,) bool: which of the (N, 4) R, G, B, Y levels the rule holds for."""
        levels = np.asarray(levels)
        inside = np.ones(len(levels), dtype=bool)
        for c in self.constraints:
            column = levels[:, CHANNELS.index(c.channel)]
            if c.minimum is not None:
                inside &= column >= c.minimum
            if c.maximum is not None:
                inside &= column <= c.maximum
        return inside


def _intervals(n: int) -> tuple[np.ndarray, np.ndarray]:
    """All (lo, hi) index pairs with 0 <= lo <= hi < n; (0, n - 1) means no bound."""
    lo, hi = np.triu_indices(n)
    return lo, hi


def _constraint(channel: str, values: np.ndarray, lo: int, hi: int) -> Constraint | None:
    if lo == 0 and hi == len(values) - 1:
        return None
    return Constraint(channel, int(values[lo]) if lo > 0 else None,
                      int(values[hi]) if hi < len(values) - 1 else None)


def _bounds(n: int, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return (lo > 0).astype(int) + (hi < n - 1).astype(int)


def region_within_class_B(levels, delta_E_1976, limit: float = CLASS_B_LIMIT,
                          required_percent: int = REQUIRED_PERCENT) -> Region | None:
    """The rule on one or two channels covering most patterns with >= 99 % within ``limit``.

    ``levels``: (N, 4) int R, G, B, Y of each pattern; ``delta_E_1976``: (N,).
    None when no rule (not even a single grid cell) reaches the required fraction.
    """
    levels = np.asarray(levels)
    good = np.asarray(delta_E_1976) <= limit
    values, index = zip(*(np.unique(levels[:, c], return_inverse=True)
                          for c in range(len(CHANNELS))), strict=True)
    candidates = []  # (covered, within, bounds, order, c1, c2, lo1, hi1, lo2, hi2) arrays
    for order, (c1, c2) in enumerate(combinations(range(len(CHANNELS)), 2)):
        n1, n2 = len(values[c1]), len(values[c2])
        counts = np.zeros((n1 + 1, n2 + 1), dtype=np.int64)
        hits = np.zeros((n1 + 1, n2 + 1), dtype=np.int64)
        np.add.at(counts, (index[c1] + 1, index[c2] + 1), 1)
        np.add.at(hits, (index[c1] + 1, index[c2] + 1), good.astype(np.int64))
        counts, hits = counts.cumsum(0).cumsum(1), hits.cumsum(0).cumsum(1)
        lo1, hi1 = (a[:, None] for a in _intervals(n1))
        lo2, hi2 = (a[None, :] for a in _intervals(n2))

        def box(p, lo1=lo1, hi1=hi1, lo2=lo2, hi2=hi2):
            return p[hi1 + 1, hi2 + 1] - p[lo1, hi2 + 1] - p[hi1 + 1, lo2] + p[lo1, lo2]

        covered, within = box(counts), box(hits)
        bounds = _bounds(n1, lo1, hi1) + _bounds(n2, lo2, hi2)
        shape = covered.shape
        candidates.append([a.reshape(-1) for a in (
            covered, within, bounds, np.full(shape, order), np.full(shape, c1),
            np.full(shape, c2), *np.broadcast_arrays(lo1, hi1, lo2, hi2))])
    covered, within, bounds, order, c1, c2, lo1, hi1, lo2, hi2 = (
        np.concatenate(column) for column in zip(*candidates, strict=True))
    ok = (covered > 0) & (within * 100 >= required_percent * covered)
    if not ok.any():
        return None
    fraction = np.where(covered > 0, within / np.maximum(covered, 1), 0.0)
    ranked = np.lexsort((np.arange(covered.size), -fraction, bounds, -covered))
    best = ranked[ok[ranked]][0]
    constraints = tuple(
        found for found in (
            _constraint(CHANNELS[c1[best]], values[c1[best]], lo1[best], hi1[best]),
            _constraint(CHANNELS[c2[best]], values[c2[best]], lo2[best], hi2[best]))
        if found is not None)
    return Region(constraints, int(covered[best]), int(within[best]), int(len(levels)))
