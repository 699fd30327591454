import itertools

import numpy as np
import pytest

from rig.report.region import Constraint, Region, region_within_class_B

LEVELS = np.array(list(itertools.product(range(100, 1001, 100), repeat=4)))
R, G, B, Y = LEVELS.T


def test_finds_the_studys_rule_planted_in_the_data():
    # agreement exactly where yellow is at 600 or more and red at 600 or less
    agree = (Y >= 600) & (R <= 600)
    region = region_within_class_B(LEVELS, np.where(agree, 1.0, 9.0))
    assert region.rule == "R <= 600 and Y >= 600"
    assert region.patterns == int(agree.sum()) == 3000
    assert region.fraction_within == 1.0
    assert region.fraction_of_patterns == pytest.approx(0.3)
    np.testing.assert_array_equal(region.contains(LEVELS), agree)


def test_tolerates_one_percent_outside_and_not_more():
    rng = np.random.default_rng(3)
    dE = np.where(G >= 300, 1.0, 20.0)
    inside = np.flatnonzero(G >= 300)
    spoiled = rng.choice(inside, size=80, replace=False)  # 1 % of 8000
    dE[spoiled] = 7.0
    region = region_within_class_B(LEVELS, dE)
    assert region.rule == "G >= 300" and region.within == 7920
    dE[rng.choice(np.setdiff1d(inside, spoiled), size=1, replace=False)] = 7.0
    assert region_within_class_B(LEVELS, dE).rule != "G >= 300"


def test_two_sided_bounds_and_the_class_B_edge_is_inclusive():
    dE = np.where((B >= 300) & (B <= 700), 6.5, 6.6)
    region = region_within_class_B(LEVELS, dE)
    assert region.constraints == (Constraint("B", 300, 700),)
    assert region.rule == "300 <= B <= 700"


def test_whole_grid_and_no_region():
    assert region_within_class_B(LEVELS, np.full(len(LEVELS), 0.5)).rule == "the whole grid"
    assert region_within_class_B(LEVELS, np.full(len(LEVELS), 7.0)) is None


def test_ties_go_to_fewer_bounds():
    dE = np.where(R <= 500, 1.0, 9.0)  # "R <= 500" and e.g. "R <= 500 and G >= 100" tie
    region = region_within_class_B(LEVELS, dE)
    assert region == Region((Constraint("R", None, 500),), 5000, 5000, 10000)
