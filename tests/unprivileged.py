"""Run a child process as an unprivileged user, for tests of what permissions refuse.

File permissions do not bind root, and CI runs as root: a test of a store the user cannot
write, or of a kernel library another user planted, runs its subject in a child process
that drops to the user ``nobody`` (``subprocess``'s ``user``/``group``, no extra groups).
Run by anyone else, the child runs as that user, who is unprivileged already. Where the
child cannot run this interpreter (one installed under root's 0700 home), the test is
skipped and says so: run the tests with a Python other users can run.

The child cannot reach pytest's ``tmp_path`` (root's, mode 0700): :func:`child_folder`
makes it a folder of its own, 0700 and owned by it, which is also its ``HOME``,
``XDG_CACHE_HOME`` root and ``TMPDIR`` (so nothing it does touches a shared folder).
"""

from __future__ import annotations

import contextlib
import functools
import os
import pwd
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
USER = "nobody"


def dropping() -> bool:
    """Whether the child drops privileges (this process is root)."""
    return os.geteuid() == 0


def child_ids() -> tuple[int, int]:
    """(uid, gid) the child runs as."""
    if not dropping():
        return os.getuid(), os.getgid()
    try:
        entry = pwd.getpwnam(USER)
    except KeyError:
        pytest.fail(f"running as root and there is no user {USER!r} to drop to")
    return entry.pw_uid, entry.pw_gid


def give(path: Path, uid: int | None = None) -> None:
    """Make ``path`` and all below it the child's (or ``uid``'s): a no-op unless root."""
    if not dropping():
        return
    uid, gid = (uid, child_ids()[1]) if uid is not None else child_ids()
    for folder, _, files in os.walk(path):
        os.chown(folder, uid, gid, follow_symlinks=False)
        for name in files:
            os.chown(Path(folder, name), uid, gid, follow_symlinks=False)


@contextlib.contextmanager
def child_folder():
    """A fresh folder the child owns (mode 0700), with ``tmp/`` inside; removed after."""
    folder = Path(tempfile.mkdtemp(prefix="rig-child-"))
    (folder / "tmp").mkdir(mode=0o700)
    give(folder)
    try:
        yield folder
    finally:
        for below, names, _ in os.walk(folder):  # a test may leave folders read-only
            for name in names:
                os.chmod(Path(below, name), 0o700, follow_symlinks=False)
        shutil.rmtree(folder)


@functools.cache
def _child_cannot_run_python() -> str:
    """Why the child cannot run this interpreter, or "" where it can."""
    if not dropping():
        return ""
    uid, gid = child_ids()
    try:
        subprocess.run([sys.executable, "-c", ""], user=uid, group=gid, extra_groups=[],
                       cwd="/", capture_output=True, check=True, timeout=60)
    except (OSError, subprocess.CalledProcessError) as error:
        return f"user {USER!r} cannot run {sys.executable} ({error})"
    return ""


def run_as_child(args, folder: Path, *, env: dict | None = None, cwd: Path | None = None,
                 timeout: float = 120) -> subprocess.CompletedProcess:
    """Run ``args`` as the child in ``folder`` (its home, cache and temporary folder), with
    this checkout first on its ``PYTHONPATH``; text output captured."""
    if why := _child_cannot_run_python():
        pytest.skip(why)
    uid, gid = child_ids()
    drop = {"user": uid, "group": gid, "extra_groups": []} if dropping() else {}
    path = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    child_env = {**os.environ, "HOME": str(folder), "XDG_CACHE_HOME": str(folder / ".cache"),
                 "TMPDIR": str(folder / "tmp"), "PYTHONPATH": path,
                 "PYTHONDONTWRITEBYTECODE": "1", **(env or {})}
    return subprocess.run([str(a) for a in args], capture_output=True, text=True,
                          cwd=cwd or folder, env=child_env, timeout=timeout, **drop)


def python_as_child(code: str, folder: Path, *args, **kwargs) -> subprocess.CompletedProcess:
    """``python -c CODE ARGS...`` with this interpreter, as the child (:func:`run_as_child`)."""
    return run_as_child([sys.executable, "-c", code, *args], folder, **kwargs)
