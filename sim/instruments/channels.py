"""The luminaire's channels, by name, in the order of every (R, G, B, Y) array.

Kept in a module of its own, free of colour-science, so that code which only needs
the names (configs, the store's schema, the runner) imports no colorimetry.
"""

CHANNELS = ("R", "G", "B", "Y")
