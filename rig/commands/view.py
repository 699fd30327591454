"""``rig view``: one self-contained HTML page in which the lit room follows R, G, B, Y
sliders, formed in the page from per-channel basis images (docs/rendering.md, "rig view")."""

from __future__ import annotations

import sys
import time

from rig.commands import DB_HELP, add_command
from rig.errors import InputError

QUALITIES = ("draft", "normal", "high")


def register(subparsers) -> None:
    parser = add_command(
        subparsers, "view",
        description="Write one HTML page (no server, no network; it opens from file://) "
                    "in which R, G, B, Y sliders relight SCENE at once: the room formed "
                    "in the page from per-channel basis images, exposure and white as rig "
                    "render, each sensor's lx, x, y, CCT and Duv, the pattern's spectrum "
                    "and xy; with --run the nearest measured grid pattern, with --photos "
                    "the photograph of the pattern. ?R=..&G=..&B=..&Y=.. sets the pattern "
                    "on load.")
    parser.add_argument("scene", metavar="SCENE.toml")
    parser.add_argument("--db", metavar="DB", required=True,
                        help=DB_HELP + "; it holds the characterisation run")
    parser.add_argument("--characterization", metavar="RUN", type=int, required=True,
                        help="characterisation run id in --db")
    parser.add_argument("--run", metavar="GRID_RUN", type=int,
                        help="a grid run in --db simulated from --characterization: the page "
                             "shows the nearest measured pattern, its meter reading, ΔE*ab "
                             "and class")
    parser.add_argument("--photos", metavar="DIR",
                        help="photographs named by pattern (R0600_G1000_B1000_Y1000.tif, as "
                             "rig photograph --index writes them), shown beside the render")
    parser.add_argument("--quality", choices=QUALITIES, default="normal")
    parser.add_argument("--method", choices=("radiosity", "pathtrace"), default="radiosity",
                        help="transport of the interreflected light (default radiosity)")
    parser.add_argument("--cache", metavar="DIR",
                        help="transport cache folder (as rig render's)")
    parser.add_argument("--no-cache", action="store_true", help="neither read nor write it")
    parser.add_argument("--out", metavar="view.html", required=True)
    parser.set_defaults(func=run_view)


def run_view(args) -> int:
    from rig.analysis.rendering import (
        Progress,
        channels_from_store,
        scene_channel_model,
        solved_transport,
    )
    from rig.config.scenes import load_scene
    from rig.io.output import check_output_path, write_output
    from rig.report.view import view_html
    from rig.report.view_build import grid_content, photo_content, view_content
    from sim.render import transport_settings

    started = time.perf_counter()
    out = check_output_path(args.out)
    scene = load_scene(args.scene)
    if not scene.uses_channels:
        raise InputError(f"{args.scene}: no luminaire with spectrum = \"channels\", so the "
                         "sliders would change nothing; rig view needs a scene lit by the "
                         "characterised luminaire")
    if scene.camera is None:
        raise InputError(f"{args.scene}: no [camera]; the page shows the room's image")
    channels = channels_from_store(args.db, args.characterization)
    model = scene_channel_model(scene, channels, args.scene)
    grid = None if args.run is None else grid_content(args.db, args.run,
                                                      args.characterization)
    photos = None if args.photos is None else photo_content(args.photos, model.channels,
                                                            model.highest_level)
    settings = transport_settings(args.quality, method=args.method, image=True)
    solved, cached = solved_transport(scene, settings, args.cache, not args.no_cache,
                                      Progress("rig view"))
    content = view_content(scene, args.scene, solved, channels, model, quality=args.quality,
                           grid=grid, photos=photos)
    page = view_html(content)
    write_output(out, page)
    check = content.meta["basis_check"]
    label = " (VIRTUAL)" if content.meta["virtual"] else ""
    print(f"rig view: {scene.name}{label}: {1 + sum(content.meta['ranks'])} basis images "
          f"(ranks {content.meta['basis_ranks']}), ΔE00 against the 1 nm synthesis at most "
          f"{check['max']:.3f} on {check['patterns']} patterns; {len(page) / 1e6:.1f} MB "
          f"in {time.perf_counter() - started:.0f} s"
          f"{' (transport from the cache)' if cached else ''} -> {out}", file=sys.stderr)
    print(out)
    return 0
