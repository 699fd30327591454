"""``rig bench colour``: run time against error of the colour pipeline.

The work timed is the study's: from a 4 x 1000 characterisation table to ΔE
per tolerance class for the 10^4-pattern RGBY grid (each channel at 100 ...
1000). The data are synthetic and say so: channel spectra from
:mod:`sim.instruments.luminaire`'s physical LED model, and "measured" colour as a simulated
tristimulus meter (:mod:`sim.instruments.meter_model`) reads the same spectra.

Rows:

- ``colour-science loop``: the reference. Per pattern, form the spectrum,
  ``sd_to_XYZ(..., method="Integration")``, ``XYZ_to_Lab`` and ``delta_E``
  (CIE 1976 and CIE 2000), then classify. 1 nm, float64.
- ``vectorised``: :class:`sim.instruments.channel_model.ChannelModel` (per-level XYZ tables,
  no pattern spectrum formed) and :func:`sim.colour.comparison.compare_XYZ`, at 1, 5
  and 10 nm sampling of the table, in float64 and float32.
- ``vectorised, spectra formed``: the same at 1 nm but forming all 10^4
  pattern spectra first, to show what the linearity of XYZ saves.

Errors are against the reference: max |ΔXYZ| of the simulated relative
colour (Y = 100), and max ΔE00 between the simulated colours.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import colour
import numpy as np

from sim.colour.comparison import compare_XYZ
from sim.colour.datasets import OBSERVER
from sim.colour.difference import delta_E, normalise_to_Y100
from sim.colour.grid import CANONICAL_GRID
from sim.colour.tolerance import class_counts, classify
from sim.colour.tristimulus import spectra_to_XYZ_absolute
from sim.instruments.channel_model import ChannelModel
from sim.instruments.luminaire import DEFAULT_LUMINAIRE
from sim.instruments.meter_model import TristimulusMeter

GRID_LEVELS = np.arange(100, 1001, 100)


@dataclass
class BenchRow:
    method: str
    patterns: int
    seconds: float
    max_abs_dXYZ: float
    max_dE00: float


def grid_patterns(levels=GRID_LEVELS) -> np.ndarray:
    """(len(levels)^4, 4) every combination of the levels on R, G, B, Y."""
    mesh = np.meshgrid(levels, levels, levels, levels, indexing="ij")
    return np.stack(mesh, axis=-1).reshape(-1, 4)


def synthetic_characterisation(max_level: int = 1000) -> np.ndarray:
    """(4, max_level + 1, 401) table of the default LED channels, zero dark."""
    return DEFAULT_LUMINAIRE.characterisation(np.arange(max_level + 1))


def reference_loop(table, patterns, measured_XYZ, white="D65"):
    """Per-pattern colour-science computation; returns (relative XYZ, Lab, class counts)."""
    wavelengths = CANONICAL_GRID.wavelengths_nm
    cmfs = colour.MSDS_CMFS[OBSERVER].copy().trim(CANONICAL_GRID.to_colour_shape())
    white_xy = colour.CCS_ILLUMINANTS[OBSERVER][white]
    dark = table[0, 0]
    XYZ_out = np.empty((len(patterns), 3))
    Lab_out = np.empty((len(patterns), 3))
    classes = np.empty(len(patterns), dtype=np.int64)
    channel_index = np.arange(table.shape[0])
    for i, levels in enumerate(patterns):
        spectrum = dark + (table[channel_index, levels] - dark).sum(axis=0)
        sd = colour.SpectralDistribution(spectrum, wavelengths)
        XYZ = colour.sd_to_XYZ(sd, cmfs, k=683.0, method="Integration")
        XYZ = XYZ / XYZ[1] * 100.0
        m = measured_XYZ[i] / measured_XYZ[i][1]
        Lab = colour.XYZ_to_Lab(XYZ / 100.0, white_xy)
        Lab_m = colour.XYZ_to_Lab(m, white_xy)
        dE76 = colour.delta_E(Lab, Lab_m, method="CIE 1976")
        colour.delta_E(Lab, Lab_m, method="CIE 2000")
        XYZ_out[i], Lab_out[i], classes[i] = XYZ, Lab, classify(dE76)
    return XYZ_out, Lab_out, np.bincount(classes, minlength=9)


def vectorised(table, patterns, measured_XYZ, step_nm: int, dtype, form_spectra: bool = False):
    """The project's path; returns (relative XYZ, Lab, class counts)."""
    grid = CANONICAL_GRID.coarsened(step_nm)
    model = ChannelModel(table[:, :, ::step_nm], grid=grid, dtype=dtype)
    if form_spectra:
        simulated = spectra_to_XYZ_absolute(model.pattern_spectra(patterns), grid, dtype=dtype)
    else:
        simulated = model.pattern_XYZ(patterns)
    comparison = compare_XYZ(simulated, measured_XYZ)
    return normalise_to_Y100(simulated), comparison.Lab_a, class_counts(comparison.delta_E_1976)


def timed(function, repeats: int):
    """(best wall time in s, last result) over ``repeats`` calls."""
    best, result = float("inf"), None
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        best = min(best, time.perf_counter() - start)
    return best, result


def run_benchmark(repeats: int = 20, reference_patterns: int | None = None) -> list[BenchRow]:
    table = synthetic_characterisation()
    patterns = grid_patterns()
    measured = TristimulusMeter().read_XYZ(DEFAULT_LUMINAIRE.spectra(patterns))

    n_ref = len(patterns) if reference_patterns is None else reference_patterns
    seconds, (XYZ_ref, Lab_ref, counts_ref) = timed(
        lambda: reference_loop(table, patterns[:n_ref], measured[:n_ref]), 1
    )
    rows = [BenchRow("colour-science loop, 1 nm, float64", n_ref, seconds, 0.0, 0.0)]
    cases = [(f"vectorised, {s} nm, {np.dtype(d).name}", s, d, False)
             for s in (1, 5, 10) for d in (np.float64, np.float32)]
    cases.append(("vectorised, spectra formed, 1 nm, float64", 1, np.float64, True))
    for label, step, dtype, form in cases:
        seconds, (XYZ, Lab, counts) = timed(
            lambda s=step, d=dtype, f=form: vectorised(table, patterns, measured, s, d, f),
            repeats if not form else max(3, repeats // 5),
        )
        if n_ref == len(patterns) and step == 1 and dtype == np.float64:
            assert np.array_equal(counts, counts_ref), "class counts differ from the reference"
        rows.append(BenchRow(
            label, len(patterns), seconds,
            float(np.abs(XYZ[:n_ref] - XYZ_ref).max()),
            float(delta_E(Lab[:n_ref], Lab_ref, "ciede2000").max()),
        ))
    return rows


def format_rows(rows: list[BenchRow]) -> str:
    header = f"{'method':<44}{'patterns':>9}{'seconds':>11}{'max |ΔXYZ|':>13}{'max ΔE00':>11}"
    lines = [header]
    for r in rows:
        lines.append(f"{r.method:<44}{r.patterns:>9}{r.seconds:>11.5f}{r.max_abs_dXYZ:>13.2e}"
                     f"{r.max_dE00:>11.2e}")
    return "\n".join(lines)


def rows_as_dicts(rows: list[BenchRow]) -> list[dict]:
    return [asdict(r) for r in rows]

