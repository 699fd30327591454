from pathlib import Path

import pytest

from rig.config.virtual_lab import default_config_text, load_virtual_lab, virtual_lab_from_toml
from rig.errors import InputError
from tests.sim.test_luminaire_and_meter import f1_prime_reference


def test_builtin_parameters_load_with_a_few_percent_f1_prime():
    config = load_virtual_lab()
    assert [c.name for c in config.luminaire.channels] == ["R", "G", "B", "Y"]
    # f1' of the TOML's Y filter (V(l) shifted by -0.8 nm, tilted 0.12 per 100 nm), from
    # colour-science's V(l) and illuminant A: 2.63 %, as the TOML's comment says
    expected = f1_prime_reference(-0.8, 0.12)
    assert expected == pytest.approx(0.02635, abs=5e-5)
    assert config.meter.f1_prime == pytest.approx(expected, rel=1e-9)
    assert config.spectrometer.bandwidth_nm == 4.5


@pytest.mark.parametrize("old, new, message", [
    ("seed = 20261212", "seed = -1", "key 'seed'"),
    ("bandwidth_nm = 4.5", "bandwith_nm = 4.5", "unknown key 'spectrometer.bandwith_nm'"),
    ('name = "G"', 'name = "W"', "allowed values: 'R', 'G', 'B', 'Y'"),
    ("filter_shift_nm = [0.8, -0.8, 0.3]", "filter_shift_nm = [0.8, -0.8]",
     "key 'meter.filter_shift_nm'"),
    ("noise_floor_lx = 0.1", "noise_floor_lx = -0.1", "expected a number >= 0"),
    ("distance_m = 5.0", "distance_m = 0", "key 'instruments.distance_m': 0 is not allowed; "
     "expected a number > 0 (m)"),
    ("distance_m = 5.0", "distance = 5.0", "unknown key 'instruments.distance'"),
    ('photometry = "virtual-lab-downlight.ies"', 'photometry = "downlight.txt"',
     "key 'luminaire.photometry': 'downlight.txt' is not allowed; expected an IES (.ies) or "
     "EULUMDAT (.ldt) file"),
])
def test_bad_parameters_name_the_file_and_key(old, new, message):
    text = default_config_text()
    assert old in text
    with pytest.raises(InputError, match="lab.toml") as info:
        virtual_lab_from_toml(text.replace(old, new, 1), "lab.toml")
    assert message in str(info.value)


def test_negative_wavelength_offset_is_allowed():
    text = default_config_text().replace("wavelength_offset_nm = 0.3",
                                         "wavelength_offset_nm = -0.4")
    assert virtual_lab_from_toml(text, "x.toml").spectrometer.wavelength_offset_nm == -0.4


def test_the_lab_states_its_instruments_distance_and_its_luminaires_file():
    from sim.photometry import read_photometry

    config = load_virtual_lab()
    assert config.distance_m == 5.0
    table = read_photometry(config.photometry_path())
    assert table.axis_intensity_cd == pytest.approx(1000.0)  # the fixture's batwing
    fixture = Path(__file__).resolve().parents[2] / "fixtures" / "photometry" / \
        "virtual-lab-downlight.ies"
    assert config.photometry_path().read_bytes() == fixture.read_bytes()


def test_a_lab_file_names_a_photometric_file_that_exists_and_reads(tmp_path):
    text = default_config_text()
    lab = tmp_path / "lab.toml"
    lab.write_text(text.replace('"virtual-lab-downlight.ies"', '"mine.ies"'))
    with pytest.raises(InputError, match="key 'luminaire.photometry': 'mine.ies': no such file "
                                         "beside the lab file, and not a built-in one "
                                         "\\(built-in: virtual-lab-downlight.ies\\)"):
        load_virtual_lab(lab)
    (tmp_path / "mine.ies").write_text("IES:LM-63-2019\nTILT=NONE\n1 -1 1\n")
    with pytest.raises(InputError, match="'mine.ies' does not load: .*mine.ies: line "):
        load_virtual_lab(lab)
    # a lab kept with a run of before issue 11 has neither key, and still loads
    old = text.split("[instruments]")[0] + "[luminaire]" + text.split("[luminaire]", 1)[1]
    old = old.replace('photometry = "virtual-lab-downlight.ies"\n', "")
    config = virtual_lab_from_toml(old, "run 1 virtual lab")
    assert (config.distance_m, config.photometry_path()) == (None, None)
