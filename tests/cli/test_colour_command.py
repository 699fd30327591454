import io

import colour
import numpy as np
import pandas as pd
import pytest

from sim.colour.grid import CANONICAL_GRID

SHAPE = CANONICAL_GRID.to_colour_shape()


def write_spectra(path, columns: dict, wavelengths=None):
    wl = CANONICAL_GRID.wavelengths_nm if wavelengths is None else wavelengths
    pd.DataFrame({"wavelength_nm": wl, **columns}).to_csv(path, index=False)
    return path


def test_colour_of_cie_illuminants(tmp_path, rig):
    A = colour.SDS_ILLUMINANTS["A"].copy().align(SHAPE).values
    D65 = colour.SDS_ILLUMINANTS["D65"].copy().align(SHAPE).values
    path = write_spectra(tmp_path / "s.csv", {"A": A, "D65": D65})
    status, out, _ = rig("colour", path)
    assert status == 0
    frame = pd.read_csv(io.StringIO(out))
    assert list(frame.columns) == ["name", "X", "Y", "Z", "x", "y", "L", "a", "b"]
    assert frame["name"].tolist() == ["A", "D65"]
    np.testing.assert_allclose(frame[["X", "Y", "Z"]].iloc[0], [109.85, 100.0, 35.58], atol=0.02)
    np.testing.assert_allclose(frame[["x", "y"]].iloc[1], [0.3127, 0.3290], atol=2e-4)
    np.testing.assert_allclose(frame[["L", "a", "b"]].iloc[1], [100, 0, 0], atol=0.1)


def test_absolute_colour_gives_illuminance_in_lux(tmp_path, rig):
    S = np.zeros(401)
    S[175] = 0.01  # 10 mW/m^2 at 555 nm
    out_path = tmp_path / "out.csv"
    status, _, err = rig("colour", write_spectra(tmp_path / "s.csv", {"line": S}), "--absolute",
                         "--out", out_path)
    assert status == 0 and "1 spectra" in err
    frame = pd.read_csv(out_path)
    assert "illuminance_lx" in frame.columns
    assert frame["illuminance_lx"][0] == pytest.approx(6.83, rel=1e-3)
    assert frame["Y"][0] == frame["illuminance_lx"][0]


def test_coarse_data_are_resampled_and_held_ranges_reported(tmp_path, rig):
    wl = np.arange(400, 701, 10.0)
    path = write_spectra(tmp_path / "s.csv", {"flat": np.ones(wl.size)}, wl)
    status, out, err = rig("colour", path)
    assert status == 0
    assert "380-399 nm lies outside the measured range" in err
    assert "701-780 nm" in err


def test_white_option_changes_lab(tmp_path, rig):
    A = colour.SDS_ILLUMINANTS["A"].copy().align(SHAPE).values
    path = write_spectra(tmp_path / "s.csv", {"A": A})
    _, out, _ = rig("colour", path, "--white", "A")
    frame = pd.read_csv(io.StringIO(out))
    np.testing.assert_allclose(frame[["a", "b"]].iloc[0], [0, 0], atol=0.1)


@pytest.mark.parametrize("content, message", [
    ("nm,s1\n380,1\n381,2\n", "no 'wavelength_nm' column"),
    ("wavelength_nm,s1\n380,1\n390,2\n385,3\n", "line 4, column 'wavelength_nm': 385 nm after "
                                                "390 nm"),
    ("wavelength_nm,s1\n380,1\n390,abc\n", "line 3, column 's1': 'abc' is not a number"),
    ("wavelength_nm,s1\n380,1\n390,\n", "line 3, column 's1': '' is not a number"),
    ("wavelength_nm,s1\n380,0\n780,0\n", "relative colour is undefined for 's1'"),
    ("wavelength_nm,s1\n380,-1\n780,-2\n", "negative spectrum"),
    ("wavelength_nm,s1\n380,0\n390,0\n400,nan\n410,0\n", "'s1' has nan at 400 nm"),
    ("wavelength_nm,s1\n380,1\n385,1\n390,1\n395,1\n400,inf\n405,1\n410,1\n",
     "'s1' has inf at 400 nm"),
    ("wavelength_nm,s1\n800,1\n850,1\n900,1\n", "wholly outside the grid"),
    ("wavelength_nm,a,a\n380,1,1\n780,1,1\n", "column name(s) 'a' appear more than once"),
    ("wavelength_nm,a\n380,1\n780,1,1\n", "line 3: 3 fields, but the header has 2"),
])
def test_bad_input_exits_2_with_one_line_naming_file_and_field(tmp_path, rig, content, message):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    status, out, err = rig("colour", path)
    assert status == 2
    assert message in err
    assert str(path) in err
    assert len(err.strip().splitlines()) == 1


def test_missing_file_is_one_line_without_traceback(tmp_path, rig_process):
    status, _, err = rig_process("colour", tmp_path / "none.csv")
    assert status == 2
    assert "no such file" in err and "Traceback" not in err


def test_absolute_mode_flags_a_dark_spectrum_instead_of_failing(tmp_path, rig):
    S = np.zeros(401)
    S[175] = 0.01
    path = write_spectra(tmp_path / "s.csv", {"dark": np.zeros(401), "line": S})
    status, out, err = rig("colour", path, "--absolute")
    assert status == 0
    assert "'dark' has no luminance" in err
    frame = pd.read_csv(io.StringIO(out))
    assert frame.loc[0, "illuminance_lx"] == 0.0
    assert frame.loc[[0], ["x", "y", "L", "a", "b"]].isna().all(axis=None)
    assert frame.loc[[1], ["x", "y", "L", "a", "b"]].notna().all(axis=None)
