"""``rig demo``: the whole study on the built-in virtual lab.

1. characterise each channel alone at every level 1..1000, plus a dark, with
   the spectroradiometer (built-in campaign ``characterize``: 4001 spectra);
2. sweep the 10^4-pattern RGBY grid with the colour meter (``rgby-grid``);
3. simulate the same patterns from the characterisation;
4. compare simulated with measured colour and print the tolerance table;
5. render the virtual lab's room (built-in ``virtual-lab-room.toml``, or ``--scene``) for
   the chosen patterns (``--patterns``, default: the study's two and the grid's worst
   and best by ΔE) from the VIRTUAL characterisation (``rig render --run``: ``renders/``);
6. photograph the room under the same patterns with the virtual camera
   (``rig photograph --index``: ``photos/``, 16-bit TIFFs marked VIRTUAL);
7. write the tolerance report (``rig report``) with its section of renders against
   photographs;
8. end by rendering the room for one pattern, the study's R=600,G=1000,B=1000,Y=1000
   (``rig render --pattern``: ``lab-room.png`` and ``lab-room.exr``, Y in cd/m^2),
9. write the live page of the room under any pattern (``rig view``: ``view.html``, which
   the report links), and print where everything is.

Every reading comes from the virtual lab's simulated instruments, and the
output says so. The store is written afresh in ``--out``. ``--quick`` takes
the built-in ``characterize-quick`` (81 spectra) and ``quick`` (81 patterns)
campaigns instead: the whole chain in seconds. The campaigns are read from
the installed package, so the demo runs from a wheel anywhere.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from rig.analysis.comparison import compare_run
from rig.analysis.pattern_images import STUDY_PATTERNS, pattern_text
from rig.analysis.simulation import simulate_run
from rig.commands import add_command
from rig.config.campaigns import load_campaign
from rig.config.rigs import load_rig
from rig.errors import RigError
from rig.io.output import prepare_output_dir
from rig.report import write_report
from rig.report.comparisons import ImageSources
from rig.run import session
from rig.store.store import Store
from sim.comparison import summarise
from sim.tolerance import format_table

DEMO_SCENE = "virtual-lab-room.toml"
"""The virtual lab's room, built in (``rig/builtin/scenes``), so a wheel renders it too."""

CAMPAIGNS = {False: ("characterize", "rgby-grid"), True: ("characterize-quick", "quick")}
"""The built-in (characterisation, grid) campaigns, full and ``--quick``."""


def register(subparsers) -> None:
    parser = add_command(subparsers, "demo")
    parser.add_argument("--out", default="out/demo", help="folder for the store and results")
    parser.add_argument("--quick", action="store_true",
                        help="coarse characterisation (81 spectra) and an 81-pattern grid")
    parser.add_argument("--characterization", metavar="CAMPAIGN",
                        help="characterisation campaign (a file or a built-in name; default "
                             "characterize, or characterize-quick with --quick)")
    parser.add_argument("--grid", metavar="CAMPAIGN",
                        help="grid campaign (default rgby-grid, or quick with --quick)")
    parser.add_argument("--lab", metavar="LAB.toml", help="virtual lab physics parameters")
    parser.add_argument("--scene", metavar="SCENE.toml",
                        help="scene rendered and photographed (default: the built-in "
                             "virtual-lab-room)")
    parser.add_argument("--patterns", default="default", metavar="SELECTION",
                        help="patterns rendered and photographed (as rig render --run "
                             "--patterns; default: the study's two, the worst and the best)")
    parser.set_defaults(func=run)


def _run(db: Path, campaign_path: str, lab: str | None, what: str) -> int:
    print(f"\n{what}: {campaign_path}", flush=True)
    started = time.perf_counter()
    outcome = session.start(db, load_campaign(campaign_path), load_rig("virtual"),
                            lab_path=lab, progress=sys.stderr)
    if outcome.status != "completed":
        raise RigError(f"{what} run {outcome.run_id} {outcome.status}: {outcome.reason}")
    print(f"  run {outcome.run_id}: {outcome.measured} steps in "
          f"{time.perf_counter() - started:.1f} s")
    return outcome.run_id


def run(args) -> int:
    out = prepare_output_dir(args.out)
    db = out / "lab.sqlite"
    for stale in out.glob("lab.sqlite*"):
        stale.unlink()
    print("spectral-rig demo: the study on the VIRTUAL lab (every instrument is simulated)")
    char_campaign, grid_campaign = CAMPAIGNS[args.quick]
    char_run = _run(db, args.characterization or char_campaign, args.lab, "characterisation")
    grid_run = _run(db, args.grid or grid_campaign, args.lab, "RGBY grid")
    with Store(db) as store:
        simulated = simulate_run(store, grid_run, char_run)
        found = compare_run(store, grid_run, char_run)
    print(f"\nsimulated {simulated} patterns of run {grid_run} from the characterisation "
          f"(run {char_run})")
    summary = summarise(found.comparison)
    s = summary["delta_e"]["cie1976"]
    print(f"\nsimulated against measured (VIRTUAL meter), {summary['n']} patterns, "
          f"relative colour (Y = 100), white D65")
    print(f"ΔE*ab mean {s['mean']:.2f}  median {s['median']:.2f}  p95 {s['p95']:.2f}  "
          f"max {s['max']:.2f}\n")
    print(format_table(summary["classes"]))
    from rig.builtin import builtin_file

    scene = args.scene or str(builtin_file("scenes", DEMO_SCENE))
    renders, photos = _renders_and_photos(args, scene, db, grid_run, char_run, out)
    report = write_report(db, grid_run, char_run, out / "report",
                          ImageSources(renders, photos), view_page=out / "view.html")
    image, xyz = _render_one(scene, db, char_run, out)
    view = _view_page(scene, db, grid_run, char_run, photos, out)
    print(f"\nreport: {report}  (with renders set against VIRTUAL photographs)")
    print(f"view: {view}  (open it in a browser: the room under any pattern, live)")
    print(f"render: {image}, XYZ {xyz}  (pattern {ONE_PATTERN})")
    print(f"store: {db}  (rig runs --db {db})")
    print(f"compare again: rig compare --db {db} --run {grid_run} --characterization {char_run}")
    return 0


def _command(module: str, argv: list[str]) -> int:
    """Run a rig command of ``module`` as its command line ``argv`` would: its own parser,
    defaults and checks."""
    import argparse
    import importlib

    parser = argparse.ArgumentParser(prog="rig")
    importlib.import_module(module).register(parser.add_subparsers(dest="command"))
    args = parser.parse_args([str(a) for a in argv])
    return int(args.func(args) or 0)


ONE_PATTERN = pattern_text(STUDY_PATTERNS[1])
"""The pattern the demo ends by rendering: the study's R=600,G=1000,B=1000,Y=1000."""


def _render_one(scene: str, db: Path, char_run: int, out: Path):
    image, xyz = out / "lab-room.png", out / "lab-room.exr"
    print(f"\nrendering {Path(scene).name} for one pattern, {ONE_PATTERN}, from the VIRTUAL "
          f"characterisation (run {char_run})", flush=True)
    _command("rig.commands.render", ["render", scene, "--db", db, "--characterization",
                                     char_run, "--pattern", ONE_PATTERN, "--out", image,
                                     "--xyz", xyz, "--no-cache"])
    return image, xyz


def _renders_and_photos(args, scene: str, db: Path, grid_run: int, char_run: int, out: Path):
    renders, photos = out / "renders", out / "photos"
    print(f"\nrendering {Path(scene).name} for the patterns {args.patterns!r} of run "
          f"{grid_run} from the VIRTUAL characterisation (run {char_run})", flush=True)
    _command("rig.commands.render", ["render", scene, "--db", db, "--run", grid_run,
                                     "--characterization", char_run, "--out", renders,
                                     "--patterns", args.patterns, "--no-cache"])
    print("\nphotographing them with the VIRTUAL camera (the virtual lab's luminaire itself, "
          "all channels on)", flush=True)
    _command("rig.commands.photograph", ["photograph", scene, "--index",
                                         renders / "index.json", "--out", photos,
                                         "--no-cache", *(["--lab", args.lab] if args.lab
                                                         else [])])
    return renders, photos


def _view_page(scene: str, db: Path, grid_run: int, char_run: int, photos: Path, out: Path):
    page = out / "view.html"
    print(f"\nwriting the live page of {Path(scene).name} under any pattern (rig view)",
          flush=True)
    _command("rig.commands.view", ["view", scene, "--db", db, "--characterization", char_run,
                                   "--run", grid_run, "--photos", photos, "--out", page,
                                   "--no-cache"])
    return page
