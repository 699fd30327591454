import colour
import numpy as np
import pytest

from sim.colour.grid import CANONICAL_GRID, SpectralGrid, resample_spectra
from sim.errors import SpectrumError


def test_canonical_grid_is_380_to_780_at_1_nm():
    wl = CANONICAL_GRID.wavelengths_nm
    assert wl[0] == 380 and wl[-1] == 780 and wl.size == 401
    assert np.all(np.diff(wl) == 1)


def test_grid_refuses_a_step_that_does_not_divide_the_range():
    with pytest.raises(SpectrumError, match="divide"):
        SpectralGrid(380, 780, 3)


def test_5_nm_data_are_resampled_with_sprague_like_colour_science():
    wl = np.arange(380, 781, 5.0)
    sd = colour.SDS_ILLUMINANTS["D65"].copy().align(colour.SpectralShape(380, 780, 5))
    result = resample_spectra(wl, sd.values)
    assert result.method == "sprague"
    oracle = colour.SpragueInterpolator(wl, sd.values)(CANONICAL_GRID.wavelengths_nm)
    np.testing.assert_allclose(result.values[0], oracle, rtol=1e-12)
    # measured samples are kept exactly
    np.testing.assert_allclose(result.values[0, ::5], sd.values, rtol=1e-12)


def test_non_uniform_data_use_a_cubic_spline():
    wl = np.array([380, 400, 450, 470, 560, 640, 700, 780.0])
    values = np.sin(wl / 60.0) + 2
    result = resample_spectra(wl, values)
    assert result.method == "cubic"
    np.testing.assert_allclose(result.values[0, (wl - 380).astype(int)], values, rtol=1e-12)


def test_data_on_the_grid_pass_through_unchanged():
    values = np.random.default_rng(1).random((3, 401))
    result = resample_spectra(CANONICAL_GRID.wavelengths_nm, values)
    np.testing.assert_array_equal(result.values, values)
    assert result.held_nm == ()


def test_outside_the_measured_range_the_nearest_value_is_held_and_reported():
    wl = np.arange(400, 701, 1.0)
    values = np.linspace(1, 2, wl.size)
    result = resample_spectra(wl, values)
    assert result.held_nm == ((380.0, 399.0), (701.0, 780.0))
    assert np.all(result.values[0, :20] == 1.0)
    assert np.all(result.values[0, -80:] == 2.0)
    assert np.all(result.values != 0)  # never zero-filled


def test_outside_error_refuses_a_short_range():
    with pytest.raises(SpectrumError, match="does not cover"):
        resample_spectra(np.arange(400, 701, 1.0), np.ones(301), outside="error")


@pytest.mark.parametrize("wl", [[380, 390, 390, 400], [380, 400, 390, 410], [380, np.nan, 400]])
def test_wavelengths_must_increase_strictly(wl):
    with pytest.raises(SpectrumError, match="wavelengths"):
        resample_spectra(wl, np.ones(len(wl)))


def test_unknown_method_names_the_allowed_ones():
    with pytest.raises(SpectrumError, match="sprague, cubic, linear"):
        resample_spectra([380, 780], [1, 1], method="lanczos")
