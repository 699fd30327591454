"""A render against a photograph in one colour space (``rig compare-image``, the report's
comparison images): :func:`compare_photo` reads the photograph
(:func:`rig.io.photos.read_photo`: raw, 16-bit TIFF, OpenEXR, or an 8-bit JPEG with a
warning), brings it into XYZ (camera RGB through the 3x3 matrix fitted on a colour chart
for the camera, whose own error is reported; XYZ as it is; sRGB through its matrix), and
:func:`sim.camera.image_comparison.compare_images` aligns the sizes, chooses the region, takes the
brightness ratio and the ΔE00 map. Rules and the summary's schema: docs/photographs.md.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from rig.errors import InputError

SCHEMA = "spectral-rig compare-image summary 1"
FILES = {"side_by_side": "side_by_side.png", "delta_e00_map": "delta_e00.png",
         "summary": "summary.json"}
VIRTUAL_TEXT = ("VIRTUAL: the render or the photograph comes from the virtual lab or the "
                "virtual camera (simulated), not from measurement")


def chart_illuminant(text: str):
    """A CIE illuminant name as it is, or the one spectrum of a CSV on the canonical grid."""
    from sim.colour.datasets import illuminant_on
    from sim.errors import SpectrumError

    try:
        illuminant_on(text)
        return text, text
    except SpectrumError:
        if not text.lower().endswith(".csv"):
            import colour

            raise InputError(f"--chart-illuminant {text!r}: allowed are a CIE illuminant "
                             f"({', '.join(sorted(colour.SDS_ILLUMINANTS)[:6])}, ...) or a "
                             "spectra CSV with one spectrum") from None
    from rig.io.tables import read_spectra_csv
    from sim.colour.grid import resample_spectra

    names, wavelength_nm, values = read_spectra_csv(text)
    if len(names) != 1:
        raise InputError(f"--chart-illuminant {text}: has {len(names)} spectra; give one")
    spectrum = resample_spectra(wavelength_nm, values, names=names).values[0]
    return spectrum, f"{names[0]} ({text})"


def compare_photo(render, photo, camera: str, *, region: str | None = None,
                  chart_illuminant_text: str = "D65", chart: str | None = None,
                  white: str = "D65", white_luminance: float | None = None,
                  white_balance: str = "none", absolute: bool = False):
    """Compare the XYZ render ``render`` (an OpenEXR path) with the photograph ``photo``
    through ``camera``'s chart fit: ``(summary, images)``, the summary as
    ``summary.json`` holds it (docs/photographs.md), the images the display RGB of both
    and the ΔE00 map for :func:`rig.report.photo_figures.write_figures`."""
    from rig.io.photos import read_photo, read_xyz_exr
    from sim.camera.image_comparison import (
        XYZ_to_display,
        compare_images,
        describe_size,
        parse_region,
        photo_to_XYZ,
    )
    from sim.camera.sensor import (
        CHARTS,
        camera_observer,
        dataset_name,
        fit_camera_to_XYZ,
        short_name,
    )

    chart = chart or CHARTS[0]
    camera = short_name(camera)
    observer = camera_observer(camera)
    render_XYZ, render_header, render_virtual = read_xyz_exr(render, "RENDER")
    photo_file = photo
    photo = read_photo(photo, "PHOTO")
    if photo.camera is not None and short_name(photo.camera) != camera:
        raise InputError(f"PHOTO {photo_file}: was taken by the virtual camera with "
                         f"{photo.camera} sensitivities, but --camera names {camera}")
    warnings = list(photo.warnings)
    fit = None
    if photo.space == "camera":
        illuminant, illuminant_label = chart_illuminant(chart_illuminant_text)
        fit = fit_camera_to_XYZ(observer, illuminant, chart)
        fit_summary = {**fit.summary(), "illuminant": illuminant_label}
        space = (f"XYZ: the photograph's camera RGB through the {camera} chart fit "
                 f"(mean ΔE00 {fit.mean_delta_E00:.2f} on the chart)")
    else:
        fit_summary = None
        space = ("XYZ: the photograph's XYZ as stored" if photo.space == "XYZ" else
                 "XYZ: the photograph's sRGB through the sRGB matrix (camera fit not used)")
    photo_XYZ = photo_to_XYZ(photo.values, photo.space, fit)
    rectangle = None
    if region is not None:
        size = (min(render_XYZ.shape[0], photo_XYZ.shape[0]),
                min(render_XYZ.shape[1], photo_XYZ.shape[1]))
        rectangle = parse_region(region, size)
    display_white = display_white_point(white_balance, photo, fit)
    result = compare_images(render_XYZ, photo_XYZ, photo.clipped, rectangle=rectangle,
                            white=white, white_Y=white_luminance, absolute=absolute,
                            names=(f"RENDER {render}", f"PHOTO {photo_file}"))
    exposure = result.white_Y
    images = {
        "render": XYZ_to_display(result.render_XYZ, exposure, display_white),
        "photo": XYZ_to_display(result.photo_XYZ, exposure, display_white),
        "delta_E00": result.delta_E00,
        "rectangle": rectangle,
    }
    virtual = bool(render_virtual or photo.virtual)
    summary = {
        "schema": SCHEMA,
        "virtual": virtual,
        "label": VIRTUAL_TEXT if virtual else None,
        "render": {"path": str(render), "size": describe_size(render_XYZ.shape),
                   "virtual": bool(render_virtual), "unit": "XYZ, cd/m^2"},
        "photo": {"path": str(photo_file), "kind": photo.kind, "space": photo.space,
                  "absolute": photo.absolute, "how_read": photo.how_read,
                  "size": describe_size(photo.values.shape), "virtual": photo.virtual,
                  "camera_in_file": photo.camera,
                  "white_balance_gains_as_shot": (list(photo.white_balance_gains)
                                                  if photo.white_balance_gains else None),
                  "clipped_pixels": int(photo.clipped.sum())},
        "camera": {"name": camera, "dataset": dataset_name(camera),
                   "measured_nm": list(observer.measured_nm),
                   "outside_measured_range": "zero"},
        "chart_fit": fit_summary,
        "comparison_space": space,
        **result.summary(),
        "brightness_ratio_unit": ("photo Y / render Y, both cd/m^2" if photo.absolute else
                                  "photo Y in the photograph's relative units per cd/m^2 of "
                                  "render (a calibration factor, not an absolute ratio)"),
        "photo_absolute": photo.absolute,
        "display": {"exposure_Y_cd_m2": exposure,
                    "white_balance": white_balance,
                    "white_xy": (None if display_white is None
                                 else [float(v) for v in np.ravel(display_white)]),
                    "tone_curve": "srgb", "photo_divided_by_ratio": not absolute},
        "warnings": warnings,
        "files": dict(FILES),
    }
    return summary, images


def summary_text(summary: dict) -> str:
    """``summary.json``'s text: strict JSON (no NaN), indented."""
    from rig.io.json_output import plain

    return json.dumps(plain(summary), indent=2, allow_nan=False) + "\n"


def display_white_point(choice: str, photo, fit):
    """The white shown neutral on the display (None: no adaptation)."""
    from sim.colour.datasets import white_xy
    from sim.colour.tristimulus import XYZ_to_xy
    from sim.errors import SimError

    if choice == "none":
        return None
    if choice == "as-shot":
        if photo.white_balance_gains is None or fit is None:
            raise InputError("--white-balance as-shot: the photograph records no white-balance "
                             "gains in camera RGB; give none, an illuminant or x,y")
        white_signal = 1.0 / np.asarray(photo.white_balance_gains)
        return XYZ_to_xy(white_signal @ fit.matrix.T)
    try:
        return white_xy(choice)
    except SimError as error:
        raise InputError(f"--white-balance {choice!r}: {error}; or none, as-shot") from None


def format_summary(summary: dict, out: Path) -> str:
    lines = []
    if summary["virtual"]:
        lines.append(VIRTUAL_TEXT)
    photo = summary["photo"]
    lines.append(f"render {summary['render']['path']} ({summary['render']['size']}) against "
                 f"photograph {photo['path']} ({photo['kind']}, {photo['size']})")
    lines.append(f"alignment: {summary['alignment']}")
    lines.append(f"compared in {summary['comparison_space']}")
    fit = summary["chart_fit"]
    if fit is not None:
        lines.append(f"chart fit ({fit['chart']} under {fit['illuminant']}): ΔE00 mean "
                     f"{fit['delta_e00_mean']:.3f}, max {fit['delta_e00_max']:.3f}")
    region = summary["region"]
    lines.append(f"brightness ratio (photo / render luminance, median over the "
                 f"{region['rule']} region of {region['pixels']} pixels): "
                 f"{summary['brightness_ratio']:.4g}"
                 + ("" if summary["photo_absolute"] else " (photo in relative units)"))
    for key, label in (("region", "region"), ("valid", "all valid pixels")):
        s = summary["delta_e00"][key]
        if s["n"]:
            lines.append(f"ΔE00 over {label} ({s['n']} px): mean {s['mean']:.3f}  median "
                         f"{s['median']:.3f}  p95 {s['p95']:.3f}  max {s['max']:.3f}")
    lines.append(f"-> {out / FILES['side_by_side']}, {out / FILES['delta_e00_map']}, "
                 f"{out / FILES['summary']}")
    return "\n".join(lines)
