"""The runner on the virtual lab: records, determinism, device faults and policies."""

import numpy as np
import pytest

from rig.config.rigs import load_rig
from rig.errors import RunLockedError
from rig.run import session
from rig.run.session import run_lock
from rig.store.readers import failures_frame, meter_frame
from rig.store.store import Store
from tests.campaign.runs import assert_same_results, campaign, quick_timeouts_rig


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    """The reliability campaign run once without faults: what every other run must equal."""
    db = tmp_path_factory.mktemp("reference") / "lab.sqlite"
    outcome = session.start(db, campaign(), quick_timeouts_rig(), progress=None)
    assert outcome.status == "completed"
    return db


def test_a_run_stores_one_row_per_step_and_its_whole_record(reference_run):
    plan = campaign()
    with Store(reference_run) as store:
        record = store.run(1)
        meter = meter_frame(store, 1)
        levels, wavelength_nm, spectra = store.spectra_array(1)
    assert record.status == "completed" and record.virtual
    assert record.campaign_toml == plan.toml_text
    assert "[dimmer]" in record.rig_toml and record.lab_toml.startswith("# The virtual lab")
    assert record.software_version and record.stopped_at >= record.started_at
    assert set(record.device_identities) == {"dimmer", "meter", "spectrometer"}
    assert "EMULATED" in record.device_identities["spectrometer"]
    assert len(meter) == len(spectra) == plan.step_count() == 174
    assert not meter.duplicated(["step_index", "repeat"]).any()
    assert wavelength_nm[0] == 380 and wavelength_nm[-1] == 780 and spectra.shape[1] == 401
    with Store(reference_run) as store:  # each stream's descriptor names its units
        descriptors = store.descriptors(1)
    assert descriptors["meter"]["Ev_lx"]["units"] == "lx"
    assert descriptors["spectrometer"]["spectral_values"]["units"] == "W/(m^2 nm)"
    # the reference pattern is measured first, every 20 patterns and last
    assert (meter["kind"] == "reference").sum() == 2 * (1 + 5)


def test_a_virtual_run_ends_at_its_safe_levels_read_back(reference_run):
    with Store(reference_run) as store:
        messages = [message for _, message in store.run_log(1)]
    assert messages[1] == "safe state pending: driving the luminaires (safe levels " \
                          "luminaire 0 0 0 0)"
    assert messages[-2:] == ["completed", "safe state confirmed: luminaire 0 0 0 0 read back"]


def test_readings_follow_the_light(reference_run):
    with Store(reference_run) as store:
        meter = meter_frame(store, 1)
    patterns = meter[meter["kind"] == "pattern"]
    dim = patterns[(patterns[["level_R", "level_G", "level_B", "level_Y"]] == 100).all(axis=1)]
    bright = patterns[(patterns[["level_R", "level_G", "level_B", "level_Y"]] == 1000).all(axis=1)]
    assert bright["Ev_lx"].mean() > 5 * dim["Ev_lx"].mean()
    # four significant digits, as the meter's protocol carries them
    for value in patterns["Ev_lx"]:
        assert len(f"{value:.4g}".replace(".", "").lstrip("0")) <= 4
    # repeats differ by the meter's noise, as rig/builtin/virtual_lab.toml states it (floor
    # 0.1 lx, 0.2 % relative): the difference of two readings has sigma * sqrt(2), so its
    # z-scores have a standard deviation of 1, which 81 pairs estimate to within
    # 3 / sqrt(2 * 81) = 0.24 (a meter without noise gives 0, one twice as noisy 2)
    first = patterns[patterns["repeat"] == 0]["Ev_lx"].to_numpy()
    second = patterns[patterns["repeat"] == 1]["Ev_lx"].to_numpy()
    sigma = np.hypot(0.1, 0.002 * first) * np.sqrt(2)
    z = (first - second) / sigma
    assert len(z) == 81 and abs(z.std() - 1.0) < 3 / np.sqrt(2 * len(z)), z.std()
    assert abs(z.mean()) < 3 / np.sqrt(len(z)), z.mean()  # and no bias between repeats
    assert np.all(np.abs(first - second) < 5 * sigma)


def test_the_same_seed_gives_the_same_results(reference_run, tmp_path):
    session.start(tmp_path / "again.sqlite", campaign(), quick_timeouts_rig(), progress=None)
    assert_same_results(reference_run, tmp_path / "again.sqlite")


def test_meter_timeout_mid_run_is_retried_and_the_results_stand(reference_run, tmp_path):
    db = tmp_path / "lab.sqlite"
    outcome = session.start(db, campaign(on_device_error='"retry"', retries=2),
                            quick_timeouts_rig(), faults={"meter": "no-reply@xyz#40"},
                            progress=None)
    assert outcome.status == "completed"
    with Store(db) as store:
        log = [message for _, message in store.run_log(1)]
    assert any("attempt 1/3 failed" in m and "meter" in m for m in log)
    assert_same_results(reference_run, db)


def test_dimmer_reset_mid_run_is_detected_and_the_levels_applied_again(reference_run, tmp_path):
    db = tmp_path / "lab.sqlite"
    outcome = session.start(db, campaign(), quick_timeouts_rig(),
                            faults={"dimmer": "reset@read#30"}, progress=None)
    assert outcome.status == "completed"
    assert_same_results(reference_run, db)


def test_disconnect_stops_the_run_cleanly_and_resume_completes_it(reference_run, tmp_path):
    db = tmp_path / "lab.sqlite"
    outcome = session.start(db, campaign(), quick_timeouts_rig(),
                            faults={"spectrometer": "disconnect@init#50"}, progress=None)
    assert outcome.status == "failed"
    assert "spectrometer" in outcome.reason and "step" in outcome.reason
    with Store(db) as store:
        failures = failures_frame(store, 1)
        stored_before = len(store.done_steps(1))
    assert failures["device"].tolist() == ["spectrometer"]
    # the spectrometer fails at its 50th *init, step 49's: steps 0-48 are stored
    assert stored_before == 49
    resumed = session.resume(db, progress=None)
    assert resumed.status == "completed"
    assert resumed.measured == 174 - stored_before
    assert_same_results(reference_run, db)


def test_skip_policy_records_the_failure_and_goes_on(tmp_path):
    db = tmp_path / "lab.sqlite"
    outcome = session.start(db, campaign(on_device_error='"skip"'), quick_timeouts_rig(),
                            faults={"meter": "error=5@xyz#10"}, progress=None)
    assert outcome.status == "completed" and outcome.skipped == 1
    with Store(db) as store:
        failures = failures_frame(store, 1)
        assert len(meter_frame(store, 1)) == 173
    assert failures.loc[0, "device"] == "meter"
    assert "over range" in failures.loc[0, "message"]


def test_a_second_runner_on_the_same_run_is_refused(db):
    with Store(db) as store:
        run_id = store.start_run(campaign_name="c", campaign_toml="", rig_toml="",
                                 streams=("meter",), virtual=True)
    with run_lock(db, run_id):
        with pytest.raises(RunLockedError, match="another process"):
            with run_lock(db, run_id):
                pass
    with run_lock(db, run_id):  # released
        pass


def test_a_completed_run_cannot_be_resumed(reference_run):
    from rig.errors import RigError

    with pytest.raises(RigError, match="every run is completed"):
        session.resume(reference_run, progress=None)


def test_a_campaign_reading_an_instrument_the_rig_lacks_is_refused(tmp_path):
    from rig.config.rigs import rig_from_toml
    from rig.errors import InputError

    text = load_rig("virtual").toml_text
    no_spectro = rig_from_toml(text[: text.index("[spectrometer]")], "no-spectro.toml")
    with pytest.raises(InputError, match="spectrometer not configured"):
        session.start(tmp_path / "x.sqlite", campaign(), no_spectro, progress=None)
