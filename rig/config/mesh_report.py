"""What a mesh is once loaded, and what about it looks wrong: the report
``rig/config/meshes.py`` logs for each ``shape = "mesh"`` surface (docs/scenes.md, "Meshes").

A file read wrong rarely fails: it renders, wrongly. These checks catch what a misread or a
mis-exported file leaves behind: faces given twice, faces turned against their neighbours,
a model a thousand times too large or too small for a room, and (in ``meshes.py``) a share of
zero-area triangles that no sound model has.
"""

from __future__ import annotations

import numpy as np

DEGENERATE_LIMIT = 0.01
"""More than this share of a mesh's triangles degenerate (zero area) is refused unless the
scene allows it: a sound export has next to none; a misread file (indices pointing at the
wrong vertices, lost vertex lines) or rounded coordinates give many."""
ROOM_EXTENT_M = (0.01, 1000.0)
"""A mesh in a room is between 1 cm and 1 km across; outside, its ``units`` are likely
wrong (a room drawn in mm read as m is 1000 times too large)."""
TYPICAL_EXTENT_M = 3.0
"""The size a unit is judged by when suggesting another: a room, a desk, a luminaire."""


def duplicate_faces(faces: np.ndarray) -> int:
    """How many of ``faces`` (F, 3) repeat an earlier face's three corners (in any order or
    winding): coplanar twins that fight over the same place."""
    if not len(faces):
        return 0
    corners = np.sort(faces, axis=1)
    return len(faces) - len(np.unique(corners, axis=0))


def same_way_edges(faces: np.ndarray) -> int:
    """How many edges two faces of ``faces`` (F, 3) traverse the same way: in a consistently
    wound mesh each shared edge runs opposite ways in its two faces, so each such edge marks
    a face turned against its neighbour (its front where its back should be). Faces given
    twice are counted once."""
    if not len(faces):
        return 0
    _, first = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
    faces = faces[np.sort(first)]
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    directed = directed[directed[:, 0] != directed[:, 1]]
    _, count = np.unique(directed, axis=0, return_counts=True)
    return int((count > 1).sum())


def extent_note(extent_m: float, units: str, metres_per: dict[str, tuple[int, int]]) -> str | None:
    """A line when a mesh ``extent_m`` across (its bounding box's largest side, metres) is far
    from a room's size for the stated ``units``, with the unit that would make it room-sized
    (``metres_per``: unit -> (a, b), metres per unit a / b); None when it is room-sized."""
    low, high = ROOM_EXTENT_M
    if low <= extent_m <= high or extent_m == 0:
        return None
    stated = metres_per[units][0] / metres_per[units][1]
    fits = {}
    for unit, (a, b) in metres_per.items():
        size = extent_m / stated * a / b
        if unit != units and low <= size <= high:
            fits[unit] = size
    side = "larger" if extent_m > high else "smaller"
    note = (f"its bounding box is {extent_m:.4g} m across with units = {units!r}, far {side} "
            f"than a room's furnishings ({low:g} m to {high:g} m)")
    if fits:
        best = min(fits, key=lambda u: abs(np.log(fits[u] / TYPICAL_EXTENT_M)))
        note += f": with units = {best!r} it would be {fits[best]:.4g} m; check the file's units"
    return note


def degenerate_cause(file_repeated: int, coincident: int, collinear: int, reader: str) -> str:
    """The likely cause of a mesh's degenerate triangles from their kinds: ``file_repeated``
    name one vertex twice in the file, ``coincident`` have distinct vertices at one
    position, ``collinear`` three corners on a line; ``reader`` names what read the file."""
    kinds = {"repeated": file_repeated, "coincident": coincident, "collinear": collinear}
    most = max(kinds, key=kinds.get)
    if most == "repeated":
        return (f"most name the same vertex twice in the file: its face indices do not point "
                f"at the vertices its writer meant (relative indices or lost vertex lines "
                f"misread by the program that wrote or converted it; read by {reader}) or an "
                "exporter collapsed edges")
    if most == "coincident":
        return ("most have corners at distinct vertices that lie at the same position: the "
                "coordinates were written with too few digits for the model's size (a model "
                "drawn in mm exported in m with 3 decimals?); export with more precision or in "
                "the drawing's own units")
    return ("most have three corners on a line (slivers): T-junction fillers or coordinates "
            "rounded on export; export with more precision")


def summary(triangles: np.ndarray, materials: str, polygons: int | None) -> str:
    """The report's first line: the triangles (from how many polygons), the materials, and
    the bounding box of ``triangles`` (T, 3, 3), metres in the room."""
    low, high = triangles.reshape(-1, 3).min(axis=0), triangles.reshape(-1, 3).max(axis=0)
    size = " x ".join(f"{d:.4g}" for d in high - low)
    box = ", ".join(f"{axis} {a:.4g}..{b:.4g}" for axis, a, b in zip("xyz", low, high,
                                                                     strict=True))
    source = f" from {polygons} polygons" if polygons is not None else ""
    return (f"{len(triangles)} triangles{source}, materials {materials}, bounding box "
            f"{size} m ({box} m)")
