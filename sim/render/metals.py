"""Named metals: spectral optical constants ``eta`` and ``k`` on the canonical grid.

The data are published tables kept apart from the code, in ``data/metals.csv``
(its header names the source and the exact dataset: the luxpop.com database as
Mitsuba 3 ships it, so ``metal = "Au"`` here and ``material = "Au"`` in
Mitsuba 3's ``conductor`` mean the same metal). Their points are joined
linearly onto :data:`~sim.colour.grid.CANONICAL_GRID`, as Mitsuba 3's
``IrregularSpectrum`` joins them.

>>> sorted(METALS)
['Ag', 'Al', 'Au', 'Cr', 'Cu']
>>> eta, k = metal_eta_k("Al")
>>> eta.shape, round(float(eta[550 - 380]), 3), round(float(k[550 - 380]), 3)
((401,), 0.959, 6.687)
"""

from __future__ import annotations

from functools import cache, lru_cache
from pathlib import Path

import numpy as np

from sim.colour.tables import table_to_grid
from sim.errors import SceneError

DATA_FILE = Path(__file__).with_name("data") / "metals.csv"


@lru_cache(maxsize=1)
def _points() -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """{metal: (wavelength_nm, eta, k)} as the data file tabulates them."""
    lines = [line for line in DATA_FILE.read_text(encoding="utf-8").splitlines()
             if line.strip() and not line.startswith("#")]
    header, *rows = [line.split(",") for line in lines]
    assert header == ["metal", "wavelength_nm", "eta", "k"], header
    points = {}
    for name in dict.fromkeys(row[0] for row in rows):
        table = np.array([row[1:] for row in rows if row[0] == name], dtype=np.float64)
        points[name] = (table[:, 0], table[:, 1], table[:, 2])
    return points


METALS = tuple(sorted(_points()))
"""The named metals a material may give as ``metal``."""


def metal_points(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The published points of metal ``name``: wavelength_nm, eta, k, each (M,)."""
    if name not in _points():
        raise SceneError(f"metal {name!r}: allowed are {', '.join(METALS)}")
    return _points()[name]


@cache
def metal_eta_k(name: str) -> tuple[np.ndarray, np.ndarray]:
    """``eta`` and ``k`` of metal ``name``, each (W,) on the canonical grid (read-only)."""
    wavelength_nm, eta, k = metal_points(name)
    joined = tuple(table_to_grid(wavelength_nm, values, "linear").values for values in (eta, k))
    for values in joined:
        values.setflags(write=False)
    return joined
