"""The glossy Cornell box against Mitsuba 3 (issue 24, item 4): ``rig bench peers``'s
comparison for rooms with non-diffuse materials.

The scene (:func:`glossy_cornell`, the geometry of ``fixtures/scenes/cornell-box.toml``): a
plastic floor (the white diffuse base, GGX roughness 0.1, ior 1.5), the block a rough
aluminium conductor (roughness 0.2), and a mirror panel (reflectance 0.9) on the red wall.
Mitsuba gets the same triangles with the BSDFs as it defines them (:func:`mitsuba_bsdf`:
``roughplastic`` GGX ``nonlinear = false``, ``roughconductor`` GGX with the same 1 nm eta
and k, ``conductor`` ``none`` for the mirror, each in ``twosided`` as our surfaces are;
glass is not wrapped). Numbers: mean per-pixel ΔE00 and the worst 8x8 region (luminaire
pixels grown by one left out) against Mitsuba at its highest spp, seconds, and each
sensor's illuminance against Mitsuba's irradiance, measured as a tiny white Lambertian disk
at the sensor seen by a 1x1 camera (E = pi L; its ``irradiancemeter`` has no next-event
estimation and converges slowly).
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from rig.bench.peers import (
    MITSUBA_VARIANT,
    _agreement,
    _spectrum,
    mitsuba_scene,
    radiance_spectra,
)
from rig.bench.render import PATTERN, channel_model, grown
from sim.colour.datasets import K_M_LM_PER_W
from sim.render import meshing, solve_transport, transport_settings
from sim.render.scene import Material
from sim.render.solved import ChannelSynthesis

REGION = 8


def glossy_cornell(width: int = 128, height: int = 128):
    """The Cornell box of the fixture with a plastic floor, an aluminium block and a mirror
    panel (see the module docstring)."""
    from rig.bench.render import scene_at

    base = scene_at("cornell-box", width, height)
    white = base.materials[base.material_index("white")]
    floor = Material("floor", white.reflectance, model="plastic", roughness=0.1, ior=1.5)
    metal = Material("aluminium", np.ones(401), model="conductor", roughness=0.2, metal="Al")
    mirror = Material("mirror", np.full(401, 0.9), model="mirror")
    materials = base.materials + (floor, metal, mirror)
    M = len(base.materials)
    index = {m.name: i for i, m in enumerate(materials)}
    room = meshing.box("room", [-1, -1, -1], [1, 1, 1], index["white"],
                       {"left": index["red"], "right": index["green"], "front": None,
                        "floor": M})
    block = meshing.cube("block", [0.33, -0.7, 0.38], 0.6, M + 1, rotate_y_deg=-17)
    panel = meshing.quad("mirror", [[-0.99, -0.6, -0.7], [-0.99, -0.6, 0.3],
                                    [-0.99, 0.6, 0.3], [-0.99, 0.6, -0.7]], M + 2)
    return replace(base, name="cornell-box-glossy", materials=materials,
                   surfaces=(room, block, panel))


def mitsuba_bsdf(material) -> dict:
    """Mitsuba 3's BSDF of a material (the same model, see the module docstring)."""
    model = getattr(material, "model", "diffuse")
    if model == "diffuse":
        inner = {"type": "diffuse", "reflectance": _spectrum(material.reflectance)}
    elif model == "plastic":
        inner = {"type": "roughplastic", "distribution": "ggx", "alpha": material.roughness,
                 "int_ior": material.ior, "ext_ior": 1.0, "nonlinear": False,
                 "diffuse_reflectance": _spectrum(material.reflectance)} \
            if material.roughness > 0 else \
            {"type": "plastic", "int_ior": material.ior, "ext_ior": 1.0, "nonlinear": False,
             "diffuse_reflectance": _spectrum(material.reflectance)}
    elif model == "conductor":
        inner = {"type": "roughconductor", "distribution": "ggx", "alpha": material.roughness,
                 "eta": _spectrum(material.eta), "k": _spectrum(material.k)} \
            if material.roughness > 0 else \
            {"type": "conductor", "eta": _spectrum(material.eta), "k": _spectrum(material.k)}
    elif model == "mirror":
        inner = {"type": "conductor", "material": "none",
                 "specular_reflectance": _spectrum(material.reflectance)}
    elif model == "glass":
        return {"type": "thindielectric" if material.thin else "dielectric",
                "int_ior": material.ior, "ext_ior": 1.0}
    else:
        raise ValueError(f"material {material.name!r}: model {model!r} has no Mitsuba BSDF")
    return {"type": "twosided", "material": inner}


def mitsuba_glossy_scene(scene, spectra, folder: Path) -> dict:
    """:func:`rig.bench.peers.mitsuba_scene` with each shape's BSDF its material's."""
    description = mitsuba_scene(scene, radiance_spectra(scene, spectra), folder)
    for key, shape in description.items():
        if key.startswith("s") and "_m" in key:
            shape["bsdf"] = mitsuba_bsdf(scene.materials[int(key.split("_m")[1])])
    return description


def _mitsuba_scale(mi) -> float:
    return K_M_LM_PER_W * float(getattr(mi, "MI_CIE_Y_NORMALIZATION", 1 / 106.856895)) ** -1


def mitsuba_image(scene, spectra, spp: int, seed: int = 0):
    """(seconds, XYZ (H, W, 3), Y in cd/m^2) of Mitsuba's path tracer at ``spp``."""
    import drjit as dr
    import mitsuba as mi

    mi.set_variant(MITSUBA_VARIANT)
    with tempfile.TemporaryDirectory(prefix="rig-mitsuba-") as folder:
        loaded = mi.load_dict(mitsuba_glossy_scene(scene, spectra, Path(folder)))
        dr.eval(mi.render(loaded, spp=4))
        started = time.perf_counter()
        XYZ = np.array(mi.render(loaded, spp=spp, seed=seed), dtype=np.float64)[..., :3]
        return time.perf_counter() - started, XYZ * _mitsuba_scale(mi)


def mitsuba_sensor_lx(scene, spectra, spp: int = 1 << 16) -> np.ndarray:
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
            out.append(np.pi * image[0, 0, 1] * _mitsuba_scale(mi))
    return np.array(out)


def compare(quality: str = "normal", mitsuba_spp: int = 4096, size: int = 128,
            sensor_spp: int = 1 << 16, progress=print) -> dict:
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
