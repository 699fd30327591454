"""The content of ``rig view``'s page of a room of several luminaires (a scene whose
``"channels"`` luminaires name fixtures): the basis and tables of
:mod:`rig.analysis.view_fixtures_data`, the plan of the room, the sensors, and the levels
of a tune run (docs/intelligent-lighting.md, "View")."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig.errors import InputError
from rig.report.view import ViewContent, array_field

VIRTUAL_TEXT = ("VIRTUAL LAB: the characterisation (and any tune run shown) comes from "
                "simulated instruments, not from measurement.")
SHARED = "shared"
"""The name (slider group, query key) of the ``"channels"`` luminaires that name no
fixture and share one pattern."""


def fixture_name(fixture) -> str:
    return SHARED if fixture is None else str(fixture)


# -- the plan ------------------------------------------------------------------------------
def plan_content(scene) -> dict:
    """The room seen from above (x across, z down the page, metres): its outline (the
    scene's bounding box in x and z), each surface's footprint (the x-z box of its
    triangles, with its top height; the surface that is the whole room left out), each
    luminaire's position and each sensor's."""
    corners = [s.triangles.reshape(-1, 3) for s in scene.surfaces if s.triangles.size]
    points = np.concatenate(corners) if corners else np.zeros((1, 3))
    low, high = points.min(axis=0), points.max(axis=0)
    room = [float(low[0]), float(low[2]), float(high[0]), float(high[2])]
    size = max(room[2] - room[0], room[3] - room[1], 1e-9)
    footprints = []
    for surface in scene.surfaces:
        if not surface.triangles.size:
            continue
        p = surface.triangles.reshape(-1, 3)
        box = [float(p[:, 0].min()), float(p[:, 2].min()), float(p[:, 0].max()),
               float(p[:, 2].max())]
        if all(abs(a - b) <= 1e-3 * size for a, b in zip(box, room, strict=True)):
            continue  # the room itself: its outline
        footprints.append({"name": surface.name, "box": box, "top": float(p[:, 1].max())})
    footprints.sort(key=lambda f: f["top"])
    luminaires = []
    for lum in scene.luminaires:
        at = lum.position if hasattr(lum, "position") else np.mean(lum.corners, axis=0)
        luminaires.append({"name": lum.name, "x": float(at[0]), "z": float(at[2]),
                           "fixture": fixture_name(lum.emission.fixture)
                           if lum.emission.is_channels else None})
    sensors = [{"name": s.name, "x": float(s.position[0]), "z": float(s.position[2])}
               for s in scene.sensors]
    lit = [(lum["x"], lum["z"]) for lum in luminaires if lum["fixture"] is not None]
    spacing = size / 3
    if len(lit) > 1:
        xz = np.array(lit)
        gaps = np.hypot(*(xz[:, None, :] - xz[None, :, :]).transpose(2, 0, 1))
        gaps = gaps[gaps > 1e-6]
        if gaps.size:
            spacing = float(gaps.min())
    return {"room": room, "footprints": footprints, "luminaires": luminaires,
            "sensors": sensors, "radius": min(0.45 * spacing, size / 6)}


# -- a tune run's levels ---------------------------------------------------------------------
@dataclass(frozen=True)
class TuneLevels:
    run: int
    step: int
    status: str
    setting: dict
    """{fixture name: levels in its model's channel order}"""
    targets: dict
    """{sensor: {"E", "E_min", "x", "y"}} of a targets tune; empty for another."""
    measured: dict
    """{sensor: mean Y (lx) of its head at the last step}"""
    virtual: bool

    def text(self) -> str:
        return (f"levels of tune run {self.run}'s last step (step {self.step}, run "
                f"{self.status})")


def tune_levels(db, run: int, channels_of: dict) -> TuneLevels:
    """The last step's levels of tune run ``run`` for the page's fixtures
    (``channels_of``: {fixture name: its channel names}), its targets and each head's
    mean reading at that step."""
    from rig.config.rigs import rig_from_toml
    from rig.store.schema import LEVEL_COLUMNS
    from rig.store.settings import decode_setting
    from rig.store.store import Store
    from rig.tune.targets import is_targets_request, targets_request_from_toml

    with Store.existing(db, read_only=True) as store:
        record = store.run(run)
        if record.run_kind != "tune":
            raise InputError(f"--tune {run}: run {run} in {db} is a {record.run_kind} run "
                             f"({record.campaign_name}), not a tune run (rig tune)")
        _, rows = store.rows(f"SELECT step_index, setting, {', '.join(LEVEL_COLUMNS)} FROM "
                             "tune_steps WHERE run_id = ? ORDER BY step_index DESC LIMIT 1",
                             (run,))
        if not rows:
            raise InputError(f"--tune {run}: run {run} in {db} has no step yet")
        step, text, *pattern = rows[0]
        _, readings = store.rows("SELECT head, Y FROM meter_readings WHERE run_id = ? AND "
                                 "step_index = ?", (run, step))
    setting = decode_setting(text)
    if setting is None:  # a one-luminaire tune: its pattern on every fixture
        setting = {name: dict(zip("RGBY", pattern, strict=True)) for name in channels_of}
    unknown = sorted(set(setting) - set(channels_of))
    missing = sorted(set(channels_of) - set(setting))
    if unknown or missing:
        problems = ([f"luminaires not in the scene: {', '.join(unknown)}"] if unknown else []) \
            + ([f"scene fixtures it does not set: {', '.join(missing)}"] if missing else [])
        raise InputError(f"--tune {run}: its setting does not fit the scene: "
                         f"{'; '.join(problems)}")
    levels = {}
    for name, channels in channels_of.items():
        mine = setting[name]
        odd = sorted(set(mine) - set(channels))
        if odd:
            raise InputError(f"--tune {run}: luminaire {name} has channel(s) {', '.join(odd)} "
                             f"the characterisation does not ({', '.join(channels)})")
        levels[name] = [int(mine.get(c, 0)) for c in channels]
    targets = {}
    try:
        goals = targets_request_from_toml(record.campaign_toml, f"run {run} request").goals \
            if is_targets_request(record.campaign_toml) else ()
    except InputError:  # a request this code cannot read back: the levels without targets
        goals = ()
    for goal in goals:
        targets[goal.sensor] = {"E": goal.E_lx, "E_min": goal.floor,
                                **({} if goal.xy is None else
                                   {"x": goal.xy[0], "y": goal.xy[1]})}
    sensor_of = {h.name: h.sensor for _, h in rig_from_toml(record.rig_toml,
                                                            f"run {run} rig").heads()}
    by_sensor: dict = {}
    for head, Y in readings:
        by_sensor.setdefault(sensor_of.get(head, head), []).append(Y)
    measured = {s: float(np.mean(v)) for s, v in by_sensor.items()}
    return TuneLevels(run, int(step), record.status, levels, targets, measured, record.virtual)


# -- the page's content ---------------------------------------------------------------------
def fixture_view_content(scene, scene_path, solved, page, check, sources: list,
                         distance_known: bool, *, quality: str, tune: TuneLevels | None = None
                         ) -> ViewContent:
    """Everything the page shows (see :func:`write_fixture_view`)."""
    import colour

    from rig.analysis.view_data import planckian_uv_table
    from rig.analysis.view_fixtures_data import BAND_DELTA_E00, PAGE_DELTA_E00, SPECTRUM_STEP
    from sim.colour.datasets import white_xy
    from sim.colour.display import SRGB_PRIMARIES_xy, XYZ_to_linear_sRGB, spectral_locus_xy
    from sim.colour.grid import CANONICAL_GRID

    fixtures = page.fixtures
    arrays = {"luminaire": array_field(solved.luminaire_pixels().reshape(-1), np.uint8),
              "pixel": array_field(page.pixel, np.int32),
              "sensor_dark": array_field(page.sensor_dark, np.float64),
              "planck": array_field(planckian_uv_table(), np.float64),
              "locus": array_field(spectral_locus_xy()[::5], np.float32)}
    fixed_white = np.zeros(3)
    for k, comp in enumerate(solved.components):
        if not isinstance(comp.spectrum, str):
            fixed_white += page.light_XYZ(solved.weights(comp.spectrum
                                                         * solved.component_factor(k)))
    if page.constant is not None:
        scale = float(np.abs(page.constant).max()) or 1.0
        arrays["constant"] = array_field(page.constant.reshape(-1) / scale, np.float16)
    else:
        scale = 0.0
    groups = []
    for i, f in enumerate(fixtures):
        model = page.models[page.model_of[i]]
        arrays[f"rows{i}"] = array_field(page.rows[i], np.float16)
        pixels, values = page.emission[i]
        if pixels.size:
            arrays[f"emission_pixels{i}"] = array_field(pixels, np.int32)
            arrays[f"emission_values{i}"] = array_field(values, np.float32)
        for c, channel in enumerate(page.levels[page.model_of[i]]):
            arrays[f"sensors{i}_{c}"] = array_field(page.sensors(i, channel.weights),
                                                    np.float64)
        groups.append({"name": fixture_name(f), "model": page.model_of[i],
                       "channels": list(model.channels),
                       "highest": [int(v) for v in model.highest_level],
                       "scales": [float(s) for s in page.scales[i]],
                       "emission": bool(pixels.size), "factor": float(page.factor_sum[i]),
                       "source": sources[i]})
    models = []
    for j, (model, levels) in enumerate(zip(page.models, page.levels, strict=True)):
        dark = page.dark_weights[j]
        arrays[f"model{j}_dark_colours"] = array_field(page.colours(dark), np.float32)
        arrays[f"model{j}_dark_light"] = array_field(
            np.concatenate([page.light_XYZ(dark), page.dark_spectrum[j]]), np.float64)
        kinds, full_Y = [], 0.0
        for c, channel in enumerate(levels):
            arrays[f"model{j}_c{c}_colours"] = array_field(page.colours(channel.weights),
                                                           np.float32)
            light = np.concatenate([page.light_XYZ(channel.weights), channel.spectrum], axis=1)
            arrays[f"model{j}_c{c}_light"] = array_field(light, np.float64)
            if channel.knots is not None:
                arrays[f"model{j}_c{c}_knots"] = array_field(channel.knots, np.int32)
                kinds.append("knots")
            else:
                arrays[f"model{j}_c{c}_table"] = array_field(channel.table, np.float32)
                kinds.append("table")
            top = int(model.highest_level[c])
            full_Y += float(channel.coefficients([top])[0] @ light[:, 1])
        models.append({"kinds": kinds, "terms": [int(ch.weights.shape[0]) for ch in levels],
                       "full_Y": full_Y, "knots": [None if ch.knots is None else
                                                   int(ch.knots.size) for ch in levels]})
    bradford = np.asarray(colour.adaptation.CAT_BRADFORD)
    wavelengths = CANONICAL_GRID.wavelengths_nm[::SPECTRUM_STEP]
    chosen = page.candidates[-1][1]
    basis_note = (
        f"The room is formed in the page from {len(fixtures)} x {1 + page.k} basis images "
        f"(float16): per luminaire its direct light and its interreflected light on "
        f"{page.k} band profiles shared by the luminaires (a weighted SVD of their "
        f"{solved.components[0].fragment_coef.shape[1] - 1} bands' coefficients), "
        f"{page.k} the fewest whose image of each luminaire alone, each channel alone "
        f"and every luminaire at 1 % is within ΔE00 {BAND_DELTA_E00:g} of the exact one "
        f"(worst {chosen:.3f}); each luminaire's colours per material at every level "
        f"from tables at its characterised levels, joined linearly as the channel model "
        f"joins them (exact). Stated bound: ΔE00 ≤ {PAGE_DELTA_E00:g} per pixel against "
        f"the exact 1 nm synthesis; measured on {check['settings']} settings: largest "
        f"{check['max']:.3f}, mean {check['mean']:.4f} (CIELAB relative to D65 at the "
        f"automatic exposure, pixels that see no luminaire). Sensors: the sum of "
        f"per-luminaire tables, within {check['sensor_relative']:.1e} (relative) of the "
        f"synthesis.")
    labels = list(dict.fromkeys(sources))
    spectra = labels[0] if len(labels) == 1 else \
        f"{labels[0].rsplit(', luminaire', 1)[0]}, each luminaire its own"
    source = (f"Scene {scene.name} ({scene_path}); spectra: {spectra}; transport "
              f"{solved.method}, {solved.band_count} bands, quality {quality}, key "
              f"{solved.key[:16]}.")
    unit = ("W/(sr nm), the luminaires' axis spectral intensities summed" if distance_known
            else "the luminaires' characterised spectra summed (as measured)")
    virtual = any(s.startswith("VIRTUAL") for s in sources) or bool(tune and tune.virtual)
    meta = {
        "page": "fixtures", "scene": scene.name, "width": solved.width,
        "height": solved.height, "k": page.k, "materials": int(page.bounds.size - 1),
        "bounds": [int(b) for b in page.bounds], "fixtures": groups, "models": models,
        "constant_scale": scale, "fixed_white": fixed_white.tolist(),
        "sensors": list(solved.sensor_names), "plan": plan_content(scene),
        "virtual": virtual, "virtual_text": VIRTUAL_TEXT,
        "srgb_matrix": XYZ_to_linear_sRGB(np.eye(3)).T.reshape(-1).tolist(),
        "bradford": bradford.reshape(-1).tolist(),
        "bradford_inverse": np.linalg.inv(bradford).reshape(-1).tolist(),
        "d65_XYZ": colour.xy_to_XYZ(white_xy("D65")).tolist(),
        "srgb_xy": SRGB_PRIMARIES_xy.tolist(), "spectrum_wavelengths": wavelengths.tolist(),
        "spectrum_unit": unit, "basis_note": basis_note, "source_note": source,
        "quality": quality, "basis_check": check, "profiles_tried": page.candidates,
        "tune": None if tune is None else {
            "run": tune.run, "step": tune.step, "status": tune.status, "text": tune.text(),
            "setting": tune.setting, "targets": tune.targets, "measured": tune.measured},
    }
    title = f"rig view: {scene.name}, {len(fixtures)} luminaires at any levels"
    return ViewContent(title, meta, arrays, {}, None)


# -- rig view of a scene of fixtures ----------------------------------------------------------
def fixture_models(scene, scene_path, db, char_run: int) -> tuple[dict, list, bool]:
    """({fixture: ChannelModel}, each fixture's source label, distance known) from
    characterisation run ``char_run``: each luminaire its own on a rig of several, else
    the one model for every fixture."""
    from rig.analysis.rendering import luminaire_channels_from_store, scene_fixture_models

    found = luminaire_channels_from_store(db, char_run)
    fixtures = scene.fixtures()
    default = found.get(None)
    if default is None:
        missing = [f for f in fixtures if f not in found]
        if missing:
            raise InputError(f"--characterization {char_run}: no characterisation of "
                             f"{', '.join(fixture_name(f) for f in missing)} (scene "
                             f"{scene_path}); run {char_run} characterised "
                             f"{', '.join(sorted(str(n) for n in found))}")
    by_fixture = {f: found[f] for f in fixtures if f in found}
    models = scene_fixture_models(scene, by_fixture, default, str(scene_path))
    chosen = [by_fixture.get(f, default) for f in fixtures]
    return models, [c.label for c in chosen], all(c.distance_m is not None for c in chosen)


def write_fixture_view(scene, scene_path, db, char_run: int, out, *, tune_run=None,
                       quality: str = "normal", method: str = "radiosity", cache=None,
                       use_cache: bool = True):
    """``rig view`` of ``scene`` (already loaded, with fixtures): the transport solved (or
    loaded), the page's basis chosen and checked, the page written."""
    from rig.analysis.rendering import Progress, solved_transport
    from rig.analysis.view_fixtures_data import (
        check_settings,
        fixture_page,
        page_check,
        selection_settings,
    )
    from rig.io.output import write_output
    from rig.report.view_build import WrittenView
    from rig.report.view_fixtures import fixture_view_html
    from sim.render import transport_settings
    from sim.synthesis.channels import FixtureSynthesis

    models, sources, distance_known = fixture_models(scene, scene_path, db, char_run)
    channels_of = {fixture_name(f): list(m.channels) for f, m in models.items()}
    tune = None if tune_run is None else tune_levels(db, tune_run, channels_of)
    if tune is not None:
        for f, m in models.items():
            try:
                m.check_levels(np.array(tune.setting[fixture_name(f)]))
            except ValueError as error:
                raise InputError(f"--tune {tune_run}: luminaire {fixture_name(f)}: {error}") \
                    from None
    progress = Progress("rig view")
    settings = transport_settings(quality, method=method, image=True)
    solved, cached = solved_transport(scene, settings, cache, use_cache, progress)
    synthesis = FixtureSynthesis(solved, models)
    page = fixture_page(synthesis, selection_settings(synthesis))
    check = page_check(synthesis, page, check_settings(synthesis))
    content = fixture_view_content(scene, scene_path, solved, page, check, sources,
                                   distance_known, quality=quality, tune=tune)
    html = fixture_view_html(content)
    write_output(out, html)
    return WrittenView(out, len(html.encode("utf-8")), content.meta, cached)
