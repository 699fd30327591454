"""The exception family of :mod:`rig`."""


class RigError(Exception):
    """Base of every error raised by :mod:`rig`."""


class InputError(RigError, ValueError):
    """A file or option a user gave cannot be used.

    The message names the file, the row or column (or key) and what was
    expected; the CLI prints it as one line and exits with status 2.
    """


class StoreError(RigError):
    """The store cannot be opened or used as asked (unknown schema, a changed plan, ...)."""


class NotAStoreError(StoreError, InputError):
    """The file given as a store is not one this version can open (not SQLite, a foreign
    SQLite file, empty, a folder, another schema version): the user's input, exit 2."""


class UnknownRunError(StoreError, InputError):
    """A run id that is not in the store: the user's input, so exit status 2."""


class OutputError(RigError):
    """A file could not be written (disk full, device gone): a failure of the world, exit 1."""


class RunLockedError(StoreError):
    """Another process is measuring this run (it holds the run's lock): exit 1."""


class StoreUnavailableError(StoreError):
    """The store's server could not be reached within the retry time; what was measured
    meanwhile is kept in the local spool and delivered by the next ``rig resume``."""


EXTRAS = {"embreex": "render", "trimesh": "render", "OpenEXR": "render",
          "rawpy": "photos", "tifffile": "photos", "PIL": "photos", "psycopg": "postgres"}
"""Each optional package (its import name) and the extra of pyproject.toml that installs
it; the core install (drivers, runner, SQLite, colorimetry, reports) needs none of them."""


class MissingExtraError(RigError):
    """A command needs a package of an extra that is not installed: a failure of this
    installation, not of the input, so exit 1; the message names the extra to install."""


def missing_extra(error: ModuleNotFoundError) -> MissingExtraError | None:
    """The one-line error for an import that failed because an extra is not installed, or
    None when the missing module is no extra's (a bug, to be shown as one)."""
    package = (error.name or "").split(".")[0]
    extra = EXTRAS.get(package)
    if extra is None:
        return None
    return MissingExtraError(f"this needs the [{extra}] extra ({package} is not installed): "
                             f"pip install 'spectral-rig[{extra}]'")


def require_extra(extra: str) -> None:
    """Raise :class:`MissingExtraError` unless every package of ``extra`` can be imported
    (checked without importing them): for a command that would find out only late."""
    from importlib.util import find_spec

    for package in sorted(p for p, e in EXTRAS.items() if e == extra):
        if find_spec(package) is None:
            raise missing_extra(ModuleNotFoundError(name=package))
