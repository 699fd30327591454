"""The intensity table as a distribution: validation, flux, directions, the renderer's view."""

import numpy as np
import pytest

from sim.errors import PhotometryError
from sim.photometry import (
    IntensityTable,
    Orientation,
    PlacedLuminaire,
    axis_irradiance_to_intensity,
    c_gamma_to_direction,
    expand_symmetry,
    parse_ies,
    parse_ldt,
)
from tests.photometry.generate import (
    ASYMMETRIC,
    BATWING,
    C0_C180,
    ROTATIONAL,
    ies_text,
    ldt_text,
)


def _sphere(count=400_000, seed=5):
    """Uniform random directions over the sphere."""
    v = np.random.default_rng(seed).normal(size=(count, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_intensity_towards_directions_equals_the_angles_lookup():
    table = parse_ldt(ldt_text(ASYMMETRIC, 0))
    rng = np.random.default_rng(0)
    c, g = rng.uniform(0, 360, 1000), rng.uniform(0, 180, 1000)
    np.testing.assert_allclose(table.intensity_cd(c_gamma_to_direction(c, g)),
                               table.interpolate(c, g), rtol=1e-9, atol=1e-9)
    assert table.intensity_cd(np.zeros((2, 5, 3))).shape == (2, 5)


def test_nan_and_out_of_range_angles():
    table = parse_ies(ies_text(C0_C180, "C0-C180"))
    out = table.interpolate([np.nan, 0, np.inf, 0, 0, 720.0, -90.0],
                            [0, np.nan, 10.0, -np.inf, 95.0, 45.0, 45.0])
    assert np.isnan(out[:4]).all() and out[4] == 0.0
    np.testing.assert_allclose(out[5:], C0_C180([0.0, 270.0], 45.0), rtol=2e-3)
    assert np.isnan(table.intensity_cd([[0.0, 0.0, 0.0]])).all()


def test_flux_is_the_integral_over_the_sphere_by_monte_carlo():
    """Phi = 4 pi mean(I) over uniform directions, independent of the quadrature."""
    table = parse_ies(ies_text(ASYMMETRIC, "none"))
    estimate = 4 * np.pi * table.intensity_cd(_sphere()).mean()
    assert table.flux_lm == pytest.approx(estimate, rel=0.01)
    assert table.flux_lm == pytest.approx(ASYMMETRIC.flux_lm, rel=2e-5)


def test_a_360_plane_is_counted_once():
    """A full file with its C360 plane and one without give the same flux."""
    with_360 = parse_ies(ies_text(ASYMMETRIC, "none"))
    without = parse_ies(ies_text(ASYMMETRIC, "none-open"))
    assert with_360.flux_lm == pytest.approx(without.flux_lm, rel=1e-12)
    naive = np.radians(15) * np.radians(5) * np.sum(
        with_360.candela * np.sin(np.radians(with_360.gamma_deg)))  # every plane, 360 too
    assert naive > 1.03 * with_360.flux_lm  # the mistake it avoids (25 planes for 24)


def test_relative_intensity_and_its_flux():
    table = parse_ies(ies_text(BATWING, "rotational"))
    assert table.axis_intensity_cd == pytest.approx(1000.0)
    assert table.relative_intensity([[0, 0, -1]])[0] == pytest.approx(1.0)
    peak = table.relative_intensity(c_gamma_to_direction(0.0, 45.0))
    assert peak == pytest.approx(np.sqrt(2), rel=1e-4)  # the batwing's peak at 45 degrees
    assert table.relative_flux_sr == pytest.approx(2 * np.pi, rel=2e-5)
    density = table.angular_density(_sphere())
    assert 4 * np.pi * density.mean() == pytest.approx(1.0, rel=0.01)


def test_an_uplight_has_no_axis_to_normalise_by():
    g = np.array([0.0, 90, 135, 180])
    table = IntensityTable([0, 360], g, [[0, 0, 5, 10]] * 2, gamma_range_deg=(90.0, 180.0))
    assert table.axis_intensity_cd == 0.0
    with pytest.raises(PhotometryError, match="positive intensity on the nadir axis"):
        table.relative_intensity([[0, 0, 1]])
    assert table.intensity_cd([[0, 0, 1]])[0] == pytest.approx(10.0)
    assert table.interpolate(0.0, 89.0) == 0.0


def test_a_step_at_the_end_of_the_data_is_kept():
    """A file stopping at 90 with light at 90: that light, then nothing above."""
    g = np.array([0.0, 45.0, 90.0, 180.0])
    table = IntensityTable([0, 360], g, [[10, 10, 10, 0]] * 2, gamma_range_deg=(0.0, 90.0))
    assert table.interpolate(0.0, [89.0, 90.0, 90.0001]).tolist() == [10.0, 10.0, 0.0]
    assert table.flux_lm == pytest.approx(2 * np.pi * 10.0, rel=1e-9)


@pytest.mark.parametrize("kwargs, expected", [
    (dict(c_deg=[0, 180], gamma_deg=[0, 180], candela=[[1, 0], [1, 0]]), "C angles"),
    (dict(c_deg=[0, 360], gamma_deg=[0, 90], candela=[[1, 0], [1, 0]]), "gamma angles"),
    (dict(c_deg=[0, 360], gamma_deg=[0, 180], candela=[[1, 0]]), "candela of shape"),
    (dict(c_deg=[0, 360], gamma_deg=[0, 180], candela=[[1, -1], [1, 0]]), "intensities from"),
    (dict(c_deg=[0, 360], gamma_deg=[0, 180], candela=[[np.nan, 0], [1, 0]]),
     "intensities from"),
    (dict(c_deg=[0, 360], gamma_deg=[0, 90, 180], candela=[[1, 1, 1]] * 2,
          gamma_range_deg=(0, 90)), "zero intensity outside"),
    (dict(c_deg=[0, 360], gamma_deg=[0, 180], candela=[[1, 0]] * 2, symmetry="radial"),
     "a symmetry among"),
])
def test_a_bad_table_is_refused(kwargs, expected):
    with pytest.raises(PhotometryError, match=expected):
        IntensityTable(**kwargs)


def test_arrays_are_read_only():
    table = parse_ies(ies_text(ROTATIONAL, "rotational"))
    with pytest.raises(ValueError):
        table.candela[0, 0] = 1.0
    with pytest.raises(TypeError):
        table.header["lamps"] = 2


def test_expand_symmetry_of_the_c90_c270_planes_in_file_order():
    c = np.array([270, 315, 0, 45, 90.0])  # as EULUMDAT Isym 3 stores them
    rows = np.array([[1.0], [2], [3], [4], [5]])
    c_full, rows_full = expand_symmetry(c, rows, "C90-C270")
    assert c_full.tolist() == [0, 45, 90, 135, 180, 225, 270, 315, 360]
    assert rows_full[:, 0].tolist() == [3, 4, 5, 4, 3, 2, 1, 2, 3]


def test_placed_luminaire_follows_the_inverse_square_cosine_law():
    table = parse_ies(ies_text(ASYMMETRIC, "none"))
    o = Orientation(aim=(0.2, -0.1, -1.0), rotate_deg=25.0)
    lum = PlacedLuminaire(table, (1.0, 2.0, 3.0), o)
    rng = np.random.default_rng(4)
    points = np.column_stack([rng.uniform(-3, 5, 50), rng.uniform(-2, 6, 50), np.zeros(50)])
    normals = np.tile([0.0, 0.0, 1.0], (50, 1))
    offset = points - lum.position_m
    d = np.linalg.norm(offset, axis=1)
    local = offset @ o.matrix  # world -> local
    expected = table.intensity_cd(local) * (-offset[:, 2] / d) / d**2
    np.testing.assert_allclose(lum.illuminance_lx(points, normals), expected, rtol=1e-12)
    # directly under the aim, along the axis: E = I_axis / d^2 at normal incidence
    axis_point = lum.position_m + 2.5 * np.asarray(o.aim) / np.linalg.norm(o.aim)
    e = lum.illuminance_lx(axis_point, -np.asarray(o.aim))
    assert e == pytest.approx(table.interpolate(0.0, 0.0) / 2.5**2, rel=1e-12)
    # a surface facing away gets nothing
    assert lum.illuminance_lx(points[:1], -normals[:1])[0] == 0.0


def test_axis_irradiance_gives_the_spectral_intensity_everywhere():
    table = parse_ies(ies_text(BATWING, "rotational"))
    irradiance = np.array([0.01, 0.02, 0.04])  # W/(m^2 nm) at 1.5 m on the axis
    axis = axis_irradiance_to_intensity(irradiance, 1.5)
    np.testing.assert_allclose(axis, irradiance * 2.25)
    directions = c_gamma_to_direction([0.0, 30.0], [0.0, 45.0])
    spectral = table.relative_intensity(directions)[:, None] * axis
    np.testing.assert_allclose(spectral[0], axis, rtol=1e-12)
    np.testing.assert_allclose(spectral[1], np.sqrt(2) * axis, rtol=1e-4)
    with pytest.raises(PhotometryError, match="distance"):
        axis_irradiance_to_intensity(irradiance, 0.0)
