"""The alignment and region rules of sim.camera.image_comparison, on small arrays."""

import numpy as np
import pytest

from sim.camera.image_comparison import (
    ImageComparisonError,
    alignment_rule,
    area_average,
    automatic_region,
    compare_images,
)


def test_area_average_is_the_block_mean_for_whole_factors_and_keeps_the_total():
    image = np.random.default_rng(0).uniform(size=(6, 9, 3))
    blocks = image.reshape(2, 3, 3, 3, 3).mean(axis=(1, 3))
    np.testing.assert_allclose(area_average(image, 2, 3), blocks, rtol=1e-12)
    odd = area_average(image, 4, 7)  # fractional overlaps
    assert odd.mean(axis=(0, 1)) == pytest.approx(image.mean(axis=(0, 1)), rel=1e-12)


def test_area_average_marks_every_output_that_a_missing_input_touches():
    image = np.ones((4, 4))
    image[0, 0] = np.nan
    out = area_average(image, 2, 2)
    assert np.isnan(out[0, 0]) and np.all(out[[0, 1, 1], [1, 0, 1]] == 1.0)


@pytest.mark.parametrize("a,b,ok", [((32, 48), (32, 48), True), ((32, 48), (64, 96), True),
                                    ((171, 256), (4000, 6000), True),  # 1.497 vs 1.5
                                    ((32, 48), (32, 50), False), ((32, 48), (48, 32), False),
                                    ((32, 48), (31, 49), False)])
def test_alignment_needs_one_aspect_ratio_within_a_pixel(a, b, ok):
    if ok:
        assert alignment_rule(a, b)
    else:
        with pytest.raises(ImageComparisonError, match=r"\(width x height\)"):
            alignment_rule(a, b)


def test_the_automatic_region_keeps_the_middle_of_both_luminance_distributions():
    render_Y = np.linspace(1, 100, 100).reshape(10, 10)
    photo_Y = render_Y * 2
    valid = np.ones((10, 10), bool)
    valid[0, 0] = False  # clipped, say
    region = automatic_region(render_Y, photo_Y, valid)
    kept = render_Y[region]
    assert not region[0, 0] and kept.min() >= np.percentile(render_Y[valid], 5)
    assert kept.max() <= np.percentile(render_Y[valid], 95) and 80 <= region.sum() <= 92


def test_compare_images_with_no_usable_pixel_names_both_images():
    zeros = np.zeros((8, 8, 3))
    with pytest.raises(ImageComparisonError, match="R against P: .* 0 usable pixels"):
        compare_images(zeros, zeros, np.zeros((8, 8), bool), names=("R", "P"))
