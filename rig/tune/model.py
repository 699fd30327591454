"""The model a tune predicts with: where the meter stands, and what reaches it there.

- Plain form: the meter on the luminaire's axis where the characterisation measured;
  the tables are the characterisation's channel model (:func:`rig.analysis.simulation.
  channel_model_from_run`) in lx.
- Scene form (``--scene SCENE --sensor NAME``): the meter at a sensor of the scene; the
  tables are that sensor's readings through the scene's per-channel transport
  (:class:`sim.render.solved.ChannelSynthesis`, as ``rig illuminance`` gives them), and
  the virtual lab's meter reads its own luminaire (heat sink and all) through the same
  transport and its own filters (:func:`scene_meter_optics`).

Either way the objective scores the pattern's emitted spectrum (the characterised sum).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rig.errors import InputError
from rig.tune.request import TuneRequest
from sim.instruments.tuning import LevelTables


@dataclass
class TuneModel:
    tables: LevelTables
    spectra: object
    """``spectra(levels (N, 4)) -> (N, W)``: the patterns' characterised spectra."""
    where: str
    """Where the target is, as outputs say it."""
    label: str
    """Where the channels came from (VIRTUAL for a virtual-lab characterisation)."""
    transport: object = None
    """The scene form's solved transport and sensor index (for the virtual lab's meter)."""
    sensor_index: int | None = None
    full_spectrum: np.ndarray | None = None


def _scene_transport(request: TuneRequest, channels):
    from rig.analysis.rendering import scene_channel_model, solved_transport
    from rig.config.scenes import load_scene
    from sim.render import transport_settings

    scene = load_scene(Path(request.scene))
    if request.sensor not in [s.name for s in scene.sensors]:
        names = ", ".join(s.name for s in scene.sensors) or "none"
        raise InputError(f"--sensor {request.sensor!r}: {request.scene} has no such sensor "
                         f"(its sensors: {names})")
    if not scene.uses_channels:
        raise InputError(f"{request.scene}: no luminaire with spectrum = \"channels\": the "
                         "levels would change nothing at the sensor")
    model = scene_channel_model(scene, channels, request.scene)
    settings = transport_settings(request.quality, image=False)
    solved, _ = solved_transport(scene, settings)
    return scene, model, solved, list(solved.sensor_names).index(request.sensor)


def tune_model(db, request: TuneRequest) -> TuneModel:
    """The model of ``request``: the characterisation run in ``db`` (refused with one line
    when it is none), through the scene when the request names one."""
    from rig.analysis.rendering import channels_from_store

    channels = channels_from_store(db, request.characterization)
    model = channels.model
    if request.scene is None:
        tables = LevelTables.from_pattern_XYZ(model.pattern_XYZ, model.highest_level)
        return TuneModel(tables, model.pattern_spectra, "the meter (on the luminaire's axis)",
                         channels.label)
    from sim.synthesis.channels import ChannelSynthesis

    scene, scene_model, solved, index = _scene_transport(request, channels)
    synthesis = ChannelSynthesis(solved, scene_model)
    tables = LevelTables.from_pattern_XYZ(lambda L: synthesis.sensor_XYZ(L)[:, index, :],
                                          scene_model.highest_level)
    return TuneModel(tables, model.pattern_spectra,
                     f"sensor {request.sensor!r} of scene {scene.name}", channels.label,
                     solved, index, synthesis.full_spectrum)


def scene_meter_optics(model: TuneModel, lab_config):
    """The virtual lab's meter at the scene's sensor: its luminaire's spectral irradiance
    at ``instruments.distance_m`` on the axis, as spectral intensity ``E d^2``, emitted
    by the scene's luminaire, through the transport and the meter's filters (lx)."""
    from sim.photometry import axis_irradiance_to_intensity

    if lab_config.distance_m is None:
        raise InputError(f"{lab_config.source}: no instruments.distance_m: the lab's "
                         "luminaire cannot be placed in a scene without it")
    observer = lab_config.meter.observer()
    solved, index = model.transport, model.sensor_index
    full = lab_config.luminaire.spectra(np.full((1, 4), 1000))[0]
    full = axis_irradiance_to_intensity(full, lab_config.distance_m)

    def optics(spectrum):
        intensity = axis_irradiance_to_intensity(spectrum, lab_config.distance_m)
        spectra = solved.component_spectra(intensity, full)
        return solved.sensor_XYZ(spectra, observer=observer)[index][np.newaxis]

    return optics
