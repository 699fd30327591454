"""`rig resume` goes on with the instruments the run began with, or refuses in one line
naming both (exit 2); `--accept-device-change` records the change and the report marks the
steps measured after it (rig/run/identities.py)."""

from __future__ import annotations

import json
import sqlite3

import pytest

from drivers.dimmer_emulator import IDENTITY as DIMMER_EMULATED
from rig.cli import main
from rig.run import session
from rig.run.safe_state import SAFE_STATE_ENV
from rig.store.device_changes import device_changes, steps_after
from rig.store.readers import meter_frame
from rig.store.store import Store
from tests.campaign.loopback import loopback_campaign, loopback_rig

REAL_DIMMER = "Acme DALI-4 serial 0042 firmware 2.1"


@pytest.fixture(autouse=True)
def markers(tmp_path, monkeypatch):
    monkeypatch.setenv(SAFE_STATE_ENV, str(tmp_path / "markers"))


def _claim(db, run_id, **identities):
    """What the run would hold had it begun on other devices."""
    with Store(db) as store:
        stored = {**store.run(run_id).device_identities, **identities}
    with sqlite3.connect(db) as connection:
        connection.execute("UPDATE runs SET device_identities = ? WHERE run_id = ?",
                           (json.dumps(stored, sort_keys=True), run_id))
    return stored


def test_a_changed_dimmer_is_refused_in_one_line_then_accepted_and_marked(tmp_path, capsys):
    campaign, _ = loopback_campaign(tmp_path)
    db = tmp_path / "s.sqlite"
    with loopback_rig(tmp_path, meter_faults="no-reply@9") as (rig, dimmer, _):
        first = session.start(db, campaign, rig, progress=None)
        assert first.status == "failed" and 0 < first.measured < 16
        _claim(db, 1, dimmer=REAL_DIMMER)
        capsys.readouterr()
        assert main(["resume", "--db", str(db)]) == 2
        err = capsys.readouterr().err
        [line] = [x for x in err.splitlines() if "began on" in x]
        assert line == (
            f"rig resume: error: {db}: run 1 began on rig 'loopback': dimmer {REAL_DIMMER}, "
            "meter Konica Minolta CL-200A; opened now: rig 'loopback': dimmer "
            f"{DIMMER_EMULATED}, meter Konica Minolta CL-200A; resuming would mix their data: "
            "reconnect the run's instruments, or resume with --accept-device-change to record "
            "the change")
        with Store(db) as store:
            record = store.run(1)
            assert record.status == "failed" and record.stop_reason == first.reason
            assert len(store.done_steps(1)) == first.measured  # nothing measured
        assert dimmer.levels == (0, 0, 0, 0)  # the refusal ended safe too
        assert main(["resume", "--db", str(db), "--accept-device-change"]) == 0
    with Store(db) as store:
        changes = device_changes(store.run_log(1))
        frame = meter_frame(store, 1)
        assert store.run(1).status == "completed"
    [(at, changed)] = changes
    assert changed == {"dimmer": [REAL_DIMMER, DIMMER_EMULATED]}
    measured = list(zip(frame["step_index"].tolist(),
                        frame["measured_at"].dt.to_pydatetime(), strict=True))
    [mark] = steps_after(changes, measured)
    # the steps the resume measured, and only those, are marked
    assert mark["steps_after"] == sorted(set(range(16)) - set(range(first.measured)))
    assert mark["at"] == at.isoformat()


def test_the_same_devices_resume_without_a_word(tmp_path, capsys):
    campaign, _ = loopback_campaign(tmp_path)
    db = tmp_path / "s.sqlite"
    with loopback_rig(tmp_path, meter_faults="no-reply@9") as (rig, _, _):
        session.start(db, campaign, rig, progress=None)
        assert main(["resume", "--db", str(db)]) == 0
    with Store(db) as store:
        assert device_changes(store.run_log(1)) == []
    assert "began on" not in capsys.readouterr().err


def test_a_run_begun_on_a_real_meter_is_not_finished_on_the_virtual_lab(tmp_path, capsys):
    """The EMULATED marker is part of the identity: a real meter's run refused on the
    virtual lab's emulated one."""
    from rig.config.rigs import load_rig
    from rig.run.virtual_lab import METER_IDENTITY
    from tests.campaign.loopback import campaign_text

    rig = load_rig("virtual")
    db = tmp_path / "v.sqlite"
    with Store(db) as store:
        store.start_run(campaign_name="loopback", campaign_toml=campaign_text(),
                        rig_toml=rig.toml_text, streams=("meter",), virtual=False,
                        device_identities={"dimmer": REAL_DIMMER,
                                           "meter": "Konica Minolta CL-200A"}, plan_steps=16)
        store.finish_run(1, "interrupted", "stopped by the user before step 0")
    assert main(["resume", "--db", str(db)]) == 2
    err = capsys.readouterr().err
    assert "meter Konica Minolta CL-200A; opened now: rig 'virtual': dimmer " in err
    assert f"meter {METER_IDENTITY}; resuming would mix their data" in err
    assert "EMULATED" in METER_IDENTITY
    with Store(db) as store:
        assert store.run(1).status == "interrupted"


def test_the_report_names_the_change_and_the_steps_measured_after_it():
    from rig.report.sections import device_changes_html

    run = {"device_changes": [{"at": "2026-12-21T18:00:00+00:00",
                               "changed": {"meter": ["CL-200A serial 1", "CL-200A <2>"]},
                               "steps_after": [7, 8, 9]}]}
    assert device_changes_html(run) == (
        '<p class="device-change"><strong>Devices changed</strong> at '
        "2026-12-21T18:00:00+00:00 (resumed with --accept-device-change): meter: CL-200A "
        "serial 1 &rarr; CL-200A &lt;2&gt;. 3 step(s) measured after it: 7, 8, 9.</p>")
    assert device_changes_html({}) == ""  # a run on its own instruments: nothing said
