"""``rig demo``: the colorimetry pipeline on the bundled characterisation fixture.

It builds the channel model from ``fixtures/spectra/rgby-channels-synthetic.csv``
(synthetic LED channels at levels 100..1000), predicts the 10^4-pattern RGBY
grid, and compares it with what a **simulated** tristimulus colour meter
(``sim.meter_model``: filters with a V(l) mismatch f1', calibrated on
illuminant A, four significant digits) reads from the same light. Until the
virtual lab exists this is the study in miniature: every number comes from a
simulation, and the output says so.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from rig.bench_colour import grid_patterns
from rig.errors import InputError
from rig.tables import read_spectra_csv, write_csv
from sim.comparison import compare_XYZ, summarise
from sim.luminaire import ChannelModel
from sim.meter_model import TristimulusMeter
from sim.spectral_grid import resample_spectra
from sim.tolerance import CLASS_NAMES, format_table

FIXTURE = (
    Path(__file__).resolve().parents[2] / "fixtures" / "spectra" / "rgby-channels-synthetic.csv"
)
COLUMN = re.compile(r"^(?P<channel>[A-Za-z]+)@(?P<level>\d+)$")


def register(subparsers) -> None:
    parser = subparsers.add_parser("demo", help="run the pipeline on the bundled fixture")
    parser.add_argument("--characterization", default=str(FIXTURE), metavar="SPECTRA.csv",
                        help="channel spectra: columns dark and CHANNEL@LEVEL")
    parser.add_argument("--out", default="out/demo", help="folder for the result tables")
    parser.set_defaults(func=run)


def model_from_csv(path) -> ChannelModel:
    """Channel model from a spectra CSV with columns ``dark`` and ``CHANNEL@LEVEL``."""
    names, wavelength_nm, values = read_spectra_csv(path)
    spectra = resample_spectra(wavelength_nm, values).values
    dark, measurements = None, {}
    for name, spectrum in zip(names, spectra, strict=True):
        if name == "dark":
            dark = spectrum
            continue
        match = COLUMN.match(name)
        if not match:
            raise InputError(f"{path}: column {name!r}: expected 'dark' or CHANNEL@LEVEL")
        levels, rows = measurements.setdefault(match["channel"], ([], []))
        levels.append(int(match["level"]))
        rows.append(spectrum)
    return ChannelModel.from_measurements(
        {ch: (np.array(lv), np.array(rows)) for ch, (lv, rows) in measurements.items()}, dark
    )


def run(args) -> int:
    model = model_from_csv(args.characterization)
    patterns = grid_patterns()
    simulated = model.pattern_XYZ(patterns)
    meter = TristimulusMeter()
    measured = meter.read_XYZ(model.pattern_spectra(patterns))
    result = compare_XYZ(simulated, measured)
    summary = summarise(result)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ids = [f"R{r}G{g}B{b}Y{y}" for r, g, b, y in patterns]
    for name, XYZ in (("simulated", simulated), ("measured-simulated-meter", measured)):
        write_csv(pd.DataFrame({"pattern": ids, "X": XYZ[:, 0], "Y": XYZ[:, 1], "Z": XYZ[:, 2]}),
                  out / f"{name}.csv")
    write_csv(pd.DataFrame({"pattern": ids, "delta_e_cie1976": result.delta_E_1976,
                            "delta_e_ciede2000": result.delta_E_2000,
                            "class": np.asarray(CLASS_NAMES)[result.class_index]}),
              out / "per-pattern.csv")

    print(f"spectral-rig demo: {len(patterns)} RGBY patterns from {args.characterization}")
    print(f"measured side: SIMULATED tristimulus meter (f1' = {100 * meter.f1_prime:.1f} %, "
          "calibrated on illuminant A, 4 significant digits)")
    s = summary["delta_e"]["cie1976"]
    print(f"ΔE*ab mean {s['mean']:.2f}  median {s['median']:.2f}  p95 {s['p95']:.2f}  "
          f"max {s['max']:.2f}\n")
    print(format_table(summary["classes"]))
    print("\nmean ΔE*ab by red level:")
    for level in np.unique(patterns[:, 0]):
        print(f"  R = {level:>4}: {result.delta_E_1976[patterns[:, 0] == level].mean():6.2f}")
    print(f"\nresults: {out}/simulated.csv, measured-simulated-meter.csv, per-pattern.csv")
    print(f"compare them yourself: rig compare {out}/simulated.csv "
          f"{out}/measured-simulated-meter.csv")
    return 0
