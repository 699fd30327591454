"""OBJ files as exporters and archives write them (docs/scenes.md, "Meshes"), each loaded
by the real scene loader and compared, to the last bit, with the same geometry written
plainly (absolute indices, one space, LF, triangles): Blender, 3ds Max, SketchUp through
glTF, writers of relative indices, CRLF with continued lines, and a Cornell box in the
style of a classic archive (eight usemtl groups, quads as ``f -4 -3 -2 -1``, some ``v``
lines separated by tabs) rendered by ``rig render``. The mesh report, and the refusal of a
mesh that loses more than 1 % of its triangles, through the commands."""

from __future__ import annotations

import logging
import re

import numpy as np
import pytest

from rig.config.obj_reader import read_obj
from rig.config.scenes import load_scene
from rig.errors import InputError
from tests.render.make_mesh_fixtures import LEG_PLACES_MM, TOP_MM, cuboid_mm, legs_mm, metres

QUADS = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (3, 7, 6, 2), (0, 4, 7, 3), (1, 2, 6, 5)]
"""The six outward faces of a cuboid numbered as make_mesh_fixtures numbers it (the fan of
each is two of its CUBOID_FACES)."""
MATERIALS = ("Oak Veneer", "Brushed Steel")
HEAD = """[scene]
name = "exporters"
[materials.oak]
reflectance = 0.4
[materials.steel]
reflectance = 0.6
[materials.red]
reflectance = 0.3
[materials.green]
reflectance = 0.2
[[luminaires]]
kind = "point"
position = [0, 0.9, 0]
spectrum = "D65"
intensity_cd = 100
[[sensors]]
name = "floor"
position = [0.1, -0.99, 0.1]
normal = [0, 1, 0]
[camera]
position = [0, 0, 3.9]
look_at = [0, 0, 0]
up = [0, 1, 0]
fov_deg = 39.3
width = 8
height = 8
"""
DESK_MAP = 'materials = { "Oak Veneer" = "oak", "Brushed Steel" = "steel" }'


def desk_parts():
    """[(object name, material, [(corners (8, 3) as decimal text, quads)])]: the desk of
    desk-parts.obj, its mirrored legs' quads turned to stay outward."""
    top = [(cuboid_mm(*TOP_MM), QUADS)]
    legs = [(corners, QUADS if x > 0 else [q[::-1] for q in QUADS])
            for (corners, _), (x, _) in zip(legs_mm(), LEG_PLACES_MM, strict=True)]
    text = [("desk_top", MATERIALS[0], top), ("desk_legs", MATERIALS[1], legs)]
    return [(o, m, [([[metres(c) for c in row] for row in corners], quads)
                    for corners, quads in pieces]) for o, m, pieces in text]


def fan(quad):
    return [(quad[0], quad[i], quad[i + 1]) for i in range(1, len(quad) - 1)]


def plain(parts, materials=True) -> str:
    """Absolute indices, single spaces, LF, each convex polygon written as its fan."""
    lines, base = ["mtllib desk.mtl"] if materials else [], 1
    for _, material, pieces in parts:
        if materials:
            lines.append(f"usemtl {material}")
        for corners, quads in pieces:
            lines += ["v " + " ".join(c) for c in corners]
            lines += [f"f {a + base} {b + base} {c + base}" for q in quads for a, b, c in fan(q)]
            base += len(corners)
    return "\n".join(lines) + "\n"


def blender(parts) -> str:
    """Blender's writer: an ``o`` per object, 6 decimals, ``vn`` per face, ``s off``,
    quads as ``f v//vn``."""
    lines, base, normal = ["# Blender 3.6.5", "# www.blender.org", "mtllib desk.mtl"], 1, 1
    for name, material, pieces in parts:
        for k, (corners, quads) in enumerate(pieces):
            lines.append(f"o {name}.{k:03d}")
            lines += [f"v {float(x):.6f} {float(y):.6f} {float(z):.6f}" for x, y, z in corners]
            lines += ["vn 0.0000 0.0000 -1.0000", "vn 0.0000 0.0000 1.0000",
                      "vn 0.0000 -1.0000 0.0000", "vn 0.0000 1.0000 0.0000",
                      "vn -1.0000 0.0000 0.0000", "vn 1.0000 0.0000 0.0000"]
            lines += ["s 0", f"usemtl {material}"]
            lines += ["f " + " ".join(f"{i + base}//{n + normal}" for i in q)
                      for n, q in enumerate(quads)]
            base, normal = base + len(corners), normal + 6
    return "\n".join(lines) + "\n"


def max3ds(parts) -> str:
    """3ds Max's writer: ``#`` comment headers, fields separated by tabs, ``vt`` per corner,
    ``g`` groups and no materials, quads as ``f v/vt``."""
    lines, base = ["# 3ds Max Wavefront OBJ Exporter v0.97b - (c)2007 guruware",
                   "# File Created: 21.12.2026 17:00:00", ""], 1
    for name, _, pieces in parts:
        for k, (corners, quads) in enumerate(pieces):
            lines += ["#", f"# object {name}{k:03d}", "#", ""]
            lines += ["v  " + "\t".join(c) for c in corners]
            lines += [f"# {len(corners)} vertices", ""]
            lines += ["vt\t0.0000\t0.0000\t0.0000" for _ in corners]
            lines += [f"# {len(corners)} texture coords", "", f"g {name}{k:03d}", "s 2"]
            lines += ["f " + " ".join(f"{i + base}/{i + base}" for i in q) + " " for q in quads]
            lines += [f"# {len(quads)} polygons", ""]
            base += len(corners)
    return "\n".join(lines) + "\n"


def sketchup(parts) -> str:
    """SketchUp through glTF: a ``g`` and a ``usemtl`` per group (a material repeated),
    ``vt`` and ``vn`` per corner, triangles as ``f v/vt/vn``."""
    lines, base = ["# converted from glTF 2.0 (SketchUp export)", "mtllib desk.mtl"], 1
    for name, material, pieces in parts:
        for k, (corners, quads) in enumerate(pieces):
            lines += [f"g Mesh{k} {name} Model", f"usemtl {material}"]
            lines += ["v " + " ".join(c) for c in corners]
            lines += [f"vt {u} {v}" for u, v in [(0, 0), (1, 0), (1, 1), (0, 1)] * 2]
            lines += ["vn 0 1 0"] * len(corners)
            lines += ["f " + " ".join(f"{i + base}/{i + base}/{i + base}" for i in tri)
                      for q in quads for tri in fan(q)]
            base += len(corners)
    return "\n".join(lines) + "\n"


def relative(parts) -> str:
    """A writer of relative indices: each polygon its own ``v v v v`` then ``f -4 -3 -2 -1``."""
    lines = ["mtllib desk.mtl"]
    for name, material, pieces in parts:
        lines += [f"o {name}", f"usemtl {material}"]
        for corners, quads in pieces:
            for q in quads:
                lines += ["v " + " ".join(corners[i]) for i in q] + ["f -4 -3 -2 -1"]
    return "\n".join(lines) + "\n"


def crlf_continued(parts) -> str:
    """CRLF line ends and each quad's ``f`` continued over two lines with a backslash."""
    text, base = ["mtllib desk.mtl"], 1
    for _, material, pieces in parts:
        text.append(f"usemtl {material}")
        for corners, quads in pieces:
            text += ["v " + " ".join(c) for c in corners]
            text += [f"f {q[0] + base} {q[1] + base} \\\r\n  {q[2] + base} {q[3] + base}"
                     for q in quads]
            base += len(corners)
    return "\r\n".join(text) + "\r\n"


def write_scene(folder, files: dict[str, str], surfaces: str):
    for name, text in files.items():
        (folder / name).write_bytes(text.encode())
    (folder / "desk.mtl").write_text("".join(f"newmtl {m}\nKd 0.5 0.5 0.5\n"
                                             for m in MATERIALS))
    (folder / "scene.toml").write_text(HEAD + surfaces)
    return folder / "scene.toml"


def mesh_table(file: str, keys: str) -> str:
    return f'[[surfaces]]\nname = "{file}"\nshape = "mesh"\nfile = "{file}"\n{keys}\n'


@pytest.mark.parametrize("writer, mapped", [(blender, True), (max3ds, False), (sketchup, True),
                                            (relative, True), (crlf_continued, True)])
def test_each_exporters_file_is_the_plain_one_to_the_bit(tmp_path, writer, mapped):
    parts = desk_parts()
    keys = DESK_MAP if mapped else 'material = "oak"'
    path = write_scene(tmp_path, {"styled.obj": writer(parts), "plain.obj": plain(parts, mapped)},
                       mesh_table("styled.obj", keys) + mesh_table("plain.obj", keys))
    styled, reference = load_scene(path).surfaces
    assert reference.triangles.shape == (60, 3, 3) and reference.one_sided
    np.testing.assert_array_equal(styled.triangles, reference.triangles)
    np.testing.assert_array_equal(styled.material, reference.material)
    assert styled.one_sided
    if mapped:  # the top's 12 triangles oak, the legs' 48 steel
        assert styled.material.tolist() == [0] * 12 + [1] * 48


def test_the_relative_index_file_is_its_vertices_in_order():
    text = relative(desk_parts())
    mesh = read_obj(text)
    assert mesh.vertices.shape == (30 * 4, 3)  # 5 cuboids x 6 quads, 4 vertices each
    # every quad's fan names its own four vertices, as the format defines -1..-4
    np.testing.assert_array_equal(mesh.faces[::2], np.arange(0, 120, 4)[:, None] + [0, 1, 2])


# -- a classic archive's Cornell box -----------------------------------------------------------

def box(centre, size, turn_deg):
    """(8, 3) corners of a box turned about y, numbered as make_mesh_fixtures numbers them."""
    low, high = -np.asarray(size) / 2, np.asarray(size) / 2
    corners = cuboid_mm(low, high).astype(float)
    a = np.radians(turn_deg)
    turn = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    return corners @ turn.T + centre


CORNELL_GROUPS = {
    "floor": [[(-1, -1, 1), (1, -1, 1), (1, -1, -1), (-1, -1, -1)]],
    "ceiling": [[(-1, 1, -1), (1, 1, -1), (1, 1, 1), (-1, 1, 1)]],
    "backWall": [[(-1, -1, -1), (1, -1, -1), (1, 1, -1), (-1, 1, -1)]],
    "leftWall": [[(-1, -1, 1), (-1, -1, -1), (-1, 1, -1), (-1, 1, 1)]],
    "rightWall": [[(1, -1, -1), (1, -1, 1), (1, 1, 1), (1, 1, -1)]],
    "light": [[(-0.25, 0.98, -0.25), (0.25, 0.98, -0.25), (0.25, 0.98, 0.25),
               (-0.25, 0.98, 0.25)]],
    "shortBox": [box([0.33, -0.7, 0.38], [0.6, 0.6, 0.6], -17)[list(q)] for q in QUADS],
    "tallBox": [box([-0.35, -0.4, -0.3], [0.6, 1.2, 0.6], 17)[list(q)] for q in QUADS],
}
"""The room faces inward, the boxes outward: 18 quads, 72 corners, 36 triangles."""
CORNELL_MAP = ('materials = { floor = "oak", ceiling = "oak", backWall = "oak", leftWall = '
               '"red", rightWall = "green", light = "oak", shortBox = "steel", tallBox = '
               '"steel" }')


def cornell_classic() -> str:
    """As classic archives write it: a comment header, ``g`` and ``usemtl`` per group, each
    quad its four ``v`` (every other quad's fields separated by tabs) then ``f -4 -3 -2 -1``."""
    lines = ["# The Cornell box, in the style of a classic model archive", "",
             "mtllib cornell.mtl", ""]
    for k, (group, quads) in enumerate(CORNELL_GROUPS.items()):
        lines += [f"# {group}", f"g {group}", f"usemtl {group}"]
        for j, quad in enumerate(quads):
            sep = "\t" if (k + j) % 2 else " "
            lines += ["v" + sep + sep.join(f"{c:.4f}" for c in corner) for corner in quad]
            lines += ["f -4 -3 -2 -1", ""]
    return "\n".join(lines)


def cornell_plain() -> str:
    lines, base = ["mtllib cornell.mtl"], 1
    for group, quads in CORNELL_GROUPS.items():
        lines.append(f"usemtl {group}")
        for quad in quads:
            lines += ["v " + " ".join(f"{c:.4f}" for c in corner) for corner in quad]
            lines += [f"f {a + base} {b + base} {c + base}" for a, b, c in fan(range(4))]
            base += 4
    return "\n".join(lines) + "\n"


def cornell_scene(folder, extra="") -> str:
    files = {"cornell.obj": cornell_classic(), "plain.obj": cornell_plain()}
    path = write_scene(folder, files, mesh_table("cornell.obj", CORNELL_MAP + extra))
    (folder / "cornell.mtl").write_text("".join(f"newmtl {g}\nKd 0.7 0.7 0.7\n"
                                                for g in CORNELL_GROUPS))
    return path


def test_the_classic_cornell_box_loads_all_its_vertices_and_triangles(tmp_path):
    text = cornell_classic()
    assert text.count("\nv\t") >= 24 and text.count("f -4 -3 -2 -1") == 18
    mesh = read_obj(text)
    assert mesh.vertices.shape == (72, 3) and mesh.faces.shape == (36, 3)
    assert mesh.materials == tuple(CORNELL_GROUPS)
    path = cornell_scene(tmp_path)
    (room,) = load_scene(path).surfaces
    (folder_plain := tmp_path / "p").mkdir()
    reference = load_scene(write_scene(folder_plain, {"plain.obj": cornell_plain()},
                                       mesh_table("plain.obj", 'material = "oak"'))).surfaces[0]
    np.testing.assert_array_equal(room.triangles, reference.triangles)
    # each group's quads: the walls, the light, then the boxes' 12 triangles each
    names = ["oak", "steel", "red", "green"]
    assert [names[m] for m in room.material] == (["oak"] * 6 + ["red"] * 2 + ["green"] * 2
                                                 + ["oak"] * 2 + ["steel"] * 24)
    areas = np.linalg.norm(np.cross(room.triangles[:, 1] - room.triangles[:, 0],
                                    room.triangles[:, 2] - room.triangles[:, 0]), axis=1) / 2
    assert areas[:10].sum() == pytest.approx(5 * 4.0, rel=1e-12)  # five 2 m walls
    # the short box, a 0.6 m cube turned: its corners rounded to 0.1 mm move its area < 2e-4
    assert areas[12:24].sum() == pytest.approx(6 * 0.36, rel=3e-4)


def test_the_classic_cornell_box_renders_without_a_degenerate_error(rig, tmp_path, caplog):
    path = cornell_scene(tmp_path)
    with caplog.at_level(logging.WARNING, logger="rig.config.meshes"):
        status, _, err = rig("render", path, "--quality", "draft", "--no-cache", "--out",
                             tmp_path / "c.png")
    assert status == 0, err
    assert "degenerate" not in err and caplog.records == []  # nothing suspicious either
    assert (f"rig render: {path}: key 'surfaces[0].file': mesh '{tmp_path / 'cornell.obj'}': "
            "36 triangles from 18 polygons, materials 'floor' -> 'oak' (2), 'ceiling' -> 'oak' "
            "(2), 'backWall' -> 'oak' (2), 'leftWall' -> 'red' (2), 'rightWall' -> 'green' (2), "
            "'light' -> 'oak' (2), 'shortBox' -> 'steel' (12), 'tallBox' -> 'steel' (12), "
            "bounding box 2 x 2 x 2 m (x -1..1, y -1..1, z -1..1 m)\n") in err
    assert (tmp_path / "c.png").stat().st_size > 0


# -- more than 1 % degenerate: refused, unless allowed --------------------------------------

def rounded_desk() -> str:
    """The desk written in metres with one decimal: its 5 cm legs collapse to lines (each
    leg's corners meet at one x and one z), so 48 of its 60 triangles have no area."""
    lines, base = [], 1
    for _, _, pieces in desk_parts():
        for corners, quads in pieces:
            lines += ["v " + " ".join(f"{float(c):.1f}" for c in corner) for corner in corners]
            lines += [f"f {a + base} {b + base} {c + base}" for q in quads for a, b, c in fan(q)]
            base += len(corners)
    return "\n".join(lines) + "\n"


def test_a_mesh_losing_more_than_1_percent_is_refused_with_status_2(rig, tmp_path):
    path = write_scene(tmp_path, {"rounded.obj": rounded_desk()},
                       mesh_table("rounded.obj", 'material = "oak"'))
    status, out, err = rig("render", path, "--quality", "draft", "--no-cache", "--out",
                           tmp_path / "x.png")
    assert status == 2 and out == "" and err.count("\n") == 1
    assert err == (f"rig render: error: {path}: key 'surfaces[0].file': mesh "
                   f"'{tmp_path / 'rounded.obj'}': 48 of its 60 triangles (80.0%) are degenerate "
                   "(zero area), more than 1%: most have corners at distinct vertices that lie at "
                   "the same position: the coordinates were written with too few digits for the "
                   "model's size (a model drawn in mm exported in m with 3 decimals?); export "
                   "with more precision or in the drawing's own units; set allow_degenerate = "
                   "true to drop them and render the rest\n")
    assert not (tmp_path / "x.png").exists()


def test_allow_degenerate_drops_them_and_renders(rig, tmp_path, caplog):
    path = write_scene(tmp_path, {"rounded.obj": rounded_desk()},
                       mesh_table("rounded.obj", 'material = "oak"\nallow_degenerate = true'))
    with caplog.at_level(logging.WARNING, logger="rig.config.meshes"):
        status, _, err = rig("render", path, "--quality", "draft", "--no-cache", "--out",
                             tmp_path / "x.png")
    assert status == 0, err
    # the warning as the CLI prints it: tests/render/test_meshes.py runs it in a process
    assert [r.getMessage() for r in caplog.records] == [
        f"{path}: key 'surfaces[0].file': mesh '{tmp_path / 'rounded.obj'}': dropped 48 of its "
        "60 triangles as degenerate (zero area)"]
    assert "12 triangles from 60 polygons" in err and (tmp_path / "x.png").exists()


def test_allow_degenerate_is_true_or_false(tmp_path):
    path = write_scene(tmp_path, {"plain.obj": plain(desk_parts(), False)},
                       mesh_table("plain.obj", 'material = "oak"\nallow_degenerate = "yes"'))
    with pytest.raises(InputError, match=re.escape(
            "key 'surfaces[0].allow_degenerate': 'yes' is not allowed; expected true or false")):
        load_scene(path)


# -- what the report finds suspicious ---------------------------------------------------------

def warnings_of(tmp_path, text: str, keys='material = "oak"', caplog=None) -> list[str]:
    path = write_scene(tmp_path, {"m.obj": text}, mesh_table("m.obj", keys))
    with caplog.at_level(logging.WARNING, logger="rig.config.meshes"):
        load_scene(path)
    prefix = f"{path}: key 'surfaces[0].file': mesh '{tmp_path / 'm.obj'}': "
    messages = [r.getMessage() for r in caplog.records]
    assert all(m.startswith(prefix) for m in messages)
    return [m[len(prefix):] for m in messages]


def test_a_sound_mesh_has_no_warning(tmp_path, caplog):
    assert warnings_of(tmp_path, plain(desk_parts(), False), caplog=caplog) == []


def test_duplicate_faces_and_inconsistent_winding_are_reported(tmp_path, caplog):
    text = plain(desk_parts(), False)
    first = text.index("\nf ") + 1
    line = text[first:text.index("\n", first)]  # the top's first face, f 1 4 3
    a, b, c = line.split()[1:]
    twice = text + line + "\n"
    assert warnings_of(tmp_path, twice, caplog=caplog) == [
        "1 faces repeat another face's three corners (coplanar twins that fight over one "
        "place: a face exported twice?)"]
    caplog.clear()
    flipped = text.replace(line + "\n", f"f {a} {c} {b}\n", 1)
    assert warnings_of(tmp_path, flipped, caplog=caplog) == [
        "3 edges are traversed the same way by two faces (inconsistent winding: some faces "
        "are turned inside out, so their front faces the wrong way)"]


def test_a_room_drawn_in_mm_read_as_metres_is_reported_with_the_likely_unit(tmp_path, caplog):
    text = "".join(f"v {x} {y} {z}\n" for x, y, z in cuboid_mm((0, 0, 0), (4000, 2800, 6000)))
    text += "".join(f"f {q[0] + 1} {q[1] + 1} {q[2] + 1} {q[3] + 1}\n" for q in QUADS)
    assert warnings_of(tmp_path, text, caplog=caplog) == [
        "its bounding box is 6000 m across with units = 'm', far larger than a room's "
        "furnishings (0.01 m to 1000 m): with units = 'mm' it would be 6 m; check the file's "
        "units"]
    caplog.clear()
    assert warnings_of(tmp_path, text, 'material = "oak"\nunits = "mm"', caplog=caplog) == []
    caplog.clear()
    tiny = text.replace("4000", "4").replace("2800", "2.8").replace("6000", "6")
    assert warnings_of(tmp_path, tiny, 'material = "oak"\nunits = "mm"', caplog=caplog) == [
        "its bounding box is 0.006 m across with units = 'mm', far smaller than a room's "
        "furnishings (0.01 m to 1000 m): with units = 'm' it would be 6 m; check the file's "
        "units"]


def test_polygons_that_leave_their_plane_or_cross_and_skipped_statements_are_reported(
        tmp_path, caplog):
    text = ("v 0 0 0\nv 1 0 0\nv 1 1 0.2\nv 0 1 0\nf 1 2 3 4\n"
            "v 2 0 0\nv 3 1 0\nv 3 0 0\nv 2 1 0\nf 5 6 7 8\ncurv 0 1 1 2\n")
    found = warnings_of(tmp_path, text, caplog=caplog)
    assert found == [
        "1 polygons are not planar (a corner up to 0.035 of the polygon's size off its "
        "best-fit plane; the first at line 5): each is triangulated in that plane",
        "1 polygons cross themselves (the first at line 10): their triangles overlap or fold",
        "statements not read (free-form geometry or unknown): 'curv' 1x from line 11"]


@pytest.mark.parametrize("text, expected", [
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n",
     "line 4: 'f': vertex index 4 is out of range: the file has 3 vertices"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 O\nf 1 2 3\n", "line 3: 'v': expected a number, got 'O'"),
])
def test_a_misread_line_is_one_error_naming_the_file_and_line(rig, tmp_path, text, expected):
    path = write_scene(tmp_path, {"m.obj": text}, mesh_table("m.obj", 'material = "oak"'))
    status, _, err = rig("illuminance", path, "--quality", "draft", "--no-cache")
    assert status == 2
    assert err == (f"rig illuminance: error: {path}: key 'surfaces[0].file': mesh "
                   f"'{tmp_path / 'm.obj'}' {expected}\n")
