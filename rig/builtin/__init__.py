"""Built-in data shipped with the package (read with :mod:`importlib.resources`).

``rigs/*.toml``: the built-in rig configs (``virtual``, ``virtual-serial``);
``virtual_lab.toml``: the virtual lab's physics parameters; ``campaigns/``:
the lab's campaigns, the same files as the top-level ``campaigns/`` folder
(a link in the source tree, copied into a wheel); ``photometry/``: the virtual lab's
luminaire file (``virtual-lab-downlight.ies``) and ``scenes/``: the room the demo renders
(``virtual-lab-room.toml`` and its mesh), links to the same files in ``fixtures/``.
"""

from importlib.resources import files
from importlib.resources.abc import Traversable


def builtin_file(*parts: str) -> Traversable:
    """A file of the built-in data, e.g. ``builtin_file("campaigns", "rgby-grid.toml")``."""
    return files(__name__).joinpath(*parts)
