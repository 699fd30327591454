"""``rig report --db PATH --run RUN --out DIR``: the tolerance report of a grid run; of a
tune run, its convergence; of a gains run, its gains against the simulated room."""

from __future__ import annotations

from rig.commands import DB_HELP, RUN_ID, add_command
from rig.report import write_report


def register(subparsers) -> None:
    parser = add_command(
        subparsers, "report",
        description="Compare a grid run's meter readings with their simulation and write "
        "summary.json (schema: docs/report.md), one PNG per figure and a self-contained "
        "report.html into DIR. Of a tune run: its convergence (every head's, for rig tune "
        "--targets). Of a gains run: its measured gain matrix against the one simulated in "
        "the rig's room, as rig compare --gains.",
    )
    parser.add_argument("--db", required=True, metavar="DB", help=DB_HELP)
    parser.add_argument("--run", required=True, type=RUN_ID, metavar="GRID_RUN",
                        help="a grid run; a tune run: its convergence and final pattern; a "
                        "gains run: its gains against the simulated room")
    parser.add_argument("--characterization", type=RUN_ID, metavar="CHAR_RUN",
                        help="the characterisation run of the simulation (default: the only "
                        "one the grid run was simulated from; for a gains run, the store's "
                        "only characterisation run)")
    parser.add_argument("--out", required=True, metavar="DIR", help="folder to write into")
    parser.add_argument("--renders", metavar="DIR",
                        help="a rig render --run folder: a section of its patterns' renders, "
                        "set against --photos where there are any")
    parser.add_argument("--photos", metavar="DIR",
                        help="photographs named as the renders (rig photograph --index "
                        "writes them), e.g. R0600_G1000_B1000_Y1000.tif")
    parser.add_argument("--camera", default="nikon-5100",
                        help="the photographs' camera: nikon-5100 (default) or sigma-sdmerill")
    parser.add_argument("--view", metavar="view.html",
                        help="a rig view page to link from the report")
    parser.add_argument("--scene", metavar="SCENE.toml",
                        help="a gains run: the room to simulate (default: the scene its rig "
                        "names)")
    parser.add_argument("--quality", choices=("draft", "normal", "high"), default=None,
                        help="a gains run: the room's transport quality (default normal)")
    parser.add_argument("--meter-model", metavar="lab|METER.toml",
                        help="a gains run: simulate what the meter reads through its filters "
                             "(as rig compare --gains --meter-model)")
    parser.set_defaults(func=run)


def run(args) -> int:
    from rig.errors import InputError, RigError
    from rig.report.comparisons import ImageSources
    from rig.store.store import Store

    try:
        with Store.existing(args.db, read_only=True) as store:
            kind = {r.run_id: r.run_kind for r in store.runs()}.get(args.run)
    except RigError:  # no store, or not one: the grid report says so in its words
        kind = None
    if kind == "campaign" and _is_gains(args.db, args.run):
        return _gains_report(args)
    if args.scene is not None or args.quality is not None or args.meter_model is not None:
        raise InputError(f"run {args.run}: --scene, --quality and --meter-model go with a gains "
                         "run's report")
    if kind == "tune":  # its convergence and final pattern (docs/tune.md)
        from rig.report.tune import write_tune_report

        if args.renders or args.photos or args.characterization is not None:
            raise InputError(f"run {args.run} is a tune run: its report takes no "
                             "--characterization, --renders or --photos")
        print(f"run {args.run}: tune report written to "
              f"{write_tune_report(args.db, args.run, args.out)}")
        return 0
    if args.photos and not args.renders:
        raise InputError("--photos goes with --renders DIR: the renders they are set against")
    images = None if args.renders is None else ImageSources(args.renders, args.photos,
                                                            args.camera)
    page = write_report(args.db, args.run, args.characterization, args.out, images,
                        args.view)
    if images is not None:
        import json
        import sys

        summary = json.loads((page.parent / "summary.json").read_text(encoding="utf-8"))
        for warning in summary["image_comparisons"]["warnings"]:
            print(f"rig report: warning: {warning}", file=sys.stderr)
    print(f"run {args.run}: report written to {page}")
    return 0


def _is_gains(db, run_id: int) -> bool:
    from rig.report.gains import is_gains_run
    from rig.store.store import Store

    with Store.existing(db, read_only=True) as store:
        return is_gains_run(store.run(run_id))


def _gains_report(args) -> int:
    """A gains run's report (docs/report.md, "A gains run")."""
    from rig.errors import InputError
    from rig.report.gains import write_gains_report

    if args.renders or args.photos or args.view:
        raise InputError(f"run {args.run} is a gains run: its report takes no --renders, "
                         "--photos or --view")
    page = write_gains_report(args.db, args.run, args.characterization, args.out, args.scene,
                              args.quality or "normal", meter_model=args.meter_model)
    print(f"run {args.run}: gains report written to {page}")
    return 0
