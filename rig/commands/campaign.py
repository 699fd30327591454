"""``rig run``, ``rig resume``, ``rig runs``, ``rig export``, ``rig simulate``."""

from __future__ import annotations

import sys
from pathlib import Path

from rig.commands import DB_HELP, RUN_ID, add_command
from rig.config.campaigns import builtin_campaigns, load_campaign
from rig.config.rigs import load_rig
from rig.errors import InputError
from rig.io.json_output import print_json
from rig.run import session
from rig.store.store import Store

FAULT_DEVICES = ("dimmer", "meter", "spectrometer")


def register(subparsers) -> None:
    run = add_command(subparsers, "run",
                                description="Take each step of CAMPAIGN in turn: set the levels "
                                "(verified), settle, measure, store. Ctrl-C stops after the "
                                "current step; `rig resume` continues.")
    run.add_argument("campaign", metavar="CAMPAIGN",
                     help=f"a campaign TOML file, or a built-in one: "
                          f"{', '.join(builtin_campaigns())}")
    run.add_argument("--rig", default="virtual",
                     help="rig config: a built-in (virtual, virtual-serial) or a TOML path")
    run.add_argument("--db", required=True, metavar="DB",
                     help=DB_HELP + "; created if it does not exist")
    run.add_argument("--lab", metavar="LAB.toml",
                     help="virtual lab physics parameters (default: the built-in ones)")
    run.add_argument("--record", metavar="DIR",
                     help="record each serial device's traffic to DIR/<device>.jsonl")
    _add_fault_option(run)
    run.set_defaults(func=run_campaign)

    resume = add_command(subparsers, "resume")
    resume.add_argument("--db", required=True, metavar="DB", help=DB_HELP)
    resume.add_argument("run", nargs="?", type=RUN_ID, metavar="RUN",
                        help="run id (default: the latest run not completed)")
    resume.add_argument("--accept-device-change", action="store_true",
                        help="resume on other instruments than the run began with (another "
                             "serial, firmware, an emulator): recorded in the run, and the "
                             "report marks the steps measured after it")
    _add_fault_option(resume)
    resume.set_defaults(func=resume_campaign)

    runs = add_command(subparsers, "runs")
    runs.add_argument("--db", required=True, metavar="DB", help=DB_HELP)
    runs.add_argument("--json", action="store_true")
    runs.set_defaults(func=list_runs)

    export = add_command(subparsers, "export")
    export.add_argument("--db", required=True, metavar="DB", help=DB_HELP)
    export.add_argument("--run", required=True, type=RUN_ID, metavar="RUN")
    export.add_argument("--format", choices=("parquet", "csv"), default="parquet")
    export.add_argument("--stream", choices=("meter", "spectrometer", "tune", "simulated"),
                        help="which readings (needed when the run has two streams); tune: a "
                             "tune run's steps; simulated: the run's simulated XYZ, with "
                             "--characterization")
    export.add_argument("--characterization", type=RUN_ID, metavar="CHAR_RUN",
                        help="with --stream simulated: the characterisation run it came from")
    export.add_argument("--out", metavar="FILE", help="default: run<RUN>.<format>")
    export.set_defaults(func=export_run)

    simulate = add_command(subparsers, "simulate")
    simulate.add_argument("--db", required=True, metavar="DB", help=DB_HELP)
    simulate.add_argument("--run", required=True, type=RUN_ID, metavar="GRID_RUN")
    simulate.add_argument("--characterization", required=True, type=RUN_ID, metavar="CHAR_RUN")
    simulate.set_defaults(func=simulate_grid)


def _add_fault_option(parser) -> None:
    parser.add_argument("--faults", action="append", default=[], metavar="DEVICE=SPEC",
                        help="virtual lab only: inject faults into a device's emulator, e.g. "
                             "meter=no-reply@5 (docs/reliability.md); repeatable")


def parse_faults(items: list[str]) -> dict[str, str]:
    faults = {}
    for item in items:
        device, sep, spec = item.partition("=")
        if not sep or device not in FAULT_DEVICES or not spec:
            raise InputError(f"--faults {item!r}: expected DEVICE=SPEC with DEVICE one of "
                             f"{', '.join(FAULT_DEVICES)}")
        faults[device] = spec
    return faults


def _report(outcome, db) -> int:
    line = (f"run {outcome.run_id}: {outcome.status}; {outcome.measured} steps measured"
            + (f", {outcome.skipped} skipped" if outcome.skipped else "")
            + (f" ({outcome.reason})" if outcome.reason else ""))
    print(line)
    saturated = _report_saturation(outcome.run_id, db)
    if outcome.status in ("failed", "interrupted") and outcome.resumable:
        print(f"continue with: rig resume --db {db} {outcome.run_id}", file=sys.stderr)
    status = {"completed": 0, "interrupted": 130}.get(outcome.status, 1)
    return 1 if saturated and status == 0 else status


def _report_saturation(run_id: int, db) -> bool:
    """At a run's end, every channel that saturated the spectroradiometer, from which
    level, and what to do (the run's steps said it as they came); True if any did (the
    run then exits 1: its data cannot serve as a characterisation)."""
    from rig.analysis.saturation import WHAT_TO_DO, saturated_channels, saturation_summary

    with Store.existing(db, read_only=True) as store:
        channels = saturated_channels(store, run_id)
    if channels:
        print(f"run {run_id}: SATURATED the spectroradiometer: {saturation_summary(channels)}; "
              f"no channel model can be made of it: {WHAT_TO_DO}", file=sys.stderr)
    return bool(channels)


def run_campaign(args) -> int:
    campaign, rig = load_campaign(args.campaign), load_rig(args.rig)
    faults = parse_faults(args.faults)
    if faults and not rig.virtual:
        raise InputError("--faults: only the virtual lab's emulators can inject faults")
    outcome = session.start(args.db, campaign, rig, lab_path=args.lab,
                            record_dir=Path(args.record) if args.record else None,
                            faults=faults)
    return _report(outcome, args.db)


def resume_campaign(args) -> int:
    faults = parse_faults(args.faults)
    run_id = args.run
    with Store.existing(args.db, read_only=True) as store:
        if run_id is None:  # the latest run not completed, of either kind
            unfinished = [r for r in store.runs() if r.status != "completed"]
            run_id = unfinished[-1].run_id if unfinished else None
        kind = store.run(run_id).run_kind if run_id is not None else "campaign"
    if kind == "tune":
        from rig.commands.tune import resume_tune

        if faults:
            raise InputError("--faults: a tune is resumed without injected faults")
        return resume_tune(args.db, run_id, accept_device_change=args.accept_device_change)
    return _report(session.resume(args.db, run_id, faults=faults,
                                  accept_device_change=args.accept_device_change), args.db)


def list_runs(args) -> int:
    with Store.existing(args.db, read_only=True) as store:
        rows = []
        for r in store.runs():
            counts = len(store.done_steps(r.run_id))
            rows.append({"run": r.run_id, "kind": r.run_kind, "campaign": r.campaign_name,
                         "status": r.status,
                         "steps": counts, "plan_steps": r.plan_steps, "virtual": r.virtual,
                         "started_at": r.started_at.isoformat(),
                         "stop_reason": r.stop_reason, "devices": r.device_identities})
    if args.json:
        print_json(rows)
        return 0
    for row in rows:
        lab = "  VIRTUAL (simulated instruments)" if row["virtual"] else ""
        reason = f"  ({row['stop_reason']})" if row["stop_reason"] else ""
        kind = "" if row["kind"] == "campaign" else f" ({row['kind']})"
        print(f"run {row['run']}: {row['campaign']}{kind}  {row['status']}  "
              f"{row['steps']}/{row['plan_steps']} steps  {row['started_at']}{lab}{reason}")
    return 0


def export_run(args) -> int:
    from rig.store.export import export_run as export  # pandas: not on rig run's path

    out = Path(args.out or f"run{args.run}.{args.format}")
    if args.characterization is not None and args.stream != "simulated":
        raise InputError("--characterization: only with --stream simulated")
    with Store.existing(args.db, read_only=True) as store:
        path = export(store, args.run, out, format=args.format, stream=args.stream,
                      char_run_id=args.characterization)
    print(f"run {args.run} -> {path}")
    return 0


def simulate_grid(args) -> int:
    # the simulated physics (colour-science, scipy) only for the command that simulates
    from rig.analysis.simulation import simulate_run

    with Store.existing(args.db) as store:
        count = simulate_run(store, args.run, args.characterization)
    print(f"run {args.run}: simulated XYZ of {count} steps from characterisation run "
          f"{args.characterization}; compare with: rig compare --db {args.db} --run {args.run} "
          f"--characterization {args.characterization}")
    return 0
