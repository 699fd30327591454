"""Campaign plans, tested by listing them: sizes, orders, references, repeats."""

from collections import Counter
from itertools import pairwise
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

from rig.campaign.plan import seeded_permutation, snake_product
from rig.config.campaigns import campaign_from_toml, check_campaign_rig, load_campaign
from rig.config.rigs import load_rig

CAMPAIGNS = Path(__file__).resolve().parents[2] / "campaigns"


def campaign(body: str, **top: str):
    head = 'name = "t"\ninstruments = ["meter"]\nsettle_s = 0\n'
    head += "".join(f"{k} = {v}\n" for k, v in top.items())
    return campaign_from_toml(head + body, "<test>")


GRID_3x2 = "[patterns.grid]\nR = [10, 20, 30]\nG = [1, 2]\nB = 0\nY = 0\n"


def single_steps_apart(a: tuple, b: tuple, axes) -> bool:
    """True when a and b differ in exactly one channel, by one position in its level list."""
    changed = [(i, x, y) for i, (x, y) in enumerate(zip(a, b, strict=True)) if x != y]
    if len(changed) != 1:
        return False
    i, x, y = changed[0]
    return abs(axes[i].index(x) - axes[i].index(y)) == 1


def test_characterize_is_every_channel_alone_at_every_level_plus_a_dark():
    c = load_campaign(CAMPAIGNS / "characterize.toml")
    steps = list(c.plan())
    assert len(steps) == 4001 == c.step_count()
    assert c.instruments == ("spectrometer",)
    assert Counter(s.kind for s in steps) == {"pattern": 4000, "dark": 1}
    assert steps[0].levels == (0, 0, 0, 0) and steps[0].kind == "dark"
    alone = {s.levels for s in steps[1:]}
    assert alone == {tuple(v if c == k else 0 for c in range(4)) for k in range(4)
                     for v in range(1, 1001)}
    # serpentine over channels: R up, G down, B up, Y down
    assert [steps[i].levels for i in (1, 1000, 1001, 2000, 2001)] == [
        (1, 0, 0, 0), (1000, 0, 0, 0), (0, 1000, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0)]


def test_rgby_grid_is_ten_thousand_patterns_with_a_reference_every_500():
    c = load_campaign(CAMPAIGNS / "rgby-grid.toml")
    steps = list(c.plan())
    patterns = [s for s in steps if s.kind == "pattern"]
    references = [i for i, s in enumerate(steps) if s.kind == "reference"]
    assert len(patterns) == 10_000 == len({s.levels for s in patterns})
    assert {v for s in patterns for v in s.levels} == set(range(100, 1001, 100))
    assert len(steps) == 10_021 == c.step_count()
    # first, after every 500 patterns, and last: 500 patterns between neighbours
    assert references[0] == 0 and references[-1] == len(steps) - 1
    assert {b - a for a, b in pairwise(references)} == {501}
    assert all(steps[i].levels == (500, 500, 500, 500) for i in references)
    axes = [list(range(100, 1001, 100))] * 4
    assert all(single_steps_apart(a.levels, b.levels, axes)
               for a, b in pairwise(patterns))
    assert (c.on_device_error, c.retries, c.after_retries) == ("retry", 3, "skip")


def test_quick_is_81_meter_patterns_and_every_campaign_fits_a_built_in_rig():
    quick = load_campaign(CAMPAIGNS / "quick.toml")
    assert len(list(quick.plan())) == 81 and quick.instruments == ("meter",)
    for path in sorted(CAMPAIGNS.glob("*.toml")):
        # gains are measured on a rig of several luminaires; the rest on the study's one
        rig = load_rig("virtual-office" if path.stem == "gains" else "virtual")
        check_campaign_rig(load_campaign(path), rig)


def test_as_listed_grid_runs_r_slowest_and_indices_count_from_zero():
    steps = list(campaign(GRID_3x2).plan())
    assert [s.levels[:2] for s in steps] == [(10, 1), (10, 2), (20, 1), (20, 2), (30, 1), (30, 2)]
    assert [s.index for s in steps] == list(range(6))


def test_repeats_are_consecutive_and_each_step_has_its_own_index():
    steps = list(campaign(GRID_3x2, repeats="3", reference="[5, 5, 5, 5]").plan())
    assert len(steps) == (6 + 2) * 3
    assert [s.repeat for s in steps[:6]] == [0, 1, 2, 0, 1, 2]
    assert len({s.levels for s in steps[:3]}) == 1
    assert [s.index for s in steps] == list(range(len(steps)))
    # a reference without reference_every brackets the whole run
    assert [s.kind for s in steps[::3]] == ["reference"] + ["pattern"] * 6 + ["reference"]


def test_reference_after_a_partial_last_block():
    c = campaign(GRID_3x2, reference="[5, 5, 5, 5]", reference_every="4")
    kinds = "".join(s.kind[0] for s in c.plan())
    assert kinds == "rppppr" + "ppr"
    assert c.step_count() == len(kinds)


def test_random_order_is_a_seeded_permutation():
    listed = [s.levels for s in campaign(GRID_3x2).plan()]
    first = [s.levels for s in campaign(GRID_3x2, order='"random"', seed="7").plan()]
    again = [s.levels for s in campaign(GRID_3x2, order='"random"', seed="7").plan()]
    other = [s.levels for s in campaign(GRID_3x2, order='"random"', seed="8").plan()]
    assert first == again and sorted(first) == sorted(listed)
    assert first != listed and other != first


def test_seeded_permutation_is_pinned():
    # A resumed run rebuilds its plan, maybe on another Python: the order must not move.
    # Random(2024).random() starts 0.4701, 0.7283: Fisher-Yates puts int(0.4701 * 10) = 4
    # last and int(0.7283 * 9) = 6 next to last.
    assert seeded_permutation(10, 2024) == [5, 9, 0, 1, 3, 7, 8, 2, 6, 4]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.integers(0, 50), min_size=1, max_size=5, unique=True),
                min_size=1, max_size=4))
def test_snake_product_neighbours_differ_by_one_step_of_one_axis(axes):
    snake = snake_product(axes)
    full = 1
    for axis in axes:
        full *= len(axis)
    assert len(snake) == len(set(snake)) == full
    assert all(single_steps_apart(a, b, axes) for a, b in pairwise(snake))


def test_single_channel_serpentine_steps_one_level_within_a_channel():
    c = campaign("[patterns.single_channel]\nchannels = ['B', 'R']\nlevels = [1, 5, 9]\n",
                 order='"serpentine"')
    assert [s.levels for s in c.plan()] == [
        (0, 0, 1, 0), (0, 0, 5, 0), (0, 0, 9, 0), (9, 0, 0, 0), (5, 0, 0, 0), (1, 0, 0, 0)]


def test_explicit_pattern_list_keeps_its_order():
    c = campaign("[patterns]\nlist = [[1, 2, 3, 4], [0, 0, 0, 1000], [1, 2, 3, 4]]\n",
                 warmup_s="60", warmup_levels="[1000, 0, 0, 0]")
    assert [s.levels for s in c.plan()] == [(1, 2, 3, 4), (0, 0, 0, 1000), (1, 2, 3, 4)]
    assert (c.warmup_s, c.warmup_levels) == (60.0, (1000, 0, 0, 0))
