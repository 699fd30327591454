"""``rig bench patterns``: images of every pattern of the 10^4 grid (docs/benchmarks.md).

The lab room at 256 x 256 (``normal`` quality) lit by the synthetic RGBY luminaire
(:data:`sim.instruments.luminaire.DEFAULT_LUMINAIRE`), its patterns the study's grid (each channel
at 100, 200, ..., 1000). Timed as ``rig render --run --all`` does the work, through the
same functions: the transport solve, the per-channel basis images, then every
pattern's image made in batches and written as a PNG into a temporary folder (index
included). Reported with it:

- the error of the basis images against the image formed from each pattern's 1 nm
  spectrum (the study's two patterns, the dimmest and the brightest), relative to the
  image's largest value;
- the largest 8-bit difference of the fast sRGB encoder against the exact mapping;
- the process's peak resident memory before and after the images, so that one sees
  10^4 float images (7.9 GB at this size) were never held at once;
- batches of one pattern against batches of :data:`~rig.analysis.pattern_images.BATCH`,
  on a few hundred images without writing.
"""

from __future__ import annotations

import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from rig.analysis.pattern_images import STUDY_PATTERNS, Chosen, write_pattern_images
from rig.bench.colour import GRID_LEVELS, grid_patterns
from rig.bench.render import channel_model, scene_at
from rig.io.images import Srgb8Encoder, XYZ_to_display, default_exposure
from sim.render import solve_transport, transport_settings
from sim.synthesis.channels import ChannelSynthesis


def peak_memory_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: kB


def run_benchmark(size: int = 256, levels=GRID_LEVELS, progress=print, db=None,
                  characterization: int | None = None) -> dict:
    """With ``db`` and ``characterization``: that stored characterisation's channels (a
    measured or virtual-lab one has noise in every nanometre, so more basis images) in
    place of the synthetic luminaire."""
    scene = scene_at("lab-room", size, size)
    channels_text = "synthetic RGBY luminaire"
    if db is None:
        model = channel_model()
    else:
        from rig.analysis.rendering import channels_from_store, scene_channel_model

        channels = channels_from_store(db, characterization)
        model = scene_channel_model(scene, channels, "lab-room")
        channels_text = channels.label
    progress(f"lab-room {size} x {size}: solve")
    started = time.perf_counter()
    solved = solve_transport(scene, transport_settings("normal"))
    solve_s = time.perf_counter() - started
    synthesis = ChannelSynthesis(solved, model)
    started = time.perf_counter()
    basis = synthesis.image_basis()
    basis_s = time.perf_counter() - started
    patterns = grid_patterns(levels)
    full = synthesis.image(model.highest_level)
    exposure = default_exposure(full, solved.luminaire_pixels())

    checked = np.array([*STUDY_PATTERNS, patterns[0], patterns[-1]])
    basis_error = 0.0
    for p in checked:
        exact = synthesis.image_XYZ_exact(p)
        basis_error = max(basis_error, float(np.abs(synthesis.image(p) - exact).max()
                                             / np.abs(exact).max()))
    encoder = Srgb8Encoder(exposure)
    exact8 = np.round(XYZ_to_display(full, exposure) * 255).astype(np.int16)
    encoder_steps = int(np.abs(encoder(full).astype(np.int16) - exact8).max())

    sample = patterns[:: max(1, len(patterns) // 320)]
    started = time.perf_counter()
    for p in sample:
        synthesis.images(p[np.newaxis])
    one_ms = (time.perf_counter() - started) * 1e3 / len(sample)
    started = time.perf_counter()
    for start in range(0, len(sample), 16):
        synthesis.images(sample[start:start + 16])
    batch_ms = (time.perf_counter() - started) * 1e3 / len(sample)

    memory_before = peak_memory_mb()
    progress(f"{len(patterns)} images")
    chosen = [Chosen(tuple(int(v) for v in p), ["grid"]) for p in patterns]
    with tempfile.TemporaryDirectory() as tmp:
        started = time.perf_counter()
        written = write_pattern_images(synthesis, chosen, Path(tmp), exposure=exposure,
                                       metadata={"scene": "lab-room (benchmark)"}, exr=False,
                                       progress=None)
        images_s = time.perf_counter() - started
        png_bytes = sum(f.stat().st_size for f in Path(tmp).glob("*.png"))
    return {"scene": "lab-room", "channels": channels_text, "size": size, "patterns": len(patterns),
            "written": len(written.entries), "solve_s": solve_s, "basis_s": basis_s,
            "basis_ranks": basis["ranks"], "images_s": images_s,
            "images_per_s": len(written.entries) / images_s,
            "total_s": solve_s + basis_s + images_s,
            "basis_error": basis_error, "encoder_max_8bit_steps": encoder_steps,
            "one_by_one_ms": one_ms, "batched_ms": batch_ms,
            "png_mb": png_bytes / 1e6, "peak_memory_before_images_mb": memory_before,
            "peak_memory_mb": peak_memory_mb(),
            "float_images_if_held_gb": len(patterns) * size * size * 12 / 1e9}


def format_result(result: dict) -> str:
    return "\n".join([
        f"{result['scene']} at {result['size']} x {result['size']}, normal quality: "
        f"{result['written']} of {result['patterns']} pattern images written as PNG",
        f"  channels: {result['channels']}; basis images per channel {result['basis_ranks']}",
        f"  transport solve:                      {result['solve_s']:8.2f} s",
        f"  basis images:                         {result['basis_s']:8.2f} s",
        f"  images, PNG and index:                {result['images_s']:8.2f} s "
        f"({result['images_per_s']:.0f}/s, {result['png_mb']:.0f} MB of PNG)",
        f"  in all:                               {result['total_s']:8.2f} s",
        f"  one image: {result['one_by_one_ms']:.2f} ms alone, {result['batched_ms']:.2f} ms "
        "in a batch of 16 (synthesis only)",
        f"  basis images against the 1 nm spectrum: {result['basis_error']:.1e} of the "
        f"image's largest value; sRGB encoder within {result['encoder_max_8bit_steps']} "
        "8-bit step(s) of the exact mapping",
        f"  peak memory {result['peak_memory_before_images_mb']:.0f} MB before the images, "
        f"{result['peak_memory_mb']:.0f} MB after (all {result['patterns']} float images "
        f"would be {result['float_images_if_held_gb']:.1f} GB)",
    ])
