"""sim.instruments.tuning: the model step meets its target on the tables, the metamer follows the
objective, the refusal's nearest target is reachable, Broyden corrects a linear error."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim.colour.difference import illuminance_error, relative_delta_E
from sim.instruments.channel_model import ChannelModel
from sim.instruments.luminaire import DEFAULT_LUMINAIRE
from sim.instruments.tuning import (
    Broyden,
    LevelTables,
    Tolerances,
    UnreachableTarget,
    check_reachable,
    model_step,
    target_XYZ,
)

LEVELS = np.arange(50, 1001, 50)
TABLE = DEFAULT_LUMINAIRE.characterisation(LEVELS)
MODEL = ChannelModel.from_measurements({c: (LEVELS, TABLE[i]) for i, c in enumerate("RGBY")})
TABLES = LevelTables.from_pattern_XYZ(MODEL.pattern_XYZ, MODEL.highest_level)


def test_tables_reproduce_the_channel_model():
    levels = np.random.default_rng(1).integers(0, 1001, (20, 4))
    np.testing.assert_allclose(TABLES.XYZ(levels), MODEL.pattern_XYZ(levels), rtol=1e-12)


@given(st.lists(st.integers(200, 900), min_size=4, max_size=4),
       st.sampled_from(["ra", "rf", "flux"]))
def test_the_model_step_meets_a_reachable_target_on_the_tables(levels, objective):
    X, Y, Z = TABLES.XYZ(np.array([levels]))[0]
    x, y = X / (X + Y + Z), Y / (X + Y + Z)
    step = model_step(TABLES, MODEL.pattern_spectra, Y, x, y, objective)
    target = target_XYZ(Y, x, y)
    assert relative_delta_E(step.predicted_XYZ, target) <= 0.25
    assert abs(illuminance_error(step.predicted_XYZ, target)) <= 0.005
    assert all(0 <= v <= 1000 for v in step.levels)


def test_each_objective_picks_its_own_metamer():
    steps = {o: model_step(TABLES, MODEL.pattern_spectra, 400, 0.40, 0.39, o)
             for o in ("ra", "rf", "flux")}
    assert len({s.levels for s in steps.values()}) == 3
    flux = {o: MODEL.pattern_spectra([s.levels])[0].sum() for o, s in steps.items()}
    assert flux["flux"] == min(flux.values())


@pytest.mark.parametrize("target", [(5000, 0.40, 0.39), (100, 0.05, 0.20), (100, 0.45, 0.10)])
def test_an_unreachable_target_names_a_reachable_one(target):
    with pytest.raises(UnreachableTarget) as refused:
        check_reachable(TABLES, *target)
    E, x, y = refused.value.nearest
    check_reachable(TABLES, E, x, y)  # does not raise
    model_step(TABLES, MODEL.pattern_spectra, E, x, y, "flux")


def test_broyden_corrects_a_luminaire_brighter_than_its_model():
    """A luminaire giving 5 % more than the tables in every channel: from the model step,
    the Newton step on the measured error lands within the tolerances."""
    tolerances = Tolerances()
    step = model_step(TABLES, MODEL.pattern_spectra, 400, 0.40, 0.39)
    target = target_XYZ(400, 0.40, 0.39)

    def luminaire(levels):
        return TABLES.dark_XYZ + 1.05 * (TABLES.XYZ(np.array([levels]))[0] - TABLES.dark_XYZ)

    broyden = Broyden(TABLES, step.levels)
    levels = broyden.correct(step.levels, luminaire(step.levels), target, tolerances)
    assert tolerances.fit(luminaire(levels), target) <= 1.0
