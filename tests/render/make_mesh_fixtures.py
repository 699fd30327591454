"""Write the mesh fixtures of fixtures/scenes/meshes/ beside the lab room's desk.obj.

- ``desk-parts.obj`` with ``desk-parts.mtl``: a desk as a CAD export gives it, one file of
  two materials: the top (``usemtl Oak Veneer``) and four legs (``usemtl Brushed Steel``),
  the legs on the -x side mirrored copies of those on the +x side (faces turned outward);
- ``desk-top.obj``, ``desk-legs.obj``: the same two parts as single-material meshes;
- ``desk-parts.glb``: the same desk as glTF 2.0: the top a mesh placed by its node's
  translation, one leg mesh instanced by four nodes, two of them mirroring (a negative
  determinant, so their front faces are clockwise, as the glTF spec says);
- ``desk-mm-zup.obj``: desk.obj itself drawn in millimetres with z up.

Run ``python tests/render/make_mesh_fixtures.py`` (from anywhere). ``tests/render/
test_meshes.py`` checks that the text files on disk are what this writes, byte for byte,
and the GLB by its triangles and materials.
"""

from __future__ import annotations

import sys
from decimal import Decimal
from pathlib import Path

import numpy as np

MESHES = Path(__file__).resolve().parents[2] / "fixtures" / "scenes" / "meshes"

CUBOID_FACES = np.array([[0, 3, 2], [0, 2, 1], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                         [3, 7, 6], [3, 6, 2], [0, 4, 7], [0, 7, 3], [1, 2, 6], [1, 6, 5]])
"""The 12 outward triangles of a cuboid whose corners are numbered as desk.obj numbers them:
x varies fastest along 0-1, y along 1-2, z between the first four and the last four."""
TOP_MM = ((-700, 720, -350), (700, 760, 350))
LEG_MM = ((-25, 0, -25), (25, 720, 25))
"""A leg centred on its own axis; the desk's four stand at x = +-620, z = +-280 mm."""
LEG_PLACES_MM = ((620, -280), (620, 280), (-620, -280), (-620, 280))
MATERIALS = {"Oak Veneer": "0.55 0.40 0.25", "Brushed Steel": "0.60 0.60 0.62"}


def cuboid_mm(low, high) -> np.ndarray:
    """(8, 3) integer corners (mm) in desk.obj's order."""
    (x0, y0, z0), (x1, y1, z1) = low, high
    return np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                     [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]])


def legs_mm() -> list[tuple[np.ndarray, np.ndarray]]:
    """(corners (8, 3) mm, faces (12, 3)) of each leg in the room, as the GLB's nodes place
    them: a -x leg is the +x one mirrored in x, its faces reversed to stay outward."""
    legs = []
    for x, z in LEG_PLACES_MM:
        mirror = -1 if x < 0 else 1
        corners = cuboid_mm(*LEG_MM) * [mirror, 1, 1] + [x, 0, z]
        legs.append((corners, CUBOID_FACES[:, ::-1] if mirror < 0 else CUBOID_FACES))
    return legs


def metres(mm: int) -> str:
    return str(Decimal(int(mm)) / 1000)


def obj_text(header: str, parts: list[tuple[str | None, str | None, list]],
             mtllib: str | None = None) -> str:
    """An OBJ of ``parts`` (object name, usemtl name, [(corners mm, faces)]) in metres."""
    lines = [f"# {header}"]
    if mtllib:
        lines.append(f"mtllib {mtllib}")
    base = 1
    for obj, material, pieces in parts:
        if obj:
            lines.append(f"o {obj}")
        if material:
            lines.append(f"usemtl {material}")
        for corners, faces in pieces:
            lines += [f"v {' '.join(map(metres, c))}" for c in corners]
            lines += [f"f {' '.join(str(base + i) for i in f)}" for f in faces]
            base += len(corners)
    return "\n".join(lines) + "\n"


def mtl_text() -> str:
    lines = ["# desk-parts.mtl: the two materials of desk-parts.obj (colours for a viewer; a "
             "scene maps the names to its spectral materials)"]
    for name, colour in MATERIALS.items():
        lines += [f"newmtl {name}", f"Kd {colour}"]
    return "\n".join(lines) + "\n"


def mm_z_up_text(desk_obj: str) -> str:
    """desk.obj drawn in mm with z up: a point (x, y, z) of the room is (x, -z, y) there."""
    lines = ["# desk.obj in millimetres, z up (the lab room's desk: rig reads it with "
             'units = "mm", up = "z")']
    for line in desk_obj.splitlines():
        if line.startswith("v "):
            x, y, z = (Decimal(word) * 1000 for word in line.split()[1:])
            lines.append(f"v {int(x)} {int(-z)} {int(y)}")
        elif line.startswith("f "):
            lines.append(line)
    return "\n".join(lines) + "\n"


def text_fixtures() -> dict[str, str]:
    """File name -> text of every text fixture this script writes."""
    top = [(cuboid_mm(*TOP_MM), CUBOID_FACES)]
    legs = legs_mm()
    return {
        "desk-parts.obj": obj_text("a desk of two materials, as a CAD export writes it "
                                   "(tests/render/make_mesh_fixtures.py)",
                                   [("desk_top", "Oak Veneer", top),
                                    ("desk_legs", "Brushed Steel", legs)], "desk-parts.mtl"),
        "desk-parts.mtl": mtl_text(),
        "desk-top.obj": obj_text("the top of desk-parts.obj alone", [(None, None, top)]),
        "desk-legs.obj": obj_text("the legs of desk-parts.obj alone", [(None, None, legs)]),
        "desk-mm-zup.obj": mm_z_up_text((MESHES / "desk.obj").read_text()),
    }


def glb_bytes() -> bytes:
    """The desk as glTF 2.0 (binary), through trimesh: node transforms place its parts."""
    import trimesh
    from trimesh.visual import TextureVisuals
    from trimesh.visual.material import PBRMaterial

    def part(corners_mm, faces, material):
        mesh = trimesh.Trimesh(corners_mm / 1000.0, faces, process=False)
        mesh.visual = TextureVisuals(material=PBRMaterial(name=material))
        return mesh

    (x0, y0, z0), (x1, y1, z1) = TOP_MM
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2])
    scene = trimesh.Scene()
    scene.add_geometry(part(cuboid_mm(*TOP_MM) - centre, CUBOID_FACES, "Oak Veneer"),
                       geom_name="top", node_name="top",
                       transform=trimesh.transformations.translation_matrix(centre / 1000))
    leg = part(cuboid_mm(*LEG_MM), CUBOID_FACES, "Brushed Steel")
    for i, (x, z) in enumerate(LEG_PLACES_MM):
        place = trimesh.transformations.translation_matrix([x / 1000, 0.0, z / 1000])
        if x < 0:
            place = place @ np.diag([-1.0, 1.0, 1.0, 1.0])
        if i == 0:
            scene.add_geometry(leg, geom_name="leg", node_name="leg0", transform=place)
        else:
            scene.graph.update(frame_to=f"leg{i}", frame_from=scene.graph.base_frame,
                               matrix=place, geometry="leg")
    return scene.export(file_type="glb")


def main() -> None:
    for name, text in text_fixtures().items():
        (MESHES / name).write_text(text)
    (MESHES / "desk-parts.glb").write_bytes(glb_bytes())
    print(f"wrote {len(text_fixtures()) + 1} files in {MESHES}", file=sys.stderr)


if __name__ == "__main__":
    main()
