"""``rig bench render --scale``: the lab room with one furniture mesh of 10^4 to 10^6
triangles, against its coarse twin (docs/benchmarks.md).

The furniture is an icosphere (:func:`sim.render.meshing.icosphere`) of the same
centre and radius at each size, so every size shows the same shape: 5,120 triangles
(the coarse twin), then 20,480, 81,920 and 1,310,720. Each size is solved at one
quality in a fresh process (its peak memory its own, read from ``VmHWM`` in
``/proc/self/status``), 256 x 192, and reports:

- the seconds of the compile (triangles, clusters, Embree's BVH) and of the solve;
- peak memory, and how it splits: geometry (the per-triangle arrays the solve keeps),
  Embree's scene (the resident memory its build added), patches (the per-patch and
  cluster arrays), form factors (the sparse matrix and its float32 copy) and fragments
  (the solved transport's per-pixel coefficients);
- the agreement with the twin: ΔE00 of the means of 8 x 8-pixel regions (luminaire
  pixels left out) and the largest relative difference of the sensors' illuminance.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

SUBDIVISIONS = (4, 5, 6, 8)
"""Icosphere subdivisions: 20 * 4**n triangles, 5,120 (the twin) to 1,310,720."""
TWIN = 4
FURNITURE_CENTER_M = (-0.9, 0.45, -0.4)
FURNITURE_RADIUS_M = 0.45
FURNITURE_MATERIAL = "oak"
REGION_PX = 8


def scaled_room(subdivisions: int, width: int = 256, height: int = 192):
    """The lab room (``fixtures/scenes/lab-room.toml``) with one closed furniture mesh,
    an icosphere of ``20 * 4**subdivisions`` triangles."""
    from rig.bench.render import scene_at
    from sim.render.meshing import icosphere
    from sim.render.scene import Surface

    scene = scene_at("lab-room", width, height)
    material = [m.name for m in scene.materials].index(FURNITURE_MATERIAL)
    vertices, faces = icosphere(int(subdivisions))
    triangles = vertices[faces] * FURNITURE_RADIUS_M + np.asarray(FURNITURE_CENTER_M)
    # an icosphere is closed and wound outward: one-sided, as meshing.mesh would find it
    furniture = Surface("furniture", triangles, material, one_sided=True)
    return replace(scene, name=f"{scene.name}-furniture-{triangles.shape[0]}",
                   surfaces=tuple(scene.surfaces) + (furniture,))


def _status_kb(field: str) -> int:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    return 0


def _nbytes(*arrays) -> int:
    return int(sum(a.nbytes for a in arrays if isinstance(a, np.ndarray)))


def measure_one(subdivisions: int, quality: str, repeats: int, out_path: str) -> dict:
    """Solve one size (in this process: call it in a fresh one); write its image and
    sensors to ``out_path`` (.npz) and return its numbers."""
    from rig.bench.render import PATTERN, _image, channel_model
    from sim.render import solve_transport, transport_settings
    from sim.render.geometry import compile_scene

    model = channel_model()
    scene = scaled_room(subdivisions)
    settings = transport_settings(quality)
    rss_scene = _status_kb("VmRSS")
    started, cpu = time.perf_counter(), time.process_time()
    geometry = compile_scene(scene, settings.patch_size_m, settings.threads,
                             settings.patches_per_extent)
    compile_s, compile_cpu_s = time.perf_counter() - started, time.process_time() - cpu
    rss_geometry = _status_kb("VmRSS")
    solve_s = solve_cpu_s = np.inf
    for _ in range(max(1, repeats)):
        started, cpu = time.perf_counter(), time.process_time()
        solved = solve_transport(scene, settings, geometry=geometry)
        solve_s = min(solve_s, time.perf_counter() - started)
        solve_cpu_s = min(solve_cpu_s, time.process_time() - cpu)
    synthesis, XYZ, mask = _image(solved, model)
    sensors = synthesis.sensor_XYZ(PATTERN)[0, :, 1]
    np.savez(out_path, XYZ=XYZ, mask=mask, sensors=sensors)
    g = geometry
    geometry_bytes = _nbytes(g.triangles, g.normals, g.areas, g.material, g.one_sided,
                             g.emitter, g.front_patch, g.back_patch, g.side_patches)
    patch_bytes = _nbytes(g.patch_triangle, g.patch_sign, g.patch_group, g.patch_area,
                          g.group_start, g.member_triangle, g.member_cdf, g.member_keys)
    fragment_bytes = sum(_nbytes(c.fragment_pixel, c.fragment_material, c.fragment_coef,
                                 c.emission, c.sensor_coef) for c in solved.components)
    # what the compile left resident beyond the arrays it made (side_patches and
    # member_keys come later, in the solve): Embree's copy of the triangles and its BVH
    made = geometry_bytes - _nbytes(g.side_patches) + patch_bytes - _nbytes(g.member_keys)
    embree_kb = max(0, rss_geometry - rss_scene) - made // 1024
    return {"subdivisions": subdivisions, "triangles": int(scene.surfaces[-1].triangles.shape[0]),
            "traced_triangles": int(g.triangles.shape[0]), "patches": int(g.patch_count),
            "clusters": int((g.patch_members > 1).sum()), "quality": quality,
            "compile_s": compile_s, "solve_s": solve_s, "total_s": compile_s + solve_s,
            "compile_cpu_s": compile_cpu_s, "solve_cpu_s": solve_cpu_s,
            "total_cpu_s": compile_cpu_s + solve_cpu_s,
            "peak_mb": _status_kb("VmHWM") / 1024, "scene_mb": rss_scene / 1024,
            "geometry_mb": geometry_bytes / 2**20, "embree_mb": max(0, embree_kb) / 1024,
            "patches_mb": patch_bytes / 2**20,
            "form_factors_mb": solved.stats.get("form_factor_bytes", 0) / 2**20,
            "fragments_mb": fragment_bytes / 2**20, "rays": solved.stats["rays"]}


def region_means(XYZ: np.ndarray, mask: np.ndarray, size: int = REGION_PX):
    """Means of ``size`` x ``size``-pixel regions of an (H, W, 3) image, and which regions
    have every pixel in ``mask`` (H, W)."""
    h, w = XYZ.shape[0] // size, XYZ.shape[1] // size
    blocks = XYZ[:h * size, :w * size].reshape(h, size, w, size, 3).mean(axis=(1, 3))
    whole = mask[:h * size, :w * size].reshape(h, size, w, size).all(axis=(1, 3))
    return blocks, whole


def agreement(fine: dict, twin: dict) -> dict:
    """8 x 8-region ΔE00 (white D65 at the twin's 99th percentile Y) and sensor
    differences of one size against its twin."""
    from rig.bench.render import delta_E00

    a, mask_a = region_means(fine["XYZ"], fine["mask"] & twin["mask"])
    b, _ = region_means(twin["XYZ"], twin["mask"])
    dE = delta_E00(a, b, mask_a)
    return {"region_dE00_max": float(dE.max()), "region_dE00_mean": float(dE.mean()),
            "sensor_difference": float(np.max(np.abs(fine["sensors"] / twin["sensors"] - 1)))}


def run_scale(quality: str = "normal", subdivisions=SUBDIVISIONS, repeats: int = 2,
              progress=print) -> dict:
    """Every size in its own process, then each against the twin."""
    rows, images = [], {}
    with tempfile.TemporaryDirectory(prefix="rig-scale-") as folder:
        for n in sorted(set(subdivisions) | {TWIN}):
            progress(f"scale: {20 * 4 ** n:,} triangles at {quality}")
            path = str(Path(folder) / f"s{n}.npz")
            code = ("import json, sys; from rig.bench.scale import measure_one; "
                    f"print(json.dumps(measure_one({n}, {quality!r}, {repeats}, {path!r})))")
            done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                  env=dict(os.environ), check=False)
            if done.returncode != 0:
                raise RuntimeError(f"the scale bench at {20 * 4 ** n} triangles failed:\n"
                                   f"{done.stderr.strip()[-2000:]}")
            rows.append(json.loads(done.stdout.strip().splitlines()[-1]))
            with np.load(path) as data:
                images[n] = {k: data[k] for k in data.files}
    twin = next(r for r in rows if r["subdivisions"] == TWIN)
    for r in rows:
        r.update(agreement(images[r["subdivisions"]], images[TWIN]))
        r["time_vs_twin"] = r["total_s"] / twin["total_s"]
        r["cpu_vs_twin"] = r["total_cpu_s"] / twin["total_cpu_s"]
    return {"quality": quality, "size": "256 x 192", "furniture": {
        "center_m": FURNITURE_CENTER_M, "radius_m": FURNITURE_RADIUS_M,
        "material": FURNITURE_MATERIAL}, "rows": rows}


def format_scale(result: dict) -> str:
    lines = [f"lab room with one furniture icosphere, {result['size']}, {result['quality']}; "
             "each size in its own process", "",
             f"{'triangles':>10}{'patches':>8}{'compile':>8}{'solve':>7}{'x twin':>7}"
             f"{'cpu s':>7}{'x twin':>7}"
             f"{'peak MB':>8}{'scene':>7}{'geom':>6}{'embree':>7}{'patch':>6}{'F':>6}"
             f"{'frags':>6}{'region ΔE00':>12}{'mean':>6}{'sensors':>8}"]
    for r in result["rows"]:
        lines.append(
            f"{r['triangles']:>10,}{r['patches']:>8}{r['compile_s']:>8.2f}{r['solve_s']:>7.2f}"
            f"{r['time_vs_twin']:>7.2f}{r['total_cpu_s']:>7.2f}{r['cpu_vs_twin']:>7.2f}"
            f"{r['peak_mb']:>8.0f}{r['scene_mb']:>7.0f}"
            f"{r['geometry_mb']:>6.0f}{r['embree_mb']:>7.0f}{r['patches_mb']:>6.1f}"
            f"{r['form_factors_mb']:>6.1f}{r['fragments_mb']:>6.1f}"
            f"{r['region_dE00_max']:>12.3f}{r['region_dE00_mean']:>6.3f}"
            f"{r['sensor_difference']:>8.2%}")
    lines += ["", "x twin: (compile + solve) over the 5,120-triangle twin's, in wall seconds "
              "and in CPU seconds (all threads; what a busy machine does not inflate); "
              "peak MB: the "
              "process's VmHWM; scene: resident after the scene was built (interpreter, "
              "libraries, the scene's own triangles); geom: the per-triangle arrays kept; "
              "embree: resident memory the compile added beyond them; patch: per-patch and "
              "cluster arrays; F: form factors (float64 and float32); frags: the solved "
              "transport; region ΔE00: 8 x 8-pixel region means against the twin (worst, "
              "mean); sensors: largest relative illuminance difference"]
    return "\n".join(lines)
