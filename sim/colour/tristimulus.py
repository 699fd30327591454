"""Tristimulus values of many spectra at once, (N, W) in, (N, 3) out.

The integral of CIE 015:2018 (equations 7.1-7.3) taken as a sum at the grid
step, exactly colour-science's ``sd_to_XYZ(..., method="Integration")``:

- relative colour: ``XYZ = K * sum(S R cmf) dl`` with ``K = 100 / sum(S ybar) dl``,
  so a light source (R = 1) has Y = 100 and a perfect white object too;
- absolute colour: ``K = K_m = 683 lm/W``; a spectral irradiance in
  W/(m^2 nm) then gives Y as illuminance in lx (radiance gives cd/m^2).

Because ``K`` holds ``dl`` too, relative XYZ is ``100 T / T_Y(white)`` with
``T = (S R) @ cmf``: the step cancels and the work is one matrix product.

Numerical behaviour (tested in ``tests/sim/test_tristimulus_stability.py``):

- NaN or inf anywhere raises :class:`~sim.errors.SpectrumError` naming the
  spectrum and the wavelength;
- negative samples (noise of a dark-corrected measurement) are kept as they
  are: nothing is clipped;
- relative colour with ``sum(S ybar) <= 0`` raises
  :class:`~sim.errors.UndefinedColourError` naming the spectra: ``K`` has
  no value there, and no number is returned for it;
- relative colour is invariant to the scale of ``S`` (tested 1e-12 to 1e12), and
  stays finite for spectra from the subnormal range to float64's maximum: each
  spectrum is divided by its largest magnitude before the sums;
- absolute colour whose sums overflow float64 raises
  :class:`~sim.errors.SpectrumError` naming the spectra, never returns inf;
- float32 input is computed in float64 unless ``dtype=np.float32`` asks for
  the faster single-precision path (see ``docs/benchmarks.md`` for its error).
"""

from __future__ import annotations

import numpy as np

from sim.colour.datasets import K_M_LM_PER_W, cmfs_on
from sim.colour.grid import CANONICAL_GRID, SpectralGrid
from sim.errors import SpectrumError, UndefinedColourError, describe_rows


def check_spectra(spectra, grid: SpectralGrid, names=None, what: str = "spectrum") -> np.ndarray:
    """Return ``spectra`` as a (N, W) array, refusing a wrong width, NaN or inf."""
    array = np.asarray(spectra)
    if array.ndim == 1:
        array = array[np.newaxis, :]
    if array.ndim != 2 or array.shape[-1] != grid.size:
        raise SpectrumError(
            f"{what} array of shape {np.shape(spectra)}: expected (N, {grid.size}) on the grid "
            f"{grid.start_nm:g}-{grid.end_nm:g} nm step {grid.step_nm:g}"
        )
    if not np.issubdtype(array.dtype, np.floating):
        array = array.astype(np.float64)
    finite = np.isfinite(array)
    if not finite.all():
        row, col = np.argwhere(~finite)[0]
        name = repr(names[row]) if names is not None else f"#{row}"
        raise SpectrumError(
            f"{what} {name} has {array[row, col]} at {grid.wavelengths_nm[col]:g} nm: "
            "every sample must be finite"
        )
    return array


def _weighted(spectra, reflectance, grid, names, dtype):
    S = check_spectra(spectra, grid, names).astype(dtype, copy=False)
    if reflectance is None:
        return S, S
    R = check_spectra(reflectance, grid, names, what="reflectance").astype(dtype, copy=False)
    if S.shape[0] not in (1, R.shape[0]) and R.shape[0] != 1:
        raise SpectrumError(
            f"{S.shape[0]} illuminant spectra cannot pair with {R.shape[0]} reflectances"
        )
    return S, S * R


def spectra_to_XYZ_relative(
    spectra,
    grid: SpectralGrid = CANONICAL_GRID,
    *,
    reflectance=None,
    names=None,
    dtype=np.float64,
) -> np.ndarray:
    """Relative tristimulus values, Y = 100 for the source (or a perfect white).

    Parameters
    ----------
    spectra : (N, W) or (W,) spectral power S, any unit; grid on the last axis.
    grid : the grid the spectra are sampled on.
    reflectance : optional (N, W), (1, W) or (W,) spectral reflectance R of
        an object lit by ``spectra``; ``None`` for the light source itself.
    names : optional sequence of N names, used in error messages.
    dtype : ``np.float64`` (default) or ``np.float32`` for the fast path.

    Returns
    -------
    (N, 3) array of X, Y, Z on the 0-100 scale.

    References
    ----------
    CIE 015:2018 Colorimetry, 4th ed., section 7.1.

    Examples
    --------
    >>> import numpy as np
    >>> XYZ = spectra_to_XYZ_relative(np.ones(401))
    >>> np.round(XYZ, 2).tolist()
    [[100.0, 100.0, 99.99]]
    """
    S, SR = _weighted(spectra, reflectance, grid, names, dtype)
    # K cancels any scale of S: divide it out first, so the sums neither overflow nor
    # vanish for spectra near float64's limits
    scale = np.max(np.abs(S), axis=1, keepdims=True)
    scale = np.where(scale > 0, scale, 1.0)
    S, SR = S / scale, SR / scale
    cmfs = cmfs_on(grid).astype(dtype, copy=False)
    T = SR @ cmfs
    white_Y = T[:, 1] if reflectance is None else S @ cmfs[:, 1]
    bad = np.flatnonzero(~(white_Y > 0))
    if bad.size:
        raise UndefinedColourError(
            f"relative colour is undefined for {describe_rows(bad, names)}: sum(S * ybar) is "
            f"{float(white_Y[bad[0]]):.3g}, not positive (a dark, all-zero or negative "
            "spectrum); use absolute colour for it",
            bad,
        )
    return (100.0 / white_Y)[:, np.newaxis] * T


def spectra_to_XYZ_absolute(
    spectra,
    grid: SpectralGrid = CANONICAL_GRID,
    *,
    reflectance=None,
    names=None,
    dtype=np.float64,
    K_m: float = K_M_LM_PER_W,
) -> np.ndarray:
    """Absolute tristimulus values, ``K_m * sum(S R cmf) dl``.

    For a spectral irradiance in W/(m^2 nm), Y is the illuminance in lx; for a
    spectral radiance in W/(m^2 sr nm), Y is the luminance in cd/m^2. Linear
    in ``spectra``: the XYZ of a sum is the sum of the XYZ.

    Returns
    -------
    (N, 3) array in lx (or cd/m^2).

    Examples
    --------
    >>> import numpy as np
    >>> S = np.zeros(401); S[555 - 380] = 1.0   # 1 W/m^2 in the 555 nm band
    >>> round(float(spectra_to_XYZ_absolute(S)[0, 1]), 1)
    683.0
    """
    _, SR = _weighted(spectra, reflectance, grid, names, dtype)
    cmfs = cmfs_on(grid).astype(dtype, copy=False)
    with np.errstate(over="ignore", invalid="ignore"):
        XYZ = (SR @ cmfs) * dtype(K_m * grid.step_nm)
    bad = np.flatnonzero(~np.isfinite(XYZ).all(axis=1))
    if bad.size:
        raise SpectrumError(
            f"absolute colour of {describe_rows(bad, names)} overflows float64 (the spectrum "
            f"reaches {float(np.max(np.abs(SR[bad[0]]))):.3g}); give it in a larger unit")
    return XYZ


def XYZ_to_xy(XYZ) -> np.ndarray:
    """(N, 2) chromaticity from (N, 3) XYZ; NaN where X + Y + Z is zero.

    Each colour is divided by its largest component first, so XYZ near float64's
    limits (1e300, or subnormal) gives the same chromaticity as at 1.
    """
    XYZ = np.asarray(XYZ, dtype=np.float64)
    scale = np.max(np.abs(XYZ), axis=-1, keepdims=True)
    XYZ = XYZ / np.where(scale > 0, scale, 1.0)
    total = XYZ.sum(axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total != 0, XYZ[..., :2] / np.where(total != 0, total, 1.0), np.nan)
