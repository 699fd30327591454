"""``rig photograph``: the virtual lab's camera photographs a scene lit by the virtual lab's
luminaire, as a raw-like 16-bit TIFF marked VIRTUAL (docs/photographs.md,
:mod:`rig.analysis.virtual_camera`)."""

from __future__ import annotations

import sys
from pathlib import Path

from rig.commands import MAX_ID, add_command, whole_number
from rig.errors import InputError

MAX_EXPOSURE_S = 3600.0
"""The longest exposure the virtual camera takes, s (an hour; 1e300 s overflowed)."""


def register(subparsers) -> None:
    parser = add_command(
        subparsers, "photograph",
        description="The VIRTUAL camera: photograph SCENE lit by the virtual lab's luminaire "
        "(all channels on together, without instrument noise) through a camera model "
        "(spectral sensitivities, white balance, exposure, vignetting, shot and read noise), "
        "written as a raw-like 16-bit TIFF that says VIRTUAL. One pattern (--pattern, --out "
        "PHOTO.tif) or each pattern of a rig render --run folder (--index DIR/index.json, "
        "--out DIR).")
    parser.add_argument("scene", metavar="SCENE.toml")
    which = parser.add_mutually_exclusive_group(required=True)
    which.add_argument("--pattern", metavar="R=..,G=..,B=..,Y=..")
    which.add_argument("--index", metavar="INDEX.json",
                       help="the index.json of rig render --run: photograph each of its patterns")
    parser.add_argument("--out", required=True, metavar="PHOTO.tif|DIR")
    parser.add_argument("--camera", default="nikon-5100",
                        help="spectral sensitivities: nikon-5100 (default) or sigma-sdmerill")
    parser.add_argument("--lab", metavar="LAB.toml",
                        help="virtual lab parameters (default: the built-in lab)")
    parser.add_argument("--seed", type=whole_number(0, MAX_ID), default=1,
                        help="noise seed (default 1); the same seed gives the same "
                        "photograph")
    parser.add_argument("--exposure-time", type=float, metavar="S",
                        help="exposure time in s (default: metered, the 99th percentile at "
                        "80 %% of saturation)")
    parser.add_argument("--iso", type=float, default=100.0)
    parser.add_argument("--vignetting", choices=("none", "cos4"), default="none",
                        help="cos4: natural fall-off for the scene camera's field of view")
    parser.add_argument("--quality", choices=("draft", "normal", "high"), default="high",
                        help="transport quality of the virtual room (default high)")
    parser.add_argument("--cache", metavar="DIR", help="transport cache folder (as rig render)")
    parser.add_argument("--no-cache", action="store_true")
    parser.set_defaults(func=run)


def _patterns(args, names) -> list[tuple[str, list[int]]]:
    """(file stem, levels) of each pattern to photograph."""
    from rig.analysis.pattern_images import pattern_name, read_index
    from rig.analysis.rendering import parse_pattern

    if args.pattern is not None:
        return [(Path(args.out).stem, [int(v) for v in parse_pattern(args.pattern)])]
    index = read_index(Path(args.index), "--index", names)
    return [(pattern_name([e[n] for n in names]), [e[n] for n in names])
            for e in index["images"]]


def run(args) -> int:

    from rig.analysis.rendering import Progress, solved_transport
    from rig.analysis.virtual_camera import check_lab_levels
    from rig.config.scenes import load_scene
    from rig.config.virtual_lab import load_virtual_lab
    from rig.io.output import check_output_path, prepare_output_dir
    from sim.camera.sensor import CameraModel, Vignetting
    from sim.errors import SimError
    from sim.render import transport_settings

    if args.exposure_time is not None and not (0 < args.exposure_time <= MAX_EXPOSURE_S):
        raise InputError(f"--exposure-time {args.exposure_time}: expected seconds > 0 and "
                         f"<= {MAX_EXPOSURE_S:g}")
    lab = load_virtual_lab(args.lab)
    names = lab.luminaire.names
    patterns = _patterns(args, names)
    for _, levels in patterns:
        check_lab_levels(lab, levels)
    if args.pattern is not None:
        targets = [check_output_path(args.out)]
    else:
        folder = prepare_output_dir(args.out)
        targets = [check_output_path(folder / f"{stem}.tif") for stem, _ in patterns]
    scene = load_scene(args.scene)
    if scene.camera is None:
        raise InputError(f"{args.scene}: no [camera]; a photograph needs one")
    if not scene.uses_channels:
        raise InputError(f"{args.scene}: no luminaire with spectrum = \"channels\"; the "
                         "virtual camera photographs the virtual lab's luminaire")
    try:
        camera = CameraModel(sensitivities=args.camera, iso=args.iso,
                        vignetting=Vignetting("cos4", fov_deg=scene.camera.fov_deg)
                        if args.vignetting == "cos4" else Vignetting())
    except SimError as error:
        raise InputError(f"--camera/--iso: {error}") from None
    solved, _ = solved_transport(scene, transport_settings(args.quality), args.cache,
                                 not args.no_cache, Progress("rig photograph"))
    photograph_patterns(solved, lab, scene, patterns, targets, camera, seed=args.seed,
                        exposure_time_s=args.exposure_time, quality=args.quality)
    return 0


def photograph_patterns(solved, lab, scene, patterns, targets, camera, *, seed: int = 1,
                        exposure_time_s: float | None = None, quality: str = "high") -> None:
    """Photograph each (stem, levels) of ``patterns`` with the virtual ``camera`` from one
    solved transport of ``scene`` (solved at ``quality``) and write each to its target,
    a 16-bit TIFF marked VIRTUAL; one line per photograph on stdout."""
    from rig.analysis.virtual_camera import photograph_pattern
    from rig.io.photos import write_virtual_photo

    print(f"rig photograph: VIRTUAL camera ({camera.settings()['sensitivities']}), "
          f"{scene.name}, lit by the virtual lab's luminaire", file=sys.stderr)
    for (_, levels), target in zip(patterns, targets, strict=True):
        shot = photograph_pattern(solved, lab, levels, camera, seed=seed,
                                  exposure_time_s=exposure_time_s)
        extra = {**shot.metadata, "scene": scene.name, "transport_quality": quality,
                 "transport_key": solved.key[:16]}
        write_virtual_photo(target, shot.photograph, extra)
        used = shot.photograph.camera
        print(f"{target}  VIRTUAL  {extra['pattern']}  exposure {used.exposure_time_s:.4g} s "
              f"ISO {used.iso:g}  saturated pixels {int(shot.photograph.saturated.sum())}")
