"""A scene's ``shape = "mesh"`` surfaces: OBJ (with its MTL, read by the project's own
:mod:`rig.config.obj_reader`), PLY and glTF 2.0 (``.gltf``, ``.glb``, read through trimesh)
files into one :class:`~sim.render.scene.Surface`, with a report of what was loaded
(:mod:`rig.config.mesh_report`).

A file names its materials (an OBJ's ``usemtl``, each defined by a ``newmtl`` of its MTL; a
glTF material's ``name``). ``materials = { FILE_NAME = "scene material", ... }`` maps every
one of them to a scene material; ``material`` alone paints the whole mesh one material; with
both, ``material`` takes the triangles the file leaves without a material. ``units`` and
``up`` say how the file was drawn: its coordinates become metres, y up, before the
surface's own ``scale``, rotations and ``translate``. The rules and every error are in
docs/scenes.md ("Meshes").
"""

from __future__ import annotations

import logging
import re
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rig.config import mesh_report
from rig.config.obj_reader import ObjError, read_obj
from rig.config.toml import TomlSection
from rig.errors import InputError
from sim.render import meshing
from sim.render.scene import Surface

log = logging.getLogger(__name__)

MESH_SUFFIXES = (".obj", ".ply", ".gltf", ".glb")
MESH_KEYS = ("file", "materials", "units", "up", "translate", "scale", "rotate_x_deg",
             "rotate_y_deg", "rotate_z_deg", "allow_degenerate")
UNITS = {"m": (1, 1), "cm": (1, 100), "mm": (1, 1000), "in": (254, 10000)}
"""Metres per file unit as an exact ratio: ``v * a / b`` turns 760 mm into the same double
as the text 0.76 (each is the rounding of the exact quotient), so a file drawn in mm is the
file drawn in m, to the last bit."""
UP_TO_Y = {"y": np.eye(3), "z": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])}
"""The rotation taking a file's up axis to the scene's +y: for z up, -90 degrees about x,
(x, y, z) -> (x, z, -y), as glTF exporters turn a z-up model; a proper rotation (det +1),
so handedness and the triangles' winding are kept."""
DEGENERATE_HEIGHT = 1e-9
"""A triangle whose height is below this fraction of its longest edge (collinear corners
up to rounding, or coincident ones) has no normal; it is dropped, and counted."""


@dataclass(frozen=True)
class MeshFile:
    """A mesh file as drawn: vertices (V, 3) in the file's units and axes, faces (F, 3)
    indices, ``group`` (F,) indices into ``names``, the file's material of each face
    (``None``: the file gives that face no material name); ``polygons`` the count of the
    file's polygons where its reader knows it, ``notes`` what the reader found suspicious
    (one line each, for the mesh report)."""

    vertices: np.ndarray
    faces: np.ndarray
    group: np.ndarray
    names: tuple[str | None, ...]
    polygons: int | None = None
    notes: tuple[str, ...] = ()

    def material_names(self) -> list[str]:
        return [n for n in self.names if n is not None]


def mesh_surface(reader, s: TomlSection, name: str, material: int | None,
                 material_of) -> Surface:
    """The surface of a ``shape = "mesh"`` table ``s``: its file read, its materials mapped,
    turned into metres and y up, placed, and its degenerate triangles dropped.

    ``reader`` is the scene's reader (folder, vectors), ``material`` the index of the
    table's ``material`` (None without one), ``material_of(section, key)`` the index of the
    scene material a key names.
    """
    file = s.string("file")
    path = (reader.folder / file).resolve()
    units = s.choice("units", tuple(UNITS), default="m")
    up = s.choice("up", tuple(UP_TO_Y), default="y")
    allow_degenerate = s.boolean("allow_degenerate", default=False)
    drawn = read_mesh_file(path, s, need_names=s.has("materials"))
    face_material = _face_materials(s, path, drawn, material, material_of)
    metres_per, unit = UNITS[units]
    vertices = (drawn.vertices * metres_per / unit) @ UP_TO_Y[up].T
    vertices, faces = welded(vertices, drawn.faces)
    # a face with a repeated corner is no face; a zero-area sliver between distinct corners
    # may still close a solid (a T-junction's filler), so closedness is judged with it
    repeated = _repeats_a_corner(faces)
    if repeated.all():
        raise _all_degenerate(s, path, len(faces))
    if not np.isscalar(face_material):
        face_material = face_material[~repeated]
    scale = s.data.get("scale", 1.0)
    if isinstance(scale, list):
        scale = reader.vector(s, "scale")
    else:
        scale = s.number("scale", 0.0, default=1.0, low_open=True)
    surface = meshing.mesh(name, vertices, faces[~repeated], face_material,
                           translate=reader.vector(s, "translate", default=[0.0, 0.0, 0.0]),
                           scale=scale,
                           rotate_x_deg=reader.number(s, "rotate_x_deg", 0.0),
                           rotate_y_deg=reader.number(s, "rotate_y_deg", 0.0),
                           rotate_z_deg=reader.number(s, "rotate_z_deg", 0.0))
    sliver = degenerate(surface.triangles)
    if sliver.all():
        raise _all_degenerate(s, path, len(faces))
    dropped = int(repeated.sum() + sliver.sum())
    prefix = f"{s.source}: key {s.dotted('file')!r}: mesh {str(path)!r}"
    if dropped > mesh_report.DEGENERATE_LIMIT * len(faces) and not allow_degenerate:
        in_file = int(_repeats_a_corner(drawn.faces).sum())
        cause = mesh_report.degenerate_cause(
            in_file, int(repeated.sum()) - in_file, int(sliver.sum()),
            "rig's OBJ reader" if path.suffix.lower() == ".obj" else "trimesh")
        raise s.error("file", f"mesh {str(path)!r}: {dropped} of its {len(faces)} triangles "
                              f"({dropped / len(faces):.1%}) are degenerate (zero area), more "
                              f"than {mesh_report.DEGENERATE_LIMIT:.0%}: {cause}; set "
                              "allow_degenerate = true to drop them and render the rest")
    if dropped:
        log.warning("%s: dropped %d of its %d triangles as degenerate (zero area)", prefix,
                    dropped, len(faces))
        surface = Surface(surface.name, surface.triangles[~sliver], surface.material[~sliver],
                          surface.one_sided)
    group = drawn.group[~repeated][~sliver]
    _report(prefix, s, drawn, surface, faces[~repeated][~sliver], group, units)
    return surface


def _repeats_a_corner(faces: np.ndarray) -> np.ndarray:
    return (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) \
        | (faces[:, 2] == faces[:, 0])


def _report(prefix: str, s: TomlSection, drawn: MeshFile, surface: Surface,
            faces: np.ndarray, group: np.ndarray, units: str) -> None:
    """The mesh report (:mod:`rig.config.mesh_report`): its summary at INFO (shown by ``rig
    render`` and ``rig illuminance``, see :func:`summaries`), each suspicious finding a
    WARNING (shown by every command)."""
    count = np.bincount(group, minlength=len(drawn.names))
    mapping = s.data.get("materials", {})
    whole = s.data.get("material")
    parts = []
    for i, file_name in enumerate(drawn.names):
        if not count[i]:
            continue
        scene_name = mapping.get(file_name, whole) if mapping else whole
        shown = f"{scene_name!r}" if file_name is None or not mapping else \
            f"{file_name!r} -> {scene_name!r}"
        parts.append((shown, int(count[i])))
    merged: dict[str, int] = {}
    for shown, n in parts:  # material alone: every file name is that one material
        merged[shown] = merged.get(shown, 0) + n
    materials = ", ".join(f"{shown} ({n})" for shown, n in merged.items())
    log.info("%s: %s", prefix, mesh_report.summary(surface.triangles, materials,
                                                   drawn.polygons))
    findings = list(drawn.notes)
    twins = mesh_report.duplicate_faces(faces)
    if twins:
        findings.append(f"{twins} faces repeat another face's three corners (coplanar twins "
                        "that fight over one place: a face exported twice?)")
    same_way = mesh_report.same_way_edges(faces)
    if same_way:
        findings.append(f"{same_way} edges are traversed the same way by two faces "
                        "(inconsistent winding: some faces are turned inside out, so their "
                        "front faces the wrong way)")
    low = surface.triangles.reshape(-1, 3).min(axis=0)
    high = surface.triangles.reshape(-1, 3).max(axis=0)
    size = mesh_report.extent_note(float((high - low).max()), units, UNITS)
    if size:
        findings.append(size)
    for finding in findings:
        log.warning("%s: %s", prefix, finding)


@contextmanager
def summaries():
    """Within it, each mesh's summary line (INFO) is kept, not shown, in the list it yields:
    ``rig render`` and ``rig illuminance`` print them with their other notes once the
    command's input is checked. Elsewhere summaries are not shown; warnings always are."""
    lines: list[str] = []

    def keep(record: logging.LogRecord) -> bool:
        if record.levelno < logging.WARNING:
            lines.append(record.getMessage())
            return False
        return True

    before = log.level
    log.setLevel(logging.INFO)
    log.addFilter(keep)
    try:
        yield lines
    finally:
        log.removeFilter(keep)
        log.setLevel(before)


def _all_degenerate(s: TomlSection, path: Path, count: int) -> InputError:
    return s.error("file", f"mesh {str(path)!r} has no triangles: all {count} are degenerate "
                           "(zero area)")


def _face_materials(s: TomlSection, path: Path, drawn: MeshFile, material: int | None,
                    material_of):
    """The scene material of each face (F,), or one index for the whole mesh."""
    named = drawn.material_names()
    if not s.has("materials"):
        if material is None:
            which = (f", or 'materials' mapping the file's material names "
                     f"({', '.join(map(repr, named))}) to scene materials" if named else "")
            raise InputError(f"{s.source}: missing key {s.dotted('material')!r}; expected the "
                             f"scene material of the whole mesh{which}")
        return material
    table = s.table("materials")
    if not named:
        raise s.error("materials", f"mesh {str(path)!r} names no materials, so there is "
                                   "nothing to map; give 'material' for the whole mesh")
    unknown = [key for key in table.data if key not in named]
    if unknown:
        raise s.error("materials", f"{unknown[0]!r} is not a material of mesh {str(path)!r}; "
                                   f"its materials: {', '.join(map(repr, named))}")
    unmapped = [n for n in named if n not in table.data]
    if unmapped:
        raise s.error("materials", f"mesh {str(path)!r}: its materials "
                                   f"{', '.join(map(repr, unmapped))} are not mapped; map "
                                   "every material of the file to a scene material")
    unnamed = int(np.isin(drawn.group, [i for i, n in enumerate(drawn.names) if n is None])
                  .sum())
    if unnamed and material is None:
        raise s.error("materials", f"mesh {str(path)!r}: {unnamed} triangles have no material "
                                   "in the file; give 'material' for them")
    index = [material if n is None else material_of(table, n) for n in drawn.names]
    return np.asarray(index, dtype=np.int64)[drawn.group]


def read_mesh_file(path: Path, s: TomlSection, need_names: bool = False) -> MeshFile:
    """A mesh file: an OBJ through :func:`rig.config.obj_reader.read_obj`, a PLY or glTF
    through trimesh, every geometry of it placed by its node's transform.

    Faces come in the file's order of meshes (an OBJ's: of its ``usemtl`` names, the faces
    before any ``usemtl`` first), each in its own order. With ``need_names`` each ``usemtl``
    name must be defined in its MTL.
    Every failure is one :class:`InputError` naming the scene's key and the file.
    """
    def error(problem: str) -> InputError:
        return s.error("file", f"mesh {str(path)!r}{problem}")

    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise error(": expected an .obj, .ply, .gltf or .glb file")
    if not path.is_file():
        raise error(": no such file")
    if suffix == ".obj":
        return _read_obj(path, _text(path, error), need_names, error)
    import trimesh

    try:
        scene = trimesh.load(path, force="scene", process=False)
    except FileNotFoundError as missing:
        raise error(f" does not load: it refers to a file that is missing ({missing})") \
            from None
    except Exception as failure:  # trimesh raises many kinds for a broken file
        raise error(f" does not load: {_one_line(failure)}") from None
    parts = []
    # the file's order of meshes (trimesh walks a glTF's nodes backwards), then its nodes'
    meshes = {geometry_name: i for i, geometry_name in enumerate(scene.geometry)}
    for node in sorted(scene.graph.nodes_geometry, key=lambda n: meshes[scene.graph[n][1]]):
        transform, geometry_name = scene.graph[node]
        geometry = scene.geometry[geometry_name]
        faces = np.asarray(getattr(geometry, "faces", np.zeros((0, 3))))
        if faces.ndim != 2 or faces.shape[1] != 3 or faces.shape[0] == 0:
            continue  # points and lines light nothing
        material = getattr(getattr(geometry, "visual", None), "material", None)
        vertices = np.asarray(geometry.vertices, dtype=np.float64)
        _check_finite(vertices, error)
        parts.append((getattr(material, "name", None) or None, np.asarray(transform),
                      vertices, faces))
    if not parts:
        raise error(" has no triangles")
    names = tuple(dict.fromkeys(p[0] for p in parts))
    vertices, faces, group, offset = [], [], [], 0
    for material, transform, v, f in parts:
        linear = transform[:3, :3]
        vertices.append(v @ linear.T + transform[:3, 3])
        # glTF: a mirroring node transform makes its triangles' front clockwise
        faces.append((f[:, ::-1] if np.linalg.det(linear) < 0 else f) + offset)
        group.append(np.full(len(f), names.index(material)))
        offset += len(v)
    return MeshFile(np.concatenate(vertices), np.concatenate(faces), np.concatenate(group),
                    names)


def _check_finite(vertices: np.ndarray, error) -> None:
    finite = np.isfinite(vertices).all(axis=1)
    if not finite.all():
        raise error(f" has {int((~finite).sum())} vertices that are not finite numbers "
                    f"(the first: {vertices[~finite][0].tolist()}); every coordinate must "
                    "be finite")


def _read_obj(path: Path, text: str, need_names: bool, error) -> MeshFile:
    """An OBJ's :class:`MeshFile`: its faces grouped by material (the faces before any
    ``usemtl`` first, then each name in order of first use), each group in file order."""
    try:
        obj = read_obj(text)
    except ObjError as failure:
        raise error(f" line {failure.line}: {failure.problem}") from None
    _check_finite(obj.vertices, error)
    if not len(obj.faces):
        raise error(" has no triangles")
    rank = [-1 if n is None else i for i, n in enumerate(obj.materials)]
    names = tuple(sorted(obj.materials, key=lambda n: rank[obj.materials.index(n)]))
    if need_names:
        _check_obj_materials(path, obj.mtllibs, [n for n in names if n is not None], error)
    position = np.array([names.index(n) for n in obj.materials], dtype=np.int64)
    group = position[obj.group]
    order = np.argsort(group, kind="stable")
    return MeshFile(obj.vertices, obj.faces[order], group[order], names, obj.polygons,
                    _obj_notes(obj))


def _obj_notes(obj) -> tuple[str, ...]:
    """The reader's findings about an OBJ, one line each, for the mesh report."""
    notes = []
    if obj.not_planar:
        notes.append(f"{len(obj.not_planar)} polygons are not planar (a corner up to "
                     f"{obj.largest_departure:.2g} of the polygon's size off its best-fit "
                     f"plane; the first at line {obj.not_planar[0]}): each is triangulated in "
                     "that plane")
    if obj.self_intersecting:
        notes.append(f"{len(obj.self_intersecting)} polygons cross themselves (the first at "
                     f"line {obj.self_intersecting[0]}): their triangles overlap or fold")
    if obj.skipped:
        notes.append("statements not read (free-form geometry or unknown): " + ", ".join(
            f"{keyword!r} {count}x from line {first}" for keyword, count, first in obj.skipped))
    return tuple(notes)


def _text(path: Path, error) -> str:
    try:
        data = path.read_bytes()
    except OSError as failure:
        raise error(f" cannot be read ({failure.strerror or failure})") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as failure:
        raise error(f" is not UTF-8 text (byte {data[failure.start]:#04x} at offset "
                    f"{failure.start}); an OBJ is text: save it as UTF-8") from None


def _obj_lines(text: str, keyword: str) -> list[str]:
    """The arguments of every ``keyword`` line of an MTL text (a name may hold spaces)."""
    return re.findall(rf"^[ \t]*{keyword}[ \t]+(.+?)[ \t]*\r?$", text, re.MULTILINE)


def _check_obj_materials(path: Path, mtllibs, used: list[str], error) -> None:
    """Every ``usemtl`` name of an OBJ is defined by a ``newmtl`` of its MTL files, or why
    not. An ``mtllib`` argument names one file (a name may hold spaces) or, failing that,
    several separated by spaces, as the format has it."""
    if not used:
        return
    names = ", ".join(map(repr, used))
    libraries = []
    for argument in mtllibs:
        libraries += [argument] if (path.parent / argument).is_file() else argument.split()
    if not libraries:
        raise error(f" uses materials {names} (usemtl) but names no MTL file (mtllib)")
    defined: set[str] = set()
    for library in libraries:
        if not (path.parent / library).is_file():
            raise error(f": its MTL file {library!r} is missing, so its materials {names} "
                        "are not defined")
        text = (path.parent / library).read_bytes().decode("utf-8", errors="replace")
        defined.update(_obj_lines(text, "newmtl"))
    lost = [n for n in used if n not in defined]
    if lost:
        raise error(f": materials {', '.join(map(repr, lost))} are used (usemtl) but not "
                    f"defined (newmtl) in {', '.join(map(repr, libraries))}")


def _one_line(failure: Exception) -> str:
    return " ".join(str(failure).split()) or type(failure).__name__


def welded(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One vertex per position: (V', 3) and the faces re-indexed, the triangles unchanged.

    A file splits a vertex where its normals, texture coordinates or materials change; welded,
    a solid that is closed is seen as closed (one-sided) whatever its file does there.
    """
    unique, inverse = np.unique(vertices + 0.0, axis=0, return_inverse=True)  # -0.0 is 0.0
    return unique, inverse.reshape(-1)[faces]


def degenerate(triangles: np.ndarray) -> np.ndarray:
    """(F,) bool: the triangles (F, 3, 3) whose height is below :data:`DEGENERATE_HEIGHT` of
    their longest edge (zero area: collinear or coincident corners)."""
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    double_area = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    longest = np.max([np.einsum("ij,ij->i", e, e) for e in (b - a, c - a, c - b)], axis=0)
    return double_area <= DEGENERATE_HEIGHT * longest
