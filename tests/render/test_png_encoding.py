"""The fast image path of ``rig render --run``: the 8-bit sRGB encoder against the exact
mapping, and our PNG writer read back by Pillow (an independent decoder)."""

from __future__ import annotations

import io

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from PIL import Image

from rig.io.images import Srgb8Encoder, XYZ_to_display, png_bytes


def random_XYZ(seed: int, height: int, width: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    XYZ = rng.uniform(0.0, 120.0, (height, width, 3))  # some beyond the exposure: clipped
    XYZ[0, 0] = 0.0
    return XYZ


@given(seed=st.integers(0, 2**32 - 1), height=st.integers(1, 17), width=st.integers(1, 17),
       exposure=st.floats(1.0, 500.0))
def test_the_encoder_is_within_one_step_of_the_exact_mapping(seed, height, width, exposure):
    XYZ = random_XYZ(seed, height, width)
    exact = np.round(XYZ_to_display(XYZ, exposure) * 255).astype(int)
    fast = Srgb8Encoder(exposure)(XYZ).astype(int)
    assert fast.dtype == np.int64 and fast.shape == exact.shape
    assert np.abs(fast - exact).max() <= 1


@given(seed=st.integers(0, 2**32 - 1), height=st.integers(1, 33), width=st.integers(1, 33),
       level=st.integers(0, 9))
def test_pillow_reads_back_every_pixel_and_the_text(seed, height, width, level):
    pixels = np.random.default_rng(seed).integers(0, 256, (height, width, 3), dtype=np.uint8)
    metadata = {"pattern": "R=600,G=1000,B=1000,Y=1000", "exposure": "42 cd/m^2",
                "note": "ΔE*ab and 光 are not Latin-1"}  # an iTXt chunk
    data = png_bytes(pixels, metadata, compress_level=level)
    with Image.open(io.BytesIO(data)) as image:
        image.load()  # checks the chunks' CRCs and the zlib stream
        assert image.mode == "RGB" and image.size == (width, height)
        assert np.array_equal(np.asarray(image), pixels)
        assert image.text == metadata
