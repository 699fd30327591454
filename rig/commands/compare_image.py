"""``rig compare-image RENDER.exr PHOTO --camera CAMERA --out DIR``: a render against a photograph.

The photograph is read by :func:`rig.io.photos.read_photo` (raw, 16-bit TIFF, OpenEXR, or an
8-bit JPEG with a warning) and brought into XYZ: camera RGB through the 3x3 matrix fitted
on a colour chart for ``CAMERA`` (whose own error is reported), XYZ as it is, sRGB through
its matrix. :func:`sim.image_comparison.compare_images` aligns the sizes, chooses the
region, takes the brightness ratio and the ΔE00 map. Written into DIR:

- ``side_by_side.png``: render and photograph (divided by the brightness ratio) on one
  display exposure;
- ``delta_e00.png``: the per-pixel ΔE00 map (viridis) with its colour bar;
- ``summary.json``: every number and rule (schema in ``docs/photographs.md``).

Anything marked VIRTUAL says VIRTUAL in each of them and on stdout.
"""

from __future__ import annotations

import io
import json
import sys
from pathlib import Path

import numpy as np

from rig.commands import add_command
from rig.errors import InputError
from rig.io.json_output import plain, print_json
from rig.io.output import check_output_path, prepare_output_dir, write_output

SCHEMA = "spectral-rig compare-image summary 1"
FILES = {"side_by_side": "side_by_side.png", "delta_e00_map": "delta_e00.png",
         "summary": "summary.json"}
VIRTUAL_TEXT = ("VIRTUAL: the render or the photograph comes from the virtual lab or the "
                "virtual camera (simulated), not from measurement")


def register(subparsers) -> None:
    from sim.camera import CHARTS

    parser = add_command(
        subparsers, "compare-image",
        description="Set a render (OpenEXR, channels X, Y, Z in cd/m^2) against a photograph "
        "(camera raw, 16-bit TIFF, OpenEXR; an 8-bit JPEG with a warning): the photograph goes "
        "to XYZ through a 3x3 matrix fitted on a 24-patch colour chart for CAMERA (the fit's "
        "own ΔE00 is reported); writes side_by_side.png, delta_e00.png and summary.json into "
        "DIR. See docs/photographs.md for the alignment and region rules.")
    parser.add_argument("render", metavar="RENDER.exr")
    parser.add_argument("photo", metavar="PHOTO")
    parser.add_argument("--camera", required=True,
                        help="the camera's spectral sensitivities: nikon-5100 or sigma-sdmerill "
                        "(colour-science's NPL data)")
    parser.add_argument("--out", required=True, metavar="DIR", help="folder for the outputs "
                        "(created if absent)")
    parser.add_argument("--json", action="store_true", help="print summary.json on stdout")
    parser.add_argument("--region", metavar="x0,y0,x1,y1",
                        help="pixels of the aligned image for the brightness ratio (x1, y1 "
                        "exclusive); default: the pixels both images expose well")
    parser.add_argument("--chart-illuminant", default="D65", metavar="NAME|SPECTRUM.csv",
                        help="light on the chart for the camera fit: a CIE illuminant (default "
                        "D65) or a CSV with one spectrum (e.g. the pattern's)")
    parser.add_argument("--chart", default=CHARTS[0], choices=CHARTS,
                        help=f"colour-science reflectances for the fit (default {CHARTS[0]})")
    parser.add_argument("--white", default="D65",
                        help="chromaticity of the CIELAB white: an illuminant or x,y (default "
                        "D65)")
    parser.add_argument("--white-luminance", type=float, metavar="YN",
                        help="luminance of the CIELAB white, cd/m^2 (default: the render's 99th "
                        "percentile)")
    parser.add_argument("--white-balance", default="none", metavar="none|as-shot|NAME|x,y",
                        help="display only: the white shown neutral in side_by_side.png "
                        "(default none: the light's own colour)")
    parser.add_argument("--absolute", action="store_true",
                        help="ΔE00 of the photograph as it is, not divided by the brightness "
                        "ratio (for a photograph in absolute units)")
    parser.set_defaults(func=run)


def run(args) -> int:
    from sim.errors import SimError

    out = prepare_output_dir(args.out)
    for name in FILES.values():
        check_output_path(out / name)
    if args.white_luminance is not None and not 0 < args.white_luminance < float("inf"):
        raise InputError(f"--white-luminance {args.white_luminance}: must be a positive, "
                         "finite luminance")
    try:
        summary, images = compare(args)
    except SimError as error:
        raise InputError(str(error)) from None
    for warning in summary["warnings"]:
        print(f"rig compare-image: warning: {warning}", file=sys.stderr)
    write_figures(out, summary, images)
    text = json.dumps(plain(summary), indent=2, allow_nan=False) + "\n"
    write_output(out / FILES["summary"], text)
    if args.json:
        print_json(summary)
    else:
        print(format_summary(summary, out))
    return 0


def chart_illuminant(text: str):
    """A CIE illuminant name as it is, or the one spectrum of a CSV on the canonical grid."""
    from sim.datasets import illuminant_on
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
    from sim.spectral_grid import resample_spectra

    names, wavelength_nm, values = read_spectra_csv(text)
    if len(names) != 1:
        raise InputError(f"--chart-illuminant {text}: has {len(names)} spectra; give one")
    spectrum = resample_spectra(wavelength_nm, values, names=names).values[0]
    return spectrum, f"{names[0]} ({text})"


def compare(args):
    from rig.io.photos import read_photo, read_xyz_exr
    from sim.camera import camera_observer, dataset_name, fit_camera_to_XYZ, short_name
    from sim.image_comparison import (
        XYZ_to_display,
        compare_images,
        describe_size,
        parse_region,
        photo_to_XYZ,
    )

    camera = short_name(args.camera)
    observer = camera_observer(camera)
    render_XYZ, render_header, render_virtual = read_xyz_exr(args.render, "RENDER")
    photo = read_photo(args.photo, "PHOTO")
    if photo.camera is not None and short_name(photo.camera) != camera:
        raise InputError(f"PHOTO {args.photo}: was taken by the virtual camera with "
                         f"{photo.camera} sensitivities, but --camera names {camera}")
    warnings = list(photo.warnings)
    fit = None
    if photo.space == "camera":
        illuminant, illuminant_label = chart_illuminant(args.chart_illuminant)
        fit = fit_camera_to_XYZ(observer, illuminant, args.chart)
        fit_summary = {**fit.summary(), "illuminant": illuminant_label}
        space = (f"XYZ: the photograph's camera RGB through the {camera} chart fit "
                 f"(mean ΔE00 {fit.mean_delta_E00:.2f} on the chart)")
    else:
        fit_summary = None
        space = ("XYZ: the photograph's XYZ as stored" if photo.space == "XYZ" else
                 "XYZ: the photograph's sRGB through the sRGB matrix (camera fit not used)")
    photo_XYZ = photo_to_XYZ(photo.values, photo.space, fit)
    rectangle = None
    if args.region is not None:
        size = (min(render_XYZ.shape[0], photo_XYZ.shape[0]),
                min(render_XYZ.shape[1], photo_XYZ.shape[1]))
        rectangle = parse_region(args.region, size)
    display_white = display_white_point(args.white_balance, photo, fit)
    result = compare_images(render_XYZ, photo_XYZ, photo.clipped, rectangle=rectangle,
                            white=args.white, white_Y=args.white_luminance,
                            absolute=args.absolute,
                            names=(f"RENDER {args.render}", f"PHOTO {args.photo}"))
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
        "render": {"path": str(args.render), "size": describe_size(render_XYZ.shape),
                   "virtual": bool(render_virtual), "unit": "XYZ, cd/m^2"},
        "photo": {"path": str(args.photo), "kind": photo.kind, "space": photo.space,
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
                    "white_balance": args.white_balance,
                    "white_xy": (None if display_white is None
                                 else [float(v) for v in np.ravel(display_white)]),
                    "tone_curve": "srgb", "photo_divided_by_ratio": not args.absolute},
        "warnings": warnings,
        "files": dict(FILES),
    }
    return summary, images


def display_white_point(choice: str, photo, fit):
    """The white shown neutral on the display (None: no adaptation)."""
    from sim.datasets import white_xy
    from sim.errors import SimError
    from sim.tristimulus import XYZ_to_xy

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


# -- figures -------------------------------------------------------------------------------

def _figure_bytes(figure, virtual: bool) -> bytes:
    import matplotlib.pyplot as plt

    from rig import __version__

    metadata = {"Software": f"spectral-rig {__version__} compare-image"}
    if virtual:
        metadata["Description"] = VIRTUAL_TEXT
        metadata["VIRTUAL"] = "yes"
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", metadata=metadata)
    plt.close(figure)
    return buffer.getvalue()


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _outline(ax, rectangle) -> None:
    if rectangle is None:
        return
    from matplotlib.patches import Rectangle

    x0, y0, x1, y1 = rectangle
    ax.add_patch(Rectangle((x0 - 0.5, y0 - 0.5), x1 - x0, y1 - y0, fill=False,
                           edgecolor="#E69F00", linewidth=1.5))


def side_by_side_figure(render_rgb, photo_rgb, summary: dict, rectangle=None):
    """Render and photograph side by side, at their pixels (nearest neighbour)."""
    plt = _pyplot()
    height, width = render_rgb.shape[:2]
    panel = 5.0
    fig, axes = plt.subplots(1, 2, figsize=(2 * panel + 0.4, panel * height / width + 1.1),
                             dpi=100, layout="constrained")
    ratio = summary["brightness_ratio"]
    titles = (f"render: {Path(summary['render']['path']).name}",
              f"photograph: {Path(summary['photo']['path']).name}"
              + ("" if not summary["display"]["photo_divided_by_ratio"]
                 else f"\n(divided by the brightness ratio {ratio:.4g})"))
    for ax, image, title in zip(axes, (render_rgb, photo_rgb), titles, strict=True):
        ax.imshow(image, interpolation="nearest")
        ax.set_title(title, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        _outline(ax, rectangle)
    head = (f"exposure {summary['display']['exposure_Y_cd_m2']:.3g} cd/m² = display white; "
            f"white balance {summary['display']['white_balance']}")
    if summary["virtual"]:
        head = "VIRTUAL (simulated, not measured) — " + head
    fig.suptitle(head, fontsize=9, color="#B00000" if summary["virtual"] else "black")
    return fig


def delta_e_figure(delta_E00, summary: dict, rectangle=None):
    """The per-pixel ΔE00 map with its colour bar; invalid pixels grey."""
    plt = _pyplot()
    height, width = delta_E00.shape
    fig, ax = plt.subplots(figsize=(6.4, 5.0 * height / width + 1.0), dpi=100,
                           layout="constrained")
    finite = delta_E00[np.isfinite(delta_E00)]
    top = max(1.0, float(np.percentile(finite, 99))) if finite.size else 1.0
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.6")
    shown = np.ma.masked_invalid(delta_E00)
    image = ax.imshow(shown, cmap=cmap, vmin=0.0, vmax=top, interpolation="nearest")
    bar = fig.colorbar(image, ax=ax, extend="max" if finite.size and finite.max() > top
                       else "neither")
    bar.set_label("ΔE00 (CIEDE2000)")
    stats = summary["delta_e00"]["region"]
    title = (f"ΔE00 per pixel ({summary['region']['rule']} region: mean {stats['mean']:.2f}, "
             f"median {stats['median']:.2f}, p95 {stats['p95']:.2f})\ngrey: clipped or missing"
             " in the photograph")
    if summary["virtual"]:
        title = "VIRTUAL (simulated, not measured)\n" + title
    ax.set_title(title, fontsize=9, color="#B00000" if summary["virtual"] else "black")
    ax.set_xticks([])
    ax.set_yticks([])
    _outline(ax, rectangle)
    return fig


def write_figures(out: Path, summary: dict, images: dict) -> None:
    virtual = summary["virtual"]
    figure = side_by_side_figure(images["render"], images["photo"], summary,
                                 images["rectangle"])
    write_output(out / FILES["side_by_side"], _figure_bytes(figure, virtual))
    figure = delta_e_figure(images["delta_E00"], summary, images["rectangle"])
    write_output(out / FILES["delta_e00_map"], _figure_bytes(figure, virtual))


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
