"""The ray kernel's files: the library's name, the record of its build, and the checks on both.

Shared by ``setup.py`` (which builds ``kernel.c`` into the package when the package is
built, then writes the record) and :mod:`sim.render.kernel` (which loads the library only
after these checks pass). It imports nothing outside the standard library, so that the
build can load it by its path before numpy or the package are installed.

The record (``librigkernel.json`` beside the library) holds the SHA-256 of the built file
and of the ``kernel.c`` it was built from: a library that was damaged, replaced or built
from another source does not match it and is never opened.
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
import sys
from pathlib import Path

STEM = "librigkernel"
RECORD = f"{STEM}.json"


class KernelFileError(RuntimeError):
    """A kernel file that is missing, unsafe to load or not the one recorded."""


def library_name(platform: str = sys.platform) -> str:
    """The kernel's file name on ``platform``: ``librigkernel.dylib`` on macOS, else
    ``librigkernel.so`` (Linux; other systems are not supported, README)."""
    return f"{STEM}.dylib" if platform == "darwin" else f"{STEM}.so"


def sha256_of(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def write_record(library: Path, source: Path) -> Path:
    """Record, beside ``library``, its SHA-256 and that of the ``source`` it was built from."""
    record = Path(library).with_name(RECORD)
    record.write_text(json.dumps({"library": Path(library).name,
                                  "library_sha256": sha256_of(library),
                                  "source_sha256": sha256_of(source)}, indent=1) + "\n")
    return record


def check_owned(path: Path) -> None:
    """Refuse ``path`` unless it is a real file or folder (not a link) owned by this user or
    root and writable by no one else: whoever else could write it could choose the code
    that runs."""
    try:
        info = os.lstat(path)
    except OSError as error:
        raise KernelFileError(f"{path}: {error.strerror}") from None
    if not (stat.S_ISREG(info.st_mode) or stat.S_ISDIR(info.st_mode)):
        raise KernelFileError(f"{path}: not a plain file or folder (a link?); refused")
    if info.st_uid not in (os.geteuid(), 0):
        raise KernelFileError(f"{path}: owned by uid {info.st_uid}, not by this user "
                              f"({os.geteuid()}) or root; refused")
    if info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise KernelFileError(f"{path}: writable by group or others "
                              f"(mode {stat.S_IMODE(info.st_mode):04o}); refused")


def verify(library: Path, source: Path | None) -> None:
    """Raise :class:`KernelFileError` unless ``library``, its folder and its record pass
    :func:`check_owned` and the library (and ``source``, where it is installed) are the
    files the record names."""
    library = Path(library)
    if not library.is_file():
        raise KernelFileError(f"{library} was not built with the package (installed without "
                              "a C compiler?): reinstall with one, or in a checkout run "
                              "python setup.py build_ext --inplace")
    record_path = library.with_name(RECORD)
    for path in (library.parent, library, record_path):
        check_owned(path)
    try:
        record = json.loads(record_path.read_text())
        wanted_library, wanted_source = record["library_sha256"], record["source_sha256"]
    except (ValueError, KeyError, TypeError) as error:
        raise KernelFileError(f"{record_path}: not a kernel record ({error})") from None
    if sha256_of(library) != wanted_library:
        raise KernelFileError(f"{library}: its SHA-256 is not the one recorded in "
                              f"{record_path.name} (damaged or replaced); not loaded")
    if source is not None and Path(source).is_file() and sha256_of(source) != wanted_source:
        raise KernelFileError(f"{library} was built from another {Path(source).name}; "
                              "rebuild it (pip install, or python setup.py build_ext --inplace)")
