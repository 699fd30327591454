"""The transport's linearity, storage, key, bands, skips, and radiosity against the path
tracer on the Cornell box."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from sim.colour.datasets import illuminant_on
from sim.colour.difference import XYZ_to_Lab, delta_E
from sim.colour.tristimulus import spectra_to_XYZ_absolute
from sim.errors import RenderError
from sim.instruments.channel_model import ChannelModel
from sim.instruments.luminaire import DEFAULT_LUMINAIRE
from sim.render import SolvedTransport, solve_transport, transport_settings
from sim.render.bands import SpectralBands, spectrum_to_weights
from sim.render.cache_key import transport_key
from sim.render.scene import Emission, Sensor
from sim.synthesis.channels import ChannelSynthesis

from .scenes import cornell_box, cornell_materials


@pytest.fixture(scope="module")
def model() -> ChannelModel:
    levels = np.arange(0, 1001)
    return ChannelModel(DEFAULT_LUMINAIRE.characterisation(levels))


@pytest.fixture(scope="module")
def cornell_solved():
    return solve_transport(cornell_box(32, 32), transport_settings("draft"))


def mean_delta_E00(XYZ_a, XYZ_b) -> float:
    """Mean ΔE00 of two images against one white: D65 at the reference's 99th percentile Y."""
    Y_n = float(np.percentile(XYZ_b[..., 1], 99))
    return float(delta_E(XYZ_to_Lab(XYZ_a, "D65", Y_n), XYZ_to_Lab(XYZ_b, "D65", Y_n),
                         "ciede2000").mean())


def test_band_weights_are_exact_tristimulus_sums():
    rho = np.stack([m.reflectance for m in cornell_materials()])
    S = illuminant_on("D65")
    for count in (1, 10, 40, 401):
        W = spectrum_to_weights(S, rho, SpectralBands(count))
        exact = spectra_to_XYZ_absolute(S, reflectance=rho) / 683.0
        np.testing.assert_allclose(W[:, 0], exact, rtol=1e-12)
        np.testing.assert_allclose(W[:, 1:].sum(axis=1), exact, rtol=1e-12)
    assert SpectralBands(40).widths.sum() == 401


def test_a_pattern_is_a_weighted_sum_of_the_solved_transport(model, cornell_solved):
    """The channels' image of a pattern equals a solve with that pattern's fixed spectrum
    (same rays), and sensors of many patterns at once equal them one by one."""
    pattern = np.array([600, 1000, 300, 800])
    synthesis = ChannelSynthesis(cornell_solved, model)
    image = synthesis.image_XYZ(pattern)
    S = model.pattern_spectra(pattern)[0]
    full = model.pattern_spectra(model.highest_level)[0]
    luminance = 5000.0 * (S @ _ybar()) / (full @ _ybar())
    fixed = solve_transport(cornell_box(32, 32, Emission(S, ("luminance_cd_m2", luminance))),
                            transport_settings("draft"))
    direct = fixed.image_XYZ(fixed.component_spectra())
    np.testing.assert_allclose(image, direct, rtol=1e-4, atol=1e-3)
    patterns = np.random.default_rng(0).integers(0, 1001, (50, 4))
    many = synthesis.sensor_XYZ(patterns)
    one_by_one = np.stack([cornell_solved.sensor_XYZ(synthesis.spectra(p)) for p in patterns])
    np.testing.assert_allclose(many, one_by_one, rtol=1e-9)


def _ybar():
    from sim.colour.datasets import cmfs_on

    return cmfs_on()[:, 1]


def test_save_load_round_trip_and_key(tmp_path, model, cornell_solved):
    path = tmp_path / "t.npz"
    cornell_solved.save(path)
    loaded = SolvedTransport.load(path)
    assert loaded.key == cornell_solved.key
    pattern = [1000, 200, 500, 0]
    np.testing.assert_array_equal(ChannelSynthesis(loaded, model).image_XYZ(pattern),
                                  ChannelSynthesis(cornell_solved, model).image_XYZ(pattern))
    scene = cornell_box(32, 32)
    keep = cornell_solved.band_keep
    draft = transport_settings("draft")
    assert transport_key(scene, draft, keep) == cornell_solved.key
    assert transport_key(cornell_box(32, 33), draft, keep) != cornell_solved.key
    assert transport_key(scene, transport_settings("draft", seed=2), keep) != cornell_solved.key
    moved = cornell_box(32, 32, sensors=(Sensor("x", [0, 0, 0], [0, 1, 0]),))
    assert transport_key(moved, draft, keep) != cornell_solved.key


def test_the_cache_serves_only_the_transport_of_its_key(tmp_path):
    """Each entry holds its key, compared on load: a file under another key's name (left by
    other code, or copied) is solved again, never served."""
    from rig.analysis.rendering import solved_transport

    draft = transport_settings("draft", image=False)
    a = cornell_box(8, 8)
    b = cornell_box(8, 8, sensors=(Sensor("x", [0, 0, 0], [0, 1, 0]),))
    solved_a, cached = solved_transport(a, draft, tmp_path)
    assert not cached
    (entry,) = tmp_path.glob("*.npz")
    assert entry.stem == solved_a.key and solved_transport(a, draft, tmp_path)[1]
    key_b = transport_key(b, draft, np.ones(draft.band_count, bool))
    with pytest.raises(RenderError, match=f"holds the transport of key {solved_a.key[:16]}, "
                                          f"not {key_b[:16]}"):
        SolvedTransport.load(entry, key_b)
    shutil.copy(entry, tmp_path / f"{key_b}.npz")
    solved_b, cached = solved_transport(b, draft, tmp_path)
    assert not cached and solved_b.key == key_b and solved_b.sensor_names == ("x",)
    assert SolvedTransport.load(tmp_path / f"{key_b}.npz", key_b).sensor_names == ("x",)


@pytest.mark.parametrize("edited", ["render/radiosity.py", "render/kernel.c",
                                    "photometry/interpolation.py", "photometry/ies.py",
                                    "colour/tables.py", "colour/grid.py", "colour/datasets.py"])
def test_the_key_covers_every_source_that_reaches_a_transport(tmp_path, monkeypatch, edited):
    """Not a hand-bumped version: an edit of any source a transport is made by (the renderer,
    the photometric readers and their interpolation, the spectral tables and their
    interpolation, the datasets) makes another key, so a transport cached by other code is
    not found; an edit of a module no transport reaches keeps the key."""
    from sim.render import cache_key as K

    draft = transport_settings("draft")
    keep = np.ones(draft.band_count, bool)
    scene = cornell_box(8, 8)
    before = transport_key(scene, draft, keep)
    copy = tmp_path / "sim"
    shutil.copytree(K.SIM_ROOT, copy, ignore=shutil.ignore_patterns("__pycache__",
                                                                    "librigkernel.*"))
    monkeypatch.setattr(K, "SIM_ROOT", copy)
    try:
        K.code_digest.cache_clear()
        assert transport_key(scene, draft, keep) == before  # the same sources: the same key
        with open(copy / "camera" / "image_comparison.py", "a") as unrelated:
            unrelated.write("\n")
        K.code_digest.cache_clear()
        assert transport_key(scene, draft, keep) == before
        with open(copy / edited, "a") as source:
            source.write("\n")
        K.code_digest.cache_clear()
        assert transport_key(scene, draft, keep) != before
    finally:
        monkeypatch.undo()
        K.code_digest.cache_clear()
    assert transport_key(scene, draft, keep) == before


def test_radiosity_agrees_with_the_path_tracer_on_the_cornell_box():
    """Sensors within 2 %, the image's 4 x 4 block means within mean ΔE00 1.5."""
    scene = cornell_box(16, 16, Emission(illuminant_on("D65"), ("luminance_cd_m2", 5000.0)))
    radiosity = solve_transport(scene, transport_settings("normal", spp=4))
    path = solve_transport(scene, transport_settings("normal", method="pathtrace", spp=16,
                                                     sensor_gather_rays=20000))
    Sr = radiosity.sensor_XYZ(radiosity.component_spectra())
    Sp = path.sensor_XYZ(path.component_spectra())
    np.testing.assert_allclose(Sr[:, 1], Sp[:, 1], rtol=0.02)
    Ir = radiosity.image_XYZ(radiosity.component_spectra())
    Ip = path.image_XYZ(path.component_spectra())
    blocks = (4, 4, 4, 4, 3)
    assert mean_delta_E00(Ir.reshape(blocks).mean(axis=(1, 3)),
                          Ip.reshape(blocks).mean(axis=(1, 3))) < 1.5


def test_band_count_converges_to_1_nm(model):
    """Radiosity at 40 bands against the same rays at 1 nm (401 bands): mean ΔE00 <= 0.1."""
    scene = cornell_box(24, 24)
    results = {}
    for bands in (10, 40, 401):
        solved = solve_transport(scene, transport_settings("draft", bands=bands))
        results[bands] = ChannelSynthesis(solved, model).image_XYZ([1000, 300, 200, 1000])
    assert mean_delta_E00(results[40], results[401]) <= 0.1
    assert mean_delta_E00(results[10], results[401]) > mean_delta_E00(results[40], results[401])


def test_negligible_bands_stay_within_their_bound(model):
    """Only the red channel on: bands it barely reaches are dropped, the error within the
    bound the solve states."""
    red = model.table[0, 1000]
    scene = cornell_box(24, 24)
    full = solve_transport(scene, transport_settings("draft", image=False))
    skipped = solve_transport(scene, transport_settings("draft", image=False,
                                                        band_tolerance=1e-3),
                              channel_spectra=red[None, :])
    assert skipped.stats["bands_kept"] < full.stats["bands_kept"]
    pattern = [1000, 0, 0, 0]
    a = ChannelSynthesis(full, model).sensor_XYZ(pattern)
    b = ChannelSynthesis(skipped, model).sensor_XYZ(pattern)
    bound = skipped.stats["band_error_bound"]
    assert 0 < bound < 0.05
    assert np.all(np.abs(b - a) <= bound * np.abs(a) + 1e-9)


def test_pattern_images_from_the_basis_equal_the_1_nm_synthesis(model, cornell_solved):
    """Per-channel basis images (a truncated SVD of each channel's net spectra over its
    levels) give every pattern's image within 1e-5 of forming it from its spectrum."""
    synthesis = ChannelSynthesis(cornell_solved, model)
    basis = synthesis.image_basis()
    assert basis["residual"] <= ChannelSynthesis.IMAGE_TOLERANCE
    assert basis["images"].dtype == np.float32 and basis["images"].flags.c_contiguous
    for pattern in ([600, 1000, 1000, 1000], [0, 0, 0, 0], [1, 0, 0, 0], [0, 0, 7, 1000],
                    [1000, 1000, 1000, 1000]):
        fast = synthesis.image_XYZ(pattern)
        exact = synthesis.image_XYZ_exact(pattern)
        scale = max(float(np.abs(exact).max()), 1e-300)
        np.testing.assert_allclose(fast, exact, rtol=1e-5, atol=1e-5 * scale)
