import numpy as np
import pytest

from sim.colour.tristimulus import spectra_to_XYZ_absolute
from sim.errors import SpectrumError
from sim.instruments.channel_model import ChannelModel
from sim.instruments.luminaire import DEFAULT_LUMINAIRE

rng = np.random.default_rng(11)
DARK = rng.random(401) * 1e-4


def alone(channel: int, level: int) -> np.ndarray:
    return DEFAULT_LUMINAIRE.single_channel_spectra(channel, [level])[0]


def measured(levels=(100, 400, 1000), dark=DARK):
    levels = np.array(levels)
    table = DEFAULT_LUMINAIRE.characterisation(levels)
    return {name: (levels, table[i] + dark) for i, name in enumerate(DEFAULT_LUMINAIRE.names)}


def test_measured_levels_are_reproduced_exactly():
    model = ChannelModel.from_measurements(measured(), DARK)
    for i in range(4):
        np.testing.assert_allclose(model.table[i, 400], alone(i, 400) + DARK)


def test_unmeasured_levels_interpolate_linearly_between_neighbours():
    model = ChannelModel.from_measurements(measured(), DARK)
    lo, hi = alone(0, 100) + DARK, alone(0, 400) + DARK
    np.testing.assert_allclose(model.table[0, 250], lo + (250 - 100) / 300 * (hi - lo))
    # below the lowest measured level, the lower neighbour is the dark
    np.testing.assert_allclose(model.table[0, 50], DARK + 0.5 * (lo - DARK))


def test_level_zero_is_the_dark_or_zero_without_one():
    model = ChannelModel.from_measurements(measured(), DARK)
    np.testing.assert_array_equal(model.table[:, 0], np.broadcast_to(DARK, (4, 401)))
    no_dark = ChannelModel.from_measurements(measured(dark=0.0))
    assert np.all(no_dark.table[:, 0] == 0.0)


def test_pattern_spectrum_is_the_sum_of_channels_with_the_dark_once():
    model = ChannelModel.from_measurements(measured(), DARK)
    spectrum = model.pattern_spectra([100, 400, 1000, 0])[0]
    expected = alone(0, 100) + alone(1, 400) + alone(2, 1000) + DARK
    np.testing.assert_allclose(spectrum, expected, rtol=1e-12)
    np.testing.assert_allclose(model.pattern_spectra([0, 0, 0, 0])[0], DARK)


def test_xyz_without_spectra_equals_xyz_of_the_formed_spectra():
    model = ChannelModel.from_measurements(measured(), DARK)
    levels = rng.integers(0, 1001, (500, 4))
    np.testing.assert_allclose(
        model.pattern_XYZ(levels), spectra_to_XYZ_absolute(model.pattern_spectra(levels)),
        rtol=1e-11, atol=1e-12,
    )


def test_levels_above_the_highest_measured_are_refused():
    data = measured()
    data["G"] = (np.array([100, 400]), data["G"][1][:2])
    model = ChannelModel.from_measurements(data, DARK)
    assert model.highest_level.tolist() == [1000, 400, 1000, 1000]
    with pytest.raises(SpectrumError, match="channel G level 500 is outside the characterised "
                                            "0..400"):
        model.pattern_XYZ([[0, 400, 0, 0], [0, 500, 0, 0]])


@pytest.mark.parametrize("levels", [[[0, 0, 0]], [[0, 0, 0, -1]], [[0.5, 0, 0, 0]]])
def test_bad_levels_are_refused(levels):
    model = ChannelModel.from_measurements(measured(), DARK)
    with pytest.raises(SpectrumError):
        model.pattern_XYZ(levels)


def test_duplicate_measured_levels_are_refused():
    data = measured()
    data["R"] = (np.array([100, 100, 1000]), data["R"][1])
    with pytest.raises(SpectrumError, match="distinct"):
        ChannelModel.from_measurements(data, DARK)


def test_float32_tables_agree_to_single_precision():
    model = ChannelModel.from_measurements(measured(), DARK)
    fast = ChannelModel(model.table, dtype=np.float32)
    levels = rng.integers(0, 1001, (100, 4))
    np.testing.assert_allclose(fast.pattern_XYZ(levels), model.pattern_XYZ(levels), rtol=1e-5)
