"""``rig bench render``: the renderer's run time against error (docs/benchmarks.md).

On the Cornell box and the lab room (``fixtures/scenes``) at 256 x 256, lit by
one pattern of the synthetic RGBY luminaire (:data:`sim.instruments.luminaire.DEFAULT_LUMINAIRE`):

- the **reference**: radiosity at settings far above ``high``; shown
  converged by the path tracer (1 nm, unbiased), compared on 2 x 2 block
  means at 64 x 64 to average the tracer's noise;
- the **ladder**: ``draft``, ``normal``, ``high``: solve seconds, mean and p95
  ΔE00 of the image against the reference, the largest sensor illuminance
  error, time per further pattern image, 10^4 patterns' sensor readings, and
  rays per second: of the whole solve, inside the tracer, and of embreex
  alone replaying the same rays on the same threads;
- the **bands**: ΔE00 of 10 to 100 bands against 1 nm (401 bands) on the
  same rays;
- the **skips** of issue item 8, each with its speed-up and its error.

ΔE00 is taken against one white, D65 at the reference image's 99th
percentile luminance, over every pixel that sees no luminaire.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from sim.colour.difference import PercentileWhite, image_delta_E00
from sim.instruments.channel_model import ChannelModel
from sim.instruments.luminaire import DEFAULT_LUMINAIRE
from sim.render import solve_transport, transport_settings
from sim.synthesis.channels import ChannelSynthesis

SCENES = Path(__file__).resolve().parents[2] / "fixtures" / "scenes"
TIMING_REPEATS = 3
"""Solves timed per row (same seed, same rays); the shortest is reported: on a shared
machine the spread between runs is larger than most of the effects measured."""
PATTERN = np.array([600, 1000, 1000, 1000])
REFERENCE = transport_settings("high", spp=32, gather_rays=64, shadow_rays=16,
                               form_factor_rays=1024, patches_per_extent=48, bands=40,
                               bounce_tolerance=1e-5)
"""Far above ``high``: 2048 gather and 512 shadow rays per pixel (high: 512 and 256)."""


def channel_model() -> ChannelModel:
    return ChannelModel(DEFAULT_LUMINAIRE.characterisation(np.arange(0, 1001)))


def scene_at(name: str, width: int, height: int):
    from rig.config.scenes import load_scene

    scene = load_scene(SCENES / f"{name}.toml")
    return replace(scene, camera=replace(scene.camera, width=width, height=height))


def delta_E00(XYZ, reference, mask) -> np.ndarray:
    """ΔE00 per pixel of ``mask``, white D65 at the reference's 99th-percentile luminance."""
    return image_delta_E00(XYZ[mask], reference[mask], PercentileWhite(99.0))


def _regions(x, size: int) -> np.ndarray:
    """``x`` (H, W, ...) as (H // size, size, W // size, size, ...) regions (the edge's
    partial regions dropped)."""
    h, w = x.shape[0] // size, x.shape[1] // size
    return x[:size * h, :size * w].reshape(h, size, w, size, *x.shape[2:])


def region_means(x, size: int) -> np.ndarray:
    """Means of ``x`` (H, W, ...) over ``size`` x ``size``-pixel regions."""
    return _regions(x, size).mean(axis=(1, 3))


def whole_regions(mask, size: int) -> np.ndarray:
    """Whether each ``size`` x ``size``-pixel region lies wholly in ``mask`` (H, W)."""
    return _regions(mask, size).all(axis=(1, 3))


def grown(pixels, by: int = 1) -> np.ndarray:
    """(H, W) bool ``pixels`` grown by ``by`` pixels into their 8 neighbours: a luminaire's
    pixels with every pixel its edge may cover in part (one our few samples per pixel can all
    miss and a peer's thousands do not)."""
    out = np.asarray(pixels, bool).copy()
    for _ in range(by):
        padded = np.pad(out, 1)
        out = np.zeros_like(out)
        for dy in (0, 1, 2):
            for dx in (0, 1, 2):
                out |= padded[dy:dy + out.shape[0], dx:dx + out.shape[1]]
    return out


def _image(solved, model):
    synthesis = ChannelSynthesis(solved, model)
    XYZ = synthesis.image_XYZ_exact(PATTERN)  # errors measured on the 1 nm synthesis
    return synthesis, XYZ, ~solved.luminaire_pixels()


def _png_ms(XYZ, emitters) -> float:
    """Milliseconds to map one XYZ image to sRGB and encode it as PNG, as ``rig render``
    writes it (apart from the synthesis: a pattern's image needs no file)."""
    import io

    from PIL import Image

    from rig.io.images import XYZ_to_display, default_exposure

    started = time.perf_counter()
    srgb = XYZ_to_display(XYZ, default_exposure(XYZ, emitters))
    Image.fromarray(np.round(srgb * 255).astype(np.uint8)).save(io.BytesIO(), "PNG")
    return (time.perf_counter() - started) * 1e3


def replay_embreex(triangles, record, threads: int) -> float:
    """Seconds embreex alone takes for the recorded queries, split as the tracer splits."""
    from concurrent.futures import ThreadPoolExecutor

    from embreex import mesh_construction, rtcore_scene

    scene = rtcore_scene.EmbreeScene()
    mesh_construction.TriangleMesh(scene, np.ascontiguousarray(triangles, np.float32))
    scene.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32))
    total = 0.0
    with ThreadPoolExecutor(threads) as pool:
        for kind, o, d, tmax, _ in record:
            bounds = np.linspace(0, o.shape[0], threads + 1).astype(int)
            parts = [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]

            def work(part, kind=kind, o=o, d=d, tmax=tmax):
                dists = None if tmax is None else tmax[part].copy()
                if kind == "OCCLUDED":
                    scene.run(o[part], d[part], dists=dists, query="OCCLUDED")
                else:
                    scene.run(o[part], d[part], dists=dists, output=1)

            started = time.perf_counter()
            if o.shape[0] < 8192 or threads == 1:
                work(slice(0, o.shape[0]))
            else:
                list(pool.map(work, parts))
            total += time.perf_counter() - started
    return total


def ladder_row(name, quality, settings, scene, model, reference, ref_mask, ref_sensors):
    from sim.render.geometry import compile_scene

    geometry = compile_scene(scene, settings.patch_size_m, settings.threads,
                             settings.patches_per_extent)
    geometry.tracer.record = []
    started = time.perf_counter()
    solved = solve_transport(scene, settings, geometry=geometry)
    seconds = time.perf_counter() - started
    record = geometry.tracer.record
    geometry.tracer.record = None
    for _ in range(TIMING_REPEATS - 1):  # the same rays again: the best time is kept
        started = time.perf_counter()
        solve_transport(scene, settings, geometry=geometry)
        seconds = min(seconds, time.perf_counter() - started)
    synthesis, XYZ, mask = _image(solved, model)
    dE = delta_E00(XYZ, reference, mask & ref_mask)
    sensors = synthesis.sensor_XYZ(PATTERN)[0, :, 1]
    sensor_error = float(np.max(np.abs(sensors / ref_sensors - 1)))
    repeats = 50
    levels = np.random.default_rng(1).integers(0, 1001, (repeats, 4))
    t0 = time.perf_counter()
    synthesis = ChannelSynthesis(solved, model)
    synthesis.image_basis()
    basis_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for pattern in levels:
        synthesis.image_XYZ(pattern)
    per_image_ms = (time.perf_counter() - t0) / repeats * 1e3
    t0 = time.perf_counter()
    for pattern in levels[:5]:
        synthesis.image_XYZ_exact(pattern)
    exact_image_ms = (time.perf_counter() - t0) / 5 * 1e3
    basis_error = max(float(np.abs(synthesis.image_XYZ(p) - synthesis.image_XYZ_exact(p)).max()
                            / np.abs(synthesis.image_XYZ_exact(p)).max()) for p in levels[:5])
    png_ms = _png_ms(XYZ, ~mask)
    grid = np.stack(np.meshgrid(*[np.arange(100, 1001, 100)] * 4, indexing="ij"),
                    -1).reshape(-1, 4)
    synthesis.sensor_XYZ(grid[:10])  # build the per-level tables once
    t0 = time.perf_counter()
    synthesis.sensor_XYZ(grid)
    sensors_10k_s = time.perf_counter() - t0
    recorded_rays = sum(r[1].shape[0] for r in record)
    wrapper_s = sum(r[4] for r in record)
    alone_s = min(replay_embreex(geometry.triangles, record, geometry.tracer.threads)
                  for _ in range(TIMING_REPEATS))
    return {
        "scene": name, "quality": quality, "method": settings.method, "seconds": seconds,
        "mean_dE00": float(dE.mean()), "p95_dE00": float(np.percentile(dE, 95)),
        "sensor_error": sensor_error, "pattern_image_ms": per_image_ms,
        "pattern_image_exact_ms": exact_image_ms, "image_basis_s": basis_s,
        "image_basis_ranks": synthesis.image_basis()["ranks"],
        "image_basis_error": basis_error, "png_encoding_ms": png_ms,
        "sensors_10k_patterns_s": sensors_10k_s, "rays": solved.stats["rays"],
        "rays_per_s_solve": solved.stats["rays"] / seconds,
        "rays_per_s_tracer": recorded_rays / wrapper_s if wrapper_s else None,
        "rays_per_s_embreex": recorded_rays / alone_s if alone_s else None,
        "tracer_vs_embreex": alone_s / wrapper_s if wrapper_s else None,
        "solve_vs_embreex": (solved.stats["rays"] / seconds) / (recorded_rays / alone_s)
        if alone_s else None,
        "patches": solved.stats.get("patches"),
    }


def executor_row(name, quality, settings, scene, model):
    """The same solve through the compiled kernel and through embreex and numpy alone
    (``sim.render.kernel``): seconds, and how far the two images differ."""
    from sim.render.geometry import compile_scene
    from sim.render.raytrace import RayTracer

    geometry = compile_scene(scene, settings.patch_size_m, settings.threads,
                             settings.patches_per_extent)
    plain = replace(geometry, tracer=RayTracer(geometry.triangles, geometry.tracer.threads,
                                               use_kernel=False))
    seconds, images = {}, {}
    for label, compiled in (("kernel", geometry), ("embreex", plain)):
        best = None
        for _ in range(TIMING_REPEATS):
            started = time.perf_counter()
            solved = solve_transport(scene, settings, geometry=compiled)
            best = min(best or np.inf, time.perf_counter() - started)
        seconds[label] = best
        images[label], mask = _image(solved, model)[1:]
    dE = delta_E00(images["kernel"], images["embreex"], mask)
    return {"scene": name, "quality": quality, "kernel_tracer": geometry.tracer.executor,
            "kernel_s": seconds["kernel"], "embreex_s": seconds["embreex"],
            "speedup": seconds["embreex"] / seconds["kernel"],
            "max_dE00_between": float(dE.max())}


def band_rows(name, scene, model, quick: bool):
    settings = transport_settings("draft", spp=1, gather_rays=16)
    images = {}
    for bands in (10, 20, 40, 100, 401):
        solved = solve_transport(scene, replace(settings, bands=bands))
        images[bands], mask = _image(solved, model)[1:]
        if quick and bands == 40:
            images[401] = None
    rows = []
    reference = images[401]
    for bands in (10, 20, 40, 100):
        if reference is None or bands not in images:
            continue
        dE = delta_E00(images[bands], reference, mask)
        rows.append({"scene": name, "bands": bands, "mean_dE00": float(dE.mean()),
                     "max_dE00": float(dE.max())})
    return rows


def skip_rows(name, scene, model, reference, ref_mask, ref_sensors):
    base = transport_settings("normal")
    rows = []

    def timed(settings, **kw):
        best = None
        for _ in range(TIMING_REPEATS):
            started = time.perf_counter()
            solved = solve_transport(scene, settings, **kw)
            seconds = time.perf_counter() - started
            best = seconds if best is None else min(best, seconds)
        return solved, best

    full, t_full = timed(base)
    synthesis, XYZ, mask = _image(full, model)
    red = np.array([1000, 0, 0, 0])
    red_full = ChannelSynthesis(full, model).image_XYZ_exact(red)
    # channels at level 0: only the red channel's bands matter
    skipped, t_skip = timed(replace(base, band_tolerance=1e-3),
                            channel_spectra=model.table[0, 1000][None, :])
    red_skip = ChannelSynthesis(skipped, model).image_XYZ_exact(red)
    dE = delta_E00(red_skip, red_full, mask)
    rows.append({"scene": name, "skip": "channels at 0 (pattern R only): negligible bands "
                 f"dropped, {skipped.stats['bands_kept']}/{base.bands} kept",
                 "speedup": t_full / t_skip, "error": f"mean ΔE00 {dE.mean():.3f}, "
                 f"bound {skipped.stats['band_error_bound']:.1e} relative"})
    loose, t_loose = timed(replace(base, bounce_tolerance=1e-2))
    XYZ_loose = ChannelSynthesis(loose, model).image_XYZ_exact(PATTERN)
    dE = delta_E00(XYZ_loose, XYZ, mask)
    rows.append({"scene": name, "skip": "bounces stopped at 1e-2 instead of 1e-4 throughput "
                 f"({loose.stats['iterations'][0]} vs {full.stats['iterations'][0]} "
                 "iterations)", "speedup": t_full / t_loose,
                 "error": f"mean ΔE00 {dE.mean():.3f} against 1e-4"})
    sensors_only, t_sensors = timed(replace(base, image=False))
    a = ChannelSynthesis(sensors_only, model).sensor_XYZ(PATTERN)[0, :, 1]
    b = ChannelSynthesis(full, model).sensor_XYZ(PATTERN)[0, :, 1]
    rows.append({"scene": name, "skip": "sensors only: no image", "speedup": t_full / t_sensors,
                 "error": f"sensors differ by {np.max(np.abs(a / b - 1)):.1e} (the sensors "
                 "draw their own rays, the same with or without an image)"})
    st = full.stats
    unreachable = (st["background"] + st["black"]) / st["samples"]
    rows.append({"scene": name, "skip": "pixels nothing reaches (background, luminaire, "
                 "black sides): no shadow or gather ray", "speedup": None,
                 "error": f"exact (0); {unreachable:.1%} of camera samples skipped"})
    return rows


def convergence_row(name, scene128, model):
    """Radiosity reference against the path tracer, 2 x 2 block means at 128 x 128."""
    rad = solve_transport(scene128, REFERENCE)
    started = time.perf_counter()
    path = solve_transport(scene128, transport_settings("high", method="pathtrace", spp=16,
                                                        gather_rays=32, shadow_rays=16))
    seconds = time.perf_counter() - started
    _, A, mask = _image(rad, model)
    _, B, _ = _image(path, model)
    dE = delta_E00(region_means(A, 2), region_means(B, 2), whole_regions(mask, 2))
    sa = ChannelSynthesis(rad, model).sensor_XYZ(PATTERN)[0, :, 1]
    sb = ChannelSynthesis(path, model).sensor_XYZ(PATTERN)[0, :, 1]
    return {"scene": name, "mean_dE00": float(dE.mean()), "p95_dE00": float(np.percentile(dE, 95)),
            "sensor_difference": float(np.max(np.abs(sa / sb - 1))), "pathtrace_seconds": seconds}


def run_benchmark(quick: bool = False, progress=print) -> dict:
    model = channel_model()
    size = 64 if quick else 256
    from sim.render.kernel import kernel_status

    result = {"pattern": "R=600,G=1000,B=1000,Y=1000", "size": size, "tracer": kernel_status(),
              "ladder": [], "executors": [], "bands": [], "skips": [], "convergence": []}
    for name in ("cornell-box", "lab-room"):
        scene = scene_at(name, size, size)
        progress(f"{name}: reference")
        reference_settings = replace(REFERENCE, spp=4) if quick else REFERENCE
        started = time.perf_counter()
        ref = solve_transport(scene, reference_settings)
        ref_seconds = time.perf_counter() - started
        synthesis, reference, ref_mask = _image(ref, model)
        ref_sensors = synthesis.sensor_XYZ(PATTERN)[0, :, 1]
        result.setdefault("reference_seconds", {})[name] = ref_seconds
        for quality in ("draft", "normal", "high"):
            progress(f"{name}: {quality}")
            result["ladder"].append(ladder_row(name, quality, transport_settings(quality),
                                               scene, model, reference, ref_mask, ref_sensors))
        progress(f"{name}: the kernel against embreex alone")
        result["executors"].append(executor_row(name, "normal", transport_settings("normal"),
                                                scene, model))
        progress(f"{name}: bands")
        result["bands"] += band_rows(name, scene_at(name, size // 2, size // 2), model, quick)
        progress(f"{name}: skips")
        result["skips"] += skip_rows(name, scene, model, reference, ref_mask, ref_sensors)
        if not quick:
            progress(f"{name}: path tracer against the reference")
            result["convergence"].append(convergence_row(name, scene_at(name, 64, 64), model))
    return result


def format_result(result: dict) -> str:
    lines = [f"pattern {result['pattern']}, images {result['size']} x {result['size']}; ΔE00 "
             "against the reference (white D65 at its 99th percentile Y)",
             f"tracer: {result['tracer']}", "",
             f"{'scene':<12}{'quality':<8}{'s':>7}{'mean ΔE00':>10}{'p95':>7}{'sensor':>8}"
             f"{'img ms':>8}{'1nm ms':>8}{'png ms':>8}{'10^4 s':>8}{'Mray/s':>8}"
             f"{'tracer':>8}{'embreex':>8}{'solve/e':>8}"]
    for r in result["ladder"]:
        lines.append(
            f"{r['scene']:<12}{r['quality']:<8}{r['seconds']:>7.2f}{r['mean_dE00']:>10.3f}"
            f"{r['p95_dE00']:>7.2f}{r['sensor_error']:>8.2%}{r['pattern_image_ms']:>8.2f}"
            f"{r['pattern_image_exact_ms']:>8.2f}{r['png_encoding_ms']:>8.1f}"
            f"{r['sensors_10k_patterns_s']:>8.3f}{r['rays_per_s_solve'] / 1e6:>8.2f}"
            f"{(r['rays_per_s_tracer'] or 0) / 1e6:>8.2f}"
            f"{(r['rays_per_s_embreex'] or 0) / 1e6:>8.2f}"
            f"{(r['solve_vs_embreex'] or 0):>8.0%}")
    lines += ["", "img ms: a further pattern from the per-channel basis images (ranks " + "; ".join(
        f"{r['scene']} {r['image_basis_ranks']}" for r in result["ladder"]
        if r["quality"] == "normal") + f"; largest relative difference to the 1 nm synthesis "
        f"{max(r['image_basis_error'] for r in result['ladder']):.1e}); 1nm ms: the same "
        "image formed from the pattern's spectrum; png ms: sRGB mapping and PNG encoding"]
    lines += ["", "the compiled kernel against embreex and numpy (same rays):"]
    for r in result["executors"]:
        lines.append(f"  {r['scene']:<12} {r['quality']}: {r['kernel_s']:.2f} s "
                     f"({r['kernel_tracer']}) against {r['embreex_s']:.2f} s: "
                     f"{r['speedup']:.2f}x; images differ by "
                     f"ΔE00 {r['max_dE00_between']:.1e} at most")
    lines += ["", "reference seconds: " + ", ".join(
        f"{k} {v:.1f}" for k, v in result.get("reference_seconds", {}).items())]
    if result["convergence"]:
        lines += ["", "reference against the path tracer (2 x 2 blocks, 64 x 64):"]
        for r in result["convergence"]:
            lines.append(f"  {r['scene']:<12} mean ΔE00 {r['mean_dE00']:.3f}, p95 "
                         f"{r['p95_dE00']:.2f}, sensors {r['sensor_difference']:.2%}")
    lines += ["", "bands against 1 nm (same rays):"]
    for r in result["bands"]:
        lines.append(f"  {r['scene']:<12} {r['bands']:>4} bands: mean ΔE00 {r['mean_dE00']:.3f}, "
                     f"max {r['max_dE00']:.3f}")
    lines += ["", "skips:"]
    for r in result["skips"]:
        speed = "-" if r["speedup"] is None else f"{r['speedup']:.2f}x"
        lines.append(f"  {r['scene']:<12} {r['skip']}: {speed}; {r['error']}")
    return "\n".join(lines)
