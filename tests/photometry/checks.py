"""Shared checks of a table read from a generated file against its analytic distribution."""

import numpy as np

# Bounds on the grids the generator writes by default (gamma every 5 degrees, C every
# 15 degrees), for the Fritsch-Carlson interpolant; measured values in docs/photometry.md.
# interpolation: max |I_table - I_analytic| / I0 over 2e5 random directions;
# flux: |Phi_table / Phi_analytic - 1|.
BOUNDS = {
    "rotational cos^1.5": (2.0e-3, 2.5e-4),  # cos^1.5 is singular at the horizon
    "batwing cos(g) (1 + 2 sin^2 g)": (1.0e-3, 2.0e-5),
    "quadrant": (5.0e-4, 2.0e-5),
    "C0-C180": (1.5e-3, 2.0e-5),
    "C90-C270": (1.5e-3, 2.0e-5),
    "no symmetry": (4.0e-3, 2.0e-5),
}


def random_angles(count=200_000, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0.0, 360.0, count), rng.uniform(0.0, 180.0, count)


def check_against(table, dist, scale=1.0, rtol_nodes=1e-12):
    """The table equals ``scale * dist`` at its angles and stays within BOUNDS between."""
    c, g = np.meshgrid(table.c_deg, table.gamma_deg, indexing="ij")
    np.testing.assert_allclose(table.candela, scale * dist(c, g), rtol=rtol_nodes,
                               atol=1e-12 * dist.i0 * scale)
    interp_bound, flux_bound = BOUNDS[dist.name]
    cq, gq = random_angles()
    error = np.max(np.abs(table.interpolate(cq, gq) - scale * dist(cq, gq))) / (dist.i0 * scale)
    assert error <= interp_bound, f"{dist.name}: interpolation error {error:.2e}"
    flux_error = abs(table.flux_lm / (scale * dist.flux_lm) - 1)
    assert flux_error <= flux_bound, f"{dist.name}: flux error {flux_error:.2e}"
    return error, flux_error
