"""``rig compare A.csv B.csv``: ΔE*ab and ΔE00 per pattern, and the tolerance table."""

from __future__ import annotations

import numpy as np
import pandas as pd

from rig.analysis.comparison import compare_run
from rig.commands import DB_HELP, RUN_ID, add_command, whole_number
from rig.errors import InputError
from rig.io.json_output import print_json
from rig.io.output import check_output_path
from rig.io.tables import match_patterns, read_xyz_csv, refuse_non_positive_Y, write_csv
from rig.store.schema import LEVEL_COLUMNS
from rig.store.store import Store
from sim.colour.comparison import compare_XYZ, summarise
from sim.colour.tolerance import CLASS_NAMES, format_table


def register(subparsers) -> None:
    parser = add_command(
        subparsers, "compare",
        description="Match two tables of pattern, X, Y, Z by pattern and give ΔE*ab (CIE 1976) "
        "and ΔE00 (CIEDE2000) per pattern, with the tolerance-class table scored on ΔE*ab. By "
        "default each colour is scaled to Y = 100 first, so ΔE is chromaticity alone; beside "
        "it the illuminance error Y_A / Y_B - 1 (%) and Δu'v' (CIE 1976) of the colours as "
        "given, per pattern, per class and in the summary.",
    )
    parser.add_argument("a", metavar="A.csv", nargs="?")
    parser.add_argument("b", metavar="B.csv", nargs="?")
    parser.add_argument("--db", metavar="DB",
                        help="compare a stored grid run's meter readings (instead of A, B); "
                        + DB_HELP)
    parser.add_argument("--run", type=RUN_ID, metavar="GRID_RUN")
    parser.add_argument("--characterization", type=RUN_ID, metavar="CHAR_RUN",
                        help="the characterisation run the grid run was simulated from")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--white", default="D65", help="CIELAB reference white (default D65)")
    parser.add_argument(
        "--absolute-white",
        type=float,
        metavar="YN",
        help="use XYZ as given against a white of luminance YN (same unit): brightness counts",
    )
    parser.add_argument("--out", metavar="PER_PATTERN.csv", help="write per-pattern ΔE here")
    gains = parser.add_argument_group(
        "gains", "--gains: a gains run's measured illumination-gain matrix against the one "
        "simulated in the rig's room (docs/intelligent-lighting.md)")
    gains.add_argument("--gains", action="store_true",
                       help="compare the gains run --run with the simulated gains")
    gains.add_argument("--scene", metavar="SCENE.toml",
                       help="the room (default: the scene the run's rig names)")
    gains.add_argument("--quality", choices=("draft", "normal", "high"), default="normal",
                       help="the room's transport quality (default normal)")
    gains.add_argument("--meter-model", metavar="lab|METER.toml",
                       help="simulate what the meter reads through its filters instead of CIE "
                            "XYZ: 'lab' (a virtual run: the virtual lab's meter model) or a "
                            "TOML file with a [meter] table of the head's calibrated spectral "
                            "mismatch (filter_shift_nm, filter_tilt_per_100nm)")
    gains.add_argument("--worst", type=whole_number(1, 10000), default=10, metavar="N",
                       help="entries listed as the worst (default 10)")
    parser.set_defaults(func=run)


def compared(args):
    """(pattern names, Comparison, extra summary fields) from two CSVs or a stored run."""
    if args.db is None:
        if args.a is None or args.b is None or args.run is not None:
            raise InputError("give A.csv and B.csv, or --db PATH --run GRID_RUN "
                             "--characterization CHAR_RUN")
        a, b = match_patterns(args.a, read_xyz_csv(args.a), args.b, read_xyz_csv(args.b))
        if args.absolute_white is None:
            refuse_non_positive_Y(args.a, a)
            refuse_non_positive_Y(args.b, b)
        result = compare_XYZ(a.to_numpy(), b.to_numpy(), white=args.white,
                             Y_n=args.absolute_white, names=list(a.index))
        return list(a.index), result, {}
    if args.a is not None or args.run is None or args.characterization is None:
        raise InputError("with --db, give --run GRID_RUN and --characterization CHAR_RUN "
                         "(and no CSV files)")
    with Store.existing(args.db) as store:
        record = store.run(args.run)
        found = compare_run(store, args.run, args.characterization, args.white,
                            args.absolute_white)
    levels = found.patterns[list(LEVEL_COLUMNS)].to_numpy()
    names = [f"R{r}G{g}B{b}Y{y}#{k}" for (r, g, b, y), k in
             zip(levels, found.patterns["repeat"], strict=True)]
    extra = {"run": args.run, "characterization_run": args.characterization,
             "measured_by": record.measured_by, "excluded": found.excluded}
    return names, found.comparison, extra


def run_gains(args) -> int:
    from rig.analysis.gains import compare_gains

    if args.db is None or args.run is None or args.characterization is None or args.a:
        raise InputError("--gains: give --db DB --run GAINS_RUN --characterization CHAR_RUN "
                         "(and no CSV files)")
    found = compare_gains(args.db, args.run, args.characterization, args.scene, args.quality,
                          args.meter_model)
    if args.out:
        check_output_path(args.out)
        write_csv(pd.DataFrame([e.as_json() for e in found.entries]), args.out)
    if args.json:
        print_json(found.as_json())
        return 0
    print(format_gains(found, args.worst))
    return 0


def format_gains(found, worst: int) -> str:
    s = found.summary()
    lines = [f"gains run {found.measured.run_id} ({found.measured.measured_by}) against "
             f"the room {found.scene_name} simulated from {found.channels_label}, read as by "
             f"{found.observed}",
             f"{s['entries']} entries (luminaire x channel x level x sensor, the dark's light "
             f"subtracted), {s['resolved']} resolved by the meter (standard error <= "
             f"{100 * s['resolved_sem']:g} % of the entry)"]
    if s["resolved"]:
        lines.append(f"resolved: |error| mean {100 * s['error_abs_mean']:.2f} %, max "
                     f"{100 * s['error_abs_max']:.2f} %, {s['within_1_percent']} of "
                     f"{s['resolved']} within 1 %; Δu'v' mean {s['delta_uv_mean']:.4f}, max "
                     f"{s['delta_uv_max']:.4f}")
    lines += ["", "worst resolved entries (simulated against measured):",
             "  luminaire channel level  sensor        measured lx  simulated lx    error  "
             "Δu'v'   interreflected"]
    for e in found.worst(worst):
        lines.append(f"  {e.luminaire:<9} {e.channel:<7} {e.level:>5}  {e.sensor:<12} "
                     f"{e.measured_lx:>11.3f}  {e.simulated_lx:>12.3f} {100 * e.error:>+7.2f} % "
                     f"{e.delta_uv:.4f}   {100 * e.indirect_share:5.1f} %")
    if found.findings:
        lines += ["", "what the errors point to:"] + [f"  - {f}" for f in found.findings]
    return "\n".join(lines)


def run(args) -> int:
    if args.gains:
        return run_gains(args)
    if args.absolute_white is not None and not 0 < args.absolute_white < float("inf"):
        raise InputError(f"--absolute-white {args.absolute_white}: must be a positive, "
                         "finite luminance")
    if args.out:
        check_output_path(args.out)
    names, result, extra = compared(args)
    summary = {**summarise(result), **extra}
    if args.out:
        per_pattern = pd.DataFrame(
            {
                "pattern": names,
                "delta_e_cie1976": result.delta_E_1976,
                "delta_e_ciede2000": result.delta_E_2000,
                "class": np.asarray(CLASS_NAMES)[result.class_index],
                "illuminance_error_percent": 100 * result.illuminance_error,
                "delta_uv": result.delta_uv,
            }
        )
        write_csv(per_pattern, args.out)
    if args.json:
        print_json(summary)
        return 0
    print(format_summary(summary, args))
    return 0


def format_summary(summary: dict, args) -> str:
    mode = (
        f"absolute, white {args.white} at Y = {args.absolute_white:g}"
        if args.absolute_white
        else f"relative (Y = 100), white {args.white}"
    )
    lines = [f"{summary['n']} patterns, {mode}"]
    if "run" in summary:
        lines.append(f"run {summary['run']} (meter, {summary['measured_by']}) against its "
                     f"simulation from run {summary['characterization_run']}")
        lines += [f"excluded: {n} {why}" for why, n in summary["excluded"].items() if n]
    for key, label in (("cie1976", "ΔE*ab"), ("ciede2000", "ΔE00 ")):
        s = summary["delta_e"][key]
        lines.append(
            f"{label}  mean {s['mean']:.3f}  median {s['median']:.3f}  p95 {s['p95']:.3f}  "
            f"max {s['max']:.3f}"
        )
    e, duv = summary["illuminance_error_percent"], summary["delta_uv"]
    if e["mean"] is not None:
        lines.append(f"E error (A/B - 1)  mean {e['mean']:+.2f} %  median {e['median']:+.2f} %  "
                     f"min {e['min']:+.2f} %  max {e['max']:+.2f} %  |p95| {e['abs_p95']:.2f} %")
    if duv["mean"] is not None:
        lines.append(f"Δu'v'  mean {duv['mean']:.4f}  median {duv['median']:.4f}  "
                     f"p95 {duv['p95']:.4f}  max {duv['max']:.4f}")
    lines += ["", format_table(summary["classes"])]
    if args.out:
        lines.append(f"\nper-pattern ΔE, E error and Δu'v' -> {args.out}")
    return "\n".join(lines)
