"""The virtual lab's camera: photographs of a scene lit by the virtual lab's luminaire itself.

A render (``rig render``) lights the scene with the *characterisation's* reading of the
luminaire: each channel measured alone by the (simulated) spectroradiometer, with its
noise, and a pattern's spectrum taken as their sum. The virtual room is lit by the
luminaire the virtual lab simulates: every channel on together (so their shared heat
sink warms each junction more than in the characterisation, as in a real luminaire),
free of instrument noise. :func:`photograph_pattern` takes that light, the camera's
spectral sensitivities in the transport's place of the CMFs (no fit: the signal per
channel exactly), and :func:`sim.camera.sensor.photograph` (exposure, vignetting, shot and read
noise, 16 bits); the result is a raw-like photograph that says VIRTUAL wherever it
goes (:func:`rig.io.photos.write_virtual_photo`).

So a render set against its virtual photograph differs as the study's did, by what the
characterisation cannot see (the channels' interaction, its noise) and by the camera
(its chart fit, its noise), not by construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig.errors import InputError


def lab_axis_intensity(lab, levels) -> np.ndarray:
    """(W,) the virtual luminaire's spectral intensity on its axis, W/(sr nm), at one pattern
    (C,) after warm-up: its irradiance at the instruments times ``distance_m^2``."""
    from sim.photometry import axis_irradiance_to_intensity

    if lab.distance_m is None:
        raise InputError("the virtual lab states no instruments.distance_m: its luminaire's "
                         "intensity, and so a photograph lit by it, is unknown")
    levels = np.asarray(levels, dtype=np.int64).reshape(1, -1)
    irradiance = lab.luminaire.spectra(levels, time_on_s=np.inf)[0]
    return axis_irradiance_to_intensity(irradiance, lab.distance_m)


def check_lab_levels(lab, levels) -> np.ndarray:
    """(C,) int levels of a pattern the virtual lab's luminaire can show, or InputError."""
    names = lab.luminaire.names
    highest = np.array([c.max_level for c in lab.luminaire.channels])
    levels = np.asarray(levels, dtype=np.int64)
    if levels.shape != (len(names),) or (levels < 0).any() or (levels > highest).any():
        raise InputError(f"pattern {levels.tolist()}: expected {len(names)} levels, 0 to "
                         f"{', '.join(f'{n} {h}' for n, h in zip(names, highest, strict=True))}"
                         " for the virtual lab's channels")
    return levels


@dataclass(frozen=True)
class VirtualShot:
    """A virtual photograph and what made it."""

    photograph: object
    """:class:`sim.camera.sensor.Photograph`."""
    signal: np.ndarray
    """(H, W, 3) camera signal in W/(m^2 sr), before exposure and noise."""
    metadata: dict


def photograph_pattern(solved, lab, levels, camera, *, seed: int,
                       exposure_time_s: float | None = None) -> VirtualShot:
    """Photograph the scene of ``solved`` lit by the virtual ``lab``'s luminaire at the
    pattern ``levels`` through ``camera`` (:class:`sim.camera.sensor.CameraModel`);
    ``exposure_time_s`` None: the camera's metering
    (:func:`sim.camera.sensor.auto_exposure_time_s`). The noise is drawn from
    ``(seed, *levels)``: one seed gives each pattern its own noise."""
    from rig.analysis.pattern_images import pattern_text
    from sim.camera.sensor import auto_exposure_time_s, photograph

    names = lab.luminaire.names
    levels = check_lab_levels(lab, levels)
    full = lab_axis_intensity(lab, [c.max_level for c in lab.luminaire.channels])
    spectra = solved.component_spectra(lab_axis_intensity(lab, levels), full)
    signal = solved.image_XYZ(spectra, camera.observer())
    if exposure_time_s is None:
        exposure_time_s = auto_exposure_time_s(camera, signal)
    camera = camera.with_exposure(exposure_time_s)
    # the noise of each pattern its own, and the same whatever else is photographed
    shot = photograph(camera, signal=signal,
                      seed=np.random.default_rng([int(seed), *(int(v) for v in levels)]))
    metadata = {"pattern": pattern_text(levels, names),
                "seed": int(seed),
                "noise": "numpy default_rng([seed, *levels]): shot and read noise",
                "light": "the virtual lab's luminaire, all channels on together, warmed up "
                         "(not the characterisation's sum of channels)",
                "lab_distance_m": lab.distance_m, "lab_photometry": lab.photometry}
    return VirtualShot(shot, signal, metadata)
