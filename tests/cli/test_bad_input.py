"""Hostile input, tried as a user would: every case ends in one typed line, never a
traceback, a hang, a silent wrong result or exit 0 on garbage. Exit 2 is bad input,
1 a failure of the world (device, disk), as docs/errors.md says.

Families: output paths, numeric extremes, sizes, stores, cassettes, a start interrupted
with Ctrl-C, emulator ports.
"""

import hashlib
import json
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rig.io.tables import read_spectra_csv
from tests.unprivileged import child_folder, give, python_as_child

ROOT = Path(__file__).resolve().parents[2]
SPECTRA = ROOT / "fixtures" / "spectra" / "rgby-channels-synthetic.csv"
V1_STORE = ROOT / "fixtures" / "stores" / "schema-v1.sqlite"


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def spectra_csv(path: Path, values: np.ndarray) -> Path:
    frame = pd.DataFrame({"wavelength_nm": np.arange(380, 781)})
    for i, row in enumerate(np.atleast_2d(values)):
        frame[f"s{i}"] = row
    frame.to_csv(path, index=False, float_format=repr)
    return path


# -- output paths --------------------------------------------------------------------

@pytest.mark.parametrize("out,status,message", [
    ("{tmp}/missing/x.csv", 2, "does not exist; create it first"),
    ("{tmp}", 2, "is a folder"),
    ("/dev/full", 1, "No space left on device"),
    ("/proc/x.csv", 1, "writing failed"),
])
def test_output_paths(rig, tmp_path, out, status, message):
    out = out.format(tmp=tmp_path)
    spectra = spectra_csv(tmp_path / "one.csv", np.linspace(0.1, 1.0, 401))
    code, _, err = rig("colour", spectra, "--out", out)
    assert code == status and message in one_line(err)


def test_a_measurement_is_not_lost_when_its_output_fails(rig, tmp_path):
    from drivers.specbos_emulator import SpecbosEmulator
    from sim.colour.sources import planck_spectrum

    with SpecbosEmulator(planck_spectrum).serve() as server:
        code, out, err = rig("spectro", "read", "--port", server.port, "--out", "/dev/full")
    assert code == 1 and "No space left on device" in one_line(err.split("\n", 1)[-1]
                                                              if "WARNING" in err else err)
    shown = out.splitlines()
    assert shown[0].startswith("wavelength_nm,") and len(shown) == 1 + 401


def test_a_bad_output_path_costs_no_measurement(rig, tmp_path):
    from drivers.specbos_emulator import SpecbosEmulator
    from sim.colour.sources import planck_spectrum

    emulator = SpecbosEmulator(planck_spectrum)
    with emulator.serve() as server:
        code, _, err = rig("spectro", "read", "--port", server.port,
                           "--out", tmp_path / "nowhere" / "s.csv")
    assert code == 2 and "does not exist" in one_line(err)
    assert emulator.received == []


@pytest.mark.parametrize("command", [["report", "--db", V1_STORE, "--run", 2],
                                     ["demo", "--quick"]])
def test_a_folder_output_onto_a_file_is_refused(rig, tmp_path, command):
    blocker = tmp_path / "taken"
    blocker.write_text("a file, not a folder")
    code, _, err = rig(*command, "--out", blocker)
    assert code == 2 and "is a file, not a folder" in one_line(err)
    assert blocker.read_text() == "a file, not a folder"


# -- numeric extremes ----------------------------------------------------------------

def test_huge_spectra_are_refused_not_written_as_inf(rig, tmp_path):
    path = spectra_csv(tmp_path / "huge.csv", np.full(401, 1e308))
    code, out, err = rig("colour", path, "--absolute")
    assert code == 2 and "overflows float64" in one_line(err) and "inf" not in out


def test_huge_and_subnormal_spectra_have_a_finite_relative_colour(rig, tmp_path):
    path = spectra_csv(tmp_path / "extreme.csv", np.array([np.full(401, 1e308),
                                                           np.full(401, 5e-324)]))
    code, out, err = rig("colour", path)
    assert code == 0, err
    rows = [line.split(",") for line in out.strip().splitlines()[1:]]
    XYZ = np.array([[float(v) for v in row[1:4]] for row in rows])
    np.testing.assert_allclose(XYZ[0], XYZ[1], rtol=1e-12)
    assert np.all(np.isfinite(XYZ)) and XYZ[0, 1] == pytest.approx(100.0)


def test_a_spectrum_that_overflows_when_resampled_names_it(rig, tmp_path):
    path = tmp_path / "coarse.csv"
    pd.DataFrame({"wavelength_nm": np.arange(380, 781, 40),
                  "wild": [1.7e308, -1.7e308] * 5 + [1.7e308]}).to_csv(path, index=False)
    code, _, err = rig("colour", path)
    assert code == 2 and "'wild'" in one_line(err) and "overflows" in err


def test_tristimulus_values_near_zero_and_1e300_compare(rig, tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text("pattern,X,Y,Z\np1,1e-320,1e-320,1e-320\np2,3e300,3e300,3e300\n")
    b.write_text("pattern,X,Y,Z\np1,0.95,1.0,1.09\np2,0.95,1.0,1.09\n")
    code, out, err = rig("compare", a, b, "--json")
    summary = json.loads(out, parse_constant=lambda c: pytest.fail(f"{c} in JSON"))
    assert code == 0, err
    assert summary["delta_e"]["cie1976"]["max"] == pytest.approx(
        summary["delta_e"]["cie1976"]["min"] if "min" in summary["delta_e"]["cie1976"]
        else summary["delta_e"]["cie1976"]["median"], rel=1e-9)


def test_an_X_far_beyond_Y_is_an_undefined_colour_not_inf(rig, tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text("pattern,X,Y,Z\np1,1e300,1e-300,1\n")
    b.write_text("pattern,X,Y,Z\np1,1,1,1\n")
    code, _, err = rig("compare", a, b)
    assert code == 2 and "no chromaticity" in one_line(err)


@pytest.mark.parametrize("args", [
    ["meter", "read", "--port", "x", "--timeout", "nan"],
    ["meter", "read", "--port", "x", "--timeout", "inf"],
    ["emulate", "meter", "--lux", "nan"],
    ["emulate", "meter", "--duration", "inf"],
    ["spectro", "read", "--port", "x", "--integration-ms", "nan"],
])
def test_nan_and_inf_options_are_refused(rig, capsys, args):
    with pytest.raises(SystemExit) as stopped:  # argparse: a usage error, exit 2
        rig(*args)
    # the refusal is of this option and this value (a misspelt option exits 2 as well)
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert stopped.value.code == 2
    assert f"argument {args[-2]}: must be a number > 0 and <= " in last and args[-1] in last


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_nan_and_inf_absolute_white_are_refused(rig, tmp_path, value):
    a = tmp_path / "a.csv"
    a.write_text("pattern,X,Y,Z\np1,1,1,1\n")
    code, _, err = rig("compare", a, a, f"--absolute-white={value}")
    assert code == 2 and "finite luminance" in one_line(err)


@pytest.mark.parametrize("key,value", [("settle_s", "nan"), ("settle_s", "inf"),
                                       ("warmup_s", "nan")])
def test_nan_and_inf_settings_are_refused(rig, tmp_path, key, value):
    text = (ROOT / "campaigns" / "quick.toml").read_text()
    text = "\n".join(line for line in text.splitlines() if not line.startswith(key))
    path = tmp_path / "c.toml"
    path.write_text(f"{key} = {value}\n" + text)
    code, _, err = rig("run", path, "--db", tmp_path / "x.sqlite")
    assert code == 2 and f"key {key!r}" in one_line(err)
    assert not (tmp_path / "x.sqlite").exists()


@pytest.mark.parametrize("value", ["nan", "inf"])
def test_nan_and_inf_in_a_rig_file_are_refused(rig, tmp_path, value):
    path = tmp_path / "rig.toml"
    path.write_text(f'name = "r"\n[dimmer]\ndriver = "modbus-tcp"\nport = "h:502"\n'
                    f'timeout_s = {value}\n')
    code, _, err = rig("run", "quick", "--rig", path, "--db", tmp_path / "x.sqlite")
    assert code == 2 and "'dimmer.timeout_s'" in one_line(err)


def test_json_output_never_holds_nan_or_infinity():
    from rig.io.json_output import plain

    text = json.dumps(plain({"x": [float("nan"), np.float64("inf"), 1.0]}), allow_nan=False)
    assert text == '{"x": [null, null, 1.0]}'


# -- sizes ---------------------------------------------------------------------------

@pytest.mark.timeout(30)
@pytest.mark.parametrize("body,shown", [
    ("[patterns.grid]\nlevels = { start = 0, stop = 999, step = 1 }\n",
     "1,000,000,000,000 patterns"),
    ("repeats = 1000000000000\n[patterns.grid]\nlevels = [1, 2]\n", "1,000,000,000,000 repeats"),
])
def test_a_huge_plan_is_refused_with_its_size_before_it_is_built(rig, tmp_path, body, shown):
    path = tmp_path / "huge.toml"
    path.write_text('name = "huge"\ninstruments = ["meter"]\nsettle_s = 0\n' + body)
    code, _, err = rig("run", path, "--db", tmp_path / "x.sqlite")
    assert code == 2 and shown in one_line(err) and "at most 10,000,000" in err


@pytest.mark.timeout(60)  # quadratic work (the duplicate-column check was) takes minutes
def test_a_csv_of_1e5_columns_reads(tmp_path):
    path = tmp_path / "wide.csv"
    names = [f"s{i}" for i in range(100_000)]
    rows = ["wavelength_nm," + ",".join(names)]
    rows += [f"{w}," + ",".join(["0.5"] * len(names)) for w in (380, 580, 780)]
    path.write_text("\n".join(rows) + "\n")
    read_names, wavelength_nm, values = read_spectra_csv(path)
    assert len(read_names) == 100_000 and values.shape == (100_000, 3)
    assert np.all(values == 0.5)


# -- stores --------------------------------------------------------------------------

def test_an_empty_file_is_not_a_store_and_stays_empty(rig, tmp_path):
    empty = tmp_path / "empty.sqlite"
    empty.touch()
    for command in (["runs", "--db", empty], ["run", "quick", "--db", empty]):
        code, _, err = rig(*command)
        assert code == 2 and "empty file (0 bytes)" in one_line(err)
    assert empty.stat().st_size == 0 and not list(tmp_path.glob("empty.sqlite-*"))


def test_a_foreign_sqlite_file_is_left_untouched(rig, tmp_path):
    foreign = tmp_path / "other.sqlite"
    with sqlite3.connect(foreign) as db:
        db.execute("CREATE TABLE notes (text TEXT)")
        db.execute("INSERT INTO notes VALUES ('mine')")
    before = digest(foreign)
    for command in (["runs", "--db", foreign], ["run", "quick", "--db", foreign],
                    ["simulate", "--db", foreign, "--run", 2, "--characterization", 1]):
        code, _, err = rig(*command)
        assert code == 2 and "not a spectral-rig store" in one_line(err)
    assert digest(foreign) == before and not list(tmp_path.glob("other.sqlite-*"))


def test_a_text_file_given_as_a_store(rig, tmp_path):
    notes = tmp_path / "notes.sqlite"
    notes.write_text("measured by hand: 42 lx\n" * 100)
    before = digest(notes)
    code, _, err = rig("runs", "--db", notes)
    assert code == 2 and "not a spectral-rig store" in one_line(err)
    assert digest(notes) == before


@pytest.fixture
def store_copy(tmp_path):
    """A current store (the v1 fixture, upgraded) to damage."""
    from rig.store.migrate import upgrade_store

    path = tmp_path / "lab.sqlite"
    shutil.copy(V1_STORE, path)
    upgrade_store(path)
    return path


def test_a_store_missing_a_table(rig, store_copy):
    with sqlite3.connect(store_copy) as db:
        db.execute("DROP TABLE failures")
    code, _, err = rig("runs", "--db", store_copy)
    assert code == 1 and "damaged store: missing table(s) failures" in one_line(err)


@pytest.mark.parametrize("column,value", [("device_identities", "{not json"),
                                          ("started_at", "yesterday")])
def test_a_store_holding_malformed_rows(rig, store_copy, column, value):
    with sqlite3.connect(store_copy) as db:
        db.execute(f"UPDATE runs SET {column} = ? WHERE run_id = 1", (value,))
    code, _, err = rig("runs", "--db", store_copy)
    assert code == 1 and "damaged store: the row of run 1" in one_line(err)


def test_a_read_only_store_refuses_writes_in_one_line(store_copy):
    from rig.errors import StoreError
    from rig.store.store import Store

    with Store.existing(store_copy, read_only=True) as store, \
            pytest.raises(StoreError, match="read-only"):
        store.store_simulated(2, 1, [0], [[1.0, 1.0, 1.0]])


@pytest.mark.skipif(sys.platform != "linux", reason="POSIX file permissions")
def test_a_store_the_user_cannot_write(store_copy):
    """Run as an unprivileged user (root, as CI runs, writes read-only files regardless)."""
    with child_folder() as folder:
        store = folder / "lab" / "lab.sqlite"
        store.parent.mkdir()
        shutil.copy(store_copy, store)
        give(folder)
        store.chmod(0o444)
        store.parent.chmod(0o555)
        done = python_as_child(["-m", "rig.cli", "runs", "--db", store], folder)
        assert done.returncode == 0 and "run 1" in done.stdout, done.stderr  # reading works
        done = python_as_child(["-m", "rig.cli", "simulate", "--db", store, "--run", 2,
                                "--characterization", 1], folder)
        assert done.returncode == 1
        assert f"{store}: the store is read-only" in one_line(done.stderr)


# -- cassettes -----------------------------------------------------------------------

HEADER = ('{"format": "spectral-rig-cassette", "version": 1, "url": "x", '
          '"settings": {"baudrate": 9600, "bytesize": 7, "parity": "E", "stopbits": 1}, '
          '"device": "d"}')


@pytest.mark.parametrize("lines,message", [
    ([HEADER, "[1, 2]"], "line 2: a JSON object was expected, got list"),
    (['"just a string"'], "line 1: a JSON object was expected"),
    ([HEADER, '{"dir": "write", "t": "soon", "text": "x"}'], "line 2: 't' must be a number"),
    ([HEADER, '{"dir": "read", "t": 0, "text": 5}'], "line 2: 'text' must be a string"),
    ([HEADER, '{"dir": "read", "t": 0, "hex": [1]}'], "line 2: 'hex' must be a string"),
    ([HEADER.replace('{"baudrate": 9600, "bytesize": 7, "parity": "E", "stopbits": 1}', "5")],
     "line 1: 'settings' must be an object"),
])
def test_cassettes_of_the_wrong_shape_name_the_line(rig, tmp_path, lines, message):
    cassette = tmp_path / "bad.jsonl"
    cassette.write_text("\n".join(lines) + "\n")
    code, _, err = rig("meter", "read", "--port", f"replay://{cassette}")
    assert code == 2 and message in one_line(err) and str(cassette) in err


def test_an_unknown_replay_option_is_refused(rig, tmp_path):
    code, _, err = rig("meter", "read", "--port", "replay://m.jsonl?speed=fast")
    assert code == 2 and "unknown option(s) ['speed']" in one_line(err)


def test_a_corrupted_cassette_is_named_not_the_one_closed_after_it(rig, tmp_path, monkeypatch):
    campaign = ROOT / "fixtures" / "cassettes" / "campaign"
    copy = tmp_path / "fixtures" / "cassettes" / "campaign"
    shutil.copytree(campaign, copy)
    (copy / "meter.jsonl").write_text((copy / "meter.jsonl").read_text()[:400] + "{broken\n")
    monkeypatch.chdir(tmp_path)  # the rig's replay:// paths are relative to the folder
    code, out, err = rig("run", ROOT / "fixtures" / "campaigns" / "replay.toml",
                         "--rig", copy / "rig.toml", "--db", tmp_path / "x.sqlite")
    last = err.strip().splitlines()[-1]
    assert code == 2 and "meter.jsonl" in last and "not JSON" in last
    assert "dimmer.jsonl" not in last


def test_after_a_replay_mismatch_no_resume_is_suggested(rig, tmp_path, monkeypatch):
    from rig.config.campaigns import load_campaign

    changed = load_campaign(ROOT / "fixtures" / "campaigns" / "replay.toml").toml_text
    path = tmp_path / "changed.toml"
    path.write_text(changed.replace("levels = [100, 1000]", "levels = [100, 900]"))
    monkeypatch.chdir(ROOT)
    code, out, err = rig("run", path, "--rig", ROOT / "fixtures" / "cassettes" / "campaign" /
                         "rig.toml", "--db", tmp_path / "x.sqlite")
    assert code == 1 and "failed" in out and "differs at byte offset" in out
    assert "rig resume" not in err and "rig resume" not in out


# -- Ctrl-C while starting, emulator ports -------------------------------------------

def loaded(pid: int, library: str) -> bool:
    """Whether the process, once it runs rig (before its exec it is a copy of this test
    process, which has these libraries loaded too), has ``library`` mapped."""
    try:
        started = b"rig.cli" in Path(f"/proc/{pid}/cmdline").read_bytes()
        return started and library in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="needs Linux /proc")
@pytest.mark.parametrize("library", ["_multiarray_umath", "pandas/_libs", "matplotlib/"])
def test_ctrl_c_while_starting_exits_130_without_a_traceback(tmp_path, library):
    # the interrupt comes once the command's imports are under way (numpy, then pandas,
    # then the demo's later imports are loaded), however slow the machine: not a fixed delay
    # as from a terminal: Ctrl-C's default action, even when this test runs in the
    # background of a shell (which starts its children with SIGINT ignored)
    process = subprocess.Popen([sys.executable, "-m", "rig.cli", "demo", "--quick", "--out",
                                tmp_path], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    while not loaded(process.pid, library) and process.poll() is None:
        assert time.monotonic() < deadline, f"{library} never loaded"
        time.sleep(0.001)
    # Ctrl-C, and again every 0.2 s as a user would if nothing seemed to happen: a C
    # extension that checks for signals while it loads may clear a first interrupt
    process.send_signal(signal.SIGINT)
    while True:
        try:
            out, err = process.communicate(timeout=0.2)
            break
        except subprocess.TimeoutExpired:
            assert time.monotonic() < deadline, "Ctrl-C did not stop rig"
            process.send_signal(signal.SIGINT)
    assert process.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err


def test_ctrl_c_inside_a_callback_python_cannot_raise_from_still_interrupts(tmp_path):
    """Seen once in a loaded full run: the Ctrl-C landed in a weakref callback of the
    import system, which Python prints as 'Exception ignored in ... Traceback' and drops.
    The command must stop with 130 and its one line, not print a traceback and go on."""
    script = tmp_path / "callback.py"
    script.write_text(
        "import sys, time, weakref\n"
        "from rig import cli\n"
        "class Thing:\n"
        "    pass\n"
        "def interrupted_in_a_callback(argv):\n"
        "    def callback(_):\n"
        "        raise KeyboardInterrupt\n"
        "    thing = Thing()\n"
        "    ref = weakref.ref(thing, callback)\n"
        "    del thing\n"
        "    for _ in range(100):\n"
        "        time.sleep(0.05)\n"
        "    return 0\n"
        "cli._run = interrupted_in_a_callback\n"
        "sys.exit(cli.main(['demo']))\n")
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 130, done.stderr
    assert "Traceback" not in done.stderr and "rig demo: interrupted" in done.stderr


def test_emulate_on_a_port_out_of_range(rig):
    code, _, err = rig("emulate", "dimmer", "--port", 70000, "--duration", 1)
    assert code == 2 and "allowed 0..65535" in one_line(err)


def test_emulate_on_a_port_in_use(rig):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        code, _, err = rig("emulate", "dimmer", "--port", port, "--duration", 1)
    assert code == 1 and "in use" in one_line(err)
