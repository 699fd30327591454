"""IES LM-63 files of every symmetry case, written from analytic distributions."""

import numpy as np
import pytest

from sim.errors import PhotometryError, SimError
from sim.photometry import parse_ies, read_ies, read_photometry
from tests.photometry.checks import check_against
from tests.photometry.generate import (
    BATWING,
    C0_C180,
    C90_C270,
    CASE_DISTRIBUTIONS,
    ROTATIONAL,
    ies_text,
)

SYMMETRY_OF_CASE = {"rotational": "rotational", "quadrant": "quadrant", "C0-C180": "C0-C180",
                    "C90-C270": "C90-C270", "none": "none", "none-open": "none"}


@pytest.mark.parametrize("newline", ["\r\n", "\n"], ids=["CRLF", "LF"])
@pytest.mark.parametrize("gamma_max", [90.0, 180.0])
@pytest.mark.parametrize("case", list(CASE_DISTRIBUTIONS))
def test_every_symmetry_case_reads_the_analytic_distribution(case, gamma_max, newline):
    dist = CASE_DISTRIBUTIONS[case]
    table = parse_ies(ies_text(dist, case, newline=newline, gamma_max=gamma_max), "gen.ies")
    assert table.symmetry == SYMMETRY_OF_CASE[case]
    assert table.c_deg[0] == 0 and table.c_deg[-1] == 360
    assert table.gamma_deg[0] == 0 and table.gamma_deg[-1] == 180
    assert table.gamma_range_deg == (0.0, gamma_max)
    check_against(table, dist)


def test_the_full_grid_of_each_case():
    c15 = np.arange(0, 361, 15.0)
    for case in ("quadrant", "C0-C180", "C90-C270", "none", "none-open"):
        table = parse_ies(ies_text(CASE_DISTRIBUTIONS[case], case))
        np.testing.assert_array_equal(table.c_deg, c15, err_msg=case)
    rotational = parse_ies(ies_text(ROTATIONAL, "rotational"))
    np.testing.assert_array_equal(rotational.c_deg, [0, 360])
    np.testing.assert_array_equal(rotational.gamma_deg, list(np.arange(0, 91, 5.0)) + [180])


def test_a_mirrored_symmetry_would_show():
    """The C0-C180 and C90-C270 distributions differ where a swapped reading would."""
    table = parse_ies(ies_text(C90_C270, "C90-C270"))
    at = table.interpolate([90, 270, 0, 180], [45, 45, 45, 45])
    np.testing.assert_allclose(at, C90_C270([90, 270, 0, 180], 45.0), rtol=1e-12)
    assert at[0] > 1.2 * at[1]  # C90 is brighter than C270: not mirrored about C0-C180
    table = parse_ies(ies_text(C0_C180, "C0-C180"))
    at = table.interpolate([0, 180], [45, 45])
    assert at[0] > 1.2 * at[1]


@pytest.mark.parametrize("version", ["", "IESNA91", "IESNA:LM-63-1995"])
def test_ballast_and_ballast_lamp_factor_multiply_up_to_1995(version):
    text = ies_text(C0_C180, "C0-C180", version=version, multiplier=2.5, ballast=0.8,
                    second=0.9)
    table = parse_ies(text)
    expected = {"": "IESNA:LM-63-1986", "IESNA91": "IESNA:LM-63-1991"}.get(version, version)
    assert table.file_format == expected
    check_against(table, C0_C180)
    assert table.header["ballast_lamp_photometric_factor"] == 0.9


@pytest.mark.parametrize("version", ["IESNA:LM-63-2002", "IES:LM-63-2019"])
def test_future_use_is_read_but_not_applied_from_2002(version):
    # the generator divides by the multiplier and ballast factor only, for these versions
    table = parse_ies(ies_text(C0_C180, "C0-C180", version=version, multiplier=0.01,
                               ballast=1.1, second=0.5))
    check_against(table, C0_C180)
    assert table.header["future_use"] == 0.5


def test_relative_and_absolute_photometry_are_both_in_cd():
    absolute = parse_ies(ies_text(BATWING, "rotational", lumens=-1))
    relative = parse_ies(ies_text(BATWING, "rotational", lumens=3000.0))
    np.testing.assert_array_equal(absolute.candela, relative.candela)
    assert absolute.header["absolute_photometry"] and absolute.header["lumens_per_lamp"] is None
    assert relative.header["lumens_per_lamp"] == 3000.0
    check_against(absolute, BATWING)


def test_commas_and_one_value_per_line_are_delimiters_too():
    for separator, per_line in ((",", 5), (", ", 3), ("  ", 1)):
        text = ies_text(C0_C180, "C0-C180", separator=separator, per_line=per_line)
        check_against(parse_ies(text), C0_C180)


def test_read_from_disk_by_suffix(tmp_path):
    path = tmp_path / "lamp.IES"
    path.write_bytes(ies_text(C0_C180, "C0-C180", newline="\r\n").encode("ascii"))
    for table in (read_ies(path), read_photometry(path)):
        assert table.source == str(path)
        check_against(table, C0_C180)


def test_a_utf8_bom_and_latin1_labels_are_accepted(tmp_path):
    text = ies_text(C0_C180, "C0-C180").replace("[MANUFAC] spectral-rig tests",
                                                "[MANUFAC] Lichtbüro")
    for data in (b"\xef\xbb\xbf" + text.encode("utf-8"), text.encode("latin-1")):
        (tmp_path / "a.ies").write_bytes(data)
        table = read_ies(tmp_path / "a.ies")
        assert table.header["keywords"]["MANUFAC"] == "Lichtbüro"


def _error(text, source="bad.ies") -> PhotometryError:
    with pytest.raises(PhotometryError) as info:
        parse_ies(text, source)
    assert isinstance(info.value, SimError) and isinstance(info.value, ValueError)
    assert str(info.value).startswith(f"{source}: line {info.value.line}: expected")
    return info.value


def _lines(text):
    return text.split("\n")


GOOD = ies_text(C0_C180, "C0-C180", version="IESNA:LM-63-2002", per_line=19)
# line 1 version, 2-4 keywords, 5 TILT, 6 line 10 data, 7 line 11 data, 8 vertical angles,
# 9 horizontal angles, 10.. candela rows (19 values each)


def _replace(line_number, new, text=GOOD):
    lines = _lines(text)
    lines[line_number - 1] = new
    return "\n".join(lines)


def test_errors_name_the_line_and_what_was_expected():
    cases = [
        (_replace(1, "IESNA:LM-63-2001"), 1, "a version line"),
        (_replace(3, "LUMINAIRE without brackets"), 3, "a keyword line"),
        (_replace(5, "TILT=INCLUDE"), 5, "TILT=NONE"),
        (_replace(5, "TILT=lamp.tlt"), 5, "TILT=NONE"),
        (_replace(6, "1 -1 1 19 13 3 2 0 0 0"), 6, "photometric type 1 (type C)"),
        (_replace(6, "1 -1 1 19 13 2 2 0 0 0"), 6, "photometric type 1 (type C)"),
        (_replace(6, "1 -1 1 19 13 1 3 0 0 0"), 6, "units type"),
        (_replace(6, "1 -1 0 19 13 1 2 0 0 0"), 6, "a candela multiplier > 0"),
        (_replace(6, "1 -2 1 19 13 1 2 0 0 0"), 6, "lumens per lamp > 0, or -1"),
        (_replace(6, "1 -1 1 19.0 13 1 2 0 0 0"), 6, "an integer (number of vertical"),
        (_replace(6, "1 -1 1 1 13 1 2 0 0 0"), 6, "a number of vertical angles between 2"),
        (_replace(7, "1.0 1.0 nan"), 7, "a number (input watts)"),
        (_replace(7, "1.0 1.0 1e999"), 7, "a finite number (input watts)"),
        (_replace(7, "0 1.0 20"), 7, "a ballast factor > 0"),
        (_replace(8, " ".join(["2"] + [str(5 * k) for k in range(1, 19)])), 8,
         "a first gamma angle of 0 or 90"),
        (_replace(8, " ".join(str(5 * k) for k in range(18)) + " 100"), 8,
         "a last gamma angle of 90 or 180"),
        (_replace(8, " ".join(str(5 * k) for k in range(17)) + " 80 80"), 8,
         "gamma angles in strictly increasing order"),
        (_replace(9, " ".join(str(13 * k) for k in range(13))), 9,
         "a last horizontal angle of 0 (rotational), 90"),
        (_replace(9, "5 " + " ".join(str(15 * k) for k in range(1, 13))), 9,
         "a first horizontal angle of 0 or 90"),
        (_replace(10, _lines(GOOD)[9].replace("120.0", "-1.0", 1)), 10, "a candela value >= 0"),
        # free format: a value too many shows only at the end, where one is left over
        (_replace(11, _lines(GOOD)[10] + " 7"), 22, "the end of the file after the 247"),
        (GOOD + "END\n", 23, "the end of the file after the 247 candela values"),
        ("\n".join(_lines(GOOD)[:12]), 12, "candela value 58 of 247"),
        ("\n".join(_lines(GOOD)[:4]), 4, "a 'TILT=' line"),
        ("", 1, "a 'TILT=' line"),
    ]
    for text, line, expected in cases:
        error = _error(text)
        assert error.line == line, (expected, str(error))
        assert expected in str(error), str(error)


def test_tilt_include_is_refused_with_the_reason():
    error = _error(_replace(5, "TILT=INCLUDE"))
    assert "lamp-tilt multipliers" in str(error) and "'TILT=INCLUDE'" in str(error)


def test_type_b_is_named_in_the_refusal():
    assert "found 2 (type B)" in str(_error(_replace(6, "1 -1 1 19 13 2 2 0 0 0")))


def test_a_90_270_file_needs_its_last_angle_at_270():
    lines = _lines(ies_text(C90_C270, "C90-C270", per_line=19))
    assert lines[8].startswith("90.0 105.0") and lines[8].endswith(" 270.0")
    lines[8] = lines[8].replace("270.0", "265.0")
    error = _error("\n".join(lines))
    assert error.line == 9
    assert "270 after a first of 90" in str(error)


def test_an_unreadable_file_is_a_photometry_error(tmp_path):
    with pytest.raises(PhotometryError, match="a readable photometric file"):
        read_ies(tmp_path / "missing.ies")
    with pytest.raises(PhotometryError, match="an .ies or .ldt file"):
        read_photometry(tmp_path / "lamp.txt")
