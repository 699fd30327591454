"""The camera model (sim.camera.sensor) against outside truth: colour-science for the integrals and
the sensitivities' resampling, numpy's least squares for the chart fit, the EMVA 1288 noise
model for the noise statistics, and a white that must come out neutral."""

import colour
import numpy as np
import pytest

from sim.camera.sensor import (
    CAMERAS,
    CameraError,
    CameraModel,
    Vignetting,
    XYZ_to_camera_signal,
    auto_exposure_time_s,
    camera_observer,
    camera_signal_to_XYZ,
    chart_reflectances,
    cie_1931_observer,
    develop,
    fit_camera_to_XYZ,
    photograph,
    radiance_to_camera_signal,
    raw_to_camera_signal,
    tone_curve,
    white_balance_gains,
)
from sim.colour.datasets import illuminant_on
from sim.colour.difference import XYZ_to_Lab, delta_E
from sim.colour.grid import CANONICAL_GRID
from sim.colour.tristimulus import spectra_to_XYZ_absolute

WAVELENGTHS = CANONICAL_GRID.wavelengths_nm


# -- sensitivities and observers ---------------------------------------------------------

@pytest.mark.parametrize("name", list(CAMERAS))
def test_sensitivities_are_colour_sciences_sprague_inside_and_zero_outside(name):
    measured = colour.MSDS_CAMERA_SENSITIVITIES[CAMERAS[name]]
    observer = camera_observer(name)
    lo, hi = measured.wavelengths[0], measured.wavelengths[-1]
    inside = (WAVELENGTHS >= lo) & (WAVELENGTHS <= hi)
    oracle = np.stack([colour.SpragueInterpolator(measured.wavelengths, measured.values[:, c])(
        WAVELENGTHS[inside]) for c in range(3)], axis=-1)
    np.testing.assert_allclose(observer.functions[inside], np.clip(oracle, 0, None),
                               rtol=0, atol=1e-12)
    assert np.all(observer.functions[~inside] == 0.0)
    assert observer.measured_nm == (lo, hi)
    # the measured samples themselves come through unchanged
    nodes = np.rint(measured.wavelengths - 380).astype(int)
    np.testing.assert_allclose(observer.functions[nodes], measured.values, atol=1e-12)


@pytest.mark.parametrize("name", list(CAMERAS))
def test_camera_signal_is_colour_sciences_integral_with_the_sensitivities(name):
    observer = camera_observer(name)
    cmfs = colour.MultiSpectralDistributions(observer.functions, WAVELENGTHS,
                                             labels=["r", "g", "b"])
    for illuminant in ("FL2", "A", "LED-B3"):
        radiance = np.asarray(illuminant_on(illuminant)) * 1e-3
        oracle = colour.sd_to_XYZ(colour.SpectralDistribution(radiance, WAVELENGTHS), cmfs,
                                  k=1.0, method="Integration")
        np.testing.assert_allclose(radiance_to_camera_signal(radiance, observer), oracle,
                                   rtol=1e-12)


def test_the_cie_observer_gives_the_projects_absolute_XYZ():
    _, reflectances = chart_reflectances()
    radiance = reflectances * np.asarray(illuminant_on("D65")) * 1e-3
    np.testing.assert_allclose(cie_1931_observer().integrate(radiance),
                               spectra_to_XYZ_absolute(radiance), rtol=1e-12)


def test_weights_are_functions_times_step_times_constant_on_a_coarser_grid():
    grid = CANONICAL_GRID.coarsened(5.0)
    xyz, cam = cie_1931_observer(grid), camera_observer("nikon-5100", grid)
    assert xyz.functions.shape == cam.functions.shape == (grid.size, 3)
    np.testing.assert_allclose(xyz.weights(), xyz.functions * 5.0 * 683.0)
    np.testing.assert_allclose(cam.weights(), cam.functions * 5.0)
    with pytest.raises(Exception, match="expected"):
        cam.integrate(np.ones(401))


def test_unknown_camera_names_the_allowed_ones():
    with pytest.raises(CameraError, match="nikon-5100, sigma-sdmerill"):
        camera_observer("canon-5d")
    # the full name is the short one's table: colour-science's values at its own 5 nm
    # wavelengths (the 1 nm resampling passes through them)
    table = colour.MSDS_CAMERA_SENSITIVITIES["Nikon 5100 (NPL)"]
    full, short = camera_observer("Nikon 5100 (NPL)"), camera_observer("nikon-5100")
    np.testing.assert_array_equal(full.functions, short.functions)
    at = np.array([450.0, 550.0, 600.0, 650.0])
    np.testing.assert_allclose(full.functions[(at - 380).astype(int)],
                               np.array([table[w] for w in at]), rtol=0, atol=1e-9)


# -- white balance -----------------------------------------------------------------------

@pytest.mark.parametrize("illuminant", ["A", "D65", "FL2"])
def test_a_white_patch_under_the_white_balance_illuminant_develops_neutral(illuminant):
    camera = CameraModel(white_balance=illuminant, tone_curve="linear", read_noise_e=0.0)
    radiance = np.broadcast_to(np.asarray(illuminant_on(illuminant)), (4, 4, 401))
    signal = radiance_to_camera_signal(radiance, camera.observer())
    camera = camera.with_exposure(auto_exposure_time_s(camera, signal, target=0.5))
    shot = photograph(camera, radiance=radiance, noise=False)
    shown = develop(shot.dn, camera)
    assert shown.max() < 1.0  # not clipped, so neutrality is not forced by the clip
    np.testing.assert_allclose(shown[..., 0], shown[..., 1], rtol=2e-4)
    np.testing.assert_allclose(shown[..., 2], shown[..., 1], rtol=2e-4)


def test_white_balance_for_another_light_is_not_neutral_and_gains_are_recorded():
    camera = CameraModel(white_balance="A", tone_curve="linear")
    gains = camera.gains()
    assert gains[1] == 1.0 and gains[2] > 1.5 > gains[0]  # tungsten: blue is short
    D65 = np.asarray(illuminant_on("D65"))
    balanced = radiance_to_camera_signal(D65, camera.observer()) * gains
    assert balanced[2] > balanced[1] > balanced[0]  # daylight balanced for tungsten: blue
    assert CameraModel(white_balance=(2.0, 1.0, 1.5)).settings()["white_balance"] == "as shot"
    np.testing.assert_allclose(CameraModel(white_balance="none").gains(), 1.0)
    with pytest.raises(CameraError, match="white balance"):
        white_balance_gains(camera.observer(), np.zeros(401))
    with pytest.raises(CameraError, match="illuminant"):
        CameraModel(white_balance="Z99")


# -- exposure, noise, saturation ---------------------------------------------------------

def flat(camera: CameraModel, electrons: float, size: int = 200) -> np.ndarray:
    """A flat field of camera signal that collects ``electrons`` per channel."""
    per_e = camera.electrons_per_signal_s * camera.exposure_time_s
    return np.full((size, size, 3), electrons / per_e)


def test_shot_and_read_noise_follow_the_emva_1288_model():
    camera = CameraModel(iso=200, read_noise_e=5.0)  # 3 DN per electron
    g, mu = camera.dn_per_e, 10_000.0
    dn = photograph(camera, signal=flat(camera, mu), seed=7).dn.astype(np.float64)
    n = dn.size
    expected_var = g**2 * (mu + 5.0**2) + 1 / 12  # shot + read noise, and the rounding
    assert abs(dn.mean() - (camera.black_level_dn + g * mu)) < 5 * np.sqrt(expected_var / n)
    assert dn.var() == pytest.approx(expected_var, rel=5 * np.sqrt(2 / n))


def test_a_dark_frame_is_the_black_level_with_read_noise_and_low_light_is_poisson():
    camera = CameraModel(read_noise_e=4.0, dn_per_e_at_iso100=1.0)
    dark = photograph(camera, signal=np.zeros((200, 200, 3)), seed=1).dn.astype(np.float64)
    n = dark.size
    assert abs(dark.mean() - camera.black_level_dn) < 5 * 4.0 / np.sqrt(n)
    assert dark.std() == pytest.approx(np.sqrt(16 + 1 / 12), rel=5 / np.sqrt(2 * n))
    photons = CameraModel(read_noise_e=0.0, dn_per_e_at_iso100=1.0)
    counts = photograph(photons, signal=flat(photons, 2.0), seed=2).dn.astype(int) - 1024
    assert abs(counts.mean() - 2.0) < 5 * np.sqrt(2.0 / counts.size)
    # the sample variance of Poisson(l) has variance (mu4 - sigma^4) / n = (l + 2 l^2) / n
    assert abs(counts.var() - 2.0) < 5 * np.sqrt((2.0 + 2 * 2.0**2) / counts.size)
    p0 = np.exp(-2.0)  # P(no electron) of Poisson(2)
    assert abs((counts == 0).mean() - p0) < 5 * np.sqrt(p0 * (1 - p0) / counts.size)


def test_noise_is_drawn_from_the_seed():
    camera = CameraModel()
    signal = flat(camera, 5000.0, size=16)
    a, b = photograph(camera, signal=signal, seed=3), photograph(camera, signal=signal, seed=3)
    c = photograph(camera, signal=signal, seed=4)
    assert np.array_equal(a.dn, b.dn) and not np.array_equal(a.dn, c.dn)
    generator = np.random.default_rng(3)
    assert np.array_equal(photograph(camera, signal=signal, seed=generator).dn, a.dn)


def test_saturation_at_the_full_well_and_at_the_white_level():
    camera = CameraModel(read_noise_e=0.0)  # ISO 100: the well (40000 e-) fills first
    shot = photograph(camera, signal=flat(camera, 80_000.0, size=4), seed=0)
    assert np.all(shot.dn == camera.black_level_dn + 60_000) and shot.saturated.all()
    loud = CameraModel(iso=400, read_noise_e=0.0)  # 6 DN/e-: 16 bits end first
    shot = photograph(loud, signal=flat(loud, 20_000.0, size=4), seed=0)
    assert np.all(shot.dn == 65535) and shot.saturated.all()
    below = photograph(camera, signal=flat(camera, 1000.0, size=4), noise=False)
    assert not below.saturated.any()
    assert camera.saturation_signal * camera.dn_per_signal == pytest.approx(60_000)


def test_auto_exposure_puts_the_99th_percentile_at_the_target():
    camera = CameraModel()
    signal = np.random.default_rng(0).uniform(0.01, 0.2, size=(50, 50, 3))
    exposed = camera.with_exposure(auto_exposure_time_s(camera, signal, target=0.7))
    mean_dn = signal * exposed.dn_per_signal
    usable = exposed.saturation_signal * exposed.dn_per_signal
    assert np.percentile(mean_dn.max(axis=-1), 99) == pytest.approx(0.7 * usable, rel=1e-9)


def test_raw_to_camera_signal_undoes_an_expected_photograph_to_its_quantisation():
    camera = CameraModel()
    signal = np.random.default_rng(1).uniform(0.0, 0.9, size=(8, 8, 3)) * camera.saturation_signal
    back = raw_to_camera_signal(photograph(camera, signal=signal, noise=False).dn, camera)
    assert np.max(np.abs(back - signal)) <= 0.5 / camera.dn_per_signal + 1e-12


@pytest.mark.parametrize("bad", [dict(exposure_time_s=0.0), dict(iso=-100),
                                 dict(exposure_time_s=float("nan")), dict(read_noise_e=-1),
                                 dict(black_level_dn=70000), dict(tone_curve="filmic"),
                                 dict(white_balance=(1.0, 0.0, 1.0)), dict(sensitivities="x")])
def test_settings_that_cannot_be_used_are_refused(bad):
    with pytest.raises(CameraError):
        CameraModel(**bad)


def test_photograph_refuses_both_or_neither_input_and_bad_shapes():
    camera = CameraModel()
    with pytest.raises(CameraError, match="either"):
        photograph(camera)
    with pytest.raises(CameraError, match=r"\(height, width, 3\)"):
        photograph(camera, signal=np.ones((4, 3)))
    with pytest.raises(CameraError, match="finite"):
        photograph(camera, signal=np.full((2, 2, 3), np.nan))


# -- vignetting and tone curve -----------------------------------------------------------

def test_cos4_vignetting_is_the_fourth_power_of_the_field_angle_cosine():
    height, width, fov = 9, 16, 90.0
    factor = Vignetting("cos4", fov_deg=fov).factor(height, width)
    focal = (width / 2) / np.tan(np.radians(fov / 2))
    y, x = np.mgrid[0:height, 0:width]
    r = np.hypot(y - (height - 1) / 2, x - (width - 1) / 2)
    np.testing.assert_allclose(factor, np.cos(np.arctan(r / focal)) ** 4, rtol=1e-12)
    assert factor.max() <= 1.0 and factor[4, 0] == pytest.approx(
        np.cos(np.arctan(7.5 / 8.0)) ** 4)


def test_polynomial_vignetting_is_one_at_the_centre_and_follows_the_radius():
    v = Vignetting("polynomial", coefficients=(-0.3, 0.05))
    factor = v.factor(3, 3)
    assert factor[1, 1] == 1.0
    rho2 = 2.0 / ((9 + 9) / 4)  # a corner pixel centre: sqrt(2) px over the half diagonal
    assert factor[0, 0] == pytest.approx(1 - 0.3 * rho2 + 0.05 * rho2**2)
    np.testing.assert_array_equal(Vignetting().factor(2, 5), 1.0)
    with pytest.raises(CameraError, match="allowed"):
        Vignetting("barrel")


def test_vignetting_darkens_the_photograph_corners():
    camera = CameraModel(vignetting=Vignetting("cos4", fov_deg=80.0), read_noise_e=0.0)
    shot = photograph(camera, signal=flat(camera, 20_000.0, size=21), noise=False)
    signal = raw_to_camera_signal(shot.dn, camera)[..., 1]
    ratio = signal[0, 0] / signal[10, 10]
    assert ratio == pytest.approx(Vignetting("cos4", fov_deg=80.0).factor(21, 21)[0, 0],
                                  rel=1e-3)


def test_srgb_tone_curve_is_colour_sciences_encoding():
    x = np.linspace(0, 1, 101)
    np.testing.assert_allclose(tone_curve(x, "srgb"), colour.cctf_encoding(x, "sRGB"),
                               atol=1e-12)
    assert tone_curve(0.5, "gamma2.2") == pytest.approx(0.5 ** (1 / 2.2))
    with pytest.raises(CameraError):
        tone_curve(x, "s-curve")


# -- camera RGB to XYZ -------------------------------------------------------------------

FIT_ERRORS = {  # mean, max ΔE00 on the BabelColor chart as computed with colour-science 0.4.7
    ("nikon-5100", "D65"): (1.009, 2.516), ("nikon-5100", "A"): (0.979, 3.371),
    ("sigma-sdmerill", "D65"): (1.945, 4.722), ("sigma-sdmerill", "A"): (1.994, 6.227),
}


@pytest.mark.parametrize("camera,illuminant", list(FIT_ERRORS))
def test_chart_fit_is_least_squares_and_reports_its_own_error(camera, illuminant):
    fit = fit_camera_to_XYZ(camera, illuminant)
    observer = camera_observer(camera)
    _, reflectances = chart_reflectances()
    E = np.asarray(illuminant_on(illuminant))
    signal = observer.integrate(reflectances * E)
    XYZ = cie_1931_observer().integrate(reflectances * E)
    oracle = np.linalg.lstsq(signal, XYZ, rcond=None)[0].T  # XYZ = signal @ M.T
    np.testing.assert_allclose(fit.matrix, oracle, rtol=1e-8)
    white = cie_1931_observer().integrate(E)
    white_xy = white[:2] / white.sum()
    errors = colour.delta_E(colour.XYZ_to_Lab(XYZ / white[1], white_xy),
                            colour.XYZ_to_Lab(signal @ oracle.T / white[1], white_xy),
                            method="CIE 2000")
    np.testing.assert_allclose(fit.delta_E00, errors, rtol=1e-9)
    mean, top = FIT_ERRORS[(camera, illuminant)]
    assert fit.mean_delta_E00 == pytest.approx(mean, abs=0.02)
    assert fit.max_delta_E00 == pytest.approx(top, abs=0.05)
    summary = fit.summary()
    assert len(summary["delta_e00_per_patch"]) == 24 and summary["illuminant"] == illuminant


def test_the_fit_under_a_spectrum_and_its_inverse():
    spectrum = np.asarray(illuminant_on("FL2"))
    fit = fit_camera_to_XYZ(CameraModel(), spectrum)
    assert fit.illuminant == "given spectrum" and fit.mean_delta_E00 < 1.5
    XYZ = np.array([[20.0, 21.0, 19.0], [50.0, 40.0, 10.0]])
    np.testing.assert_allclose(camera_signal_to_XYZ(XYZ_to_camera_signal(XYZ, fit), fit), XYZ,
                               rtol=1e-12)
    with pytest.raises(CameraError, match="chart"):
        fit_camera_to_XYZ("nikon-5100", "D65", chart="Macbeth 1976")


def test_a_photographed_chart_goes_back_to_xyz_within_the_fit_error():
    """Photograph the chart itself (no noise): through the fit it lands on the fitted XYZ,
    so its ΔE00 against the truth is the fit's own, patch by patch."""
    camera = CameraModel(sensitivities="nikon-5100")
    _, reflectances = chart_reflectances()
    E = np.asarray(illuminant_on("D65")) * 0.1
    radiance = (reflectances * E)[np.newaxis]  # (1, 24, W): one row of patches
    signal = radiance_to_camera_signal(radiance, camera.observer())
    camera = camera.with_exposure(auto_exposure_time_s(camera, signal))
    shot = photograph(camera, radiance=radiance, noise=False)
    fit = fit_camera_to_XYZ(camera, "D65")
    XYZ = camera_signal_to_XYZ(raw_to_camera_signal(shot.dn, camera), fit)[0]
    truth = cie_1931_observer().integrate(radiance)[0]
    white = cie_1931_observer().integrate(E)
    white_xy = white[:2] / white.sum()
    errors = delta_E(XYZ_to_Lab(truth, white_xy, white[1]), XYZ_to_Lab(XYZ, white_xy, white[1]),
                     "ciede2000")
    np.testing.assert_allclose(errors, fit.delta_E00, atol=0.02)
