"""The glossy Cornell box against Mitsuba 3 (issue 24, item 4): ``rig bench peers``'s
comparison for rooms with non-diffuse materials.

The scene (``fixtures/scenes/cornell-box-glossy.toml``, the geometry of ``cornell-box.toml``): a
plastic floor (the white diffuse base, GGX roughness 0.1, ior 1.5), the block a rough
aluminium conductor (roughness 0.2), and a mirror panel (reflectance 0.9) on the red wall.
Mitsuba gets the same triangles with the BSDFs as it defines them
(:func:`rig.bench.peers.mitsuba_bsdf`). Numbers: mean per-pixel ΔE00 and the worst 8x8
region (luminaire pixels grown by one left out) against Mitsuba at its highest spp, seconds,
and each sensor's illuminance against Mitsuba's irradiance, measured as a tiny white
Lambertian disk at the sensor seen by a 1x1 camera (E = pi L; its ``irradiancemeter`` has
no next-event estimation and converges slowly).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from rig.bench.peers import (
    MITSUBA_VARIANT,
    _agreement,
    mitsuba_images,
    mitsuba_scene,
    mitsuba_xyz_scale,
    radiance_spectra,
)
from rig.bench.render import PATTERN, channel_model, grown, scene_at
from sim.render import solve_transport, transport_settings
from sim.synthesis.channels import ChannelSynthesis

GLOSSY_SPP = 4096
"""Mitsuba's samples per pixel for the comparison (``rig bench peers --glossy``)."""


def glossy_cornell(width: int = 128, height: int = 128):
    """``fixtures/scenes/cornell-box-glossy.toml`` at another image size."""
    return scene_at("cornell-box-glossy", width, height)


def mitsuba_glossy_scene(scene, spectra, folder: Path) -> dict:
    """Mitsuba's scene dict (:func:`rig.bench.peers.mitsuba_scene`: each material's BSDF as
    Mitsuba's plugin) with the luminaires' absolute radiance spectra."""
    return mitsuba_scene(scene, radiance_spectra(scene, spectra), folder)


def mitsuba_image(scene, spectra, spp: int, seed: int = 0):
    """(seconds, XYZ (H, W, 3), Y in cd/m^2) of Mitsuba's path tracer at ``spp``."""
    _, seconds, XYZ = next(mitsuba_images(scene, spectra, [spp], [seed]))
    return seconds, XYZ


def mitsuba_sensor_lx(scene, spectra, spp: int = 1 << 20) -> np.ndarray:
    """(S,) illuminance at each sensor: a white disk of 2 mm radius at the sensor, seen
    from 2 cm along its normal by a 1x1 camera: E = pi L_Y (rendering-facts.md)."""
    import mitsuba as mi

    mi.set_variant(MITSUBA_VARIANT)
    out = []
    with tempfile.TemporaryDirectory(prefix="rig-mitsuba-") as folder:
        base = mitsuba_glossy_scene(scene, spectra, Path(folder))
        for sensor in scene.sensors:
            p, n = np.asarray(sensor.position, float), np.asarray(sensor.normal, float)
            up = [0.0, 0.0, 1.0] if abs(n[2]) < 0.9 else [1.0, 0.0, 0.0]
            T = mi.ScalarTransform4f()
            description = dict(base)
            description["meter_disk"] = {
                "type": "disk",
                "to_world": T.look_at(origin=list(p + 1e-4 * n), target=list(p + n), up=up)
                @ T.scale([0.002, 0.002, 1.0]),
                "bsdf": {"type": "diffuse", "reflectance": {"type": "uniform", "value": 1.0}}}
            eye = p + 0.02 * n
            description["sensor"] = {
                "type": "perspective", "fov": 2.0, "near_clip": 0.001,
                "to_world": T.look_at(origin=list(eye), target=list(p), up=up),
                "film": {"type": "hdrfilm", "width": 1, "height": 1, "pixel_format": "xyz",
                         "rfilter": {"type": "box"}},
                "sampler": {"type": "independent", "sample_count": 4}}
            image = np.array(mi.render(mi.load_dict(description), spp=spp), dtype=np.float64)
            out.append(np.pi * image[0, 0, 1] * mitsuba_xyz_scale(mi))
    return np.array(out)


def compare(quality: str = "normal", mitsuba_spp: int = GLOSSY_SPP, size: int = 128,
            sensor_spp: int = 1 << 20, progress=print) -> dict:
    """Ours at ``quality`` against Mitsuba at ``mitsuba_spp`` on :func:`glossy_cornell`."""
    model = channel_model()
    scene = glossy_cornell(size, size)
    progress(f"ours ({quality})")
    started = time.perf_counter()
    solved = solve_transport(scene, transport_settings(quality))
    seconds = time.perf_counter() - started
    synthesis = ChannelSynthesis(solved, model)
    ours = synthesis.image_XYZ_exact(PATTERN)
    ours_lx = synthesis.sensor_XYZ(PATTERN)[0, :, 1]
    spectra = synthesis.spectra(PATTERN)
    progress(f"Mitsuba at {mitsuba_spp} spp")
    m_seconds, theirs = mitsuba_image(scene, spectra, mitsuba_spp)
    mask = ~grown(solved.luminaire_pixels())
    agreement = _agreement(ours, theirs, mask)
    progress("Mitsuba sensors")
    theirs_lx = mitsuba_sensor_lx(scene, spectra, sensor_spp)
    return {"size": size, "quality": quality, "seconds": seconds, "mitsuba_spp": mitsuba_spp,
            "mitsuba_seconds": m_seconds, **agreement,
            "mean_Y_ratio": float(ours[..., 1][mask].mean() / theirs[..., 1][mask].mean()),
            "sensors": [s.name for s in scene.sensors], "ours_lx": ours_lx.tolist(),
            "mitsuba_lx": theirs_lx.tolist(),
            "sensor_ratio": (ours_lx / theirs_lx).tolist(), "stats": solved.stats,
            "images": (ours, theirs)}


def format_glossy(result: dict) -> str:
    """The comparison as text."""
    lines = [f"glossy Cornell box {result['size']} x {result['size']}: ours "
             f"({result['quality']}) {result['seconds']:.1f} s, Mitsuba "
             f"{result['mitsuba_spp']} spp {result['mitsuba_seconds']:.1f} s",
             f"mean ΔE00 {result['mean_dE00']:.2f}, worst 8x8 region "
             f"{result['worst_region_dE00']:.2f} (p95 {result['p95_region_dE00']:.2f}, "
             f"{result['regions_over_half']} of {result['regions']} over 0.5), mean Y ratio "
             f"{result['mean_Y_ratio']:.4f}"]
    for name, ours, theirs in zip(result["sensors"], result["ours_lx"], result["mitsuba_lx"],
                                  strict=True):
        lines.append(f"sensor {name}: ours {ours:.1f} lx, Mitsuba {theirs:.1f} lx "
                     f"({100 * (ours / theirs - 1):+.2f} %)")
    return "\n".join(lines)
