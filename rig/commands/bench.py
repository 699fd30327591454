"""``rig bench colour|campaign|render|patterns|fixtures|peers|startup|view|tune``: the project's
benchmarks
(see docs/benchmarks.md)."""

from __future__ import annotations

import os
import platform
import sys

from rig.commands import DB_HELP, RUN_ID, add_command, whole_number
from rig.io.json_output import print_json


def register(subparsers) -> None:
    parser = add_command(subparsers, "bench")
    which = parser.add_subparsers(dest="bench", required=True, metavar="BENCH")
    colour_parser = which.add_parser(
        "colour", help="10^4 patterns from the characterisation table to ΔE per class"
    )
    colour_parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    colour_parser.add_argument("--repeats", type=whole_number(1, 10**6), default=20,
                               help="timed repeats per vectorised row; the best is kept")
    colour_parser.add_argument("--reference-patterns", type=whole_number(1, 10**4),
                               default=None,
                               help="patterns for the slow reference loop (default all)")
    colour_parser.set_defaults(func=run_colour)
    campaign_parser = which.add_parser(
        "campaign", help="the runner's throughput and overhead on the virtual lab")
    campaign_parser.add_argument("--campaign", metavar="CAMPAIGN.toml",
                                 help="default: campaigns/rgby-grid.toml (10^4 patterns)")
    campaign_parser.add_argument("--rig", default="virtual",
                                 help="a built-in virtual rig (virtual, virtual-serial)")
    campaign_parser.add_argument("--db", metavar="DB",
                                 help="a store to run into (default: a temporary SQLite file); "
                                 "a postgresql:// URL (a scratch database: the runs stay) "
                                 "runs SQLite, then PostgreSQL, then --runners at once")
    campaign_parser.add_argument("--runners", type=whole_number(1, 64), default=3,
                                 help="with a PostgreSQL --db: runners at once, each on its "
                                 "own run (default 3; 1: none)")
    campaign_parser.add_argument("--json", action="store_true")
    campaign_parser.set_defaults(func=run_campaign)
    render_parser = which.add_parser(
        "render", help="the renderer on the Cornell box and the lab room: seconds against ΔE00")
    render_parser.add_argument("--json", action="store_true")
    render_parser.add_argument("--quick", action="store_true",
                               help="64 x 64 images and no path-tracer check (a smoke test)")
    render_parser.add_argument("--scale", action="store_true",
                               help="instead: the lab room with one furniture mesh of 5,120 to "
                                    "1,310,720 triangles at normal (with --quick up to 81,920)"
                                    ": time, peak memory and agreement with the coarse twin")
    render_parser.set_defaults(func=run_render)
    patterns_parser = which.add_parser(
        "patterns", help="images of the 10^4 grid's patterns at 256 x 256, written as PNG "
                         "(rig render --run --all)")
    patterns_parser.add_argument("--json", action="store_true")
    patterns_parser.add_argument("--size", type=whole_number(8, 4096), default=256,
                                 help="image side (pixels)")
    patterns_parser.add_argument("--quick", action="store_true",
                                 help="a 3-level grid (81 patterns) at the same size")
    patterns_parser.add_argument("--db", metavar="DB",
                                 help="with --characterization: a stored characterisation's "
                                      "channels instead of the synthetic luminaire; "
                                      + DB_HELP)
    patterns_parser.add_argument("--characterization", metavar="RUN", type=RUN_ID)
    patterns_parser.set_defaults(func=run_patterns)
    fixtures_parser = which.add_parser(
        "fixtures", help="the lab room with 16 ceiling luminaires: solve time and memory with "
                         "16 fixtures against 16 sharing one pattern and one luminaire, and "
                         "a further combination of levels (sensors and a 256 x 192 image)")
    fixtures_parser.add_argument("--json", action="store_true")
    fixtures_parser.add_argument("--repeats", type=whole_number(1, 100), default=3,
                                 help="solves per case, the best kept (default 3)")
    fixtures_parser.add_argument("--combinations", type=whole_number(2, 10**6), default=200,
                                 help="combinations of levels timed, the median kept "
                                      "(default 200)")
    fixtures_parser.add_argument("--quick", action="store_true",
                                 help="draft quality, one solve per case (a smoke test)")
    fixtures_parser.set_defaults(func=run_fixtures)
    peers_parser = which.add_parser(
        "peers", help="Mitsuba 3 and Radiance on the same scenes, timed in the same run "
                      "(make bench-peers installs them)")
    peers_parser.add_argument("--json", action="store_true")
    peers_parser.add_argument("--quality", default="normal",
                              choices=("draft", "normal", "high"),
                              help="our renderer's quality to set against them")
    peers_parser.add_argument("--spp", default=None,
                              help="Mitsuba's samples per pixel, comma-separated (default "
                                   "256,1024,4096; with --tables one number, default 16384)")
    peers_parser.add_argument("--tables", action="store_true",
                              help="instead: the Cornell box's 9 published points joined "
                                   "linearly and by the cubic spline against Mitsuba given "
                                   "them joined linearly (mean and worst 8x8-region ΔE00)")
    peers_parser.add_argument("--glossy", action="store_true",
                              help="instead: the glossy Cornell box (cornell-box-glossy.toml: "
                                   "plastic floor, aluminium block, mirror) at 128 x 128 "
                                   "against Mitsuba at one spp (default 4096): ΔE00, worst "
                                   "8x8 region, seconds, sensors against its irradiance")
    peers_parser.set_defaults(func=run_peers)
    startup_parser = which.add_parser(
        "startup", help="how long the lab PC's commands take to answer --help, each in a "
                        "fresh process")
    startup_parser.add_argument("--json", action="store_true")
    startup_parser.add_argument("--repeats", type=whole_number(1, 1000), default=7,
                                help="fresh processes per command (default 7)")
    startup_parser.add_argument("--tree", metavar="DIR",
                                help="time the rig package of another checkout (before/after)")
    startup_parser.set_defaults(func=run_startup)
    view_parser = which.add_parser(
        "view", help="rig view's page of the lab room in headless Chromium: its size and "
                     "how fast a slider move redraws it")
    view_parser.add_argument("--json", action="store_true")
    view_parser.add_argument("--page", metavar="view.html",
                             help="time this page instead of writing one")
    view_parser.add_argument("--db", metavar="DB",
                             help="with --characterization: the page from a stored "
                                  "characterisation instead of a fresh VIRTUAL one; " + DB_HELP)
    view_parser.add_argument("--characterization", metavar="RUN", type=RUN_ID)
    view_parser.add_argument("--quality", default="normal", choices=("draft", "normal", "high"))
    view_parser.set_defaults(func=run_view)
    tune_parser = which.add_parser(
        "tune", help="rig tune over random reachable targets on the virtual lab: steps to "
                     "converge, the model's first guess, the model step's time")
    tune_parser.add_argument("--targets", type=whole_number(1, 100000), default=100,
                             help="random reachable targets to tune (default 100)")
    tune_parser.add_argument("--seed", type=whole_number(0, 2**32 - 1), default=19,
                             help="of the targets' random levels (default 19)")
    tune_parser.add_argument("--luminaires", type=whole_number(1, 1000), default=1,
                             help="1: the one-luminaire lab (default); 12 with --sensors 6: "
                                  "target sets of every head on the virtual office")
    tune_parser.add_argument("--sensors", type=whole_number(1, 1000), default=1,
                             help="heads with a target (with --luminaires)")
    tune_parser.add_argument("--json", action="store_true")
    tune_parser.set_defaults(func=run_tune)


def run_peers(args) -> int:
    from rig.bench.glossy_peers import GLOSSY_SPP, format_glossy
    from rig.bench.glossy_peers import compare as compare_glossy
    from rig.bench.peers import (
        MITSUBA_AGREEMENT_SPP,
        MITSUBA_SPP,
        format_peers,
        format_table_agreement,
        run_peers,
        table_agreement,
    )
    from rig.errors import InputError

    glossy = getattr(args, "glossy", False)
    text = args.spp or ",".join(map(str, (MITSUBA_AGREEMENT_SPP,) if args.tables
                                    else (GLOSSY_SPP,) if glossy else MITSUBA_SPP[1:]))
    try:
        spp = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"--spp {text!r}: expected whole numbers such as "
                         "256,1024,4096") from None
    if not spp or min(spp) < 1 or ((args.tables or glossy) and len(spp) != 1):
        raise InputError(f"--spp {text!r}: expected whole numbers >= 1 (one with --tables "
                         "or --glossy)")
    if glossy:
        result = compare_glossy(args.quality, spp[0], progress=lambda line: print(
            f"rig bench peers: {line}", file=sys.stderr, flush=True))
        result.pop("images")
        return show(args, result, "synthetic RGBY channels", format_glossy)
    if args.tables:
        result = table_agreement(spp[0], progress=lambda line: print(
            f"rig bench peers: {line}", file=sys.stderr, flush=True))
        return show(args, result, "synthetic RGBY channels", format_table_agreement)
    result = run_peers(args.quality, spp,
                       progress=lambda text: print(f"rig bench peers: {text}",
                                                   file=sys.stderr, flush=True))
    return show(args, result, "synthetic RGBY channels", format_peers)


def run_fixtures(args) -> int:
    from rig.bench.fixtures import format_result, run_benchmark

    result = run_benchmark(1 if args.quick else args.repeats, args.combinations,
                           "draft" if args.quick else "normal",
                           progress=lambda text: print(f"rig bench fixtures: {text}",
                                                       file=sys.stderr, flush=True))
    return show(args, result, "synthetic RGBY channels for every fixture", format_result)


def run_tune(args) -> int:
    from rig.bench.tune import format_result, run_benchmark
    from rig.errors import InputError

    if args.targets < 1:
        raise InputError(f"--targets {args.targets}: expected 1 or more")
    if (args.luminaires, args.sensors) != (1, 1):
        from rig.bench import lighting

        result = lighting.run_benchmark(args.targets, luminaires=args.luminaires,
                                        sensors=args.sensors,
                                        progress=lambda text: print(f"rig bench tune: {text}",
                                                                    file=sys.stderr,
                                                                    flush=True))
        return show(args, result, "virtual office: simulated instruments",
                    lighting.format_result)
    result = run_benchmark(args.targets, args.seed,
                           progress=lambda text: print(f"rig bench tune: {text}",
                                                       file=sys.stderr, flush=True))
    return show(args, result, "virtual lab: simulated instruments", format_result)


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_description() -> str:
    return f"{cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def show(args, result: dict, data: str, format_result) -> int:
    """Print a benchmark's ``result`` with the machine: as JSON, or as its table with
    what its data are (``data``)."""
    result["machine"] = machine_description()
    if args.json:
        print_json(result)
    else:
        print(f"machine: {result['machine']}  ({data})")
        print(format_result(result))
    return 0


def run_colour(args) -> int:
    from rig.bench.colour import format_rows, rows_as_dicts, run_benchmark

    rows = run_benchmark(repeats=max(1, args.repeats), reference_patterns=args.reference_patterns)
    if args.json:
        print_json({"machine": machine_description(), "rows": rows_as_dicts(rows)})
    else:
        print(f"machine: {machine_description()}  (synthetic LED channels, simulated meter)")
        print(f"errors against the reference loop, on its {rows[0].patterns} patterns")
        print(format_rows(rows))
    return 0


def run_campaign(args) -> int:
    from rig.bench.campaign import DEFAULT_CAMPAIGN, format_result, run_benchmark
    from rig.config.rigs import load_rig
    from rig.errors import InputError

    if not load_rig(args.rig).virtual:
        raise InputError(f"--rig {args.rig}: the benchmark runs on a virtual rig only")
    result = run_benchmark(args.campaign or DEFAULT_CAMPAIGN, args.rig, db=args.db,
                           runners=args.runners)
    return show(args, result, "virtual lab: simulated instruments", format_result)


def run_render(args) -> int:
    from rig.bench.render import format_result, run_benchmark

    if args.scale:
        from rig.bench.scale import SUBDIVISIONS, format_scale, run_scale

        result = run_scale("normal", SUBDIVISIONS[:3] if args.quick else SUBDIVISIONS,
                           progress=lambda text: print(f"rig bench render: {text}",
                                                       file=sys.stderr, flush=True))
        return show(args, result, "synthetic RGBY channels", format_scale)
    result = run_benchmark(quick=args.quick,
                           progress=lambda text: print(f"rig bench render: {text}",
                                                       file=sys.stderr, flush=True))
    return show(args, result, "synthetic RGBY channels", format_result)


def run_patterns(args) -> int:
    from rig.bench.colour import GRID_LEVELS
    from rig.bench.patterns import format_result, run_benchmark
    from rig.errors import InputError

    if (args.db is None) != (args.characterization is None):
        raise InputError("--db and --characterization go together: the store and the "
                         "characterisation run in it")
    levels = (100, 550, 1000) if args.quick else GRID_LEVELS
    result = run_benchmark(args.size, levels,
                           progress=lambda text: print(f"rig bench patterns: {text}",
                                                       file=sys.stderr, flush=True),
                           db=args.db, characterization=args.characterization)
    virtual = args.db is None or "VIRTUAL" in result["channels"]
    return show(args, result, "synthetic RGBY channels" if args.db is None else
                "VIRTUAL characterisation" if virtual else "measured characterisation",
                format_result)


def run_startup(args) -> int:
    from pathlib import Path

    from rig.bench.startup import format_result, run_benchmark
    from rig.errors import InputError

    tree = Path(args.tree).resolve() if args.tree else None
    if tree is not None and not (tree / "rig" / "cli.py").is_file():
        raise InputError(f"--tree {args.tree}: not a checkout (no rig/cli.py in it)")
    return show(args, run_benchmark(repeats=args.repeats, tree=tree),
                "fresh interpreters, python -m rig.cli", format_result)
def run_view(args) -> int:
    from rig.bench.view import format_result, run_benchmark
    from rig.errors import InputError

    if (args.db is None) != (args.characterization is None):
        raise InputError("--db and --characterization go together: the store and the "
                         "characterisation run in it")
    if args.page is not None and args.db is not None:
        raise InputError("give --page or --db/--characterization, not both")
    result = run_benchmark(args.page, args.db, args.characterization, args.quality,
                           progress=lambda text: print(f"rig bench view: {text}",
                                                       file=sys.stderr, flush=True))
    result["load_average"] = os.getloadavg()
    return show(args, result, "headless Chromium, the page's performance timing",
                format_result)
