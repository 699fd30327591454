"""Colour quality of a light's spectrum: CIE 13.3 Ra, ANSI/IES TM-30 Rf, CCT and Duv.

The stated values are colour-science's own (:func:`colour_rendering_index`,
:func:`colour_fidelity_index`, :func:`CCT_Duv`): one spectrum at a time, some
milliseconds each. Choosing among many candidate spectra (``rig tune``'s metamers)
needs Ra of dozens at once: :func:`colour_rendering_index_many` is CIE 13.3 written as
array operations on the last axis, on the grid of the spectra (380-780 nm at 1 nm,
where colour-science extends a spectrum to 360 nm with its value at 380 nm), and is
tested against colour-science.

References
----------
CIE 13.3-1995, Method of Measuring and Specifying Colour Rendering Properties of Light
Sources. ANSI/IES TM-30-18, IES Method for Evaluating Light Source Color Rendition.
Ohno, Y. (2014). Practical use and calculation of CCT and Duv. LEUKOS, 10(1), 47-55.
"""

from __future__ import annotations

from functools import lru_cache

import colour
import numpy as np

from sim.colour.datasets import cmfs_on
from sim.colour.grid import CANONICAL_GRID, SpectralGrid


def spectrum_to_sd(spectrum, grid: SpectralGrid = CANONICAL_GRID) -> colour.SpectralDistribution:
    """A (W,) spectrum on ``grid`` as colour-science's spectral distribution."""
    return colour.SpectralDistribution(np.asarray(spectrum, dtype=np.float64),
                                       grid.wavelengths_nm)


def colour_rendering_index(spectrum, grid: SpectralGrid = CANONICAL_GRID) -> float:
    """CIE 13.3 general colour rendering index Ra of a (W,) spectrum (colour-science)."""
    with colour.utilities.suppress_warnings(colour_runtime_warnings=True):  # its own reshape
        return float(colour.colour_rendering_index(spectrum_to_sd(spectrum, grid)))


def colour_fidelity_index(spectrum, grid: SpectralGrid = CANONICAL_GRID) -> float:
    """ANSI/IES TM-30-18 fidelity index Rf of a (W,) spectrum (colour-science)."""
    with colour.utilities.suppress_warnings(colour_runtime_warnings=True):
        return float(colour.colour_fidelity_index(spectrum_to_sd(spectrum, grid),
                                                  method="ANSI/IES TM-30-18"))


def xy_to_CCT_Duv(xy) -> np.ndarray:
    """(..., 2) CCT (K) and Duv of (..., 2) CIE 1931 x, y, by Ohno (2013)."""
    uv = colour.xy_to_UCS_uv(np.asarray(xy, dtype=np.float64))
    return np.asarray(colour.temperature.uv_to_CCT_Ohno2013(uv))


def CCT_Duv_to_xy(CCT: float, Duv: float = 0.0) -> np.ndarray:
    """(2,) CIE 1931 x, y of a CCT (K) and Duv, by Ohno (2013)."""
    uv = colour.temperature.CCT_to_uv_Ohno2013(np.array([CCT, Duv], dtype=np.float64))
    return np.asarray(colour.UCS_uv_to_xy(uv))


@lru_cache(maxsize=4)
def _cri_data(grid: SpectralGrid):
    """The eight test colour samples of Ra and the D-series basis, on ``grid``."""
    shape = grid.to_colour_shape()
    tcs = colour.quality.datasets.SDS_TCS["CIE 1995"]
    samples = np.stack([colour.colorimetry.reshape_sd(tcs[f"TCS0{i}"], shape, copy=True).values
                        for i in range(1, 9)])
    basis = colour.colorimetry.SDS_BASIS_FUNCTIONS_CIE_ILLUMINANT_D_SERIES
    # colour-science forms a D illuminant at the basis's 5 nm and interpolates it linearly
    coarse = basis["S0"].wavelengths
    d_basis = np.stack([np.interp(grid.wavelengths_nm, coarse, basis[k].values)
                        for k in ("S0", "S1", "S2")])
    return samples, d_basis


def _uv(XYZ) -> np.ndarray:
    X, Y, Z = XYZ[..., 0], XYZ[..., 1], XYZ[..., 2]
    denominator = X + 15 * Y + 3 * Z
    return np.stack([4 * X / denominator, 6 * Y / denominator], axis=-1)


def _reference_spectra(CCT, grid: SpectralGrid) -> np.ndarray:
    """(N, W) CIE 13.3 reference illuminants: Planckian below 5000 K, D series above."""
    wl = grid.wavelengths_nm
    planck = np.asarray(colour.colorimetry.planck_law(wl * 1e-9, CCT)).T.reshape(CCT.size, -1)
    _, d_basis = _cri_data(grid)
    with colour.utilities.suppress_warnings(colour_usage_warnings=True):  # beyond 25000 K
        x, y = np.moveaxis(colour.temperature.CCT_to_xy_CIE_D(CCT), -1, 0)
    M = 0.0241 + 0.2562 * x - 0.7341 * y
    M1 = np.around((-1.3515 - 1.7703 * x + 5.9114 * y) / M, 3)
    M2 = np.around((0.0300 - 31.4424 * x + 30.0717 * y) / M, 3)
    daylight = d_basis[0] + M1[:, None] * d_basis[1] + M2[:, None] * d_basis[2]
    return np.where((CCT < 5000)[:, None], planck, daylight)


def _tcs_UVW(illuminants, reference_uv, samples, cmfs, adapt_from=None) -> np.ndarray:
    """(N, 8, 3) CIE 1964 U*V*W* of the samples under ``illuminants`` (N, W), relative to
    the reference white ``reference_uv`` (N, 2); von Kries-adapted (CIE 13.3's c, d form)
    from ``adapt_from`` (N, 2), the test source's uv, when given."""
    S = illuminants[:, None, :]
    k = 100.0 / (illuminants @ cmfs[:, 1])
    XYZ = ((S * samples[None]) @ cmfs) * k[:, None, None]
    uv = _uv(XYZ)
    if adapt_from is not None:
        def c(u, v):
            return (4 - u - 10 * v) / v

        def d(u, v):
            return (1.708 * v + 0.404 - 1.481 * u) / v

        u_t, v_t = adapt_from[:, 0:1], adapt_from[:, 1:2]
        u_r, v_r = reference_uv[:, 0:1], reference_uv[:, 1:2]
        cc = c(u_r, v_r) / c(u_t, v_t) * c(uv[..., 0], uv[..., 1])
        dd = d(u_r, v_r) / d(u_t, v_t) * d(uv[..., 0], uv[..., 1])
        denominator = 16.518 + 1.481 * cc - dd
        uv = np.stack([(10.872 + 0.404 * cc - 4 * dd) / denominator, 5.52 / denominator],
                      axis=-1)
    W = 25 * np.cbrt(XYZ[..., 1]) - 17
    U = 13 * W * (uv[..., 0] - reference_uv[:, None, 0])
    V = 13 * W * (uv[..., 1] - reference_uv[:, None, 1])
    return np.stack([U, V, W], axis=-1)


def colour_rendering_index_many(spectra, grid: SpectralGrid = CANONICAL_GRID) -> np.ndarray:
    """(N,) CIE 13.3 Ra of (N, W) spectra on ``grid``, all at once.

    The steps of CIE 13.3 (and of colour-science's ``colour_rendering_index``): CCT by
    Robertson (1968); the reference illuminant at that CCT; the eight samples' U*V*W*
    under the test source, von Kries-adapted to the reference, and under the reference;
    ``R_i = 100 - 4.6 dE_i``; Ra their mean. Agrees with colour-science to about 0.01
    (it extends the spectra to 360 nm); for choosing among candidates, not for stating.
    """
    spectra = np.atleast_2d(np.asarray(spectra, dtype=np.float64))
    samples, _ = _cri_data(grid)
    cmfs = cmfs_on(grid)
    uv_test = _uv(spectra @ cmfs)
    CCT = np.asarray(colour.temperature.uv_to_CCT_Robertson1968(uv_test))[..., 0]
    reference = _reference_spectra(CCT, grid)
    uv_ref = _uv(reference @ cmfs)
    test = _tcs_UVW(spectra, uv_ref, samples, cmfs, adapt_from=uv_test)
    ref = _tcs_UVW(reference, uv_ref, samples, cmfs)
    R = 100 - 4.6 * np.linalg.norm(test - ref, axis=-1)
    return R.mean(axis=-1)


@lru_cache(maxsize=4)
def _cfi_data(grid: SpectralGrid):
    """The 99 colour evaluation samples, the CIE 1964 10 degree CMFs and the D-series
    basis (interpolated as colour-science's CIE 2017 reference does), on ``grid``."""
    from colour.quality.cfi2017 import load_TCS_CIE2017

    shape = grid.to_colour_shape()
    samples = np.asarray(load_TCS_CIE2017(shape).values).T  # (99, W)
    cmfs_10 = colour.colorimetry.reshape_msds(
        colour.MSDS_CMFS["CIE 1964 10 Degree Standard Observer"], shape, copy=True).values
    basis = colour.colorimetry.SDS_BASIS_FUNCTIONS_CIE_ILLUMINANT_D_SERIES
    d_basis = np.stack([colour.colorimetry.reshape_sd(basis[k], shape, copy=True).values
                        for k in ("S0", "S1", "S2")])
    return samples, cmfs_10, d_basis


def _cfi_reference(CCT, grid: SpectralGrid) -> np.ndarray:
    """(N, W) CIE 2017 reference illuminants: Planckian to 4000 K, D series from 5000 K,
    their mixture (each at Y = 1) between."""
    wl = grid.wavelengths_nm
    _, _, d_basis = _cfi_data(grid)
    planck = np.asarray(colour.colorimetry.planck_law(wl * 1e-9, CCT)).T.reshape(CCT.size, -1)
    with colour.utilities.suppress_warnings(colour_usage_warnings=True):
        x, y = np.moveaxis(colour.temperature.CCT_to_xy_CIE_D(CCT), -1, 0)
    M = 0.0241 + 0.2562 * x - 0.7341 * y
    M1 = np.around((-1.3515 - 1.7703 * x + 5.9114 * y) / M, 3)
    M2 = np.around((0.0300 - 31.4424 * x + 30.0717 * y) / M, 3)
    daylight = d_basis[0] + M1[:, None] * d_basis[1] + M2[:, None] * d_basis[2]
    ybar = cmfs_on(grid)[:, 1]
    m = np.clip((CCT - 4000) / 1000, 0, 1)[:, None]
    mixed = (1 - m) * planck / (planck @ ybar)[:, None] + m * daylight / (daylight @ ybar)[:, None]
    return np.where((CCT < 4000)[:, None], planck, np.where((CCT > 5000)[:, None], daylight,
                                                            mixed))


def _cam02ucs_of_samples(illuminants, samples, cmfs_10) -> np.ndarray:
    """(N, 99, 3) CAM02-UCS J', a', b' of the samples under (N, W) illuminants, viewed as
    CIE 2017 says (L_A = 100 cd/m^2, Y_b = 20, average surround, discounting the illuminant)."""
    k = 100.0 / (illuminants @ cmfs_10[:, 1])
    XYZ_w = (illuminants @ cmfs_10) * k[:, None]
    XYZ = ((illuminants[:, None, :] * samples[None]) @ cmfs_10) * k[:, None, None]
    spec = colour.XYZ_to_CIECAM02(XYZ, XYZ_w[:, None, :], 100, 20,
                                  colour.VIEWING_CONDITIONS_CIECAM02["Average"],
                                  discount_illuminant=True, compute_H=False)
    JMh = np.stack([spec.J, spec.M, spec.h], axis=-1)
    return np.asarray(colour.JMh_CIECAM02_to_CAM02UCS(JMh))


def colour_fidelity_index_many(spectra, grid: SpectralGrid = CANONICAL_GRID) -> np.ndarray:
    """(N,) ANSI/IES TM-30-18 (= CIE 224:2017) fidelity index Rf of (N, W) spectra.

    The steps of CIE 224:2017 as colour-science takes them: CCT by Ohno (2013) from the
    CIE 1931 chromaticity; the reference illuminant at that CCT; the 99 samples' CAM02-UCS
    coordinates under both (CIE 1964 10 degree observer); ``Rf = 10 ln(exp((100 - 6.73
    dE) / 10) + 1)`` of their mean difference. For choosing among candidates; the value
    stated is :func:`colour_fidelity_index`'s.
    """
    spectra = np.atleast_2d(np.asarray(spectra, dtype=np.float64))
    samples, cmfs_10, _ = _cfi_data(grid)
    uv = _uv(spectra @ cmfs_on(grid))
    CCT = np.asarray(colour.temperature.uv_to_CCT_Ohno2013(uv, start=1000, end=25000))[..., 0]
    reference = _cfi_reference(CCT, grid)
    # test sources and references in one appearance-model call: half its fixed cost
    both = _cam02ucs_of_samples(np.concatenate([spectra, reference]), samples, cmfs_10)
    test, ref = both[:len(spectra)], both[len(spectra):]
    delta_E = np.linalg.norm(test - ref, axis=-1).mean(axis=-1)
    return 10 * np.log1p(np.exp((100 - 6.73 * delta_E) / 10))


def spectrum_quality(spectrum, grid: SpectralGrid = CANONICAL_GRID) -> dict[str, float]:
    """Ra and Rf of a (W,) spectrum, by colour-science."""
    return {"ra": colour_rendering_index(spectrum, grid),
            "rf": colour_fidelity_index(spectrum, grid)}
