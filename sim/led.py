"""Spectra of LED channels at every dimming level (a physical model, not a measurement).

The emission shape of one LED is Ohno's (2005) model,
``S(l) = (g + 2 g^5) / 3`` with ``g = exp(-((l - l0) / w)^2)`` and ``w`` the
half spectral width; colour-science's ``sd_single_led_Ohno2005`` is the same
formula and serves as the test oracle.

Dimming changes more than the power (Schubert, *Light-Emitting Diodes*,
2nd ed., ch. 6):

- the radiant power follows the duty cycle through a non-linear driver,
  ``P = P_max (L / L_max) ** gamma``;
- the junction warms with the drive current: the power droops by
  ``droop`` at full level, and the peak shifts to longer wavelengths by
  ``shift_nm`` at full level (about 0.1-0.3 nm/K for AlInGaP red and amber,
  less for InGaN), and the band broadens by ``broadening_nm``.

:class:`LedChannel` holds one channel's parameters; ``spectra(levels)`` gives
(N, W) spectral irradiance in W/(m^2 nm) at the instrument's position.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.spectral_grid import CANONICAL_GRID, SpectralGrid


def ohno2005(wavelength_nm, peak_nm, half_width_nm) -> np.ndarray:
    """Ohno (2005) LED spectral shape, peak value 1; broadcasts peak/width over rows.

    References
    ----------
    Ohno, Y. (2005). Spectral design considerations for white LED color
    rendering. Optical Engineering, 44(11), 111302.
    """
    peak_nm = np.asarray(peak_nm, dtype=np.float64)[..., np.newaxis]
    half_width_nm = np.asarray(half_width_nm, dtype=np.float64)[..., np.newaxis]
    g = np.exp(-(((np.asarray(wavelength_nm) - peak_nm) / half_width_nm) ** 2))
    return (g + 2.0 * g**5) / 3.0


@dataclass(frozen=True)
class LedChannel:
    """One LED channel of a luminaire.

    ``peak_irradiance`` is the spectral irradiance at the peak, W/(m^2 nm),
    at full level before droop.
    """

    name: str
    peak_nm: float
    half_width_nm: float
    peak_irradiance: float
    gamma: float = 1.0
    droop: float = 0.0
    shift_nm: float = 0.0
    broadening_nm: float = 0.0
    max_level: int = 1000

    def relative_drive(self, levels) -> np.ndarray:
        return np.asarray(levels, dtype=np.float64) / self.max_level

    def spectra(self, levels, grid: SpectralGrid = CANONICAL_GRID, heat=None) -> np.ndarray:
        """(N, W) spectral irradiance at ``levels`` (N,).

        ``heat`` (N,) in 0..1 is the junction's thermal state relative to
        steady state at full level; by default the steady state at each
        level (``heat = level / max_level``).
        """
        drive = self.relative_drive(levels)
        heat = drive if heat is None else np.asarray(heat, dtype=np.float64)
        power = drive**self.gamma * (1.0 - self.droop * heat)
        shape = ohno2005(
            grid.wavelengths_nm,
            self.peak_nm + self.shift_nm * heat,
            self.half_width_nm + self.broadening_nm * heat,
        )
        return (self.peak_irradiance * power)[:, np.newaxis] * shape


DEFAULT_CHANNELS = (
    LedChannel("R", 635.0, 9.0, 0.0200, gamma=1.15, droop=0.12, shift_nm=3.0, broadening_nm=1.5),
    LedChannel("G", 525.0, 17.0, 0.0080, gamma=1.08, droop=0.06, shift_nm=1.0, broadening_nm=1.0),
    LedChannel("B", 450.0, 11.0, 0.0120, gamma=1.05, droop=0.05, shift_nm=0.8, broadening_nm=0.6),
    LedChannel("Y", 590.0, 8.0, 0.0110, gamma=1.12, droop=0.15, shift_nm=2.5, broadening_nm=1.2),
)
"""Channels near the study's (B 450, G 525, Y 590, R 630-660 nm); parameters are typical
datasheet values for lighting LEDs, chosen for the synthetic benchmark and demo data."""
