"""``rig view``: one self-contained HTML page in which the lit room follows R, G, B, Y
sliders, formed in the page from per-channel basis images (docs/rendering.md, "rig view");
for a room of several luminaires a slider group per luminaire and the room's plan
(docs/intelligent-lighting.md, "View")."""

from __future__ import annotations

import sys
import time

from rig.commands import DB_HELP, RUN_ID, add_command
from rig.commands.render import add_transport_options


def register(subparsers) -> None:
    parser = add_command(
        subparsers, "view",
        description="Write one HTML page (no server, no network; it opens from file://) "
                    "in which R, G, B, Y sliders relight SCENE at once: the room formed "
                    "in the page from per-channel basis images, exposure and white as rig "
                    "render, each sensor's lx, x, y, CCT and Duv, the pattern's spectrum "
                    "and xy; with --run the nearest measured grid pattern, with --photos "
                    "the photograph of the pattern. ?R=..&G=..&B=..&Y=.. sets the pattern "
                    "on load. A scene whose luminaires name fixtures (fixture = \"L3\") "
                    "gets a slider group per luminaire and one for all, and the room's plan "
                    "beside the render (each luminaire a circle sized by its level, each "
                    "sensor with its lx); ?L3=R,G,B,Y sets a luminaire's levels.")
    parser.add_argument("scene", metavar="SCENE.toml")
    parser.add_argument("--db", metavar="DB", required=True,
                        help=DB_HELP + "; it holds the characterisation run")
    parser.add_argument("--characterization", metavar="RUN", type=RUN_ID, required=True,
                        help="characterisation run id in --db")
    parser.add_argument("--run", metavar="GRID_RUN", type=RUN_ID,
                        help="a grid run in --db simulated from --characterization: the page "
                             "shows the nearest measured pattern, its meter reading, ΔE*ab "
                             "and class")
    parser.add_argument("--photos", metavar="DIR",
                        help="photographs named by pattern (R0600_G1000_B1000_Y1000.tif, as "
                             "rig photograph --index writes them), shown beside the render")
    parser.add_argument("--tune", metavar="TUNE_RUN", type=RUN_ID,
                        help="a tune run in --db (rig tune): its last step's levels load into "
                             "the sliders (each luminaire's, for a scene of fixtures), with "
                             "its targets and each head's reading beside the sensors")
    add_transport_options(parser)
    parser.add_argument("--out", metavar="view.html", required=True)
    parser.set_defaults(func=run_view)


def run_view(args) -> int:
    from rig.report.view_build import write_view

    started = time.perf_counter()
    written = write_view(args.scene, args.db, args.characterization, args.out, grid_run=args.run,
                         photos=args.photos, tune_run=args.tune, quality=args.quality,
                         method=args.method, cache=args.cache, use_cache=not args.no_cache)
    check = written.meta["basis_check"]
    label = " (VIRTUAL)" if written.meta["virtual"] else ""
    seconds = time.perf_counter() - started
    if written.meta.get("page") == "fixtures":
        meta = written.meta
        print(f"rig view: {meta['scene']}{label}: {len(meta['fixtures'])} luminaires, "
              f"{len(meta['fixtures'])} x {1 + meta['k']} basis images ({meta['k']} band "
              f"profiles), ΔE00 against the 1 nm synthesis at most {check['max']:.3f} on "
              f"{check['settings']} settings; {written.size_bytes / 1e6:.1f} MB in "
              f"{seconds:.0f} s{' (transport from the cache)' if written.cached else ''} -> "
              f"{written.path}", file=sys.stderr)
        print(written.path)
        return 0
    print(f"rig view: {written.meta['scene']}{label}: {1 + sum(written.meta['ranks'])} basis "
          f"images (ranks {written.meta['basis_ranks']}), ΔE00 against the 1 nm synthesis "
          f"at most {check['max']:.3f} on {check['patterns']} patterns; "
          f"{written.size_bytes / 1e6:.1f} MB in {seconds:.0f} s"
          f"{' (transport from the cache)' if written.cached else ''} -> {written.path}",
          file=sys.stderr)
    print(written.path)
    return 0
