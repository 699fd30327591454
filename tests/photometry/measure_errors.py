"""Print the interpolation and flux errors that docs/photometry.md reports.

``python -m tests.photometry.measure_errors`` from the repository root. For each
generated case: max |I_table - I| / I0 over 2e5 random directions (as
tests/photometry/checks.py measures it) and |Phi_table / Phi - 1|, for the three
interpolation methods, on the generator's default grids (gamma 5, C 15 degrees)
and on a grid twice as fine.
"""

from __future__ import annotations

import numpy as np

from sim.photometry import parse_ies
from tests.photometry.checks import random_angles
from tests.photometry.generate import BATWING, CASE_DISTRIBUTIONS, ies_text

METHODS = ("Fritsch-Carlson", "Fritsch-Butland", "Linear")


def errors(text, dist, method):
    table = parse_ies(text, method=method)
    c, g = random_angles()
    interp = np.max(np.abs(table.interpolate(c, g) - dist(c, g))) / dist.i0
    return interp, abs(table.flux_lm / dist.flux_lm - 1)


def main():
    cases = [(case, CASE_DISTRIBUTIONS[case]) for case in
             ("rotational", "quadrant", "C0-C180", "C90-C270", "none")]
    cases.insert(1, ("rotational", BATWING))
    print("| distribution | grid (gamma, C) | " + " | ".join(
        f"{m}: interp / flux" for m in METHODS) + " |")
    print("|---|---|" + "---|" * len(METHODS))
    for case, dist in cases:
        for g_step, c_step in ((5.0, 15.0), (2.5, 7.5)):
            text = ies_text(dist, case, gamma_step=g_step, c_step=c_step)
            cells = [errors(text, dist, m) for m in METHODS]
            print(f"| {dist.name} | {g_step:g}, {c_step:g} | " + " | ".join(
                f"{i:.1e} / {f:.1e}" for i, f in cells) + " |")


if __name__ == "__main__":
    main()
