"""The gather's threads call Geometry.patch_hit at once on a fresh geometry."""

import threading
from pathlib import Path

import numpy as np

from rig.config.scenes import load_scene
from sim.render.geometry import compile_scene

SCENES = Path(__file__).resolve().parents[2] / "fixtures" / "scenes"


def test_patch_hit_from_many_threads_at_once_on_a_fresh_geometry():
    scene = load_scene(SCENES / "cornell-box.toml")
    reference = compile_scene(scene)
    rng = np.random.default_rng(1)
    prim = rng.integers(-1, reference.triangles.shape[0], 20000).astype(np.int32)
    directions = rng.normal(size=(prim.size, 3)).astype(np.float32)
    expected = reference.patch_hit(prim, directions)
    def call(geometry, barrier, results, errors):
        barrier.wait()
        try:
            results.append(geometry.patch_hit(prim, directions))
        except Exception as error:  # the race shows as any error
            errors.append(error)

    for _ in range(20):
        geometry = compile_scene(scene)
        barrier, results, errors = threading.Barrier(8), [], []
        threads = [threading.Thread(target=call, args=(geometry, barrier, results, errors))
                   for _ in range(8)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert errors == [] and all(np.array_equal(r, expected) for r in results)
