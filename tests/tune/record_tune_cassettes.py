"""Record a tune's device traffic on the virtual lab, for replay-driven CI.

``python -m tests.tune.record_tune_cassettes`` characterises the virtual lab
(``characterize-quick``, as ``tests/tune/conftest.py`` does), runs :data:`REQUEST` on the
``virtual-serial`` rig (the dimmer on Modbus RTU, so pyserial records it) with its
traffic recorded into ``fixtures/cassettes/tune/``, and writes the steps it stored
beside the cassettes (``expected-steps.json``), which ``tests/tune/test_tune_replay.py``
must reproduce from the cassettes alone. Rerun it after a change to the drivers, the
loop, the model step or the virtual lab.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from rig.config.campaigns import load_campaign
from rig.config.rigs import load_rig
from rig.run.session import start
from rig.tune import session
from rig.tune.request import TuneRequest
from rig.tune.summary import tune_summary

ROOT = Path(__file__).resolve().parents[2]
CASSETTES = ROOT / "fixtures" / "cassettes" / "tune"
REQUEST = TuneRequest("E=25,cct=3200", 1, warmup_s=1800.0, settle_s=0.0)


def stored_steps_json(db, run_id: int) -> str:
    """The run's steps as stored (levels, predicted, measured, ΔE, E error), as JSON text."""
    return json.dumps(tune_summary(db, run_id)["steps"], indent=1, sort_keys=True) + "\n"


def main() -> None:
    for old in CASSETTES.glob("*.jsonl"):
        old.unlink()
    with tempfile.TemporaryDirectory() as tmp:
        db = Path(tmp) / "recorded.sqlite"
        assert start(db, load_campaign("characterize-quick"), load_rig("virtual"),
                     progress=None).status == "completed"
        outcome = session.start(db, REQUEST, load_rig("virtual-serial"), record_dir=CASSETTES,
                                progress=None)
        assert outcome.converged, outcome
        (CASSETTES / "expected-steps.json").write_text(stored_steps_json(db, outcome.run_id))
    print(f"recorded {sorted(p.name for p in CASSETTES.iterdir())} in {CASSETTES}")


if __name__ == "__main__":
    main()
