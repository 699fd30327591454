"""``rig bench peers`` (make bench-peers): the scene as Mitsuba reads it, the ratio's
arithmetic, and, where Mitsuba 3 is installed, the same light from both renderers."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import trimesh

from rig.bench.peers import _ratio, _write_ply, radiance_spectra
from sim.colour.datasets import illuminant_on
from sim.render import solve_transport, transport_settings
from sim.render.scene import Emission

from .scenes import cornell_box

LLVM = Path("/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1")


def test_the_ply_written_for_mitsuba_holds_the_same_triangles(tmp_path):
    triangles = cornell_box(8, 8).surfaces[0].triangles
    _write_ply(tmp_path / "room.ply", triangles)
    mesh = trimesh.load(tmp_path / "room.ply", process=False)
    np.testing.assert_allclose(np.asarray(mesh.vertices).reshape(-1, 3, 3)[mesh.faces[:, 0] // 3],
                               triangles.astype(np.float32), rtol=0, atol=0)
    assert len(mesh.faces) == len(triangles)


def test_the_luminaires_radiance_is_the_components_spectrum_times_its_weight():
    scene = cornell_box(8, 8, Emission(illuminant_on("D65"), ("luminance_cd_m2", 5000.0)))
    solved = solve_transport(scene, transport_settings("draft", image=False))
    radiance = radiance_spectra(scene, solved.component_spectra())[0]
    from sim.render.lights import photometric_sum

    assert photometric_sum(radiance) == pytest.approx(5000.0, rel=1e-9)


def test_the_ratio_interpolates_mitsubas_spp_for_delta_E_1():
    rows = [{"scene": "cornell-box", "spp": spp, "seconds": spp / 100.0, "mean_dE00": dE}
            for spp, dE in ((256, 4.0), (1024, 2.0), (4096, 1.0 * 0.5))]
    ours = [{"scene": "cornell-box", "seconds": 0.5, "mean_dE00": 0.9}]
    ratio = _ratio({"mitsuba": rows, "ours": ours})
    # from 2.0 at 1024 to 0.5 at 4096 spp (ΔE ~ 1/spp on this rung): 1.0 at 2048 spp
    assert ratio["mitsuba_spp_for_1"] == pytest.approx(2048, rel=1e-9)
    # by hand from the rows: 2048 spp at 0.01 s each is 20.48 s, over our 0.5 s
    assert ratio["mitsuba_seconds_for_1"] == pytest.approx(20.48, rel=1e-9)
    assert ratio["speedup"] == pytest.approx(40.96, rel=1e-9)
    # never reached: extrapolated as spp^-1/2
    rows[-1]["mean_dE00"] = 1.5
    assert _ratio({"mitsuba": rows, "ours": ours})["mitsuba_spp_for_1"] == pytest.approx(
        4096 * 1.5 ** 2)


@pytest.mark.skipif(not LLVM.is_file(), reason="libLLVM 19 is not installed (make bench-peers)")
def test_mitsuba_sees_the_same_light_as_we_do():
    """Mean luminance of the Cornell box within 3 % of ours (make bench-peers only)."""
    os.environ.setdefault("DRJIT_LIBLLVM_PATH", str(LLVM))
    pytest.importorskip("mitsuba", reason="make bench-peers installs Mitsuba 3")
    from rig.bench.peers import mitsuba_rows

    scene = cornell_box(32, 32, Emission(illuminant_on("D65"), ("luminance_cd_m2", 5000.0)))
    solved = solve_transport(scene, transport_settings("normal"))
    ours = solved.image_XYZ(solved.component_spectra())
    mask = np.ones(ours.shape[:2], bool)
    row = mitsuba_rows(scene, solved.component_spectra(), ours, mask, (256,))[0]
    assert row["mean_Y_ratio"] == pytest.approx(1.0, abs=0.03)


def test_regions_are_the_means_of_whole_blocks_and_the_mask_keeps_only_whole_ones():
    from rig.bench.render import region_means, whole_regions

    x = np.arange(10 * 12 * 3, dtype=float).reshape(10, 12, 3)
    means = region_means(x, 4)  # the edge's partial rows (8, 9) are dropped
    assert means.shape == (2, 3, 3)
    np.testing.assert_allclose(means[1, 2], x[4:8, 8:12].reshape(-1, 3).mean(axis=0))
    mask = np.ones((10, 12), bool)
    mask[5, 1] = False  # a luminaire pixel: its whole region is left out
    assert whole_regions(mask, 4).tolist() == [[True, True, True], [False, True, True]]


def test_the_luminaires_pixels_grow_by_one_into_their_eight_neighbours():
    from rig.bench.render import grown

    pixels = np.zeros((5, 6), bool)
    pixels[2, 3] = True
    out = grown(pixels)
    assert out.sum() == 9 and out[1:4, 2:5].all()
    assert grown(pixels, 2).sum() == 25  # rows 0-4, columns 1-5


@pytest.mark.skipif(not LLVM.is_file(), reason="libLLVM 19 is not installed (make bench-peers)")
def test_mitsubas_halves_of_other_seeds_have_other_noise_and_of_one_seed_the_same():
    """The noise floor of ``rig bench peers --tables`` is half against half: were the seed
    lost on its way to Mitsuba's sampler the halves would agree and the floor read 0."""
    os.environ.setdefault("DRJIT_LIBLLVM_PATH", str(LLVM))
    pytest.importorskip("mitsuba", reason="make bench-peers installs Mitsuba 3")
    from rig.bench.peers import mitsuba_images

    scene = cornell_box(16, 16, Emission(illuminant_on("D65"), ("luminance_cd_m2", 5000.0)))
    spectra = solve_transport(scene, transport_settings("draft", image=False)).component_spectra()
    a, b, c = (XYZ for _, _, XYZ in mitsuba_images(scene, spectra, (16, 16, 16), (1, 2, 1)))
    np.testing.assert_array_equal(a, c)
    assert np.abs(a - b).mean() > 1e-3 * a.mean()
