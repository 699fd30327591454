from pathlib import Path

import colour
import numpy as np
import pandas as pd
import pytest

from sim.colour.datasets import cmfs_on, illuminant_on
from sim.colour.grid import CANONICAL_GRID
from sim.colour.tristimulus import spectra_to_XYZ_absolute
from sim.instruments.luminaire import DEFAULT_LUMINAIRE, ohno2005
from sim.instruments.meter_model import (
    FilterMismatch,
    TristimulusMeter,
    f1_prime,
    round_significant,
)


def test_ohno_shape_matches_colour_science():
    sd = colour.colorimetry.sd_single_led_Ohno2005(
        600, half_spectral_width=20, shape=CANONICAL_GRID.to_colour_shape()
    )
    np.testing.assert_allclose(ohno2005(CANONICAL_GRID.wavelengths_nm, 600, 20), sd.values,
                               rtol=1e-12)


def test_led_power_grows_with_level_and_peak_shifts_red():
    spectra = DEFAULT_LUMINAIRE.single_channel_spectra(0, [100, 500, 1000])
    power = spectra.sum(axis=1)
    assert np.all(np.diff(power) > 0)
    peaks = CANONICAL_GRID.wavelengths_nm[spectra.argmax(axis=1)]
    assert peaks[-1] > peaks[0]


def test_other_channels_heat_the_red_through_the_shared_heat_sink():
    alone = DEFAULT_LUMINAIRE.single_channel_spectra(0, [1000])[0]
    mixed = DEFAULT_LUMINAIRE.spectra([[1000, 1000, 1000, 1000]])[0]
    others = DEFAULT_LUMINAIRE.spectra([[0, 1000, 1000, 1000]])[0]
    red_in_mix = mixed - others  # not exact (the others warm too), but red dominates > 620 nm
    band = CANONICAL_GRID.wavelengths_nm > 640
    assert red_in_mix[band].sum() > alone[band].sum() * 0.9  # shifted towards the red ...
    assert mixed.sum() < (others + alone).sum()  # ... and dimmer in total: droop


def test_warm_up_follows_time_since_switch_on():
    rise = DEFAULT_LUMINAIRE.junction_rise_K([[1000] * 4] * 3, [0.0, 600.0, np.inf])
    assert rise[0, 0] < rise[1, 0] < rise[2, 0]
    own = DEFAULT_LUMINAIRE.own_K_per_W * 3.0
    assert rise[0, 0] == pytest.approx(own)


def test_perfect_filters_have_f1_prime_zero_and_read_like_the_cmfs():
    meter = TristimulusMeter(FilterMismatch((0, 0, 0), (0, 0, 0)), digits=15)
    assert meter.f1_prime == pytest.approx(0.0, abs=1e-12)
    S = DEFAULT_LUMINAIRE.single_channel_spectra(1, [700])
    np.testing.assert_allclose(meter.read_XYZ(S), spectra_to_XYZ_absolute(S), rtol=1e-9)


def f1_prime_reference(shift_nm: float, tilt_per_100nm: float) -> float:
    """f1' (CIE S 023/E:2013 eq. 5) of V(l) shifted by ``shift_nm`` and tilted about 560 nm,
    from colour-science's V(l) and illuminant A at 1 nm (independent of sim.colour)."""
    nm = np.arange(380, 781, 1.0)
    shape = colour.SpectralShape(380, 780, 1)
    V = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"].copy().align(shape).values[:, 1]
    A = colour.SDS_ILLUMINANTS["A"].copy().align(shape).values
    s = np.interp(nm - shift_nm, nm, V, 0, 0) * (1 + tilt_per_100nm * (nm - 560) / 100)
    s = np.clip(s, 0, None)
    return float(np.abs(s * (A @ V) / (A @ s) - V).sum() / V.sum())


def test_meter_reads_illuminant_a_right_after_calibration():
    meter = TristimulusMeter()
    A = illuminant_on("A") * 1e-3
    np.testing.assert_allclose(meter.read_XYZ(A), spectra_to_XYZ_absolute(A), rtol=5e-4)
    # the default filters: Y shifted by -0.5 nm, tilted 0.04 per 100 nm
    assert meter.f1_prime == pytest.approx(f1_prime_reference(-0.5, 0.04), rel=1e-9)


def test_f1_prime_of_a_shifted_v_lambda_grows_with_the_shift():
    V = cmfs_on()[:, 1]
    wl = CANONICAL_GRID.wavelengths_nm
    values = [f1_prime(np.interp(wl - d, wl, V)) for d in (0.5, 1, 2)]
    assert values[0] < values[1] < values[2]


def test_round_significant_keeps_four_digits():
    np.testing.assert_array_equal(round_significant([27.349, 0.45454, 0.0, -1234.6]),
                                  [27.35, 0.4545, 0.0, -1235.0])


def test_bundled_fixture_is_what_the_led_model_gives():
    path = Path(__file__).resolve().parents[2] / "fixtures" / "spectra" / \
        "rgby-channels-synthetic.csv"
    frame = pd.read_csv(path)
    levels = np.arange(100, 1001, 100)
    model = DEFAULT_LUMINAIRE.characterisation(levels)
    for i, name in enumerate(DEFAULT_LUMINAIRE.names):
        table = frame[[f"{name}@{lv}" for lv in levels]].to_numpy().T
        np.testing.assert_allclose(table, model[i], rtol=1e-6, atol=1e-30)
    assert np.all(frame["dark"] == 0)
