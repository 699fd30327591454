"""What only the PostgreSQL store has: URLs and services, refusals before any write, no
password anywhere, TLS options passed to libpq, the advisory run lock, the upgrade."""

import re
import shutil
import time
from pathlib import Path

import pandas as pd
import pytest

from rig.campaign.plan import Step
from rig.errors import InputError, NotAStoreError, RunLockedError, StoreError
from rig.store.readers import meter_frame
from rig.store.store import Store, is_server_target
from tests.store.events import meter_data
from tests.stores import count, execute

ROOT = Path(__file__).resolve().parents[2]
QUICK = ROOT / "campaigns" / "quick.toml"


def new_run(store) -> int:
    return store.start_run(campaign_name="c", campaign_toml="", rig_toml="",
                           streams=("meter",), virtual=True)


@pytest.mark.parametrize("db,server", [
    ("postgresql://rig@lab-db:5432/lab", True), ("postgres://rig@/lab?host=/run/pg", True),
    ("service=lab", True), ("host=db dbname=lab", True), ("lab.sqlite", False),
    ("postgresql.sqlite", False), ("./service=lab", False),
])
def test_the_backend_follows_from_the_db_value(db, server):
    assert is_server_target(db) is server
    assert is_server_target(Path(db)) is False  # a Path is always a file


def test_a_foreign_database_is_refused_and_left_untouched(pg_url):
    execute(pg_url, "CREATE TABLE inventory (item TEXT)")
    with pytest.raises(NotAStoreError, match="a PostgreSQL database but not a spectral-rig "
                       "store .no schema_version table; it holds inventory"):
        Store(pg_url)
    assert [r[0] for r in execute(pg_url, "SELECT table_name FROM information_schema.tables "
                                          "WHERE table_schema = 'public'")] == ["inventory"]


def test_reading_an_empty_database_creates_nothing(pg_url, rig):
    status, _, err = rig("runs", "--db", pg_url)
    assert status == 2 and "no such store (the database holds no tables)" in err
    assert count(pg_url, "runs") == 0 and not execute(
        pg_url, "SELECT 1 FROM information_schema.tables WHERE table_schema = 'public'")


def test_a_read_only_store_refuses_writes_in_one_line(pg_url):
    with Store(pg_url) as store:
        run_id = new_run(store)
    with Store.existing(pg_url, read_only=True) as store, \
            pytest.raises(StoreError, match="opened read-only"):
        store.log(run_id, "no")


def test_a_missing_database_and_an_absent_server_are_one_line_each(pg_server, rig, tmp_path):
    status, _, err = rig("runs", "--db", pg_server.url("nowhere"))
    assert status == 2 and 'database "nowhere" does not exist' in err and "createdb" in err
    gone = f"postgresql://rig@/lab?host={tmp_path}"  # no server listens there
    status, _, err = rig("runs", "--db", gone)
    assert status == 1 and "cannot connect to the PostgreSQL server" in err
    assert len(err.strip().splitlines()) == 1


def test_a_password_on_the_command_line_is_refused_and_never_repeated(rig):
    for db in ("postgresql://rig:hunter2@localhost/lab", "host=localhost password=hunter2"):
        status, _, err = rig("runs", "--db", db)
        assert status == 2 and "~/.pgpass" in err and "hunter2" not in err


def test_tls_options_pass_through_to_libpq(pg_server, rig):
    # the throwaway server speaks no TLS: libpq itself refuses, so it got the option
    status, _, err = rig("runs", "--db", pg_server.tcp_url("postgres") + "?sslmode=require")
    assert status == 1 and "server does not support SSL, but SSL was required" in err
    status, _, err = rig("runs", "--db", pg_server.tcp_url("postgres") + "?sslmode=disable")
    assert status == 2 and "no such store" in err  # reached it: the database is empty


def test_passwords_come_from_pgpass_and_never_reach_records_or_errors(pg_server, rig,
                                                                      tmp_path, monkeypatch):
    pg_server.execute("CREATE ROLE rig_pw LOGIN PASSWORD 's3cret-Pw'")
    hba = pg_server.data / "pg_hba.conf"
    original = hba.read_text()
    hba.write_text("local all rig_pw scram-sha-256\n" + original)
    pg_server._run("pg_ctl", "-D", pg_server.data, "reload")
    url = pg_server.new_database().replace("rig_test@", "rig_pw@")
    pg_server.execute(f"ALTER DATABASE {re.search(r'/(test_[0-9]+)[?]', url)[1]} "
                      "OWNER TO rig_pw")
    try:
        monkeypatch.delenv("PGPASSWORD", raising=False)
        monkeypatch.setenv("PGPASSFILE", str(tmp_path / "none"))
        status, _, err = rig("run", QUICK, "--db", url)
        assert status == 1 and "refused the login" in err and "~/.pgpass" in err
        pgpass = tmp_path / "pgpass"
        pgpass.write_text("*:*:*:rig_pw:s3cret-Pw\n")
        pgpass.chmod(0o600)
        monkeypatch.setenv("PGPASSFILE", str(pgpass))
        status, _, err = rig("run", QUICK, "--db", url)
        assert status == 0, err
        pgpass.write_text("*:*:*:rig_pw:wrong-Pw\n")
        status, _, err = rig("runs", "--db", url)
        assert status == 1 and "password authentication failed" in err
        assert "wrong-Pw" not in err and "s3cret" not in err
        monkeypatch.setenv("PGPASSFILE", str(tmp_path / "none"))
        monkeypatch.setenv("PGPASSWORD", "s3cret-Pw")  # libpq's environment works too
        with Store.existing(url, read_only=True) as store:
            stored = [str(v) for table in ("runs", "run_log", "descriptors")
                      for row in store.rows(f"SELECT * FROM {table}")[1] for v in row]
        assert stored and not any("s3cret" in v for v in stored)
    finally:
        hba.write_text(original)
        pg_server._run("pg_ctl", "-D", pg_server.data, "reload")


def test_the_run_lock_is_the_server_s_and_goes_with_the_connection(pg_url):
    with Store(pg_url) as first, Store(pg_url) as second:
        run_id = new_run(first)
        with first.lock_run(run_id):
            with pytest.raises(RunLockedError, match=f"run {run_id} is being measured by "
                               "another process .the server's advisory lock of the run held "
                               "by server process [0-9]+"):
                with second.lock_run(run_id):
                    pass
            with second.lock_run(new_run(second)):  # another run is free
                pass
        with second.lock_run(run_id):  # released at the block's end
            pass
        third = Store(pg_url)
        held = third.lock_run(run_id)
        held.__enter__()  # held, never released by the holder ...
        with pytest.raises(RunLockedError):
            with second.lock_run(run_id):
                pass
        backend = third._db.info.backend_pid
        third.close()  # ... but its connection ends (as when its process dies): lock gone
        deadline = time.monotonic() + 30  # once the server's process for it has ended
        while execute(pg_url, f"SELECT 1 FROM pg_stat_activity WHERE pid = {backend}"):
            assert time.monotonic() < deadline, "the server kept the closed connection"
            time.sleep(0.01)
        with second.lock_run(run_id):
            pass


def test_a_store_of_schema_1_is_refused_until_upgraded(pg_url, rig, tmp_path):
    # schema 1 on the server: the v1 fixture, upgraded and synced, then what 2, 3 and 4
    # added taken away again
    v1 = tmp_path / "v1.sqlite"
    shutil.copy(ROOT / "fixtures" / "stores" / "schema-v1.sqlite", v1)
    assert rig("store", "upgrade", "--db", v1)[0] == 0
    assert rig("sync", "--from", v1, "--to", pg_url)[0] == 0
    for statement in (*(f"ALTER TABLE {table} DROP COLUMN setting"
                        for table in ("meter_readings", "spectra", "tune_steps")),
                      "ALTER TABLE meter_readings DROP COLUMN head",  # and the key with it
                      "ALTER TABLE meter_readings ADD UNIQUE (run_id, step_index, repeat)",
                      "ALTER TABLE meter_readings DROP COLUMN battery_low",
                      "ALTER TABLE spectra DROP COLUMN averages",
                      "ALTER TABLE spectra DROP COLUMN saturated", "DROP TABLE migrations",
                      "ALTER TABLE runs DROP COLUMN run_kind", "DROP TABLE tune_steps",
                      "UPDATE schema_version SET version = 1"):
        execute(pg_url, statement)
    status, _, err = rig("runs", "--db", pg_url)
    assert status == 2 and f"rig store upgrade --db {pg_url}" in err
    status, out, err = rig("store", "upgrade", "--db", pg_url)
    assert status == 0 and "from schema version 1 to 4 in one transaction" in out, err
    with Store(pg_url) as store, Store(v1) as local:
        assert meter_frame(store, 2).drop(columns="battery_low").equals(
            meter_frame(local, 2).drop(columns="battery_low"))
        assert meter_frame(store, 2)["battery_low"].isna().all()
        assert store.descriptors(2)["meter"]["battery_low"]["nullable"] is True
        assert store.rows("SELECT from_version, to_version FROM migrations")[1] == [
            (1, 2), (2, 3), (3, 4)]
        assert {r.run_kind for r in store.runs()} == {"campaign"}
        run_id = new_run(store)
        assert store.record_event(run_id, "meter", Step(0, "pattern", (1, 1, 1, 1), 0),
                                  meter_data(battery_low=True))
    assert "nothing to do" in rig("store", "upgrade", "--db", pg_url)[1]


def test_a_database_of_another_application_is_not_upgraded(pg_url, rig):
    execute(pg_url, "CREATE TABLE inventory (item TEXT)")
    status, _, err = rig("store", "upgrade", "--db", pg_url)
    assert status == 2 and "not a spectral-rig store" in err


def test_store_errors_are_in_the_family(pg_url):
    with Store(pg_url) as store, pytest.raises(InputError):
        store.run(42)


def sql_blocks() -> list[list[str]]:
    text = (ROOT / "docs" / "storage.md").read_text()
    blocks = re.findall(r"```sql\n(.*?)```", text, flags=re.S)
    return [[s.strip() for s in re.sub(r"--[^\n]*", "", b).split(";") if s.strip()]
            for b in blocks]


def test_the_roles_of_docs_storage_md_do_what_it_says(pg_server, rig, tmp_path):
    import psycopg

    superuser, owner_block = sql_blocks()
    for statement in superuser:  # the roles and the database `lab`
        pg_server.execute(statement)
    owner = pg_server.url("lab", "rig_owner")
    pc, analyst = pg_server.url("lab", "rig_pc1"), pg_server.url("lab", "analyst1")
    assert rig("store", "init", "--db", owner)[0] == 0
    with psycopg.connect(owner, autocommit=True) as connection:
        for statement in owner_block:
            connection.execute(statement)
    # a rig measures into it, and syncs its own file into it
    status, _, err = rig("run", QUICK, "--db", pc)
    assert status == 0, err
    local = tmp_path / "rig.sqlite"
    assert rig("run", QUICK, "--db", local)[0] == 0
    status, out, err = rig("sync", "--from", local, "--to", pc)
    assert status == 0 and "new run 2" in out, err
    # an analyst reads
    status, out, err = rig("runs", "--db", analyst)
    assert status == 0 and out.count("completed") == 2, err
    status, _, err = rig("export", "--db", analyst, "--run", 1, "--format", "csv",
                         "--out", tmp_path / "run1.csv")
    assert status == 0 and len(pd.read_csv(tmp_path / "run1.csv")) == 81
    # ... and writes nothing
    status, _, err = rig("run", QUICK, "--db", analyst)
    assert status == 1 and "permission denied" in err and "roles in docs/storage.md" in err
    assert len(err.strip().splitlines()) == 1 and count(owner, "runs") == 2
    # a rig changes and deletes nothing measured, and creates no table
    for statement in ("DELETE FROM meter_readings", "UPDATE meter_readings SET X = 0",
                      "UPDATE runs SET campaign_toml = ''", "DROP TABLE spectra",
                      "CREATE TABLE mine (x INT)"):
        with pytest.raises(psycopg.errors.InsufficientPrivilege):
            execute(pc, statement)
    assert count(owner, "meter_readings") == 2 * 81


def test_a_locked_run_stopped_by_its_holder_takes_no_more_readings(pg_url):
    with Store(pg_url) as store:
        run_id = new_run(store)
        with store.lock_run(run_id):
            assert store.record_event(run_id, "meter", Step(0, "pattern", (1, 1, 1, 1), 0),
                                      meter_data())
            store.finish_run(run_id, "stopped", "test")
            with pytest.raises(StoreError, match=f"run {run_id} is stopped; resume_run"):
                store.record_event(run_id, "meter", Step(1, "pattern", (1, 1, 1, 1), 0),
                                   meter_data())
            store.resume_run(run_id)
            assert store.record_event(run_id, "meter", Step(1, "pattern", (1, 1, 1, 1), 0),
                                      meter_data())
        assert store.done_steps(run_id) == {(0, 0), (1, 0)}


def test_a_store_of_schema_3_upgrades_in_place_keeping_rows_and_grants(pg_server, pg_url,
                                                                       rig, tmp_path):
    # schema 3 on the server: the v3 fixture, upgraded and synced, then what 4 added taken
    # away again, as the tables' owner grants a rig's role on them
    from rig.store.readers import heads_frame, stream_frame

    v3 = tmp_path / "v3.sqlite"
    shutil.copy(ROOT / "fixtures" / "stores" / "schema-v3.sqlite", v3)
    assert rig("store", "upgrade", "--db", v3)[0] == 0
    assert rig("sync", "--from", v3, "--to", pg_url)[0] == 0
    for statement in (*(f"ALTER TABLE {table} DROP COLUMN setting"
                        for table in ("meter_readings", "spectra", "tune_steps")),
                      "ALTER TABLE meter_readings DROP COLUMN head",
                      "ALTER TABLE meter_readings ADD UNIQUE (run_id, step_index, repeat)",
                      "UPDATE schema_version SET version = 3"):
        execute(pg_url, statement)
    role = f"writer_{re.search(r'/(test_[0-9]+)[?]', pg_url)[1]}"
    pg_server.execute(f"CREATE ROLE {role} NOLOGIN")
    execute(pg_url, f"GRANT INSERT, SELECT ON meter_readings, spectra TO {role}")
    status, out, err = rig("store", "upgrade", "--db", pg_url)
    assert status == 0 and "from schema version 3 to 4 in one transaction" in out, err
    with Store(pg_url) as store, Store(v3) as local:
        for run in (1, 2, 3):
            for stream in store.run(run).streams:
                pd.testing.assert_frame_equal(stream_frame(store, run, stream),
                                              stream_frame(local, run, stream))
        assert store.rows("SELECT from_version, to_version FROM migrations")[1][-1] == (3, 4)
        run_id = new_run(store)
        step = Step(0, "pattern", (1, 1, 1, 1), 0)
        assert store.record_events(run_id, "meter", step, [("a", meter_data()),
                                                           ("b", meter_data())],
                                   setting={"L1": {"W": 3}}) == 2
        assert heads_frame(store, run_id)["L1.W"].tolist() == [3, 3]
    assert execute(pg_url, f"SELECT has_table_privilege('{role}', 'meter_readings', 'INSERT'),"
                           f" has_table_privilege('{role}', 'spectra', 'INSERT')") == [
        (True, True)]
    key = execute(pg_url, "SELECT pg_get_constraintdef(oid) FROM pg_constraint WHERE conrelid "
                          "= 'meter_readings'::regclass AND contype = 'u'")
    assert key == [("UNIQUE (run_id, step_index, repeat, head)",)]
    assert "nothing to do" in rig("store", "upgrade", "--db", pg_url)[1]
