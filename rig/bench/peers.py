"""``rig bench peers`` (``make bench-peers``): Mitsuba 3 and Radiance on our scenes, timed
in the same run as our renderer, so that the ratio in docs/benchmarks.md is measured.

- **Mitsuba 3** (``llvm_ad_spectral``, its ``path`` integrator): the Cornell box and the
  lab room at 256 x 256, the same triangles, the same 1 nm reflectances and the same emitted
  radiance spectrum, at a ladder of samples per pixel; mean and p95 ΔE00 against our
  converged reference, with the same white. Its XYZ film integrates
  ``L cmf dl`` normalised by ``integral ybar dl`` (Mitsuba's ``CIE_Y_NORMALIZATION``);
  ours is ``K_m integral L cmf dl``, so its image is scaled by ``K_m integral ybar dl``.
- **Radiance** (pyradiance's ``rtrace -I``): sensor illuminance of both scenes, timed
  against ``rig illuminance``'s solve, as in the cross-check test.
- **the scaled room** (:func:`rig.bench.scale.scaled_room`): the lab room with one furniture
  mesh of 1,310,720 triangles, ours and Mitsuba only (a Radiance scene of a million polygons
  is a text file of some hundred MB), so the ratio is measured at CAD scale in the same run.

Neither package is a dependency: ``make bench-peers`` installs them. Without them the
rows say why they are missing.
"""

from __future__ import annotations

import os
import subprocess
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from rig.bench.render import (
    PATTERN,
    REFERENCE,
    _image,
    channel_model,
    delta_E00,
    grown,
    region_means,
    scene_at,
    whole_regions,
)
from sim.colour.datasets import K_M_LM_PER_W
from sim.colour.grid import CANONICAL_GRID
from sim.render import solve_transport, transport_settings
from sim.render.lights import components_of
from sim.render.scene import AreaLuminaire
from sim.synthesis.channels import ChannelSynthesis

MITSUBA_SPP = (64, 256, 1024, 4096)
MITSUBA_VARIANT = "llvm_ad_spectral"
MITSUBA_AGREEMENT_SPP = 16384
"""Mitsuba's samples for :func:`table_agreement`, rendered as two halves of different seeds.
Its own noise, measured from the halves, is up to ΔE00 0.23 in the worst of the 1002 8 x 8
regions at 16384 spp (0.11 at the p95, 0.33 per pixel); at 8192 it was 0.30, too much of
the 0.5 the target allows for one render to tell our error from Mitsuba's."""

FINE = replace(REFERENCE, patches_per_extent=96)
"""The reference with patches half as large (about 2 cm in the Cornell box): constant patches
of 4-5 cm leave the concave corner where the block stands on the floor (in its shadow, lit
only by interreflected light) 2-3 % too bright, the worst region against Mitsuba at ``high``
and the reference (ΔE00 0.6-0.9); at 96 patches per extent it is 0.38 (docs/benchmarks.md)."""


def _write_ply(path: Path, triangles: np.ndarray) -> None:
    """Triangles (T, 3, 3) as a binary little-endian PLY, one vertex per corner."""
    vertices = np.ascontiguousarray(triangles.reshape(-1, 3), "<f4")
    faces = np.zeros(triangles.shape[0], dtype=[("n", "u1"), ("v", "<i4", (3,))])
    faces["n"] = 3
    faces["v"] = np.arange(vertices.shape[0]).reshape(-1, 3)
    header = ("ply\nformat binary_little_endian 1.0\n"
              f"element vertex {vertices.shape[0]}\nproperty float x\nproperty float y\n"
              f"property float z\nelement face {faces.shape[0]}\n"
              "property list uchar int vertex_indices\nend_header\n")
    path.write_bytes(header.encode() + vertices.tobytes() + faces.tobytes())


def _spectrum(values) -> dict:
    wl = CANONICAL_GRID.wavelengths_nm
    return {"type": "irregular", "wavelengths": ", ".join(f"{w:g}" for w in wl),
            "values": ", ".join(f"{max(float(v), 0.0):.9g}" for v in values)}


def mitsuba_bsdf(material, two_sided: bool) -> dict:
    """The Mitsuba 3 BSDF dict of ``material`` (a :class:`sim.render.scene.Material`): each
    model its Mitsuba plugin (``docs/bsdf.md``), ggx, ``ext_ior`` 1.0, spectra at 1 nm.
    Mitsuba's BSDFs reflect on the front only: a two-sided surface's is wrapped in
    ``twosided``, except glass, whose two sides are its inside and outside. A diffuse
    material is always wrapped, as before materials had models (a one-sided surface's back
    faces a closed interior no light reaches, so the wrap changes nothing there)."""
    model, alpha, ior = material.model, material.roughness, material.ior
    if model == "diffuse":
        bsdf = {"type": "diffuse", "reflectance": _spectrum(material.reflectance)}
    elif model == "plastic":
        bsdf = {"type": "roughplastic" if alpha else "plastic", "int_ior": ior,
                "ext_ior": 1.0, "nonlinear": False,
                "diffuse_reflectance": _spectrum(material.reflectance)}
        if alpha:
            bsdf.update(distribution="ggx", alpha=alpha)
    elif model == "conductor":
        bsdf = {"type": "roughconductor", "distribution": "ggx", "alpha": alpha} if alpha \
            else {"type": "conductor"}
        if material.metal is not None:
            bsdf["material"] = material.metal
        else:
            bsdf.update(eta=_spectrum(material.eta), k=_spectrum(material.k))
    elif model == "mirror":
        bsdf = {"type": "conductor", "material": "none",
                "specular_reflectance": _spectrum(material.reflectance)}
    elif model == "glass":
        return {"type": "thindielectric" if material.thin else "dielectric", "int_ior": ior,
                "ext_ior": 1.0}
    else:
        raise ValueError(f"material {material.name!r}: no Mitsuba BSDF for model {model!r}")
    return {"type": "twosided", "material": bsdf} if two_sided or model == "diffuse" else bsdf


def mitsuba_scene(scene, radiance_spectra: dict, folder: Path) -> dict:
    """A Mitsuba scene dict of ``scene``: each surface's triangles of one material as a PLY,
    each material's BSDF (:func:`mitsuba_bsdf`) with the 1 nm spectra, area emitters with
    absolute radiance spectra (W / (m^2 sr nm)), the pinhole camera, an XYZ film."""
    import mitsuba as mi

    c = scene.camera
    shapes = {}
    for s_index, surface in enumerate(scene.surfaces):
        for m in np.unique(surface.material):
            path = folder / f"s{s_index}_m{m}.ply"
            _write_ply(path, surface.triangles[surface.material == m])
            shapes[f"s{s_index}_m{m}"] = {
                "type": "ply", "filename": str(path), "face_normals": True,
                "bsdf": mitsuba_bsdf(scene.materials[m], not surface.one_sided)}
    for index, lum in enumerate(scene.luminaires):
        if not isinstance(lum, AreaLuminaire):
            raise NotImplementedError("the Mitsuba peer takes area luminaires only")
        corners = lum.corners
        tris = np.stack([corners[[0, 1, 2]], corners[[0, 2, 3]]])
        if np.cross(tris[0, 1] - tris[0, 0], tris[0, 2] - tris[0, 0]) @ lum.normal < 0:
            tris = tris[:, ::-1]
        path = folder / f"lum{index}.ply"
        _write_ply(path, tris)
        shapes[f"lum{index}"] = {"type": "ply", "filename": str(path), "face_normals": True,
                                 "bsdf": {"type": "diffuse", "reflectance": {
                                     "type": "uniform", "value": 0.0}},
                                 "emitter": {"type": "area",
                                             "radiance": _spectrum(radiance_spectra[index])}}
    return {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": -1},
        "sensor": {
            "type": "perspective", "fov": c.fov_deg, "fov_axis": "smaller",
            "to_world": mi.ScalarTransform4f().look_at(origin=list(map(float, c.position)),
                                                       target=list(map(float, c.look_at)),
                                                       up=list(map(float, c.up))),
            "film": {"type": "hdrfilm", "width": c.width, "height": c.height,
                     "pixel_format": "xyz", "rfilter": {"type": "box"}},
            "sampler": {"type": "independent", "sample_count": 4},
        },
        **shapes,
    }


def radiance_spectra(scene, spectra) -> dict:
    """Absolute radiance spectrum (W / (m^2 sr nm)) of each area luminaire, from the
    components' spectra per unit weight."""
    out = {}
    for comp, S in zip(components_of(scene), spectra, strict=True):
        for index, weight in zip(comp.luminaires, comp.weights, strict=True):
            out[index] = np.asarray(S) * weight
    return out


def mitsuba_xyz_scale(mi) -> float:
    """What Mitsuba's XYZ film is multiplied by for ours (Y in cd/m^2): it normalises by
    integral ybar dl over 360..830 nm, its CIE range, where ours has K_m."""
    return K_M_LM_PER_W * float(getattr(mi, "MI_CIE_Y_NORMALIZATION", 1 / 106.856895)) ** -1


def mitsuba_images(scene, spectra, spp_ladder, seeds=None):
    """(spp, seconds, XYZ (H, W, 3) with Y in cd/m^2) of Mitsuba's render at each spp of
    the ladder (its sampler seeded by ``seeds``, one per rung, default 0), the scene loaded
    and its kernels compiled once, outside the timing."""
    import drjit as dr
    import mitsuba as mi

    mi.set_variant(MITSUBA_VARIANT)
    scale = mitsuba_xyz_scale(mi)
    with tempfile.TemporaryDirectory(prefix="rig-mitsuba-") as folder:
        description = mitsuba_scene(scene, radiance_spectra(scene, spectra), Path(folder))
        loaded = mi.load_dict(description)
        warm = mi.render(loaded, spp=4)
        dr.eval(warm)
        for spp, seed in zip(spp_ladder, seeds or [0] * len(spp_ladder), strict=True):
            started = time.perf_counter()
            image = mi.render(loaded, spp=spp, seed=seed)
            XYZ = np.array(image, dtype=np.float64)
            seconds = time.perf_counter() - started
            yield spp, seconds, XYZ[..., :3] * scale


def mitsuba_peer() -> str:
    import mitsuba as mi

    return f"Mitsuba {mi.__version__} {MITSUBA_VARIANT} path"


def mitsuba_rows(scene, spectra, reference, mask, spp_ladder=MITSUBA_SPP) -> list[dict]:
    """Mitsuba's seconds and ΔE00 against our reference at each spp of the ladder."""
    rows = []
    for spp, seconds, XYZ in mitsuba_images(scene, spectra, spp_ladder):
        dE = delta_E00(XYZ, reference, mask)
        rows.append({"peer": mitsuba_peer(), "spp": spp, "seconds": seconds,
                     "mean_dE00": float(dE.mean()), "p95_dE00": float(np.percentile(dE, 95)),
                     "mean_Y_ratio": float(XYZ[..., 1][mask].mean()
                                           / reference[..., 1][mask].mean()),
                     "threads": os.cpu_count()})
    return rows


def table_agreement(spp: int = MITSUBA_AGREEMENT_SPP, rules=("linear", "cubic"),
                    qualities=("normal", "reference", "fine"), progress=print) -> dict:
    """The Cornell box with its 9 published points, against Mitsuba 3 (unlimited depth,
    ``spp``) given the points joined linearly at 1 nm, as Mitsuba's own ``irregular``
    spectrum joins them: our image with the points joined by each of ``rules`` at each of
    ``qualities`` (``reference``: :data:`rig.bench.render.REFERENCE`; ``fine``:
    :data:`FINE`). Mean ΔE00 per pixel and worst ΔE00 of the 8 x 8-pixel region means, the
    luminaire's pixels (those our samples saw, grown by one pixel for the edge's partly
    covered ones: :func:`grown`) and the regions touching them left out, Mitsuba's image as
    the white's reference.

    Mitsuba renders ``spp`` as two halves of different seeds, their mean the image compared:
    half against half, a region's ΔE00 is about twice the whole's own noise (the halves'
    errors add, each sqrt(2) the whole's), so half of it is Mitsuba's noise floor, the part
    of each ΔE00 below which no renderer can be told apart from it."""
    model = channel_model()
    scene = scene_at("cornell-box", 256, 256)
    linear = [m for m in scene.materials if m.table is not None
              and m.table.interpolation == "linear"]
    if len(linear) != len(scene.materials):
        raise ValueError("the Cornell box's materials are expected as linear tables")
    rows, mitsuba = [], None
    for rule in rules:
        joined = replace(scene, materials=tuple(
            replace(m, reflectance=m.table.on_grid(rule).values,
                    table=replace(m.table, interpolation=rule)) for m in scene.materials))
        for quality in qualities:
            progress(f"cornell-box: ours, tables joined {rule!r}, {quality}")
            settings = {"reference": REFERENCE, "fine": FINE}.get(quality) \
                or transport_settings(quality)
            started = time.perf_counter()
            solved = solve_transport(joined, settings)
            seconds = time.perf_counter() - started
            synthesis, ours, _ = _image(solved, model)
            mask = ~grown(solved.luminaire_pixels())
            if mitsuba is None:  # once: Mitsuba always gets the linear tables
                progress(f"cornell-box: Mitsuba 3 at {spp} spp in two seeded halves, "
                         "tables joined 'linear'")
                halves = list(mitsuba_images(scene, synthesis.spectra(PATTERN),
                                             (spp // 2, spp - spp // 2), seeds=(1, 2)))
                mitsuba_seconds = sum(h[1] for h in halves)
                mitsuba = (halves[0][2] + halves[1][2]) / 2
                floor = _agreement(halves[0][2], halves[1][2], mask)
            rows.append({"rule": rule, "quality": quality, "seconds": seconds,
                         **_agreement(ours, mitsuba, mask)})
    return {"scene": "cornell-box", "pattern": "R=600,G=1000,B=1000,Y=1000",
            "peer": mitsuba_peer(), "spp": spp, "peer_seconds": mitsuba_seconds,
            "peer_noise": {k: v / 2 for k, v in floor.items() if k.endswith("dE00")},
            "rows": rows}


def _agreement(ours, theirs, mask) -> dict:
    """Mean per-pixel ΔE00 and the 8 x 8 regions' worst and p95 ΔE00, with ``mask``'s
    whole regions only."""
    dE = delta_E00(ours, theirs, mask)
    dE_regions = delta_E00(region_means(ours, 8), region_means(theirs, 8),
                           whole_regions(mask, 8))
    return {"mean_dE00": float(dE.mean()), "worst_region_dE00": float(dE_regions.max()),
            "p95_region_dE00": float(np.percentile(dE_regions, 95)),
            "regions": int(dE_regions.size),
            "regions_over_half": int(np.sum(dE_regions > 0.5))}


def format_table_agreement(result: dict) -> str:
    noise = result["peer_noise"]
    lines = [f"{result['scene']}, pattern {result['pattern']}, 256 x 256: ours against "
             f"{result['peer']} at {result['spp']} spp ({result['peer_seconds']:.0f} s), "
             "its tables joined 'linear' at 1 nm",
             f"Mitsuba's own noise at {result['spp']} spp (half against half, over 2): "
             f"mean ΔE00 {noise['mean_dE00']:.2f}, 8x8 regions worst "
             f"{noise['worst_region_dE00']:.2f}, p95 {noise['p95_region_dE00']:.2f}"]
    for r in result["rows"]:
        lines.append(f"ours, tables {r['rule']:<8} {r['quality']:<10} {r['seconds']:>7.1f} s  "
                     f"mean ΔE00 {r['mean_dE00']:.2f}  8x8 regions: worst ΔE00 "
                     f"{r['worst_region_dE00']:.2f}, p95 {r['p95_region_dE00']:.2f}, "
                     f"{r['regions_over_half']} of {r['regions']} over 0.5")
    return "\n".join(lines)


def radiance_rows(name, scene, spectra, ours_seconds, ours_lx) -> list[dict]:
    """rtrace -I at the sensors (9 bands in 3 runs, the cross-check's options)."""
    import pyradiance

    from sim.render.radiance import scene_to_radiance, sensor_rays

    base = Path(pyradiance.__file__).parent
    env = dict(os.environ, RAYPATH=f".:{base / 'lib'}",
               PATH=f"{base / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}")
    options = ["-h-", "-I+", "-ov", "-ab", "30", "-ad", "4096", "-aa", "0", "-lw", "1e-5",
               "-lr", "-12", "-dj", "0.7", "-ds", "0.02", "-dt", "0", "-dc", "1",
               "-n", str(os.cpu_count() or 1)]
    started = time.perf_counter()
    total = 0.0
    with tempfile.TemporaryDirectory(prefix="rig-radiance-") as folder:
        for i, text in enumerate(scene_to_radiance(scene, spectra, bands=9)):
            rad, octree = Path(folder) / f"scene{i}.rad", Path(folder) / f"scene{i}.oct"
            rad.write_text(text)
            with octree.open("wb") as out:
                subprocess.run(["oconv", str(rad)], stdout=out, env=env, check=True)
            result = subprocess.run(["rtrace", *options, str(octree)], env=env, check=True,
                                    input=sensor_rays(scene).encode(), capture_output=True)
            total = total + np.array(result.stdout.split(), float).reshape(-1, 3).sum(axis=1)
    seconds = time.perf_counter() - started
    lx = K_M_LM_PER_W * total
    return [{"scene": name, "peer": f"Radiance (pyradiance {pyradiance.__version__}) rtrace -I",
             "seconds": seconds, "ours_seconds": ours_seconds,
             "largest_difference": float(np.max(np.abs(ours_lx / lx - 1)))}]


SCALED_ROOM = "lab-room-1.3M"
"""The scaled room's row name: the lab room with one furniture mesh of 1,310,720 triangles."""


def _peer_scenes(scale: bool):
    from rig.bench.scale import scaled_room

    yield "cornell-box", scene_at("cornell-box", 256, 256)
    yield "lab-room", scene_at("lab-room", 256, 256)
    if scale:
        yield SCALED_ROOM, scaled_room(8, 256, 256)


def run_peers(quality: str = "fast", spp_ladder=MITSUBA_SPP, progress=print,
              scale: bool = True) -> dict:
    """Our renderer, Mitsuba and Radiance on the same scenes, in one run (with ``scale``
    the scaled room too, ours and Mitsuba)."""
    model = channel_model()
    result = {"pattern": "R=600,G=1000,B=1000,Y=1000", "size": 256, "ours": [],
              "mitsuba": [], "radiance": [], "missing": []}
    for name, scene in _peer_scenes(scale):
        progress(f"{name}: our reference")
        ref = solve_transport(scene, REFERENCE)
        synthesis, reference, mask = _image(ref, model)
        spectra = synthesis.spectra(PATTERN)
        progress(f"{name}: ours ({quality})")
        started = time.perf_counter()
        solved = solve_transport(scene, transport_settings(quality))
        seconds = time.perf_counter() - started
        ours = ChannelSynthesis(solved, model)
        dE = delta_E00(ours.image_XYZ_exact(PATTERN), reference, mask)
        result["ours"].append({"scene": name, "quality": quality, "seconds": seconds,
                               "mean_dE00": float(dE.mean()),
                               "p95_dE00": float(np.percentile(dE, 95))})
        sensors_settings = transport_settings(quality, image=False)
        started = time.perf_counter()
        sensors = solve_transport(scene, sensors_settings)
        sensor_seconds = time.perf_counter() - started
        ours_lx = ChannelSynthesis(sensors, model).sensor_XYZ(PATTERN)[0, :, 1]
        try:
            if name != SCALED_ROOM:
                progress(f"{name}: Radiance")
                result["radiance"] += radiance_rows(name, scene, spectra, sensor_seconds,
                                                    ours_lx)
        except ImportError as error:
            result["missing"].append(f"Radiance (pyradiance): {error}")
        try:
            progress(f"{name}: Mitsuba 3 at {', '.join(map(str, spp_ladder))} spp")
            rows = mitsuba_rows(scene, spectra, reference, mask, spp_ladder)
            for r in rows:
                r["scene"] = name
            result["mitsuba"] += rows
        except (ImportError, RuntimeError) as error:  # absent, or no LLVM backend
            result["missing"].append(f"Mitsuba 3 ({MITSUBA_VARIANT}): {error}; "
                                     "make bench-peers installs it and libllvm19")
            break
    result["ratio"] = _ratio(result)
    result["ratios"] = {name: _ratio(result, name)
                        for name in ("cornell-box", "lab-room", SCALED_ROOM)}
    return result


def _ratio(result, scene: str = "cornell-box") -> dict | None:
    """Mitsuba's seconds to mean ΔE00 1.0 (interpolated on log spp, noise falling as
    1/sqrt(spp)) over ours to reach it, on ``scene`` (the issue's target: the Cornell box)."""
    rows = [r for r in result["mitsuba"] if r["scene"] == scene]
    ours = [r for r in result["ours"] if r["scene"] == scene]
    if not rows or not ours:
        return None
    spp = np.array([r["spp"] for r in rows], float)
    dE = np.array([r["mean_dE00"] for r in rows])
    seconds = np.array([r["seconds"] for r in rows])
    per_spp = float(np.median(seconds / spp))
    below = np.flatnonzero(dE <= 1.0)
    if below.size:
        k = int(below[0])
        if k == 0:
            needed = spp[0]
        else:  # log-log interpolation between the rungs around 1.0
            slope = np.log(dE[k] / dE[k - 1]) / np.log(spp[k] / spp[k - 1])
            needed = float(spp[k - 1] * (1.0 / dE[k - 1]) ** (1.0 / slope))
        how = "interpolated"
    else:  # extrapolated with dE ~ spp^-1/2 from the last rung
        needed = float(spp[-1] * dE[-1] ** 2)
        how = "extrapolated as spp^-1/2"
    mitsuba_seconds = needed * per_spp
    return {"mitsuba_spp_for_1": needed, "how": how, "mitsuba_seconds_for_1": mitsuba_seconds,
            "ours_seconds": ours[0]["seconds"], "ours_mean_dE00": ours[0]["mean_dE00"],
            "speedup": mitsuba_seconds / ours[0]["seconds"]}


def format_peers(result: dict) -> str:
    lines = [f"pattern {result['pattern']}, images 256 x 256; ΔE00 against our reference", ""]
    for r in result["ours"]:
        lines.append(f"ours      {r['scene']:<12} {r['quality']:<7} {r['seconds']:>7.2f} s  "
                     f"mean ΔE00 {r['mean_dE00']:.3f}  p95 {r['p95_dE00']:.2f}")
    for r in result["mitsuba"]:
        lines.append(f"{r['peer']:<40} {r['scene']:<12} {r['spp']:>5} spp "
                     f"{r['seconds']:>7.2f} s  mean ΔE00 "
                     f"{r['mean_dE00']:.3f}  p95 {r['p95_dE00']:.2f}  Y ratio "
                     f"{r['mean_Y_ratio']:.3f}")
    for r in result["radiance"]:
        lines.append(f"{r['peer']:<40} {r['scene']:<12} {r['seconds']:>7.2f} s (ours "
                     f"{r['ours_seconds']:.2f} s), sensors differ by "
                     f"{r['largest_difference']:.2%}")
    for scene, ratio in (result.get("ratios") or {"cornell-box": result.get("ratio")}).items():
        if ratio:
            lines += ["", f"{scene} to mean ΔE00 1.0: Mitsuba {ratio['mitsuba_spp_for_1']:.0f} "
                      f"spp ({ratio['how']}), {ratio['mitsuba_seconds_for_1']:.1f} s; ours "
                      f"{ratio['ours_seconds']:.2f} s (ΔE00 {ratio['ours_mean_dE00']:.2f}): "
                      f"{ratio['speedup']:.1f}x"]
    for m in result["missing"]:
        lines.append(f"missing: {m}")
    return "\n".join(lines)
