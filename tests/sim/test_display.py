import colour
import numpy as np

from sim.colour.display import XYZ_to_linear_sRGB, outside_sRGB, pair_to_display

D65 = colour.xy_to_XYZ(colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"])
CMFS = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]


def test_no_chromatic_adaptation_the_sRGB_white_stays_neutral():
    rgb = XYZ_to_linear_sRGB(D65 * 0.5)
    np.testing.assert_allclose(rgb, 0.5, atol=1e-3)
    # illuminant A's light is warm: no adaptation keeps it warm (red above blue)
    A = colour.xy_to_XYZ(colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["A"])
    warm = XYZ_to_linear_sRGB(A)
    assert warm[0] > warm[1] > warm[2]


def test_spectral_colours_are_outside_and_white_inside():
    monochromatic = CMFS[[470, 520, 640]]
    assert outside_sRGB(monochromatic).tolist() == [True, True, True]
    assert not outside_sRGB(D65)
    assert outside_sRGB(np.vstack([D65, CMFS[520]])).tolist() == [False, True]


def test_a_pair_is_shown_at_one_luminance_and_only_an_outside_colour_is_clipped():
    warm = colour.xy_to_XYZ([0.40, 0.38]) * 30
    cool = colour.xy_to_XYZ([0.30, 0.31]) * 900  # its scale does not matter
    rgb, outside, linear = pair_to_display(np.array([warm, CMFS[520]]), np.array([cool, warm]))
    assert outside.tolist() == [[False, False], [True, False]]
    assert linear[0].max() == 1.0 and linear[0].min() > 0
    assert np.all((rgb >= 0) & (rgb <= 1))
    assert linear[1, 0].min() < 0 and rgb[1, 0].min() == 0.0  # clipped, and flagged above
