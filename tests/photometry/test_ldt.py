"""EULUMDAT files of every symmetry indicator, written from analytic distributions."""

import numpy as np
import pytest

from sim.errors import PhotometryError
from sim.photometry import parse_ldt, read_ldt, read_photometry
from tests.photometry.checks import check_against
from tests.photometry.generate import (
    C0_C180,
    C90_C270,
    ISYM_DISTRIBUTIONS,
    QUADRANT,
    ROTATIONAL,
    ldt_planes,
    ldt_text,
)

SYMMETRY = {0: "none", 1: "rotational", 2: "C0-C180", 3: "C90-C270", 4: "quadrant"}


@pytest.mark.parametrize("newline", ["\r\n", "\n"], ids=["CRLF", "LF"])
@pytest.mark.parametrize("gamma_max", [90.0, 180.0])
@pytest.mark.parametrize("isym", [0, 1, 2, 3, 4])
def test_every_isym_reads_the_analytic_distribution(isym, gamma_max, newline):
    dist = ISYM_DISTRIBUTIONS[isym]
    table = parse_ldt(ldt_text(dist, isym, newline=newline, gamma_max=gamma_max,
                               lamp_sets=((3, 2400.0),)), "gen.ldt")
    assert table.symmetry == SYMMETRY[isym]
    assert table.file_format == "EULUMDAT"
    assert table.gamma_range_deg == (0.0, gamma_max)
    check_against(table, dist)


def test_isym_3_is_stored_from_c270_through_c0_to_c90():
    text = ldt_text(C90_C270, 3)
    np.testing.assert_array_equal(ldt_planes(3, 24), list(range(18, 24)) + list(range(7)))
    table = parse_ldt(text)
    # C90 is the bright side of this distribution; a reader taking the stored planes as
    # C90 .. C270 (or mirroring them about C0-C180) would put it at C270
    at = table.interpolate([90.0, 270.0, 0.0, 180.0], 45.0)
    np.testing.assert_allclose(at, C90_C270([90.0, 270.0, 0.0, 180.0], 45.0), rtol=1e-12)
    assert at[0] > 1.2 * at[1]


def test_isym_1_with_all_c_angles_listed_stores_one_plane():
    table = parse_ldt(ldt_text(ROTATIONAL, 1, mc=24))
    check_against(table, ROTATIONAL)
    assert table.header["mc"] == 24 and table.c_deg.tolist() == [0.0, 360.0]


def test_cd_per_klm_scales_by_the_chosen_lamp_set_and_the_conversion_factor():
    sets = ((2, 1600.0), (1, 4000.0))
    text = ldt_text(C0_C180, 2, lamp_sets=sets, conversion=1.25)
    first = parse_ldt(text)
    check_against(first, C0_C180)
    second = parse_ldt(text, lamp_set=1)
    check_against(second, C0_C180, scale=4000.0 / 1600.0)
    assert [s["flux_lm"] for s in first.header["lamp_sets"]] == [1600.0, 4000.0]
    with pytest.raises(PhotometryError, match="a lamp set below 2"):
        parse_ldt(text, lamp_set=2)


def test_absolute_photometry_has_a_negative_number_of_lamps():
    table = parse_ldt(ldt_text(QUADRANT, 4, lamp_sets=((-1, 950.0),)))
    assert table.header["absolute_photometry"]
    check_against(table, QUADRANT)


def test_read_from_disk(tmp_path):
    path = tmp_path / "lamp.LDT"
    path.write_bytes(ldt_text(C0_C180, 2).encode("latin-1"))
    for table in (read_ldt(path), read_photometry(path)):
        check_against(table, C0_C180)


GOOD = ldt_text(C0_C180, 2, newline="\n")
# 1-25 header, 26 lamp sets, 27-32 set 1, 33-42 direct ratios, 43-66 C angles (Mc 24),
# 67-103 gamma angles (Ng 37), 104.. intensities (13 planes x 37)


def _replace(number, new, text=GOOD):
    lines = text.split("\n")
    lines[number - 1] = new
    return "\n".join(lines)


def _error(text, source="bad.ldt") -> PhotometryError:
    with pytest.raises(PhotometryError) as info:
        parse_ldt(text, source)
    assert str(info.value).startswith(f"{source}: line {info.value.line}: expected")
    return info.value


def test_errors_name_the_line_and_what_was_expected():
    lines = GOOD.split("\n")
    assert lines[42] == "0.0" and lines[66] == "0.0" and lines[65] == "345.0"
    cases = [
        (_replace(3, "5"), 3, "Isym between 0 and 4"),
        (_replace(3, "2.0"), 3, "an integer (Isym"),
        (_replace(4, "0"), 4, "Mc between 1 and 721"),
        (_replace(6, "1"), 6, "Ng between 2 and 361"),
        (_replace(13, "100,5"), 13, "a number (length/diameter of the luminaire"),
        (_replace(13, "100 5"), 13, "one value on its line"),
        (_replace(13, ""), 13, "found an empty line"),
        (_replace(24, "0"), 24, "a conversion factor > 0"),
        (_replace(26, "0"), 26, "a number of lamp sets between 1 and 20"),
        (_replace(29, "0"), 29, "a total luminous flux of set 1 > 0"),
        (_replace(44, "16.0"), 44, "C angle 2 = 1 x 15 = 15 degrees"),
        (_replace(5, "0", _replace(55, "181.0")), 55, "C angle 13 = 180 degrees"),
        (_replace(66, "360.0"), 66, "C angles below 360"),
        (_replace(68, "6.0"), 68, "gamma angle 2 = 1 x 5 = 5 degrees"),
        (_replace(103, "177.0", _replace(7, "0")), 103, "a last gamma angle of 90 or 180"),
        (_replace(104, "-3"), 104, "a luminous intensity >= 0"),
        (_replace(104, "inf"), 104, "a number (luminous intensity"),
        (GOOD + "1.0\n", 585, "the end of the file after the 481 luminous intensities"),
        ("\n".join(lines[:300]), 301, "luminous intensity (cd/klm) at C 75, gamma 60"),
        ("\n".join(lines[:20]), 21, "a number (height of the luminous area C270"),
        ("", 1, "a text line"),
    ]
    for text, line, expected in cases:
        error = _error(text)
        assert error.line == line, (expected, str(error))
        assert expected in str(error), str(error)


def test_isym_needs_a_matching_number_of_planes():
    text = ldt_text(QUADRANT, 4, c_step=30.0)  # Mc 12
    error = _error(_replace(4, "10", text).replace("\r\n", "\n"))
    assert error.line == 4 and "Mc a multiple of 4 for Isym 4" in str(error)


def test_non_equidistant_c_angles_must_be_symmetric_for_their_isym():
    lines = ldt_text(C0_C180, 2, newline="\n").split("\n")
    lines[4] = "0"  # Dc = 0: not equidistant
    lines[42 + 14] = "212.0"  # C210 -> C212: no longer the mirror image of C150
    error = _error("\n".join(lines))
    assert error.line == 57 and "symmetric as Isym 2 makes them" in str(error)
