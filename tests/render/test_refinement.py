"""The contact refinement of the final gather (sim/render/refinement.py) against a converged
reference: an L-shaped corner (a floor meeting a wall) lit from above, meters near the edge."""

from __future__ import annotations

import numpy as np
import pytest

from sim.render import meshing, solve_transport, transport_settings
from sim.render.refinement import cell_corners, cell_of, child
from sim.render.scene import AreaLuminaire, Emission, Material, Scene, Sensor, Surface
from tests.render.scenes import flat_spectrum

DISTANCES_M = (0.01, 0.03, 0.06)
"""The meters' distances from the edge: on the floor, then on the wall."""

REFERENCE = np.array([0.02940, 0.02886, 0.02785, 0.03954, 0.03894, 0.03749])
"""Interreflected irradiance per unit spectrum at the meters, converged: the same scene at 64
patches per extent (patches 2.7 cm across, 9604 of them), 256 form-factor rays, 65536
gather rays per meter, no refinement; seed 2 gives 0.02939, 0.02885, 0.02785, 0.03966,
0.03897, 0.03748 (within 0.3 %). ``corner_scene()`` solved with
``transport_settings("normal", image=False, patches_per_extent=64, form_factor_rays=256,
refine_contacts=False, sensor_gather_rays=65536)``, 4-6 s."""


def _one_sided_quad(name, corners) -> Surface:
    q = meshing.quad(name, corners, 0)
    return Surface(name, q.triangles, q.material, one_sided=True)


def corner_scene() -> Scene:
    floor = _one_sided_quad("floor", [[-0.5, 0, 0], [-0.5, 0, 1], [0.5, 0, 1], [0.5, 0, 0]])
    wall = _one_sided_quad("wall", [[-0.5, 0, 0], [0.5, 0, 0], [0.5, 1, 0], [-0.5, 1, 0]])
    light = AreaLuminaire("sky", np.array([[-0.2, 1.2, 0.4], [0.2, 1.2, 0.4], [0.2, 1.2, 0.8],
                                           [-0.2, 1.2, 0.8]]), [0, -1, 0],
                          Emission(flat_spectrum(1.0)))
    sensors = [Sensor(f"floor-{d}", [0.1, 1e-4, d], [0, 1, 0]) for d in DISTANCES_M] + \
        [Sensor(f"wall-{d}", [0.1, d, 1e-4], [0, 0, 1]) for d in DISTANCES_M]
    return Scene("corner", (Material("white", flat_spectrum(0.8)),), (floor, wall), (light,),
                 None, sensors)


def _indirect(refine: bool, seed: int = 1):
    settings = transport_settings("normal", image=False, patches_per_extent=12,
                                  sensor_gather_rays=16384, refine_contacts=refine, seed=seed)
    solved = solve_transport(corner_scene(), settings)
    return solved.components[0].sensor_coef[:, 1:].mean(axis=1), solved.stats


@pytest.fixture(scope="module")
def coarse():
    return _indirect(False)[0]


@pytest.fixture(scope="module")
def refined():
    return _indirect(True)


def test_refinement_moves_the_corner_toward_the_converged_reference(coarse, refined):
    """At 12 patches per extent (patches 24 cm across) the constant patches miss the floor
    meter 1 cm from the edge by 1.6 %; the refinement's cells (3 x 3 a patch, 8 cm) bring it
    within 0.8 % and the summed error of the six meters down by more than 30 % (measured:
    1.6, 1.3, 1.0, 0.4, 0.6, 0.8 % to 0.7, 0.5, 1.0, 1.2, 0.4, 0.04 %: the wall meter 1 cm
    above the floor overshoots to 1.2 %, the cells being a third of a patch here)."""
    values, stats = refined
    assert stats["refinement"]["contact_patches"] > 0
    before = np.abs(coarse / REFERENCE - 1)
    after = np.abs(values / REFERENCE - 1)
    assert before[0] > 0.015  # what there is to refine
    assert after[0] < 0.008
    assert after.max() < 0.0125
    assert after.sum() < 0.7 * before.sum()


def test_refinement_is_deterministic_and_off_when_asked(coarse, refined):
    again, _ = _indirect(True)
    np.testing.assert_array_equal(again, refined[0])
    off, stats = _indirect(False)
    np.testing.assert_array_equal(off, coarse)
    assert "refinement" not in stats


def test_cells_are_found_from_barycentrics():
    """Every point of a cell (as cell_corners draws them) is looked up in that cell."""
    rng = np.random.default_rng(0)
    for k in (1, 2, 4):
        cells, corners = cell_corners(k)
        assert cells.size == k * k
        weights = rng.dirichlet([1, 1, 1], size=(cells.size, 50))
        bary = np.einsum("cnj,cjd->cnd", weights, corners)
        found = cell_of(bary[..., 0].ravel(), bary[..., 1].ravel(), k)
        np.testing.assert_array_equal(found.reshape(cells.size, 50),
                                      np.broadcast_to(cells[:, None], (cells.size, 50)))


def test_a_child_generator_leaves_the_parent_stream_as_it_is():
    a, b = np.random.default_rng([1, 2]), np.random.default_rng([1, 2])
    child(a).random(5)
    assert a.random() == b.random()
