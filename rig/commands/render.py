"""``rig render`` and ``rig illuminance``: a scene lit by a pattern of the characterised
luminaire, as an image or as sensor readings (see docs/scenes.md, docs/rendering.md);
``rig render --run``: images of a grid run's patterns, from the per-channel transport."""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np

from rig.commands import DB_HELP, RUN_ID, add_command
from rig.errors import InputError
from rig.io.json_output import print_json

QUALITIES = ("draft", "normal", "high")


def _common(parser) -> None:
    parser.add_argument("scene", metavar="SCENE.toml")
    parser.add_argument("--pattern", metavar="R=..,G=..,B=..,Y=..",
                        help="channel levels (missing channels are 0) of every \"channels\" "
                             "luminaire (every fixture); needed when the scene uses spectrum "
                             "= \"channels\", unless --levels gives each fixture its own")
    parser.add_argument("--levels", metavar="FIXTURE=L,L,..", action="append",
                        help="a fixture's own levels, in its channels' order (e.g. "
                             "L3=100,200,300,400; repeatable): the scene's luminaires that "
                             "name it (fixture = \"L3\") take them; a fixture not given "
                             "takes --pattern, or is dark without it")
    add_transport_options(parser)
    parser.add_argument("--db", metavar="DB",
                        help=DB_HELP + "; it holds the characterisation run")
    parser.add_argument("--characterization", metavar="RUN", type=RUN_ID,
                        help="characterisation run id in --db")
    parser.add_argument("--channels", metavar="CSV",
                        help="the four channels' spectra: wavelength_nm, then R@LEVEL.. or R, "
                             "G, B, Y columns")
    parser.add_argument("--distance-m", type=float, metavar="M",
                        help="with --channels: the on-axis distance (m) at which the CSV's "
                             "spectral irradiances were measured (an absolute scene needs it)")


def add_transport_options(parser) -> None:
    """--quality, --method, --cache, --no-cache: how the scene's transport is solved and
    kept (rig render, rig illuminance, rig view)."""
    parser.add_argument("--quality", choices=QUALITIES, default="normal")
    parser.add_argument("--method", choices=("radiosity", "pathtrace"), default="radiosity",
                        help="transport of the interreflected light (default radiosity)")
    parser.add_argument("--cache", metavar="DIR",
                        help="transport cache folder (default $XDG_CACHE_HOME/spectral-rig/"
                             "transport or ~/.cache/spectral-rig/transport)")
    parser.add_argument("--no-cache", action="store_true", help="neither read nor write it")


def register(subparsers) -> None:
    render = add_command(subparsers, "render",
                         description="Render SCENE for one pattern: an sRGB PNG (exposure and "
                                     "white in its metadata) and optionally an OpenEXR XYZ "
                                     "image with Y in cd/m^2. With --run: images of a grid "
                                     "run's patterns into the folder --out, with index.json "
                                     "and index.csv.")
    _common(render)
    render.add_argument("--out", metavar="IMG.png|DIR", required=True,
                        help="the PNG; with --run the folder for the images")
    render.add_argument("--run", metavar="RUN", type=RUN_ID,
                        help="a grid run in --db: render its patterns (--patterns or --all) "
                             "from the characterisation run --characterization")
    render.add_argument("--patterns", metavar="SELECTION", action="append",
                        help="with --run, what to render (repeatable): 'default' (the "
                             "study's R=100,G=1000,B=100,Y=1000 and R=600,G=1000,B=1000,"
                             "Y=1000 plus the run's worst and best by ΔE*ab), 'study', "
                             "'worst[:N]', 'best[:N]', or R=..,G=..,B=..,Y=..; ';' between "
                             "several")
    render.add_argument("--all", action="store_true",
                        help="with --run: every pattern of the run (PNG only)")
    render.add_argument("--xyz", metavar="IMG.exr", help="also write the XYZ float image")
    render.add_argument("--exposure", type=float, metavar="CD_M2",
                        help="luminance shown as sRGB white (default: the 99th percentile "
                             "of the pixels that do not see a luminaire)")
    render.add_argument("--white", choices=("D65", "pattern"), default="D65",
                        help="D65: colours as rendered; pattern: the light's white shown "
                             "neutral (Bradford)")
    render.set_defaults(func=run_render)
    illuminance = add_command(subparsers, "illuminance",
                              description="Illuminance (lx), XYZ and x, y at each sensor of "
                                          "SCENE, direct and total.")
    _common(illuminance)
    illuminance.add_argument("--json", action="store_true")
    illuminance.set_defaults(func=run_illuminance)


def _prepare(args, image: bool):
    from rig.analysis.rendering import (
        Progress,
        channels_from_csv,
        luminaire_channels_from_store,
        parse_pattern,
        parse_setting,
        scene_channel_model,
        scene_fixture_models,
        scene_light,
        solved_transport,
        table_notes,
    )
    from rig.config.meshes import summaries
    from rig.config.scenes import load_scene
    from sim.render import transport_settings

    with summaries() as mesh_lines:
        scene = load_scene(args.scene)
    per_luminaire = {}
    if args.db is not None or args.characterization is not None:
        if args.db is None or args.characterization is None:
            raise InputError("--db and --characterization go together: the store and the "
                             "characterisation run in it")
        if args.channels:
            raise InputError("give --db/--characterization or --channels, not both")
        per_luminaire = luminaire_channels_from_store(args.db, args.characterization)
        channels = per_luminaire.get(None) or next(iter(per_luminaire.values()))
    elif args.channels:
        distance = getattr(args, "distance_m", None)
        if distance is not None and not (np.isfinite(distance) and distance > 0):
            raise InputError(f"--distance-m {distance}: expected a distance > 0 (m)")
        channels = channels_from_csv(args.channels, distance)
    else:
        channels = None
    if getattr(args, "distance_m", None) is not None and not args.channels:
        raise InputError("--distance-m goes with --channels CSV: a characterisation run "
                         "records its own distance (campaign key spectrometer_distance_m)")
    if scene.uses_channels and channels is None:
        raise InputError(f"{args.scene}: the scene uses spectrum = \"channels\"; give the "
                         "channels' spectra with --db PATH --characterization RUN or "
                         "--channels CSV")
    levels_given = getattr(args, "levels", None) or []
    if levels_given and not scene.uses_channels:
        raise InputError(f"--levels: {args.scene} has no luminaire with spectrum = "
                         "\"channels\", so no fixture takes levels")
    if scene.uses_channels and args.pattern is None and not levels_given:
        raise InputError(f"{args.scene}: the scene uses spectrum = \"channels\"; give "
                         "--pattern R=..,G=..,B=..,Y=.. (or each fixture's --levels "
                         "FIXTURE=L,L,..)")
    if image and scene.camera is None:
        raise InputError(f"{args.scene}: no [camera]; an image needs one")
    if not image and not scene.sensors:
        raise InputError(f"{args.scene}: no [[sensors]]; illuminance needs at least one")
    model = None
    if channels is not None and scene.uses_channels:
        model = scene_channel_model(scene, channels, args.scene)
    pattern = parse_pattern(args.pattern) if args.pattern is not None else None
    if pattern is not None and channels is not None:
        pattern = channels.model.check_levels(pattern)[0]
    setting = models = None
    # a characterisation of a rig of several luminaires gives each fixture its own model
    own = {} if args.db is None or None in per_luminaire else \
        {f: c for f, c in per_luminaire.items() if f in scene.fixtures()}
    if levels_given or own:
        models = scene_fixture_models(scene, own, channels if not own else None, args.scene)
        setting = parse_setting(levels_given, models, pattern, args.scene)
    command = f"rig {'render' if image else 'illuminance'}"
    if setting is None:
        light, light_text = scene_light(scene, model, pattern), \
            _pattern_text(pattern) if pattern is not None else ""
    else:
        light = scene_light(scene, fixture_spectra={
            f: models[f].pattern_spectra(levels)[0] for f, levels in setting.items()})
        light_text = "the fixtures' levels"
    for line in mesh_lines + table_notes(scene, light, light_text):
        print(f"{command}: {line}", file=sys.stderr)
    settings = transport_settings(args.quality, method=args.method, image=image)
    progress = Progress(command)
    solved, cached = solved_transport(scene, settings, args.cache, not args.no_cache, progress)
    if setting is not None:
        from sim.synthesis.channels import FixtureSynthesis

        spectra = FixtureSynthesis(solved, models).spectra(setting)
    elif model is not None and pattern is not None:
        from sim.synthesis.channels import ChannelSynthesis

        synthesis = ChannelSynthesis(solved, model)
        spectra = synthesis.spectra(pattern)
    else:
        spectra = solved.component_spectra()
    return Prepared(scene, channels, pattern, solved, cached, spectra, setting, models)


@dataclass(frozen=True)
class Prepared:
    """What ``rig render`` and ``rig illuminance`` render: the scene, the channels and levels
    (``pattern`` for every fixture, or ``setting`` {fixture: levels} with each fixture's
    ``models``), the solved transport and each component's spectrum."""

    scene: object
    channels: object
    pattern: object
    solved: object
    cached: bool
    spectra: list
    setting: dict | None = None
    models: dict | None = None

    @property
    def levels_text(self) -> str:
        """The pattern, or each fixture's levels: ``L1 R=..,G=..; L2 ...``."""
        if self.setting is None:
            return _pattern_text(self.pattern)
        return "; ".join(f"{'(no fixture)' if f is None else f} "
                         f"{_pattern_text(levels, self.models[f].channels)}"
                         for f, levels in self.setting.items())

    def setting_json(self) -> dict | None:
        """``{fixture: {channel: level}}`` of the named fixtures, or None for one pattern."""
        if self.setting is None:
            return None
        return {f: {c: int(v) for c, v in zip(self.models[f].channels, levels, strict=True)}
                for f, levels in self.setting.items() if f is not None}


def _pattern_text(pattern, names=None) -> str:
    from rig.analysis.pattern_images import pattern_text

    if pattern is None:
        return "none"
    return pattern_text(pattern) if names is None else pattern_text(pattern, names)


def run_render(args) -> int:
    from rig.io.output import check_output_path

    if getattr(args, "run", None) is not None:
        return run_render_patterns(args)
    if getattr(args, "patterns", None) or getattr(args, "all", False):
        raise InputError("--patterns and --all go with --run GRID_RUN (the patterns of a "
                         "grid run); for one pattern give --pattern")
    check_output_path(args.out)
    if args.xyz:
        check_output_path(args.xyz, "--xyz")
    if args.exposure is not None and not args.exposure > 0:
        raise InputError(f"--exposure {args.exposure}: expected a luminance > 0 (cd/m^2)")
    prepared = _prepare(args, image=True)
    white = None
    if args.white == "pattern":
        from sim.colour.datasets import cmfs_on

        white = sum(np.asarray(S) for S in prepared.spectra) @ cmfs_on()
    write_render(args.out, args.xyz, prepared.scene, prepared.solved, prepared.cached,
                 prepared.spectra, prepared.pattern, prepared.channels, args.exposure, white,
                 prepared.levels_text if prepared.setting is not None else None)
    return 0


def write_render(out, xyz_out, scene, solved, cached: bool, spectra, pattern, channels,
                 exposure: float | None = None, white=None, setting_text: str | None = None
                 ) -> float:
    """Write the image of ``spectra`` (the sRGB PNG ``out``, the OpenEXR XYZ ``xyz_out`` if
    given) from a solved transport, each with its metadata, and say so on stderr. The
    exposure defaults to the 99th percentile of the pixels that see no luminaire; ``white``
    (XYZ) is shown neutral (None: D65); ``setting_text``: each fixture's levels, when they
    have their own. Returns the exposure (cd/m^2)."""
    from rig.io.images import XYZ_to_display, default_exposure, write_exr, write_png

    XYZ = solved.image_XYZ(spectra)
    exposure = exposure or default_exposure(XYZ, solved.luminaire_pixels())
    source = channels.label if channels is not None else "fixed spectra in the scene"
    shown = _pattern_text(pattern) if setting_text is None else setting_text
    metadata = {"scene": scene.name, "pattern": _pattern_text(pattern), "spectra": source,
                "exposure_cd_m2": f"{exposure:.6g}",
                "exposure": f"{exposure:.6g} cd/m^2 is shown as sRGB 1.0",
                "white": "D65 (colours as rendered, sRGB's white)" if white is None else
                "the pattern's white, Bradford-adapted to D65",
                "transport": f"{solved.method}, {solved.band_count} bands, key {solved.key[:16]}",
                "software": "spectral-rig rig render"}
    if setting_text is not None:
        metadata["setting"] = setting_text
    if channels is not None and channels.virtual:
        metadata["simulated"] = "VIRTUAL lab characterisation (simulated instruments)"
    write_png(out, XYZ_to_display(XYZ, exposure, white), metadata)
    if xyz_out:
        write_exr(xyz_out, XYZ, {**metadata, "units": "Y in cd/m^2 (XYZ, CIE 1931 2 degree)"})
    label = " (VIRTUAL characterisation)" if channels is not None and channels.virtual else ""
    how = "transport from the cache" if cached else f"solved in {solved.stats['seconds']:.1f} s"
    what = f"pattern {shown}" if setting_text is None else f"fixtures {shown}"
    print(f"rig render: {scene.name}, {what}{label}: {how}; "
          f"exposure {exposure:.4g} cd/m^2 -> {out}"
          + (f", XYZ -> {xyz_out}" if xyz_out else ""), file=sys.stderr)
    return exposure


def run_illuminance(args) -> int:
    from sim.colour.tristimulus import XYZ_to_xy

    prepared = _prepare(args, image=False)
    scene, channels, solved, spectra = (prepared.scene, prepared.channels, prepared.solved,
                                        prepared.spectra)
    total = solved.sensor_XYZ(spectra)
    direct = solved.sensor_XYZ(spectra, direct_only=True)
    xy = XYZ_to_xy(total)
    rows = []
    for i, name in enumerate(solved.sensor_names):
        rows.append({"name": name, "illuminance_lx": float(total[i, 1]),
                     "direct_lx": float(direct[i, 1]), "X": float(total[i, 0]),
                     "Y": float(total[i, 1]), "Z": float(total[i, 2]),
                     "x": None if np.isnan(xy[i, 0]) else float(xy[i, 0]),
                     "y": None if np.isnan(xy[i, 1]) else float(xy[i, 1]),
                     "direct": {"X": float(direct[i, 0]), "Y": float(direct[i, 1]),
                                "Z": float(direct[i, 2])}})
    source = channels.label if channels is not None else "fixed spectra in the scene"
    result = {"scene": scene.name, "pattern": _pattern_text(prepared.pattern),
              "spectra": source, "simulated": bool(channels is not None and channels.virtual),
              "method": solved.method, "transport_key": solved.key,
              "from_cache": prepared.cached, "sensors": rows}
    if prepared.setting is not None:
        result["setting"] = prepared.setting_json()
    if args.json:
        print_json(result)
        return 0
    label = "  (VIRTUAL characterisation: simulated instruments)" if result["simulated"] else ""
    what = f"pattern {result['pattern']}" if prepared.setting is None \
        else f"fixtures {prepared.levels_text}"
    print(f"{scene.name}, {what}: {source}{label}")
    print(f"{'sensor':<16}{'total lx':>11}{'direct lx':>11}{'X':>10}{'Y':>10}{'Z':>10}"
          f"{'x':>8}{'y':>8}")
    for r in rows:
        x = "-" if r["x"] is None else f"{r['x']:.4f}"
        y = "-" if r["y"] is None else f"{r['y']:.4f}"
        print(f"{r['name']:<16}{r['illuminance_lx']:>11.2f}{r['direct_lx']:>11.2f}"
              f"{r['X']:>10.2f}{r['Y']:>10.2f}{r['Z']:>10.2f}{x:>8}{y:>8}")
    return 0


def run_render_patterns(args) -> int:
    """``rig render SCENE --db PATH --run RUN --characterization CHAR --out DIR
    [--patterns SELECTION | --all]``: see docs/scenes.md ("Images of a grid run")."""
    from rig.analysis.pattern_images import pattern_table, select_patterns
    from rig.analysis.rendering import (
        Progress,
        channels_from_store,
        scene_channel_model,
        scene_light,
        solved_transport,
        table_notes,
    )
    from rig.config.meshes import summaries
    from rig.config.scenes import load_scene
    from rig.io.output import prepare_output_dir
    from rig.report.data import resolve_characterization
    from rig.store.store import Store
    from sim.render import transport_settings

    if args.db is None:
        raise InputError("--run needs --db PATH: the store holding the grid run")
    for option, value in (("--pattern", args.pattern), ("--levels", args.levels),
                          ("--xyz", args.xyz),
                          ("--channels", args.channels), ("--distance-m", args.distance_m)):
        if value is not None:
            raise InputError(f"{option} does not go with --run: the patterns come from the run "
                             "(--patterns, --all), the channels from --characterization, and "
                             "each selected image is written as PNG and OpenEXR in --out")
    if args.white != "D65":
        raise InputError("--white pattern does not go with --run: the images of a run share "
                         "one display white (D65), so that they compare")
    if args.all and args.patterns:
        raise InputError("give --patterns or --all, not both")
    if args.exposure is not None and not args.exposure > 0:
        raise InputError(f"--exposure {args.exposure}: expected a luminance > 0 (cd/m^2)")
    with Store.existing(args.db, read_only=True) as store:
        record = store.run(args.run)
        char_run = resolve_characterization(store, args.run, args.characterization)
        table = pattern_table(store, args.run, char_run)
    selection = "all" if args.all else ";".join(args.patterns or ["default"])
    chosen = select_patterns(table, selection, args.run)
    if not chosen:
        raise InputError(f"--patterns {selection!r}: selects no pattern of run {args.run}")
    with summaries() as mesh_lines:
        scene = load_scene(args.scene)
    if scene.camera is None:
        raise InputError(f"{args.scene}: no [camera]; an image needs one")
    if not scene.uses_channels:
        raise InputError(f"{args.scene}: no luminaire with spectrum = \"channels\", so every "
                         "pattern of the run would give the same image; --run needs a scene "
                         "lit by the characterised luminaire")
    channels = channels_from_store(args.db, char_run)
    model = scene_channel_model(scene, channels, args.scene)
    levels = np.array([c.levels for c in chosen]).reshape(-1, 4)
    over = (levels < 0) | (levels > model.highest_level)
    if over.any():
        row, col = np.argwhere(over)[0]
        raise InputError(f"--patterns: {chosen[row].roles[0]} pattern "
                         f"{','.join(f'{k}={v}' for k, v in zip('RGBY', levels[row], strict=True))}"
                         f": channel {'RGBY'[col]} level {levels[row, col]} is outside the "
                         f"characterised 0..{model.highest_level[col]} of run {char_run}")
    out = prepare_output_dir(args.out)
    full = model.highest_level
    for line in mesh_lines + table_notes(scene, scene_light(scene, model, full),
                                         _pattern_text(full)):
        print(f"rig render: {line}", file=sys.stderr)
    settings = transport_settings(args.quality, method=args.method)
    solved, cached = solved_transport(scene, settings, args.cache, not args.no_cache,
                                      Progress("rig render"))
    render_run_patterns(solved, cached, scene, model, channels, record, char_run, chosen,
                        out, selection, exposure=args.exposure, exr=not args.all)
    return 0


def render_run_patterns(solved, cached: bool, scene, model, channels, record, char_run: int,
                        chosen, out, selection: str, exposure: float | None = None,
                        exr: bool = True):
    """Write the images of a grid run's ``chosen`` patterns (PNG, and OpenEXR with ``exr``)
    and their index into the folder ``out``, all at one exposure (default: the 99th
    percentile of the full pattern's pixels that see no luminaire), and list them. Returns
    the :class:`sim.render.solved.ChannelSynthesis` (its basis images formed: further
    patterns of the same transport cost a weighted sum)."""
    from rig.analysis.pattern_images import write_pattern_images
    from rig.io.images import default_exposure
    from sim.synthesis.channels import ChannelSynthesis

    synthesis = ChannelSynthesis(solved, model)
    synthesis.image_basis()
    full = model.highest_level
    exposure = exposure or default_exposure(synthesis.image(full), solved.luminaire_pixels())
    virtual = channels.virtual or record.virtual
    metadata = {"scene": scene.name, "spectra": channels.label,
                "grid_run": f"run {record.run_id} ({record.campaign_name}), "
                            f"{record.measured_by}",
                "white": "D65 (colours as rendered, sRGB's white)",
                "transport": f"{solved.method}, {solved.band_count} bands, "
                             f"key {solved.key[:16]}",
                "software": "spectral-rig rig render --run"}
    if virtual:
        metadata["simulated"] = "VIRTUAL lab data (simulated instruments)"
    label = " (VIRTUAL)" if virtual else ""
    print(f"rig render: {scene.name}, run {record.run_id}{label}: {len(chosen)} patterns "
          f"({selection}), exposure {exposure:.4g} cd/m^2 for all -> {out}", file=sys.stderr)
    written = write_pattern_images(
        synthesis, chosen, out, exposure=exposure, metadata=metadata, exr=exr,
        index_extra={"scene": scene.name, "grid_run": record.run_id,
                     "characterization_run": char_run, "selection": selection,
                     "transport_from_cache": cached})
    for entry in written.entries if exr else []:
        dE = entry["delta_e_1976"]
        print(f"{entry['pattern']:<28} {', '.join(entry['roles']):<20} "
              f"ΔE*ab {'-' if dE is None else f'{dE:.2f}':>6}  mean Y "
              f"{entry['mean_Y_cd_m2']:.3g} cd/m^2  {entry['png']}")
    print(f"rig render: {len(written.entries)} images in {written.seconds:.1f} s "
          f"({len(written.entries) / max(written.seconds, 1e-9):.0f}/s); index: "
          f"{written.index_json}", file=sys.stderr)
    return synthesis
