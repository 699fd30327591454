"""``rig tune``: set the luminaire to a target colour and illuminance, the meter in the loop
(docs/tune.md); ``rig resume`` of a tune run comes here too."""

from __future__ import annotations

import sys
from pathlib import Path

from rig.commands import DB_HELP, RUN_ID, add_command
from rig.errors import InputError
from rig.io.json_output import print_json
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
    parser.add_argument("--target", required=True, metavar="TARGET",
                        help="E=LX,x=X,y=Y or E=LX,cct=K,duv=D (CIE 1931; duv default 0)")
    parser.add_argument("--objective", default="ra", choices=tuple(OBJECTIVES),
                        help="the metamer to choose: " + "; ".join(
                            f"{k}: {v}" for k, v in OBJECTIVES.items()) + " (default ra)")
    parser.add_argument("--tolerance-de", type=float, default=0.5, metavar="DE",
                        help="ΔE*ab to the target, each at Y = 100, D65 (default 0.5)")
    parser.add_argument("--tolerance-e", type=float, default=0.01, metavar="REL",
                        help="relative illuminance error (default 0.01)")
    parser.add_argument("--max-steps", type=int, default=8, metavar="N",
                        help="hardware steps at most (default 8); then exit 1")
    parser.add_argument("--readings", type=int, default=16, metavar="N",
                        help="meter readings per step, averaged (default 16)")
    parser.add_argument("--settle-s", type=float, default=1.0, metavar="S",
                        help="wait after setting the levels (default 1 s)")
    parser.add_argument("--warmup-s", type=float, default=0.0, metavar="S",
                        help="show the first levels this long before the first reading, so "
                             "the heat sink warms (default 0)")
    parser.add_argument("--scene", metavar="SCENE.toml",
                        help="the target is at a sensor of this scene, through its transport")
    parser.add_argument("--sensor", metavar="NAME", help="with --scene: the sensor")
    parser.add_argument("--quality", choices=("draft", "normal", "high"), default="draft",
                        help="with --scene: the transport's quality (default draft)")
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
    return TuneRequest(args.target, args.characterization, args.objective, args.tolerance_de,
                       args.tolerance_e, args.max_steps, args.readings, args.settle_s,
                       args.warmup_s, scene, args.sensor, args.quality)


def run_tune(args) -> int:
    from rig.config.rigs import load_rig
    from rig.tune import session

    request = _request(args)
    rig = load_rig(args.rig)
    outcome = session.start(args.db, request, rig, lab_path=args.lab,
                            record_dir=Path(args.record) if args.record else None,
                            progress=None if args.json else sys.stderr)
    return report_outcome(args.db, outcome, request, args.json)


def resume_tune(db, run_id: int, json_out: bool = False) -> int:
    from rig.store.store import Store
    from rig.tune import session
    from rig.tune.request import request_from_toml

    outcome = session.resume(db, run_id, progress=None if json_out else sys.stderr)
    with Store.existing(db, read_only=True) as store:
        request = request_from_toml(store.run(run_id).campaign_toml, f"run {run_id}")
    return report_outcome(db, outcome, request, json_out)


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
            line += (f"; {levels}: ΔE*ab {final['delta_e']:.3f}, E error "
                     f"{100 * final['e_error']:+.2f} %; Ra {final['ra']:.1f}, Rf "
                     f"{final['rf']:.1f}, CCT {final['cct']:.0f} K, Duv {final['duv']:+.4f}")
        print(line + ("  (VIRTUAL lab: simulated instruments)" if result["virtual"] else ""))
    if outcome.status in ("failed", "interrupted"):
        print(f"continue with: rig resume --db {db} {outcome.run_id}", file=sys.stderr)
    return code
