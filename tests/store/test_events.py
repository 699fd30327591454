"""Every event is checked against its stream's descriptor, and nothing measured is dropped."""

import numpy as np
import pytest

from rig.campaign.plan import Step
from rig.config.campaigns import campaign_from_toml, load_campaign
from rig.config.rigs import load_rig
from rig.errors import StoreError
from rig.run import session
from rig.run.events import EVENT_DATA
from rig.store.readers import meter_frame, spectra_frame
from rig.store.schema import STREAM_DATA_KEYS
from rig.store.store import Store
from tests.store.events import meter_data, spectrum_data

STEP = Step(0, "pattern", (1, 2, 3, 4), 0)


@pytest.fixture
def store(db):
    with Store(db) as opened:
        yield opened


def run(store, streams=("meter", "spectrometer")) -> int:
    return store.start_run(campaign_name="c", campaign_toml="", rig_toml="", streams=streams,
                           virtual=True)


@pytest.mark.parametrize("stream,data,message", [
    ("meter", meter_data(battery_low=None) | {}, "'battery_low' .boolean.: is None"),
    ("meter", {k: v for k, v in meter_data().items() if k != "Ev_lx"}, "missing Ev_lx"),
    ("meter", meter_data() | {"lux": 3.0}, "unknown lux"),
    ("meter", meter_data(X="12"), "'X' .number.: '12' is not a number"),
    ("meter", meter_data(Y=float("nan")), "'Y' .number.: nan is not finite"),
    ("meter", meter_data(low_luminance=1), "'low_luminance' .boolean.: 1 is not a boolean"),
    ("meter", meter_data(raw_frames=b"\x02"), "'raw_frames' .string."),
    ("spectrometer", spectrum_data(np.ones(5), averages=1.5), "'averages' .integer."),
    ("spectrometer", spectrum_data(np.ones(5)) | {"wavelength_nm": np.arange(6.0)},
     "has 6 values, but wavelength_count is 5"),
    ("spectrometer", spectrum_data(np.ones(3)) | {"wavelength_nm": np.array([380., 381, 390])},
     "not a uniform increasing grid"),
    ("spectrometer", spectrum_data(np.ones((2, 3))), "expected a non-empty 1-D array"),
])
def test_an_event_off_its_descriptor_is_refused_naming_the_key(store, stream, data, message):
    run_id = run(store)
    with pytest.raises(StoreError, match=message):
        store.record_event(run_id, stream, STEP, data)
    assert store.done_steps(run_id, stream) == set()


def test_nullable_keys_take_none(store):
    run_id = run(store)
    assert store.record_event(run_id, "meter", STEP, meter_data(error_code=None))
    assert store.record_event(run_id, "spectrometer", STEP, spectrum_data(np.ones(4)))


def test_each_instrument_s_reading_maps_onto_exactly_its_descriptor():
    from drivers.cl200a import MeterReading
    from drivers.specbos import SpectrumReading

    meter = MeterReading(1.0, 2.0, 3.0, 2.0, 0.2, 0.3, " ", False, True, "id", (b"f",))
    spectrum = SpectrumReading(np.arange(380.0, 385.0), np.ones(5), 12.5, 2, (1.0, 2.0, 3.0),
                               "id", ("a", "b"), (), True)
    for stream, reading in (("meter", meter), ("spectrometer", spectrum)):
        assert set(EVENT_DATA[stream](reading)) == set(STREAM_DATA_KEYS[stream])


@pytest.fixture(scope="module")
def virtual_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("events")
    db = root / "lab.sqlite"
    fixtures = __import__("pathlib").Path(__file__).resolve().parents[2] / "fixtures"
    char = session.start(db, load_campaign(fixtures / "campaigns" / "characterize-small.toml"),
                         load_rig("virtual"), progress=None)
    lab = root / "lab.toml"
    from rig.config.virtual_lab import default_config_text

    lab.write_text(default_config_text().replace("digits = 4", "digits = 3"))
    grid = session.start(db, load_campaign("quick"), load_rig("virtual"), lab_path=lab,
                         progress=None)
    assert char.status == grid.status == "completed"
    return db, char.run_id, grid.run_id


def test_nothing_the_spectrometer_said_is_dropped(virtual_runs):
    db, char, _ = virtual_runs
    with Store(db) as store:
        spectra = spectra_frame(store, char)
    assert spectra["averages"].eq(1).all() and spectra["saturated"].eq(False).all()
    # the model's automatic integration: longer for dimmer light, capped at its ceiling
    times = spectra.set_index(["kind", "level_R", "level_G", "level_B", "level_Y"])
    dark = times.loc[("dark", 0, 0, 0, 0), "integration_time_s"]
    bright = times.loc[("pattern", 0, 1000, 0, 0), "integration_time_s"]
    assert dark == pytest.approx(5.0) and 0.002 <= bright < dark
    assert spectra["integration_time_s"].nunique() > 10
    # the header is kept as the instrument sent it (the emulator's says saturation; the
    # integration time is read back with *para:tint?, as a real specbos's header omits it)
    assert spectra["raw_header"].str.endswith("380 780 1 nm, aver 1").all()  # the header kept


def test_the_meter_s_flags_are_kept_and_the_lab_s_digits_act(virtual_runs):
    db, _, grid = virtual_runs
    with Store(db) as store:
        readings = meter_frame(store, grid)
    assert readings["battery_low"].eq(False).all()
    for value in readings[["X", "Y", "Z"]].to_numpy().ravel():
        mantissa = f"{value:.6e}".split("e")[0].replace(".", "").rstrip("0")
        assert len(mantissa) <= 3, value  # digits = 3 in this lab


def test_a_characterisation_run_lists_no_meter(virtual_runs):
    db, char, grid = virtual_runs
    with Store(db) as store:
        assert set(store.run(char).device_identities) == {"dimmer", "spectrometer"}
        assert set(store.run(grid).device_identities) == {"dimmer", "meter"}


def test_the_campaign_is_parsed_once(monkeypatch, tmp_path):
    import rig.config.campaigns as campaigns
    import rig.config.toml as toml

    path = tmp_path / "c.toml"
    path.write_text(load_campaign("quick").toml_text)
    calls = []
    original = toml.parse_toml
    monkeypatch.setattr(toml, "parse_toml", lambda *a: calls.append(a) or original(*a))
    monkeypatch.setattr(campaigns, "parse_toml", toml.parse_toml)
    load_campaign(path)
    assert len(calls) == 1
    campaign_from_toml(path.read_text(), path)
    assert len(calls) == 2
