"""The batch Ra and Rf of sim.colour.quality against colour-science, spectrum by spectrum."""

import colour
import numpy as np
import pytest

from sim.colour.grid import CANONICAL_GRID
from sim.colour.quality import (
    CCT_Duv_to_xy,
    colour_fidelity_index_many,
    colour_rendering_index_many,
    spectrum_to_sd,
    xy_to_CCT_Duv,
)
from sim.instruments.luminaire import DEFAULT_LUMINAIRE


@pytest.fixture(scope="module")
def spectra():
    """RGBY patterns from warm to cold, and single channels (CCT far outside 1000-25000 K)."""
    levels = np.random.default_rng(7).integers(0, 1001, (24, 4))
    levels = np.vstack([levels, np.eye(4, dtype=int) * 1000])
    return DEFAULT_LUMINAIRE.spectra(levels)


def test_batch_ra_agrees_with_colour_science(spectra):
    fast = colour_rendering_index_many(spectra)
    with colour.utilities.suppress_warnings(colour_runtime_warnings=True):
        slow = np.array([colour.colour_rendering_index(spectrum_to_sd(s)) for s in spectra])
    # colour-science extends a spectrum to 360 nm with its value at 380 nm: a few 0.01
    np.testing.assert_allclose(fast, slow, atol=0.05)


def test_batch_rf_agrees_with_colour_science(spectra):
    fast = colour_fidelity_index_many(spectra[:12])
    slow = np.array([colour.colour_fidelity_index(spectrum_to_sd(s), method="ANSI/IES TM-30-18")
                     for s in spectra[:12]])
    np.testing.assert_allclose(fast, slow, atol=1e-6)


def test_published_values_of_the_fl2_illuminant():
    fl2 = colour.SDS_ILLUMINANTS["FL2"].copy().align(CANONICAL_GRID.to_colour_shape())
    assert colour_rendering_index_many(fl2.values)[0] == pytest.approx(64.23, abs=0.05)
    assert colour_fidelity_index_many(fl2.values)[0] == pytest.approx(70.12, abs=0.1)


def test_cct_duv_round_trip():
    xy = CCT_Duv_to_xy(3500, 0.002)
    CCT, Duv = xy_to_CCT_Duv(xy)
    assert CCT == pytest.approx(3500, abs=1) and Duv == pytest.approx(0.002, abs=1e-5)
