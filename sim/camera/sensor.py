"""A camera model: spectral sensitivities, white balance, exposure, vignetting, noise, a tone curve.

A photograph is made in the order a sensor makes it (all per pixel and channel c):

1. **signal** ``S_c = sum_l L(l) s_c(l) dl`` (:func:`radiance_to_camera_signal`), the
   spectral radiance ``L`` in W/(m^2 sr nm) weighted by the channel's relative spectral
   sensitivity ``s_c`` (peak 1 per channel, as colour-science ships them); unit
   W/(m^2 sr). A renderer that already integrates "spectrum x colour-matching
   functions" passes the camera's :class:`Observer` in their place (see below);
2. **exposure and vignetting**: mean photo-electrons
   ``mu_c = S_c * v(x, y) * electrons_per_signal_s * exposure_time_s``, ``v`` the
   :class:`Vignetting` (cos^4 of the field angle, or a polynomial in the radius);
3. **shot noise**: electrons drawn from ``Poisson(mu_c)`` and clipped at the full well;
4. **read noise**: ``Normal(0, read_noise_e)`` electrons added;
5. **gain and quantisation**: ``DN = black_level_dn + round(e * dn_per_e)``, with
   ``dn_per_e = dn_per_e_at_iso100 * iso / 100``, clipped to ``0..white_level_dn``
   (16 bits), one value per channel and pixel (no mosaic).

The result is *raw-like*: linear, black level included, **no white balance applied**,
as a raw file is; the white balance is recorded with it ("as shot" gains, as a raw
file's AsShotNeutral) and applied when the photograph is developed for display
(:func:`develop`, which ends with the :func:`tone_curve`). Noise comes from a seeded
``numpy.random.Generator``, so a photograph is reproducible.

The observer interface
----------------------
:class:`Observer` holds three spectral weighting functions on a grid and the constant
that turns their sums into the signal's unit:

- ``cie_1931_observer(grid)``: the CIE 1931 2 degree CMFs, constant ``K_m = 683 lm/W``
  (XYZ in cd/m^2 from radiance);
- ``camera_observer(name, grid)`` (or ``CameraModel.observer(grid)``): a camera's
  sensitivities, constant 1 (camera signal in W/(m^2 sr)).

``observer.functions`` (W, 3) takes the place of ``cmfs_on(grid)`` and
``observer.constant`` that of ``K_M_LM_PER_W`` in any "spectrum x CMF" sum, per band or
per channel; ``observer.weights()`` is their product with the step, so that
``signal = spectrum @ observer.weights()``.

Camera RGB to XYZ
-----------------
:func:`fit_camera_to_XYZ` fits a 3x3 matrix from camera signal to absolute XYZ on a
colour chart's 24 reflectances under an illuminant, with colour-science's
``matrix_colour_correction`` (Cheung et al. 2004, 3 terms: a linear least-squares
fit), and reports its own error on the chart (ΔE00 per patch, mean and max).

References
----------
- Cheung, V., Westland, S., Connah, D., Ripamonti, C. (2004). A comparative study of the
  characterisation of colour cameras by means of neural networks and polynomial
  transforms. Coloration Technology, 120(1), 19-25.
- Darrodi, M. M., Finlayson, G., Goodman, T., Mackiewicz, M. (2015). Reference data set
  for camera spectral sensitivity estimation. JOSA A, 32(3), 381-391 (the NPL data).
- EMVA Standard 1288 (2016), Release 3.1: the linear camera model (shot noise in
  electrons, read noise, gain in DN per electron) used in steps 2-5.
- Ray, S. F. (2002). Applied Photographic Optics, 3rd ed., section 21 (cos^4 fall-off).
- IEC 61966-2-1:1999 (the sRGB transfer function of :func:`tone_curve`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import lru_cache
from typing import NamedTuple

import colour
import numpy as np

from sim.colour.datasets import K_M_LM_PER_W, cmfs_on, illuminant_on
from sim.colour.difference import delta_E_XYZ
from sim.colour.grid import CANONICAL_GRID, SpectralGrid, resample_spectra
from sim.colour.tristimulus import XYZ_to_xy
from sim.errors import SimError, SpectrumError


class CameraError(SimError, ValueError):
    """A camera asked for with settings that cannot be used (an unknown camera, a
    negative exposure, an image of the wrong shape...): bad input, exit 2."""


CAMERAS = {"nikon-5100": "Nikon 5100 (NPL)", "sigma-sdmerill": "Sigma SDMerill (NPL)"}
"""The rig's short names of colour-science's measured camera sensitivities (NPL, Darrodi
et al. 2015); the full colour-science names are accepted too."""
CHARTS = ("BabelColor Average", "ColorChecker N Ohta", "ISO 17321-1")
"""colour-science's 24-patch ColorChecker reflectance sets usable for the fit."""
TONE_CURVES = ("srgb", "gamma2.2", "linear")
VIGNETTING_MODELS = ("none", "cos4", "polynomial")
VIRTUAL_LABEL = "VIRTUAL photograph: made by the virtual camera, not by a real one"


# -- observers -----------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Observer:
    """Three spectral weighting functions on ``grid`` and the constant of their sums.

    ``signal = constant * sum_l spectrum(l) * functions(l) * dl = spectrum @ weights()``.
    """

    name: str
    channels: tuple[str, str, str]
    functions: np.ndarray
    """(W, 3) on ``grid``: for the CIE observer the CMFs, for a camera its sensitivities."""
    grid: SpectralGrid
    constant: float
    unit: str
    """The unit of the signal when the spectrum is a spectral radiance in W/(m^2 sr nm)."""
    measured_nm: tuple[float, float] | None = None
    """Where the functions were measured; outside it they are zero (cameras)."""

    def weights(self) -> np.ndarray:
        """(W, 3) ``functions * step * constant``: ``signal = spectrum @ weights()``."""
        return self.functions * (self.grid.step_nm * self.constant)

    def integrate(self, spectra) -> np.ndarray:
        """(..., 3) signal of (..., W) spectra on :attr:`grid`."""
        spectra = np.asarray(spectra, dtype=np.float64)
        if spectra.shape[-1] != self.grid.size:
            raise SpectrumError(f"spectra of shape {spectra.shape}: expected (..., "
                                f"{self.grid.size}) on the grid {self.grid.start_nm:g}-"
                                f"{self.grid.end_nm:g} nm step {self.grid.step_nm:g}")
        return spectra @ self.weights()


@lru_cache(maxsize=8)
def cie_1931_observer(grid: SpectralGrid = CANONICAL_GRID) -> Observer:
    """The CIE 1931 2 degree observer: XYZ (cd/m^2 from radiance) as an :class:`Observer`.

    >>> obs = cie_1931_observer()
    >>> round(float(obs.integrate(np.full(401, 1e-3))[1]), 3)  # 1 mW/(m^2 sr nm), flat
    72.983
    """
    return Observer("CIE 1931 2 Degree Standard Observer", ("X", "Y", "Z"), cmfs_on(grid),
                    grid, K_M_LM_PER_W, "cd/m^2")


def camera_names() -> list[str]:
    return list(CAMERAS)


def dataset_name(name: str) -> str:
    """colour-science's name of camera ``name`` (a short name or the full one)."""
    if name in CAMERAS:
        return CAMERAS[name]
    if name in CAMERAS.values():
        return name
    raise CameraError(f"camera {name!r}: allowed are {', '.join(CAMERAS)} (colour-science's "
                      f"{', '.join(repr(v) for v in CAMERAS.values())})")


def short_name(name: str) -> str:
    full = dataset_name(name)
    return next(k for k, v in CAMERAS.items() if v == full)


@lru_cache(maxsize=16)
def camera_observer(name: str, grid: SpectralGrid = CANONICAL_GRID) -> Observer:
    """Camera ``name``'s sensitivities on ``grid`` as an :class:`Observer` (constant 1).

    The measured table (5 nm for the Nikon, 10 nm for the Sigma) is resampled with
    :func:`sim.colour.grid.resample_spectra` (Sprague for a uniform coarser table);
    outside the measured range the sensitivity is **zero** (the camera's response there
    is unknown, and an IR/UV cut filter makes it small), not held at its edge value;
    the interpolator's slight negative ringing near zero is clipped to 0. Each channel
    keeps colour-science's normalisation (peak 1).

    >>> obs = camera_observer("sigma-sdmerill")
    >>> obs.measured_nm, float(obs.functions[:20].max()), obs.functions.shape
    ((400.0, 680.0), 0.0, (401, 3))
    """
    full = dataset_name(name)
    msds = colour.MSDS_CAMERA_SENSITIVITIES[full]
    wavelengths = np.asarray(msds.wavelengths, dtype=np.float64)
    values = resample_spectra(wavelengths, np.asarray(msds.values).T, grid).values.T
    target = grid.wavelengths_nm
    inside = (target >= wavelengths[0] - 1e-9) & (target <= wavelengths[-1] + 1e-9)
    values = np.where(inside[:, np.newaxis], np.clip(values, 0.0, None), 0.0)
    values.setflags(write=False)
    return Observer(full, ("R", "G", "B"), values, grid, 1.0, "W/(m^2 sr)",
                    (float(wavelengths[0]), float(wavelengths[-1])))


def radiance_to_camera_signal(radiance, observer: Observer) -> np.ndarray:
    """(..., 3) camera signal in W/(m^2 sr) of spectral radiance (..., W) in W/(m^2 sr nm).

    Examples
    --------
    >>> obs = camera_observer("nikon-5100")
    >>> signal = radiance_to_camera_signal(np.ones((2, 2, 401)), obs)
    >>> signal.shape, bool(np.allclose(signal[0, 0], obs.functions.sum(axis=0)))
    ((2, 2, 3), True)
    """
    return observer.integrate(radiance)


# -- white balance -------------------------------------------------------------------------

def white_balance_gains(observer: Observer, illuminant) -> np.ndarray:
    """(3,) gains that make a perfect white under ``illuminant`` neutral, green = 1.

    ``illuminant`` is a CIE illuminant name (``D65``, ``A``...) or a (W,) spectrum on the
    observer's grid. ``gain_c = S_G / S_c`` with ``S`` the illuminant's camera signal.

    >>> gains = white_balance_gains(camera_observer("nikon-5100"), "A")
    >>> bool(gains[1] == 1.0 and gains[2] > gains[0])  # tungsten light is short of blue
    True
    """
    spectrum = _spectrum(illuminant, observer.grid, "white balance illuminant")
    signal = observer.integrate(spectrum)
    if not np.all(signal > 0):
        raise CameraError(f"white balance: the illuminant gives camera signal {signal} "
                          "(every channel must be positive)")
    return signal[1] / signal


def _spectrum(value, grid: SpectralGrid, what: str) -> np.ndarray:
    if isinstance(value, str):
        try:
            return np.asarray(illuminant_on(value, grid))
        except SpectrumError as error:
            raise CameraError(f"{what}: {error}") from None
    spectrum = np.asarray(value, dtype=np.float64)
    if spectrum.shape != (grid.size,) or not np.all(np.isfinite(spectrum)):
        raise CameraError(f"{what}: a spectrum of shape {spectrum.shape}: expected "
                          f"({grid.size},) finite values on the grid")
    return spectrum


# -- vignetting ----------------------------------------------------------------------------

@dataclass(frozen=True)
class Vignetting:
    """Relative illumination ``v(x, y)`` across the image, 1 at the centre.

    - ``none``: 1 everywhere;
    - ``cos4``: ``cos^4 theta``, ``theta`` the field angle of the pixel centre for a
      pinhole whose horizontal field of view is ``fov_deg`` (natural fall-off);
    - ``polynomial``: ``1 + k1 r^2 + k2 r^4 + ...`` with ``coefficients = (k1, k2, ...)``
      and ``r`` the distance from the centre over the half diagonal (1 in the corners),
      the form of the DNG FixVignetteRadial opcode.
    """

    model: str = "none"
    fov_deg: float = 60.0
    coefficients: tuple[float, ...] = ()

    def __post_init__(self):
        if self.model not in VIGNETTING_MODELS:
            raise CameraError(f"vignetting {self.model!r}: allowed are "
                              f"{', '.join(VIGNETTING_MODELS)}")
        if not 0 < self.fov_deg < 180:
            raise CameraError(f"vignetting fov_deg = {self.fov_deg}: expected 0 < fov < 180")
        if not all(np.isfinite(self.coefficients)):
            raise CameraError("vignetting coefficients must be finite")

    def factor(self, height: int, width: int) -> np.ndarray:
        """(height, width) relative illumination at the pixel centres."""
        y = np.arange(height, dtype=np.float64) - (height - 1) / 2
        x = np.arange(width, dtype=np.float64) - (width - 1) / 2
        r2 = y[:, np.newaxis] ** 2 + x[np.newaxis, :] ** 2  # pixels^2 from the centre
        if self.model == "none":
            return np.ones((height, width))
        if self.model == "cos4":
            focal_px = (width / 2) / np.tan(np.radians(self.fov_deg) / 2)
            return (focal_px**2 / (focal_px**2 + r2)) ** 2  # cos^2 = f^2 / (f^2 + r^2)
        rho2 = r2 / max((height**2 + width**2) / 4, 1e-300)
        value = np.ones((height, width))
        for power, k in enumerate(self.coefficients, start=1):
            value = value + k * rho2**power
        return value

    def settings(self) -> dict:
        out: dict = {"model": self.model}
        if self.model == "cos4":
            out["fov_deg"] = self.fov_deg
        if self.model == "polynomial":
            out["coefficients"] = list(self.coefficients)
        return out


# -- the camera ----------------------------------------------------------------------------

@dataclass(frozen=True)
class CameraModel:
    """A camera's sensor model: sensitivities, white balance, exposure, sensor and display
    settings (the scene's geometry of view is :class:`sim.render.camera.PinholeCamera`).

    Defaults are a plausible 16-bit mirrorless camera: a 4 um pixel behind f/2.8 with a
    peak quantum efficiency of 0.5 at 555 nm collects about
    ``A pi/(4 N^2) QE l/(h c) = 1.6e-11 * 0.100 * 0.5 * 2.79e18 = 2.2e6`` electrons per
    second per W/(m^2 sr) of channel signal (:attr:`electrons_per_signal_s`); 40 000 e-
    full well, 3 e- read noise, 1.5 DN/e- at ISO 100, black level 1024 DN.
    """

    sensitivities: str = "nikon-5100"
    white_balance: str | tuple[float, float, float] = "D65"
    """A CIE illuminant name (gains that make its white neutral), ``"none"``, or three
    gains ("as shot", as a raw file records them)."""
    exposure_time_s: float = 1 / 60
    iso: float = 100.0
    electrons_per_signal_s: float = 2.2e6
    dn_per_e_at_iso100: float = 1.5
    full_well_e: float = 40_000.0
    read_noise_e: float = 3.0
    black_level_dn: int = 1024
    white_level_dn: int = 65535
    vignetting: Vignetting = field(default_factory=Vignetting)
    tone_curve: str = "srgb"

    def __post_init__(self):
        dataset_name(self.sensitivities)
        for name in ("exposure_time_s", "iso", "electrons_per_signal_s", "dn_per_e_at_iso100",
                     "full_well_e"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise CameraError(f"camera {name} = {value!r}: must be positive and finite")
        if not (np.isfinite(self.read_noise_e) and self.read_noise_e >= 0):
            raise CameraError(f"camera read_noise_e = {self.read_noise_e!r}: must be >= 0")
        if not 0 <= self.black_level_dn < self.white_level_dn <= 65535:
            raise CameraError(f"camera black level {self.black_level_dn} and white level "
                              f"{self.white_level_dn}: need 0 <= black < white <= 65535")
        if self.tone_curve not in TONE_CURVES:
            raise CameraError(f"tone curve {self.tone_curve!r}: allowed are "
                              f"{', '.join(TONE_CURVES)}")
        if not isinstance(self.white_balance, str):
            gains = np.asarray(self.white_balance, dtype=np.float64)
            if gains.shape != (3,) or not np.all(np.isfinite(gains) & (gains > 0)):
                raise CameraError(f"white balance {self.white_balance!r}: expected an "
                                  "illuminant name, 'none' or three positive gains")
            object.__setattr__(self, "white_balance", tuple(float(g) for g in gains))
        elif self.white_balance != "none":
            self.gains()  # an unknown illuminant is refused now, not at development

    def observer(self, grid: SpectralGrid = CANONICAL_GRID) -> Observer:
        return camera_observer(self.sensitivities, grid)

    def gains(self, grid: SpectralGrid = CANONICAL_GRID) -> np.ndarray:
        """(3,) white-balance gains (green = 1 for an illuminant's)."""
        if self.white_balance == "none":
            return np.ones(3)
        if isinstance(self.white_balance, str):
            return white_balance_gains(self.observer(grid), self.white_balance)
        return np.asarray(self.white_balance, dtype=np.float64)

    @property
    def dn_per_e(self) -> float:
        return self.dn_per_e_at_iso100 * self.iso / 100.0

    @property
    def dn_per_signal(self) -> float:
        """DN above black per W/(m^2 sr) of camera signal at the image centre."""
        return self.electrons_per_signal_s * self.exposure_time_s * self.dn_per_e

    @property
    def saturation_signal(self) -> float:
        """Camera signal (W/(m^2 sr)) at the centre that fills the well or the 16 bits."""
        return min(self.full_well_e * self.dn_per_e,
                   self.white_level_dn - self.black_level_dn) / self.dn_per_signal

    def with_exposure(self, exposure_time_s: float) -> CameraModel:
        return dataclasses.replace(self, exposure_time_s=float(exposure_time_s))

    def settings(self) -> dict:
        """Everything needed to redo (or undo) a photograph, as plain values."""
        return {
            "sensitivities": short_name(self.sensitivities),
            "sensitivities_dataset": dataset_name(self.sensitivities),
            "white_balance": (self.white_balance if isinstance(self.white_balance, str)
                              else "as shot"),
            "white_balance_gains": [float(g) for g in self.gains()],
            "exposure_time_s": self.exposure_time_s,
            "iso": self.iso,
            "electrons_per_signal_s": self.electrons_per_signal_s,
            "dn_per_e": self.dn_per_e,
            "dn_per_signal": self.dn_per_signal,
            "signal_unit": "W/(m^2 sr)",
            "full_well_e": self.full_well_e,
            "read_noise_e": self.read_noise_e,
            "black_level_dn": self.black_level_dn,
            "white_level_dn": self.white_level_dn,
            "vignetting": self.vignetting.settings(),
            "tone_curve": self.tone_curve,
        }


def auto_exposure_time_s(camera: CameraModel, signal, percentile: float = 99.0,
                         target: float = 0.8) -> float:
    """Exposure time that puts the ``percentile`` of the brightest channel's mean signal
    (vignetting included) at ``target`` of the saturation signal: the camera's metering."""
    signal = _checked_signal(signal)
    lit = signal * camera.vignetting.factor(*signal.shape[:2])[..., np.newaxis]
    level = float(np.percentile(lit.max(axis=-1), percentile))
    if not level > 0:
        raise CameraError("auto exposure: the scene is black (no positive camera signal)")
    return camera.exposure_time_s * target * camera.saturation_signal / level


def _checked_signal(signal) -> np.ndarray:
    signal = np.asarray(signal, dtype=np.float64)
    if signal.ndim != 3 or signal.shape[-1] != 3 or 0 in signal.shape:
        raise CameraError(f"camera signal of shape {signal.shape}: expected (height, width, 3)")
    if not np.all(np.isfinite(signal)):
        raise CameraError("camera signal: every value must be finite")
    return signal


class Photograph(NamedTuple):
    """A raw-like photograph: ``dn`` (H, W, 3) uint16, ``saturated`` (H, W) bool (a
    channel filled its well or reached the white level), and the ``camera`` that took it."""

    dn: np.ndarray
    saturated: np.ndarray
    camera: CameraModel


def photograph(camera: CameraModel, radiance=None, *, signal=None,
               grid: SpectralGrid = CANONICAL_GRID, seed=None, noise: bool = True
               ) -> Photograph:
    """Photograph spectral radiance (H, W, W_l) in W/(m^2 sr nm), or a precomputed camera
    signal (H, W, 3) in W/(m^2 sr), through ``camera`` (steps 1-5 of the module docstring).

    ``seed`` (an int or a ``numpy.random.Generator``) draws the noise; the same seed gives
    the same photograph. ``noise=False`` skips steps 3 and 4 (the mean electrons are
    quantised as they are): the expected photograph, for tests and previews.

    Examples
    --------
    >>> cam = CameraModel(read_noise_e=0.0)
    >>> flat = np.full((4, 4, 3), 0.5 * cam.saturation_signal)
    >>> shot = photograph(cam, signal=flat, seed=1)
    >>> shot.dn.dtype, bool(abs(shot.dn.mean() - 1024 - 30000) < 300)
    (dtype('uint16'), True)
    """
    if (radiance is None) == (signal is None):
        raise CameraError("photograph: give either radiance (H, W, wavelengths) or signal "
                          "(H, W, 3)")
    if radiance is not None:
        radiance = np.asarray(radiance, dtype=np.float64)
        if radiance.ndim != 3:
            raise CameraError(f"radiance of shape {radiance.shape}: expected (height, width, "
                              f"{grid.size})")
        signal = radiance_to_camera_signal(radiance, camera.observer(grid))
    signal = _checked_signal(signal)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    vignette = camera.vignetting.factor(*signal.shape[:2])[..., np.newaxis]
    mean_e = np.clip(signal, 0.0, None) * vignette * (camera.electrons_per_signal_s
                                                       * camera.exposure_time_s)
    electrons = rng.poisson(mean_e).astype(np.float64) if noise else mean_e
    full = electrons >= camera.full_well_e
    electrons = np.minimum(electrons, camera.full_well_e)
    if noise and camera.read_noise_e > 0:
        electrons += rng.normal(0.0, camera.read_noise_e, size=electrons.shape)
    dn = camera.black_level_dn + np.rint(electrons * camera.dn_per_e)
    top = dn >= camera.white_level_dn
    dn = np.clip(dn, 0, camera.white_level_dn).astype(np.uint16)
    return Photograph(dn, np.any(full | top, axis=-1), camera)


def raw_to_camera_signal(dn, camera: CameraModel) -> np.ndarray:
    """(H, W, 3) camera signal in W/(m^2 sr) of a raw-like photograph: black subtracted,
    divided by :attr:`CameraModel.dn_per_signal` (vignetting is not undone)."""
    dn = np.asarray(dn, dtype=np.float64)
    return (dn - camera.black_level_dn) / camera.dn_per_signal


def tone_curve(linear, curve: str = "srgb") -> np.ndarray:
    """Display values 0..1 of linear values (clipped to 0..1 first).

    ``srgb``: the IEC 61966-2-1 transfer function; ``gamma2.2``: ``x^(1/2.2)``;
    ``linear``: none.

    >>> np.round(tone_curve([0.0, 0.0031308, 0.18, 1.0, 2.0]), 4).tolist()
    [0.0, 0.0404, 0.4614, 1.0, 1.0]
    """
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    if curve == "srgb":
        return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    if curve == "gamma2.2":
        return x ** (1 / 2.2)
    if curve == "linear":
        return x
    raise CameraError(f"tone curve {curve!r}: allowed are {', '.join(TONE_CURVES)}")


def develop(dn, camera: CameraModel, matrix=None, exposure: float = 1.0) -> np.ndarray:
    """A raw-like photograph made ready for display, (H, W, 3) in 0..1.

    Black subtracted, scaled to 0..1 of the usable range (``white - black``), the
    camera's white-balance gains applied, multiplied by ``exposure``, then optionally the
    3x3 ``matrix`` (white-balanced camera RGB to linear display RGB), clipped and passed
    through the camera's :func:`tone_curve`.
    """
    linear = (np.asarray(dn, dtype=np.float64) - camera.black_level_dn) / (
        camera.white_level_dn - camera.black_level_dn)
    linear = linear * camera.gains() * exposure
    if matrix is not None:
        linear = linear @ np.asarray(matrix, dtype=np.float64).T
    return tone_curve(linear, camera.tone_curve)


# -- camera RGB to XYZ ---------------------------------------------------------------------

@lru_cache(maxsize=8)
def chart_reflectances(chart: str = "BabelColor Average",
                       grid: SpectralGrid = CANONICAL_GRID) -> tuple[tuple[str, ...], np.ndarray]:
    """Patch names and (24, W) reflectances of a colour-science ColorChecker set on
    ``grid`` (the 10 nm BabelColor data resampled, the nearest value held beyond 730 nm)."""
    if chart not in CHARTS:
        raise CameraError(f"chart {chart!r}: allowed are {', '.join(CHARTS)}")
    sds = colour.SDS_COLOURCHECKERS[chart]
    names = tuple(sds)
    rows = [resample_spectra(sd.wavelengths, sd.values, grid).values[0] for sd in sds.values()]
    values = np.clip(np.asarray(rows), 0.0, None)
    values.setflags(write=False)
    return names, values


@dataclass(frozen=True, eq=False)
class ChartFit:
    """A camera-signal-to-XYZ matrix fitted on a chart, and its own error on that chart.

    ``XYZ (cd/m^2) = signal (W/(m^2 sr)) @ matrix.T`` (:func:`camera_signal_to_XYZ`).
    """

    camera: str
    chart: str
    illuminant: str
    matrix: np.ndarray
    patch_names: tuple[str, ...]
    delta_E00: np.ndarray
    """(24,) ΔE00 of each patch, fitted against true XYZ, against the illuminant's white."""

    @property
    def mean_delta_E00(self) -> float:
        return float(np.mean(self.delta_E00))

    @property
    def max_delta_E00(self) -> float:
        return float(np.max(self.delta_E00))

    def summary(self) -> dict:
        return {"camera": self.camera, "chart": self.chart, "illuminant": self.illuminant,
                "method": "matrix_colour_correction, Cheung 2004, 3 terms",
                "matrix_signal_to_XYZ": self.matrix.tolist(),
                "delta_e00_mean": self.mean_delta_E00, "delta_e00_max": self.max_delta_E00,
                "delta_e00_per_patch": dict(zip(self.patch_names,
                                                (float(d) for d in self.delta_E00),
                                                strict=True))}


def fit_camera_to_XYZ(camera: CameraModel | Observer | str, illuminant="D65",
                      chart: str = "BabelColor Average",
                      grid: SpectralGrid = CANONICAL_GRID) -> ChartFit:
    """Fit the 3x3 camera-signal-to-XYZ matrix on ``chart`` under ``illuminant``.

    ``illuminant`` is a CIE illuminant name or a (W,) spectrum (e.g. the lab
    luminaire's pattern); its scale does not matter. The fit (Cheung 2004, 3 terms) is
    ordinary least squares in XYZ; its error is ΔE00 against the illuminant's white at
    the perfect white's luminance.

    Examples
    --------
    >>> fit = fit_camera_to_XYZ("nikon-5100", "D65")
    >>> fit.matrix.shape, bool(0.5 < fit.mean_delta_E00 < 1.5)
    ((3, 3), True)
    """
    if isinstance(camera, CameraModel):
        observer = camera.observer(grid)
    elif isinstance(camera, Observer):
        observer = camera
    else:
        observer = camera_observer(camera, grid)
    spectrum = _spectrum(illuminant, grid, "chart illuminant")
    names, reflectances = chart_reflectances(chart, grid)
    radiance = reflectances * spectrum
    signal = observer.integrate(radiance)
    xyz_observer = cie_1931_observer(grid)
    XYZ = xyz_observer.integrate(radiance)
    white = xyz_observer.integrate(spectrum)
    if not white[1] > 0:
        raise CameraError("chart illuminant: its luminance is not positive")
    matrix = np.asarray(colour.characterisation.matrix_colour_correction(
        signal, XYZ, method="Cheung 2004", terms=3), dtype=np.float64)
    fitted = signal @ matrix.T
    white_xy = XYZ_to_xy(white)
    errors = delta_E_XYZ(XYZ, fitted, white_xy, white[1], "ciede2000")
    label = illuminant if isinstance(illuminant, str) else "given spectrum"
    return ChartFit(observer.name, chart, label, matrix, names, np.asarray(errors))


def camera_signal_to_XYZ(signal, fit: ChartFit) -> np.ndarray:
    """(..., 3) XYZ of (..., 3) camera signal through the chart fit."""
    return np.asarray(signal, dtype=np.float64) @ fit.matrix.T


def XYZ_to_camera_signal(XYZ, fit: ChartFit) -> np.ndarray:
    """(..., 3) camera signal of (..., 3) XYZ through the inverse of the chart fit: for an
    image rendered in XYZ only; a spectral render should integrate against
    :meth:`CameraModel.observer` instead, which has no fit error."""
    return np.asarray(XYZ, dtype=np.float64) @ np.linalg.inv(fit.matrix).T
