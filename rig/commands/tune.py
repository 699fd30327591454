"""``rig tune``: set the luminaire to a target colour and illuminance, the meter in the loop
(docs/tune.md); ``rig resume`` of a tune run comes here too."""

from __future__ import annotations

import sys
from pathlib import Path

from rig.commands import DB_HELP, RUN_ID, add_command
from rig.errors import InputError
from rig.io.json_output import print_json
from rig.tune.targets import LIGHTING_OBJECTIVES
from sim.instruments.tuning import OBJECTIVES


def register(subparsers) -> None:
    parser = add_command(
        subparsers, "tune",
        description="Find levels of R, G, B, Y whose predicted XYZ meets TARGET (the channel "
                    "model of a characterisation run), then set them, measure with the meter "
                    "and correct (Newton/Broyden in level space) until the reading is within "
                    "the tolerances. Every step is stored as a run of kind tune; Ctrl-C stops "
                    "after the current step, `rig resume` continues.")
    parser.add_argument("--rig", default="virtual",
                        help="rig config: a built-in (virtual, virtual-serial) or a TOML path")
    parser.add_argument("--db", required=True, metavar="DB",
                        help=DB_HELP + "; it holds the characterisation run")
    parser.add_argument("--characterization", required=True, type=RUN_ID, metavar="RUN",
                        help="the characterisation run whose channel model predicts")
    target = parser.add_mutually_exclusive_group(required=True)
    target.add_argument("--target", metavar="TARGET",
                        help="E=LX,x=X,y=Y or E=LX,cct=K,duv=D (CIE 1931; duv default 0)")
    target.add_argument("--targets", metavar="TARGETS.toml",
                        help="per-sensor targets for a rig of several luminaires: [[targets]] "
                             "with sensor, E and optionally cct/duv or x/y, E_min "
                             "(docs/intelligent-lighting.md)")
    parser.add_argument("--objective", choices=(*OBJECTIVES, *LIGHTING_OBJECTIVES),
                        help="with --target, the metamer to choose: " + "; ".join(
                            f"{k}: {v}" for k, v in OBJECTIVES.items()) + " (default ra); "
                        "with --targets: " + "; ".join(
                            f"{k}: {v}" for k, v in LIGHTING_OBJECTIVES.items())
                        + " (default power)")
    parser.add_argument("--tolerance-de", type=float, default=0.5, metavar="DE",
                        help="ΔE*ab to the target, each at Y = 100 against --white "
                             "(default 0.5)")
    parser.add_argument("--white", default="D65",
                        help="with --target: the CIELAB reference white of ΔE*ab (an "
                             "illuminant name or x,y; default D65)")
    parser.add_argument("--tolerance-e", type=float, default=0.01, metavar="REL",
                        help="relative illuminance error (default 0.01)")
    parser.add_argument("--max-steps", type=int, default=8, metavar="N",
                        help="hardware steps at most (default 8); then exit 1")
    parser.add_argument("--readings", type=int, default=16, metavar="N",
                        help="meter readings per step at least, averaged (default 16)")
    parser.add_argument("--max-readings", type=int, default=None, metavar="N",
                        help="more readings, one at a time up to N, while the step's (with "
                             "--targets: a head's) standard error exceeds a third of a tolerance "
                             "(default the larger of 64 and --readings); a target is met "
                             "when error + 2 standard errors is within tolerance"),
    parser.add_argument("--settle-s", type=float, default=1.0, metavar="S",
                        help="wait after setting the levels (default 1 s)")
    parser.add_argument("--warmup-s", type=float, default=0.0, metavar="S",
                        help="show the first levels this long before the first reading, so "
                             "the heat sink warms (default 0)")
    parser.add_argument("--scene", metavar="SCENE.toml",
                        help="the target is at a sensor of this scene, through its transport; "
                             "with --targets the room (default: the rig's scene)")
    parser.add_argument("--sensor", metavar="NAME", help="with --scene: the sensor")
    parser.add_argument("--quality", choices=("draft", "normal", "high"), default="draft",
                        help="with --scene: the transport's quality (default draft)")
    parser.add_argument("--meter-model", metavar="lab|METER.toml",
                        help="with --targets: plan with what the heads read through their "
                             "filters, not CIE XYZ: 'lab' (a virtual rig: the virtual lab's "
                             "meter) or a TOML with the heads' [meter] filters")
    parser.add_argument("--lab", metavar="LAB.toml",
                        help="virtual lab physics parameters (default: the built-in ones)")
    parser.add_argument("--record", metavar="DIR",
                        help="record each serial device's traffic to DIR/<device>.jsonl")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=run_tune)


def _request(args):
    from rig.tune.request import TuneRequest

    for name, value in (("--settle-s", args.settle_s), ("--warmup-s", args.warmup_s)):
        if not value >= 0:
            raise InputError(f"{name} {value}: expected a time >= 0 (s)")
    scene = str(Path(args.scene).resolve()) if args.scene else None
    if args.targets is not None:
        from rig.tune.targets import TargetsRequest, read_targets

        if args.sensor is not None:
            raise InputError("--sensor is for --target; --targets names each target's sensor")
        if args.white != "D65":
            raise InputError("--white goes with --target (one luminaire); --targets "
                             "scores colour against D65")
        from rig.tune.request import DEFAULT_MAX_READINGS
        text, _ = read_targets(Path(args.targets))
        meter = args.meter_model if args.meter_model in (None, "lab") else \
            str(Path(args.meter_model).resolve())
        return TargetsRequest(text, args.characterization, args.objective or "power",
                              args.tolerance_de, args.tolerance_e, args.max_steps,
                              args.readings, args.settle_s, args.warmup_s, scene, args.quality,
                              str(args.targets), meter,
                              args.max_readings if args.max_readings is not None
                              else max(DEFAULT_MAX_READINGS, args.readings))
    if args.meter_model is not None:
        raise InputError("--meter-model goes with --targets")
    if args.objective is not None and args.objective not in OBJECTIVES:
        raise InputError(f"--objective {args.objective}: with --target (one luminaire) allowed "
                         f"values: {', '.join(OBJECTIVES)}")
    from rig.tune.request import DEFAULT_MAX_READINGS

    max_readings = args.max_readings if args.max_readings is not None else \
        max(DEFAULT_MAX_READINGS, args.readings)
    return TuneRequest(args.target, args.characterization, args.objective or "ra",
                       args.tolerance_de,
                       args.tolerance_e, args.max_steps, args.readings, args.settle_s,
                       args.warmup_s, scene, args.sensor, args.quality,
                       max_readings=max_readings, white=args.white)


def run_tune(args) -> int:
    from rig.config.rigs import load_rig
    from rig.tune import session

    request = _request(args)
    rig = load_rig(args.rig)
    if args.targets is not None:
        return run_lighting_tune(args, request, rig)
    outcome = session.start(args.db, request, rig, lab_path=args.lab,
                            record_dir=Path(args.record) if args.record else None,
                            progress=None if args.json else sys.stderr)
    return report_outcome(args.db, outcome, request, args.json)


def run_lighting_tune(args, request, rig) -> int:
    from rig.tune import lighting

    if not rig.many:
        raise InputError(f"--targets: rig {rig.name} has one luminaire and one head; use "
                         "--target")
    model, outcome = lighting.start(args.db, request, rig, lab_path=args.lab,
                                    record_dir=Path(args.record) if args.record else None,
                                    progress=None if args.json else sys.stderr)
    return report_lighting(args.db, model, outcome, request, rig.virtual, args.json)


def report_lighting(db, model, outcome, request, virtual: bool, json_out: bool) -> int:
    from rig.tune.lighting import outcome_json

    result = outcome_json(model, outcome, request, virtual)
    if json_out:
        print_json(result)
    else:
        state = (f"converged in {len(outcome.steps)} step(s)" if outcome.converged
                 else outcome.status + (f" ({outcome.reason})" if outcome.reason else ""))
        print(f"run {outcome.run_id}: tune {request.label}: {state}; "
              f"{result['power_w']:.1f} W" if result["power_w"] is not None else
              f"run {outcome.run_id}: tune {request.label}: {state}")
        for sensor, entry in result["sensors"].items():
            if entry["target"] is None or "measured" not in entry:
                continue
            Y, sem = entry["measured"]["Y"], entry["measured_sem"]["Y"]
            de = "" if entry["delta_e"] is None else f", ΔE*ab {entry['delta_e']:.3f}"
            if entry.get("delta_uv") is not None:
                de += f", Δu'v' {entry['delta_uv']:.4f}"
            sem_text = "" if sem is None else f" ± {sem:.2f}"
            head = "" if entry["head"] == sensor else f" ({entry['head']})"
            print(f"  {sensor}{head}: {Y:.1f}{sem_text} lx (target "
                  f"{'>= ' if entry['target']['E_min'] else ''}{entry['target']['E']:g}), "
                  f"E error {100 * entry['e_error']:+.2f} %{de}")
        if virtual:
            print("  (VIRTUAL lab: simulated instruments)")
    if outcome.status in ("failed", "interrupted"):
        print(f"continue with: rig resume --db {db} {outcome.run_id}", file=sys.stderr)
    return 0 if outcome.converged else {"interrupted": 130}.get(outcome.status, 1)


def resume_tune(db, run_id: int, json_out: bool = False,
                accept_device_change: bool = False) -> int:
    from rig.store.store import Store
    from rig.tune import session
    from rig.tune.request import request_from_toml
    from rig.tune.targets import is_targets_request

    with Store.existing(db, read_only=True) as store:
        record = store.run(run_id)
    if is_targets_request(record.campaign_toml):
        from rig.tune import lighting
        from rig.tune.targets import targets_request_from_toml

        model, outcome = lighting.resume(db, run_id, record,
                                         progress=None if json_out else sys.stderr,
                                         accept_device_change=accept_device_change)
        request = targets_request_from_toml(record.campaign_toml, f"run {run_id}")
        return report_lighting(db, model, outcome, request, record.virtual, json_out)
    outcome = session.resume(db, run_id, progress=None if json_out else sys.stderr,
                             accept_device_change=accept_device_change)
    request = request_from_toml(record.campaign_toml, f"run {run_id}")
    return report_outcome(db, outcome, request, json_out)


def _pm(sem, scale: float = 1.0) -> str:
    """`` ± sem`` (a standard error), nothing where there is none (one reading)."""
    return "" if sem is None else f" ± {scale * sem:.2f}" if scale != 1.0 else f" ± {sem:.3f}"


def report_outcome(db, outcome, request, json_out: bool) -> int:
    from rig.tune.summary import tune_summary

    result = tune_summary(db, outcome.run_id)
    if result["final"] is not None:  # the spectrum goes to the report, not to the terminal
        result["final"].pop("spectrum_W_m2_nm")
    result["model_step_ms"] = None if outcome.model_step_s is None \
        else 1000 * outcome.model_step_s
    code = 0 if outcome.converged else {"interrupted": 130}.get(outcome.status, 1)
    if json_out:
        print_json(result)
    else:
        final = result["final"]
        state = (f"converged in {len(outcome.steps)} step(s)" if outcome.converged
                 else f"{outcome.status}" + (f" ({outcome.reason})" if outcome.reason else ""))
        line = f"run {outcome.run_id}: tune {request.target}: {state}"
        if final is not None:
            levels = ",".join(f"{k}={v}" for k, v in final["levels"].items())
            line += (f"; {levels}: ΔE*ab {final['delta_e']:.3f}{_pm(final['delta_e_sem'])}, "
                     f"E error {100 * final['e_error']:+.2f}"
                     f"{_pm(final['e_error_sem'], 100)} %, Δu'v' {final['delta_uv']:.4f} "
                     f"({final['readings']} readings); Ra {final['ra']:.1f}, Rf "
                     f"{final['rf']:.1f}, CCT {final['cct']:.0f} K, Duv {final['duv']:+.4f}")
        print(line + ("  (VIRTUAL lab: simulated instruments)" if result["virtual"] else ""))
    if outcome.status in ("failed", "interrupted"):
        print(f"continue with: rig resume --db {db} {outcome.run_id}", file=sys.stderr)
    return code
