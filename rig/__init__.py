"""Orchestration: config, campaign runner, storage, virtual lab, reports, CLI."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("spectral-rig")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0+unknown"
