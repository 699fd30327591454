"""The content of ``rig view``'s page (:class:`rig.report.view.ViewContent`) from a scene's
solved transport, a characterisation, and optionally a grid run and photographs."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rig.errors import InputError
from rig.report.view import SPECTRUM_STEP_NM, ViewContent, array_field

VIRTUAL_TEXT = ("VIRTUAL LAB: the characterisation (and any grid run or photograph shown) "
                "comes from simulated instruments, not from measurement.")


def _white(synthesis, levels) -> np.ndarray:
    """(N, 3) the white ``rig render --white pattern`` adapts from: the XYZ of the sum of
    every component's spectrum, for patterns (N, C)."""
    from sim.colour.datasets import cmfs_on

    cmfs = cmfs_on()
    return np.array([sum(np.asarray(S) for S in synthesis.spectra(row)) @ cmfs
                     for row in levels])


def grid_content(db, grid_run: int, char_run: int, compared=None) -> tuple[dict, dict]:
    """The grid run's distinct patterns with the meter's mean reading (lx, x, y), ΔE*ab of
    its simulation from ``char_run`` and the tolerance class: (grid, arrays).
    ``compared``: the run's comparison, when the caller has computed it (as
    :func:`~rig.analysis.pattern_images.pattern_table` takes it)."""
    from rig.analysis.pattern_images import pattern_table
    from rig.report.data import simulated_from
    from rig.store.readers import meter_frame
    from rig.store.schema import LEVEL_COLUMNS
    from rig.store.store import Store
    from sim.colour.tolerance import CLASS_NAMES, classify

    with Store.existing(db, read_only=True) as store:
        record = store.run(grid_run)
        found = simulated_from(store, grid_run)
        if char_run not in found:
            simulated = (f"was simulated from run {', '.join(map(str, found))}" if found
                         else "has no simulation yet")
            raise InputError(f"--run {grid_run}: run {grid_run} {simulated}, not from "
                             f"--characterization {char_run}; give the characterisation it "
                             f"was simulated from, or rig simulate --run {grid_run} "
                             f"--characterization {char_run} first")
        table = pattern_table(store, grid_run, char_run, compared=compared)
        readings = meter_frame(store, grid_run)
    readings = readings[readings["kind"] == "pattern"]
    mean = readings.groupby(list(LEVEL_COLUMNS))[["Ev_lx", "cie_x", "cie_y"]].mean()
    rows = mean.loc[[tuple(int(v) for v in lv) for lv in table.levels]]
    dE = table.delta_e_1976
    classes = np.where(np.isfinite(dE), classify(np.where(np.isfinite(dE), dE, 0.0)), -1)
    grid = {"run": grid_run, "campaign": record.campaign_name, "virtual": record.virtual,
            "classes": list(CLASS_NAMES), "patterns": int(len(table.levels))}
    arrays = {"grid_levels": array_field(table.levels, np.int16),
              "grid_Y": array_field(rows["Ev_lx"].to_numpy(), np.float32),
              "grid_x": array_field(rows["cie_x"].to_numpy(), np.float32),
              "grid_y": array_field(rows["cie_y"].to_numpy(), np.float32),
              "grid_delta_e": array_field(dE, np.float32),
              "grid_class": array_field(classes, np.int16)}
    return grid, arrays


def photo_content(folder, channels, highest) -> dict:
    """Display PNGs of the photographs in ``folder`` named by pattern (as ``rig photograph
    --index`` writes them): pattern text -> {"png", "virtual", "file"}. A camera-RGB
    photograph goes to XYZ through its camera's chart fit under D65, then to sRGB at its
    own 99th-percentile luminance."""
    from rig.analysis.pattern_images import pattern_text
    from rig.io.images import XYZ_to_display, default_exposure, png_bytes
    from rig.io.photos import read_photo
    from rig.report.comparisons import PHOTO_SUFFIXES, ImageSources
    from sim.camera.image_comparison import photo_to_XYZ
    from sim.camera.sensor import CHARTS, camera_observer, fit_camera_to_XYZ, short_name

    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"--photos {folder}: not a folder")
    found = {}
    fits = {}
    for path in sorted(folder.iterdir()):
        if path.suffix.lower() not in PHOTO_SUFFIXES:
            continue
        parts = path.stem.split("_")
        if len(parts) != len(channels) or not all(
                p[:1] == c and p[1:].isdigit() for p, c in zip(parts, channels, strict=True)):
            continue  # not named by a pattern (R0600_G1000_B1000_Y1000)
        levels = [int(p[1:]) for p in parts]
        if any(v > top for v, top in zip(levels, highest, strict=True)):
            continue
        photo = read_photo(path, "--photos")
        fit = None
        if photo.space == "camera":
            camera = short_name(photo.camera or ImageSources.camera)
            if camera not in fits:
                fits[camera] = fit_camera_to_XYZ(camera_observer(camera), "D65", CHARTS[0])
            fit = fits[camera]
        XYZ = photo_to_XYZ(photo.values, photo.space, fit)
        srgb = XYZ_to_display(XYZ, default_exposure(XYZ))
        found[pattern_text(levels, channels)] = {
            "png": png_bytes(np.round(srgb * 255).astype(np.uint8), {}),
            "virtual": bool(photo.virtual), "file": path.name}
    if not found:
        raise InputError(f"--photos {folder}: no photograph named by a pattern "
                         "(R0600_G1000_B1000_Y1000.tif, as rig photograph --index writes)")
    return found


def view_content(scene, scene_path, solved, channels, model, *, quality: str, grid=None,
                 photos=None) -> ViewContent:
    """Everything the page shows; ``channels`` as :func:`channels_from_store` gives them
    (the characterisation as measured), ``model`` the scene's (:func:`scene_channel_model`),
    ``grid`` (grid, arrays) of :func:`grid_content`, ``photos`` of :func:`photo_content`."""
    import colour

    from rig.analysis.view_data import (
        PAGE_DELTA_E00,
        CandidateSynthesis,
        basis_check,
        check_patterns,
        level_tables,
        page_basis,
        planckian_uv_table,
    )
    from sim.colour.datasets import white_xy
    from sim.colour.display import SRGB_PRIMARIES_xy, XYZ_to_linear_sRGB, spectral_locus_xy

    synthesis = CandidateSynthesis(solved, model)
    basis = page_basis(synthesis)
    check = basis_check(synthesis, basis, check_patterns(model))
    sensor_dark, sensor_table = level_tables(model, synthesis.sensor_XYZ)
    white_dark, white_table = level_tables(model, lambda levels: _white(synthesis, levels))
    measured = channels.model
    pattern_dark, pattern_table = level_tables(measured, measured.pattern_XYZ)
    step = SPECTRUM_STEP_NM
    spectrum_dark, spectrum_table = level_tables(
        measured, lambda levels: measured.pattern_spectra(levels)[:, ::step])
    wavelengths = measured.grid.wavelengths_nm[::step]
    bradford = np.asarray(colour.adaptation.CAT_BRADFORD)
    arrays = {"images": array_field(basis.images, np.float16),
              "luminaire": array_field(solved.luminaire_pixels().reshape(-1), np.uint8),
              "sensor_dark": array_field(sensor_dark, np.float64),
              "sensor_table": array_field(sensor_table, np.float64),
              "white_dark": array_field(white_dark, np.float64),
              "white_table": array_field(white_table, np.float64),
              "pattern_dark": array_field(pattern_dark, np.float64),
              "pattern_table": array_field(pattern_table, np.float64),
              "spectrum_dark": array_field(spectrum_dark, np.float32),
              "spectrum_table": array_field(spectrum_table, np.float32),
              "planck": array_field(planckian_uv_table(), np.float64),
              "locus": array_field(spectral_locus_xy()[::5], np.float32)}
    for c, table in enumerate(basis.coefficients):
        arrays[f"coef{c}"] = array_field(table, np.float32)
    ranks = ", ".join(f"{c} {r} of {f}" for c, r, f in zip(model.channels, basis.ranks,
                                                             basis.full_ranks, strict=True))
    basis_note = (
        f"The room is formed in the page from {1 + sum(basis.ranks)} basis images "
        f"(float16): a constant one and, per channel, the leading images of its "
        f"per-level colour weights' SVD ({ranks} candidates within 1e-4), each channel's "
        f"rank the smallest whose image of the channel alone is within ΔE00 0.1 of the "
        f"candidates' at levels 1 to {int(max(model.highest_level))} (worst "
        f"{max(basis.channel_worst):.3f}). Stated bound: ΔE00 ≤ {PAGE_DELTA_E00:g} per "
        f"pixel against the exact 1 nm synthesis; measured on {check['patterns']} "
        f"patterns: largest {check['max']:.3f}, mean {check['mean']:.4f} (CIELAB relative "
        f"to D65 at the automatic exposure, pixels that see no luminaire).")
    source = (f"Scene {scene.name} ({scene_path}); spectra: {channels.label}; transport "
              f"{solved.method}, {solved.band_count} bands, quality {quality}, key "
              f"{solved.key[:16]}.")
    meta = {
        "scene": scene.name, "width": solved.width, "height": solved.height,
        "channels": list(model.channels), "highest_level": [int(v) for v in
                                                            model.highest_level],
        "max_level": int(model.max_level), "ranks": basis.ranks, "scale0": basis.scale0,
        "sensors": list(solved.sensor_names), "virtual": bool(channels.virtual or (
            grid is not None and grid[0]["virtual"])), "virtual_text": VIRTUAL_TEXT,
        "srgb_matrix": XYZ_to_linear_sRGB(np.eye(3)).T.reshape(-1).tolist(),
        "bradford": bradford.reshape(-1).tolist(),
        "bradford_inverse": np.linalg.inv(bradford).reshape(-1).tolist(),
        "d65_XYZ": colour.xy_to_XYZ(white_xy("D65")).tolist(),
        "srgb_xy": SRGB_PRIMARIES_xy.tolist(),
        "spectrum_wavelengths": wavelengths.tolist(),
        "spectrum_unit": "W/(m² nm)" if channels.distance_m is None else
        f"W/(m² nm) at {channels.distance_m:g} m",
        "spectrum_note": f"the characterisation as measured, every {step} nm",
        "basis_note": basis_note, "source_note": source, "quality": quality,
        "basis_check": check, "photos": photos is not None,
        "basis_ranks": {c: r for c, r in zip(model.channels, basis.ranks, strict=True)},
    }
    title = f"rig view: {scene.name} under any pattern"
    content = ViewContent(title, meta, arrays, photos or {}, None)
    if grid is not None:
        content.grid = grid[0]
        content.arrays.update(grid[1])
    return content


@dataclass(frozen=True)
class WrittenView:
    path: Path
    size_bytes: int
    meta: dict
    cached: bool
    """The transport came from the cache."""


def write_view(scene_path, db, char_run: int, out, *, grid_run: int | None = None,
               photos=None, tune_run: int | None = None, quality: str = "normal",
               method: str = "radiosity", cache=None, use_cache: bool = True) -> WrittenView:
    """``rig view``: check the inputs, solve (or load) the transport, write the page: of a
    scene whose ``"channels"`` luminaires name fixtures, the page of several luminaires
    (:func:`rig.report.view_fixtures_build.write_fixture_view`); else the one-pattern
    page, with ``tune_run``'s last pattern loaded."""
    from rig.analysis.rendering import (
        Progress,
        channels_from_store,
        scene_channel_model,
        solved_transport,
    )
    from rig.config.scenes import load_scene
    from rig.io.output import check_output_path, write_output
    from rig.report.view import view_html
    from sim.render import transport_settings

    out = check_output_path(out)
    scene = load_scene(scene_path)
    if not scene.uses_channels:
        raise InputError(f"{scene_path}: no luminaire with spectrum = \"channels\", so the "
                         "sliders would change nothing; rig view needs a scene lit by the "
                         "characterised luminaire")
    if scene.camera is None:
        raise InputError(f"{scene_path}: no [camera]; the page shows the room's image")
    if any(f is not None for f in scene.fixtures()):
        from rig.report.view_fixtures_build import write_fixture_view

        for option, value in (("--run", grid_run), ("--photos", photos)):
            if value is not None:
                raise InputError(f"{option}: {scene_path} has luminaires of their own levels "
                                 "(fixtures); the grid's patterns and photographs are of one "
                                 "pattern on every luminaire (a scene without fixture keys)")
        return write_fixture_view(scene, scene_path, db, char_run, out, tune_run=tune_run,
                                  quality=quality, method=method, cache=cache,
                                  use_cache=use_cache)
    channels = channels_from_store(db, char_run)
    model = scene_channel_model(scene, channels, scene_path)
    grid = None if grid_run is None else grid_content(db, grid_run, char_run)
    tune = None
    if tune_run is not None:
        from rig.report.view_fixtures_build import SHARED, tune_levels

        tune = tune_levels(db, tune_run, {SHARED: list(model.channels)})
        try:
            model.check_levels(np.array(tune.setting[SHARED]))
        except ValueError as error:
            raise InputError(f"--tune {tune_run}: {error}") from None
    photographs = None if photos is None else photo_content(photos, model.channels,
                                                            model.highest_level)
    settings = transport_settings(quality, method=method, image=True)
    solved, cached = solved_transport(scene, settings, cache, use_cache, Progress("rig view"))
    content = view_content(scene, scene_path, solved, channels, model, quality=quality,
                           grid=grid, photos=photographs)
    if tune is not None:
        content.meta["initial"] = [int(v) for v in tune.setting[SHARED]]
        content.meta["initial_note"] = tune.text()
    page = view_html(content)
    write_output(out, page)
    return WrittenView(out, len(page.encode("utf-8")), content.meta, cached)
