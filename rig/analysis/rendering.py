"""Rendering a scene for patterns: channels from a store or a CSV, the transport cache.

- :func:`channels_from_csv` and :func:`channels_from_store` give a
  :class:`sim.instruments.channel_model.ChannelModel` and the label of where it came
  from (a virtual-lab characterisation is labelled VIRTUAL wherever it shows);
- a characterisation measures spectral irradiance on the luminaire's axis at a
  distance d (:func:`characterisation_distance`: the campaign's
  ``spectrometer_distance_m``, else the virtual lab's ``instruments.distance_m``);
  :func:`scene_channel_model` turns it into the axis spectral intensity
  ``I(lambda) = E(lambda) d^2`` in W/(sr nm), which a scene's absolute ``"channels"``
  luminaire spreads by its photometric file's shape, with no free factor;
- :func:`scene_fixture_models` gives each fixture of a scene (``fixture = "L3"`` on its
  ``"channels"`` luminaires) its model, and :func:`parse_setting` each its levels
  (``--levels L3=100,200,300,400``);
- :func:`table_notes` says, for each scene table coarser than 10 nm (or clipped), how far
  the other interpolation rules would move its colour under the scene's light;
- :func:`solved_transport` solves a scene's transport once and keeps it in
  the cache folder (:func:`cache_folder`), keyed by the transport's hash, so a
  second render of the same scene with another pattern traces no ray. The hash
  covers every source that reaches a transport (:func:`sim.render.cache_key.code_digest`),
  and each file holds its key, compared on load: an entry written by other code,
  or copied under another name, is solved again, never served.
"""

from __future__ import annotations

import os
import re
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rig.errors import InputError
from sim.colour.grid import resample_spectra
from sim.instruments.channel_model import CHANNELS, ChannelModel
from sim.render import SolvedTransport, solve_transport
from sim.render.cache_key import transport_key
from sim.render.light_transport import TransportSettings

LEVEL_COLUMN = re.compile(r"^([A-Za-z]+)@(\d+)$")


@dataclass(frozen=True)
class Channels:
    model: ChannelModel
    """The characterised spectra as measured: spectral irradiance, W/(m^2 nm), at
    :attr:`distance_m` on the axis."""
    source: str
    """Where the spectra came from, as outputs state it (VIRTUAL for the virtual lab)."""
    virtual: bool
    distance_m: float | None = None
    """On-axis distance of the spectroradiometer (m), None when nothing states it."""
    distance_source: str = ""
    """Which key stated :attr:`distance_m`."""

    @property
    def label(self) -> str:
        """:attr:`source` with the distance, as outputs state it."""
        if self.distance_m is None:
            return f"{self.source}; no spectroradiometer distance recorded"
        return f"{self.source}; spectroradiometer at {self.distance_m:g} m on the axis " \
               f"({self.distance_source})"


def parse_pattern(text: str) -> np.ndarray:
    """``R=600,G=1000,B=1000,Y=1000`` as (4,) levels in R, G, B, Y order (missing: 0)."""
    levels = dict.fromkeys(CHANNELS, 0)
    for part in filter(None, (p.strip() for p in text.split(","))):
        name, _, value = part.partition("=")
        name = name.strip().upper()
        if name not in levels or not value.strip().isdigit():
            raise InputError(f"--pattern {text!r}: expected CHANNEL=LEVEL pairs such as "
                             f"R=600,G=1000,B=1000,Y=1000 (channels {', '.join(CHANNELS)}, "
                             "whole levels)")
        levels[name] = int(value)
    return np.array([levels[c] for c in CHANNELS])


def parse_setting(texts, models: Mapping, pattern=None, scene_path="SCENE") -> dict:
    """``{fixture: (C,) levels}`` for every fixture of ``models`` (see
    :func:`scene_fixture_models`) from ``--levels FIXTURE=L,L,..`` texts, each fixture's levels
    in its model's channel order; a fixture no text names takes ``pattern`` (if given) or is
    dark (every channel at 0)."""
    from sim.errors import SimError

    setting = {}
    for text in texts:
        name, equals, values = text.partition("=")
        name = name.strip()
        if not equals or not name:
            raise InputError(f"--levels {text!r}: expected FIXTURE=L,L,.. such as "
                             "L3=100,200,300,400 (the fixture's levels in its channels' order)")
        if name not in models:
            raise InputError(f"--levels {text!r}: fixture {name!r} is not in {scene_path}; "
                             f"its fixtures: {fixtures_text(models)}")
        if name in setting:
            raise InputError(f"--levels {text!r}: fixture {name!r} is given twice")
        model = models[name]
        parts = [p.strip() for p in values.split(",")]
        if len(parts) != len(model.channels) or not all(p.isdigit() for p in parts):
            raise InputError(f"--levels {text!r}: expected {len(model.channels)} whole levels "
                             f"for fixture {name!r}, in its channels' order "
                             f"{', '.join(model.channels)}")
        try:
            setting[name] = model.check_levels(np.array([int(p) for p in parts]))[0]
        except SimError as error:
            raise InputError(f"--levels {text!r}: {error}") from None
    out = {}
    for fixture, model in models.items():
        if fixture in setting:
            out[fixture] = setting[fixture]
        elif pattern is not None:
            try:
                out[fixture] = model.check_levels(pattern)[0]
            except SimError as error:
                raise InputError(f"--pattern for fixture {fixtures_text([fixture])}: "
                                 f"{error}") from None
        else:
            out[fixture] = np.zeros(len(model.channels), np.int64)
    return out


def channels_from_csv(path, distance_m: float | None = None) -> Channels:
    """A CSV of the four channels: ``wavelength_nm`` then ``CHANNEL@LEVEL`` columns (and an
    optional ``dark``), or one column per channel (``R, G, B, Y``) taken as level 1000;
    ``distance_m`` where its spectra were measured on the axis, if known."""
    from rig.io.tables import read_spectra_csv

    names, wl, values = read_spectra_csv(path)
    spectra = resample_spectra(wl, values, names=names).values
    dark = None
    measurements: dict[str, tuple[list, list]] = {c: ([], []) for c in CHANNELS}
    for name, spectrum in zip(names, spectra, strict=True):
        match = LEVEL_COLUMN.match(name)
        if name == "dark":
            dark = spectrum
        elif match and match.group(1) in CHANNELS:
            measurements[match.group(1)][0].append(int(match.group(2)))
            measurements[match.group(1)][1].append(spectrum)
        elif name in CHANNELS:
            measurements[name][0].append(1000)
            measurements[name][1].append(spectrum)
        else:
            raise InputError(f"{path}: column {name!r}: expected R, G, B, Y, CHANNEL@LEVEL "
                             "(such as R@1000) or dark")
    missing = [c for c in CHANNELS if not measurements[c][0]]
    if missing:
        raise InputError(f"{path}: no column for channel {', '.join(missing)}; expected one of "
                         "R, G, B, Y or CHANNEL@LEVEL for each")
    model = ChannelModel.from_measurements(
        {c: (np.array(lv), np.array(sp)) for c, (lv, sp) in measurements.items()}, dark)
    return Channels(model, f"channels CSV {path}", False, distance_m,
                    "--distance-m" if distance_m is not None else "")


def characterisation_distance(record) -> tuple[float | None, str]:
    """(distance_m, which key said it) of a characterisation run's spectroradiometer: its
    rig's ``spectrometer_distance_m`` (the geometry is the rig's), else its campaign's,
    else for a virtual run the lab's ``instruments.distance_m``; (None, "") for a run that
    records none (a store or a lab file of before issue 11). A run cannot have started
    with rig and campaign disagreeing (``check_campaign_rig``)."""
    from rig.config.campaigns import campaign_from_toml
    from rig.config.rigs import rig_from_toml

    try:
        rig = rig_from_toml(record.rig_toml, f"run {record.run_id} rig")
    except InputError:  # a rig text an older version kept: its distance is not there
        rig = None
    if rig is not None and rig.spectrometer_distance_m is not None:
        return rig.spectrometer_distance_m, f"rig {rig.name}, key spectrometer_distance_m"
    campaign = campaign_from_toml(record.campaign_toml, f"run {record.run_id} campaign")
    if campaign.spectrometer_distance_m is not None:
        return campaign.spectrometer_distance_m, \
            f"campaign {campaign.name}, key spectrometer_distance_m"
    if record.virtual and record.lab_toml:
        from rig.config.virtual_lab import virtual_lab_from_toml

        lab = virtual_lab_from_toml(record.lab_toml, f"run {record.run_id} virtual lab")
        if lab.distance_m is not None:
            return lab.distance_m, "the virtual lab's instruments.distance_m"
    return None, ""


def channels_from_store(db, run_id: int) -> Channels:
    from rig.analysis.simulation import channel_model_from_run
    from rig.store.store import Store

    with Store.existing(db, read_only=True) as store:
        record = store.run(run_id)
        model = channel_model_from_run(store, run_id)
    label = f"characterisation run {run_id} in {db}, {record.measured_by}"
    if record.virtual:
        label = "VIRTUAL " + label
    distance_m, how = characterisation_distance(record)
    return Channels(model, label, record.virtual, distance_m, how)


def luminaire_channels_from_store(db, run_id: int) -> dict[str, Channels]:
    """Each luminaire's characterised channels from run ``run_id``: on a rig of several, each
    its own; a one-luminaire characterisation is every luminaire's (as ``None``: the one
    model each fixture takes)."""
    from rig.analysis.simulation import luminaire_channel_models
    from rig.store.store import Store

    with Store.existing(db, read_only=True) as store:
        record = store.run(run_id)
        models = luminaire_channel_models(store, run_id)
    if models is None:
        return {None: channels_from_store(db, run_id)}
    label = f"characterisation run {run_id} in {db}, {record.measured_by}"
    if record.virtual:
        label = "VIRTUAL " + label
    distance_m, how = characterisation_distance(record)
    return {name: Channels(model, f"{label}, luminaire {name}", record.virtual, distance_m, how)
            for name, model in models.items()}


ALL_FIXTURES = object()
"""``fixture`` of :func:`absolute_channel_luminaires` and :func:`scene_channel_model`: every
``"channels"`` luminaire, whatever fixture it names."""


def absolute_channel_luminaires(scene, fixture=ALL_FIXTURES) -> list[str]:
    """Names of the scene's ``"channels"`` luminaires without a scale key (absolute), of
    ``fixture`` only when one is given (None: those naming no fixture)."""
    return [lum.name for lum in scene.luminaires
            if lum.emission.is_channels and lum.emission.scale is None
            and (fixture is ALL_FIXTURES or lum.emission.fixture == fixture)]


def scene_channel_model(scene, channels: Channels, scene_path="SCENE",
                        fixture=ALL_FIXTURES) -> ChannelModel:
    """The channel model a render of ``scene`` takes: the characterised spectral irradiance
    at ``d`` times ``d^2``, the luminaire's spectral intensity on its axis in W/(sr nm)
    (:func:`sim.photometry.axis_irradiance_to_intensity`). A scene whose ``"channels"``
    luminaires (of ``fixture``, when one is given) all have a scale key needs no distance
    (the scale cancels it); one with an absolute luminaire needs it, and is refused
    without."""
    _check_distance(scene, channels, scene_path, fixture)
    return _intensity_model(channels)


def _check_distance(scene, channels: Channels, scene_path, fixture=ALL_FIXTURES) -> None:
    if channels.distance_m is not None:
        return
    absolute = absolute_channel_luminaires(scene, fixture)
    if absolute:
        raise InputError(
            f"{scene_path}: luminaire {absolute[0]!r} has spectrum = \"channels\" and no "
            "scale key, so its brightness comes from the characterisation, but "
            f"{channels.source} records no spectroradiometer distance; state it "
            "(campaign key spectrometer_distance_m, or --distance-m for a CSV) or give "
            "the luminaire one of luminance_cd_m2, intensity_cd, flux_lm")


def _intensity_model(channels: Channels) -> ChannelModel:
    from sim.photometry import axis_irradiance_to_intensity

    model = channels.model
    if channels.distance_m is None:
        return model
    table = axis_irradiance_to_intensity(model.table, channels.distance_m)
    return ChannelModel(table, model.channels, model.grid)


def fixtures_text(fixtures) -> str:
    """A scene's fixtures as a message lists them (None: the luminaires naming none)."""
    return ", ".join("(no fixture)" if f is None else str(f) for f in fixtures) or "none"


def scene_fixture_models(scene, channels_by_fixture: Mapping[str, Channels],
                         default: Channels | None = None, scene_path="SCENE"
                         ) -> dict[str | None, ChannelModel]:
    """``{fixture: ChannelModel}`` for every fixture of ``scene`` (its
    :meth:`~sim.render.scene.Scene.fixtures`, None for the ``"channels"`` luminaires that
    name none), as :func:`scene_channel_model` makes each: ``channels_by_fixture[fixture]``,
    else ``default``. Fixtures of one :class:`Channels` share one model object (so a
    :class:`~sim.synthesis.channels.FixtureSynthesis` takes its SVD once). A fixture the
    scene does not have, or one with neither, is refused with one line."""
    fixtures = scene.fixtures()
    unknown = [f for f in channels_by_fixture if f not in fixtures]
    if unknown:
        raise InputError(f"{scene_path}: fixture {unknown[0]!r} is not in the scene; its "
                         f"fixtures: {fixtures_text(fixtures)}")
    models, made = {}, {}
    for fixture in fixtures:
        channels = channels_by_fixture.get(fixture, default)
        if channels is None:
            raise InputError(f"{scene_path}: fixture {fixtures_text([fixture])}: no "
                             "characterisation for it; give its channels (or a default for "
                             "every fixture)")
        _check_distance(scene, channels, scene_path, fixture)
        if id(channels) not in made:
            made[id(channels)] = (channels, _intensity_model(channels))
        models[fixture] = made[id(channels)][1]
    return models


def scene_light(scene, model: ChannelModel | None = None, pattern=None,
                fixture_spectra: Mapping | None = None) -> np.ndarray | None:
    """The (W,) light of the scene for colour notes: each luminaire's spectrum (a
    ``"channels"`` one at ``pattern``, or its fixture's spectrum in ``fixture_spectra``)
    scaled to the same luminous value, summed; None when a ``"channels"`` luminaire has no
    pattern to take."""
    from sim.colour.datasets import cmfs_on

    ybar = cmfs_on()[:, 1]
    light = np.zeros(ybar.size)
    for lum in scene.luminaires:
        if lum.emission.is_channels and fixture_spectra is not None:
            S = np.asarray(fixture_spectra[lum.emission.fixture])
        elif lum.emission.is_channels:
            if model is None or pattern is None:
                return None
            S = model.pattern_spectra(pattern)[0]
        else:
            S = np.asarray(lum.emission.spectrum)
        if S @ ybar > 0:
            light += S / (S @ ybar)
    return light if light @ ybar > 0 else None


def table_notes(scene, light: np.ndarray | None, pattern_text: str = "") -> list[str]:
    """One line per material (and luminaire) whose tabulated spectrum has a step over 10 nm
    (:data:`sim.colour.tables.COARSE_STEP_NM`): the ΔE00 by which each other
    interpolation rule would move its colour (a material's under ``light``, see
    :func:`scene_light`; a luminaire's own), and any overshoot its own rule clipped. A finer
    table gets a line only when its rule clipped."""
    from sim.colour.tables import (
        TABLE_INTERPOLATIONS,
        emission_shift_delta_E00,
        reflectance_shift_delta_E00,
        rule_problem,
    )

    lines = []
    under = f" under the scene's light{f' at {pattern_text}' if pattern_text else ''}"
    items = [("material", m.name, m.table, True) for m in scene.materials] + \
        [("luminaire", lum.name, lum.emission.table, False) for lum in scene.luminaires]
    for what, name, table, reflectance in items:
        if table is None:
            continue
        clipped = table.on_grid().clipped
        if not (table.coarse or clipped):
            continue
        wl = table.wavelength_nm
        parts = [f"{what} {name!r}: {wl.size} points {wl[0]:g}-{wl[-1]:g} nm, steps up to "
                 f"{table.largest_step_nm:g} nm, joined {table.interpolation!r}"]
        if table.coarse:
            if reflectance and light is None:
                shifts = {}
                parts.append("(no light to judge its colour by)")
            else:
                shifts = reflectance_shift_delta_E00(table, light) if reflectance \
                    else emission_shift_delta_E00(table)
            for rule, dE in shifts.items():
                parts.append(f"{rule!r} would move its colour{under if reflectance else ''} "
                             f"by ΔE00 {dE:.2f}")
            parts += [problem for problem in (rule_problem(wl, r) for r in TABLE_INTERPOLATIONS)
                      if problem is not None]
        if clipped:
            limits = "0..1" if reflectance else ">= 0"
            parts.append(f"its {table.interpolation!r} values overshoot to "
                         f"{clipped.worst_value:.4g} at {clipped.worst_nm:g} nm "
                         f"({clipped.samples} samples of 1 nm), clipped to {limits}")
        lines.append("; ".join(parts))
    return lines


def cache_folder(override=None) -> Path:
    """``override``, else ``$XDG_CACHE_HOME/spectral-rig/transport``, else
    ``~/.cache/spectral-rig/transport``."""
    if override:
        return Path(override)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "spectral-rig" / "transport"


class Progress:
    """Progress on stderr (stage, fraction, elapsed, ETA) for solves longer than a second."""

    def __init__(self, prefix: str, stream=None, after_s: float = 1.0):
        self.prefix, self.stream, self.after_s = prefix, stream or sys.stderr, after_s
        self.started = time.perf_counter()
        self.last = -1.0
        self.shown = False

    def __call__(self, stage: str, done: int, total: int) -> None:
        elapsed = time.perf_counter() - self.started
        if elapsed < self.after_s or (elapsed - self.last < 0.5 and done < total):
            return
        self.last = elapsed
        fraction = done / total if total else 1.0
        eta = elapsed / fraction - elapsed if stage == "pixels" and fraction > 0 else None
        eta_text = f", ETA {eta:.0f} s" if eta is not None and fraction < 1 else ""
        print(f"{self.prefix}: {stage} {done}/{total} ({fraction:.0%}), {elapsed:.1f} s"
              f"{eta_text}", file=self.stream, flush=True)
        self.shown = True


def solved_transport(scene, settings: TransportSettings, cache=None, use_cache=True,
                     progress=None) -> tuple[SolvedTransport, bool]:
    """(transport, from_cache): loaded from the cache when its key is there, else solved
    and stored there."""
    keep = np.ones(settings.band_count, bool)
    key = transport_key(scene, settings, keep)
    path = cache_folder(cache) / f"{key}.npz"
    if use_cache and path.is_file():
        try:
            return SolvedTransport.load(path, key), True
        except (OSError, ValueError, KeyError):  # (RenderError is a ValueError)
            path.unlink(missing_ok=True)  # damaged, or another key's: solve again
    solved = solve_transport(scene, settings, progress=progress)
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        temp = path.with_suffix(f".{os.getpid()}.tmp")
        solved.save(temp)
        os.replace(temp, path)
    return solved, False
