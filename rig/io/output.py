"""Writing the files a user asks for, with errors that say what went wrong.

- :func:`check_output_path` before the work (a measurement, an export): a
  missing folder, a folder given as the file, or a place that cannot be
  written is bad input (:class:`InputError`, exit 2), found before anything
  is measured;
- :func:`write_output` writes a regular file whole or not at all (a temporary
  file beside it, renamed over it), and a device such as ``/dev/null``
  directly; a failure of the disk (full, gone) is an :class:`OutputError`
  (exit 1), never a silent success.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from rig.errors import InputError, OutputError


def check_output_path(path: str | Path, option: str = "--out") -> Path:
    """``path`` as a Path, after checking that a file can be written there."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{option} {path}: is a folder; give a file name inside it")
    parent = path.parent
    if not parent.is_dir():
        raise InputError(f"{option} {path}: the folder {parent} does not exist; create it first")
    if path.exists():
        if not os.access(path, os.W_OK):
            raise InputError(f"{option} {path}: the file is not writable")
    elif not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{option} {path}: cannot write into the folder {parent}")
    return path


def prepare_output_dir(path: str | Path, option: str = "--out") -> Path:
    """The folder ``path``, created with its parents if absent; a file in the way, or a
    place where no folder can be made, is bad input named with its option."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{option} {path}: is a file, not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InputError(f"{option} {path}: the folder cannot be made "
                         f"({error.strerror or error})") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise InputError(f"{option} {path}: the folder is not writable")
    return path


def write_output(path: str | Path, data: str | bytes, option: str = "--out",
                 sync: bool = True) -> Path:
    """Write ``data`` (text as UTF-8) to ``path``; see the module docstring. ``sync=False``
    skips the fsync: the file still appears whole or not at all to every process, but a
    crash of the machine (not of the process) may leave it empty; for the many images
    of ``rig render --run``, which are remade from the store, not measured."""
    path = check_output_path(path, option)
    payload = data.encode("utf-8") if isinstance(data, str) else data
    try:
        if path.exists() and not path.is_file():  # a device or a pipe: no rename onto it
            with open(path, "wb") as handle:
                handle.write(payload)
                handle.flush()
            return path
        handle, temp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(handle, "wb") as out:
                out.write(payload)
                out.flush()
                if sync:
                    os.fsync(out.fileno())
            os.chmod(temp, 0o644)
            os.replace(temp, path)
        except BaseException:
            Path(temp).unlink(missing_ok=True)
            raise
    except OSError as error:
        raise OutputError(f"{option} {path}: writing failed ({error.strerror or error}); "
                          "nothing was written there") from None
    return path
