"""Tristimulus values against colour-science (the oracle) and CIE 015 white points."""

import colour
import numpy as np
import pytest

from sim.colour.datasets import OBSERVER, illuminant_on
from sim.colour.grid import CANONICAL_GRID, SpectralGrid
from sim.colour.tristimulus import XYZ_to_xy, spectra_to_XYZ_absolute, spectra_to_XYZ_relative

SHAPE = CANONICAL_GRID.to_colour_shape()
CMFS = colour.MSDS_CMFS[OBSERVER].copy().trim(SHAPE)


def oracle_source_relative(spectrum):
    """colour-science's relative colour of a light source: R = 1 under illuminant S."""
    sd = colour.SpectralDistribution(spectrum, CANONICAL_GRID.wavelengths_nm)
    ones = colour.SpectralDistribution(np.ones(401), CANONICAL_GRID.wavelengths_nm)
    return colour.sd_to_XYZ(ones, CMFS, illuminant=sd, method="Integration")


def real_light_sources():
    names = ["4-LED Yellow", "4-LED-1 (461/526/576/624)", "Phosphor LED YAG", "HPS",
             "Incandescent", "Triphosphor FL", "Metal Halide"]
    return names, np.array([
        colour.SDS_LIGHT_SOURCES[n].copy().align(SHAPE).values for n in names
    ])


def test_relative_source_colour_matches_colour_science_on_real_spectra():
    names, spectra = real_light_sources()
    ours = spectra_to_XYZ_relative(spectra, names=names)
    oracle = np.array([oracle_source_relative(s) for s in spectra])
    np.testing.assert_allclose(ours, oracle, rtol=1e-9)


def test_relative_source_colour_matches_colour_science_on_random_spectra():
    spectra = np.random.default_rng(7).random((25, 401)) * 3
    ours = spectra_to_XYZ_relative(spectra)
    oracle = np.array([oracle_source_relative(s) for s in spectra])
    np.testing.assert_allclose(ours, oracle, rtol=1e-9)


def test_object_colour_matches_msds_to_XYZ_integration():
    checker = colour.SDS_COLOURCHECKERS["BabelColor Average"]
    reflectance = np.array([sd.copy().align(SHAPE).values for sd in checker.values()])
    D65 = colour.SDS_ILLUMINANTS["D65"].copy().align(SHAPE)
    ours = spectra_to_XYZ_relative(D65.values, reflectance=reflectance)
    msds = colour.MultiSpectralDistributions(reflectance.T, CANONICAL_GRID.wavelengths_nm)
    oracle = colour.msds_to_XYZ(msds, CMFS, D65, method="Integration")
    np.testing.assert_allclose(ours, oracle, rtol=1e-9)


def test_absolute_colour_matches_colour_science_with_k_683():
    names, spectra = real_light_sources()
    spectra = spectra * 1e-3  # W/(m^2 nm)
    ours = spectra_to_XYZ_absolute(spectra)
    oracle = np.array([
        colour.sd_to_XYZ(colour.SpectralDistribution(s, CANONICAL_GRID.wavelengths_nm), CMFS,
                         k=683.0, method="Integration")
        for s in spectra
    ])
    np.testing.assert_allclose(ours, oracle, rtol=1e-9)


def test_absolute_illuminance_of_a_monochromatic_watt_at_555_nm_is_683_lx():
    S = np.zeros(401)
    S[555 - 380] = 1.0  # 1 W/m^2 in a 1 nm band
    XYZ = spectra_to_XYZ_absolute(S)
    assert XYZ[0, 1] == pytest.approx(683.0 * colour.MSDS_CMFS[OBSERVER][555][1], rel=1e-12)


@pytest.mark.parametrize(
    "name, published",
    [("A", (109.85, 100.00, 35.58)), ("D65", (95.04, 100.00, 108.88))],
)
def test_cie_015_white_points(name, published):
    # CIE 015:2018 table: tabulated at 5 nm over 380-780 nm, to two decimals.
    grid_5nm = SpectralGrid(380, 780, 5)
    XYZ = spectra_to_XYZ_relative(illuminant_on(name, grid_5nm), grid_5nm)[0]
    np.testing.assert_array_equal(np.round(XYZ, 2), published)
    # On the canonical 1 nm grid the values agree to the second decimal within 0.02:
    XYZ_1nm = spectra_to_XYZ_relative(illuminant_on(name))[0]
    np.testing.assert_allclose(XYZ_1nm, published, atol=0.02)


def test_xy_of_equal_energy_is_near_one_third():
    xy = XYZ_to_xy(spectra_to_XYZ_relative(np.ones(401)))
    np.testing.assert_allclose(xy, [[1 / 3, 1 / 3]], atol=2e-4)
