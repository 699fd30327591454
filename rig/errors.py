"""The exception family of :mod:`rig`."""


class RigError(Exception):
    """Base of every error raised by :mod:`rig`."""


class InputError(RigError, ValueError):
    """A file or option a user gave cannot be used.

    The message names the file, the row or column (or key) and what was
    expected; the CLI prints it as one line and exits with status 2.
    """
