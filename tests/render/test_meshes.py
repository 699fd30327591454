"""Mesh files in scenes (docs/scenes.md, "Meshes"): OBJ with its MTL and glTF 2.0 mapped by
material name, units and up axes, and every broken file as one line naming it, through the
real loader (``load_scene``) and through ``rig render`` / ``rig illuminance`` (exit 2)."""

from __future__ import annotations

import logging
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rig.config.meshes import DEGENERATE_HEIGHT, UNITS, UP_TO_Y, degenerate
from rig.config.scenes import load_scene
from rig.errors import InputError
from tests.render.make_mesh_fixtures import MESHES, text_fixtures

HEAD = """
[scene]
name = "meshes"
[materials.oak]
reflectance = 0.4
[materials.steel]
reflectance = 0.6
[[luminaires]]
kind = "point"
position = [0, 2, 0]
spectrum = "D65"
intensity_cd = 100
[[sensors]]
name = "floor"
position = [1.5, 0.001, 0]
normal = [0, 1, 0]
[[surfaces]]
name = "floor"
shape = "quad"
corners = [[-2, 0, -2], [2, 0, -2], [2, 0, 2], [-2, 0, 2]]
material = "oak"
"""
PARTS = '{ "Oak Veneer" = "oak", "Brushed Steel" = "steel" }'


def scene_with(folder: Path, mesh: str) -> Path:
    """A scene in ``folder`` (beside a copy of the fixture meshes) whose second surface is
    the ``[[surfaces]]`` table of keys ``mesh``."""
    if not (folder / "meshes").exists():
        shutil.copytree(MESHES, folder / "meshes")
    path = folder / "scene.toml"
    path.write_text(HEAD + '[[surfaces]]\nname = "desk"\nshape = "mesh"\n' + mesh + "\n")
    return path


def desk(folder: Path, mesh: str):
    return load_scene(scene_with(folder, mesh)).surfaces[1]


def canonical(surface, places=5):
    """The surface's triangles as a sorted list, each rotated to start at its smallest
    corner (winding kept), with each one's material: comparable whatever the order."""
    tris = np.round(surface.triangles, places)
    rows = []
    for tri, material in zip(tris, surface.material, strict=True):
        first = min(range(3), key=lambda i: tuple(tri[i]))
        rows.append((tuple(np.roll(tri, -first, axis=0).ravel()), int(material)))
    return sorted(rows)


def signed_volume(triangles) -> float:
    """Of a closed mesh, > 0 when its triangles face outward."""
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6)


# -- the fixtures ------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(text_fixtures()))
def test_each_text_fixture_is_what_the_script_writes(name):
    assert (MESHES / name).read_text() == text_fixtures()[name], (
        f"{name} differs from tests/render/make_mesh_fixtures.py: run it to remake the file")


def test_the_multi_material_obj_is_its_parts(tmp_path):
    whole = desk(tmp_path, f'file = "meshes/desk-parts.obj"\nmaterials = {PARTS}')
    oak, steel = 0, 1
    assert whole.triangles.shape == (60, 3, 3) and whole.one_sided  # five closed cuboids
    np.testing.assert_array_equal(whole.material, [oak] * 12 + [steel] * 48)
    top = desk(tmp_path, 'file = "meshes/desk-top.obj"\nmaterial = "oak"')
    legs = desk(tmp_path, 'file = "meshes/desk-legs.obj"\nmaterial = "steel"')
    # the file's order of materials, each group in its file order: the parts, concatenated
    np.testing.assert_array_equal(whole.triangles,
                                  np.concatenate([top.triangles, legs.triangles]))
    assert signed_volume(whole.triangles) > 0
    assert signed_volume(whole.triangles[12:]) == pytest.approx(4 * 0.05 * 0.72 * 0.05)


def test_the_glb_is_the_obj_its_node_transforms_applied(tmp_path):
    glb = desk(tmp_path, f'file = "meshes/desk-parts.glb"\nmaterials = {PARTS}')
    obj = desk(tmp_path, f'file = "meshes/desk-parts.obj"\nmaterials = {PARTS}')
    assert glb.one_sided and glb.triangles.shape == obj.triangles.shape
    # glTF stores float32: the same triangles to 1e-7 m, the same material on each
    a, b = canonical(glb), canonical(obj)
    assert [m for _, m in a] == [m for _, m in b]
    np.testing.assert_allclose([t for t, _ in a], [t for t, _ in b], atol=1e-6)
    # two legs are mirrored instances: turned outward like the others
    steel = glb.triangles[glb.material == 1]
    assert signed_volume(steel) == pytest.approx(4 * 0.05 * 0.72 * 0.05, rel=1e-5)


# -- materials -----------------------------------------------------------------------------

def test_material_alone_paints_the_whole_file(tmp_path):
    surface = desk(tmp_path, 'file = "meshes/desk-parts.glb"\nmaterial = "steel"')
    assert (surface.material == 1).all() and surface.triangles.shape == (60, 3, 3)


def read_error(tmp_path, mesh: str) -> str:
    path = scene_with(tmp_path, mesh)
    with pytest.raises(InputError) as caught:
        load_scene(path)
    message = str(caught.value)
    assert message.startswith(str(path)) and "\n" not in message
    return message


@pytest.mark.parametrize("file", ["desk-parts.obj", "desk-parts.glb"])
def test_every_material_of_the_file_is_mapped(tmp_path, file):
    message = read_error(tmp_path, f'file = "meshes/{file}"\n'
                                   'materials = { "Oak Veneer" = "oak" }')
    assert f"key 'surfaces[1].materials': mesh '{tmp_path / 'meshes' / file}': its " \
           "materials 'Brushed Steel' are not mapped" in message


@pytest.mark.parametrize("mesh, expected", [
    (f'file = "meshes/desk-parts.obj"\nmaterials = {PARTS[:-1]}, Oak = "oak" }}',
     r"key 'surfaces\[1\].materials': 'Oak' is not a material of mesh '.*desk-parts.obj'; "
     r"its materials: 'Oak Veneer', 'Brushed Steel'"),
    (f'file = "meshes/desk-parts.obj"\nmaterials = {PARTS.replace("steel", "iron")}',
     r"key 'surfaces\[1\].materials.Brushed Steel': 'iron' is not a material; allowed "
     r"values: 'oak', 'steel'"),
    ('file = "meshes/desk-parts.glb"',
     r"missing key 'surfaces\[1\].material'; expected the scene material of the whole mesh, "
     r"or 'materials' mapping the file's material names \('Oak Veneer', 'Brushed Steel'\)"),
    ('file = "meshes/desk.obj"', r"missing key 'surfaces\[1\].material'; expected the scene "
                                 r"material of the whole mesh$"),
    ('file = "meshes/desk.obj"\nmaterials = { wood = "oak" }',
     r"key 'surfaces\[1\].materials': mesh '.*desk.obj' names no materials, so there is "
     r"nothing to map; give 'material'"),
    ('file = "meshes/desk-parts.obj"\nmaterials = "oak"',
     r"key 'surfaces\[1\].materials': 'oak' is not allowed; expected a table"),
    ('file = "meshes/desk.obj"\nmaterial = "oak"\nunits = "ft"',
     r"key 'surfaces\[1\].units': 'ft' is not allowed; allowed values: 'm', 'cm', 'mm', 'in'"),
    ('file = "meshes/desk.obj"\nmaterial = "oak"\nup = "x"',
     r"key 'surfaces\[1\].up': 'x' is not allowed; allowed values: 'y', 'z'"),
])
def test_mapping_and_key_mistakes(tmp_path, mesh, expected):
    assert re.search(expected, read_error(tmp_path, mesh))


def test_an_obj_without_its_mtl_cannot_be_mapped(tmp_path):
    mesh = f'file = "meshes/desk-parts.obj"\nmaterials = {PARTS}'
    scene_with(tmp_path, mesh)
    (tmp_path / "meshes" / "desk-parts.mtl").unlink()
    assert ("mesh '" + str(tmp_path / "meshes" / "desk-parts.obj") + "': its MTL file "
            "'desk-parts.mtl' is missing, so its materials 'Oak Veneer', 'Brushed Steel' are "
            "not defined") in read_error(tmp_path, mesh)
    # one material for the whole mesh needs no MTL
    assert desk(tmp_path, 'file = "meshes/desk-parts.obj"\nmaterial = "oak"').one_sided
    (tmp_path / "meshes" / "desk-parts.mtl").write_text("newmtl Oak Veneer\nKd 1 1 1\n")
    assert ": materials 'Brushed Steel' are used (usemtl) but not defined (newmtl) in " \
           "'desk-parts.mtl'" in read_error(tmp_path, mesh)


def test_material_takes_the_faces_the_file_leaves_unnamed(tmp_path):
    scene_with(tmp_path, "")
    text = (MESHES / "desk-parts.obj").read_text().replace("usemtl Oak Veneer\n", "")
    (tmp_path / "meshes" / "mixed.obj").write_text(text)
    mapping = 'file = "meshes/mixed.obj"\nmaterials = { "Brushed Steel" = "steel" }'
    assert "mesh '" + str(tmp_path / "meshes" / "mixed.obj") + "': 12 triangles have no " \
           "material in the file; give 'material' for them" in read_error(tmp_path, mapping)
    surface = desk(tmp_path, mapping + '\nmaterial = "oak"')
    np.testing.assert_array_equal(surface.material, [0] * 12 + [1] * 48)


# -- units and up ----------------------------------------------------------------------------

def test_a_millimetre_z_up_file_is_the_metre_y_up_one_to_the_bit(tmp_path):
    metre = desk(tmp_path, 'file = "meshes/desk.obj"\nmaterial = "oak"')
    mm = desk(tmp_path, 'file = "meshes/desk-mm-zup.obj"\nmaterial = "oak"\nunits = "mm"\n'
                        'up = "z"')
    np.testing.assert_array_equal(mm.triangles, metre.triangles)
    assert mm.one_sided and metre.one_sided
    # read as drawn, it is a thousand times larger and lies on its back
    raw = desk(tmp_path, 'file = "meshes/desk-mm-zup.obj"\nmaterial = "oak"')
    assert raw.triangles[..., 2].max() == pytest.approx(760) and raw.triangles[..., 1].max() \
        == pytest.approx(350)


def test_z_up_is_a_proper_rotation():
    R = UP_TO_Y["z"]
    np.testing.assert_array_equal(R @ R.T, np.eye(3))
    assert np.linalg.det(R) == 1.0
    np.testing.assert_array_equal(R @ [0, 0, 1], [0, 1, 0])  # the file's up is the room's


@given(st.sampled_from(sorted(UNITS)), st.sampled_from(sorted(UP_TO_Y)),
       st.lists(st.floats(-1e3, 1e3), min_size=12, max_size=12))
def test_units_and_up_on_any_tetrahedron(tmp_path_factory, units, up, coordinates):
    corners = np.reshape(coordinates, (4, 3))
    faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    if degenerate(corners[faces]).any():
        return
    folder = tmp_path_factory.mktemp("tetra")
    (folder / "t.obj").write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in corners)
                                  + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces))
    (folder / "scene.toml").write_text(HEAD + f'[[surfaces]]\nshape = "mesh"\nfile = "t.obj"\n'
                                              f'material = "oak"\nunits = "{units}"\n'
                                              f'up = "{up}"\n')
    surface = load_scene(folder / "scene.toml").surfaces[1]
    per, unit = UNITS[units]
    expected = corners[faces] * (per / unit) @ UP_TO_Y[up].T
    np.testing.assert_allclose(surface.triangles, expected, rtol=1e-12, atol=1e-300)
    # a rotation and a positive scale: the volume scales by the unit cubed, its sign stays
    assert signed_volume(surface.triangles) == pytest.approx(
        signed_volume(corners[faces]) * (per / unit) ** 3, rel=1e-9)


# -- broken files ------------------------------------------------------------------------------

def file_error(tmp_path, name: str, content: bytes | str, extra="") -> str:
    scene_with(tmp_path, "")
    target = tmp_path / "meshes" / name
    if isinstance(content, str):
        target.write_text(content)
    else:
        target.write_bytes(content)
    message = read_error(tmp_path, f'file = "meshes/{name}"\nmaterial = "oak"{extra}')
    assert f"key 'surfaces[1].file': mesh '{target}'" in message
    return message


TRIANGLE = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"


@pytest.mark.parametrize("name, content, expected", [
    ("nan.obj", TRIANGLE.replace("v 1 0 0", "v nan 0 0"),
     "has 1 vertices that are not finite numbers (the first: [nan, 0.0, 0.0])"),
    ("inf.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                "end_header\n0 0 0\ninf 0 0\n0 1 0\n3 0 1 2\n",
     "has 1 vertices that are not finite numbers (the first: [inf, 0.0, 0.0])"),
    ("empty.obj", "# nothing\n", "has no triangles"),
    ("lines.obj", "v 0 0 0\nv 1 0 0\nl 1 2\n", "has no triangles"),
    ("flat.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 1 1 2\n",
     "has no triangles: all 2 are degenerate (zero area)"),
    ("latin1.obj", ("# caf\u00e9\n" + TRIANGLE).encode("latin-1"),
     "is not UTF-8 text (byte 0xe9 at offset 5); an OBJ is text: save it as UTF-8"),
    ("broken.glb", b"glTF\x02\x00\x00\x00garbage", "does not load: "),
    ("broken.gltf", '{"asset": {"version": "2.0"}, "meshes": [', "does not load: "),
    ("model.gltf", '{"asset": {"version": "2.0"}, "buffers": [{"uri": "gone.bin", '
                   '"byteLength": 36}]}', "does not load: it refers to a file that is missing"),
    ("desk.stl", TRIANGLE, ": expected an .obj, .ply, .gltf or .glb file"),
])
def test_a_broken_file_is_one_line_naming_it(tmp_path, name, content, expected):
    assert expected in file_error(tmp_path, name, content)


def test_a_missing_or_unreadable_file_names_it(tmp_path):
    scene_with(tmp_path, "")
    assert "mesh '" + str(tmp_path / "meshes" / "gone.glb") + "': no such file" in read_error(
        tmp_path, 'file = "meshes/gone.glb"\nmaterial = "oak"')
    (tmp_path / "meshes" / "folder.obj").mkdir()
    assert "folder.obj': no such file" in read_error(
        tmp_path, 'file = "meshes/folder.obj"\nmaterial = "oak"')


def test_degenerate_triangles_are_dropped_and_counted_once(tmp_path, caplog):
    scene_with(tmp_path, "")
    text = (MESHES / "desk.obj").read_text()
    # a repeated corner and three collinear ones: zero area, no normal
    (tmp_path / "meshes" / "slivers.obj").write_text(text + "f 1 1 2\nf 1 2 2\nf 9 10 10\n")
    # 3 of 63 is more than the 1 % a sound file has: refused unless the scene allows it
    with caplog.at_level(logging.WARNING, logger="rig.config.meshes"):
        surface = desk(tmp_path, 'file = "meshes/slivers.obj"\nmaterial = "oak"\n'
                                 'allow_degenerate = true')
    reference = desk(tmp_path, 'file = "meshes/desk.obj"\nmaterial = "oak"')
    np.testing.assert_array_equal(surface.triangles, reference.triangles)
    assert surface.one_sided
    (record,) = caplog.records
    assert record.getMessage() == (
        f"{tmp_path / 'scene.toml'}: key 'surfaces[1].file': mesh "
        f"'{tmp_path / 'meshes' / 'slivers.obj'}': dropped 3 of its 63 triangles as degenerate "
        "(zero area)")


def test_degenerate_is_zero_area_not_small():
    tiny = np.array([[[0, 0, 0], [1e-9, 0, 0], [0, 1e-9, 0]]])  # well shaped, 1 nm
    sliver = np.array([[[0, 0, 0], [1, 0, 0], [0.5, 1e-6, 0]]])  # 1e-6 high, kept
    flat = np.array([[[0, 0, 0], [1, 0, 0], [0.5, DEGENERATE_HEIGHT / 2, 0]]])
    point = np.zeros((1, 3, 3))
    assert degenerate(np.concatenate([tiny, sliver, flat, point])).tolist() == \
        [False, False, True, True]


# -- through the commands ------------------------------------------------------------------

@pytest.mark.parametrize("command", ["render", "illuminance"])
def test_the_commands_refuse_an_unmapped_material_with_status_2(rig, tmp_path, command):
    scene = scene_with(tmp_path, 'file = "meshes/desk-parts.obj"\n'
                                 'materials = { "Oak Veneer" = "oak" }')
    out = ["--out", tmp_path / "x.png"] if command == "render" else []
    status, stdout, err = rig(command, scene, "--quality", "draft", "--no-cache", *out)
    assert status == 2 and stdout == ""
    assert err == (f"rig {command}: error: {scene}: key 'surfaces[1].materials': mesh "
                   f"'{tmp_path / 'meshes' / 'desk-parts.obj'}': its materials 'Brushed Steel' "
                   "are not mapped; map every material of the file to a scene material\n")
    assert not (tmp_path / "x.png").exists()


def test_the_commands_refuse_a_broken_glb_with_status_2(rig, tmp_path):
    scene = scene_with(tmp_path, 'file = "meshes/bad.glb"\nmaterial = "oak"')
    (tmp_path / "meshes" / "bad.glb").write_bytes(b"glTF\x02\x00\x00\x00garbage")
    status, _, err = rig("illuminance", scene, "--quality", "draft", "--no-cache")
    assert status == 2 and err.count("\n") == 1
    assert err.startswith(f"rig illuminance: error: {scene}: key 'surfaces[1].file': mesh "
                          f"'{tmp_path / 'meshes' / 'bad.glb'}' does not load: ")


def test_the_commands_print_the_dropped_count_once(rig_process, tmp_path):
    scene = scene_with(tmp_path, 'file = "meshes/slivers.obj"\nmaterial = "oak"\n'
                                 'allow_degenerate = true')
    text = (MESHES / "desk.obj").read_text()
    (tmp_path / "meshes" / "slivers.obj").write_text(text + "f 1 1 2\n")
    status, out, err = rig_process("illuminance", scene, "--quality", "draft", "--no-cache",
                                   "--json")
    assert status == 0, err
    assert err.count("dropped 1 of its 61 triangles as degenerate (zero area)") == 1
    assert '"sensors"' in out


def test_the_example_of_docs_scenes_md_loads(tmp_path):
    text = (MESHES.parents[2] / "docs" / "scenes.md").read_text()
    section = text[text.index("## Meshes"):text.index("## Commands")]
    (example,) = re.findall(r"```toml\n(.*?)```", section, flags=re.S)
    room = (MESHES.parent / "lab-room.toml").read_text()
    start = room.index('[[surfaces]]\nname = "desk"')
    end = room.index("[[luminaires]]")
    shutil.copytree(MESHES, tmp_path / "meshes")
    (tmp_path / "lab-room.toml").write_text(room[:start] + example + "\n" + room[end:])
    scene = load_scene(tmp_path / "lab-room.toml")
    names = [m.name for m in scene.materials]
    desk_surface = next(s for s in scene.surfaces if s.name == "desk")
    assert [names[i] for i in np.unique(desk_surface.material)] == ["oak", "steel"]
    assert desk_surface.one_sided and desk_surface.triangles.shape == (60, 3, 3)


def closed_by_sets(faces) -> bool:
    """The definition, slowly: every directed edge once, and its reverse there too."""
    directed = [(f[i], f[(i + 1) % 3]) for f in faces.tolist() for i in range(3)]
    forward = set(directed)
    return bool(directed) and len(forward) == len(directed) and all(
        (b, a) in forward for a, b in forward)


@given(st.lists(st.lists(st.integers(0, 5), min_size=3, max_size=3), max_size=12),
       st.booleans())
def test_is_closed_is_its_definition(faces, on_an_icosahedron):
    from sim.render.meshing import icosphere, is_closed

    faces = np.array(faces, dtype=np.int64).reshape(-1, 3)
    if on_an_icosahedron:  # a closed base, perturbed by the drawn faces
        faces = np.concatenate([icosphere(0)[1], faces])
    assert is_closed(faces) == closed_by_sets(faces)


def test_gltf_node_hierarchy_mirrors_and_unnamed_materials(tmp_path):
    import trimesh
    from trimesh.transformations import rotation_matrix, translation_matrix
    from trimesh.visual import TextureVisuals
    from trimesh.visual.material import PBRMaterial

    cube = trimesh.creation.box([0.2, 0.2, 0.2])
    named = trimesh.Trimesh(cube.vertices, cube.faces, process=False)
    named.visual = TextureVisuals(material=PBRMaterial(name="Steel"))
    unnamed = trimesh.Trimesh(cube.vertices, cube.faces, process=False)
    unnamed.visual = TextureVisuals(material=PBRMaterial())
    scene = trimesh.Scene()
    # a parent turned 90 degrees about y, its child 1 m along the parent's x: at world -z
    scene.graph.update(frame_to="parent", frame_from=scene.graph.base_frame,
                       matrix=rotation_matrix(np.pi / 2, [0, 1, 0]))
    scene.add_geometry(named, geom_name="steel", node_name="child", parent_node_name="parent",
                       transform=translation_matrix([1, 0, 0]))
    scene.add_geometry(unnamed, geom_name="plain", node_name="mirrored",
                       transform=translation_matrix([0, 1, 0]) @ np.diag([1, 1, -1, 1.0]))
    scene_with(tmp_path, "")
    (tmp_path / "meshes" / "nodes.glb").write_bytes(scene.export(file_type="glb"))
    mapping = 'file = "meshes/nodes.glb"\nmaterials = { Steel = "steel" }'
    assert "12 triangles have no material in the file; give 'material' for them" in \
        read_error(tmp_path, mapping)
    surface = desk(tmp_path, mapping + '\nmaterial = "oak"')
    steel, plain = surface.triangles[surface.material == 1], surface.triangles[
        surface.material == 0]
    np.testing.assert_allclose(steel.reshape(-1, 3).mean(axis=0), [0, 0, -1], atol=1e-6)
    np.testing.assert_allclose(plain.reshape(-1, 3).mean(axis=0), [0, 1, 0], atol=1e-6)
    # both cubes face outward, the mirrored one too
    assert signed_volume(steel) == pytest.approx(0.008) and signed_volume(plain) == \
        pytest.approx(0.008)
