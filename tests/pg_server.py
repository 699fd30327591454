"""A throwaway PostgreSQL cluster for the tests: ``initdb`` into a temporary folder, the
server on a Unix socket there (what the tests use) and on a free loopback port (nothing
reachable from outside; for what only TCP has, TLS), one fresh database per test,
stopped and removed at the end.

As root, ``initdb`` and ``postgres`` refuse to run: the cluster then belongs to the
``postgres`` user (Debian's package makes it) and the binaries run under ``runuser``.
Where the server cannot be started, :func:`start_server` says why, and the tests that
need it are skipped with that reason.
"""

from __future__ import annotations

import glob
import itertools
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
from pathlib import Path

import psycopg

SUPERUSER = "rig_test"


def find_binaries() -> Path:
    """The folder of ``pg_ctl`` and ``initdb``: on PATH, or Debian's versioned folder."""
    on_path = shutil.which("pg_ctl")
    if on_path and shutil.which("initdb"):
        return Path(os.path.realpath(on_path)).parent
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/pg_ctl"),
                   key=lambda p: int(Path(p).parts[-3]) if Path(p).parts[-3].isdigit() else 0)
    if not found:
        raise RuntimeError("no pg_ctl/initdb on PATH or in /usr/lib/postgresql/*/bin "
                           "(install Debian's postgresql package)")
    return Path(found[-1]).parent


class PgServer:
    def __init__(self) -> None:
        self.bin = find_binaries()
        self.as_user: str | None = None
        if os.geteuid() == 0:
            try:
                pwd.getpwnam("postgres")
            except KeyError:
                raise RuntimeError("running as root, and there is no 'postgres' user to run "
                                   "the server as") from None
            if not shutil.which("runuser"):
                raise RuntimeError("running as root, and there is no runuser to run the "
                                   "server as the 'postgres' user")
            self.as_user = "postgres"
        self.dir = Path(tempfile.mkdtemp(prefix="rig-pg-"))
        if self.as_user:
            shutil.chown(self.dir, self.as_user)
        self.data = self.dir / "data"
        self.log = self.dir / "server.log"
        self._names = itertools.count(1)
        with socket.socket() as probe:  # a free loopback port (TCP, for the TLS options)
            probe.bind(("127.0.0.1", 0))
            self.port = probe.getsockname()[1]
        self._run("initdb", "-D", self.data, "-U", SUPERUSER, "--auth=trust", "-E", "UTF8",
                  "--no-sync", "--locale=C")
        self.start()
        with psycopg.connect(self.url("postgres"), autocommit=True) as connection:
            self.version = connection.execute("SHOW server_version").fetchone()[0]

    def _run(self, tool: str, *args) -> str:
        command = [str(self.bin / tool), *map(str, args)]
        if self.as_user:
            command = ["runuser", "-u", self.as_user, "--", *command]
        done = subprocess.run(command, capture_output=True, text=True, timeout=60,
                              cwd=self.dir)  # a folder the server's user can enter
        if done.returncode != 0:
            log = self.log.read_text()[-1500:] if self.log.exists() else ""
            raise RuntimeError(f"{tool} failed ({done.returncode}): "
                               f"{(done.stderr or done.stdout).strip()[-1500:]} {log}")
        return done.stdout

    def start(self) -> None:
        options = (f"-k {self.dir} -p {self.port} -c listen_addresses=127.0.0.1 "
                   "-c fsync=off -c max_connections=60 -c shared_buffers=32MB")
        self._run("pg_ctl", "-D", self.data, "-l", self.log, "-w", "-t", "60", "-o", options,
                  "start")

    def stop(self, mode: str = "fast") -> None:
        """Stop the server: ``fast`` ends every client's connection at once."""
        self._run("pg_ctl", "-D", self.data, "-w", "-t", "60", "-m", mode, "stop")

    def url(self, dbname: str, user: str = SUPERUSER) -> str:
        """The database on the Unix socket."""
        return f"postgresql://{user}@/{dbname}?host={self.dir}&port={self.port}"

    def tcp_url(self, dbname: str, user: str = SUPERUSER) -> str:
        """The database on the loopback port."""
        return f"postgresql://{user}@127.0.0.1:{self.port}/{dbname}"

    def execute(self, sql: str, dbname: str = "postgres") -> list[tuple]:
        with psycopg.connect(self.url(dbname), autocommit=True) as connection:
            cursor = connection.execute(sql)
            return cursor.fetchall() if cursor.description else []

    def new_database(self) -> str:
        """The URL of a new, empty database."""
        name = f"test_{next(self._names)}"
        self.execute(f"CREATE DATABASE {name}")
        return self.url(name)

    def close(self) -> None:
        try:
            self.stop("immediate")
        except RuntimeError:
            pass
        shutil.rmtree(self.dir, ignore_errors=True)


def start_server() -> tuple[PgServer | None, str]:
    """(the server, "") or (None, why it could not be started)."""
    try:
        return PgServer(), ""
    except (RuntimeError, OSError, subprocess.SubprocessError, psycopg.Error) as error:
        return None, " ".join(str(error).split())[:400]
