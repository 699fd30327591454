"""``rig sync``: runs copied from a rig PC's SQLite store into a shared store (PostgreSQL,
or another SQLite file), keyed by their UUID, idempotently."""

import dataclasses
from datetime import UTC, datetime

import numpy as np
import pandas as pd
import pytest

from rig.campaign.plan import Step
from rig.store.readers import failures_frame, meter_frame, spectra_frame
from rig.store.store import Store
from tests.store.events import meter_data, spectrum_data


def record(store, run_id, steps, spectra=True):
    for i in steps:
        step = Step(i, "pattern", (i, 0, 0, 1000 - i), 0)
        at = datetime(2025, 1, 2, 3, 4, i, tzinfo=UTC)
        store.record_event(run_id, "meter", step, meter_data(X=i / 3, battery_low=i % 2 == 0),
                           measured_at=at)
        if spectra:
            store.record_event(run_id, "spectrometer", step,
                               spectrum_data(np.sin(np.arange(9.0) * i), saturated=i == 2),
                               measured_at=at)


def rig_pc(path, runs=2):
    """A rig's store: run 1 interrupted after 5 steps (a failure logged), run 2 running."""
    with Store(path) as store:
        one = store.start_run(campaign_name="grid", campaign_toml="a", rig_toml="r",
                              streams=("meter", "spectrometer"), virtual=False, plan_steps=9,
                              device_identities={"meter": {"serial": "7"}})
        record(store, one, range(5))
        store.record_failure(one, Step(5, "pattern", (5, 0, 0, 995), 0), device="meter",
                             command="measure", message="timeout")
        store.finish_run(one, "interrupted", "Ctrl-C")
        if runs > 1:
            two = store.start_run(campaign_name="quick", campaign_toml="b", rig_toml="r",
                                  streams=("meter",), virtual=True)
            record(store, two, range(3), spectra=False)


def assert_same_run(source, target, source_run):
    with Store(source) as a, Store(target) as b:
        ra = a.run(source_run)
        (rb,) = [r for r in b.runs() if r.uid == ra.uid]
        assert dataclasses.replace(rb, run_id=ra.run_id) == ra
        pd.testing.assert_frame_equal(meter_frame(a, ra.run_id), meter_frame(b, rb.run_id))
        if "spectrometer" in ra.streams:
            pd.testing.assert_frame_equal(spectra_frame(a, ra.run_id),
                                          spectra_frame(b, rb.run_id))
            for x, y in zip(a.spectra_array(ra.run_id), b.spectra_array(rb.run_id),
                            strict=True):
                assert x.tobytes() == y.tobytes()
        pd.testing.assert_frame_equal(failures_frame(a, ra.run_id),
                                      failures_frame(b, rb.run_id))
        assert a.run_log(ra.run_id) == b.run_log(rb.run_id)
        assert a.descriptors(ra.run_id) == b.descriptors(rb.run_id)
        return rb.run_id


def test_a_second_sync_copies_nothing_and_a_resumed_run_adds_only_its_new_rows(db, tmp_path,
                                                                               rig):
    source = tmp_path / "rig.sqlite"
    rig_pc(source)
    status, out, err = rig("sync", "--from", source, "--to", db)
    assert status == 0, err
    assert "run 1 (" in out and "-> new run 1: copied 5 meter_readings, 5 spectra, " \
        "1 failures, 2 run_log" in out
    assert "-> new run 2: copied 3 meter_readings, 1 run_log" in out
    assert [assert_same_run(source, db, run) for run in (1, 2)] == [1, 2]

    status, out, _ = rig("sync", "--from", source, "--to", db)
    assert status == 0 and out.count("nothing new") == 2

    with Store(source) as store:  # measured on at the rig
        store.resume_run(1)
        record(store, 1, range(5, 9))
        store.finish_run(1, "completed")
    status, out, _ = rig("sync", "--from", source, "--to", db, "--run", 1)
    assert status == 0 and out.count("\n") == 1
    assert "-> run 1: copied 4 meter_readings, 4 spectra, 2 run_log" in out
    assert_same_run(source, db, 1)
    with Store(db) as store:
        assert store.run(1).status == "completed" and len(store.done_steps(1)) == 9


def test_the_runs_of_two_rigs_never_collide(db, tmp_path, rig):
    rigs = [tmp_path / "rig-a.sqlite", tmp_path / "rig-b.sqlite"]
    for path in rigs:
        rig_pc(path, runs=1)  # both number their run 1
    for path in rigs:
        assert rig("sync", "--from", path, "--to", db)[0] == 0
    assert [assert_same_run(path, db, 1) for path in rigs] == [1, 2]
    with Store(db) as store:
        uids = [r.uid for r in store.runs()]
    assert len(set(uids)) == 2


def test_an_unknown_run_or_a_missing_source_is_bad_input(db, tmp_path, rig):
    source = tmp_path / "rig.sqlite"
    rig_pc(source, runs=1)
    status, _, err = rig("sync", "--from", source, "--to", db, "--run", 7)
    assert status == 2 and "no run 7 (runs here: 1)" in err
    status, _, err = rig("sync", "--from", tmp_path / "none.sqlite", "--to", db)
    assert status == 2 and "no such store" in err


@pytest.mark.usefixtures("pg_server")
def test_a_run_synced_to_the_server_syncs_back(pg_url, tmp_path, rig):
    source = tmp_path / "rig.sqlite"
    rig_pc(source)
    assert rig("sync", "--from", source, "--to", pg_url)[0] == 0
    back = tmp_path / "analyst.sqlite"
    status, out, _ = rig("sync", "--from", pg_url, "--to", back)
    assert status == 0 and out.count("new run") == 2
    for run in (1, 2):
        assert_same_run(source, back, run)
