"""Numerical stability of the colorimetry core on data real instruments produce."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from sim.colour.difference import XYZ_to_Lab, delta_E, normalise_to_Y100
from sim.colour.tristimulus import spectra_to_XYZ_absolute, spectra_to_XYZ_relative
from sim.errors import SpectrumError, UndefinedColourError

rng = np.random.default_rng(2026)
positive_spectra = arrays(
    np.float64, (3, 401), elements=st.floats(0.01, 10.0, allow_nan=False, allow_infinity=False)
)


def test_all_zero_spectrum_has_no_relative_colour_and_says_which():
    spectra = rng.random((4, 401))
    spectra[2] = 0.0
    with pytest.raises(UndefinedColourError, match="'dark'") as info:
        spectra_to_XYZ_relative(spectra, names=["a", "b", "dark", "d"])
    assert info.value.indices == (2,)


def test_all_zero_spectrum_has_an_absolute_colour_of_zero():
    np.testing.assert_array_equal(spectra_to_XYZ_absolute(np.zeros((1, 401))), [[0.0, 0.0, 0.0]])


def test_negative_noise_is_kept_not_clipped():
    S = rng.random(401) + 0.5
    noisy = S.copy()
    noisy[:30] = -0.2  # a dark-corrected, noisy blue end
    XYZ = spectra_to_XYZ_absolute(noisy)
    expected = spectra_to_XYZ_absolute(S) + spectra_to_XYZ_absolute(noisy - S)
    np.testing.assert_allclose(XYZ, expected, rtol=1e-12)
    assert XYZ[0, 2] < spectra_to_XYZ_absolute(S)[0, 2]


def test_negative_luminance_integral_is_undefined_relative_colour():
    S = -np.ones(401)
    with pytest.raises(UndefinedColourError, match="not positive"):
        spectra_to_XYZ_relative(S)


def test_cielab_near_black_uses_the_linear_segment_and_stays_finite():
    XYZ = np.array([[0.01, 0.008, 0.012], [-0.02, -0.01, 0.0], [0.0, 0.0, 0.0]])
    Lab = XYZ_to_Lab(XYZ)
    assert np.all(np.isfinite(Lab))
    # linear segment: L* = 903.3 * Y/Yn below (6/29)^3
    np.testing.assert_allclose(Lab[:, 0], 24389 / 27 * XYZ[:, 1] / 100, rtol=1e-9)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nan_or_inf_names_the_spectrum_and_the_wavelength(bad):
    spectra = rng.random((3, 401))
    spectra[1, 175] = bad
    for function in (spectra_to_XYZ_relative, spectra_to_XYZ_absolute):
        with pytest.raises(SpectrumError, match=r"'LED 2' has .* at 555 nm"):
            function(spectra, names=["LED 1", "LED 2", "LED 3"])


def test_wrong_width_is_refused_with_the_expected_shape():
    with pytest.raises(SpectrumError, match=r"expected \(N, 401\)"):
        spectra_to_XYZ_relative(np.ones((2, 400)))


@pytest.mark.parametrize("scale", [1e-12, 1e-6, 1.0, 1e6, 1e12])
def test_relative_colour_is_scale_invariant_over_24_decades(scale):
    S = rng.random((5, 401))
    np.testing.assert_allclose(
        spectra_to_XYZ_relative(S * scale), spectra_to_XYZ_relative(S), rtol=1e-12
    )


def test_float32_input_is_computed_in_float64_by_default():
    S = rng.random((5, 401)).astype(np.float32)
    XYZ = spectra_to_XYZ_relative(S)
    assert XYZ.dtype == np.float64
    np.testing.assert_allclose(XYZ, spectra_to_XYZ_relative(S.astype(np.float64)), rtol=1e-12)


def test_float32_fast_path_stays_within_1e_5_relative():
    S = rng.random((50, 401))
    fast = spectra_to_XYZ_relative(S, dtype=np.float32)
    assert fast.dtype == np.float32
    np.testing.assert_allclose(fast, spectra_to_XYZ_relative(S), rtol=1e-5)


@given(positive_spectra, st.floats(1e-12, 1e12))
def test_property_relative_XYZ_is_scale_invariant(S, scale):
    np.testing.assert_allclose(
        spectra_to_XYZ_relative(S * scale), spectra_to_XYZ_relative(S), rtol=1e-10
    )


@given(positive_spectra, positive_spectra)
def test_property_absolute_XYZ_is_additive(S1, S2):
    np.testing.assert_allclose(
        spectra_to_XYZ_absolute(S1 + S2),
        spectra_to_XYZ_absolute(S1) + spectra_to_XYZ_absolute(S2),
        rtol=1e-10,
    )


def adversarial_spectra(n: int) -> np.ndarray:
    """Spikes, single-band lines, huge dynamic range, tails, noise around zero."""
    wl = np.arange(401)
    kinds = rng.integers(0, 5, n)
    S = np.empty((n, 401))
    lines = rng.integers(0, 401, n)
    S[kinds == 0] = 0.0
    S[kinds == 0, lines[kinds == 0]] = 10.0 ** rng.uniform(-12, 12, (kinds == 0).sum())
    m = kinds == 1
    S[m] = np.exp(-((wl - lines[m, None]) / rng.uniform(0.3, 5, (m.sum(), 1))) ** 2)
    m = kinds == 2
    S[m] = 10.0 ** rng.uniform(-12, 12, (m.sum(), 401))
    m = kinds == 3
    S[m] = rng.normal(0, 1, (m.sum(), 401)) + 0.01
    m = kinds == 4
    S[m] = rng.random((m.sum(), 401)) * 10.0 ** rng.uniform(-12, 12, (m.sum(), 1))
    return S


def test_stress_1e5_adversarial_spectra_give_no_nan_for_valid_input():
    S = adversarial_spectra(100_000)
    absolute = spectra_to_XYZ_absolute(S)
    assert np.all(np.isfinite(absolute))
    valid = S @ np.ones(401) > 0  # a rough pre-filter; the exact rule is sum(S ybar) > 0
    try:
        relative = spectra_to_XYZ_relative(S[valid])
    except UndefinedColourError as error:
        keep = np.ones(valid.sum(), bool)
        keep[list(error.indices)] = False
        relative = spectra_to_XYZ_relative(S[valid][keep])
    assert np.all(np.isfinite(relative))
    assert np.all(relative[:, 1] == pytest.approx(100.0))
    Lab = XYZ_to_Lab(normalise_to_Y100(relative))
    assert np.all(np.isfinite(Lab))
    dE = delta_E(Lab, Lab[::-1], "ciede2000")
    assert np.all(np.isfinite(dE))
