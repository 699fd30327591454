"""Wavefront OBJ text read into triangle arrays: the project's own reader, so that a file
means what the OBJ format says it means, whatever wrote it.

What it takes (the format as Wavefront's appendix B1 of the Advanced Visualizer manual
defines it, and as exporters write it):

- fields separated by any whitespace (spaces or tabs, any number of them), CRLF or LF line
  ends, ``#`` comments, a ``\\`` at a line's end continuing it on the next line;
- ``v x y z [w]`` (a trailing w or vertex colour is ignored), ``vt``, ``vn``: each counted
  on its own, so a relative (negative) index ``-1`` is the last of *its* kind read so far
  (the format's definition), not the file's last;
- ``f`` corners as ``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn``; polygons of any size are
  triangulated in their best-fit plane (concave ones too, :mod:`rig.config.triangulation`);
  a polygon whose corners leave that plane, or whose edges cross, is triangulated all the
  same and counted (:attr:`ObjMesh.not_planar`, :attr:`ObjMesh.self_intersecting`) for the
  mesh report;
- ``usemtl`` (the material of the faces that follow, kept across ``o`` and ``g``), ``mtllib``;
  ``o``, ``g``, ``s``, ``l``, ``p`` and display attributes read and set aside; free-form
  geometry (``curv``, ``surf``, ...) and unknown statements skipped and counted.

Every mistake is an :class:`ObjError` naming the line and what was expected. Text in, arrays
out: no file system, no scene; ``rig/config/meshes.py`` reads the file and its MTL.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig.config.triangulation import triangulate

SET_ASIDE = frozenset({"o", "g", "s", "mg", "l", "p", "vp", "lod", "bevel", "c_interp",
                       "d_interp", "usemap", "maplib", "shadow_obj", "trace_obj", "ctech",
                       "stech"})
"""Statements that carry no surface geometry (grouping, smoothing, lines, points, display
attributes): read past without a note."""
FREE_FORM = frozenset({"cstype", "deg", "bmat", "step", "curv", "curv2", "surf", "parm",
                       "trim", "hole", "scrv", "sp", "end", "con", "call", "csh"})
"""Free-form curves and surfaces (and the statements that call other files): not read;
counted, so the mesh report can say what was skipped."""


PLURAL = {"vertex": "vertices", "texture coordinate": "texture coordinates",
          "normal": "normals"}


class ObjError(ValueError):
    """A line of an OBJ text that cannot be read: ``line`` (1-based, the first physical line
    of a continued one) and ``problem`` (what was found, what was expected)."""

    def __init__(self, line: int, problem: str) -> None:
        super().__init__(f"line {line}: {problem}")
        self.line = line
        self.problem = problem


@dataclass(frozen=True)
class ObjMesh:
    """An OBJ's surface geometry as drawn.

    ``vertices`` (V, 3) float, every ``v`` of the file in its order and units; ``faces``
    (F, 3) int indices into them, the triangles of each polygon in the file's order, each
    wound as its polygon; ``group`` (F,) int indices into ``materials``, the ``usemtl`` name of
    each triangle in order of first use (``None``: faces before any ``usemtl``); ``polygons``
    the count of ``f`` statements; ``mtllibs`` the argument text of each ``mtllib``;
    ``not_planar`` and ``self_intersecting`` the line numbers of such polygons, and
    ``largest_departure`` the largest corner distance from a polygon's plane over its size;
    ``skipped`` statement keyword -> (count, first line) of what was not read.
    """

    vertices: np.ndarray
    faces: np.ndarray
    group: np.ndarray
    materials: tuple[str | None, ...]
    polygons: int
    mtllibs: tuple[str, ...]
    not_planar: tuple[int, ...] = ()
    self_intersecting: tuple[int, ...] = ()
    largest_departure: float = 0.0
    skipped: tuple[tuple[str, int, int], ...] = ()


def logical_lines(text: str):
    """(line number, text) of each statement: CRLF, CR and LF ends alike, comments cut, a
    trailing backslash joining the next physical line (numbered by its first)."""
    if text.startswith("\ufeff"):  # a byte-order mark some Windows exporters write
        text = text[1:]
    physical = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    i = 0
    while i < len(physical):
        number, line = i + 1, physical[i]
        i += 1
        if line.lstrip().startswith("#"):
            continue
        while line.rstrip().endswith("\\"):
            line = line.rstrip()[:-1] + " "
            if i < len(physical):
                line += physical[i]
                i += 1
        cut = line.find("#")
        if cut >= 0:
            line = line[:cut]
        if line.strip():
            yield number, line


def _numbers(fields: list[str], line: int, keyword: str, least: int, most: int,
             what: str) -> list[float]:
    if not least <= len(fields) <= most:
        count = f"{least}" if least == most else f"{least} to {most}"
        raise ObjError(line, f"'{keyword}' needs {count} numbers ({what}), got {len(fields)}")
    values = []
    for field in fields:
        try:
            if "_" in field:  # Python's float() takes 1_000; the format does not
                raise ValueError
            values.append(float(field))
        except ValueError:
            hint = " (a decimal comma? OBJ numbers use a point)" if "," in field else ""
            raise ObjError(line, f"'{keyword}': expected a number, got {field!r}{hint}") \
                from None
    return values


def _index(word: str, count: int, line: int, kind: str, forward: list) -> int:
    """The 0-based index of a face corner's ``word`` among ``count`` elements of ``kind``
    read so far; a positive index past them is kept in ``forward`` to check at the end."""
    try:
        if "_" in word:
            raise ValueError
        i = int(word)
    except ValueError:
        raise ObjError(line, f"'f': expected a {kind} index (an integer such as 3 or -1), "
                             f"got {word!r}") from None
    if i > 0:
        if i > count:
            forward.append((line, i))
        return i - 1
    if i == 0:
        raise ObjError(line, f"'f': {kind} index 0: OBJ indices start at 1 (or -1 for the "
                             f"last {kind} read)")
    if -i > count:
        raise ObjError(line, f"'f': {kind} index {i} is out of range: {count} {PLURAL[kind]} "
                             f"read so far (relative indices -1..-{count})" if count else
                       f"'f': {kind} index {i} is out of range: no {kind} read so far")
    return count + i


def read_obj(text: str) -> ObjMesh:
    """The :class:`ObjMesh` of an OBJ ``text``; an :class:`ObjError` for a line it cannot read.

    >>> read_obj("v 0 0 0\\nv\\t1 0 0\\nv 1 1 0\\nv 0 1 0\\nf -4 -3 -2 -1\\n").faces.tolist()
    [[0, 1, 2], [0, 2, 3]]
    """
    coordinates: list[float] = []
    counts = {"vertex": 0, "texture coordinate": 0, "normal": 0}
    forward = {kind: [] for kind in counts}
    polygons: list[list[int]] = []
    polygon_lines: list[int] = []
    polygon_material: list[int] = []
    materials: dict[str | None, int] = {}
    current: str | None = None
    mtllibs: list[str] = []
    skipped: dict[str, list[int]] = {}
    for number, line in logical_lines(text):
        fields = line.split()
        keyword = fields[0]
        if keyword == "v":
            coordinates += _numbers(fields[1:], number, "v", 3, 7, "x y z, and w or a colour")[:3]
            counts["vertex"] += 1
        elif keyword == "f" or keyword == "fo":
            polygons.append(_face(fields[1:], number, counts, forward))
            polygon_lines.append(number)
            polygon_material.append(materials.setdefault(current, len(materials)))
        elif keyword == "vt":
            _numbers(fields[1:], number, "vt", 1, 3, "u, v, w")
            counts["texture coordinate"] += 1
        elif keyword == "vn":
            _numbers(fields[1:], number, "vn", 3, 3, "x y z")
            counts["normal"] += 1
        elif keyword == "usemtl":
            if len(fields) < 2:
                raise ObjError(number, "'usemtl' needs a material name")
            current = line.split(None, 1)[1].strip()  # a name may hold spaces
        elif keyword == "mtllib":
            if len(fields) < 2:
                raise ObjError(number, "'mtllib' needs a file name")
            mtllibs.append(line.split(None, 1)[1].strip())
        elif keyword not in SET_ASIDE:
            skipped.setdefault(keyword, []).append(number)
    for kind, pending in forward.items():
        for line, i in pending:
            if i > counts[kind]:
                raise ObjError(line, f"'f': {kind} index {i} is out of range: the file has "
                                     f"{counts[kind]} {PLURAL[kind]}")
    vertices = np.array(coordinates, dtype=np.float64).reshape(-1, 3)
    faces, owner, not_planar, crossing, departure = triangulate(vertices, polygons)
    lines = np.array(polygon_lines, dtype=np.int64)
    group = np.array(polygon_material + [0], dtype=np.int64)[owner]
    return ObjMesh(vertices, faces, group, tuple(materials), len(polygons), tuple(mtllibs),
                   tuple(lines[not_planar].tolist()), tuple(lines[crossing].tolist()),
                   departure, tuple((k, len(v), v[0]) for k, v in skipped.items()))


def _face(corners: list[str], line: int, counts: dict, forward: dict) -> list[int]:
    """The 0-based vertex indices of an ``f`` statement's corners (texture and normal
    indices checked, then set aside), a corner repeated in a row counted once."""
    if len(corners) < 3:
        raise ObjError(line, f"'f' needs at least 3 corners (v, v/vt, v//vn or v/vt/vn), got "
                             f"{len(corners)}")
    count = counts["vertex"]
    try:  # the common case first: plain indices of vertices read so far
        plain = [int(c) for c in corners if "/" not in c and "_" not in c]
    except ValueError:
        plain = []
    if len(plain) == len(corners) and min(plain) > 0 and max(plain) <= count:
        if len(plain) == 3 and plain[0] != plain[1] != plain[2] != plain[0]:
            return [plain[0] - 1, plain[1] - 1, plain[2] - 1]
        return _polygon_of([i - 1 for i in plain])
    indices = []
    for corner in corners:
        parts = corner.split("/")
        if len(parts) > 3 or not parts[0]:
            raise ObjError(line, f"'f': expected a corner v, v/vt, v//vn or v/vt/vn, got "
                                 f"{corner!r}")
        v = _index(parts[0], counts["vertex"], line, "vertex", forward["vertex"])
        if len(parts) > 1 and parts[1]:
            _index(parts[1], counts["texture coordinate"], line, "texture coordinate",
                   forward["texture coordinate"])
        if len(parts) > 2 and parts[2]:
            _index(parts[2], counts["normal"], line, "normal", forward["normal"])
        indices.append(v)
    return _polygon_of(indices)


def _polygon_of(corners: list[int]) -> list[int]:
    """A face's corners, one repeated in a row counted once (and a closing repeat of the
    first dropped); a face of fewer than 3 distinct corners padded to a degenerate
    triangle, which the loader counts."""
    indices = []
    for v in corners:
        if not indices or indices[-1] != v:
            indices.append(v)
    if len(indices) > 1 and indices[0] == indices[-1]:
        indices.pop()  # a polygon closed by repeating its first corner
    while len(indices) < 3:  # a face of one or two distinct corners: a degenerate triangle
        indices.append(indices[-1])
    return indices
