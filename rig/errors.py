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
