"""Photographs in and out (rig.io.photos): the virtual camera's TIFF, and every kind of photo
compare-image reads, each bad one refused with an InputError naming the file."""

import json

import numpy as np
import pytest

from rig.errors import InputError
from rig.io.photos import (
    JPEG_WARNING,
    header_says_virtual,
    read_photo,
    read_xyz_exr,
    write_virtual_photo,
)
from sim.camera.sensor import CameraModel, photograph, raw_to_camera_signal
from tests.camera.dng import write_dng
from tests.camera.scenes import write_exr


def virtual_shot(size=(6, 8), seed=0):
    camera = CameraModel(sensitivities="sigma-sdmerill", white_balance="A", exposure_time_s=0.01)
    signal = np.random.default_rng(seed).uniform(0.0, 1.0, size=(*size, 3))
    return photograph(camera, signal=signal * camera.saturation_signal, seed=seed)


def test_the_virtual_photograph_round_trips_with_its_settings_and_says_virtual(tmp_path):
    import tifffile

    shot = virtual_shot()
    path = write_virtual_photo(tmp_path / "virtual.tif", shot, {"scene": "chart", "seed": 0})
    with tifffile.TiffFile(path) as tif:
        page = tif.pages[0]
        assert np.array_equal(page.asarray(), shot.dn)
        assert page.tags["Make"].value == "VIRTUAL" and "VIRTUAL" in page.software
        meta = json.loads(page.description)
    assert meta["VIRTUAL"] is True and "VIRTUAL" in meta["label"] and meta["scene"] == "chart"
    assert meta["camera"] == shot.camera.settings()
    photo = read_photo(path)
    assert (photo.kind, photo.space, photo.absolute, photo.virtual) == ("tiff", "camera",
                                                                        True, True)
    assert photo.camera == "sigma-sdmerill"
    np.testing.assert_allclose(photo.white_balance_gains, shot.camera.gains())
    np.testing.assert_allclose(photo.values, raw_to_camera_signal(shot.dn, shot.camera),
                               rtol=1e-12)
    # clipped where a channel is within 2 % of the well or the white level
    top = min(65535, 1024 + 40_000 * shot.camera.dn_per_e)
    expected = np.any(shot.dn >= 1024 + 0.98 * (top - 1024), axis=-1)
    assert np.array_equal(photo.clipped, expected) and expected.any()


def test_a_plain_16_bit_tiff_is_linear_camera_rgb_on_a_relative_scale(tmp_path):
    import tifffile

    data = np.array([[[0, 32768, 65535]]], dtype=np.uint16).repeat(3, axis=1)
    tifffile.imwrite(tmp_path / "plain.tiff", data, photometric="rgb")
    photo = read_photo(tmp_path / "plain.tiff")
    assert (photo.space, photo.absolute, photo.virtual) == ("camera", False, False)
    np.testing.assert_allclose(photo.values[0, 0], [0, 32768 / 65535, 1.0])
    assert photo.clipped.all()  # the blue channel is at full scale
    tifffile.imwrite(tmp_path / "planar.tif", data.transpose(2, 0, 1), photometric="rgb",
                     planarconfig="separate")
    np.testing.assert_allclose(read_photo(tmp_path / "planar.tif").values, photo.values)


def test_8_bit_images_are_read_as_srgb_with_the_display_referred_warning(tmp_path):
    import tifffile
    from PIL import Image

    data = np.full((4, 4, 3), 188, dtype=np.uint8)  # sRGB 188 is linear 0.5
    Image.fromarray(data).save(tmp_path / "shot.jpg", quality=100)
    tifffile.imwrite(tmp_path / "shot8.tif", data, photometric="rgb")
    for name in ("shot.jpg", "shot8.tif"):
        photo = read_photo(tmp_path / name)
        assert photo.space == "sRGB" and not photo.absolute
        np.testing.assert_allclose(photo.values, 0.5, atol=0.01)
        assert len(photo.warnings) == 1 and JPEG_WARNING in photo.warnings[0]
        assert name in photo.warnings[0]


def test_exr_photos_in_xyz_or_camera_rgb_and_the_virtual_header(tmp_path):
    image = np.random.default_rng(0).uniform(0, 5, size=(3, 4, 3))
    write_exr(tmp_path / "xyz.exr", image, header={"VIRTUAL": "virtual lab"})
    write_exr(tmp_path / "rgb.exr", image, channels="RGB")
    photo = read_photo(tmp_path / "xyz.exr")
    assert (photo.space, photo.absolute, photo.virtual) == ("XYZ", True, True)
    np.testing.assert_allclose(photo.values, image.astype(np.float32))
    photo = read_photo(tmp_path / "rgb.exr")
    assert (photo.space, photo.absolute, photo.virtual) == ("camera", False, False)
    np.testing.assert_allclose(photo.values, image.astype(np.float32))
    XYZ, header, virtual = read_xyz_exr(tmp_path / "xyz.exr")
    assert virtual and XYZ.dtype == np.float64 and header["VIRTUAL"] == "virtual lab"
    assert header_says_virtual({"simulated": "VIRTUAL lab characterisation"})
    assert not header_says_virtual({"owner": "lab", "comments": "a real render"})


def test_a_camera_raw_file_is_read_linear_without_white_balance(tmp_path):
    """A DNG made here (RGGB mosaic, black 64, white 4095) through rawpy: half size, so
    each 2x2 block is one pixel, and value / 65535 is (DN - black) / (white - black)."""
    rawpy = pytest.importorskip("rawpy")
    rng = np.random.default_rng(5)
    dn = rng.integers(64, 4096, size=(12, 16, 3))
    dn[0, 0] = 4095  # one saturated pixel
    path = write_dng(tmp_path / "tiny.dng", dn)
    try:
        photo = read_photo(path)
    except InputError as error:  # a LibRaw built without DNG support
        if "LibRaw" in str(error):
            pytest.skip(f"this rawpy's LibRaw cannot read the test DNG: {error}")
        raise
    # rawpy itself (not our reader) sees the file as written: an RGGB mosaic of twice the
    # pixels, black 64 and white 4095 (the scale the expected values below take)
    with rawpy.imread(str(path)) as raw:
        assert raw.raw_image_visible.shape == (24, 32)
        assert raw.raw_pattern.tolist() == [[0, 1], [3, 2]] and raw.color_desc == b"RGBG"
        assert raw.white_level == 4095 and list(raw.black_level_per_channel) == [64] * 4
    assert (photo.kind, photo.space, photo.absolute, photo.virtual) == ("raw", "camera",
                                                                        False, False)
    expected = (dn - 64) / (4095 - 64)
    np.testing.assert_allclose(photo.values, expected, atol=1.5 / 65535)
    assert photo.clipped[0, 0] and photo.clipped.sum() == np.any(expected >= 0.98, -1).sum()
    # as-shot multipliers kept (AsShotNeutral 0.5, 1, 0.8: gains 2, 1, 1.25), not applied
    np.testing.assert_allclose(photo.white_balance_gains, [2.0, 1.0, 1.25], rtol=1e-3)


# -- refusals ----------------------------------------------------------------------------

def garbage(path, data=b"this is not an image at all\n"):
    path.write_bytes(data)
    return path


@pytest.mark.parametrize("name,data,message", [
    ("photo.tif", b"this is text\n", "not a TIFF file"),
    ("photo.tif", b"II*\x00\xff\xff\xff\x7f", "the TIFF file cannot be read"),
    ("photo.exr", b"text, not EXR\n", "not an OpenEXR file"),
    ("photo.exr", b"\x76\x2f\x31\x01\x02\x00\x00\x00garbage", "the OpenEXR file cannot be read"),
    ("photo.jpg", b"text, not JPEG\n", "not a JPEG file"),
    ("photo.jpg", b"\xff\xd8\xff\xe0 truncated", "the JPEG file cannot be read"),
    ("photo.nef", b"text, not a raw file\n", "not a camera raw file that LibRaw can read"),
    ("photo.dng", b"", "the file is empty"),
])
def test_unreadable_files_are_named_with_what_is_wrong(tmp_path, name, data, message):
    path = garbage(tmp_path / name, data)
    with pytest.raises(InputError, match=message) as caught:
        read_photo(path)
    assert str(path) in str(caught.value) and "\n" not in str(caught.value)


def test_missing_files_folders_and_wrong_shapes(tmp_path):
    import tifffile

    with pytest.raises(InputError, match="no such file"):
        read_photo(tmp_path / "absent.tif")
    with pytest.raises(InputError, match="is a folder"):
        read_photo(tmp_path)
    tifffile.imwrite(tmp_path / "grey.tif", np.zeros((4, 4), np.uint16))
    with pytest.raises(InputError, match=r"expected RGB"):
        read_photo(tmp_path / "grey.tif")
    tifffile.imwrite(tmp_path / "float.tif", np.zeros((4, 4, 3), np.float32), photometric="rgb")
    with pytest.raises(InputError, match="expected 16-bit"):
        read_photo(tmp_path / "float.tif")
    write_exr(tmp_path / "depth.exr", np.zeros((2, 2, 1)), channels="Z")
    with pytest.raises(InputError, match="expected X, Y, Z"):
        read_xyz_exr(tmp_path / "depth.exr")
    with pytest.raises(InputError, match="expected X, Y, Z or R, G, B"):
        read_photo(tmp_path / "depth.exr")


def test_a_virtual_tiff_with_garbled_settings_is_refused(tmp_path):
    import tifffile

    description = json.dumps({"VIRTUAL": True, "camera": {"black_level_dn": 10}})
    tifffile.imwrite(tmp_path / "bad.tif", np.zeros((2, 2, 3), np.uint16), photometric="rgb",
                     description=description, metadata=None)
    with pytest.raises(InputError, match="metadata lacks or garbles"):
        read_photo(tmp_path / "bad.tif")
