"""Photometric angles of directions, and the aim / rotate_deg orientation."""

import numpy as np
import pytest

from sim.errors import PhotometryError
from sim.photometry import (
    Orientation,
    aim_to_rotation,
    c_gamma_to_direction,
    direction_to_c_gamma,
)


def test_the_type_c_convention():
    directions = [[0, 0, -1], [1, 0, -1], [0, 1, -1], [-1, 0, 0], [0, -1, 0], [0, 0, 1]]
    c, g = direction_to_c_gamma(directions)
    np.testing.assert_allclose(c, [0, 0, 90, 180, 270, 0], atol=1e-12)
    np.testing.assert_allclose(g, [0, 45, 45, 90, 90, 180], atol=1e-12)


def test_round_trip_on_n_dimensional_input():
    rng = np.random.default_rng(1)
    c = rng.uniform(0, 360, (4, 5, 6))
    g = rng.uniform(1e-3, 180 - 1e-3, (4, 5, 6))
    d = c_gamma_to_direction(c, g)
    assert d.shape == (4, 5, 6, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1, rtol=1e-14)
    c2, g2 = direction_to_c_gamma(d * 3.7)  # any length
    np.testing.assert_allclose(c2, c, atol=1e-9)
    np.testing.assert_allclose(g2, g, atol=1e-9)


def test_zero_and_nan_directions_give_nan():
    c, g = direction_to_c_gamma([[0, 0, 0], [np.nan, 0, 1], [np.inf, 0, 0], [0, 0, -2]])
    assert np.isnan(c[:3]).all() and np.isnan(g[:3]).all()
    assert (c[3], g[3]) == (0.0, 0.0)
    with pytest.raises(PhotometryError, match=r"\(\.\.\., 3\)"):
        direction_to_c_gamma([1, 2])


def test_c_is_in_0_to_360():
    c, _ = direction_to_c_gamma([[1, -1e-300, 0], [1, -1e-17, 0]])
    assert np.all((c >= 0) & (c < 360))


@pytest.mark.parametrize("aim", [(0, 0, -1), (1, 0, 0), (0, -3, 0), (1, 2, -3), (0, 0, 1),
                                 (1e-9, 0, 1), (-1, 1, 0.2)])
@pytest.mark.parametrize("rotate_deg", [0.0, 30.0, -90.0, 400.0])
def test_a_rotation_that_aims_the_nadir(aim, rotate_deg):
    r = aim_to_rotation(aim, rotate_deg)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    unit = np.asarray(aim, float) / np.linalg.norm(aim)
    np.testing.assert_allclose(r @ [0, 0, -1], unit, atol=1e-9)


def test_rotate_deg_turns_c0_counterclockwise_seen_from_above():
    for angle in (0, 30, 90, 180, 270):
        o = Orientation((0, 0, -1), angle)
        a = np.radians(angle)
        np.testing.assert_allclose(o.local_to_world([1, 0, 0]), [np.cos(a), np.sin(a), 0],
                                   atol=1e-12)
        np.testing.assert_allclose(o.local_to_world([0, 1, 0]), [-np.sin(a), np.cos(a), 0],
                                   atol=1e-12)


def test_aimed_sideways_keeps_c90_where_the_smallest_rotation_puts_it():
    o = Orientation((1, 0, 0))  # a wall-washer aimed along world +X
    np.testing.assert_allclose(o.local_to_world([0, 0, -1]), [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(o.local_to_world([0, 1, 0]), [0, 1, 0], atol=1e-12)  # axis
    np.testing.assert_allclose(o.local_to_world([1, 0, 0]), [0, 0, 1], atol=1e-12)


def test_aimed_straight_up_is_a_half_turn_about_x():
    np.testing.assert_allclose(aim_to_rotation((0, 0, 1)), np.diag([1.0, -1, -1]))


def test_world_to_local_inverts_local_to_world():
    o = Orientation((0.3, -0.4, -0.8), 57.0)
    v = np.random.default_rng(2).normal(size=(10, 3))
    np.testing.assert_allclose(o.world_to_local(o.local_to_world(v)), v, atol=1e-12)


@pytest.mark.parametrize("aim", [(0, 0, 0), (np.nan, 0, 1), (1, 0)])
def test_a_bad_aim_is_refused(aim):
    with pytest.raises(PhotometryError, match="aim"):
        Orientation(aim)
    with pytest.raises(PhotometryError, match="rotate_deg"):
        aim_to_rotation((0, 0, -1), np.inf)
