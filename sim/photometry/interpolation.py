"""Interpolating a luminous intensity table I(C, gamma) between its angles.

Three methods behind one registry, :data:`TABLE_INTERPOLATION_METHODS`, and
one dispatcher, :func:`table_interpolator`:

- ``"Fritsch-Carlson"`` (the default): a monotone piecewise cubic Hermite
  interpolant in each direction, periodic in C. The slope at a sample is the
  three-point (parabolic) estimate, clipped to the region of Fritsch and
  Carlson (1980) in which each interval stays monotone: 0 where the
  neighbouring secants differ in sign (a local extremum), else at most 3
  times the smaller secant (the box 0 <= alpha, beta <= 3, as Hyman (1983)
  applies it). Between two samples the curve never leaves their range, so it
  has no overshoot and never goes negative; it is continuous with a
  continuous first derivative along each axis, and third-order accurate
  where the data are smooth and monotone.
- ``"Fritsch-Butland"``: the same Hermite form with the slope a weighted
  harmonic mean of the neighbouring secants (Fritsch and Butland 1984: the
  PCHIP of Moler, and of SciPy). Also monotone, but only second-order near
  an extremum: on a Lambertian at 5 degrees its largest error is 10 times
  the default's (``docs/photometry.md``).
- ``"Linear"``: bilinear, periodic in C; a reference, and what simple
  readers do.

At the two ends of the gamma range both cubic methods take the three-point
one-sided slope, with the same shape-preserving limits (Moler 2004).

The two-dimensional interpolant is the tensor product of the one-dimensional
ones taken in turn: each gamma row is interpolated in C at the query's C,
then those values are interpolated in gamma. The slopes are local (a sample
and its two neighbours), so only the four gamma rows around the query take
part: each query costs a 4 x 4 stencil and no loop runs over directions.

References
----------
Fritsch, F. N., & Carlson, R. E. (1980). Monotone piecewise cubic
interpolation. SIAM Journal on Numerical Analysis, 17(2), 238-246.

Hyman, J. M. (1983). Accurate monotonicity preserving cubic interpolation.
SIAM Journal on Scientific and Statistical Computing, 4(4), 645-654.

Fritsch, F. N., & Butland, J. (1984). A method for constructing local
monotone piecewise cubic interpolants. SIAM Journal on Scientific and
Statistical Computing, 5(2), 300-304.

Moler, C. (2004). Numerical Computing with MATLAB, section 3.4 (pchip).
SIAM.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "TABLE_INTERPOLATION_METHODS",
    "FritschButlandInterpolator",
    "FritschCarlsonInterpolator",
    "LinearInterpolator",
    "pchip_slopes",
    "table_interpolator",
]


def _harmonic_slope(h_left, h_right, delta_left, delta_right):
    """Fritsch-Butland slope at a sample between two secants; 0 at an extremum."""
    same_sign = delta_left * delta_right > 0
    w1 = 2.0 * h_right + h_left
    w2 = h_right + 2.0 * h_left
    safe_left = np.where(same_sign, delta_left, 1.0)
    safe_right = np.where(same_sign, delta_right, 1.0)
    return np.where(same_sign, (w1 + w2) / (w1 / safe_left + w2 / safe_right), 0.0)


def _limited_slope(h_left, h_right, delta_left, delta_right):
    """Three-point slope clipped to the Fritsch-Carlson box; 0 at an extremum."""
    same_sign = delta_left * delta_right > 0
    d = (h_right * delta_left + h_left * delta_right) / (h_left + h_right)
    limit = 3.0 * np.minimum(np.abs(delta_left), np.abs(delta_right))
    return np.where(same_sign, np.sign(d) * np.minimum(np.abs(d), limit), 0.0)


_SLOPES = {"Fritsch-Carlson": _limited_slope, "Fritsch-Butland": _harmonic_slope}


def _end_slope(h0, h1, delta0, delta1):
    """Three-point end slope with the Fritsch-Carlson shape-preserving limits."""
    total = np.where(h0 + h1 > 0, h0 + h1, 1.0)
    d = ((2.0 * h0 + h1) * delta0 - h0 * delta1) / total
    d = np.where(np.sign(d) != np.sign(delta0), 0.0, d)
    overshoot = (np.sign(delta0) != np.sign(delta1)) & (np.abs(d) > 3.0 * np.abs(delta0))
    return np.where(overshoot, 3.0 * delta0, d)


def pchip_slopes(x, y, periodic: bool = False, method: str = "Fritsch-Carlson") -> np.ndarray:
    """Slopes of the monotone cubic Hermite interpolant through ``(x, y)``.

    Parameters
    ----------
    x : array_like, (n,)
        Strictly increasing abscissae, n >= 2.
    y : array_like, (..., n)
        Ordinates on the last axis.
    periodic : bool
        When true, ``x[-1] - x[0]`` is one period and ``y[..., -1]`` repeats
        ``y[..., 0]``; the first and last nodes then get the same slope, from
        the secants on either side of the seam.
    method : str
        ``"Fritsch-Carlson"`` (three-point slope, limited) or
        ``"Fritsch-Butland"`` (harmonic mean).

    Returns
    -------
    ndarray, (..., n)
        dy/dx at each node, in units of y per unit of x.

    References
    ----------
    Fritsch & Carlson (1980); Hyman (1983); Fritsch & Butland (1984); Moler (2004).

    Examples
    --------
    >>> pchip_slopes([0.0, 1.0, 2.0], [0.0, 1.0, 2.0]).tolist()
    [1.0, 1.0, 1.0]
    >>> pchip_slopes([0.0, 1.0, 2.0], [0.0, 1.0, 0.0]).tolist()  # extremum: flat
    [2.0, 0.0, -2.0]
    >>> pchip_slopes([0.0, 1.0, 2.0, 3.0], [1.0, 0.9, 0.6, 0.1]).round(6).tolist()
    [0.0, -0.2, -0.4, -0.6]
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    h = np.diff(x)
    delta = np.diff(y, axis=-1) / h
    d = np.empty_like(y)
    if x.size == 2:  # one interval: a line, or a constant over one period
        d[...] = 0.0 if periodic else delta[..., :1]
        return d
    slope = _SLOPES[method]
    d[..., 1:-1] = slope(h[:-1], h[1:], delta[..., :-1], delta[..., 1:])
    if periodic:
        seam = slope(h[-1], h[0], delta[..., -1], delta[..., 0])
        d[..., 0] = seam
        d[..., -1] = seam
    else:
        d[..., 0] = _end_slope(h[0], h[1], delta[..., 0], delta[..., 1])
        d[..., -1] = _end_slope(h[-1], h[-2], delta[..., -1], delta[..., -2])
    return d


def _hermite(y0, y1, d0, d1, h, t):
    """Cubic Hermite on one interval of width ``h`` at local coordinate ``t`` in [0, 1]."""
    t2 = t * t
    t3 = t2 * t
    return ((2 * t3 - 3 * t2 + 1) * y0 + (t3 - 2 * t2 + t) * h * d0
            + (-2 * t3 + 3 * t2) * y1 + (t3 - t2) * h * d1)


def _interval(nodes, x):
    """Index i of the interval [nodes[i], nodes[i+1]] holding x, and the local t."""
    i = np.clip(np.searchsorted(nodes, x, side="right") - 1, 0, nodes.size - 2)
    width = nodes[i + 1] - nodes[i]
    t = np.clip((x - nodes[i]) / width, 0.0, 1.0)
    return i, t, width


class _TableInterpolator:
    """Common part: nodes C in [0, 360] (periodic), gamma over the data's range."""

    name = ""

    def __init__(self, c_deg, gamma_deg, values):
        self.c_deg = np.asarray(c_deg, dtype=np.float64)
        self.gamma_deg = np.asarray(gamma_deg, dtype=np.float64)
        self.values = np.asarray(values, dtype=np.float64)

    def __call__(self, c_deg, gamma_deg) -> np.ndarray:
        """Intensity at ``(c_deg, gamma_deg)`` (broadcast, flat); gamma must be in range."""
        raise NotImplementedError


class FritschCarlsonInterpolator(_TableInterpolator):
    """Monotone bicubic Hermite interpolation of a (C, gamma) table, periodic in C.

    Parameters
    ----------
    c_deg : array_like, (M,)
        C angles from 0 to 360 inclusive, the 360 row repeating the 0 row.
    gamma_deg : array_like, (N,)
        Gamma angles, strictly increasing, N >= 2.
    values : array_like, (M, N)
        Intensities at the samples.
    """

    name = "Fritsch-Carlson"

    def __init__(self, c_deg, gamma_deg, values):
        super().__init__(c_deg, gamma_deg, values)
        # dI/dC at every sample, one periodic monotone cubic per gamma column
        self.c_slopes = pchip_slopes(self.c_deg, self.values.T, True, self.name).T

    def __call__(self, c_deg, gamma_deg):
        c_nodes, g_nodes, y, dy = self.c_deg, self.gamma_deg, self.values, self.c_slopes
        slope = _SLOPES[self.name]
        n = g_nodes.size
        i, tc, hc = _interval(c_nodes, c_deg)
        j, tg, hg = _interval(g_nodes, gamma_deg)
        rows = np.clip(j[:, np.newaxis] + np.arange(-1, 3), 0, n - 1)  # (Q, 4)
        i2 = i[:, np.newaxis]
        g = _hermite(y[i2, rows], y[i2 + 1, rows], dy[i2, rows], dy[i2 + 1, rows],
                     hc[:, np.newaxis], tc[:, np.newaxis])  # (Q, 4): rows j-1 .. j+2 at C
        if n == 2:
            line = (g[:, 2] - g[:, 1]) / hg
            return _hermite(g[:, 1], g[:, 2], line, line, hg, tg)
        has_prev = j >= 1
        has_next = j + 2 <= n - 1
        h_prev = np.where(has_prev, g_nodes[np.maximum(j, 1)] - g_nodes[np.maximum(j - 1, 0)], 1.0)
        h_next = np.where(has_next, g_nodes[np.minimum(j + 2, n - 1)]
                          - g_nodes[np.minimum(j + 1, n - 2)], 1.0)
        delta_prev = (g[:, 1] - g[:, 0]) / h_prev
        delta = (g[:, 2] - g[:, 1]) / hg
        delta_next = (g[:, 3] - g[:, 2]) / h_next
        d0 = np.where(has_prev, slope(h_prev, hg, delta_prev, delta),
                      _end_slope(hg, h_next, delta, delta_next))
        d1 = np.where(has_next, slope(hg, h_next, delta, delta_next),
                      _end_slope(hg, h_prev, delta, delta_prev))
        return _hermite(g[:, 1], g[:, 2], d0, d1, hg, tg)


class FritschButlandInterpolator(FritschCarlsonInterpolator):
    """As :class:`FritschCarlsonInterpolator`, with harmonic-mean slopes (SciPy's PCHIP)."""

    name = "Fritsch-Butland"


class LinearInterpolator(_TableInterpolator):
    """Bilinear interpolation of a (C, gamma) table, periodic in C."""

    name = "Linear"

    def __call__(self, c_deg, gamma_deg):
        y = self.values
        i, tc, _ = _interval(self.c_deg, c_deg)
        j, tg, _ = _interval(self.gamma_deg, gamma_deg)
        low = y[i, j] + (y[i + 1, j] - y[i, j]) * tc
        high = y[i, j + 1] + (y[i + 1, j + 1] - y[i, j + 1]) * tc
        return low + (high - low) * tg


TABLE_INTERPOLATION_METHODS: dict[str, type[_TableInterpolator]] = {
    FritschCarlsonInterpolator.name: FritschCarlsonInterpolator,
    FritschButlandInterpolator.name: FritschButlandInterpolator,
    LinearInterpolator.name: LinearInterpolator,
}
"""Interpolation methods of a (C, gamma) table, by name."""


def table_interpolator(c_deg, gamma_deg, values, method: str = "Fritsch-Carlson"):
    """The interpolator of a (C, gamma) table by ``method`` (a key of the registry).

    Examples
    --------
    >>> f = table_interpolator([0, 180, 360], [0, 90], [[2, 0], [4, 0], [2, 0]], "Linear")
    >>> f(np.array([90.0]), np.array([45.0])).tolist()
    [1.5]
    """
    try:
        cls = TABLE_INTERPOLATION_METHODS[method]
    except KeyError:
        from sim.errors import PhotometryError

        raise PhotometryError("interpolation", None,
                              f"one of {sorted(TABLE_INTERPOLATION_METHODS)}",
                              repr(method)) from None
    return cls(c_deg, gamma_deg, values)
