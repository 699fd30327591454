"""pyserial URL handlers: ``record://`` and ``replay://`` (see docs/cassettes.md)."""
