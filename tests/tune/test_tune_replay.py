"""Replay-driven CI for ``rig tune``: the tune recorded in fixtures/cassettes/tune, run again
from its cassettes alone (no emulator behind the rig's ``replay://`` ports), takes the same
steps and stores the same values; a tune that would step elsewhere breaks the replay."""

import shutil

from rig.config.rigs import load_rig
from rig.store.store import Store
from rig.tune import session
from rig.tune.request import TuneRequest
from tests.tune.record_tune_cassettes import CASSETTES, REQUEST, ROOT, stored_steps_json


def test_a_replayed_tune_takes_the_recorded_steps(char_store, tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)  # the rig's replay:// paths are relative to the repository
    db = tmp_path / "replayed.sqlite"
    shutil.copy(char_store, db)
    outcome = session.start(db, REQUEST, load_rig(CASSETTES / "rig.toml"), progress=None)
    assert outcome.converged and outcome.status == "completed"
    with Store(db) as store:
        record = store.run(outcome.run_id)
    assert record.virtual and record.run_kind == "tune"  # the cassettes hold emulated traffic
    assert stored_steps_json(db, outcome.run_id) == \
        (CASSETTES / "expected-steps.json").read_text()


def test_another_objective_no_longer_matches_the_cassettes(char_store, tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    db = tmp_path / "changed.sqlite"
    shutil.copy(char_store, db)
    changed = TuneRequest(REQUEST.target, 1, objective="flux", warmup_s=REQUEST.warmup_s,
                          settle_s=0.0)
    outcome = session.start(db, changed, load_rig(CASSETTES / "rig.toml"), progress=None)
    assert outcome.status == "failed" and "differs at byte offset" in outcome.reason
