import numpy as np
import pytest

from sim.colour.grid import CANONICAL_GRID
from sim.colour.tristimulus import spectra_to_XYZ_absolute
from sim.instruments.spectroradiometer_model import SpectroradiometerModel

WL = CANONICAL_GRID.wavelengths_nm


def line(at_nm: float, irradiance: float = 0.01) -> np.ndarray:
    S = np.zeros(401)
    S[int(at_nm - 380)] = irradiance
    return S


def test_a_line_comes_out_with_the_instrument_bandwidth_and_offset():
    model = SpectroradiometerModel(bandwidth_nm=4.5, wavelength_offset_nm=1.0)
    seen = model.line_spread @ line(550)
    half = seen >= seen.max() / 2
    assert half.sum() in (4, 5)  # FWHM 4.5 nm on a 1 nm grid
    assert WL[seen.argmax()] == 549  # pixel 549 nm sees 550 nm light
    assert seen.sum() == pytest.approx(line(550).sum(), rel=1e-9)  # energy kept


def test_auto_integration_aims_at_the_target_and_respects_its_limits():
    model = SpectroradiometerModel()
    rng = np.random.default_rng(0)
    bright = model.measure(line(600, 10.0), rng)
    assert bright.integration_ms == model.min_integration_ms
    mid = model.measure(line(600, 1e-4), rng)
    assert model.min_integration_ms < mid.integration_ms < model.max_integration_ms
    assert mid.peak_counts == pytest.approx(0.8 * 65535 + model.dark_counts, rel=0.02)
    dim = model.measure(line(600, 1e-12), rng)
    assert dim.integration_ms == model.max_integration_ms


def test_saturation_is_flagged_at_a_fixed_long_integration():
    model = SpectroradiometerModel()
    result = model.measure(line(600, 1e-3), np.random.default_rng(0), integration_ms=1000.0)
    assert result.saturated and result.peak_counts == 65535
    assert not model.measure(line(600, 1e-3), np.random.default_rng(0)).saturated
    # too bright even at the shortest integration: saturated, and flagged
    assert model.measure(line(600, 10.0), np.random.default_rng(0)).saturated


def test_noise_is_relative_at_low_light_and_gives_negative_values_in_the_dark():
    model = SpectroradiometerModel()
    rng = np.random.default_rng(1)
    dark = model.measure(np.zeros(401), rng)
    assert (dark.values < 0).any() and (dark.values > 0).any()
    S = np.exp(-(((WL - 600) / 20) ** 2))
    Y = [spectra_to_XYZ_absolute(model.measure(S * scale, rng).values)[0, 1] / scale
         for scale in (1e-2, 1e-2, 1e-9, 1e-9)]
    bright_spread = abs(Y[0] - Y[1]) / Y[0]
    dim_spread = abs(Y[2] - Y[3]) / abs(Y[2])
    assert dim_spread > 10 * bright_spread


def test_same_seed_same_measurement():
    model = SpectroradiometerModel()
    S = np.exp(-(((WL - 500) / 15) ** 2)) * 1e-3
    a = model.measure(S, np.random.default_rng(42)).values
    b = model.measure(S, np.random.default_rng(42)).values
    np.testing.assert_array_equal(a, b)
