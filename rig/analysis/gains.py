"""The illumination-gain matrix, measured against simulated: how a lab validates its room.

**Measured** (:func:`measured_gains`): a ``gains`` run lights each luminaire's each channel
alone at a few levels, every head read at each step; an entry's gain is its heads' mean
XYZ minus the dark's (the dark step, every light off, read by the same heads), so what the
room gives without the luminaires (daylight, a meter's offset) cancels.

**Simulated** (:func:`simulated_gains`): the rig's room solved once for every luminaire
(:class:`sim.synthesis.channels.FixtureSynthesis`), each luminaire's characterised channel at
the entry's level at each head's sensor, net of the dark.

**Compared** (:func:`compare_gains`): per (luminaire, channel, level, sensor) the
illuminance error ``simulated / measured - 1`` and Δu'v' between the two chromaticities
(CIE 1976 UCS), then what the worst entries point to (:func:`diagnose`): a luminaire whose
every sensor is off by the same share (its photometric file, its intensity or its
characterisation), a sensor off under every luminaire (the head: misplaced, its
calibration), or errors that follow a surface of the room (a wrong reflectance there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig.errors import InputError
from sim.colour.difference import delta_uv

RESOLVED_SEM = 0.0025
"""An entry counts in the statistics when its standard error is at most this share of its
value: a quarter of the 1 % a room model is validated to (a run with one reading per
step has no standard error: none of its entries count)."""


@dataclass(frozen=True)
class GainEntry:
    luminaire: str
    channel: str
    level: int
    sensor: str
    head: str
    measured_XYZ: np.ndarray
    simulated_XYZ: np.ndarray
    measured_sem_lx: float
    indirect_share: float = float("nan")
    """Of the simulated illuminance, the share that came by interreflection."""

    @property
    def resolved(self) -> bool:
        """The meter resolves this entry: its standard error (over its repeats, with the
        dark's) is at most :data:`RESOLVED_SEM` of its value. Far luminaires' blue channels
        give a desk a few tenths of a lux: their errors are the meter's noise, not the room's."""
        return bool(np.isfinite(self.error) and self.measured_lx > 0
                    and self.measured_sem_lx <= RESOLVED_SEM * self.measured_lx)

    @property
    def measured_lx(self) -> float:
        return float(self.measured_XYZ[1])

    @property
    def simulated_lx(self) -> float:
        return float(self.simulated_XYZ[1])

    @property
    def error(self) -> float:
        """Simulated against measured: ``simulated / measured - 1``."""
        return self.simulated_lx / self.measured_lx - 1.0 if self.measured_lx > 0 \
            else float("nan")

    @property
    def delta_uv(self) -> float:
        return float(delta_uv(self.simulated_XYZ, self.measured_XYZ))

    def as_json(self) -> dict:
        return {"luminaire": self.luminaire, "channel": self.channel, "level": self.level,
                "sensor": self.sensor, "head": self.head, "measured_lx": self.measured_lx,
                "measured_sem_lx": self.measured_sem_lx, "resolved": self.resolved,
                "simulated_lx": self.simulated_lx,
                "error": self.error, "delta_uv": self.delta_uv,
                "indirect_share": self.indirect_share}


@dataclass(frozen=True)
class MeasuredGains:
    run_id: int
    heads: tuple[str, ...]
    columns: tuple[tuple[str, str, int], ...]
    """(luminaire, channel, level) of each entry row."""
    XYZ: np.ndarray
    """(entries, heads, 3) mean XYZ net of the dark."""
    sem: np.ndarray
    """(entries, heads) standard error of the mean of Y (NaN with one reading)."""
    dark: np.ndarray
    """(heads, 3) the dark's mean XYZ."""
    measured_by: str
    virtual: bool


def measured_gains(store, run_id: int, heads: tuple[str, ...] | None = None) -> MeasuredGains:
    """The gain matrix of a stored ``gains`` run (its meter readings per head).

    ``heads``: the rig's head names, in its order (default: as the store sorts them);
    heads the run did not read are left out. Reference readings (a reference pattern lights
    several channels at once) and readings without a value are no gains: left out. An
    entry's standard error is that of its mean less the dark's (both taken over their
    repeats: NaN where either was read once)."""
    from rig.campaign.luminaires import active_column
    from rig.store.settings import decode_setting

    record = store.run(run_id)
    _, rows = store.rows("SELECT step_index, kind, setting, head, X, Y, Z FROM meter_readings "
                         "WHERE run_id = ? ORDER BY step_index, repeat, head", (run_id,))
    if not rows:
        raise InputError(f"{store.path}: run {run_id} has no meter readings")
    if any(r[2] is None for r in rows):
        raise InputError(f"{store.path}: run {run_id} was measured on a rig of one luminaire; "
                         "a gain matrix needs a gains run of a rig of several")
    stored = tuple(dict.fromkeys(r[3] for r in rows))
    order = {h: i for i, h in enumerate(heads or ())}
    heads = tuple(sorted(stored, key=lambda h: (order.get(h, len(order)), stored.index(h))))
    groups: dict[object, dict[str, list]] = {}
    for index, kind, setting, head, X, Y, Z in rows:
        if kind == "reference" or None in (X, Y, Z):
            continue
        try:
            key = "dark" if kind == "dark" else active_column(decode_setting(setting)) or "dark"
        except ValueError:
            raise InputError(f"{store.path}: run {run_id} step {index} lights more than one "
                             "channel: not a gains run (measure with the gains campaign)"
                             ) from None
        groups.setdefault(key, {}).setdefault(head, []).append((X, Y, Z))
    unread = [h for h in heads if h not in groups.get("dark", {})]
    if unread:
        raise InputError(f"{store.path}: run {run_id} has no dark step (every light off) read "
                         f"by head(s) {', '.join(map(repr, unread))}: its light cannot be "
                         "subtracted; measure gains with dark = true")
    dark_readings = [np.array(groups["dark"][h], dtype=np.float64) for h in heads]
    dark = np.array([r.mean(axis=0) for r in dark_readings])
    dark_sem = np.array([_sem_Y(r) for r in dark_readings])
    columns = tuple(k for k in groups if k != "dark")
    XYZ = np.full((len(columns), len(heads), 3), np.nan)
    sem = np.full((len(columns), len(heads)), np.nan)
    for i, column in enumerate(columns):
        for k, head in enumerate(heads):
            if head not in groups[column]:  # a head that did not read this entry
                continue
            readings = np.array(groups[column][head], dtype=np.float64)
            XYZ[i, k] = readings.mean(axis=0) - dark[k]
            sem[i, k] = np.hypot(_sem_Y(readings), dark_sem[k])
    return MeasuredGains(run_id, heads, columns, XYZ, sem, dark, record.measured_by,
                         record.virtual)


def _sem_Y(readings: np.ndarray) -> float:
    """The standard error of the mean Y of (n, 3) readings (NaN for one reading)."""
    n = len(readings)
    return float(readings[:, 1].std(ddof=1) / np.sqrt(n)) if n > 1 else float("nan")


def simulated_gains(synthesis, models, columns, sensor_rows, observer=None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """((entries, sensors, 3) simulated net XYZ, (entries, sensors) its direct share) of
    each (luminaire, channel, level) at the transport's sensors ``sensor_rows``: the
    channel's net spectrum (its level's minus the dark's) through the room; with an
    ``observer`` (a meter's filters) what that meter reads there instead of CIE XYZ."""
    solved = synthesis.solved
    dark = synthesis.spectra({})
    XYZ = np.zeros((len(columns), len(sensor_rows), 3))
    direct = np.zeros((len(columns), len(sensor_rows)))
    for i, (name, channel, level) in enumerate(columns):
        alone = np.zeros(len(models[name].channels), np.int64)
        alone[models[name].channels.index(channel)] = level
        net = [a - b for a, b in zip(synthesis.spectra({name: alone}), dark, strict=True)]
        total = solved.sensor_XYZ(net, observer=observer)[sensor_rows]
        only = solved.sensor_XYZ(net, direct_only=True, observer=observer)[sensor_rows]
        XYZ[i] = total
        with np.errstate(invalid="ignore", divide="ignore"):
            direct[i] = only[:, 1] / total[:, 1]
    return XYZ, direct


def meter_observer(meter_model: str | None, lab_toml: str | None, where: str):
    """The meter's filters to simulate through, and what they are (None: CIE XYZ):
    ``"lab"`` the virtual lab's meter model (``lab_toml``, kept in a virtual run), or a TOML
    file with a ``[meter]`` table in the virtual lab's form (filter_shift_nm,
    filter_tilt_per_100nm: a head's calibrated spectral mismatch). ``where``: what
    ``lab_toml`` belongs to, for messages."""
    from pathlib import Path

    from rig.config.toml import TomlSection, read_toml
    from rig.config.virtual_lab import meter_from_section, virtual_lab_from_toml

    if meter_model is None:
        return None, "CIE 1931 (the meter's own spectral mismatch not simulated)"
    if meter_model == "lab":
        if lab_toml is None:
            raise InputError(f"--meter-model lab: {where} was not measured on the virtual lab; "
                             "give a TOML file with the heads' [meter] filters")
        lab = virtual_lab_from_toml(lab_toml, f"{where} virtual lab")
        return lab.meter.observer(), "the virtual lab's meter filters (its spectral mismatch)"
    _, data = read_toml(Path(meter_model))
    top = TomlSection(meter_model, data)
    top.only(("meter",))
    return meter_from_section(top.table("meter")).observer(), \
        f"the meter filters of {meter_model}"


@dataclass(frozen=True)
class GainComparison:
    entries: tuple[GainEntry, ...]
    measured: MeasuredGains
    scene_name: str
    channels_label: str
    findings: tuple[str, ...]
    observed: str = "CIE 1931"
    """Through what the simulated gains are read: CIE XYZ, or a meter's filters."""

    def resolved(self) -> list[GainEntry]:
        """The entries the meter resolves (:meth:`GainEntry.resolved`)."""
        return [e for e in self.entries if e.resolved]

    def worst(self, n: int = 10) -> list[GainEntry]:
        """The ``n`` resolved entries of the largest |error|."""
        return sorted(self.resolved(), key=lambda e: -abs(e.error))[:n]

    def summary(self) -> dict:
        """Error statistics over the resolved entries (see :data:`RESOLVED_SEM`), and the
        count of those the meter did not resolve at their light."""
        resolved = self.resolved()
        errors = np.array([e.error for e in resolved])
        duv = np.array([e.delta_uv for e in resolved if np.isfinite(e.delta_uv)])
        return {"entries": len(self.entries), "resolved": len(resolved),
                "resolved_sem": RESOLVED_SEM,
                "error_abs_mean": float(np.abs(errors).mean()) if errors.size else None,
                "error_abs_max": float(np.abs(errors).max()) if errors.size else None,
                "within_1_percent": int((np.abs(errors) <= 0.01).sum()),
                "delta_uv_mean": float(duv.mean()) if duv.size else None,
                "delta_uv_max": float(duv.max()) if duv.size else None}

    def as_json(self) -> dict:
        return {"run": self.measured.run_id, "scene": self.scene_name,
                "measured_by": self.measured.measured_by, "virtual": self.measured.virtual,
                "channels": self.channels_label, "simulated_as_read_by": self.observed,
                "summary": self.summary(),
                "findings": list(self.findings),
                "entries": [e.as_json() for e in self.entries]}


def compare_gains(db, run_id: int, characterization: int, scene_path=None,
                  quality: str = "normal", meter_model: str | None = None) -> GainComparison:
    """The measured gains of run ``run_id`` against those simulated in the rig's room
    (``scene_path`` or the rig's ``scene``) from characterisation run ``characterization``."""
    from pathlib import Path

    from rig.analysis.rendering import (
        luminaire_channels_from_store,
        scene_fixture_models,
        solved_transport,
    )
    from rig.config.rig_scene import check_rig_scene
    from rig.config.rig_scene import scene_path as rig_scene_path
    from rig.config.rigs import rig_from_toml
    from rig.config.scenes import load_scene
    from rig.store.store import Store
    from sim.render import transport_settings
    from sim.synthesis.channels import FixtureSynthesis

    with Store.existing(db, read_only=True) as store:
        record = store.run(run_id)
        rig = rig_from_toml(record.rig_toml, f"run {run_id} rig")
        measured = measured_gains(store, run_id, tuple(h.name for _, h in rig.heads()))
    path = Path(scene_path) if scene_path is not None else rig_scene_path(rig)
    scene = load_scene(path)
    check_rig_scene(rig, scene, str(path))
    channels = luminaire_channels_from_store(db, characterization)
    if None in channels:
        channels = {lum.name: channels[None] for lum in rig.luminaires}
    models = scene_fixture_models(scene, channels, None, str(path))
    solved, _ = solved_transport(scene, transport_settings(quality, image=False))
    synthesis = FixtureSynthesis(solved, models)
    head_sensor = {h.name: h.sensor for _, h in rig.heads()}
    index = {name: i for i, name in enumerate(solved.sensor_names)}
    rows = [index[head_sensor[h]] for h in measured.heads]
    observer, observed = meter_observer(meter_model,
                                        record.lab_toml if record.virtual else None,
                                        f"run {record.run_id}")
    simulated, direct = simulated_gains(synthesis, models, measured.columns, rows, observer)
    entries = tuple(
        GainEntry(lum, channel, level, head_sensor[head], head, measured.XYZ[i, k],
                  simulated[i, k], float(measured.sem[i, k]), float(1.0 - direct[i, k]))
        for i, (lum, channel, level) in enumerate(measured.columns)
        for k, head in enumerate(measured.heads))
    first = next(iter(channels.values()))
    source = first.source.rsplit(", luminaire ", 1)[0] if len(channels) > 1 else first.source
    return GainComparison(entries, measured, scene.name, source,
                          diagnose(entries, scene), observed)


def diagnose(entries, scene=None, threshold: float = 0.01) -> tuple[str, ...]:
    """What the errors point to, worst first, each one line. At each level of the entries
    (the highest, where noise matters least):

    - a luminaire whose entries share one error (mean beyond ``threshold``, spread below
      half of it): its photometric file, intensity or characterisation;
    - a sensor whose entries share one error under every luminaire: the head (where it
      stands, its calibration);
    - errors that grow with the interreflected share (correlation > 0.8 over the entries):
      a reflectance, with the surfaces the worst sensors face named.
    """
    entries = [e for e in entries if e.resolved]
    if not entries:
        return ()
    top = max(e.level for e in entries)
    at_top = [e for e in entries if e.level == top]
    found: list[tuple[float, str]] = []
    for key, what, cause in (("luminaire", "luminaire", "its photometric file, its intensity "
                              "or its characterisation"),
                             ("sensor", "sensor", "the head there: where it stands, its "
                              "calibration")):
        groups: dict[str, list[float]] = {}
        for e in at_top:
            groups.setdefault(getattr(e, key), []).append(e.error)
        for name, errors in groups.items():
            errors = np.array(errors)
            mean, spread = float(errors.mean()), float(errors.std())
            if len(errors) > 1 and abs(mean) > threshold and spread < abs(mean) / 2:
                found.append((abs(mean), f"{what} {name}: every entry {100 * mean:+.1f} % "
                              f"(spread {100 * spread:.1f} %): {cause}"))
    found += _reflectance_finding(at_top, scene, threshold)
    return tuple(text for _, text in sorted(found, key=lambda t: -t[0]))


def _reflectance_finding(entries, scene, threshold: float) -> list[tuple[float, str]]:
    """Errors that grow with the interreflected share point to a reflectance; the region of
    the room the worst of them crowd towards (:mod:`rig.analysis.neighbourhood`) is named."""
    errors = np.array([e.error for e in entries])
    indirect = np.array([e.indirect_share for e in entries])
    ok = np.isfinite(indirect)
    if ok.sum() <= 3 or errors[ok].std() <= threshold / 2 or indirect[ok].std() == 0:
        return []
    r = float(np.corrcoef(indirect[ok], errors[ok])[0, 1])
    if abs(r) <= 0.5:
        return []
    worst = sorted(entries, key=lambda e: -abs(e.error))[:max(3, len(entries) // 10)]
    sensors = ", ".join(sorted({e.sensor for e in worst}))
    lights = ", ".join(sorted({e.luminaire for e in worst}, key=lambda n: (len(n), n)))
    where = ""
    if scene is not None:
        from rig.analysis.neighbourhood import closest_region

        best = closest_region(scene, worst, entries)
        if best is not None:
            where = (f"; they crowd towards {best[0].label()} ({100 * best[1]:.0f} % nearer to "
                     "them than to all the entries): check its reflectance")
    return [(float(np.abs(errors).max()),
             f"errors grow with the interreflected share (r = {r:+.2f}): a reflectance is "
             f"{'higher' if r > 0 else 'lower'} in the model than in the room; the worst "
             f"entries are at {sensors} under {lights}{where}")]
