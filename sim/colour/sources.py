"""Reference light sources: the Planckian radiator and CIE illuminant A as a meter sees it.

Both are a formula and two published numbers, written here in numpy alone: the
emulators of ``rig emulate`` serve them, and that command must start without
colour-science (docs/architecture.md). ``tests/sim/test_sources.py`` checks
them against colour-science's ``planck_law`` and ``CCS_ILLUMINANTS``.
"""

from __future__ import annotations

import numpy as np

ILLUMINANT_A_K = 2856.0
"""The temperature of CIE illuminant A's Planckian radiator, K (CIE 015:2018)."""

C2_M_K = 1.4388e-2
"""The second radiation constant c2 in m K, the value CIE 015:2018 (section 3.1) defines
illuminant A with."""

ILLUMINANT_A_xy = (0.44758, 0.40745)
"""Chromaticity of CIE illuminant A, CIE 1931 2 degree observer (CIE 015:2018, Table 11.3)."""


def planck_spectrum(wavelength_nm, temperature_K: float = ILLUMINANT_A_K,
                    at_560nm: float = 0.01) -> np.ndarray:
    """A Planckian spectrum scaled to ``at_560nm`` (any unit) at 560 nm; shape of
    ``wavelength_nm``.

    Planck's law is M(λ) ∝ λ^-5 / (exp(c2 / (λ T)) - 1); the scale leaves only c2 to
    choose (CIE 015:2018, equation 3.1).

    >>> float(planck_spectrum([560.0])[0])
    0.01
    """
    wavelength_m = np.asarray(wavelength_nm, dtype=np.float64) * 1e-9

    def law(l_m):
        return l_m ** -5 / np.expm1(C2_M_K / (l_m * temperature_K))

    return at_560nm * law(wavelength_m) / law(560e-9)


def illuminant_A_XYZ(illuminance_lx: float) -> np.ndarray:
    """(3,) XYZ (lx) of CIE illuminant A at an illuminance, as an ideal meter reads it.

    >>> [round(float(v), 2) for v in illuminant_A_XYZ(100.0)]
    [109.85, 100.0, 35.58]
    """
    x, y = ILLUMINANT_A_xy
    return np.array([x / y, 1.0, (1.0 - x - y) / y]) * illuminance_lx
