"""Store schema 4: many meter heads per step (``meter_readings.head`` in the key), every
luminaire's levels with each event (``setting``), several heads' events of a step in one
transaction, on both backends; exported and synced with their head and setting."""

import dataclasses

import numpy as np
import pandas as pd
import pytest

from rig.campaign.plan import Step
from rig.errors import InputError, StoreError
from rig.store.export import export_run
from rig.store.readers import heads_frame, meter_frame, stream_frame
from rig.store.schema import SCHEMA_VERSION
from rig.store.settings import decode_setting, encode_setting, setting_json
from rig.store.spool import Spool
from rig.store.store import Store
from tests.store.events import meter_data, spectrum_data
from tests.stores import count, execute

HEADS = ("desk-1", "desk-2", "desk-3")
CHANNELS_OF = {"L1": ("R", "G", "B", "Y"), "L2": ("W",)}


def office_step(i: int, repeat: int = 0) -> Step:
    """A many-luminaire step: L1 shows the pattern, L2 (one white channel) a level."""
    return Step(i, "pattern", (10 * i, 0, 0, 0), repeat,
                setting=(("L1", (10 * i, 0, 0, 0)), ("L2", (100 + i,))))


def text(step: Step) -> str:
    return setting_json(step.setting, CHANNELS_OF)


def readings(i: int, heads=HEADS) -> list[tuple[str, dict]]:
    """One reading per head, each its own illuminance (head k reads (i + 1) * (k + 1) lx)."""
    return [(head, meter_data(X=0.9 * (i + 1) * (k + 1), Y=float((i + 1) * (k + 1)),
                              Z=1.1 * (i + 1) * (k + 1), raw_frames=f"{head} {i}"))
            for k, head in enumerate(heads)]


def new_run(store, streams=("meter",)) -> int:
    return store.start_run(campaign_name="gains", campaign_toml="", rig_toml="",
                           streams=streams, virtual=True)


def record(store, run_id, steps, spectra=False) -> None:
    for i in steps:
        step = office_step(i)
        assert store.record_events(run_id, "meter", step, readings(i), setting=text(step)) == 3
        if spectra:
            assert store.record_event(run_id, "spectrometer", step,
                                      spectrum_data(np.arange(1.0, 6.0) * i),
                                      setting=text(step))


# -- the setting's text -----------------------------------------------------------------

def test_a_setting_is_compact_json_with_sorted_keys_and_round_trips():
    setting = {"L2": {"W": 1000}, "L1": {"R": 100, "G": 0, "B": 0, "Y": 7}}
    stored = encode_setting(setting)
    assert stored == '{"L1":{"B":0,"G":0,"R":100,"Y":7},"L2":{"W":1000}}'
    assert decode_setting(stored) == setting and decode_setting(None) is None
    assert encode_setting(decode_setting(stored)) == stored
    assert setting_json((("L2", (1000,)), ("L1", (100, 0, 0, 7))), CHANNELS_OF) == stored
    assert setting_json(None, CHANNELS_OF) is None


@pytest.mark.parametrize("setting, message", [
    ({}, "non-empty mapping of luminaire"),
    ({"L1": {}}, "luminaire 'L1'.*non-empty mapping of channel"),
    ({"": {"R": 1}}, "luminaire name '': expected a non-empty string"),
    ({"L1": {"R": True}}, "channel 'R': level True: expected an integer >= 0"),
    ({"L1": {"R": -1}}, "level -1: expected an integer >= 0"),
    ({"L1": {"R": 1.0}}, "level 1.0: expected an integer"),
    ({"L1": {3: 1}}, "channel name 3"),
    ([("L1", (1, 2))], "expected a non-empty mapping"),
])
def test_a_setting_that_is_not_levels_by_luminaire_and_channel_is_refused(setting, message):
    with pytest.raises(StoreError, match=message):
        encode_setting(setting)


@pytest.mark.parametrize("stored, message", [
    ("{", "is not JSON"), ("[1, 2]", "non-empty mapping"), ('{"L1": {"R": 0.5}}', "0.5"),
])
def test_a_stored_text_that_is_no_setting_is_refused(stored, message):
    with pytest.raises(StoreError, match=message):
        decode_setting(stored)


def test_a_step_s_levels_must_fit_its_luminaire_s_channels():
    with pytest.raises(StoreError, match="'L2' has 2 level.*for its 1 channel.*W"):
        setting_json((("L2", (1, 2)),), CHANNELS_OF)
    with pytest.raises(StoreError, match="luminaire 'L9' is not among the rig's luminaires "
                       ".L1, L2."):
        setting_json((("L9", (1,)),), CHANNELS_OF)
    with pytest.raises(StoreError, match="'L1' is given twice"):
        setting_json((("L1", (1, 0, 0, 0)), ("L1", (2, 0, 0, 0))), CHANNELS_OF)


def test_a_step_keeps_its_fields_and_stays_hashable_with_a_setting():
    fields = [f.name for f in dataclasses.fields(Step)]
    assert fields == ["index", "kind", "levels", "repeat", "setting"]
    assert Step(0, "dark", (0, 0, 0, 0), 0).setting is None
    step = office_step(2)
    assert hash(step) == hash(office_step(2)) and len({step, office_step(2)}) == 1
    with pytest.raises(dataclasses.FrozenInstanceError):
        step.setting = None


# -- schema 4 on both backends ----------------------------------------------------------

def test_schema_4_keys_a_meter_reading_by_its_head_and_gives_every_event_a_setting(db):
    with Store(db) as store:
        run_id = new_run(store, ("meter", "spectrometer"))
        assert store.rows("SELECT version FROM schema_version")[1] == [(SCHEMA_VERSION,)]
        assert SCHEMA_VERSION == 4
        for table in ("meter_readings", "spectra", "tune_steps"):
            names, _ = store.rows(f"SELECT * FROM {table} WHERE run_id = -1")
            assert "setting" in names and ("head" in names) == (table == "meter_readings")
    # written beneath the store, as an older writer would: the head is '' by default, the
    # setting NULL, and the key is (run, step, repeat, head)
    columns = ("run_id, step_index, repeat, kind, level_R, level_G, level_B, level_Y, X, Y, "
               "Z, Ev_lx, cie_x, cie_y, low_luminance, raw_frames, measured_at")
    row = (run_id, 0, 0, "pattern", 1, 2, 3, 4, 1.0, 2.0, 3.0, 2.0, 0.3, 0.3, False, "", "t")
    insert = f"INSERT INTO meter_readings ({columns}) VALUES ({', '.join('?' * len(row))})"
    execute(db, insert, row)
    assert execute(db, "SELECT head, setting FROM meter_readings") == [("", None)]
    with pytest.raises(Exception, match="(?i)unique"):
        execute(db, insert, row)
    execute(db, insert.replace("(run_id,", "(head, run_id,").replace("VALUES (", "VALUES (?, "),
            ("desk-2", *row))
    assert count(db, "meter_readings") == 2


def test_two_heads_of_one_step_are_stored_together_and_make_the_step_done(db):
    with Store(db) as store:
        run_id = new_run(store)
        step = office_step(1)
        assert store.record_events(run_id, "meter", step, readings(1, HEADS[:2]),
                                   setting=text(step)) == 2
        assert store.done_steps(run_id) == {(1, 0)}
        # again: nothing new, as record_event; a head added later is stored
        assert store.record_events(run_id, "meter", step, readings(1, HEADS[:2]),
                                   setting=text(step)) == 0
        assert store.record_event(run_id, "meter", step, readings(1)[0][1], head="desk-1",
                                  setting=text(step)) is False
        assert store.record_event(run_id, "meter", step, readings(1)[2][1], head="desk-3",
                                  setting=text(step)) is True
        frame = meter_frame(store, run_id)
    assert frame["head"].tolist() == list(HEADS)  # ordered by step, repeat, head
    assert frame["Y"].tolist() == [2.0, 4.0, 6.0]  # each head's own reading, the first kept
    assert set(frame["setting"]) == {'{"L1":{"B":0,"G":0,"R":10,"Y":0},"L2":{"W":101}}'}


def test_one_head_runs_store_as_before(db):
    with Store(db) as store:
        run_id = new_run(store)
        assert store.record_event(run_id, "meter", Step(0, "pattern", (1, 2, 3, 4), 0),
                                  meter_data())
        frame = meter_frame(store, run_id)
    assert frame["head"].tolist() == [""] and frame["setting"].tolist() == [None]


def test_a_failing_event_amid_a_step_s_heads_leaves_nothing_of_the_step(db):
    with Store(db) as store:
        run_id = new_run(store)
        step = office_step(0)
        bad = readings(0)
        bad[1] = (bad[1][0], meter_data(Y=float("nan")))
        with pytest.raises(StoreError, match="'Y' .number.: nan is not finite"):
            store.record_events(run_id, "meter", step, bad, setting=text(step))
        assert count(db, "meter_readings", run_id) == 0
        # refused by the database mid-transaction: desk-2 is stored under another setting
        # (the plan changed), so desk-1, written before it in the same transaction, goes too
        other = dataclasses.replace(step, setting=(("L1", (0, 0, 0, 0)), ("L2", (5,))))
        assert store.record_event(run_id, "meter", step, readings(0)[1][1], head="desk-2",
                                  setting=text(other))
        with pytest.raises(StoreError, match="step 0 repeat 0 head 'desk-2' is stored as "
                           r"pattern \(0, 0, 0, 0\), now given as pattern \(0, 0, 0, 0\) "
                           r'\(setting .*"W":5.*now .*"W":100.*plan has changed'):
            store.record_events(run_id, "meter", step, readings(0), setting=text(step))
        assert execute(db, "SELECT head FROM meter_readings") == [("desk-2",)]
        assert store.done_steps(run_id) == {(0, 0)}


@pytest.mark.parametrize("events, message", [
    ([("desk-1", meter_data()), ("desk-1", meter_data())], "head.s. 'desk-1' given twice"),
    ([], "expected a non-empty list of .head, data."),
    ({"desk-1": meter_data()}, "expected a non-empty list of .head, data."),
    ([(1, meter_data())], "head a string; got head 1"),
    ([meter_data()], "head a string; got head None"),
])
def test_events_that_do_not_name_one_head_each_are_refused(db, events, message):
    with Store(db) as store:
        run_id = new_run(store)
        with pytest.raises(StoreError, match=message):
            store.record_events(run_id, "meter", office_step(0), events,
                                setting=text(office_step(0)))
        assert store.done_steps(run_id) == set()


def test_only_meter_readings_have_heads(db):
    with Store(db) as store:
        run_id = new_run(store, ("spectrometer",))
        with pytest.raises(StoreError, match="head 'desk-1': only the meter stream has heads"):
            store.record_event(run_id, "spectrometer", office_step(0),
                               spectrum_data(np.ones(3)), head="desk-1",
                               setting=text(office_step(0)))
        assert store.record_event(run_id, "spectrometer", office_step(0),
                                  spectrum_data(np.ones(3)), setting=text(office_step(0)))
        frame = stream_frame(store, run_id, "spectrometer")
    assert "head" not in frame and decode_setting(frame["setting"].iloc[0]) == {
        "L1": {"R": 0, "G": 0, "B": 0, "Y": 0}, "L2": {"W": 100}}


def test_where_the_setting_comes_from(db):
    """Given, it is stored (canonical); else the step's own when it is a text or a mapping;
    a Step's level tuples lack the channel names, so they are refused, naming the helper."""
    mapping = {"L2": {"W": 3}, "L1": {"R": 1, "G": 0, "B": 0, "Y": 0}}

    @dataclasses.dataclass(frozen=True)
    class NamedStep:
        index: int
        kind: str
        levels: tuple
        repeat: int
        setting: object

    with Store(db) as store:
        run_id = new_run(store)
        store.record_event(run_id, "meter", Step(0, "pattern", (1, 0, 0, 0), 0), meter_data(),
                           setting=mapping)
        store.record_event(run_id, "meter", NamedStep(1, "pattern", (1, 0, 0, 0), 0,
                                                      encode_setting(mapping)), meter_data())
        store.record_event(run_id, "meter", NamedStep(2, "pattern", (1, 0, 0, 0), 0, mapping),
                           meter_data())
        store.record_event(run_id, "meter", Step(3, "pattern", (1, 0, 0, 0), 0), meter_data(),
                           setting=' { "L2": {"W": 3}, "L1": {"Y": 0, "B": 0, "G": 0, "R": 1}}')
        with pytest.raises(StoreError, match=r"the step's setting \(L1, L2\) holds levels "
                           r"without their channel names; pass setting=setting_json"):
            store.record_event(run_id, "meter", office_step(4), meter_data())
        with pytest.raises(StoreError, match="level -1"):
            store.record_event(run_id, "meter", office_step(4), meter_data(),
                               setting={"L1": {"R": -1}})
        frame = meter_frame(store, run_id)
    assert frame["setting"].tolist() == [encode_setting(mapping)] * 4


def test_the_heads_frame_decodes_the_setting_into_one_column_per_luminaire_channel(db):
    with Store(db) as store:
        run_id = new_run(store)
        record(store, run_id, range(3))
        store.record_events(run_id, "meter", Step(3, "dark", (0, 0, 0, 0), 0), readings(3),
                            setting={"L1": {"R": 0, "G": 0, "B": 0, "Y": 0}})  # L2 absent
        frame = heads_frame(store, run_id)
        two = heads_frame(store, run_id, heads=("desk-3", "desk-1"))
        with pytest.raises(InputError, match="no readings of head.s. 'desk-9' .it has "
                           "'desk-1', 'desk-2', 'desk-3'."):
            heads_frame(store, run_id, heads=("desk-9",))
    assert list(frame.columns[:14]) == [
        "step_index", "repeat", "head", "kind", "level_R", "level_G", "level_B", "level_Y",
        "L1.B", "L1.G", "L1.R", "L1.Y", "L2.W", "X"]
    assert len(frame) == 12 and frame["head"].tolist()[:3] == list(HEADS)
    assert frame["L1.R"].tolist() == [0] * 3 + [10] * 3 + [20] * 3 + [0] * 3
    assert frame["L2.W"].dtype == "Int64" and frame["L2.W"].isna().tolist() == [False] * 9 + [
        True] * 3
    assert frame["setting"].iloc[4] == {"L1": {"B": 0, "G": 0, "R": 10, "Y": 0},
                                        "L2": {"W": 101}}
    assert two["head"].tolist() == ["desk-3", "desk-1"] * 4
    assert two["Y"].tolist() == [3.0, 1.0, 6.0, 2.0, 9.0, 3.0, 12.0, 4.0]


def test_a_one_luminaire_run_s_heads_frame_has_no_setting_columns(db):
    with Store(db) as store:
        run_id = new_run(store)
        store.record_event(run_id, "meter", Step(0, "pattern", (1, 2, 3, 4), 0), meter_data())
        frame = heads_frame(store, run_id)
    assert frame["setting"].tolist() == [None] and "X" == frame.columns[8]


# -- export and sync --------------------------------------------------------------------

@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_an_export_carries_each_reading_s_head_and_setting(db, tmp_path, fmt):
    with Store(db) as store:
        run_id = new_run(store)
        record(store, run_id, range(2))
        path = export_run(store, run_id, tmp_path / f"heads.{fmt}", fmt)
    back = pd.read_csv(path) if fmt == "csv" else pd.read_parquet(path)
    assert list(back.columns[:4]) == ["virtual", "step_index", "repeat", "head"]
    assert back.columns[-1] == "setting" and back.columns[-2] == "measured_at"
    assert back["head"].tolist() == list(HEADS) * 2
    assert [decode_setting(t) for t in back["setting"]] == [
        {"L1": {"R": 10 * i, "G": 0, "B": 0, "Y": 0}, "L2": {"W": 100 + i}}
        for i in range(2) for _ in HEADS]


def test_a_run_with_heads_syncs_whole_and_once(db, tmp_path, rig):
    source = tmp_path / "rig.sqlite"
    with Store(source) as store:
        run_id = new_run(store, ("meter", "spectrometer"))
        record(store, run_id, range(3), spectra=True)
        store.finish_run(run_id, "interrupted", "test")
    status, out, err = rig("sync", "--from", source, "--to", db)
    assert status == 0 and "new run 1: copied 9 meter_readings, 3 spectra" in out, err
    assert rig("sync", "--from", source, "--to", db)[1].count("nothing new") == 1
    with Store(source) as store:  # measured on at the rig: a step, and a head added late
        store.resume_run(run_id)
        record(store, run_id, [3])
        store.record_event(run_id, "spectrometer", office_step(3),
                           spectrum_data(np.ones(5)), setting=text(office_step(3)))
        store.record_event(run_id, "meter", office_step(0), readings(0)[0][1], head="desk-4",
                           setting=text(office_step(0)))
        store.finish_run(run_id, "completed")
    status, out, _ = rig("sync", "--from", source, "--to", db)
    assert status == 0 and "run 1: copied 4 meter_readings, 1 spectra" in out
    with Store(source) as a, Store(db) as b:
        pd.testing.assert_frame_equal(heads_frame(a, 1), heads_frame(b, 1))
        pd.testing.assert_frame_equal(stream_frame(a, 1, "spectrometer"),
                                      stream_frame(b, 1, "spectrometer"))
        assert len(heads_frame(b, 1)) == 13 and b.done_steps(1) == {(i, 0) for i in range(4)}


# -- the PostgreSQL store's outage path -------------------------------------------------

def test_a_step_s_heads_taken_while_the_server_is_away_are_spooled_and_stored_together(
        pg_url, tmp_path, monkeypatch):
    monkeypatch.setenv("RIG_SPOOL_DIR", str(tmp_path / "spool"))
    with Store(pg_url) as store:
        run_id = new_run(store)
        with store.lock_run(run_id):
            record(store, run_id, [0])
            store._db.close()  # the connection drops: the next step goes to the spool first
            step = office_step(1)
            assert store.record_events(run_id, "meter", step, readings(1),
                                       setting=text(step)) == 3
            assert not Spool(store.run(run_id).uid).path.exists()  # delivered, and gone
            assert any("kept in the local spool" in m for _, m in store.run_log(run_id))
            frame = heads_frame(store, run_id)
    assert frame["head"].tolist() == list(HEADS) * 2 and frame["L2.W"].tolist() == [100] * 3 + [
        101] * 3


def test_a_spool_keeps_a_step_s_heads_on_one_line_and_reads_older_lines(tmp_path):
    spool = Spool("u-4", tmp_path)
    head = (1, 0, 0, "pattern", 1, 0, 0, 0)
    spool.append("meter_readings", head, ["X"], (1.0,))  # a line written before schema 4
    spool.append_events("meter_readings", head, [(["X", "head"], (2.0, "desk-1")),
                                                 (["X", "head"], (3.0, "desk-2"))])
    assert len(spool.path.read_text().splitlines()) == 2
    assert [e[2:] for e in spool.entries()] == [(["X"], (1.0,)), (["X", "head"], (2.0, "desk-1")),
                                                (["X", "head"], (3.0, "desk-2"))]
    with open(spool.path, "a") as file:  # a step torn while written: none of its heads
        file.write(spool.path.read_text().splitlines()[1][:-20])
    assert len(spool.entries()) == 3


def test_the_many_heads_example_of_docs_storage_md_prints_what_it_says(tmp_path, monkeypatch):
    import contextlib
    import io
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "storage.md").read_text()
    (code, printed), = re.findall(r"```py\n(.*?)```\n\nprints\n\n```text\n(.*?)```", text,
                                  flags=re.S)
    monkeypatch.chdir(tmp_path)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "docs/storage.md", "exec"), {})
    assert out.getvalue() == printed
