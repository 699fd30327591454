"""``rig tune --scene --sensor``: the target at a sensor of the virtual lab's room, predicted
through the room's per-channel transport, the virtual lab's meter standing there and
reading its own (warm) luminaire through the same transport and its own filters."""

import json

import numpy as np
import pytest

from rig.builtin import builtin_file
from rig.config.virtual_lab import load_virtual_lab
from rig.tune.model import scene_meter_optics, tune_model
from rig.tune.request import TuneRequest

ROOM = str(builtin_file("scenes", "virtual-lab-room.toml"))


@pytest.fixture(autouse=True)
def transport_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path_factory.getbasetemp() / "cache"))


def test_a_desk_target_converges_through_the_room(lab_db, rig):
    # 150 lx is more than the luminaire gives on its axis at the meter's 5 m (43 lx at most)
    code, out, err = rig("tune", "--db", lab_db, "--characterization", 1, "--target",
                         "E=150,cct=3500", "--scene", ROOM, "--sensor", "desk",
                         "--warmup-s", 1800, "--max-steps", 5, "--json")
    assert code == 0, err
    result = json.loads(out)
    assert result["converged"] and result["target"]["sensor"] == "desk"
    assert result["final"]["delta_e"] <= 0.5 and abs(result["final"]["e_error"]) <= 0.01
    code, _, err = rig("tune", "--db", lab_db, "--characterization", 1, "--target",
                       "E=150,cct=3500", "--sensor", "desk")
    assert code == 2 and "--scene SCENE.toml and --sensor NAME go together" in err
    code, _, err = rig("tune", "--db", lab_db, "--characterization", 1, "--target",
                       "E=150,cct=3500", "--scene", ROOM, "--sensor", "sofa")
    assert code == 2 and "no such sensor" in err and "desk" in err


def test_the_labs_meter_in_the_room_reads_what_the_transport_predicts(lab_db):
    """The lab's optics at the desk, given the characterised spectrum of a pattern, read
    the model's prediction there within the meter's filter mismatch (f1' 2.6 %), and ten
    times what the axis meter would."""
    request = TuneRequest("E=150,cct=3500", 1, scene=ROOM, sensor="desk")
    model = tune_model(lab_db, request)
    axis = tune_model(lab_db, TuneRequest("E=15,cct=3500", 1))
    optics = scene_meter_optics(model, load_virtual_lab())
    for levels in ([500, 500, 500, 500], [1000, 200, 0, 700], [0, 800, 900, 100]):
        spectrum = model.spectra([levels])[0]
        read = optics(spectrum)[0]
        predicted = model.tables.XYZ([levels])[0]
        np.testing.assert_allclose(read, predicted, rtol=0.04)
        assert read[1] > 5 * axis.tables.XYZ([levels])[0][1]
