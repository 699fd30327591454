"""``rig bench fixtures``: the transport of many fixtures, each at its own levels.

The lab room (``rig/builtin/scenes/virtual-lab-room.toml``: 4 x 5 x 2.7 m, a desk, four
sensors, 256 x 192) with its ceiling downlight repeated on a 4 x 4 grid (16 luminaires
of its photometric file, absolute ``"channels"``), solved three ways:

- ``fixtures``: each luminaire its own fixture ``L1`` .. ``L16`` (16 components: the 16
  right-hand sides of one radiosity solve, one gather);
- ``shared``: the same 16 luminaires naming no fixture (one component: one pattern for
  all, as before issue 23);
- ``one``: the room as shipped, its one downlight.

Each case runs in a fresh process (so that one case's peak memory does not hide
another's): the best of ``repeats`` solves (wall and CPU seconds, and the radiosity
stage's share), the growth of the process's peak resident memory over the solves (above
the compiled scene), and the size of the transport's arrays. Then, from the saved
transports, with the synthetic RGBY luminaire
(:data:`sim.instruments.luminaire.DEFAULT_LUMINAIRE`) for every fixture: the time to make
the images a combination is formed from, and the median time of a further combination of
levels (random, seeded): its four sensors' XYZ and its 256 x 192 image, each fixture at its
own levels (:class:`~sim.synthesis.channels.FixtureSynthesis`: from the fragments'
coefficients, and from its stacked basis images as before) against one pattern
(:class:`~sim.synthesis.channels.ChannelSynthesis`) on the other two; with the error of
the combined image against the one formed from each component's 1 nm spectrum.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

GRID = 4
"""Luminaires per side of the ceiling grid."""
HEIGHT_M = 2.6
"""The downlights' height, as the room's own."""
CASES = ("fixtures", "shared", "one")


def lab_room():
    from rig.builtin import builtin_file
    from rig.config.scenes import load_scene

    return load_scene(str(builtin_file("scenes", "virtual-lab-room.toml")))


def grid_scene(case: str = "fixtures", grid: int = GRID):
    """The lab room with its downlight on a ``grid`` x ``grid`` ceiling grid (the cell
    centres of its ceiling), each luminaire its own fixture ``L1``.. (``case =
    "fixtures"``) or all sharing one pattern (``"shared"``); ``"one"``: the room as shipped."""
    scene = lab_room()
    if case == "one":
        return scene
    if case not in CASES:
        raise ValueError(f"case {case!r}: expected one of {', '.join(CASES)}")
    (lamp,) = scene.luminaires
    corners = scene.surfaces[0].triangles.reshape(-1, 3)
    low, high = corners.min(axis=0), corners.max(axis=0)
    xs = low[0] + (np.arange(grid) + 0.5) * (high[0] - low[0]) / grid
    zs = low[2] + (np.arange(grid) + 0.5) * (high[2] - low[2]) / grid
    luminaires = []
    for i, (x, z) in enumerate((x, z) for z in zs for x in xs):
        fixture = f"L{i + 1}" if case == "fixtures" else None
        luminaires.append(replace(lamp, name=f"downlight-{i + 1}",
                                  position=np.array([x, HEIGHT_M, z]),
                                  emission=replace(lamp.emission, fixture=fixture)))
    return replace(scene, name=f"{scene.name}-{grid * grid}-{case}",
                   luminaires=tuple(luminaires))


def peak_memory_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: kB


def transport_mb(solved) -> float:
    """The transport's arrays (the components share their fragments' pixels and materials)."""
    arrays = {id(a): a.nbytes for c in solved.components
              for a in (c.fragment_pixel, c.fragment_material, c.fragment_coef, c.emission,
                        c.sensor_coef)}
    return sum(arrays.values()) / 1e6


def solve_case(case: str, repeats: int, quality: str, save=None) -> dict:
    """Solve ``case`` ``repeats`` times in this process (see the module docstring); save the
    last transport to ``save`` if given."""
    from sim.render import solve_transport, transport_settings
    from sim.render.geometry import compile_scene

    scene = grid_scene(case)
    settings = transport_settings(quality)
    geometry = compile_scene(scene, settings.patch_size_m, settings.threads,
                             settings.patches_per_extent)
    before = peak_memory_mb()
    best, solved = None, None
    for _ in range(max(1, repeats)):
        solved = None
        started, cpu = time.perf_counter(), time.process_time()
        solved = solve_transport(scene, settings, geometry=geometry)
        wall, cpu = time.perf_counter() - started, time.process_time() - cpu
        if best is None or wall < best["solve_s"]:
            best = {"solve_s": wall, "solve_cpu_s": cpu,
                    "radiosity_s": solved.stats["seconds_patches"]}
    if save is not None:
        solved.save(save)
    return {"case": case, "luminaires": len(scene.luminaires),
            "fixtures": [f for f in scene.fixtures() if f is not None],
            "components": len(solved.components), "patches": int(geometry.patch_count),
            "iterations": max(solved.stats.get("iterations", [0])), **best,
            "peak_growth_mb": peak_memory_mb() - before, "transport_mb": transport_mb(solved)}


def _case_in_fresh_process(case: str, repeats: int, quality: str, save: Path) -> dict:
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "") \
        if env.get("PYTHONPATH") else root
    done = subprocess.run([sys.executable, "-m", "rig.bench.fixtures", case, str(repeats),
                           quality, str(save)], capture_output=True, text=True, env=env,
                          check=False)
    if done.returncode != 0:
        raise RuntimeError(f"rig bench fixtures: case {case} failed: {done.stderr.strip()}")
    return json.loads(done.stdout)


def time_combinations(synthesis, settings, image=None) -> dict:
    """Median milliseconds of ``sensor_XYZ`` and of ``image`` (default
    ``synthesis.image``) over ``settings`` (one call each per setting, after one untimed
    call)."""
    image = synthesis.image if image is None else image
    synthesis.sensor_XYZ(settings[0])
    image(settings[0])
    sensors, images = [], []
    for setting in settings:
        started = time.perf_counter()
        synthesis.sensor_XYZ(setting)
        sensors.append(time.perf_counter() - started)
        started = time.perf_counter()
        image(setting)
        images.append(time.perf_counter() - started)
    both = np.array(sensors) + np.array(images)
    return {"sensors_ms": float(np.median(sensors) * 1e3),
            "image_ms": float(np.median(images) * 1e3),
            "combination_ms": float(np.median(both) * 1e3),
            "combination_p90_ms": float(np.percentile(both, 90) * 1e3)}


def _relative_error(image, exact) -> float:
    return float(np.abs(image - exact).max() / np.abs(exact).max())


def fixture_numbers(solved, model, settings) -> dict:
    """16 fixtures: the image from the fragments (:meth:`FixtureSynthesis.images`) and,
    on a fresh synthesis, from the stacked basis images (:meth:`FixtureSynthesis.image_basis`,
    the way before), each timed with the sensors and checked against the 1 nm image."""
    from sim.synthesis.channels import FixtureSynthesis

    models = dict.fromkeys(solved.fixtures, model)
    synthesis = FixtureSynthesis(solved, models)
    started = time.perf_counter()
    fragments = synthesis.fragment_images()[0]
    fragment_s = time.perf_counter() - started
    exact = [synthesis.image_XYZ_exact(s) for s in settings[:3]]
    out = {"fragment_s": fragment_s, "fragment_mb": fragments.nbytes / 1e6,
           "fragment_ranks": list(fragments.ranks),
           **time_combinations(synthesis, settings),
           "image_error": max(_relative_error(synthesis.image(s), e)
                              for s, e in zip(settings, exact, strict=False)),
           "bound": max(float(synthesis.image_bound(s).max() / np.abs(e).max())
                        for s, e in zip(settings, exact, strict=False))}
    del synthesis, fragments
    synthesis = FixtureSynthesis(solved, models)
    started = time.perf_counter()
    basis = synthesis.image_basis()
    basis_s = time.perf_counter() - started
    images = basis["images"]
    shape = (solved.height, solved.width, 3)

    def basis_image(setting):
        return (synthesis.pattern_weights(setting) @ images)[0].reshape(shape)

    out["basis"] = {"basis_s": basis_s, "basis_images": int(images.shape[0]),
                    "basis_mb": images.nbytes / 1e6, "ranks": basis["ranks"][solved.fixtures[0]],
                    **time_combinations(synthesis, settings, basis_image),
                    "image_error": max(_relative_error(basis_image(s), e)
                                       for s, e in zip(settings, exact, strict=False))}
    return out


def synthesis_numbers(paths: dict, combinations: int, seed: int = 23) -> dict:
    """Basis and combination timings on the saved transports (see the module docstring)."""
    from rig.bench.render import channel_model
    from sim.render import SolvedTransport
    from sim.synthesis.channels import ChannelSynthesis

    model = channel_model()
    rng = np.random.default_rng(seed)
    top = np.asarray(model.highest_level)
    out = {}
    solved = SolvedTransport.load(paths["fixtures"])
    settings = [{f: rng.integers(0, top + 1) for f in solved.fixtures}
                for _ in range(combinations)]
    out["fixtures"] = fixture_numbers(solved, model, settings)
    del solved
    for case in ("shared", "one"):
        solved = SolvedTransport.load(paths[case])
        synthesis = ChannelSynthesis(solved, model)
        started = time.perf_counter()
        basis = synthesis.image_basis()
        basis_s = time.perf_counter() - started
        patterns = [rng.integers(0, top + 1) for _ in range(combinations)]
        out[case] = {"basis_s": basis_s, "basis_images": int(basis["images"].shape[0]),
                     "basis_mb": basis["images"].nbytes / 1e6,
                     **time_combinations(synthesis, patterns)}
    return out


def run_benchmark(repeats: int = 3, combinations: int = 200, quality: str = "normal",
                  progress=print) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        paths = {case: Path(tmp) / f"{case}.npz" for case in CASES}
        solves = {}
        for case in CASES:
            progress(f"{case}: {repeats} solves at {quality}, in a fresh process")
            solves[case] = _case_in_fresh_process(case, repeats, quality, paths[case])
        progress(f"{combinations} combinations of levels")
        synthesis = synthesis_numbers(paths, combinations)
    one, shared = solves["one"]["solve_s"], solves["shared"]["solve_s"]
    fixtures = solves["fixtures"]["solve_s"]
    return {"scene": "virtual-lab-room, 16 downlights on a 4 x 4 grid", "quality": quality,
            "repeats": repeats, "combinations": combinations, "solves": solves,
            "fixtures_over_shared": fixtures / shared, "fixtures_over_one": fixtures / one,
            "shared_over_one": shared / one, "synthesis": synthesis,
            "load_average": os.getloadavg()}


def format_result(result: dict) -> str:
    lines = [f"{result['scene']}, {result['quality']} (best of {result['repeats']} solves, "
             f"each case in a fresh process); load average "
             f"{', '.join(f'{v:.2f}' for v in result['load_average'])}",
             f"  {'case':<10}{'lumin.':>7}{'comp.':>6}{'solve s':>9}{'CPU s':>8}"
             f"{'radiosity s':>12}{'iter.':>6}{'peak +MB':>10}{'transport MB':>13}"]
    for case in CASES:
        s = result["solves"][case]
        lines.append(f"  {case:<10}{s['luminaires']:>7}{s['components']:>6}"
                     f"{s['solve_s']:>9.2f}{s['solve_cpu_s']:>8.2f}{s['radiosity_s']:>12.2f}"
                     f"{s['iterations']:>6}{s['peak_growth_mb']:>10.0f}"
                     f"{s['transport_mb']:>13.1f}")
    lines.append(f"  16 fixtures / 16 sharing one pattern: {result['fixtures_over_shared']:.2f}x;"
                 f" / one luminaire: {result['fixtures_over_one']:.2f}x (16 sharing / one: "
                 f"{result['shared_over_one']:.2f}x)")
    lines.append(f"  a further combination (median of {result['combinations']}): "
                 f"{'images':>8}{'MB':>7}{'made s':>8}{'sensors ms':>11}"
                 f"{'image ms':>10}{'both ms':>9}{'p90 ms':>8}")
    fixtures = result["synthesis"]["fixtures"]
    rows = [("16 fixtures: from the fragments", fixtures["fragment_ranks"],
             fixtures["fragment_mb"], fixtures["fragment_s"], fixtures),
            ("16 fixtures: basis images (before)", fixtures["basis"]["basis_images"],
             fixtures["basis"]["basis_mb"], fixtures["basis"]["basis_s"], fixtures["basis"])]
    for case in ("shared", "one"):
        s = result["synthesis"][case]
        what = {"shared": "16 sharing one pattern", "one": "one luminaire"}[case]
        rows.append((what + ": basis images", s["basis_images"], s["basis_mb"],
                     s["basis_s"], s))
    for what, count, mb, made, s in rows:
        count = "ranks" if isinstance(count, list) else count
        lines.append(f"    {what:<50}{count:>8}{mb:>7.0f}{made:>8.2f}{s['sensors_ms']:>11.2f}"
                     f"{s['image_ms']:>10.2f}{s['combination_ms']:>9.2f}"
                     f"{s['combination_p90_ms']:>8.2f}")
    lines.append(f"  16 fixtures from the fragments: ranks per material "
                 f"{fixtures['fragment_ranks']}, against the 1 nm image "
                 f"{fixtures['image_error']:.1e} of its largest value (the truncation's "
                 f"bound {fixtures['bound']:.1e}); basis images: ranks per channel "
                 f"{fixtures['basis']['ranks']} per fixture, "
                 f"{fixtures['basis']['image_error']:.1e}")
    return "\n".join(lines)


if __name__ == "__main__":  # one case, in the fresh process run_benchmark starts
    case, repeats, quality, save = sys.argv[1:5]
    print(json.dumps(solve_case(case, int(repeats), quality, Path(save))))
