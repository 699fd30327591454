"""The local spool of readings taken while the server is away: durable, in order, bytes
kept exactly, a torn last line (the process died writing it) dropped, and nothing else."""

import numpy as np
import pytest

from rig.errors import InputError
from rig.store.postgres import retry_seconds
from rig.store.spool import Spool, spool_dir


def test_entries_come_back_in_order_with_their_bytes(tmp_path):
    spool = Spool("u-1", tmp_path / "spool")
    blob = np.array([np.nan, -0.0, 5e-324, 1e308]).tobytes()
    spool.append("spectra", (1, 0, 0, "pattern", 1, 2, 3, 4), ["spectral_values", "X"],
                 (blob, 0.1 + 0.2))
    spool.append("meter_readings", (1, 1, 0, "dark", 0, 0, 0, 0), ["X", "error_code"],
                 (1 / 3, None))
    (first, second) = spool.entries()
    assert first == ("spectra", (1, 0, 0, "pattern", 1, 2, 3, 4), ["spectral_values", "X"],
                     (blob, 0.1 + 0.2))
    assert second[0] == "meter_readings" and second[3] == (1 / 3, None)
    assert len(spool) == 2
    spool.clear()
    assert spool.entries() == [] and not spool.path.exists()
    spool.clear()  # twice: nothing to do


def test_a_torn_last_line_is_the_reading_in_flight_and_a_bad_middle_one_is_refused(tmp_path):
    spool = Spool("u-2", tmp_path)
    spool.append("meter_readings", (1, 0, 0, "pattern", 0, 0, 0, 0), ["X"], (1.0,))
    with open(spool.path, "a") as file:
        file.write('{"table": "meter_rea')  # killed while writing
    assert len(spool.entries()) == 1
    with open(spool.path, "a") as file:
        file.write("\n" + spool.path.read_text().splitlines()[0] + "\n")
    with pytest.raises(InputError, match=r"line 2: not a spool entry .*move the file away"):
        spool.entries()


def test_where_the_spool_is_and_how_long_a_run_waits(monkeypatch, tmp_path):
    monkeypatch.setenv("RIG_SPOOL_DIR", str(tmp_path))
    assert spool_dir() == tmp_path
    monkeypatch.delenv("RIG_SPOOL_DIR")
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    assert spool_dir() == tmp_path / "state" / "spectral-rig" / "spool"
    monkeypatch.setenv("RIG_STORE_RETRY_S", "2.5")
    assert retry_seconds() == 2.5
    for bad in ("nan", "-1", "soon", "inf"):
        monkeypatch.setenv("RIG_STORE_RETRY_S", bad)
        with pytest.raises(InputError, match="RIG_STORE_RETRY_S=.*expected a number"):
            retry_seconds()
