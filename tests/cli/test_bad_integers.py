"""The last families of bad input, swept systematically: every integer option of the CLI and
every integer setting of a rig or campaign file given a negative, a zero (where zero is not
allowed) or a huge value; every duration given 1e300; every run id beyond 2^63. Each ends in
one typed line naming the option or key, exit 2: never a traceback (``OverflowError: Python
int too large to convert to SQLite INTEGER``, ``timestamp out of range``, ``AssertionError:
unreachable`` were the ones left)."""

from pathlib import Path

import pytest

from rig.cli import main

ROOT = Path(__file__).resolve().parents[2]
HUGE = 2**70
TUNE = "tune --db t.sqlite --characterization 1 --target E=100,x=0.4,y=0.4"
BEYOND_ID = 10**23  # beyond 2^63: no store holds it
STORE = ROOT / "fixtures" / "stores" / "schema-v1.sqlite"


def refused(capsys, argv) -> str:
    """Run ``rig argv``; it must exit 2 with one line of error (after argparse's usage
    lines, for an option it refuses), which is returned."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as stopped:  # argparse: usage, then one error line
        code = stopped.code
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err, err
    line = err.strip().splitlines()[-1]
    assert line.startswith("rig ") and ": error: " in line, err
    return line


INTEGER_OPTIONS = [
    # (command line with {} for the value, the option named, values refused)
    ("meter read --port x --retries {}", "--retries", (-1, 101, HUGE)),
    ("spectro read --port x --retries {}", "--retries", (-1, HUGE)),
    ("dimmer get --port x --retries {}", "--retries", (-1, HUGE)),
    ("spectro read --port x --start {}", "--start", (-1, 0, HUGE)),
    ("spectro read --port x --end {}", "--end", (-1, 0, HUGE)),
    ("spectro read --port x --step {}", "--step", (-1, 0, HUGE)),
    ("spectro read --port x --averages {}", "--averages", (-1, 0, HUGE)),
    ("dimmer get --port x --device-id {}", "--device-id", (-1, 0, HUGE)),
    ("dimmer get --port x --max-level {}", "--max-level", (-1, 0, HUGE)),
    ("dimmer get --port x --baudrate {}", "--baudrate", (-1, 0, HUGE)),
    ("dimmer set --port x {} 0 0 0", "R", (-1, HUGE)),
    ("emulate dimmer --duration 1 --port {}", "port", (-1, HUGE)),
    ("photograph s.toml --pattern R=1 --out x.tif --seed {}", "--seed", (-1, HUGE)),
    ("bench colour --repeats {}", "--repeats", (-1, 0, HUGE)),
    ("bench colour --reference-patterns {}", "--reference-patterns", (-1, 0, HUGE)),
    ("bench campaign --runners {}", "--runners", (-1, 0, HUGE)),
    ("bench patterns --size {}", "--size", (-1, 0, HUGE)),
    ("bench startup --repeats {}", "--repeats", (-1, 0, HUGE)),
    ("bench tune --targets {}", "--targets", (-1, 0, HUGE)),
    ("bench tune --seed {}", "--seed", (-1, HUGE)),
    (TUNE + " --max-steps {}", "--max-steps", (-1, 0, HUGE)),
    (TUNE + " --readings {}", "--readings", (-1, 0, HUGE)),
]
RUN_ID_OPTIONS = [
    f"resume --db {STORE} {{}}",
    f"export --db {STORE} --run {{}}",
    f"export --db {STORE} --run 2 --stream simulated --characterization {{}}",
    f"simulate --db {STORE} --run {{}} --characterization 1",
    f"simulate --db {STORE} --run 2 --characterization {{}}",
    f"compare --db {STORE} --run {{}} --characterization 1",
    f"compare --db {STORE} --run 2 --characterization {{}}",
    f"report --db {STORE} --run {{}}",
    f"report --db {STORE} --run 2 --characterization {{}}",
    f"render s.toml --db {STORE} --run {{}} --characterization 1 --out d",
    f"render s.toml --db {STORE} --characterization {{}} --pattern R=1 --out x.png",
    f"sync --from {STORE} --to t.sqlite --run {{}}",
    f"bench patterns --db {STORE} --characterization {{}}",
    f"bench view --db {STORE} --characterization {{}}",
    f"tune --db {STORE} --characterization {{}} --target E=100,x=0.4,y=0.4",
    f"view s.toml --db {STORE} --characterization {{}} --out v.html",
    f"view s.toml --db {STORE} --characterization 1 --run {{}} --out v.html",
]


@pytest.mark.parametrize("line,option,values", INTEGER_OPTIONS,
                         ids=[f"{line.split(' {}')[0]} {option}" for line, option, _ in
                              INTEGER_OPTIONS])
def test_every_integer_option_refuses_negative_zero_and_huge(capsys, tmp_path, monkeypatch,
                                                            line, option, values):
    monkeypatch.chdir(tmp_path)  # nothing is written, and if it were, not into the checkout
    for value in values:
        shown = refused(capsys, line.format(value).split())
        # each names the option and what it takes ("expected ..."); the emulator's port
        # names its range
        wanted = "allowed 0..65535" if line.startswith("emulate dimmer") else "expected"
        assert option in shown and wanted in shown, shown


@pytest.mark.parametrize("line", RUN_ID_OPTIONS, ids=[line.split(" --")[0] + " " +
                                                      line.split("{}")[0].split()[-1]
                                                      for line in RUN_ID_OPTIONS])
def test_every_run_id_beyond_2_63_is_refused(capsys, tmp_path, monkeypatch, line):
    monkeypatch.chdir(tmp_path)
    for value in (-1, 0, 2**63, BEYOND_ID):
        shown = refused(capsys, line.format(value).split())
        assert f"expected a whole number 1..{2**63 - 1}, got {value}" in shown, shown


@pytest.mark.parametrize("line,option", [
    ("meter read --port x --timeout 1e300", "timeout"),
    ("spectro read --port x --timeout 1e300", "timeout"),
    ("dimmer get --port x --timeout 1e300", "timeout"),
    ("spectro read --port x --integration-ms 1e300", "--integration-ms"),
    ("emulate meter --duration 1e300", "--duration"),
    ("emulate meter --duration 0.1 --lux 1e300", "--lux"),
    ("photograph s.toml --pattern R=1 --out x.tif --exposure-time 1e300", "--exposure-time"),
    (TUNE + " --settle-s 1e300", "--settle-s"),
    (TUNE + " --warmup-s 1e300", "--warmup-s"),
])
def test_every_duration_option_refuses_1e300(capsys, tmp_path, monkeypatch, line, option):
    monkeypatch.chdir(tmp_path)
    shown = refused(capsys, line.split())
    assert option in shown, shown


# -- settings in files ----------------------------------------------------------------

QUICK = (ROOT / "campaigns" / "quick.toml").read_text()


def campaign_with(tmp_path: Path, setting: str, patterns: str | None = None) -> Path:
    """The built-in quick campaign with one top-level ``setting`` line replacing its own
    (or added), and its patterns table replaced by ``patterns`` if given."""
    key = setting.split("=")[0].strip()
    head, _, grid = QUICK.partition("[patterns.grid]")
    lines = [ln for ln in head.splitlines() if not ln.startswith(key + " ")]
    text = "\n".join([setting, *lines]) + "\n" + (patterns or "[patterns.grid]" + grid)
    path = tmp_path / "c.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("setting,key", [
    ("max_level = 0", "max_level"), ("max_level = -1", "max_level"),
    (f"max_level = {HUGE}", "max_level"), ("max_level = 70000", "max_level"),
    ("seed = -1", "seed"), (f"seed = {2**63}", "seed"),
    ("repeats = 0", "repeats"), ("repeats = -1", "repeats"),
    ("settle_s = 1e300", "settle_s"), ("warmup_s = 1e300", "warmup_s"),
    ("settle_s = -1", "settle_s"),
])
def test_every_campaign_setting_refuses_bad_integers_and_durations(capsys, tmp_path, setting,
                                                                   key):
    path = campaign_with(tmp_path, setting)
    shown = refused(capsys, ["run", path, "--db", tmp_path / "x.sqlite"])
    assert f"key {key!r}" in shown and str(path) in shown, shown
    assert not (tmp_path / "x.sqlite").exists()


@pytest.mark.parametrize("extra,key", [
    ('on_device_error = "retry"\nretries = 0', "retries"),
    ('on_device_error = "retry"\nretries = 1000', "retries"),
    ("reference = [100, 100, 100, 100]\nreference_every = 0", "reference_every"),
    ("reference = [100, 100, 100, 100]\nreference_every = -1", "reference_every"),
])
def test_the_campaigns_retry_and_reference_counts(capsys, tmp_path, extra, key):
    text = QUICK.replace('on_device_error = "stop"\n', "")
    path = tmp_path / "c.toml"
    path.write_text(extra + "\n" + text)
    shown = refused(capsys, ["run", path, "--db", tmp_path / "x.sqlite"])
    assert f"key {key!r}" in shown, shown


@pytest.mark.parametrize("patterns,key", [
    ('[patterns.single_channel]\nchannels = 5\nlevels = [100]\n', "patterns.single_channel."
                                                                   "channels"),
    ('[patterns.single_channel]\nchannels = "R"\nlevels = [100]\n', "patterns.single_channel."
                                                                     "channels"),
    ("[patterns.grid]\nlevels = { start = -1, stop = 10, step = 1 }\n", "patterns.grid.levels."
                                                                        "start"),
    ("[patterns.grid]\nlevels = { start = 1, stop = 10, step = 0 }\n", "patterns.grid.levels."
                                                                       "step"),
    (f"[patterns.grid]\nlevels = {{ start = 1, stop = 10, step = {HUGE} }}\n",
     "patterns.grid.levels.step"),
    (f"[patterns.grid]\nlevels = [1, {HUGE}]\n", "patterns.grid.levels"),
])
def test_the_pattern_tables_integers(capsys, tmp_path, patterns, key):
    path = campaign_with(tmp_path, "settle_s = 0", patterns)
    shown = refused(capsys, ["run", path, "--db", tmp_path / "x.sqlite"])
    assert repr(key) in shown, shown  # the one-line error names the key as the TOML spells it


DIMMER = '[dimmer]\ndriver = "modbus-tcp"\nport = "h:502"\n'


@pytest.mark.parametrize("section,setting,key", [
    ('[dimmer]\ndriver = "modbus-tcp"\nport = "h:502"\n', "timeout_s = 1e300", "dimmer.timeout_s"),
    ('[dimmer]\ndriver = "modbus-tcp"\nport = "h:502"\n', "retries = -1", "dimmer.retries"),
    ('[dimmer]\ndriver = "modbus-tcp"\nport = "h:502"\n', f"retries = {HUGE}", "dimmer.retries"),
    ('[dimmer]\ndriver = "modbus-tcp"\nport = "h:502"\n', "device_id = 0", "dimmer.device_id"),
    ('[dimmer]\ndriver = "modbus-tcp"\nport = "h:502"\n', f"max_level = {HUGE}",
     "dimmer.max_level"),
    ('[dimmer]\ndriver = "modbus-rtu"\nport = "/dev/x"\n', "baudrate = 0", "dimmer.baudrate"),
    ('[dimmer]\ndriver = "modbus-rtu"\nport = "/dev/x"\n', f"baudrate = {HUGE}",
     "dimmer.baudrate"),
    (f'{DIMMER}[meter]\ndriver = "cl200a"\nport = "/dev/x"\n', "timeout_s = 1e300",
     "meter.timeout_s"),
    (f'{DIMMER}[meter]\ndriver = "cl200a"\nport = "/dev/x"\n', "pc_mode_gap_s = 1e300",
     "meter.pc_mode_gap_s"),
    (f'{DIMMER}[meter]\ndriver = "cl200a"\nport = "/dev/x"\n', "integration_s = 1e300",
     "meter.integration_s"),
    (f'{DIMMER}[spectrometer]\ndriver = "specbos"\nport = "/dev/x"\n', "retries = 101",
     "spectrometer.retries"),
])
def test_every_rig_setting_refuses_bad_integers_and_durations(capsys, tmp_path, section,
                                                              setting, key):
    path = tmp_path / "rig.toml"
    path.write_text(f'name = "r"\n{section}{setting}\n')
    shown = refused(capsys, ["run", "quick", "--rig", path, "--db", tmp_path / "x.sqlite"])
    assert f"{key!r}" in shown and str(path) in shown, shown


@pytest.mark.parametrize("setting,key", [("seed = -1", "seed"), (f"seed = {2**63}", "seed"),
                                         ("step_duration_s = 1e300", "step_duration_s")])
def test_the_virtual_labs_integers_and_durations(capsys, tmp_path, setting, key):
    lab = (ROOT / "rig" / "builtin" / "virtual_lab.toml").read_text()
    name = setting.split(" ")[0]
    lines = [ln for ln in lab.splitlines() if not ln.startswith(name + " ")]
    path = tmp_path / "lab.toml"
    path.write_text(setting + "\n" + "\n".join(lines) + "\n")
    shown = refused(capsys, ["run", "quick", "--lab", path, "--db", tmp_path / "x.sqlite"])
    assert f"key {key!r}" in shown, shown


def test_the_store_itself_refuses_a_run_id_beyond_2_63(tmp_path):
    from rig.errors import UnknownRunError
    from rig.store.store import Store

    with Store(tmp_path / "x.sqlite") as store:
        for run_id in (0, -1, 2**63, BEYOND_ID):
            with pytest.raises(UnknownRunError, match=f"no run {run_id} "):
                store.run(run_id)
