"""CIELAB and ΔE against colour-science and Sharma, Wu & Dalal (2005)."""

import colour
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from sim.colour.comparison import compare_XYZ, summarise
from sim.colour.datasets import white_xy, white_XYZ
from sim.colour.difference import XYZ_to_Lab, delta_E, normalise_to_Y100
from sim.errors import SpectrumError, UndefinedColourError

# Sharma, G., Wu, W., Dalal, E. N. (2005). The CIEDE2000 color-difference formula:
# implementation notes, supplementary test data, and mathematical observations.
# Color Res. Appl. 30(1), 21-30, table 1 (pairs 1, 2, 3, 7, 17).
SHARMA_2005 = [
    ((50.0000, 2.6772, -79.7751), (50.0000, 0.0000, -82.7485), 2.0425),
    ((50.0000, 3.1571, -77.2803), (50.0000, 0.0000, -82.7485), 2.8615),
    ((50.0000, 2.8361, -74.0200), (50.0000, 0.0000, -82.7485), 3.4412),
    ((50.0000, 0.0000, 0.0000), (50.0000, -1.0000, 2.0000), 2.3669),
    ((50.0000, 2.5000, 0.0000), (73.0000, 25.0000, -18.0000), 27.1492),
]

lab_arrays = arrays(np.float64, (8, 3), elements=st.floats(-100, 100, allow_nan=False))


def test_ciede2000_reproduces_sharma_2005_vectorised():
    Lab_1 = np.array([p[0] for p in SHARMA_2005])
    Lab_2 = np.array([p[1] for p in SHARMA_2005])
    np.testing.assert_allclose(
        delta_E(Lab_1, Lab_2, "ciede2000"), [p[2] for p in SHARMA_2005], atol=5e-5
    )


def test_cie1976_is_the_euclidean_distance():
    assert float(delta_E([50, 0, 0], [53, 4, 0], "cie1976")) == pytest.approx(5.0)


def test_unknown_delta_e_method_lists_the_allowed():
    with pytest.raises(ValueError, match="cie1976, ciede2000"):
        delta_E([0, 0, 0], [0, 0, 0], "cmc")


def test_lab_matches_colour_science_for_several_whites():
    XYZ = np.random.default_rng(3).random((20, 3)) * 100
    for white in ("D65", "A", "D50"):
        expected = colour.XYZ_to_Lab(XYZ / 100, white_xy(white))
        np.testing.assert_allclose(XYZ_to_Lab(XYZ, white), expected, rtol=1e-12)


def test_the_white_itself_has_L_100_and_no_chroma():
    for white in ("D65", "A", "0.3457,0.3585"):
        np.testing.assert_allclose(XYZ_to_Lab(white_XYZ(white), white), [100, 0, 0], atol=1e-9)


def test_white_given_in_absolute_units():
    np.testing.assert_allclose(XYZ_to_Lab(white_XYZ("D65", 500.0), "D65", 500.0), [100, 0, 0],
                               atol=1e-9)


def test_unknown_white_lists_the_allowed_names():
    with pytest.raises(SpectrumError, match="D65"):
        white_xy("D66")


def test_normalising_refuses_non_positive_Y():
    with pytest.raises(UndefinedColourError, match="'p2'"):
        normalise_to_Y100([[1, 2, 3], [1, 0, 1]], names=["p1", "p2"])


def test_relative_comparison_ignores_brightness_absolute_does_not():
    XYZ = np.array([[30.0, 32.0, 20.0]])
    relative = compare_XYZ(XYZ, XYZ * 3)
    absolute = compare_XYZ(XYZ, XYZ * 3, Y_n=100.0)
    assert relative.delta_E_1976[0] == pytest.approx(0.0, abs=1e-12)
    assert absolute.delta_E_1976[0] > 20


def test_summary_has_the_json_shape():
    XYZ = np.random.default_rng(4).random((50, 3)) * 50 + 10
    summary = summarise(compare_XYZ(XYZ, XYZ * [1.01, 1.0, 0.98]))
    assert summary["n"] == 50
    assert set(summary["delta_e"]) == {"cie1976", "ciede2000"}
    assert set(summary["delta_e"]["cie1976"]) == {"mean", "median", "p95", "max"}
    assert [c["name"] for c in summary["classes"]][-1] == "beyond D"
    assert sum(c["count"] for c in summary["classes"]) == 50


@given(lab_arrays, lab_arrays, st.sampled_from(["cie1976", "ciede2000"]))
def test_property_delta_e_is_symmetric_and_zero_for_identical(Lab_1, Lab_2, method):
    Lab_1[:, 0] = np.abs(Lab_1[:, 0])
    Lab_2[:, 0] = np.abs(Lab_2[:, 0])
    np.testing.assert_allclose(delta_E(Lab_1, Lab_2, method), delta_E(Lab_2, Lab_1, method),
                               rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(delta_E(Lab_1, Lab_1, method), 0.0)
