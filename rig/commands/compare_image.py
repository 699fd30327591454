"""``rig compare-image RENDER.exr PHOTO --camera CAMERA --out DIR``: a render against a photograph.

The comparison is :func:`rig.analysis.photo_comparison.compare_photo`, the figures
:mod:`rig.report.photo_figures`. Written into DIR:

- ``side_by_side.png``: render and photograph (divided by the brightness ratio) on one
  display exposure;
- ``delta_e00.png``: the per-pixel ΔE00 map (viridis) with its colour bar;
- ``summary.json``: every number and rule (schema in ``docs/photographs.md``).

Anything marked VIRTUAL says VIRTUAL in each of them and on stdout.
"""

from __future__ import annotations

import sys

from rig.commands import add_command
from rig.errors import InputError
from rig.io.json_output import print_json
from rig.io.output import check_output_path, prepare_output_dir, write_output


def register(subparsers) -> None:
    from sim.camera.sensor import CHARTS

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
    from rig.analysis.photo_comparison import FILES, compare_photo, format_summary, summary_text
    from rig.report.photo_figures import write_figures
    from sim.errors import SimError

    out = prepare_output_dir(args.out)
    for name in FILES.values():
        check_output_path(out / name)
    if args.white_luminance is not None and not 0 < args.white_luminance < float("inf"):
        raise InputError(f"--white-luminance {args.white_luminance}: must be a positive, "
                         "finite luminance")
    try:
        summary, images = compare_photo(
            args.render, args.photo, args.camera, region=args.region,
            chart_illuminant_text=args.chart_illuminant, chart=args.chart, white=args.white,
            white_luminance=args.white_luminance, white_balance=args.white_balance,
            absolute=args.absolute)
    except SimError as error:
        raise InputError(str(error)) from None
    for warning in summary["warnings"]:
        print(f"rig compare-image: warning: {warning}", file=sys.stderr)
    write_figures(out, summary, images)
    write_output(out / FILES["summary"], summary_text(summary))
    if args.json:
        print_json(summary)
    else:
        print(format_summary(summary, out))
    return 0
