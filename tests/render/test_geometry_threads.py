"""The gather's threads ask a fresh geometry for its side patches at once."""

import threading
from pathlib import Path

import numpy as np

from rig.config.scenes import load_scene
from sim.render.geometry import compile_scene

SCENES = Path(__file__).resolve().parents[2] / "fixtures" / "scenes"


def test_side_patches_from_many_threads_at_once_on_a_fresh_geometry():
    scene = load_scene(SCENES / "cornell-box.toml")
    expected = compile_scene(scene).side_patches

    def call(geometry, barrier, results, errors):
        barrier.wait()
        try:
            results.append(geometry.side_patches)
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
    assert expected.dtype == np.int32 and expected.size == 2 * geometry.triangles.shape[0]
