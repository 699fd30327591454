"""Run a child process as an unprivileged user, for tests of what permissions refuse.

File permissions do not bind root, and CI runs as root: a test of a store the user cannot
write, or of a kernel library another user planted, runs its subject in a child process
that drops to the user ``nobody`` (``subprocess``'s ``user``/``group``, no extra groups).
Run by anyone else, the child runs as that user, who is unprivileged already. Where the
child cannot run this interpreter (pyenv's, under root's 0700 home), it runs the system's
Python of the same version on the same packages (:func:`child_python`); with neither, the
test is skipped and says why.

The child cannot reach pytest's ``tmp_path`` (root's, mode 0700): :func:`child_folder`
makes it a folder of its own, 0700 and owned by it, which is also its ``HOME``,
``XDG_CACHE_HOME`` root and ``TMPDIR`` (so nothing it does touches a shared folder).

Nor can it reach a checkout (or a ``.venv`` inside it) under a folder only root may enter, as
``git clone . "$(mktemp -d)"`` makes: :func:`readable` gives it a mirror of such a path, in a
session folder others may enter, built of hard links (a copy across file systems), so the
child imports the same files.
"""

from __future__ import annotations

import atexit
import contextlib
import errno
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


def _child_can_reach(path: Path) -> bool:
    """Whether the child may enter (or read) ``path`` and every folder above it, by the
    permission bits for others (it is neither their owner nor in their group)."""
    if not dropping():
        return True
    uid = child_ids()[0]
    path = Path(path).absolute()
    for part in (path, *path.parents):
        try:
            mode = part.stat()
        except OSError:
            return False
        needed = 0o005 if part.is_dir() else 0o004
        if mode.st_uid != uid and mode.st_mode & needed != needed:
            return False
    return True


def _link_or_copy(source: str, target: str) -> str:
    """A hard link of ``source`` at ``target``, or a copy across file systems; nothing for a
    dangling link (copytree's own check of those resolves relative links from the cwd)."""
    if not os.path.exists(source):
        return target
    try:
        os.link(os.path.realpath(source), target)
    except OSError as error:
        if error.errno not in (errno.EXDEV, errno.EPERM, errno.EMLINK):
            raise
        shutil.copy2(source, target)
    return target


@functools.cache
def _mirror_root() -> Path:
    """The session's folder of mirrors (mode 0755, removed at exit)."""
    folder = Path(tempfile.mkdtemp(prefix="rig-readable-", dir="/tmp"))
    folder.chmod(0o755)
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return folder


@functools.cache
def readable(path: Path, only: tuple[str, ...] = ()) -> Path:
    """``path`` if the child can reach it; else its mirror (of ``only`` below it, if given),
    made once per session. Links in it are followed (``rig/builtin``'s point out of the
    package, to the checkout's ``campaigns/``, as a wheel's copies do). Hard links keep each
    file's owner and mode, and the mirror's folders keep theirs, so the kernel's checks of
    its folder see what they see in place."""
    path = Path(path)
    if _child_can_reach(path):
        return path
    mirror = _mirror_root() / f"{len(os.listdir(_mirror_root()))}-{path.name}"
    skip = shutil.ignore_patterns("__pycache__", ".pytest_cache")
    if only:
        mirror.mkdir()
        shutil.copystat(path, mirror)
        for name in only:
            shutil.copytree(path / name, mirror / name, ignore=skip, copy_function=_link_or_copy)
    else:
        shutil.copytree(path, mirror, ignore=skip, copy_function=_link_or_copy)
    return mirror


def _runs_as_child(python: str) -> bool:
    """Whether the child can run ``python``, and it is this interpreter's version."""
    uid, gid = child_ids()
    try:
        done = subprocess.run([python, "-c", "import sys; print(sys.version_info[:2])"],
                              user=uid, group=gid, extra_groups=[], cwd="/",
                              capture_output=True, text=True, check=True, timeout=60)
    except (OSError, subprocess.SubprocessError):
        return False
    return done.stdout.strip() == str(sys.version_info[:2])


@functools.cache
def child_python() -> tuple[str, list[str]]:
    """(interpreter, path entries) for the child: this interpreter where the child can run
    it; else (an interpreter under root's 0700 home, as pyenv installs it) the system's
    Python of the same version, given this one's ``sys.path`` bar its standard library, so
    that it imports the same packages. ("", []) where there is neither."""
    if not dropping() or _runs_as_child(sys.executable):
        return sys.executable, []
    version = f"python{sys.version_info.major}.{sys.version_info.minor}"
    for folder in ("/usr/local/bin", "/usr/bin"):
        if _runs_as_child(candidate := str(Path(folder, version))):
            stdlib = Path(sys.base_prefix).resolve()
            return candidate, [str(readable(Path(entry))) for entry in sys.path
                               if entry and Path(entry).is_dir()
                               and not Path(entry).resolve().is_relative_to(stdlib)
                               and Path(entry).resolve() != ROOT]
    return "", []


def python_as_child(args, folder: Path, *, first_on_path: Path | None = None,
                    timeout: float = 120) -> subprocess.CompletedProcess:
    """Run ``python ARGS...`` (:func:`child_python`) as the child in ``folder`` (its home,
    cache and temporary folder), with ``first_on_path`` (if given), then this checkout,
    first on its ``PYTHONPATH``; text output captured."""
    python, inherited = child_python()
    if not python:
        pytest.skip(f"user {USER!r} can run neither {sys.executable} nor a system "
                    f"python{sys.version_info.major}.{sys.version_info.minor}")
    uid, gid = child_ids()
    drop = {"user": uid, "group": gid, "extra_groups": []} if dropping() else {}
    path = [str(first_on_path) if first_on_path else "",
            str(readable(ROOT, only=("rig", "drivers", "sim"))),
            os.environ.get("PYTHONPATH", ""), *inherited]
    env = {**os.environ, "HOME": str(folder), "XDG_CACHE_HOME": str(folder / ".cache"),
           "TMPDIR": str(folder / "tmp"), "PYTHONPATH": os.pathsep.join(filter(None, path)),
           "PYTHONDONTWRITEBYTECODE": "1"}
    return subprocess.run([python, *map(str, args)], capture_output=True, text=True,
                          cwd=folder, env=env, timeout=timeout, **drop)
