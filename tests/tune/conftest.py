"""A characterisation on the virtual lab that the tune tests share, and random reachable
targets."""

import shutil

import pytest

from rig.config.campaigns import load_campaign
from rig.config.rigs import load_rig
from rig.run.session import start
from rig.tune.request import TuneRequest


@pytest.fixture(scope="session")
def char_store(tmp_path_factory):
    """A store holding run 1: characterize-quick on the virtual lab (81 spectra)."""
    path = tmp_path_factory.mktemp("tune-char") / "lab.sqlite"
    outcome = start(path, load_campaign("characterize-quick"), load_rig("virtual"),
                    progress=None)
    assert outcome.status == "completed"
    return path


@pytest.fixture
def lab_db(char_store, tmp_path):
    """A copy of the characterisation store to tune in."""
    path = tmp_path / "lab.sqlite"
    shutil.copy(char_store, path)
    return path


def random_targets(db, count: int, seed: int) -> list[str]:
    """``count`` targets the luminaire's model reaches, as ``rig bench tune`` draws them."""
    from rig.bench.tune import random_targets as draw
    from rig.tune.model import tune_model

    return draw(tune_model(db, TuneRequest("E=1,x=0.3,y=0.3", 1)).tables, count, seed)
