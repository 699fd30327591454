"""``rig compare-image`` end to end on synthetic images whose answer is known: a render of
the 24 ColorChecker patches (flat, 8x8 pixels each) under D65, set against

- OpenEXR photographs in XYZ derived from it (a known brightness factor, one patch moved
  by a known ΔE00, other sizes), where the ΔE map and the ratio are exact;
- its virtual photograph (16-bit TIFF) and a DNG of the same, where each patch's ΔE00 is
  the chart fit's own error for that patch;

and every bad input as one line with its exit status (docs/errors.md)."""

import json

import colour
import numpy as np
import pytest

from sim.camera.sensor import (
    CameraModel,
    auto_exposure_time_s,
    fit_camera_to_XYZ,
    photograph,
    radiance_to_camera_signal,
)
from tests.camera.dng import write_dng
from tests.camera.scenes import chart_radiance, tile, write_exr

WHITE_Y = 100.0
"""The chart is lit so that a perfect white has 100 cd/m^2."""
D65_xy = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """The chart's radiance, render and photographs, written once for the module."""
    from rig.io.photos import write_virtual_photo
    from sim.camera.sensor import cie_1931_observer

    folder = tmp_path_factory.mktemp("scene")
    radiance = chart_radiance("D65", WHITE_Y)  # (24, W)
    patch_XYZ = cie_1931_observer().integrate(radiance)
    write_exr(folder / "render.exr", tile(patch_XYZ))
    write_exr(folder / "render-virtual.exr", tile(patch_XYZ),
              header={"simulated": "VIRTUAL lab characterisation (simulated instruments)"})
    write_exr(folder / "render-16px.exr", tile(patch_XYZ, 16))
    camera = CameraModel(sensitivities="nikon-5100", white_balance="D65")
    signal = radiance_to_camera_signal(tile(radiance, 1), camera.observer())
    camera = camera.with_exposure(auto_exposure_time_s(camera, signal, target=0.7))
    shot = photograph(camera, radiance=tile(radiance), noise=False)
    write_virtual_photo(folder / "photo.tif", shot, {"scene": "ColorChecker under D65"})
    noisy = photograph(camera, radiance=tile(radiance), seed=11)
    write_virtual_photo(folder / "noisy.tif", noisy, {"seed": 11})
    return {"folder": folder, "XYZ": patch_XYZ, "camera": camera, "signal": signal,
            "render": folder / "render.exr", "photo": folder / "photo.tif",
            "noisy": folder / "noisy.tif", "virtual_render": folder / "render-virtual.exr",
            "render_16px": folder / "render-16px.exr"}


def summary_of(out) -> dict:
    return json.loads((out / "summary.json").read_text())


def run_compare(rig, render, photo, out, *extra, camera="nikon-5100"):
    code, stdout, err = rig("compare-image", render, photo, "--camera", camera, "--out", out,
                            *extra)
    return code, stdout, err


# -- known answers -----------------------------------------------------------------------

def test_an_exr_photo_with_a_known_brightness_and_one_moved_patch(rig, scene, tmp_path):
    XYZ = scene["XYZ"].copy() * 0.8
    moved = 7  # "orange yellow"
    XYZ[moved, 0] *= 1.05  # X up 5 %, Y unchanged: the ratio keeps 0.8 on it too
    write_exr(tmp_path / "photo.exr", tile(XYZ))
    out = tmp_path / "out"
    code, stdout, err = run_compare(rig, scene["render"], tmp_path / "photo.exr", out,
                                    "--white-luminance", WHITE_Y, "--json")
    assert code == 0, err
    summary = summary_of(out)
    assert json.loads(stdout) == summary
    assert summary["brightness_ratio"] == pytest.approx(0.8, rel=1e-6)
    assert summary["photo"]["space"] == "XYZ" and summary["chart_fit"] is None
    assert summary["virtual"] is False and summary["label"] is None
    expected = colour.delta_E(colour.XYZ_to_Lab(scene["XYZ"][moved] / WHITE_Y, D65_xy),
                              colour.XYZ_to_Lab(XYZ[moved] / 0.8 / WHITE_Y, D65_xy),
                              method="CIE 2000")
    valid = summary["delta_e00"]["valid"]
    assert valid["n"] == 24 * 64
    assert valid["max"] == pytest.approx(expected, rel=1e-4)  # float32 images
    assert valid["mean"] == pytest.approx(expected / 24, rel=1e-3)  # one patch of 24
    assert valid["median"] < 1e-3
    for name in ("side_by_side.png", "delta_e00.png"):
        assert (out / name).stat().st_size > 1000


def test_the_virtual_photograph_differs_from_its_render_by_the_chart_fit_only(rig, scene,
                                                                              tmp_path):
    """Noise-free virtual photograph of the chart, compared without the division by the
    ratio: each patch's ΔE00 is the fit's own error on it (the fit is made on the same
    chart under the same light), to the 16-bit quantisation."""
    fit = fit_camera_to_XYZ("nikon-5100", "D65")
    out = tmp_path / "out"
    code, stdout, err = run_compare(rig, scene["render"], scene["photo"], out,
                                    "--white-luminance", WHITE_Y, "--absolute")
    assert code == 0, err
    summary = summary_of(out)
    assert summary["chart_fit"]["delta_e00_mean"] == pytest.approx(fit.mean_delta_E00)
    assert summary["photo_absolute"] is True and summary["photo"]["camera_in_file"] == \
        "nikon-5100"
    valid = summary["delta_e00"]["valid"]
    assert valid["n"] == 24 * 64
    assert valid["mean"] == pytest.approx(fit.mean_delta_E00, abs=0.01)
    assert valid["max"] == pytest.approx(fit.max_delta_E00, abs=0.02)
    assert valid["median"] == pytest.approx(np.median(np.repeat(fit.delta_E00, 64)), abs=0.02)
    # absolute: the ratio is the fit's luminance error, near 1 (median over the region)
    assert summary["brightness_ratio"] == pytest.approx(1.0, abs=0.02)
    assert "VIRTUAL" in stdout


def test_a_region_of_one_patch_gives_that_patchs_ratio(rig, scene, tmp_path):
    fit = fit_camera_to_XYZ("nikon-5100", "D65")
    patch = 13  # row 2, column 1: pixels x 8..16, y 16..24
    radiance = chart_radiance("D65", WHITE_Y)[patch]
    camera = CameraModel()
    fitted_Y = (radiance_to_camera_signal(radiance, camera.observer()) @ fit.matrix.T)[1]
    out = tmp_path / "out"
    code, _, err = run_compare(rig, scene["render"], scene["photo"], out,
                               "--region", "8,16,16,24")
    assert code == 0, err
    summary = summary_of(out)
    assert summary["region"]["rule"] == "rectangle" and summary["region"]["pixels"] == 64
    assert summary["region"]["rectangle_x0_y0_x1_y1"] == [8, 16, 16, 24]
    assert summary["brightness_ratio"] == pytest.approx(fitted_Y / scene["XYZ"][patch, 1],
                                                        rel=2e-4)
    # divided by its own ratio, the patch differs from the render in chromaticity only
    assert summary["delta_e00"]["region"]["max"] < fit.delta_E00[patch] + 0.05


def test_the_automatic_region_drops_the_darkest_and_brightest_patches(rig, scene, tmp_path):
    out = tmp_path / "out"
    code, _, err = run_compare(rig, scene["render"], scene["photo"], out)
    assert code == 0, err
    region = summary_of(out)["region"]
    assert region["rule"] == "automatic" and region["percentiles"] == [5.0, 95.0]
    # 5 % of 24 patches at each end: the white and the black patch fall out
    assert region["pixels"] == 22 * 64


@pytest.mark.parametrize("photo_px,render", [(16, "render"), (12, "render"),
                                             (8, "render_16px")])
def test_other_sizes_of_one_aspect_are_area_averaged_to_the_smaller(rig, scene, tmp_path,
                                                                    photo_px, render):
    XYZ = scene["XYZ"] * 0.5
    write_exr(tmp_path / "photo.exr", tile(XYZ, photo_px))
    out = tmp_path / "out"
    code, _, err = run_compare(rig, scene[render], tmp_path / "photo.exr", out,
                               "--white-luminance", WHITE_Y)
    assert code == 0, err
    summary = summary_of(out)
    assert summary["size"] == {"width": 48, "height": 32}
    assert "area-averaged down" in summary["alignment"]
    assert summary["brightness_ratio"] == pytest.approx(0.5, rel=1e-6)
    assert summary["delta_e00"]["valid"]["max"] < 1e-3


def test_noise_shows_in_the_map_and_not_in_the_ratio(rig, scene, tmp_path):
    out = tmp_path / "out"
    code, _, err = run_compare(rig, scene["render"], scene["noisy"], out,
                               "--white-luminance", WHITE_Y)
    assert code == 0, err
    summary = summary_of(out)
    fit = fit_camera_to_XYZ("nikon-5100", "D65")
    assert summary["brightness_ratio"] == pytest.approx(1.0, abs=0.02)
    assert summary["delta_e00"]["valid"]["mean"] > fit.mean_delta_E00  # noise adds
    assert summary["delta_e00"]["valid"]["mean"] < fit.mean_delta_E00 + 1.5


def test_a_raw_photograph_through_rawpy(rig, scene, tmp_path):
    """The chart's camera signal as a 12-bit DNG (black 64): read through LibRaw on a
    relative scale, so the ratio is a calibration factor, and ΔE00 (after division by it)
    near the fit's own."""
    pytest.importorskip("rawpy")
    signal = scene["signal"]
    scaled = signal / signal.max() * 0.9 * (4095 - 64)
    dn = np.rint(64 + tile(scaled.reshape(24, 3), 8)).astype(np.uint16)
    path = write_dng(tmp_path / "chart.dng", dn)
    out = tmp_path / "out"
    code, _, err = run_compare(rig, scene["render"], path, out, "--white-luminance", WHITE_Y)
    if code == 2 and "LibRaw" in err:
        pytest.skip(f"this rawpy's LibRaw cannot read the test DNG: {err.strip()}")
    assert code == 0, err
    summary = summary_of(out)
    assert summary["photo"]["kind"] == "raw" and summary["photo_absolute"] is False
    assert "relative units" in summary["brightness_ratio_unit"]
    fit = fit_camera_to_XYZ("nikon-5100", "D65")
    assert summary["delta_e00"]["region"]["mean"] == pytest.approx(fit.mean_delta_E00, abs=0.3)


# -- VIRTUAL everywhere ------------------------------------------------------------------

@pytest.mark.parametrize("render,photo", [("virtual_render", "exr"), ("render", "photo")])
def test_anything_virtual_says_virtual_in_every_output(rig, scene, tmp_path, render, photo):
    from PIL import Image

    if photo == "exr":
        write_exr(tmp_path / "photo.exr", tile(scene["XYZ"]))
        photo_path = tmp_path / "photo.exr"
    else:
        photo_path = scene[photo]
    out = tmp_path / "out"
    code, stdout, err = run_compare(rig, scene[render], photo_path, out)
    assert code == 0, err
    summary = summary_of(out)
    assert summary["virtual"] is True and "VIRTUAL" in summary["label"]
    assert stdout.startswith("VIRTUAL")
    for name in ("side_by_side.png", "delta_e00.png"):
        with Image.open(out / name) as image:
            assert "VIRTUAL" in image.info["Description"] and image.info["VIRTUAL"] == "yes"


def test_real_inputs_say_nothing_virtual(rig, scene, tmp_path):
    from PIL import Image

    write_exr(tmp_path / "photo.exr", tile(scene["XYZ"]))
    out = tmp_path / "out"
    code, stdout, err = run_compare(rig, scene["render"], tmp_path / "photo.exr", out)
    assert code == 0, err
    assert "VIRTUAL" not in stdout and "VIRTUAL" not in (out / "summary.json").read_text()
    with Image.open(out / "delta_e00.png") as image:
        assert "VIRTUAL" not in image.info


# -- display-referred and display options ------------------------------------------------

def test_an_8_bit_jpeg_is_compared_with_a_one_line_warning(rig, scene, tmp_path):
    from PIL import Image

    from sim.camera.image_comparison import XYZ_to_display

    shown = XYZ_to_display(tile(scene["XYZ"]), WHITE_Y)
    Image.fromarray(np.round(shown * 255).astype(np.uint8)).save(tmp_path / "shot.jpg",
                                                                  quality=95)
    out = tmp_path / "out"
    code, _, err = run_compare(rig, scene["render"], tmp_path / "shot.jpg", out)
    assert code == 0
    assert one_line(err).startswith("rig compare-image: warning: PHOTO")
    assert "display-referred" in err
    summary = summary_of(out)
    assert summary["photo"]["space"] == "sRGB" and len(summary["warnings"]) == 1
    assert summary["chart_fit"] is None


def test_white_balance_as_shot_and_by_name_change_the_display_only(rig, scene, tmp_path):
    ratios = []
    for choice in ("none", "as-shot", "A"):
        out = tmp_path / choice
        code, _, err = run_compare(rig, scene["render"], scene["photo"], out,
                                   "--white-balance", choice)
        assert code == 0, err
        summary = summary_of(out)
        ratios.append((summary["brightness_ratio"], summary["delta_e00"]["valid"]["mean"]))
        assert summary["display"]["white_balance"] == choice
    assert ratios[0] == ratios[1] == ratios[2]
    # the photo was white-balanced for D65: as-shot adapts from (nearly) D65's white
    as_shot = summary_of(tmp_path / "as-shot")["display"]["white_xy"]
    assert as_shot == pytest.approx(list(D65_xy), abs=0.01)


# -- bad input ---------------------------------------------------------------------------

def bad_cases(scene, tmp_path):
    (tmp_path / "garbage.tif").write_text("not a tiff\n")
    (tmp_path / "garbage.exr").write_text("not an exr\n")
    (tmp_path / "a-file").write_text("x")
    write_exr(tmp_path / "wide.exr", np.ones((32, 50, 3)))
    write_exr(tmp_path / "rgb.exr", np.ones((32, 48, 3)), channels="RGB")
    write_exr(tmp_path / "black.exr", np.zeros((32, 48, 3)))
    write_exr(tmp_path / "same.exr", tile(scene["XYZ"]))
    render, photo = scene["render"], scene["photo"]
    return [
        ([tmp_path / "absent.exr", photo], "RENDER", "no such file"),
        ([render, tmp_path / "absent.tif"], "PHOTO", "no such file"),
        ([render, photo, "--camera", "canon-5d"], "camera 'canon-5d'", "allowed are nikon-5100"),
        ([render, tmp_path / "wide.exr"], "50x32", "48x32"),
        ([render, tmp_path / "garbage.tif"], "garbage.tif", "not a TIFF file"),
        ([tmp_path / "garbage.exr", photo], "garbage.exr", "not an OpenEXR file"),
        ([tmp_path / "rgb.exr", photo], "rgb.exr", "expected X, Y, Z"),
        ([render, photo, "--region", "0,0,99,10"], "--region", "<= 48"),
        ([render, photo, "--region", "a,b"], "--region", "four whole numbers"),
        ([render, photo, "--camera", "sigma-sdmerill"], "nikon-5100", "--camera names"),
        ([render, tmp_path / "black.exr"], "usable pixels", "at least 16"),
        ([render, tmp_path / "same.exr", "--white-balance", "as-shot"], "as-shot",
         "records no white-balance"),
        ([render, photo, "--white-balance", "purple"], "--white-balance", "allowed"),
        ([render, photo, "--chart-illuminant", "Q7"], "--chart-illuminant", "allowed"),
        ([render, photo, "--white-luminance", "nan"], "--white-luminance", "positive"),
        ([render, photo, "--out", tmp_path / "a-file"], "--out", "is a file"),
    ]


def test_every_bad_input_is_one_line_with_exit_2(rig, scene, tmp_path):
    for args, first, second in bad_cases(scene, tmp_path):
        argv = ["compare-image", *args]
        if "--camera" not in argv:
            argv += ["--camera", "nikon-5100"]
        if "--out" not in argv:
            argv += ["--out", tmp_path / "out"]
        code, stdout, err = rig(*argv)
        line = one_line(err)
        assert code == 2, (args, err)
        assert line.startswith("rig compare-image: error: "), line
        assert first in line and second in line, (args, line)


def test_a_camera_raw_reader_failure_is_one_line_even_from_a_child_process(rig_process, scene,
                                                                           tmp_path):
    """LibRaw's and tifffile's own complaints must not reach the terminal beside ours."""
    (tmp_path / "photo.nef").write_bytes(b"\x00" * 4096)
    code, _, err = rig_process("compare-image", scene["render"], tmp_path / "photo.nef",
                               "--camera", "nikon-5100", "--out", tmp_path / "out")
    assert code == 2 and "not a camera raw file that LibRaw can read" in one_line(err)
    (tmp_path / "photo.tif").write_bytes(b"II*\x00\xff\xff\xff\x7f")
    code, _, err = rig_process("compare-image", scene["render"], tmp_path / "photo.tif",
                               "--camera", "nikon-5100", "--out", tmp_path / "out")
    assert code == 2 and "the TIFF file cannot be read" in one_line(err)
