"""``rig demo``: the whole study on the built-in virtual lab.

1. characterise each channel alone at every level 1..1000, plus a dark, with
   the spectroradiometer (built-in campaign ``characterize``: 4001 spectra);
2. sweep the 10^4-pattern RGBY grid with the colour meter (``rgby-grid``);
3. simulate the same patterns from the characterisation;
4. compare simulated with measured colour and print the tolerance table;
5. render the virtual lab's room (built-in ``virtual-lab-room.toml``, or ``--scene``) for
   the chosen patterns (``--patterns``, default: the study's two and the grid's worst
   and best by ΔE) from the VIRTUAL characterisation (as ``rig render --run``: ``renders/``);
6. photograph the room under the same patterns with the virtual camera
   (as ``rig photograph --index``: ``photos/``, 16-bit TIFFs marked VIRTUAL);
7. write the tolerance report (as ``rig report``) with its section of renders against
   photographs;
8. end by rendering the room for one pattern, the study's R=600,G=1000,B=1000,Y=1000
   (as ``rig render --pattern``: ``lab-room.png`` and ``lab-room.exr``, Y in cd/m^2);
9. write the live page of the room under any pattern (as ``rig view``: ``view.html``,
   which the report links, from the same solved transport);
10. the intelligent-lighting office (docs/intelligent-lighting.md): the gain matrix of the
    built-in ``virtual-office`` (12 luminaires, 6 heads) measured (``gains``), set against
    the simulated room (as ``rig compare --gains --meter-model lab``, from the study's
    characterisation standing for every luminaire) with its report, a least-power tune to
    the built-in targets (as ``rig tune --targets``) and the office rendered at the tuned
    levels (``office.png``); then print where everything is.

Each step calls the functions its command calls, not the command's line: the
room's transport is solved once for the renders of steps 5 and 8 (the closing image
is a weighted sum of the same basis images) and once more, at the photographs'
quality, for step 6; the comparison of step 4 is computed once and serves the
table, the choice of the worst and best patterns and the report. A further step
is one more call at the end of :func:`run`.

Every reading comes from the virtual lab's simulated instruments, and the
output says so. The store is written afresh in ``--out``. ``--quick`` takes
the built-in ``characterize-quick`` (81 spectra) and ``quick`` (81 patterns)
campaigns instead: the whole chain in seconds. The campaigns are read from
the installed package, so the demo runs from a wheel anywhere.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

from rig.analysis.comparison import compare_run
from rig.analysis.pattern_images import STUDY_PATTERNS, pattern_text
from rig.analysis.simulation import simulate_run
from rig.builtin import builtin_file
from rig.commands import add_command
from rig.config.campaigns import load_campaign
from rig.config.rigs import load_rig
from rig.errors import RigError, require_extra
from rig.io.output import prepare_output_dir
from rig.report import write_report
from rig.report.comparisons import ImageSources
from rig.report.data import WHITE as REPORT_WHITE
from rig.run import session
from rig.store.store import Store
from sim.colour.comparison import summarise
from sim.colour.tolerance import format_table

DEMO_SCENE = "virtual-lab-room.toml"
"""The virtual lab's room, built in (``rig/builtin/scenes``), so a wheel renders it too."""

RENDER_QUALITY, PHOTO_QUALITY = "normal", "high"
"""The transports' qualities: rig render's default for the renders, rig photograph's for the
VIRTUAL photographs (the room a camera would see, a finer solve)."""


def _photo_settings():
    """:data:`PHOTO_QUALITY`'s settings, but at most ``normal``'s extended form-factor rays
    per patch: ``high``'s 2048 through the room's glossy floor take the photographs' solve
    from about 2 to over 6 minutes on 2 cores, for light through glossy surfaces a few
    per cent closer (docs/benchmarks.md), which the demo does not need."""
    from sim.render.light_transport import QUALITY, transport_settings

    rays = min(QUALITY[PHOTO_QUALITY].glossy_patch_rays, QUALITY["normal"].glossy_patch_rays)
    return transport_settings(PHOTO_QUALITY, glossy_patch_rays=rays)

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
    for extra in ("render", "photos"):  # before the measurements, not after them
        require_extra(extra)
    out = prepare_output_dir(args.out)
    db = out / "lab.sqlite"
    for stale in out.glob("lab.sqlite*"):
        stale.unlink()
    print("spectral-rig demo: the study on the VIRTUAL lab (every instrument is simulated)")
    char_campaign, grid_campaign = CAMPAIGNS[args.quick]
    char_run = _run(db, args.characterization or char_campaign, args.lab, "characterisation")
    grid_run = _run(db, args.grid or grid_campaign, args.lab, "RGBY grid")
    found = _simulate_and_compare(db, grid_run, char_run)
    scene_path = args.scene or str(builtin_file("scenes", DEMO_SCENE))
    room = _Room.solve(scene_path, db, char_run)
    renders = _render_patterns(room, args.patterns, db, grid_run, found, out / "renders")
    photos = _photograph(room, args.lab, renders, out / "photos")
    report = write_report(db, grid_run, char_run, out / "report",
                          ImageSources(renders, photos), compared=found,
                          view_page=out / "view.html")
    image, xyz = _render_one(room, out)
    view = _view_page(room, db, grid_run, found, photos, out)
    office = _office(db, out, char_run, args.lab)
    print(f"\nreport: {report}  (with renders set against VIRTUAL photographs)")
    print(f"view: {view}  (open it in a browser: the room under any pattern, live)")
    print(f"render: {image}, XYZ {xyz}  (pattern {ONE_PATTERN})")
    print(f"office: {office['report']}  (its gains against the simulated room), "
          f"{office['image']}  (at the tuned levels), {office['view']}  (live, every "
          "luminaire's sliders and the plan)")
    print(f"store: {db}  (rig runs --db {db})")
    print(f"compare again: rig compare --db {db} --run {grid_run} --characterization {char_run}")
    return 0


def _simulate_and_compare(db: Path, grid_run: int, char_run: int):
    """Simulate the grid run's patterns, compare them with the meter once (white D65, the
    report's), and print the tolerance table; returns the comparison for the later steps."""
    with Store(db) as store:
        simulated = simulate_run(store, grid_run, char_run)
        found = compare_run(store, grid_run, char_run, white=REPORT_WHITE)
    print(f"\nsimulated {simulated} patterns of run {grid_run} from the characterisation "
          f"(run {char_run})")
    summary = summarise(found.comparison)
    s = summary["delta_e"]["cie1976"]
    print(f"\nsimulated against measured (VIRTUAL meter), {summary['n']} patterns, "
          f"relative colour (Y = 100), white D65")
    print(f"ΔE*ab mean {s['mean']:.2f}  median {s['median']:.2f}  p95 {s['p95']:.2f}  "
          f"max {s['max']:.2f}\n")
    print(format_table(summary["classes"]))
    return found


@dataclass
class _Room:
    """The scene lit by the VIRTUAL characterisation's channels, its transport solved once
    (rig render's default quality): every render of the demo is a weighted sum of it."""

    path: str
    scene: object
    channels: object
    model: object
    char_run: int
    solved: object
    synthesis: object = None
    """The channels' basis images, formed by the renders of the patterns."""

    @classmethod
    def solve(cls, path: str, db: Path, char_run: int) -> _Room:
        from rig.analysis.rendering import (
            Progress,
            channels_from_store,
            scene_channel_model,
            solved_transport,
        )
        from rig.config.scenes import load_scene
        from sim.render import transport_settings

        scene = load_scene(path)
        channels = channels_from_store(db, char_run)
        model = scene_channel_model(scene, channels, path)
        print(f"\nsolving the transport of {Path(path).name} once, lit by the VIRTUAL "
              f"characterisation (run {char_run})", flush=True)
        solved, _ = solved_transport(scene, transport_settings(RENDER_QUALITY), None, False,
                                     Progress("rig demo"))
        return cls(path, scene, channels, model, char_run, solved)


def _render_patterns(room: _Room, selection: str, db: Path, grid_run: int, found,
                     renders: Path) -> Path:
    from rig.analysis.pattern_images import pattern_table, select_patterns
    from rig.commands.render import render_run_patterns

    with Store.existing(db, read_only=True) as store:
        record = store.run(grid_run)
        table = pattern_table(store, grid_run, room.char_run, compared=found)
    chosen = select_patterns(table, selection, grid_run)
    print(f"\nrendering {Path(room.path).name} for the patterns {selection!r} of run "
          f"{grid_run}", flush=True)
    room.synthesis = render_run_patterns(room.solved, False, room.scene, room.model,
                                         room.channels, record, room.char_run, chosen,
                                         prepare_output_dir(renders), selection)
    return renders


def _photograph(room: _Room, lab_path: str | None, renders: Path, photos: Path) -> Path:
    """The rendered patterns photographed by the VIRTUAL camera: the virtual lab's luminaire
    itself (all channels on), through its own transport at the photographs' quality."""
    from rig.analysis.pattern_images import pattern_name, read_index
    from rig.analysis.rendering import Progress, solved_transport
    from rig.commands.photograph import photograph_patterns
    from rig.config.virtual_lab import load_virtual_lab
    from sim.camera.sensor import CameraModel

    lab = load_virtual_lab(lab_path)
    names = lab.luminaire.names
    index = read_index(renders / "index.json", "renders", names)
    patterns = [(pattern_name([e[n] for n in names]), [e[n] for n in names])
                for e in index["images"]]
    print("\nphotographing them with the VIRTUAL camera (the virtual lab's luminaire itself, "
          "all channels on)", flush=True)
    solved, _ = solved_transport(room.scene, _photo_settings(), None, False,
                                 Progress("rig demo"))
    folder = prepare_output_dir(photos)
    photograph_patterns(solved, lab, room.scene, patterns,
                        [folder / f"{stem}.tif" for stem, _ in patterns], CameraModel(),
                        quality=PHOTO_QUALITY)
    return photos


ONE_PATTERN = pattern_text(STUDY_PATTERNS[1])
"""The pattern the demo ends by rendering: the study's R=600,G=1000,B=1000,Y=1000."""


def _render_one(room: _Room, out: Path):
    """The closing image, from the room's transport already solved (no second solve)."""
    from rig.analysis.rendering import parse_pattern
    from rig.commands.render import write_render

    image, xyz = out / "lab-room.png", out / "lab-room.exr"
    print(f"\nrendering {Path(room.path).name} for one pattern, {ONE_PATTERN}", flush=True)
    pattern = room.model.check_levels(parse_pattern(ONE_PATTERN))[0]
    write_render(image, xyz, room.scene, room.solved, False, room.synthesis.spectra(pattern),
                 pattern, room.channels)
    return image, xyz


def _view_page(room: _Room, db: Path, grid_run: int, found, photos: Path, out: Path) -> Path:
    """The live page (as ``rig view``), from the room's transport already solved."""
    from rig.io.output import write_output
    from rig.report.view import view_html
    from rig.report.view_build import grid_content, photo_content, view_content

    page = out / "view.html"
    print(f"\nwriting the live page of {Path(room.path).name} under any pattern (rig view)",
          flush=True)
    grid = grid_content(db, grid_run, room.char_run, compared=found)
    shots = photo_content(photos, room.model.channels, room.model.highest_level)
    content = view_content(room.scene, room.path, room.solved, room.channels, room.model,
                           quality=RENDER_QUALITY, grid=grid, photos=shots)
    write_output(page, view_html(content))
    return page


OFFICE_RIG, OFFICE_TARGETS = "virtual-office", ("targets", "virtual-office.toml")
"""The built-in rig of several luminaires and its example targets."""


def _office(db: Path, out: Path, char_run: int, lab: str | None) -> dict:
    """The office: its gains measured and compared, a report of them, a tune, a render."""
    from rig.analysis.gains import compare_gains
    from rig.commands.compare import format_gains
    from rig.report.gains import write_gains_report
    from rig.tune import lighting
    from rig.tune.request import DEFAULT_MAX_READINGS
    from rig.tune.targets import TargetsRequest

    rig = load_rig(OFFICE_RIG)
    print(f"\nthe intelligent-lighting office: rig {OFFICE_RIG} (12 luminaires, 6 heads)",
          flush=True)
    started = time.perf_counter()
    outcome = session.start(db, load_campaign("gains"), rig, lab_path=lab, progress=sys.stderr)
    if outcome.status != "completed":
        raise RigError(f"gains run {outcome.run_id} {outcome.status}: {outcome.reason}")
    gains_run = outcome.run_id
    print(f"  gains run {gains_run}: {outcome.measured} steps in "
          f"{time.perf_counter() - started:.1f} s")
    found = compare_gains(db, gains_run, char_run, meter_model="lab")
    print("  " + format_gains(found, 5).replace("\n", "\n  "))
    report = write_gains_report(db, gains_run, char_run, out / "office-report", comparison=found)
    targets = builtin_file(*OFFICE_TARGETS)
    request = TargetsRequest(targets.read_text(encoding="utf-8"), char_run, warmup_s=1800.0,
                             source=f"rig/builtin/{'/'.join(OFFICE_TARGETS)}",
                             meter_model="lab", max_readings=DEFAULT_MAX_READINGS)
    print(f"\ntuning the office to {request.source} (least power)", flush=True)
    model, tuned = lighting.start(db, request, rig, lab_path=lab, progress=sys.stderr)
    print(f"  tune run {tuned.run_id}: {'converged' if tuned.converged else tuned.status} in "
          f"{len(tuned.steps)} step(s), {tuned.power_w:.1f} W")
    image = _render_office(model, tuned, out)
    page = _office_view(db, char_run, tuned.run_id, out)
    return {"report": report, "image": image, "view": page, "gains_run": gains_run,
            "tune_run": tuned.run_id}


def _office_view(db: Path, char_run: int, tune_run: int, out: Path) -> Path:
    """The office's live page (as ``rig view --tune``): every luminaire's sliders, the plan."""
    from rig.config.scenes import load_scene
    from rig.report.view_fixtures_build import write_fixture_view

    path = Path(str(builtin_file("scenes", "virtual-office.toml")))
    page = out / "office-view.html"
    print(f"\nwriting the live page of the office (rig view --tune {tune_run})", flush=True)
    write_fixture_view(load_scene(path), str(path), db, char_run, page, tune_run=tune_run,
                       quality=RENDER_QUALITY)
    return page


def _render_office(model, tuned, out: Path) -> Path:
    """The office at the tuned levels (as ``rig render --levels``), from its own transport."""
    from rig.analysis.rendering import solved_transport
    from rig.commands.render import write_render
    from rig.config.scenes import load_scene
    from sim.render import transport_settings
    from sim.synthesis.channels import FixtureSynthesis

    image = out / "office.png"
    scene = load_scene(Path(str(builtin_file("scenes", "virtual-office.toml"))))
    solved, cached = solved_transport(scene, transport_settings(RENDER_QUALITY))
    setting = {name: levels for name, levels in model.setting(tuned.steps[-1].levels)}
    spectra = FixtureSynthesis(solved, model.models).spectra(setting)
    text = "; ".join(f"{n}=" + ",".join(map(str, v)) for n, v in setting.items())
    write_render(image, out / "office.exr", scene, solved, cached, spectra, None, None,
                 setting_text=text)
    return image

