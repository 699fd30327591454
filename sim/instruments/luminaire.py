"""Spectra of a multi-channel LED luminaire at any pattern (a physical model).

The emission shape of one LED is Ohno's (2005) model,
``S(l) = (g + 2 g^5) / 3`` with ``g = exp(-((l - l0) / w)^2)`` and ``w`` the
half spectral width; colour-science's ``sd_single_led_Ohno2005`` is the same
formula and serves as the test oracle.

What dimming and heat do (Schubert, *Light-Emitting Diodes*, 2nd ed., ch. 6
and 15):

- the radiant power follows the duty cycle through a non-linear driver,
  ``P = P_max (L / L_max) ** gamma``;
- the junction temperature rises with electrical power: by ``own_K_per_W``
  for the channel's own power (fast, junction to heat sink), and by
  ``shared_K_per_W`` for the power of *all* channels on the common heat
  sink (slow: it follows ``1 - exp(-t / warmup_tau_s)`` from switch-on);
- a warmer junction emits less (``droop_per_K``), further to the red
  (``shift_nm_per_K``) and broader (``broadening_nm_per_K``). AlInGaP red is
  the most sensitive; InGaN blue and green and phosphor-converted amber much
  less.

So a channel measured alone (the characterisation) is cooler than the same
channel in a pattern with others on: the sum of single-channel spectra, which
the simulator uses, misses that thermal crosstalk, most for the red.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.colour.grid import CANONICAL_GRID, SpectralGrid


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
    """One LED channel. ``peak_irradiance`` (W/(m^2 nm)) is at full level with a cold junction."""

    name: str
    peak_nm: float
    half_width_nm: float
    peak_irradiance: float
    gamma: float = 1.0
    electrical_power_W: float = 3.0
    droop_per_K: float = 0.0
    shift_nm_per_K: float = 0.0
    broadening_nm_per_K: float = 0.0
    max_level: int = 1000

    def drive(self, levels) -> np.ndarray:
        return np.asarray(levels, dtype=np.float64) / self.max_level

    def spectra(self, levels, rise_K, grid: SpectralGrid = CANONICAL_GRID) -> np.ndarray:
        """(N, W) spectral irradiance at ``levels`` (N,) with junction rise ``rise_K`` (N,)."""
        rise_K = np.asarray(rise_K, dtype=np.float64)
        power = self.drive(levels) ** self.gamma * np.clip(1.0 - self.droop_per_K * rise_K, 0, None)
        shape = ohno2005(
            grid.wavelengths_nm,
            np.atleast_1d(self.peak_nm + self.shift_nm_per_K * rise_K),
            np.atleast_1d(self.half_width_nm + self.broadening_nm_per_K * rise_K),
        )
        return (self.peak_irradiance * np.atleast_1d(power))[:, np.newaxis] * shape


@dataclass(frozen=True)
class Luminaire:
    """Channels on one heat sink; see the module docstring for the thermal model."""

    channels: tuple[LedChannel, ...]
    own_K_per_W: float = 8.0
    shared_K_per_W: float = 2.5
    warmup_tau_s: float = 600.0

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.channels)

    def junction_rise_K(self, levels, time_on_s=np.inf) -> np.ndarray:
        """(N, C) junction temperature rise above ambient for patterns (N, C)."""
        levels = np.atleast_2d(levels)
        power_W = np.stack(
            [c.drive(levels[:, i]) * c.electrical_power_W for i, c in enumerate(self.channels)],
            axis=1,
        )
        warm = 1.0 - np.exp(-np.asarray(time_on_s, dtype=np.float64) / self.warmup_tau_s)
        shared = self.shared_K_per_W * power_W.sum(axis=1) * warm
        return self.own_K_per_W * power_W + np.reshape(shared, (-1, 1))

    def spectra(self, levels, time_on_s=np.inf, grid: SpectralGrid = CANONICAL_GRID):
        """(N, W) spectral irradiance of patterns (N, C) after ``time_on_s`` switched on."""
        levels = np.atleast_2d(levels)
        rise = self.junction_rise_K(levels, time_on_s)
        total = np.zeros((levels.shape[0], grid.size))
        for i, channel in enumerate(self.channels):
            total += channel.spectra(levels[:, i], rise[:, i], grid)
        return total

    def single_channel_spectra(self, index: int, levels, time_on_s=np.inf, grid=CANONICAL_GRID):
        """(N, W) channel ``index`` alone at ``levels`` (the others off)."""
        patterns = np.zeros((np.size(levels), len(self.channels)), dtype=np.int64)
        patterns[:, index] = levels
        return self.spectra(patterns, time_on_s, grid)

    def characterisation(self, levels, grid=CANONICAL_GRID) -> np.ndarray:
        """(C, N, W) every channel alone at each of ``levels``, warmed up: what a
        characterisation measures, free of instrument error."""
        return np.stack([self.single_channel_spectra(i, levels, np.inf, grid)
                         for i in range(len(self.channels))])


DEFAULT_LUMINAIRE = Luminaire(
    channels=(
        LedChannel("R", 633.0, 10.0, 0.060, gamma=1.12, electrical_power_W=3.0,
                   droop_per_K=0.0055, shift_nm_per_K=0.13, broadening_nm_per_K=0.03),
        LedChannel("G", 525.0, 19.0, 0.030, gamma=1.06, electrical_power_W=3.0,
                   droop_per_K=0.0030, shift_nm_per_K=0.035, broadening_nm_per_K=0.02),
        LedChannel("B", 452.0, 12.0, 0.045, gamma=1.04, electrical_power_W=3.0,
                   droop_per_K=0.0015, shift_nm_per_K=0.025, broadening_nm_per_K=0.01),
        LedChannel("Y", 592.0, 42.0, 0.022, gamma=1.08, electrical_power_W=3.0,
                   droop_per_K=0.0012, shift_nm_per_K=0.015, broadening_nm_per_K=0.02),
    ),
)
"""Channels near the study's (B 452, G 525, Y 592 phosphor-converted amber, R 633 nm);
temperature coefficients typical of datasheets for lighting LEDs. Synthetic: used by the
benchmark, the bundled fixture and the virtual lab's defaults."""


@dataclass(frozen=True)
class LuminaireSpread:
    """How luminaires of one type differ (LED binning, lumen depreciation, heat sinks).

    ``peak_irradiance``: relative standard deviation of each channel's output (binning);
    ``peak_nm``: standard deviation of each channel's peak wavelength in nm (binning);
    ``ageing``: the largest lumen depreciation, each luminaire's drawn uniformly in
    ``[0, ageing]`` and applied to every channel (hours of use differ, LM-80 style);
    ``heat_sink``: relative standard deviation of the thermal resistances.
    """

    peak_irradiance: float = 0.03
    peak_nm: float = 0.8
    ageing: float = 0.06
    heat_sink: float = 0.10


def vary_luminaire(base: Luminaire, spread: LuminaireSpread, rng: np.random.Generator
                   ) -> Luminaire:
    """One luminaire of the type ``base``, its differences drawn from ``rng`` (normal
    deviations, clipped at three standard deviations so that no draw is unphysical)."""
    from dataclasses import replace

    def normal(sd: float) -> float:
        return float(np.clip(rng.standard_normal(), -3.0, 3.0) * sd)

    kept = 1.0 - float(rng.uniform(0.0, spread.ageing))
    channels = tuple(replace(c, peak_irradiance=c.peak_irradiance * kept
                             * (1.0 + normal(spread.peak_irradiance)),
                             peak_nm=c.peak_nm + normal(spread.peak_nm))
                     for c in base.channels)
    thermal = 1.0 + normal(spread.heat_sink)
    return replace(base, channels=channels, own_K_per_W=base.own_K_per_W * thermal,
                   shared_K_per_W=base.shared_K_per_W * thermal)
