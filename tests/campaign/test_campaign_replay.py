"""Replay-driven CI: a campaign run from recorded traffic alone stores what the recorded
run stored. No emulator runs here: the rig's ports are ``replay://`` cassettes."""

import pandas as pd

from rig.config.campaigns import load_campaign
from rig.config.rigs import load_rig
from rig.run import session
from rig.store.store import Store
from tests.campaign.record_campaign_cassettes import CAMPAIGN, CASSETTES, ROOT, export_results


def test_the_campaign_replays_to_exactly_the_recorded_results(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)  # the rig's replay:// paths are relative to the repository
    db = tmp_path / "replayed.sqlite"
    campaign = load_campaign(CAMPAIGN)
    outcome = session.start(db, campaign, load_rig(CASSETTES / "rig.toml"), progress=None)
    assert outcome.status == "completed" and outcome.measured == campaign.step_count() == 19
    with Store(db) as store:
        record = store.run(outcome.run_id)
    assert record.virtual  # the cassettes hold emulated devices' traffic
    assert all("EMULATED" in identity for identity in record.device_identities.values())
    export_results(db, outcome.run_id, tmp_path)
    for stream in ("meter", "spectrometer"):
        replayed = pd.read_csv(tmp_path / f"expected-{stream}.csv", dtype=str)
        recorded = pd.read_csv(CASSETTES / f"expected-{stream}.csv", dtype=str)
        pd.testing.assert_frame_equal(replayed, recorded)


def test_a_changed_campaign_no_longer_matches_the_cassettes(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    changed = load_campaign(CAMPAIGN).toml_text.replace("levels = [100, 1000]",
                                                        "levels = [100, 900]")
    from rig.config.campaigns import campaign_from_toml

    outcome = session.start(tmp_path / "x.sqlite", campaign_from_toml(changed, "changed.toml"),
                            load_rig(CASSETTES / "rig.toml"), progress=None)
    assert outcome.status == "failed"
    # the first pattern with the changed level, step 2 (R, G, B 100, Y 900), is the dimmer's
    # 6th write: its Modbus frame differs from the recorded one (Y = 1000, 0x03e8) in the low
    # byte of Y, byte 14 (0x84 of 900 = 0x0384)
    assert outcome.reason.startswith("step 2: dimmer: set levels: replay "), outcome.reason
    assert ("dimmer.jsonl: write #6 differs at byte offset 14: expected "
            "'\\x01\\x10\\x00\\x00\\x00\\x04\\x08\\x00d\\x00d\\x00d\\x03\\xe8") in outcome.reason
    assert ("actual '\\x01\\x10\\x00\\x00\\x00\\x04\\x08\\x00d\\x00d\\x00d\\x03\\x84"
            in outcome.reason)
