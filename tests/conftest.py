"""Shared test settings (a hypothesis profile sized for a 2-core CI machine) and fixtures that
run the ``rig`` command."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

from rig.cli import main

settings.register_profile(
    "ci", max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture
def rig(capsys):
    """Run ``rig ARGS`` in-process; return (exit status, stdout, stderr)."""

    def run(*args):
        status = main([str(a) for a in args])
        captured = capsys.readouterr()
        return status, captured.out, captured.err

    return run


@pytest.fixture
def rig_process():
    """Run the installed ``rig`` console script in a child process."""

    def run(*args, cwd=None):
        done = subprocess.run([sys.executable, "-m", "rig.cli", *map(str, args)],
                              capture_output=True, text=True, cwd=cwd, timeout=120)
        return done.returncode, done.stdout, done.stderr

    return run


def pytest_addoption(parser):
    """Ports of real instruments for tests/drivers/test_hardware.py (docs/drivers.md,
    "Hardware tests"); without them those tests are skipped."""
    group = parser.getgroup("hardware", "tests against real instruments")
    group.addoption("--meter-port", metavar="URL", help="a CL-200A's serial port or URL")
    group.addoption("--meter-identity", metavar="TEXT", default="Konica Minolta CL-200A",
                    help="the meter's identity, e.g. with its serial number (the CL-200A "
                         "protocol has none to query)")
    group.addoption("--spectro-port", metavar="URL", help="a specbos's serial port or URL")
    group.addoption("--dimmer", metavar="URL|tcp://HOST:PORT",
                    help="a Modbus dimmer: its RTU serial port or URL, or tcp://HOST:PORT")
    group.addoption("--dimmer-id", type=int, default=1, help="its unit id (default 1)")
    group.addoption("--dimmer-baudrate", type=int, default=19200, help="RTU (default 19200)")
    group.addoption("--dimmer-parity", default="E", choices=("E", "O", "N"),
                    help="RTU parity (default E: 8E1)")
    group.addoption("--dimmer-max-level", type=int, default=1000,
                    help="its full-scale level (default 1000)")
    group.addoption("--record-cassettes", metavar="DIR",
                    help="record each hardware test's traffic into DIR/<test>.jsonl")


REPORT_CAMPAIGNS = Path(__file__).parent / "report" / "campaigns"


@pytest.fixture(scope="session")
def transport_cache(tmp_path_factory):
    """One transport cache (``--cache``) for the session's renders and photographs of the
    same scenes: a transport one test solved serves the next at no cost. Its key covers the
    scene and every setting (rig.analysis.rendering.transport_key), so a test never gets
    another scene's or quality's transport; a test of solving or of the cache itself keeps
    a cache of its own."""
    return tmp_path_factory.mktemp("transport-cache")


@pytest.fixture(scope="session")
def lab_store(tmp_path_factory):
    """A small virtual-lab store: (store path, grid run id, characterisation run id), the
    grid (81 patterns) simulated from the characterisation (17 spectra)."""
    from rig.analysis.simulation import simulate_run
    from rig.config.campaigns import load_campaign
    from rig.config.rigs import load_rig
    from rig.run.session import start
    from rig.store.store import Store

    path = tmp_path_factory.mktemp("report-store") / "lab.sqlite"
    rig = load_rig("virtual")
    char = start(path, load_campaign(REPORT_CAMPAIGNS / "char-small.toml"), rig, progress=None)
    grid = start(path, load_campaign(REPORT_CAMPAIGNS / "grid-small.toml"), rig, progress=None)
    assert (char.status, grid.status) == ("completed", "completed")
    with Store(path) as store:
        simulate_run(store, grid.run_id, char.run_id)
    return path, grid.run_id, char.run_id
# -- a real PostgreSQL server (tests/pg_server.py), and stores of both backends ------------

_POSTGRES: dict = {"ran": set()}
"""The session's server, once asked for ({"server": PgServer | None, "why": str}), and the
tests that used it ("ran")."""


def postgres_server():
    """The session's throwaway PostgreSQL server, started at the first use; skip the
    calling test, with the reason, where it cannot be started."""
    if "server" not in _POSTGRES:
        from tests.pg_server import start_server

        _POSTGRES["server"], _POSTGRES["why"] = start_server()
    if _POSTGRES["server"] is None:
        pytest.skip(f"PostgreSQL server not available: {_POSTGRES['why']}")
    return _POSTGRES["server"]


@pytest.fixture(scope="session")
def pg_server():
    return postgres_server()


@pytest.fixture
def pg_url():
    """A fresh, empty PostgreSQL database's URL."""
    return postgres_server().new_database()


def pytest_runtest_setup(item):
    params = getattr(getattr(item, "callspec", None), "params", {})
    if {"pg_server", "pg_url"} & set(item.fixturenames) or "postgresql" in params.values():
        _POSTGRES["ran"].add(item.nodeid)


BACKENDS = ("sqlite", "postgresql")


def new_store_target(backend: str, folder, name: str = "lab.sqlite"):
    """Where a new store of ``backend`` goes: a file in ``folder``, or a fresh database."""
    if backend == "sqlite":
        return folder / name
    return postgres_server().new_database()


@pytest.fixture(params=BACKENDS)
def backend(request):
    """Each backend in turn; the PostgreSQL one is skipped where no server starts."""
    if request.param == "postgresql":
        postgres_server()
    return request.param


@pytest.fixture
def db(backend, tmp_path):
    """A new store's ``--db`` of each backend: an SQLite path, or a PostgreSQL URL."""
    return new_store_target(backend, tmp_path)


def pytest_terminal_summary(terminalreporter):
    if "server" not in _POSTGRES:
        return
    server = _POSTGRES["server"]
    if server is None:
        terminalreporter.write_line(f"PostgreSQL tests SKIPPED: the server could not be "
                                    f"started: {_POSTGRES['why']}", yellow=True, bold=True)
        return
    passed = {r.nodeid for r in terminalreporter.stats.get("passed", [])}
    terminalreporter.write_line(
        f"PostgreSQL {server.version}: {len(passed & _POSTGRES['ran'])} of "
        f"{len(_POSTGRES['ran'])} tests on a real server passed (throwaway cluster, "
        f"Unix socket in {server.dir})")


def pytest_sessionfinish(session):
    if _POSTGRES.get("server") is not None:
        _POSTGRES["server"].close()
