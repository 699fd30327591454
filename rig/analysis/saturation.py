"""Which steps of a run saturated the spectroradiometer, by channel and from which level.

Two records say it: a measurement the specbos refused as overexposed (its error code
120, stored by the runner as a failure with command :data:`OVEREXPOSED_COMMAND`, no
spectrum), and a spectrum stored ``saturated = 1`` (older versions took the flag from a
header line only the emulator wrote). A characterisation that has either cannot be
turned into a channel model: the channel's upper levels are unknown, and a model built
from the rest would call the luminaire's own light beyond it (docs/drivers.md,
"Saturation").
"""

from __future__ import annotations

from dataclasses import dataclass

from rig.store.schema import LEVEL_COLUMNS, OVEREXPOSED_COMMAND
from rig.store.store import Store
from sim.instruments.channels import CHANNELS

WHAT_TO_DO = ("move the spectroradiometer further from the luminaire (state the new "
              "spectrometer_distance_m in the rig) or put a neutral-density filter before "
              "it, then characterise again")


@dataclass(frozen=True)
class SaturatedChannel:
    """A channel's saturated steps: ``from_level`` is the lowest level that saturated."""

    channel: str
    from_level: int
    steps: int

    def describe(self) -> str:
        return f"{self.channel} from level {self.from_level} ({self.steps} step(s))"


def saturated_levels(store: Store, run_id: int) -> list[tuple[int, ...]]:
    """The levels (R, G, B, Y) of every step of ``run_id`` that saturated, in step order."""
    found: dict[tuple[int, int], tuple[int, ...]] = {}
    _, rows = store.rows(f"SELECT step_index, repeat, {', '.join(LEVEL_COLUMNS)} FROM spectra "
                         "WHERE run_id = ? AND saturated", (run_id,))
    found.update({(r[0], r[1]): tuple(int(v) for v in r[2:]) for r in rows})
    _, failed = store.rows("SELECT DISTINCT step_index, repeat FROM failures WHERE run_id = ? "
                           "AND device = 'spectrometer' AND command = ?",
                           (run_id, OVEREXPOSED_COMMAND))
    if failed:
        steps = _plan_levels(store, run_id)
        found.update({(i, r): steps[(i, r)] for i, r in failed if (i, r) in steps})
    return [found[key] for key in sorted(found)]


def saturated_channels(store: Store, run_id: int) -> list[SaturatedChannel]:
    """Per channel lit in a saturated step, the lowest such level and the count of steps.
    A step with several channels on (a grid pattern) counts for each of them."""
    levels = saturated_levels(store, run_id)
    out = []
    for c, name in enumerate(CHANNELS):
        lit = [step[c] for step in levels if step[c] > 0]
        if lit:
            out.append(SaturatedChannel(name, min(lit), len(lit)))
    return out


def saturation_summary(channels: list[SaturatedChannel]) -> str:
    """``R from level 400 (13 step(s)), G from level 700 (7 step(s))``."""
    return ", ".join(c.describe() for c in channels)


def _plan_levels(store: Store, run_id: int) -> dict[tuple[int, int], tuple[int, ...]]:
    """(step index, repeat) -> levels of the run's plan (its campaign kept in the run)."""
    from rig.config.campaigns import campaign_from_toml

    record = store.run(run_id)
    if record.run_kind != "campaign":
        return {}
    campaign = campaign_from_toml(record.campaign_toml, f"run {run_id} campaign")
    return {(s.index, s.repeat): tuple(int(v) for v in s.levels) for s in campaign.plan()}
