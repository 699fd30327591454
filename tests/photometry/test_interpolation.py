"""The monotone cubic interpolants: exactness, shape preservation, order, periodicity."""

import numpy as np
import pytest

from sim.errors import PhotometryError
from sim.photometry import IntensityTable, table_interpolator
from sim.photometry.interpolation import TABLE_INTERPOLATION_METHODS, pchip_slopes

CUBIC = ["Fritsch-Carlson", "Fritsch-Butland"]


def _table(c, g, values, method):
    return table_interpolator(np.asarray(c, float), np.asarray(g, float), values, method)


@pytest.mark.parametrize("method", list(TABLE_INTERPOLATION_METHODS))
def test_exact_at_the_samples(method):
    rng = np.random.default_rng(3)
    c = np.array([0, 20, 75, 90, 200, 300, 360.0])
    g = np.array([0, 10, 15, 40, 90, 140, 180.0])
    values = rng.uniform(0, 50, (7, 7))
    values[-1] = values[0]
    f = _table(c, g, values, method)
    cc, gg = np.meshgrid(c, g, indexing="ij")
    np.testing.assert_allclose(f(cc.ravel(), gg.ravel()), values.ravel(), rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("method", list(TABLE_INTERPOLATION_METHODS))
def test_a_plane_is_reproduced(method):
    """Data linear in gamma (and constant in C) come back exactly between the samples."""
    g = np.array([0, 5, 15, 30, 60, 90.0])
    values = np.tile(100 - g, (3, 1))
    f = _table([0, 180, 360], g, values, method)
    gq = np.linspace(0, 90, 997)
    np.testing.assert_allclose(f(np.full_like(gq, 77.0), gq), 100 - gq, rtol=1e-13)


@pytest.mark.parametrize("method", CUBIC)
def test_monotone_data_give_a_monotone_non_negative_curve(method):
    rng = np.random.default_rng(7)
    for _ in range(50):
        g = np.sort(np.concatenate([[0, 90], rng.uniform(0, 90, 10)]))
        values = np.sort(rng.exponential(10, g.size))[::-1].copy()
        values[-3:] = 0.0  # a cut-off: the curve must stay at 0, not dip below
        f = _table([0, 360], g, np.stack([values, values]), method)
        gq = np.linspace(0, 90, 3001)
        curve = f(np.zeros_like(gq), gq)
        assert np.all(np.diff(curve) <= 1e-12) and np.all(curve >= 0)


@pytest.mark.parametrize("method", CUBIC)
def test_no_overshoot_between_samples(method):
    """Between two samples the curve stays within their range (a step, a spike)."""
    g = np.arange(0, 91, 10.0)
    values = np.where(g < 40, 100.0, 0.0)
    values[6] = 50.0
    f = _table([0, 360], g, np.stack([values, values]), method)
    gq = np.linspace(0, 90, 1801)
    curve = f(np.zeros_like(gq), gq)
    j = np.clip(np.searchsorted(g, gq, "right") - 1, 0, g.size - 2)
    low = np.minimum(values[j], values[j + 1])
    high = np.maximum(values[j], values[j + 1])
    assert np.all(curve >= low - 1e-12) and np.all(curve <= high + 1e-12)


def test_fritsch_carlson_is_third_order_on_smooth_monotone_data():
    errors = []
    for step in (10.0, 5.0, 2.5):
        g = np.arange(0, 80 + step / 2, step)
        f = _table([0, 360], g, np.stack([np.cos(np.radians(g))] * 2), "Fritsch-Carlson")
        gq = np.linspace(20, 70, 2001)
        errors.append(np.max(np.abs(f(np.zeros_like(gq), gq) - np.cos(np.radians(gq)))))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all(ratios > 6.5), ratios  # 8 for third order


def test_periodic_in_c_across_the_seam():
    c = np.arange(0, 361, 30.0)
    g = np.array([0, 45, 90.0])
    values = 10 + np.cos(np.radians(c - 10))[:, None] * np.array([0.0, 5.0, 2.0])
    f = _table(c, g, values, "Fritsch-Carlson")
    eps = 1e-7
    left = f(np.array([360 - eps, 360 - 2 * eps]), np.array([45.0, 45.0]))
    right = f(np.array([eps, 0.0]), np.array([45.0, 45.0]))
    assert abs(left[0] - right[0]) < 1e-5
    # the slope is continuous too: one-sided differences agree
    d_left = (f(np.array([360 - eps]), np.array([45.0])) - f(np.array([360 - 1e-3]),
                                                           np.array([45.0]))) / (1e-3 - eps)
    d_right = (f(np.array([1e-3]), np.array([45.0])) - f(np.array([eps]),
                                                        np.array([45.0]))) / (1e-3 - eps)
    assert abs(d_left[0] - d_right[0]) < 1e-3


def test_pchip_slopes_match_the_formulas():
    x = np.array([0.0, 1.0, 3.0, 4.0])
    y = np.array([0.0, 1.0, 2.0, 5.0])
    d = pchip_slopes(x, y)
    # three-point slope at x=1: (h1 d0 + h0 d1)/(h0 + h1) = (2*1 + 1*0.5)/3, within 3 min(d)
    assert d[1] == pytest.approx(min(2.5 / 3, 3 * 0.5))
    fb = pchip_slopes(x, y, method="Fritsch-Butland")
    w1, w2 = 2 * 2 + 1, 2 + 2 * 1
    assert fb[1] == pytest.approx((w1 + w2) / (w1 / 1.0 + w2 / 0.5))
    # periodic: both ends get the seam's slope
    yp = np.array([1.0, 2.0, 0.5, 1.0])
    dp = pchip_slopes(x, yp, periodic=True)
    assert dp[0] == dp[-1]


def test_unknown_method_is_refused():
    with pytest.raises(PhotometryError, match="one of"):
        table_interpolator([0, 360], [0, 90], [[1, 0], [1, 0]], "spline")
    with pytest.raises(PhotometryError, match="interpolation method"):
        IntensityTable([0, 360], [0, 180], [[1, 0], [1, 0]], method="nearest")
