"""The fixtures in fixtures/photometry/: remade by the generator, and read as they should."""

from pathlib import Path

import numpy as np
import pytest

from sim.photometry import read_photometry
from tests.photometry.checks import check_against
from tests.photometry.make_fixtures import FIXTURE_DIR, FIXTURES

ROOT = Path(__file__).resolve().parents[2]


def test_the_fixture_directory_is_the_repositorys():
    assert FIXTURE_DIR == ROOT / "fixtures" / "photometry"


@pytest.mark.parametrize("name", sorted(FIXTURES))
def test_each_fixture_is_what_the_generator_writes(name):
    _, text = FIXTURES[name]
    assert (FIXTURE_DIR / name).read_bytes() == text.encode("ascii"), (
        f"{name} differs from tests/photometry/make_fixtures.py: run it to remake the file")


@pytest.mark.parametrize("name", sorted(FIXTURES))
def test_each_fixture_reads_as_its_analytic_distribution(name):
    dist, _ = FIXTURES[name]
    check_against(read_photometry(FIXTURE_DIR / name), dist)


def test_the_fixtures_cover_every_symmetry_of_both_formats():
    seen = {(read_photometry(FIXTURE_DIR / n).file_format == "EULUMDAT",
             read_photometry(FIXTURE_DIR / n).symmetry) for n in FIXTURES}
    for symmetry in ("rotational", "C0-C180", "C90-C270", "quadrant", "none"):
        assert (False, symmetry) in seen and (True, symmetry) in seen, symmetry


def test_the_virtual_lab_downlight_in_both_formats():
    ies = read_photometry(FIXTURE_DIR / "virtual-lab-downlight.ies")
    ldt = read_photometry(FIXTURE_DIR / "virtual-lab-downlight.ldt")
    for table in (ies, ldt):
        assert table.symmetry == "rotational"
        assert table.header["absolute_photometry"]
        assert table.axis_intensity_cd == pytest.approx(1000.0, rel=1e-12)
        assert table.peak_intensity_cd == pytest.approx(1000 * np.sqrt(2), rel=1e-12)
        assert table.flux_lm == pytest.approx(2000 * np.pi, rel=2e-5)
        assert table.interpolate(0.0, 100.0) == 0.0
    g = np.linspace(0, 180, 721)
    np.testing.assert_allclose(ies.interpolate(0 * g, g), ldt.interpolate(0 * g, g),
                               rtol=1e-12, atol=1e-9)
