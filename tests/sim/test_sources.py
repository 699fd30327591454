"""The reference sources, written in numpy alone, against colour-science's own."""

import colour
import numpy as np
from colour.colorimetry import planck_law
from hypothesis import given
from hypothesis import strategies as st

from sim.colour.datasets import white_XYZ
from sim.colour.sources import illuminant_A_XYZ, planck_spectrum


@given(st.floats(1000.0, 20000.0))
def test_the_planckian_spectrum_is_colour_sciences_planck_law_scaled(temperature_K):
    wavelength_nm = np.arange(360.0, 831.0, 5.0)
    expected = planck_law(wavelength_nm * 1e-9, temperature_K)
    expected = 0.01 * expected / planck_law(560e-9, temperature_K)
    np.testing.assert_allclose(planck_spectrum(wavelength_nm, temperature_K), expected,
                               rtol=1e-12)


def test_illuminant_a_is_colour_sciences_chromaticity():
    np.testing.assert_allclose(illuminant_A_XYZ(250.0), white_XYZ("A", 250.0), rtol=1e-15)
    xy = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["A"]
    XYZ = illuminant_A_XYZ(1.0)
    np.testing.assert_allclose(XYZ[:2] / XYZ.sum(), xy, rtol=1e-12)
