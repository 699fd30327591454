"""Issue 25's case: the virtual lab's channels 20x brighter saturate the spectroradiometer.

The brightness is each channel's ``peak_irradiance`` in the lab TOML (W/(m^2 nm) at the
instruments). At 20x, the built-in ``characterize-quick`` (81 steps) saturates at the
model's shortest integration time (2 ms) from R 400, G 700, B 600, Y 800: 34 steps, the
count the issue found. The specbos says it by refusing the measurement (error 120), the
run says it as it goes and at its end (exit 1), and every consumer of the channel model
refuses the run (exit 2).
"""

from __future__ import annotations

import re
import sqlite3

import pytest

from rig.analysis.rendering import channels_from_store
from rig.analysis.saturation import saturated_channels
from rig.analysis.simulation import channel_model_from_run
from rig.cli import main
from rig.config.virtual_lab import default_config_text
from rig.errors import InputError
from rig.store.schema import OVEREXPOSED_COMMAND
from rig.store.store import Store

SUMMARY = ("R from level 400 (13 step(s)), G from level 700 (7 step(s)), "
           "B from level 600 (9 step(s)), Y from level 800 (5 step(s))")


def brighter_lab(tmp_path, factor: float):
    text = re.sub(r"^peak_irradiance = ([0-9.e-]+)",
                  lambda m: f"peak_irradiance = {float(m.group(1)) * factor:g}",
                  default_config_text(), flags=re.M)
    path = tmp_path / f"lab-x{factor:g}.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def saturated_run(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("saturation")
    db = tmp_path / "store.db"
    lab = brighter_lab(tmp_path, 20)
    return db, lab


def test_a_saturating_characterisation_says_so_as_it_runs_and_at_its_end(saturated_run,
                                                                          capsys):
    db, lab = saturated_run
    assert main(["run", "characterize-quick", "--db", str(db), "--lab", str(lab)]) == 1
    out, err = capsys.readouterr()
    as_it_runs = [line for line in err.splitlines() if "SATURATED: step" in line]
    assert len(as_it_runs) == 34
    assert as_it_runs[0].startswith("  SATURATED: step 8 at levels (400, 0, 0, 0): ")
    assert "error code 120 (overexposure)" in as_it_runs[0]
    assert "neutral-density filter" in as_it_runs[0]
    assert "run 1: completed; 47 steps measured, 34 skipped" in out
    assert f"run 1: SATURATED the spectroradiometer: {SUMMARY}; no channel model" in err
    assert "further from the luminaire" in err
    with Store.existing(db, read_only=True) as store:
        _, rows = store.rows("SELECT COUNT(*) FROM failures WHERE command = ?",
                             (OVEREXPOSED_COMMAND,))
        assert rows[0][0] == 34
        assert [c.describe() for c in saturated_channels(store, 1)] == SUMMARY.split(", ")
        with pytest.raises(InputError, match=re.escape(f"run 1: the characterisation "
                                                       f"saturated the spectroradiometer: "
                                                       f"{SUMMARY}; the channel model refuses")):
            channel_model_from_run(store, 1)
    with pytest.raises(InputError, match="channel model refuses saturated spectra"):
        channels_from_store(db, 1)  # rig render's and rig tune's way to the channels


def test_rig_tune_and_rig_simulate_name_the_saturated_channels_and_stop(saturated_run,
                                                                        capsys):
    db, lab = saturated_run
    if not db.exists():
        main(["run", "characterize-quick", "--db", str(db), "--lab", str(lab)])
    capsys.readouterr()
    # 516 lx: what the tune refused as beyond a luminaire that had just given it
    assert main(["tune", "--db", str(db), "--characterization", "1", "--lab", str(lab),
                 "--target", "E=516,x=0.4,y=0.4"]) == 2
    assert f"saturated the spectroradiometer: {SUMMARY}" in capsys.readouterr().err
    assert main(["simulate", "--db", str(db), "--run", "1", "--characterization", "1"]) == 2
    assert f"saturated the spectroradiometer: {SUMMARY}" in capsys.readouterr().err


def test_a_spectrum_stored_saturated_by_an_older_version_is_refused_too(tmp_path, capsys):
    db = tmp_path / "store.db"
    assert main(["run", "characterize-quick", "--db", str(db)]) == 0  # the built-in lab
    capsys.readouterr()
    with Store.existing(db, read_only=True) as store:
        channel_model_from_run(store, 1)  # unsaturated: a model
    with sqlite3.connect(db) as connection:  # what schema 2 stored from the emulator's header
        connection.execute("UPDATE spectra SET saturated = 1 WHERE run_id = 1 AND "
                           "level_G >= 900")
    with Store.existing(db, read_only=True) as store:
        with pytest.raises(InputError, match=r"G from level 900 \(3 step\(s\)\); the channel"):
            channel_model_from_run(store, 1)
