"""The renderer with a camera's observer (issue 11, item 5): the camera's sensitivities
take the CMFs' place, so a render gives the camera signal in W/(m^2 sr) per channel,
exactly, ready for the virtual camera."""

from __future__ import annotations

import numpy as np
import pytest

from sim.camera.sensor import camera_observer, cie_1931_observer
from sim.colour.datasets import K_M_LM_PER_W, cmfs_on, illuminant_on
from sim.colour.grid import CANONICAL_GRID
from sim.instruments.channel_model import ChannelModel
from sim.render import meshing, solve_transport, transport_settings
from sim.render.camera import PinholeCamera
from sim.render.scene import Emission, Material, PointLuminaire, Scene
from sim.synthesis.channels import ChannelSynthesis

from .scenes import cornell_box, flat_spectrum


def floor_scene(emission) -> Scene:
    floor = meshing.quad("floor", [[-20, 0, -20], [-20, 0, 20], [20, 0, 20], [20, 0, -20]], 0)
    lamp = PointLuminaire("lamp", [0, 2, 0], emission)
    camera = PinholeCamera([0.5, 1.0, 1.5], [0, 0, 0], [0, 1, 0], 50, 12, 10)
    return Scene("floor", (Material("grey", flat_spectrum(0.4)),), (floor,), (lamp,), camera)


def test_a_camera_observer_renders_the_camera_signal_of_the_radiance():
    """One flat grey plane under a point source: each pixel's spectral radiance is
    rho E_geom S / pi, so its camera signal over its Y is sum S s_c / (K_m sum S ybar)."""
    S = illuminant_on("A")
    solved = solve_transport(floor_scene(Emission(S)), transport_settings("draft"))
    spectra = solved.component_spectra()
    XYZ = solved.image_XYZ(spectra)
    nikon = camera_observer("nikon-5100")
    signal = solved.image_XYZ(spectra, nikon)
    ratio = (S @ nikon.weights()) / (K_M_LM_PER_W * CANONICAL_GRID.step_nm
                                     * (S @ cmfs_on(CANONICAL_GRID)[:, 1]))
    np.testing.assert_allclose(signal, XYZ[..., 1:2] * ratio, rtol=1e-5)
    # the CIE observer given explicitly is the default, exactly
    np.testing.assert_array_equal(solved.image_XYZ(spectra, cie_1931_observer()), XYZ)


def test_pattern_images_of_the_camera_signal_from_basis_images():
    """The per-channel basis images work for any observer: a pattern's camera-signal image
    from them agrees with the one formed from its 1 nm spectrum."""
    wl = CANONICAL_GRID.wavelengths_nm
    peaks = {"R": 630, "G": 525, "B": 455, "Y": 590}
    levels = np.arange(0, 1001)
    table = np.stack([np.exp(-0.5 * ((wl - p) / 12.0) ** 2)[None, :]
                      * (levels[:, None] / 1000.0) ** 1.1 * 1e-3 for p in peaks.values()])
    model = ChannelModel(table)
    solved = solve_transport(cornell_box(16, 12), transport_settings("draft"))
    synthesis = ChannelSynthesis(solved, model, camera_observer("sigma-sdmerill"))
    pattern = [600, 1000, 1000, 1000]
    fast, exact = synthesis.image(pattern), synthesis.image_XYZ_exact(pattern)
    assert np.abs(fast - exact).max() <= 1e-5 * np.abs(exact).max()
    assert exact.max() > 0


def test_an_observer_on_another_grid_is_refused():
    from sim.colour.grid import SpectralGrid
    from sim.errors import RenderError

    solved = solve_transport(floor_scene(Emission(illuminant_on("D65"))),
                             transport_settings("draft"))
    coarse = camera_observer("nikon-5100", SpectralGrid(380.0, 780.0, 5.0))
    with pytest.raises(RenderError, match="resample it onto the transport's grid"):
        solved.image_XYZ(solved.component_spectra(), coarse)
